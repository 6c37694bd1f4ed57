"""The robustness cases of mode receding (issue 22, item 7;
``experiments.receding_study.MEASURED_CASES``): each case builds, and the
plant and the law built for it differ in what the case claims and in
nothing else: the plant's delay against the law's, the law's model's
stiffness and damping against the plant's, the index, the encoders, the
actuator.  What differs is read from what was built (the line matrices,
the controller's queue, the law's settings), not from the case's spec."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mrdrive_core.experiments import receding_study as rs
from mrdrive_core.model.rig import load_rig
from mrdrive_core.plant import plant as P

pytestmark = pytest.mark.slow

TINY = {"horizon": 2, "max_iter": 1}


@pytest.fixture(scope="module")
def nominal():
    return load_rig("nominal")


@pytest.mark.parametrize("name", list(rs.MEASURED_CASES))
def test_each_case_changes_what_it_claims(nominal, name):
    case = rs.MEASURED_CASES[name]
    prig, lrig = rs.case_rigs(nominal, case, load_phase_rad=1.9)
    assert prig.data["load"]["phase_rad"] == lrig.data["load"]["phase_rad"] == 1.9
    lp, ll = P.Plant(prig).line, P.Plant(lrig).line
    # the law's model: K and C times the case's factors, the modes' shapes
    # kept (over the modes both keep: a softer model has one more below the
    # line's cut-off)
    n = min(lp.n, ll.n)
    assert n >= 11
    Kp, Cp, Mp = (np.asarray(getattr(lp, a))[:n, :n] for a in "KCM")
    Kl, Cl, Ml = (np.asarray(getattr(ll, a))[:n, :n] for a in "KCM")
    np.testing.assert_allclose(Kl, case.stiffness * Kp, rtol=1e-6, atol=1e-5 * np.abs(Kp).max())
    np.testing.assert_allclose(Cl, case.damping * Cp, rtol=1e-6, atol=1e-5 * np.abs(Cp).max())
    np.testing.assert_allclose(ll.omega[:n], math.sqrt(case.stiffness) * lp.omega[:n],
                               rtol=1e-6)
    np.testing.assert_allclose(Ml, Mp, rtol=1e-9, atol=1e-12)
    # the index: the plant's as claimed; the law assumes the mark at the steps' zero
    assert prig.sensing.tool_index == (case.index_error_rad is not None)
    assert lrig.sensing.tool_index == prig.sensing.tool_index
    if case.index_error_rad is not None:
        assert prig.sensing.tool_index_error_rad == case.index_error_rad
        assert lrig.sensing.tool_index_error_rad == 0.0
    # the encoders: the plant's and the law's alike (the law knows its instruments)
    for r in (prig, lrig):
        assert r.sensing.real == (case.encoder_lines is not None)
        if case.encoder_lines is not None:
            assert r.sensing.encoder_lines == case.encoder_lines
            assert "tool" in r.sensing.encoders
    # the actuator: the plant's; the law's model viscous with the plant's k range
    want = "bingham" if case.actuator == "bingham" else "viscous"
    assert [getattr(d, "model", "viscous") for d in prig.dampers] == [want] * 2
    assert [getattr(d, "model", "viscous") for d in lrig.dampers] == ["viscous"] * 2
    for a, b in zip(prig.dampers, lrig.dampers):
        assert (a.k_min, a.k_max, a.lag_s) == (b.k_min, b.k_max, b.lag_s)


def test_the_bingham_plant_yields_and_its_law_model_does_not(nominal):
    """The Bingham case's plant has the drum's yield torque, the law's model none."""
    prig, lrig = rs.case_rigs(nominal, rs.MEASURED_CASES["bingham actuator"])
    assert np.all(P.Plant(prig).bank.bingham)
    assert not np.any(P.Plant(lrig).bank.bingham)


def test_a_model_case_with_neither_factor_is_the_rig_itself(nominal):
    assert rs.model_rig(nominal) is nominal


