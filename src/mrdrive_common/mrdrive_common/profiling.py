"""Opt-in profiling of a node process, and per-callback cost (ROS shell code).

``MRDRIVE_PROFILE_DIR=<dir>`` in a node's environment makes
:func:`mrdrive_common.node_main.run_node` run the whole process under cProfile
(by default on the thread's CPU clock, ``MRDRIVE_PROFILE_CLOCK=wall`` for wall
time) and time every garbage-collector pause (wall); at exit it writes
``<dir>/<executable>.prof`` (pstats) and ``<dir>/<executable>.gc.json``
(pauses: count, total [s], longest [s]).  ``bench/profile_graph.py`` reads
them into the per-state table of docs/performance.md.  Without the variable
nothing changes (no profiler, no GC callback).

:class:`CostMeter` is the cheap always-on counterpart: the wall time of one
callback per message, summarised per reporting interval for /diagnostics.
"""
from __future__ import annotations

import contextlib
import gc
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

PROFILE_ENV = "MRDRIVE_PROFILE_DIR"
#: "cpu" (default: thread CPU time) or "wall": the profiler's clock
PROFILE_CLOCK_ENV = "MRDRIVE_PROFILE_CLOCK"


class GcTimer:
    """Wall time of the garbage collector's pauses (``gc.callbacks``)."""

    def __init__(self) -> None:
        self.count = 0
        self.total_s = 0.0
        self.longest_s = 0.0
        self._t0 = None

    def __call__(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t0 = time.perf_counter()
        elif self._t0 is not None:
            dt = time.perf_counter() - self._t0
            self._t0 = None
            self.count += 1
            self.total_s += dt
            self.longest_s = max(self.longest_s, dt)

    def as_dict(self) -> dict:
        return {"count": self.count, "total_s": self.total_s, "longest_s": self.longest_s}


@contextlib.contextmanager
def profiled_process():
    """cProfile + GC pauses of this process when MRDRIVE_PROFILE_DIR is set."""
    out = os.environ.get(PROFILE_ENV)
    if not out:
        yield
        return
    import cProfile

    name = Path(sys.argv[0]).name or "node"
    # cpu: the thread's CPU time, so that time spent preempted (another
    # process of the graph running on the shared cores) is not charged to
    # the function that was interrupted; wall: wall time
    clock = time.thread_time if os.environ.get(PROFILE_CLOCK_ENV, "cpu") == "cpu" else \
        time.perf_counter
    prof, timer = cProfile.Profile(clock), GcTimer()
    gc.callbacks.append(timer)
    prof.enable()
    try:
        yield
    finally:
        prof.disable()
        gc.callbacks.remove(timer)
        Path(out).mkdir(parents=True, exist_ok=True)
        prof.dump_stats(str(Path(out) / f"{name}.prof"))
        (Path(out) / f"{name}.gc.json").write_text(json.dumps(timer.as_dict()))


class CostMeter:
    """Wall time [s] of one callback per message, over a reporting interval.

    ``with meter:`` around the callback body; :meth:`take` returns the
    interval's count, mean, p99 and max and starts a new interval.  Bounded
    memory: at most ``cap`` samples per interval (the rest only counted)."""

    def __init__(self, cap: int = 20_000) -> None:
        self.cap = cap
        self.total = 0
        self._samples: list[float] = []
        self._n = 0
        self._t0 = 0.0

    def __enter__(self) -> "CostMeter":
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, *exc) -> None:
        self.add(time.perf_counter() - self._t0)

    def add(self, dt: float) -> None:
        self._n += 1
        self.total += 1
        if len(self._samples) < self.cap:
            self._samples.append(dt)

    def take(self) -> dict:
        """{"n", "mean_s", "p99_s", "max_s"} of the interval (zeros if empty)."""
        s = np.asarray(self._samples)
        out = {"n": self._n, "mean_s": float(s.mean()) if s.size else 0.0,
               "p99_s": float(np.percentile(s, 99)) if s.size else 0.0,
               "max_s": float(s.max()) if s.size else 0.0}
        self._samples, self._n = [], 0
        return out
