"""Eq. 9 and eq. 10 on tabulated FRFs (self-made line; rig checks in
test_closed_loop.py)."""
import numpy as np
import pytest

from tests.core.control_toy import toy_line
from mrdrive_core.control import laws as C
from mrdrive_core.control import estimator as E
from mrdrive_core.control import frf as F

KMIN, KMAX = np.array([0.02, 0.02]), np.array([30.0, 30.0])


@pytest.fixture(scope="module")
def setup():
    line = toy_line()
    f = F.frequency_grid(400, 0.5)
    m = F.frf_model(line, [0.006, 0.004], f)
    axes = tuple(F.k_axis(a, b, 16) for a, b in zip(KMIN, KMAX))
    return m, F.frf_table(m, axes)


@pytest.mark.slow
def test_passive_is_global_and_interior(setup):
    m, t = setup
    res = C.passive_optimum(m, t, KMIN, KMAX)
    assert np.all(res.k > KMIN) and np.all(res.k < KMAX)
    # not worse than any grid point, nor than a finer brute-force grid
    assert res.peak <= res.grid_peak.min() + 1e-12
    fine = np.geomspace(KMIN[0], KMAX[0], 41)
    brute = min(C.peak_frf_r(m, [a, b]) for a in fine for b in fine)
    assert res.peak <= brute * (1 + 1e-3)
    # the range limits (free and locked rings) are clearly worse
    assert C.peak_frf_r(m, KMIN) > 1.2 * res.peak
    assert C.peak_frf_r(m, KMAX) > 1.2 * res.peak


def test_grid_search_picks_global_not_nearest_local_minimum():
    x = np.linspace(-1, 1, 21)
    X, Y = np.meshgrid(x, x, indexing="ij")
    cost = np.minimum((X + 0.7) ** 2 + (Y + 0.7) ** 2 + 0.3,
                      (X - 0.6) ** 2 + (Y - 0.5) ** 2)
    mins = C.grid_local_minima(cost)
    assert len(mins) == 2
    k = C.refine_on_grid(cost, (x, x))
    np.testing.assert_allclose(k, [0.6, 0.5], atol=0.03)


def test_eq9_single_line_minimises_that_frf(setup):
    m, t = setup
    law = C.semi_active_law(t, KMIN, KMAX)
    for f0, src in ((60.0, "e"), (150.0, "r"), (67.0, "e")):
        w = E.spread(m.freq_hz, np.array([[f0, 1.0]]), 2.0)
        z = np.zeros_like(w)
        k = C.solve_eq9(law, w, z) if src == "e" else C.solve_eq9(law, z, w)
        A = law.At[:m.freq_hz.size] if src == "e" else law.At[m.freq_hz.size:]
        grid_cost = w @ A
        cost_k = w @ (F.frf(m, k, src) * t.df_hz)
        assert cost_k <= grid_cost.min() * (1 + 1e-2)


def test_eq9_bounds_and_nan_guard(setup):
    m, t = setup
    law = C.semi_active_law(t, KMIN, KMAX, k_fallback=[1.0, 1.0])
    cfg = E.EstimatorConfig(freq_hz=m.freq_hz)
    st = E.EstimatorState()
    rng = np.random.default_rng(1)
    weird = [0.0, -0.0, -1e3, np.nan, np.inf, -np.inf, 1e308, -1e308, 5e-324]
    for i in range(300):
        v = rng.choice(weird + list(rng.normal(0, 300, 5)), size=4)
        tt = rng.choice([i * 1e-3, np.nan, np.inf, -1.0])
        st, sp = E.update(cfg, st, tt, v)
        k = C.solve_eq9(law, sp.e, sp.r)
        assert k.shape == (2,) and np.all(np.isfinite(k))
        assert np.all(k >= KMIN) and np.all(k <= KMAX)
    n = m.freq_hz.size
    for we, wr in [(np.full(n, np.nan), np.zeros(n)), (np.zeros(n), np.zeros(n)),
                   (np.full(n, np.inf), np.ones(n)), (-np.ones(n), np.ones(n)),
                   (np.ones(3), np.ones(3)), (np.full(n, 1e308), np.full(n, 1e308))]:
        k = C.solve_eq9(law, we, wr)
        assert np.all(np.isfinite(k)) and np.all(k >= KMIN) and np.all(k <= KMAX)
