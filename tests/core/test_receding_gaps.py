"""Mode receding's law when states are left out (issue 22 item 4, the
realtime graph: a plant that skips states, a controller that answers only
the newest of a backlog): the model observer propagates over the time that
passed, a decision is made at the first state at or after its instant, the
past rows stay on the time grid, and the command declares the delay it was
planned for."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from mrdrive_core.model.rig import load_rig, rig_from_dict
from mrdrive_core.optimal import receding, receding_mode
from mrdrive_core.plant import plant as P

#: a load phase whose index mark is passed 0.298 rad after the start
PHASE = 2.0 * (2.0 * math.pi - 0.3)
TAU_PERIODS = 5       # the actuator lag in control periods (5 ms at 1 ms)


def _rig():
    r = load_rig("nominal")
    d = copy.deepcopy(r.data)
    d.setdefault("load", {})["phase_rad"] = PHASE
    d["sensing"] = {"tool_index": True}
    return rig_from_dict(d, source=r.source + " (test variant)")


def _kept(n: int) -> bool:
    """The states the law is given: 3 of every 7 (gaps of 1 to 4 periods;
    decision instants n = 0 mod 5 are sometimes left out)."""
    return n % 7 in (0, 3, 4)


class LeftOut:
    """The law given only the kept states; the plant holds the last k
    otherwise (what a device does between two applied commands)."""

    def __init__(self, ctrl, plant):
        self.ctrl, self.plant = ctrl, plant
        self.k = None
        self.seen = []        # (t, the state the horizon starts from, the plant's)
        self.decided = []     # times of the decisions [s]
        self.rows_at = []     # (t, past rows at the decision)
        source = ctrl.law.source

        def spy(sample, law):
            y, t = source(sample, law)
            self.seen.append((t, y, plant.state))
            self.decided.append(t)
            return y, t

        decide = ctrl.law.decide

        def decide_spy(y, t0):     # after the past rows were brought up to t0
            self.rows_at.append((t0, len(ctrl.law.rows)))
            return decide(y, t0)

        ctrl.law.source = spy
        ctrl.law.decide = decide_spy

    def __call__(self, sample):
        n = int(round(sample.t / 1e-3))
        if _kept(n):
            self.k = self.ctrl(sample)
        return self.k


@pytest.mark.parametrize("decision", ["full", "reduced-rti-motor-prep"])
def test_left_out_states_are_propagated_over_and_decided_after(decision):
    """With 4 of every 7 states left out: after the index mark the state the
    horizons start from is still the plant's (the observer propagated over
    each gap with the command held; without it the estimate falls a gap
    behind); a decision is made at the first kept state at or after each
    instant i tau and at no other; the past rows at a decision at t are the
    2 kHz rows 0 .. 2000 t (one per row period since the switch-on)."""
    from tests.core.test_receding_measured import measured_controller

    rig = _rig()
    s = receding.RecedingSettings(horizon=2, max_iter=1)
    plant = P.Plant(rig)
    ctrl = measured_controller(rig, decision, s)
    run = LeftOut(ctrl, plant)
    duration = 0.1
    P.simulate(rig, duration_s=duration, controller=run, control_period_s=1e-3, plant=plant)
    est = ctrl.est
    assert est.gaps > 0 and est.index_t is not None and est.index_t < duration
    # decisions: the first kept state at or after every instant
    kept = [n for n in range(int(round(duration / 1e-3)) + 1) if _kept(n)]
    want = sorted({min(m for m in kept if m >= i) for i in range(0, kept[-1] + 1, TAU_PERIODS)
                   if any(m >= i for m in kept)})
    got = [int(round(t / 1e-3)) for t in run.decided]
    assert got == want
    assert ctrl.law.late_decisions > 0
    # the past rows follow the time grid (row 0 at t = 0, 2 kHz)
    for t, n_rows in run.rows_at[1:]:
        assert n_rows == int(round(t * 2000.0)) + 1
    # the horizons start from the plant's state once the phase is known
    n, nd, ne = plant.n, plant.nd, plant.ne
    m = 2 * n + 2 * nd + ne
    after = [(y[:m], yt[:m]) for t, y, yt in run.seen if t > est.index_t]
    assert len(after) >= 5
    # (to 2 %: the tool's angle, hence the measured phase, is integrated
    # over the gaps by the trapezoid; one gap not propagated over leaves the
    # rigid-body angle 20 rad/s x 3 ms = 0.06 rad, 12 %, behind)
    for y, yt in after:
        np.testing.assert_allclose(y, yt, rtol=2e-2, atol=2e-3)


def test_without_gaps_the_decisions_are_every_tau():
    """Every state given (batch, lockstep): a decision every ``every`` calls
    from t = 0, none late, no gap (the bit-for-bit path)."""
    rig = _rig()
    s = receding.RecedingSettings(horizon=2, max_iter=1)
    ctrl = receding.CausalLaw(rig, s, 1.0, observer="model", phase="measured")
    calls = []
    law = ctrl.law
    source = law.source
    law.source = lambda sample, lw: (calls.append(sample.t), source(sample, lw))[1]
    P.simulate(rig, duration_s=0.03, controller=ctrl, control_period_s=1e-3)
    assert [int(round(t / 1e-3)) for t in calls] == list(range(0, 30, TAU_PERIODS))
    assert law.late_decisions == 0 and ctrl.est.gaps == 0


def test_the_receding_mode_declares_the_delay_it_plans_for():
    """``planned_delay_s``: with ``delay_s`` one lag the command returned at a
    decision is planned for one lag later, at the states after it for what
    is left of that lag, then 0 (it acts); the default lead ("auto": one lag
    less one period, 4 ms) plans each decision's command for its instant,
    4 ms after the state it answers (the first decision at t = 0, the next
    at 1 ms for the instant 5 ms), then what is left; with ``lead_s`` 0 and
    no ``delay_s``: always 0.  The mode answers the newest of a backlog
    (``answers_newest``)."""
    from mrdrive_core.control.controllers import control_setup, law_context

    rig = _rig()
    ctx = law_context(rig, control_setup(rig))
    for params, want in (({"delay_s": 0.005}, [5.0, 4.0, 3.0, 2.0, 1.0, 5.0]),
                         ({}, [4.0, 4.0, 3.0, 2.0, 1.0, 0.0]),
                         ({"lead_s": 0.0}, [0.0] * 6)):
        law = receding_mode.Receding(horizon=2, max_iter=1, decision="full", **params)
        law.start(ctx)
        assert law.answers_newest
        got = []
        plant = P.Plant(rig)

        def controller(sample):
            k = law.command(sample)
            got.append(law.planned_delay_s * 1e3)
            return k

        P.simulate(rig, duration_s=0.006, controller=controller, control_period_s=1e-3,
                   plant=plant)
        np.testing.assert_allclose(got, want, atol=1e-9)


@pytest.mark.parametrize("decision", ["full", "compiled-rti-prep"])
def test_warm_up_leaves_the_law_as_started(decision):
    """``warm_up`` (called by the controller node before the first state)
    decides once on a throwaway law: the run after it equals, bit for bit,
    the run of a law that was not warmed up (the batch runs do not)."""
    from mrdrive_core.control.controllers import control_setup, law_context

    rig = _rig()
    ctx = law_context(rig, control_setup(rig))
    traces = []
    for warm in (False, True):
        law = receding_mode.Receding(horizon=4, max_iter=1, decision=decision)
        law.start(ctx)
        if warm:
            law.warm_up()
        ks = []

        def controller(sample, law=law, ks=ks):
            ks.append(np.array(law.command(sample), float))
            return ks[-1]

        res = P.simulate(rig, duration_s=0.012, controller=controller, control_period_s=1e-3)
        traces.append((res.data, np.array(ks)))
    assert np.array_equal(traces[0][0], traces[1][0])
    assert np.array_equal(traces[0][1], traces[1][1])
