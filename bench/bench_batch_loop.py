"""Batch closed loop speed of any checkout, for before/after comparisons.

Runs, with the ``mrdrive_core`` of the checkout ROOT (default: this one),
the plant alone (mode off) and the semi-active loop for a 1 s start-up of
the nominal rig (control period 1 ms; plant and ControlSetup built before
timing; best of 3) and prints simulated s per wall s and per CPU s.  Uses
only what main had, so the same command times an older checkout:

    .venv/bin/python bench/bench_batch_loop.py /path/to/other/checkout
"""
from __future__ import annotations

import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    root = Path(argv[0]) if argv else Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "src" / "mrdrive_core"))
    from mrdrive_core.control import controllers
    from mrdrive_core.model.rig import load_rig
    from mrdrive_core.plant import plant as pl

    rig = load_rig("nominal")
    setup = controllers.control_setup(rig)
    pl.simulate(rig, duration_s=0.01, plant=pl.Plant(rig))   # JIT / cache load
    for mode in ("off", "semi-active"):
        wall = cpu = float("inf")
        for _ in range(3):
            p = pl.Plant(rig)
            c = None if mode == "off" else controllers.Controller(setup, mode, log=False)
            a, b = time.perf_counter(), time.process_time()
            pl.simulate(rig, duration_s=1.0, controller=c, plant=p)
            wall, cpu = min(wall, time.perf_counter() - a), min(cpu, time.process_time() - b)
        print(f"{root}: {mode:<12} {1 / wall:6.2f} x real time per wall s, "
              f"{1 / cpu:6.2f} x per CPU s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
