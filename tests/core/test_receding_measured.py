"""Mode receding from what a rig measures (issue 22, item 2): the tool's
index mark (``sensing.tool_index``) sits at the zero of eq. 12's steps; the
published tool angle counts from it; the law measures the load phase from
it and, replaying its model observer from the switch-on, then starts its
horizons from the plant's own state."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from mrdrive_core.model.rig import load_rig, rig_from_dict
from mrdrive_core.model.sensing import tool_index_angle
from mrdrive_core.optimal import receding, receding_mode
from mrdrive_core.plant import plant as P
from mrdrive_core.plant.load import LoadParams

#: a load phase whose index mark (k = 2) is passed 0.298 rad after the start
PHASE = 2.0 * (2.0 * math.pi - 0.3)


def variant(phase=PHASE, err=0.0, **sensing):
    r = load_rig("nominal")
    d = copy.deepcopy(r.data)
    d.setdefault("load", {})["phase_rad"] = phase
    d["sensing"] = dict(sensing, tool_index=True, tool_index_error_rad=err)
    return rig_from_dict(d, source=r.source + " (test variant)")


@pytest.mark.parametrize("phase,err", [(0.0, 0.0), (1.9, 0.0), (PHASE, 0.0), (1.9, 0.17)])
def test_the_index_mark_is_at_the_zero_of_the_steps(phase, err):
    """k theta* + phase = k err (mod 2 pi), theta* in (0, 2 pi]."""
    lp = LoadParams.from_rig(variant(phase, err))
    th = tool_index_angle(lp, err)
    assert 0.0 < th <= 2.0 * math.pi
    r = (lp.k * th + phase - lp.k * err) % (2.0 * math.pi)
    assert min(r, 2.0 * math.pi - r) < 1e-9


@pytest.mark.parametrize("sensing", [{}, {"model": "rig", "encoder_lines": 2048}])
def test_the_published_tool_angle_counts_from_the_mark(sensing):
    """NaN until the tool passes theta*, then its angle minus theta* (ideal:
    exact; rig sensing: whole counts from the mark's count); the other
    sensors' angles as without the index."""
    rig = variant(**sensing)
    plant = P.Plant(rig)
    tr = P.simulate(rig, duration_s=0.12, controller=lambda s: None, control_period_s=1e-3,
                    plant=plant, measured=True)
    names = list(tr.sensor_names)
    ang = np.asarray(tr.sensor_angles)[:, names.index("tool")]
    th = tool_index_angle(LoadParams.from_rig(rig), 0.0)
    seen = np.isfinite(ang)
    assert not seen[0] and seen[-1]
    first = int(np.argmax(seen))
    assert np.all(seen[first:])
    if sensing:
        cpr = rig.sensing.counts_per_rev
        n = ang[first:] * cpr / (2 * math.pi)
        np.testing.assert_allclose(n, np.round(n), atol=1e-6)
        assert ang[first] >= 0.0
        other = np.asarray(tr.sensor_angles)[:, names.index("motor")]
        assert np.all(np.isfinite(other))
    else:
        assert ang[first] >= 0.0 and ang[first] < 0.05
        assert np.all(np.isnan(np.asarray(tr.sensor_angles)[:, names.index("motor")]))


def measured_controller(rig, decision: str, settings):
    """The causal receding law on the measured phase: today's (``full``) or a
    fast decision of ``horizon_fast`` (shared with test_receding_gaps)."""
    from mrdrive_core.optimal import horizon_fast

    if decision == "full":
        return receding.CausalLaw(rig, settings, 1.0, observer="model", phase="measured")
    return horizon_fast.make_controller(rig, decision, settings, r_off=1.0,
                                        phase="measured", changes=False)


@pytest.mark.parametrize("decision", ["full", "reduced-rti-motor-prep"])
def test_the_law_measures_the_phase_and_then_starts_from_the_plant_state(decision):
    """Phase "measured": before the mark the model runs the mean load; at the
    mark it measures the rig's phase (to the integrated speed's accuracy)
    and replays: from then on the state its horizons start from is the
    plant's (the innovation at round-off, as with the phase given).  Alike
    for today's decision and a fast one (``horizon_fast``: its reduced
    horizon model is switched to the measured phase too)."""
    from mrdrive_core.optimal import horizon_fast

    rig = variant()
    s = receding.RecedingSettings(horizon=2, max_iter=1)
    plant = P.Plant(rig)
    ctrl = measured_controller(rig, decision, s)
    if decision != "full":
        assert isinstance(ctrl.law.model, horizon_fast.ReducedHorizonModel)
        # planned before the switch-on on the mean load (type "proportional")
        assert ctrl.law.stats["prepare_cpu_s"] > 0.0
    seen = []
    source = ctrl.law.source

    def spy(sample, law):
        y, t = source(sample, law)
        seen.append((t, y, plant.state))
        return y, t

    ctrl.law.source = spy
    P.simulate(rig, duration_s=0.1, controller=ctrl, control_period_s=1e-3, plant=plant)
    est = ctrl.est
    assert est.index_t is not None and est.index_t < 0.1
    err = (est.phase_rad - PHASE + math.pi) % (2 * math.pi) - math.pi
    assert abs(err) < 1e-3
    n, nd, ne = plant.n, plant.nd, plant.ne
    m = 2 * n + 2 * nd + ne
    before = [np.max(np.abs(y[n:2 * n] - yt[n:2 * n])) for t, y, yt in seen
              if t < est.index_t - 0.02]
    after = [(y[:m], yt[:m]) for t, y, yt in seen if t > est.index_t]
    assert after and max(before) > 1e-6
    for y, yt in after:
        np.testing.assert_allclose(y, yt, rtol=1e-4, atol=1e-4)
    # the horizon model runs the measured step load too, and only its
    assert ctrl.law.model._P0.pl[6] == pytest.approx(est.phase_rad)
    assert ctrl.law.model._P0.pl[0] == est.plant.params.pl[0] == 0.0
    assert any(a is ctrl.law.model._P0.pl for a in est.linked) and len(est.linked) == 1


def test_a_fast_decision_plans_on_the_mean_load_before_the_mark():
    """Phase "measured" with a fast decision: until the index mark its
    horizon model's load is eq. 12's mean (type "proportional", M_n m(z)),
    not the rig's step load; phase "given" keeps the rig's steps."""
    from mrdrive_core.optimal import horizon_fast
    from mrdrive_core.plant.load import LOAD_TYPES, mean_factor

    rig = variant()
    s = receding.RecedingSettings(horizon=2, max_iter=1)
    pl0 = LoadParams.from_rig(rig).as_array()
    for phase, kind in (("measured", "proportional"), ("given", "step")):
        ctrl = horizon_fast.make_controller(rig, "reduced-rti", s, r_off=1.0, phase=phase,
                                            changes=False)
        pl = ctrl.law.model._P0.pl
        assert int(pl[0]) == LOAD_TYPES.index(kind)
        if kind == "proportional":
            assert pl[1] == pytest.approx(pl0[1] * mean_factor(float(pl0[3])) * pl0[5])
        else:
            np.testing.assert_array_equal(pl, pl0)


def test_receding_law_params_are_checked():
    """A bad law parameter names the field."""
    with pytest.raises(ValueError, match="law_params.horizon"):
        receding_mode.Receding(horizon=0)
    with pytest.raises(ValueError, match="law_params.phase"):
        receding_mode.Receding(phase="guessed")
    with pytest.raises(ValueError, match="law_params.delay_s"):
        receding_mode.Receding(horizon=4, delay_s=0.02).settings(0.005)


@pytest.mark.parametrize("sensing,needle", [
    ({"tool_index": "yes"}, "sensing.tool_index: must be true or false"),
    ({"tool_index": True, "tool_index_error_rad": 4.0}, "sensing.tool_index_error_rad"),
    ({"model": "rig", "encoders": ["motor"], "tool_index": True},
     "sensing.tool_index: needs an encoder on the tool"),
])
def test_a_bad_index_setting_names_the_field(sensing, needle):
    from mrdrive_core.model.rig import RigError

    d = copy.deepcopy(load_rig("nominal").data)
    d["sensing"] = sensing
    with pytest.raises(RigError, match=needle):
        rig_from_dict(d, source="test")


@pytest.mark.parametrize("lines", [2048, 500])
def test_with_encoders_the_tool_angle_is_the_summed_counts_and_the_phase_exact(lines):
    """Rig sensing: the tool's published speed is a count difference over
    the period, so the observer's integral of it is the quantised angle
    2 pi c / (4 lines) of the plant's tool angle exactly (closed form:
    ``encoder_count`` of the true angle), not the trapezoid (which lags by
    about omega T / 2); the mark's angle is then its count's plus half a
    count, and the phase read is within k pi / (4 lines) of the rig's."""
    from mrdrive_core.model.sensing import count_angle, encoder_count

    rig = variant(model="rig", encoder_lines=lines)
    est = receding.CausalState(rig, 1e-3, observer="model", phase="measured")
    assert est.count_speeds
    plant = P.Plant(rig)

    it = list(plant.schema.sensor_names).index("tool")
    ct = np.asarray(plant.params.Cs[it], float)
    angles = []

    def controller(sample):
        est.update(sample)
        angles.append((est.theta_tool, float(ct @ plant.state[:plant.n])))
        est.advance(None)
        return None

    P.simulate(rig, duration_s=0.08, controller=controller, control_period_s=1e-3,
               plant=plant)
    got = np.array([a for a, _ in angles])
    want = count_angle(encoder_count(np.array([b for _, b in angles]), lines), lines)
    assert np.max(np.abs(want)) > 0.25          # the tool has turned past the mark
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    lp = LoadParams.from_rig(rig)
    th = tool_index_angle(lp, 0.0)
    q = 2.0 * math.pi / (4 * lines)
    mark = float(count_angle(encoder_count(th, lines), lines)) + 0.5 * q
    assert est.phase_rad == pytest.approx((-lp.k * mark) % (2 * math.pi), abs=1e-9)
    err = (est.phase_rad - PHASE + math.pi) % (2 * math.pi) - math.pi
    assert abs(err) <= lp.k * 0.5 * q + 1e-9


def test_with_ideal_speeds_the_tool_angle_is_the_trapezoid():
    """Ideal sensing (the speed at the instant): the trapezoid, as before."""
    est = receding.CausalState(variant(), 1e-3, observer="model", phase="measured")
    assert not est.count_speeds and est._half_count == 0.0
    assert est._tool_angle_step(1.0, 3.0, 0.5) == pytest.approx(1.0)