@pytest.mark.parametrize("name,plant_ms,law_ms", [
    ("measured", 0, 0),
    ("delay 5 ms, not told", 5, 0),
    ("delay 10 ms, not told", 10, 0),
    ("delay 10 ms, told", 10, 10),
    ("delay 10 ms, told 5 ms (-50 %)", 10, 5),
    ("delay 10 ms, told 15 ms (+50 %)", 10, 15),
])
def test_the_plants_delay_and_the_laws(nominal, name, plant_ms, law_ms):
    """The plant's extra delay is its TimedDevice's transport delay of whole periods
    (1 ms each); the law's is its settings' whole lags."""
    case = rs.MEASURED_CASES[name]
    prig, lrig, c, ctrl = rs.case_controller(nominal, case, law_params={"horizon": 4,
                                                                        "max_iter": 1})
    f = rs.case_facts(prig, lrig, c, ctrl)
    assert f["plant_delay_s"] == pytest.approx(plant_ms * 1e-3)
    assert f["law_delay_s"] == pytest.approx(law_ms * 1e-3)
    assert ctrl.law.s.delay_intervals == law_ms // 5


def test_unknown_cases_name_the_field(nominal):
    with pytest.raises(ValueError, match="case: unknown case"):
        rs.measured_cases(nominal, ("no such case",))
    with pytest.raises(ValueError, match="case actuator"):
        rs.case_rigs(nominal, rs.MeasuredCase(actuator="hydraulic"))


def test_a_short_run_of_each_kind(nominal):
    """One case of each kind runs at a tiny horizon; the facts say what differs."""
    names = ("measured", "delay 10 ms, told 5 ms (-50 %)", "stiffness x0.8",
             "encoder 2048", "bingham actuator")
    out = rs.measured_cases(nominal, names, law_params=TINY, duration_s=0.05)
    rows = {r["case"]: r for r in out["runs"]}
    assert list(rows) == list(names)
    for r in rows.values():
        assert r["stable"] and np.isfinite(r["dynamic_percent_of_off"])
        assert np.isfinite(r["passive_percent_of_off"])
    f = {n: rows[n]["facts"] for n in names}
    assert f["measured"]["plant_delay_s"] == f["measured"]["law_delay_s"] == 0.0
    assert (f["delay 10 ms, told 5 ms (-50 %)"]["plant_delay_s"],
            f["delay 10 ms, told 5 ms (-50 %)"]["law_delay_s"]) == pytest.approx((0.01, 0.005))
    assert f["stiffness x0.8"]["model_stiffness"] == pytest.approx(0.8)
    assert f["measured"]["model_stiffness"] == pytest.approx(1.0)
    assert f["encoder 2048"]["plant_encoder_lines"] == f["encoder 2048"]["law_encoder_lines"] \
        == 2048
    assert f["bingham actuator"]["plant_dampers"] == ["bingham", "bingham"]
    assert f["bingham actuator"]["law_dampers"] == ["viscous", "viscous"]


class _Schedule:
    """A k that jumps every 7 ms between seeded random values in [k_min, k_max]."""

    def __init__(self, rig, seed=3):
        rng = np.random.default_rng(seed)
        lo = np.array([d.k_min for d in rig.dampers])
        hi = np.array([d.k_max for d in rig.dampers])
        self.k = np.exp(rng.uniform(np.log(lo), np.log(hi), size=(200, len(lo))))
        self.i = 0

    def __call__(self, sample):
        k = self.k[(self.i // 7) % len(self.k)]
        self.i += 1
        return k.copy()


@pytest.mark.parametrize("delay_ms", [0, 5, 10, 13])
def test_the_delay_is_estimated_from_the_commands_and_the_rings(nominal, delay_ms):
    """``delay_estimate`` finds the plant's extra delay (whole ms) from the
    commanded k and the measured slips and ring speeds alone (J_r dw_r/dt =
    k_eff s through the known lag)."""
    from mrdrive_core.experiments import feedback_study

    tap = rs.Tap(_Schedule(nominal), [d.name for d in nominal.dampers])
    kmin = np.array([d.k_min for d in nominal.dampers])
    ctrl = feedback_study.Degraded(tap, None, delay_ms, k0=kmin) if delay_ms else tap
    P.simulate(nominal, duration_s=0.3, controller=ctrl, control_period_s=1e-3)
    best, errors = rs.delay_estimate(nominal, tap.t, tap.slip, tap.ring, tap.k)
    assert best == pytest.approx(delay_ms * 1e-3)
    assert len(errors) == 21
    # the fit is sharp: a delay wrong by 2 ms fits clearly worse
    for wrong in (delay_ms - 2, delay_ms + 2):
        if wrong >= 0:
            assert errors[round(wrong * 1e-3, 6)] > 2.0 * errors[round(delay_ms * 1e-3, 6)]
