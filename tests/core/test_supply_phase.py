"""The balanced alpha-beta motor does not see the supply's switch-on phase.

Rotating the stator frame by phi maps the motor's equations with supply
phase 0 onto those with supply phase phi (the voltage vector, the three
flux vectors and the currents all rotate by phi; the torque, a cross
product, does not change).  The switch-on state (zero flux) is invariant
under the rotation, so every run switched on at another phase of the supply
has the same torque at every instant, whatever the shaft does: tuning on
"other supply switch-on phases" tunes on the same run (issue 22, item 5).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mrdrive_core.plant import motor

PHASES = (np.pi / 3.0, 4.0 * np.pi / 3.0, 2.0)


def _rotate(x, phi):
    """Each (alpha, beta) pair of the flux vector x rotated by phi."""
    c, s = np.cos(phi), np.sin(phi)
    out = np.empty_like(x)
    out[0::2] = c * x[0::2] - s * x[1::2]
    out[1::2] = s * x[0::2] + c * x[1::2]
    return out


@pytest.mark.parametrize("phi", PHASES)
def test_the_supply_phase_is_a_rotation_of_the_stator_frame(phi):
    """rhs(R x; phi) = R rhs(x; 0) and T_e(R x; phi) = T_e(x; 0), for any
    flux, time and speed (round-off only)."""
    p0 = motor.MotorParams()
    p1 = replace(p0, supply_phase_rad=phi)
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = rng.normal(0.0, 1.0, motor.N_STATES)
        t, w = float(rng.uniform(0.0, 1.0)), float(rng.uniform(-10.0, 160.0))
        d0, d1 = np.zeros(motor.N_STATES), np.zeros(motor.N_STATES)
        te0 = motor.motor_rhs_py(x, t, 0.0, w, p0.as_array(), d0)
        te1 = motor.motor_rhs_py(_rotate(x, phi), t, 0.0, w, p1.as_array(), d1)
        np.testing.assert_allclose(d1, _rotate(d0, phi), rtol=0.0,
                                   atol=1e-12 * max(1.0, np.max(np.abs(d0))))
        assert abs(te1 - te0) <= 1e-12 * max(1.0, abs(te0))


@pytest.mark.slow
def test_a_run_switched_on_at_another_supply_phase_is_the_same_run():
    """The plant (motor, line, dampers, tool) from standstill at supply
    phases 0 and PHASES: the motor torque and every segment torque agree to
    1e-10 N m (they are hundreds of N m), while another load phase moves
    them by far more (the check can fail)."""
    from mrdrive_core.model.rig import load_rig, with_parameters
    from mrdrive_core.plant import plant

    rig = load_rig("reverse")
    kp = np.array([1.0, 1.0])

    def run(**vals):
        r = with_parameters(rig, vals) if vals else rig
        tr = plant.simulate(r, duration_s=0.2, controller=lambda s: kp)
        return np.asarray(tr.motor_torque), np.asarray(tr.segment_torques)

    te0, ts0 = run()
    assert np.max(np.abs(ts0)) > 100.0
    for phi in PHASES:
        te, ts = run(**{"motor.supply_phase_rad": float(phi)})
        assert np.max(np.abs(te - te0)) <= 1e-10
        assert np.max(np.abs(ts - ts0)) <= 1e-10
    _, ts_load = run(**{"load.phase_rad": 1.0})
    assert np.max(np.abs(ts_load - ts0)) > 1.0
