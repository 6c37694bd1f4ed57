"""Fill the on-disk caches a rig's nodes and batch runs start from.

``warm(rig, model)`` builds (or loads) what the plant, the estimator and
the controller of the rig compute at start-up: the plant's line, Cholesky
factor and compiled kernels (``plant.cache``), the controllers' FRF tables,
passive optimum and eq. 9 law (``control.cache``), and loads the compiled
eq. 9 kernel, so that node processes started afterwards load them instead
of each computing them (``mrdrive run`` calls it once before the matrix,
in a fresh process: ``python -m mrdrive_cli.warm RIG... [--model M]``,
which resolves the rig names and paths).
"""
from __future__ import annotations

import time


def warm(rig, model: str = "hybrid") -> float:
    """Build or load every start-up product of a Rig; returns the wall time [s]."""
    from ..control.controllers import control_setup
    from ..plant.plant import Plant

    t0 = time.perf_counter()
    Plant(rig, model=model).warm_up()
    if rig.dampers:
        control_setup(rig)   # also loads the compiled eq. 9
    return time.perf_counter() - t0
