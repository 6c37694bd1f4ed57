"""`experiments.limit_figures` (`mrdrive limit --figures`): the gradient check
it plots (the adjoint against central differences, on a short run) and its
PNGs.  The adjoint itself: tests/core/test_limit.py."""
from __future__ import annotations

import numpy as np
import pytest

from mrdrive_core.experiments import limit_figures
from mrdrive_core.model.rig import load_rig


@pytest.mark.slow   # compiles the adjoint's kernels: 1-2 min on 2 busy cores
def test_gradient_check_agrees_with_central_differences():
    """Four 5 ms intervals of both dampers of the nominal rig."""
    check = limit_figures.gradient_check(load_rig("nominal"), duration_s=0.02)
    G, F = np.asarray(check["adjoint"]), np.asarray(check["finite_difference"])
    assert G.shape == F.shape == (4, 2) and len(check["times"]) == 4
    assert check["times"] == pytest.approx([0.0, 0.005, 0.01, 0.015])
    assert np.all(np.isfinite(G)) and np.abs(F).max() > 0
    assert check["max_rel_error"] < 1e-4


@pytest.mark.slow
def test_pngs(tmp_path):
    t = [0.0, 0.005, 0.01, 0.015]
    g = [[1.0, -2.0], [0.5, 0.1], [0.0, 3.0], [2.0, 1.0]]
    check = {"times": t, "adjoint": g, "finite_difference": g, "max_rel_error": 1e-7}
    results = {"nominal": {"starts": {"passive": {"history": [80.0, 70.0, 65.0]},
                                      "k_max": {"history": [90.0, 66.0]}},
                           "dynamic_percent_of_off": 64.4,
                           "times": t, "k": [[1.0, 2.0]] * 4,
                           "interval_s": 0.005}}
    paths = [tmp_path / n for n in ("g.png", "c.png", "s.png")]
    limit_figures.gradient_check_png(check, paths[0])
    limit_figures.convergence_png(results, paths[1])
    limit_figures.schedule_png(results, paths[2])
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
