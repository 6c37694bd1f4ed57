"""The SCHED_FIFO real-time policy for a node named in MRDRIVE_SCHED_FIFO."""
from __future__ import annotations

import os

from rclpy.node import Node

#: environment variable "name=priority,..." (e.g. "plant=20,estimator=10"):
#: the node of that name switches to the SCHED_FIFO real-time policy at that
#: priority (1-99) once it is built, as a rig driver's loop would run
SCHED_ENV = "MRDRIVE_SCHED_FIFO"


def apply_scheduling(node: Node) -> None:
    """SCHED_FIFO for this node if MRDRIVE_SCHED_FIFO names it; a warning
    (not an error) when the system refuses it (no CAP_SYS_NICE)."""
    spec = dict(kv.split("=", 1) for kv in os.environ.get(SCHED_ENV, "").split(",") if "=" in kv)
    prio = spec.get(node.get_name())
    if prio is None:
        return
    try:
        # every thread of the process (the executor's timer thread and the
        # DDS receive threads wake the loop, not only the main thread)
        tids = [int(t) for t in os.listdir("/proc/self/task")]
        for tid in tids:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(int(prio)))
        node.get_logger().info(f"scheduling: SCHED_FIFO priority {prio} ({len(tids)} threads)")
    except (OSError, ValueError) as exc:
        node.get_logger().warning(f"scheduling: SCHED_FIFO {prio} refused ({exc})")
