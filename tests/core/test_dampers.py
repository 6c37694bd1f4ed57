"""MR rotary dampers (eqs. 6-7): bank, torque law, ring equation, lag."""
from types import SimpleNamespace

import numpy as np
import pytest

from mrdrive_core.plant.dampers import DamperBank, damper_torque, lag_step_response
from mrdrive_core.plant.plant import Plant
from tests.core._plant_fixtures import bank, const_motor, lumped_line, viscous_load


def _dev(**kw):
    d = dict(name="d", x_m=0.1, ring_inertia_kgm2=0.008, k_min=0.02, k_max=4.0,
             lag_s=0.005, yield_torque_nm=0.0)
    d.update(kw)
    return SimpleNamespace(**d)


def test_bank_from_dampers_and_clip():
    b = DamperBank.from_dampers([_dev(name="a"), _dev(name="b", k_max=2.0)])
    assert b.names == ("a", "b") and b.n == 2
    np.testing.assert_allclose(b.clip([10.0, 10.0]), [4.0, 2.0])
    np.testing.assert_allclose(b.clip([-1.0, 1.0]), [0.02, 1.0])
    np.testing.assert_allclose(b.clip(1.5), [1.5, 1.5])


@pytest.mark.parametrize("bad", [dict(ring_inertia_kgm2=0.0), dict(k_min=-1.0),
                                 dict(k_max=0.01), dict(lag_s=-1e-3),
                                 dict(yield_torque_nm=-1.0)])
def test_bank_rejects_unphysical(bad):
    with pytest.raises(ValueError):
        DamperBank.from_dampers([_dev(**bad)])


def test_damper_torque_law():
    # eq. 6: opposes the relative speed, linear in k
    assert damper_torque(2.0, 3.0) == pytest.approx(-6.0)
    assert damper_torque(2.0, -3.0) == pytest.approx(6.0)
    # Bingham part scales with k / k_max and saturates at the yield torque
    t = damper_torque(2.0, 100.0, yield_torque=1.0, k_max=4.0, omega_eps=0.05)
    assert t == pytest.approx(-(200.0 + 0.5), rel=1e-9)
    assert damper_torque(0.0, 5.0, yield_torque=1.0, k_max=4.0) == 0.0


def _ring_plant(k_max, lag=0.0, I_shaft=0.1, J=0.01, ty=0.0, kernel="numba"):
    # one free rigid disk (no spring), one damper, no supply, no load
    line = lumped_line([I_shaft], [], damper_nodes=(0,))
    return Plant(None, line=line, dampers=bank(1, ring_inertia=J, k_max=k_max, lag_s=lag,
                                               yield_torque=ty),
                 motor=const_motor(0.0), load=viscous_load(0.0), supply=False,
                 kernel=kernel)


@pytest.mark.slow
@pytest.mark.parametrize("kernel", ["numba", "numpy"])
def test_ring_relative_speed_decays_in_closed_form(kernel):
    # shaft (two disks, rigid mode only) at w0, ring at rest: eq. 7 + reaction
    # gives d(rel)/dt = -k (1/I + 1/J) rel, total momentum conserved.
    I, J, k = 0.1, 0.01, 0.5
    p = _ring_plant(k_max=k, I_shaft=I, J=J, kernel=kernel)
    w0 = 10.0
    p.set_state(qdot=[w0])
    p.advance(0.02, [k])
    s = p.sample()
    rel = w0 * np.exp(-k * (1.0 / I + 1.0 / J) * 0.02)
    w_shaft = s.sensor_speeds[0]
    assert w_shaft - s.ring_speeds[0] == pytest.approx(rel, rel=1e-8)
    assert I * w_shaft + J * s.ring_speeds[0] == pytest.approx(I * w0, rel=1e-12)
    # dissipated energy = loss of kinetic energy
    e = p.energy()
    assert e["damper_dissipated"] == pytest.approx(0.5 * I * w0 ** 2 - e["stored"], rel=1e-9)


def test_ring_untouched_when_k_zero_and_locked_when_k_huge():
    p = _ring_plant(k_max=1.0)
    p.set_state(qdot=[10.0], ring_speeds=[3.0])
    p.advance(0.1, None)                      # off: k = 0 exactly
    s = p.sample()
    assert s.ring_speeds[0] == 3.0
    np.testing.assert_allclose(s.sensor_speeds, 10.0, rtol=1e-12)
    assert s.damper_torques[0] == 0.0
    big = _ring_plant(k_max=1e3)              # J/k = 1e-5 s: locked
    big.set_state(qdot=[10.0], ring_speeds=[0.0])
    big.advance(0.05, [1e3])
    s = big.sample()
    w_lock = 0.1 * 10.0 / (0.1 + 0.01)        # momentum shared
    assert s.ring_speeds[0] == pytest.approx(w_lock, rel=1e-9)
    assert s.sensor_speeds[0] == pytest.approx(w_lock, rel=1e-9)


def test_off_is_zero_even_with_positive_kmin():
    line = lumped_line([0.05, 0.05], [1e3], damper_nodes=(0,))
    p = Plant(None, line=line, dampers=bank(1, k_min=0.5, k_max=2.0), motor=const_motor(0.0),
              load=viscous_load(0.0), supply=False)
    p.advance(0.01, None)
    assert p.sample().k_effective[0] == 0.0
    p.advance(0.01, [0.0])                    # a controller command is clipped
    assert p.sample().k_effective[0] == 0.5


@pytest.mark.parametrize("kernel", ["numba", "numpy"])
def test_lag_step_response(kernel):
    lag = 4e-3
    p = _ring_plant(k_max=2.0, lag=lag, kernel=kernel)
    ts, ks = [], []
    for _ in range(20):
        p.advance(1e-3, [2.0])
        ts.append(p.t)
        ks.append(p.sample().k_effective[0])
    np.testing.assert_allclose(np.array(ks) / 2.0, lag_step_response(np.array(ts), lag),
                               rtol=0, atol=1e-8)
    # and back down after the command drops
    p.advance(0.02, [0.0])
    k_end = 2.0 * (1.0 - np.exp(-0.02 / lag)) * np.exp(-0.02 / lag)
    assert p.sample().k_effective[0] == pytest.approx(k_end, abs=1e-8)
