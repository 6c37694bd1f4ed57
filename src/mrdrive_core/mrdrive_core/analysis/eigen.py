"""Natural frequencies of a rig: the hybrid model (eq. 3) against the FEM
model (eq. 5), and the calibration targets of the paper.

Units: Hz, kg m^2, m.
"""
from __future__ import annotations

import math

import numpy as np

from ..model import fem, hybrid
from ..model.natural_frequencies import PAPER_TARGETS_HZ, PAPER_TOTAL_INERTIA_KGM2


def analyse(rig, n_elements: int = 74, f_max_hz: float = 1500.0) -> dict:
    """Frequencies [Hz] of both models and the checks of the calibration.

    Returns a JSON-ready dict: ``hybrid_hz``, ``fem_hz`` (elastic modes up
    to ``f_max_hz``), ``relative_difference`` (FEM - hybrid)/hybrid, the
    largest of the first six, ``targets`` (f1, f3 and the total inertia
    against the paper), the total and ring inertias.
    """
    model = hybrid.build(rig)
    wh = model.natural_frequencies(f_max_hz)[1:]
    wf = fem.natural_frequencies(rig, n_elements)[1:]
    n = min(len(wh), len(wf))
    fh = wh[:n] / (2 * math.pi)
    ff = wf[:n] / (2 * math.pi)
    rel = (ff - fh) / fh
    rings = sum(d.ring_inertia_kgm2 for d in rig.dampers)
    targets = {}
    for m, f in PAPER_TARGETS_HZ.items():
        if m <= n:
            targets[f"f{m}_hz"] = {"target": f, "hybrid": float(fh[m - 1]),
                                   "relative_error": float(fh[m - 1] / f - 1.0)}
    ti = PAPER_TOTAL_INERTIA_KGM2
    targets["total_inertia_kgm2"] = {
        "target": ti, "model": rig.total_inertia_kgm2,
        "relative_error": rig.total_inertia_kgm2 / ti - 1.0}
    return {
        "rig": rig.name, "layout": rig.layout, "source": rig.source,
        "total_inertia_kgm2": rig.total_inertia_kgm2,
        "ring_inertia_kgm2": rings,
        "ring_to_line_inertia": rings / rig.total_inertia_kgm2,
        "length_m": rig.length_m,
        "f_max_hz": f_max_hz, "fem_elements": n_elements,
        "hybrid_hz": fh.tolist(), "fem_hz": ff.tolist(),
        "relative_difference": rel.tolist(),
        "max_relative_difference_first6": float(np.max(np.abs(rel[:6]))) if n else None,
        "targets": targets,
    }


def first_elastic_hz(rig) -> float:
    """f1 of the hybrid model [Hz]."""
    omega = hybrid.build(rig).natural_frequencies(200.0)
    return float(omega[omega > 1e-6][0]) / (2 * math.pi)
