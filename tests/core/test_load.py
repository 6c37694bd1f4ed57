"""Retarding torque of the tool (eq. 12) and its alternatives."""
import math

import numpy as np
import pytest

from mrdrive_core.plant import load

MN = 21.5
WN = 1680.0 * math.pi / 30.0


def _sample(lp, omega, n=40000):
    """M_r over one revolution at constant speed, on a grid avoiding sin = 0."""
    th = (np.arange(n) + 0.5) * 2 * math.pi / n
    pa = lp.as_array()
    return th, np.array([load.retarding_torque_py(omega, t, pa) for t in th])


@pytest.mark.parametrize("z", [0.0, 0.5, 0.99, 1.0, 2.0, 3.0])
def test_mean_over_revolution_closed_form(z):
    """Literal eq. 12: mean (Mn/Wn) W (max(0, 1+z) + max(0, 1-z))/2; the
    default "mean" reading: exactly (Mn/Wn) W for every z."""
    omega = 150.0
    m_z = 0.5 * (max(0, 1 + z) + max(0, 1 - z))
    for reading, expect in (("literal", MN / WN * omega * m_z), ("mean", MN / WN * omega)):
        lp = load.LoadParams(z=z, k=2.0, reading=reading)
        _, m = _sample(lp, omega)
        assert np.mean(m) == pytest.approx(expect, rel=1e-9)
        assert load.mean_torque(lp, omega) == pytest.approx(expect, rel=1e-12)
        if z < 1:  # no clipping: both readings are the printed eq. 12
            assert np.mean(m) == pytest.approx(MN / WN * omega, rel=1e-9)
    assert load.mean_factor(z) == pytest.approx(m_z, rel=1e-15)


def test_paper_levels_z2():
    """z = 2, literal: levels 3 (Mn/Wn) W and the clipped 0, mean 1.5 (Mn/Wn) W;
    mean reading (default): levels 2 (Mn/Wn) W and 0, mean Mn at Wn, so a
    step of twice the mean, and the nominal point Mn at 1680 rpm."""
    _, m = _sample(load.LoadParams(reading="literal"), WN)
    assert set(np.round(np.unique(m), 9)) == {0.0, round(3 * MN, 9)}
    assert np.mean(m) == pytest.approx(1.5 * MN)
    assert load.mean_factor(2.0) == 1.5
    lp = load.LoadParams()
    assert lp.reading == "mean"
    _, m = _sample(lp, WN)
    assert set(np.round(np.unique(m), 9)) == {0.0, round(2 * MN, 9)}
    assert np.mean(m) == pytest.approx(MN)
    assert load.mean_torque(lp, WN) == pytest.approx(MN, rel=1e-15)
    # the shape is the literal one scaled by 1/m(z): same jump instants
    th, lit = _sample(load.LoadParams(reading="literal"), 100.0)
    _, mean = _sample(lp, 100.0)
    np.testing.assert_allclose(mean, lit / 1.5, rtol=1e-15)


@pytest.mark.parametrize("k", [1.0, 2.0, 3.0, 5.0])
def test_steps_per_revolution_is_2k(k):
    lp = load.LoadParams(z=0.5, k=k)
    _, m = _sample(lp, 100.0, n=6000)
    jumps = np.count_nonzero(np.abs(np.diff(np.r_[m, m[0]])) > 1e-9)
    assert jumps == 2 * int(k)


def test_alternatives_and_backward_rotation():
    c = load.LoadParams(type="constant").as_array()
    pr = load.LoadParams(type="proportional").as_array()
    st = load.LoadParams().as_array()
    for th in (0.1, 1.0, 2.0, 4.0):
        assert load.retarding_torque_py(50.0, th, c) == MN
        assert load.retarding_torque_py(50.0, th, pr) == pytest.approx(MN / WN * 50.0)
        for pa in (c, pr, st):
            assert load.retarding_torque_py(0.0, th, pa) == 0.0
            assert load.retarding_torque_py(-30.0, th, pa) == 0.0
    # eq. 12 is non-negative everywhere
    assert min(load.retarding_torque_py(w, th, st) for w in (1.0, 100.0, 300.0)
               for th in np.linspace(0, 7, 101)) >= 0.0


def test_jitted_equals_python():
    rng = np.random.default_rng(3)
    for typ in load.LOAD_TYPES:
        for reading in load.READINGS:
            pa = load.LoadParams(type=typ, z=2.0, k=2.0, reading=reading).as_array()
            for w, th in zip(rng.uniform(-50, 250, 50), rng.uniform(-10, 10, 50)):
                assert load.retarding_torque(w, th, pa) == load.retarding_torque_py(w, th, pa)


def test_params_dict_and_array():
    lp = load.LoadParams.from_dict({"type": "step", "z": 2, "k": 2})
    assert lp == load.LoadParams()
    assert lp.Omega_n == pytest.approx(WN)
    np.testing.assert_array_equal(lp.as_array(), [0.0, MN, WN, 2.0, 2.0, 1.0 / 1.5, 0.0])
    lit = load.LoadParams.from_dict({"reading": "literal"})
    assert lit.reading == "literal" and lit.as_array()[load.I_SCALE] == 1.0
    assert load.LoadParams.from_dict(None) == load.LoadParams()
    with pytest.raises(ValueError, match="'zeta'"):
        load.LoadParams.from_dict({"zeta": 1})
    with pytest.raises(ValueError):
        load.LoadParams(type="quadratic")
    with pytest.raises(ValueError):
        load.LoadParams(reading="nominal")
    with pytest.raises(ValueError):
        load.LoadParams(z=-1.0)
