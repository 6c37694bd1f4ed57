"""Fill the on-disk caches a rig's nodes and batch runs start from.

``warm(rig, model)`` builds (or loads) what the plant, the estimator and
the controller of the rig compute at start-up: the plant's line, Cholesky
factor and compiled kernels (``plant.cache``), the controllers' FRF tables,
passive optimum and eq. 9 law (``control.cache``), and loads the compiled
eq. 9 kernel, so that node processes started afterwards load them instead
of each computing them (``mrdrive run`` calls it once before the matrix).
Run as ``python -m mrdrive_core.experiments.warm RIG... [--model M]``.
"""
from __future__ import annotations

import argparse
import sys
import time


def warm(rig, model: str = "hybrid") -> float:
    """Build or load every start-up product of ``rig``; returns the wall time [s]."""
    from ..control.controllers import control_setup
    from ..model.rig import load_rig
    from ..plant.plant import Plant

    t0 = time.perf_counter()
    rig = load_rig(rig) if isinstance(rig, str) else rig
    Plant(rig, model=model).warm_up()
    if rig.dampers:
        control_setup(rig)   # also loads the compiled eq. 9
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rigs", nargs="+", help="bundled rig names or rig files")
    ap.add_argument("--model", default="hybrid", choices=("hybrid", "fem"))
    a = ap.parse_args(argv)
    for r in a.rigs:
        print(f"warm: {r} ({a.model}) {warm(r, a.model):.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
