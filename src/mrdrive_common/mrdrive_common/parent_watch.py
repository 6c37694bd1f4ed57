"""A node process started by a supervisor stops when that supervisor dies.

The supervisor (``mrdrive_launch.supervisor``) gives each node process its
own pid in MRDRIVE_PARENT_PID.  :func:`watch_parent` then watches, in a
daemon thread, whether this process still has that parent: once it has
not (the supervisor died, whatever the signal, even SIGKILL, and the node
was re-parented), the node sends itself SIGTERM, the clean stop of
:func:`mrdrive_common.node_main.run_node` (the recorder closes its MCAP).
Should that stop hang, a second SIGTERM follows after ``grace_s`` and
SIGKILL after twice that, so that no node outlives its supervisor for long.
Without the variable (a node started by hand or by ``ros2 run``) nothing
is watched.

Why a watch and not ``prctl(PR_SET_PDEATHSIG)``: that signal comes when the
parent *thread* ends, and `mrdrive run` starts its graphs from the worker
threads of a pool (``mrdrive_launch.matrix``), which end before the run does.
"""
from __future__ import annotations

import os
import signal
import threading
import time

#: environment variable: the pid of the process that started this node
PARENT_ENV = "MRDRIVE_PARENT_PID"
#: how often the parent is checked [s]
POLL_S = 0.2
#: after the first SIGTERM, how long until the second, and then SIGKILL [s]
GRACE_S = 10.0


def watch_parent(poll_s: float = POLL_S, grace_s: float = GRACE_S) -> threading.Thread | None:
    """Start the watch if MRDRIVE_PARENT_PID is set (the variable is removed
    from this process's environment); the thread, or None."""
    text = os.environ.pop(PARENT_ENV, "")
    if not text.strip().isdigit():
        return None
    parent = int(text)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        for sig, wait in ((signal.SIGTERM, grace_s), (signal.SIGTERM, grace_s),
                          (signal.SIGKILL, 0.0)):
            os.kill(os.getpid(), sig)
            time.sleep(wait)

    thread = threading.Thread(target=watch, name="parent-watch", daemon=True)
    thread.start()
    return thread
