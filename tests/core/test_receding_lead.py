"""Mode receding's lead (``lead_s``, ``receding.CausalLaw.set_lead``): a
transport delay shorter than one actuator lag planned by prediction (issue
22 item 4: a realtime graph's commands reach the plant a few ms after their
state).  Each decision is made ``lead_s`` before its instant from the model
observer's state predicted over ``lead_s`` with the command acting, and the
observer runs with a returned command only ``lead_s`` after its state."""
from __future__ import annotations

import numpy as np
import pytest

from mrdrive_core.experiments.feedback_study import Degraded
from mrdrive_core.model.rig import load_rig
from mrdrive_core.optimal import horizon_fast, receding
from mrdrive_core.plant import plant as P
from tests.core.test_receding_cases import _Schedule   # a k jumping every 7 ms

LEAD = 3          # control periods (3 ms at 1 ms)


@pytest.fixture(scope="module")
def rig():
    return load_rig("nominal")


def _law(rig, lead_periods=0, horizon=4):
    s = receding.RecedingSettings(horizon=horizon, max_iter=1, past_s=0.25)
    law = horizon_fast.make_controller(rig, "compiled-rti-prep", s, period_s=1e-3,
                                       r_off=1.0, changes=False)
    if lead_periods:
        law.set_lead(lead_periods * 1e-3)
    return law


def test_the_prediction_is_the_plants_state_when_its_commands_come_that_late(rig):
    """With the plant's commands held ``lead_s`` longer (a transport delay)
    and the rig's own model, the state each decision starts from, predicted
    ``lead_s`` ahead, is the plant's state at that time (the model observer
    is exact here: the innovation stays at round-off), and each decision's
    command acts from its planned instant."""
    law = _law(rig, LEAD)
    plant = P.Plant(rig)
    truth, starts = {}, []
    source = law.law.source

    def recorded(sample, rh):
        y, t0 = source(sample, rh)
        starts.append((t0, y.copy()))
        return y, t0

    law.law.source = recorded
    kmin = np.array([d.k_min for d in rig.dampers], float)
    delayed = Degraded(law, None, LEAD, k0=kmin)

    def controller(sample):
        truth[round(float(sample.t) * 1e3)] = plant.state
        return delayed(sample)

    P.simulate(rig, duration_s=0.03, controller=controller, control_period_s=1e-3, plant=plant)
    assert len(starts) >= 5
    decided = [round(t0 * 1e3) for t0, _ in starts]
    # the first decision (t = 0) plans from t = lead, the next from each instant
    assert decided[0] == LEAD
    assert decided[1:] == [5 * (i + 1) for i in range(len(decided) - 1)]
    checked = 0
    for t0, y in starts:
        want = truth.get(round(t0 * 1e3))
        if want is None:             # planned past the run's end
            continue
        np.testing.assert_allclose(y, want, rtol=1e-9, atol=1e-12 * np.max(np.abs(want)))
        checked += 1
    assert checked >= 5


def test_the_lead_declares_and_schedules(rig):
    """A decision is made ``lead_s`` before each 5 ms instant; its command is
    planned for the instant (``t_applies``, the delay the controller
    declares); no lead: the decisions at the instants, as before."""
    for lead, first in ((0, 5), (LEAD, 5 - LEAD)):
        law = _law(rig, lead)
        seen = []

        def controller(sample, law=law):
            k = law(sample)
            seen.append((round(float(sample.t) * 1e3), round(law.t_applies * 1e3)))
            return k

        P.simulate(rig, duration_s=0.012, controller=controller, control_period_s=1e-3)
        decisions = sorted({a for _, a in seen})
        assert decisions[:3] == [lead, 5, 10]
        assert seen[first] == (first, 5)


@pytest.mark.parametrize("lead_s,why", [(0.0025, "whole control periods"),
                                         (0.005, "less than the actuator lag"),
                                         (-0.001, ">= 0")])
def test_a_bad_lead_is_refused(rig, lead_s, why):
    law = _law(rig)
    with pytest.raises(ValueError, match=why):
        law.set_lead(lead_s)


def test_an_estimated_lead_is_not_combined_with_whole_lag_delays(rig):
    s = receding.RecedingSettings(horizon=4, max_iter=1, delay_intervals=1)
    law = horizon_fast.make_controller(rig, "compiled-rti-prep", s, r_off=1.0, changes=False)
    with pytest.raises(ValueError, match="delay_s"):
        law.set_lead(0.0, estimate=True)
    law.set_lead(0.002)                 # a fixed lead on top of whole lags is allowed


def test_the_lead_needs_the_model_observer(rig):
    law = receding.make_controller(rig, receding.RecedingSettings(horizon=4, max_iter=1),
                                   observer="kalman", r_off=1.0)
    with pytest.raises(ValueError, match="observer 'model'"):
        law.set_lead(0.003)


def test_the_mode_takes_lead_s():
    from mrdrive_core.optimal import receding_mode

    with pytest.raises(ValueError, match="law_params.lead_s"):
        receding_mode.Receding(lead_s=-1.0)
    assert receding_mode.Receding(lead_s=0.003).lead_s == 0.003
    with pytest.raises(ValueError, match="law_params.estimate_lead"):
        receding_mode.Receding(estimate_lead="yes")


@pytest.mark.parametrize("delay_ms,every", [(0, 1), (2, 1), (3, 1), (4, 1), (7, 1), (3, 2)])
def test_the_online_delay_finds_the_plants_delay(rig, delay_ms, every):
    """``OnlineDelay`` (recursive, from the states' slips and ring speeds and
    the commands returned) finds the plant's extra delay in whole periods
    within the first 0.1 s, also from every ``every``-th state only (the
    states a controller answering the newest of a backlog sees)."""
    from mrdrive_core.plant.sensing import measured_slip

    sched = _Schedule(rig)
    est = receding.OnlineDelay(rig.dampers, 1e-3, 10)
    names = [d.name for d in rig.dampers]
    got = []

    def law(sample):
        k = sched(sample)
        n = round(float(sample.t) * 1e3)
        if n % every == 0:
            est.update(n, measured_slip(sample, names), np.asarray(sample.ring_speeds, float))
            got.append(est.estimate())
        est.command(n, k)
        return k

    kmin = np.array([d.k_min for d in rig.dampers])
    ctrl = Degraded(law, None, delay_ms, k0=kmin) if delay_ms else law
    P.simulate(rig, duration_s=0.1, controller=ctrl, control_period_s=1e-3)
    assert got[-1] == delay_ms
    assert got[:5] == [None] * 5            # not before it settled (10 ms)
    settled = [g for g in got if g is not None]
    assert settled[len(settled) // 2:] == [delay_ms] * (len(settled) - len(settled) // 2)


def test_the_lead_follows_the_estimate(rig):
    """``set_lead(estimate=True)``: with the plant's commands 3 periods late,
    the lead is 3 periods once the estimate settled."""
    law = _law(rig)
    law.set_lead(0.0, estimate=True)
    kmin = np.array([d.k_min for d in rig.dampers], float)
    P.simulate(rig, duration_s=0.06, controller=Degraded(law, None, LEAD, k0=kmin),
               control_period_s=1e-3)
    assert law.lead_periods == LEAD
