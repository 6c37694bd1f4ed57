"""The rig's elastic natural frequencies, and the paper's.

``natural_frequencies_hz`` gives the first elastic modes of a rig by either
structural model (the hybrid model's frequency equation, eq. 3, or the FEM
eigenproblem, eq. 5).  The paper prints two of them and the total inertia
(:data:`PAPER_TARGETS_HZ`, :data:`PAPER_TOTAL_INERTIA_KGM2`): the line is
fitted to them (``experiments.identification.calibrate``) and checked
against them (``analysis.eigen``).  Units: Hz, kg m^2.
"""
from __future__ import annotations

import math

import numpy as np

from . import fem, hybrid
from .rig import Rig

#: the paper's natural frequencies {mode number (1 = first elastic): f [Hz]}
PAPER_TARGETS_HZ = {1: 42.6, 3: 296.4}
#: the paper's total mass moment of inertia of the line [kg m^2]
PAPER_TOTAL_INERTIA_KGM2 = 0.215


def natural_frequencies_hz(rig: Rig, n_modes: int, model: str = "hybrid",
                           n_elements: int = fem.DEFAULT_ELEMENTS) -> np.ndarray:
    """The first ``n_modes`` elastic natural frequencies [Hz] (NaN-padded)."""
    if model == "fem":
        w = fem.natural_frequencies(rig, n_elements)[1:n_modes + 1]
    else:
        f = 500.0
        m = hybrid.build(rig)
        while True:
            w = m.natural_frequencies(f)
            if len(w) > n_modes or f > 1e6:
                break
            f *= 2.0
        w = w[1:n_modes + 1]
    out = np.full(n_modes, np.nan)
    out[:len(w)] = w / (2.0 * math.pi)
    return out
