"""The receding-horizon law: its horizon model from a mid-run state against
the plant continuing from it (the supply's time shift), its first decision
from standstill against the offline optimiser on the same horizon, the
local measure against the limit's, and the device range of its commands."""
from __future__ import annotations

import numpy as np
import pytest

from mrdrive_core.optimal import limit, receding, receding_mode
from mrdrive_core.model.rig import load_rig
from mrdrive_core.plant import plant as P

TAU = 0.005


@pytest.fixture(scope="module")
def rig():
    return load_rig("nominal")


def test_horizon_model_from_a_mid_run_state_is_the_plant(rig):
    """From the plant's state at t = 37.5 ms (motor running, k_eff lagging),
    the model's torques over 3 intervals equal the plant's continuing with
    the same commands (the supply's phase advanced by omega_s t0)."""
    H = 3
    m = receding.HorizonModel(rig, H, TAU)
    p = P.Plant(rig)
    p.dt = m.sens.dt
    p.advance(0.0375, [4.0, 1.0])
    y0, t0 = p.state, p.t
    K = np.array([[0.5, 9.0], [10.0, 0.02], [2.0, 3.0]])
    T = m.torques(y0, t0, K)
    rec = P.Recording(p.schema, H * m.rows_per_interval, m.sens.rec_every)
    for k in K:
        p.advance(TAU, k, record=rec)
    Tp = rec.trace().segment_torques
    scale = np.max(np.abs(Tp))
    assert scale > 1.0
    np.testing.assert_allclose(T[1:], Tp, rtol=0, atol=1e-9 * scale)


def test_first_decision_is_the_offline_optimum_of_the_same_horizon(rig):
    """From standstill with no past, the local measure is the limit's
    measure of the H-interval run (squared), and the converged first
    decision is the offline optimiser's first interval."""
    H = 3
    dur = H * TAU
    prob = limit.LimitProblem(rig, limit.LimitSettings(duration_s=dur, window_s=dur,
                                                       starts=()))
    s = receding.RecedingSettings(horizon=H, max_iter=200, window_s=dur)
    plant = P.Plant(rig)
    law = receding.RecedingLaw(rig, s, receding.OracleState(plant), prob.r_off)
    K0 = np.tile(np.sqrt(prob.k_min * prob.k_max), (H, 1))
    T = law.model.torques(plant.state, 0.0, K0)
    J, _ = law.measure.value_grad(T[:1], T[1:], 0)
    assert J == pytest.approx(prob.value(prob.to_u(K0)) ** 2, rel=1e-9)
    off = limit.optimise(prob, K0, max_iter=200)
    K, _, J_rh, _ = law.decide(plant.state, 0.0)
    assert np.sqrt(J_rh) == pytest.approx(off["objective"], rel=1e-5)
    np.testing.assert_allclose(K[0], off["K"][0], rtol=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("observer", ["oracle", "kalman", "model"])
def test_commands_stay_in_the_device_range(rig, observer):
    """Every command of a short run (oracle and both causal estimates) is
    inside [k_min, k_max]; the model observer on the exact model tracks the
    plant's state to round-off."""
    s = receding.RecedingSettings(horizon=3, max_iter=2)
    if observer == "oracle":
        tr, _ = receding.run_oracle(rig, s, duration_s=0.03)
    else:
        tr, _ = receding.run_causal(rig, s, duration_s=0.03, observer=observer)
    k = np.asarray(tr.k_command)[1:]
    lo = np.array([d.k_min for d in rig.dampers])
    hi = np.array([d.k_max for d in rig.dampers])
    assert np.all(k >= lo - 1e-12) and np.all(k <= hi + 1e-12)
    assert np.all(np.isfinite(tr.segment_torques))


def test_model_observer_tracks_the_plant_on_the_exact_model(rig):
    """Observer "model" with the exact model: the state the law starts from
    equals the plant's (the innovation stays at round-off)."""
    s = receding.RecedingSettings(horizon=2, max_iter=1)
    plant = P.Plant(rig)
    ctrl = receding.CausalLaw(rig, s, 1.0, observer="model")
    seen = []
    source = ctrl.law.source

    def spy(sample, law):
        y, t = source(sample, law)
        seen.append((y, plant.state))
        return y, t

    ctrl.law.source = spy
    P.simulate(rig, duration_s=0.03, controller=ctrl, control_period_s=1e-3, plant=plant)
    n = plant.n
    for y, yt in seen:
        np.testing.assert_allclose(y[:2 * n + 2 * plant.nd + plant.ne],
                                   yt[:2 * n + 2 * plant.nd + plant.ne],
                                   rtol=1e-7, atol=1e-9)


@pytest.mark.slow
def test_mode_receding_runs_through_run_mode(rig):
    """``closed_loop.run_mode(rig, "receding")``: the registry's law (the
    causal law, model observer, the default horizon) through control's one
    command path (a trusted LawRunner, as the controller node runs it),
    commands inside the range."""
    from mrdrive_core.control import plugin, registry
    from mrdrive_core.experiments import closed_loop

    tr, ctrl = closed_loop.run_mode(rig, "receding", duration_s=0.02)
    assert registry.LAWS["receding"] == "mrdrive_core.optimal.receding_mode:Receding"
    assert isinstance(ctrl, plugin.LawController) and ctrl.runner.trusted
    assert isinstance(ctrl.law, receding_mode.Receding)
    assert isinstance(ctrl.law.law, receding.CausalLaw)
    assert ctrl.law.law.law.model.H == receding.DEFAULT_SETTINGS.horizon
    k = np.asarray(tr.k_command)[1:]
    lo = np.array([d.k_min for d in rig.dampers])
    hi = np.array([d.k_max for d in rig.dampers])
    assert np.all(k >= lo - 1e-12) and np.all(k <= hi + 1e-12)


def test_known_delay_plans_after_the_commands_in_flight(rig):
    """delay_intervals = 1 behind a one-interval transport delay: the
    command the law's estimate runs with over each interval is the one the
    plant holds, and the first one is k_min (nothing sent yet)."""
    from mrdrive_core.experiments.feedback_study import Degraded

    s = receding.RecedingSettings(horizon=3, max_iter=2, delay_intervals=1)
    law = receding.CausalLaw(rig, s, 1.0, observer="model")
    applied = []
    advance = law.est.advance

    def spy(k):             # the command the estimate runs with, every 1 ms
        applied.append(np.array(k, float))
        advance(k)

    law.est.advance = spy
    kmin = np.array([d.k_min for d in rig.dampers])
    ctrl = Degraded(law, None, law.every, k0=kmin)
    tr = P.simulate(rig, duration_s=0.03, controller=ctrl, control_period_s=1e-3)
    held = np.asarray(tr.k_command)
    np.testing.assert_allclose(applied[0], kmin)
    assert len(applied) == 30
    for c, k in enumerate(applied):       # rows at 2 kHz: call c holds rows 2c+1, 2c+2
        np.testing.assert_allclose(held[2 * c + 1], k, rtol=1e-12)
