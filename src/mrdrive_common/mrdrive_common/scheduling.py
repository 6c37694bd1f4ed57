"""The SCHED_FIFO real-time policy of a node process, tried by default.

As ros2_control's controller_manager does, the nodes of the control loop
ask for the SCHED_FIFO real-time policy by default and run on with one
warning line when the system does not permit it (no CAP_SYS_NICE and no
``ulimit -r``/RLIMIT_RTPRIO of that priority): with it, a realtime graph
keeps its 1 ms periods beside other busy processes (docs/performance.md).

* ``MRDRIVE_SCHED_FIFO`` unset: the default priorities
  :data:`DEFAULT_PRIORITIES`: every node of the loop (plant / driver,
  estimator, controller, recorder) at priority 20; the replayer and viewer
  stay SCHED_OTHER.  At one priority no node of the loop preempts another:
  each runs until it blocks, so a state's work goes round the loop in turn.
  With the estimator and controller at 10, below the plant and recorder,
  they were the ones left without CPU once the graph needed more than the
  2 cores: their commands aged, and the fail-safe tripped in 4 of 6 runs
  of 10 s, against 0 of 6 at one priority, which also applied 1.8-4.8
  times as many commands (docs/performance.md).  The recorder is among them
  because, SCHED_OTHER beside a FIFO graph, it lost most states (1 600 of
  9 675 at a load of 14), and at priority 5 it recorded 0 of 2 629 of a
  receding run.  A node that runs lockstep (``wants_realtime_scheduling``
  False: the plant in time mode lockstep) takes no default: it has no
  deadline to keep, and a lockstep graph runs flat out; neither does an
  estimator with ``realtime_scheduling`` false (a graph in mode receding,
  whose controller does not read the spectra: ``mrdrive_launch.graph``).
* ``MRDRIVE_SCHED_FIFO=off`` (or ``0``, ``none``, empty): no node asks.
* ``MRDRIVE_SCHED_FIFO="plant=20,estimator=10"``: exactly the named nodes
  at those priorities (1-99), whatever their time mode.

It is set once the node is built, on every thread of the process (the
executor's, rclpy's and Fast DDS's receive and event threads: a thread
created later inherits the policy of the thread that creates it), so the
start-up (imports, JIT loading, discovery) runs SCHED_OTHER and cannot
hold a core.  Setting it before ``rclpy.init`` was measured and gave the
same threads the same policy (docs/performance.md, "Real-time scheduling
by default").  The kernel's real-time throttling
(``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) and the
plant's per-tick budget (``tick_budget_s``) bound what a FIFO node can take.
"""
from __future__ import annotations

import os

from rclpy.node import Node

#: environment variable: unset = the defaults, "off" = none,
#: "name=priority,..." = exactly those nodes (module doc)
SCHED_ENV = "MRDRIVE_SCHED_FIFO"
#: the SCHED_FIFO priority (1-99) each node asks for when SCHED_ENV is unset
DEFAULT_PRIORITIES = {"plant": 20, "driver": 20, "estimator": 20, "controller": 20,
                      "recorder": 20}
#: values of SCHED_ENV that turn it off
OFF = ("", "0", "off", "none", "false", "no")


def priorities(environ=None) -> tuple[dict[str, int], bool]:
    """({node name: priority}, whether these are the defaults) from the
    environment; ValueError naming the variable for a bad entry."""
    environ = os.environ if environ is None else environ
    text = environ.get(SCHED_ENV)
    if text is None:
        return dict(DEFAULT_PRIORITIES), True
    if text.strip().lower() in OFF:
        return {}, False
    out = {}
    for item in text.split(","):
        if not item.strip():
            continue
        name, sep, prio = item.partition("=")
        try:
            value = int(prio)
        except ValueError:
            value = 0
        if not sep or not name.strip() or not 1 <= value <= 99:
            raise ValueError(f"{SCHED_ENV}: entry {item.strip()!r} is not name=priority "
                             "with a priority of 1-99 (or set it to off)")
        out[name.strip()] = value
    return out, False


def wanted_priority(nodes, environ=None) -> tuple[int | None, bool]:
    """(the priority this process asks for, or None; whether by default):
    the highest of its nodes' (a process of two nodes takes the higher)."""
    table, default = priorities(environ)
    found = [table[n.get_name()] for n in nodes if n.get_name() in table
             and (not default or getattr(n, "wants_realtime_scheduling", True))]
    return (max(found) if found else None), default


def apply_scheduling(nodes, environ=None) -> None:
    """SCHED_FIFO on every thread of this process at the priority its nodes
    ask for (module doc); one info line when set, one warning line when the
    system refuses it (the run goes on SCHED_OTHER)."""
    nodes = [nodes] if isinstance(nodes, Node) else list(nodes)
    if not nodes:
        return
    log = nodes[0].get_logger()
    try:
        prio, default = wanted_priority(nodes, environ)
    except ValueError as exc:
        log.warning(f"scheduling: {exc}; running SCHED_OTHER")
        return
    if prio is None:
        return
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
        for tid in tids:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(prio))
    except (OSError, ValueError) as exc:
        try:   # a refusal part-way: all threads back to the normal policy
            for tid in os.listdir("/proc/self/task"):
                os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
        why = getattr(exc, "strerror", None) or str(exc)
        log.warning(f"scheduling: SCHED_FIFO priority {prio} not permitted ({why}); running "
                    "SCHED_OTHER, so a realtime run skips more states under load (grant "
                    f"CAP_SYS_NICE or an rtprio limit, or set {SCHED_ENV}=off to not ask; "
                    "docs/nodes.md)")
        return
    log.info(f"scheduling: SCHED_FIFO priority {prio} ({len(tids)} threads"
             f"{', the default' if default else ''}; {SCHED_ENV}=off to not ask)")
