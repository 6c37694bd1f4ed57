"""Coupled plant: closed-form cases, kernels, energy, hybrid vs FEM."""
import dataclasses

import numpy as np
import pytest

from mrdrive_sim.core import plant as pl
from mrdrive_sim.core.plant import Plant, simulate
from tests.core._plant_fixtures import (bank, const_motor, dc_motor, lumped_line,
                                        viscous_load)


# ---------------------------------------------------------------------------
# closed-form lumped cases (stand-in physics with known answers)
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("kernel", ["numba", "numpy"])
def test_two_disk_step_torque_closed_form(kernel):
    # T0 applied at t = 0 to disk 1 of an undamped two-disk line from rest:
    # spring torque T(t) = T0 I2/(I1+I2) (1 - cos w t), w^2 = k (1/I1 + 1/I2)
    I1, I2, k, T0 = 0.02, 0.05, 4e3, 10.0
    line = lumped_line([I1, I2], [k])
    p = Plant(None, line=line, dampers=bank(0), motor=const_motor(T0),
              load=viscous_load(0.0), kernel=kernel, dt=2e-5)
    res = simulate(None, duration_s=0.1 if kernel == "numba" else 0.02, plant=p,
                   output_rate_hz=5000, dt=2e-5)
    w = np.sqrt(k * (1 / I1 + 1 / I2))
    T_exact = T0 * I2 / (I1 + I2) * (1 - np.cos(w * res.t))
    np.testing.assert_allclose(res.segment_torques[:, 0], T_exact, atol=1e-6 * T0)
    # rigid-body motion: mean speed = T0 t / (I1 + I2)
    wmean = (I1 * res.sensor_speeds[:, 0] + I2 * res.sensor_speeds[:, 1]) / (I1 + I2)
    np.testing.assert_allclose(wmean, T0 * res.t / (I1 + I2), rtol=1e-9, atol=1e-12)


def test_single_disk_viscous_load_closed_form():
    # I w' = T0 - c w  ->  w = T0/c (1 - exp(-c t / I))
    I, c, T0 = 0.1, 0.2, 2.0
    p = Plant(None, line=lumped_line([I], []), dampers=bank(0), motor=const_motor(T0),
              load=viscous_load(c))
    res = simulate(None, duration_s=1.0, plant=p, output_rate_hz=100)
    np.testing.assert_allclose(res.sensor_speeds[:, 0],
                               T0 / c * (1 - np.exp(-c * res.t / I)), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(res.retarding_torque, c * res.sensor_speeds[:, 0], rtol=1e-12)


def _lumped_damped_plant(kernel):
    line = lumped_line([0.02, 0.01, 0.06], [3e4, 1e4], [0.5, 0.2], damper_nodes=(1, 2))
    return Plant(None, line=line,
                 dampers=bank(2, ring_inertia=0.008, k_max=4.0, lag_s=5e-3, yield_torque=0.5),
                 motor=dc_motor(V=50.0), load=viscous_load(0.05), kernel=kernel)


def test_numba_and_numpy_kernels_agree_lumped():
    runs = {}
    for kern in ("numba", "numpy"):
        p = _lumped_damped_plant(kern)
        p.advance(0.01, [3.0, 1.0])
        p.advance(0.01, [0.5, 4.0])
        runs[kern] = (p.state, p.sample())
    np.testing.assert_allclose(runs["numba"][0], runs["numpy"][0], rtol=1e-10, atol=1e-10)
    a, b = runs["numba"][1], runs["numpy"][1]
    for f in ("segment_torques", "ring_speeds", "damper_torques", "k_effective"):
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=1e-10, atol=1e-10)


def test_energy_balances_lumped_with_supply():
    p = _lumped_damped_plant("numba")
    p.advance(0.05, [2.0, 2.0])
    e = p.energy()
    mech = e["motor_work"] - e["load_work"] - e["stored"] - e["passive_dissipated"] \
        - e["damper_dissipated"]
    elec = e["electrical_input"] - e["electrical_stored"] - e["electrical_losses"] \
        - e["motor_work"]
    assert abs(mech) < 1e-8 * e["motor_work"]
    assert abs(elec) < 1e-8 * e["electrical_input"]
    assert e["damper_dissipated"] > 0 and e["passive_dissipated"] > 0


def test_simulate_calls_controller_every_period_and_clips():
    calls = []

    def ctrl(s):
        calls.append(s.t)
        return [10.0, -1.0]

    p = _lumped_damped_plant("numba")
    res = simulate(None, duration_s=0.02, controller=ctrl, control_period_s=1e-3,
                   output_rate_hz=4000, plant=p)
    np.testing.assert_allclose(calls, np.arange(20) * 1e-3, atol=1e-12)
    np.testing.assert_allclose(res.t, np.arange(81) / 4000, atol=1e-12)
    np.testing.assert_allclose(res.k_command[1:], [[4.0, 0.0]] * 80)
    lag = 5e-3
    np.testing.assert_allclose(res.k_effective[:, 0], 4.0 * (1 - np.exp(-res.t / lag)),
                               atol=1e-8)
