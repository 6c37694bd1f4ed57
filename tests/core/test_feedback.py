"""The feedback law (control.feedback) and its study (experiments.feedback_study).

Observer: consistency with its own discrete model (error dynamics, exact
convergence) and against the plant (another model: the full nonlinear
plant's modal speeds).  Device: k within [k_min, k_max] and slew-limited
to the lag's fastest change.  The supply / load-step phases: closed-form
time and angle shifts.  Short runs only.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mrdrive_core.control import feedback as fb
from mrdrive_core.control.controllers import Controller, command_k, make_controller
from mrdrive_core.model.hybrid import modal_line
from mrdrive_core.model.rig import load_rig


@pytest.fixture(scope="module")
def rig():
    return load_rig("nominal")


@pytest.fixture(scope="module")
def design(rig):
    return fb.rig_design(rig)


def test_observer_error_dynamics_are_stable(design):
    """e_{n+1} = Ad (I - L H) e_n: spectral radius < 1 (steady-state Kalman)."""
    nz = design.Ad.shape[0]
    A_err = design.Ad @ (np.eye(nz) - design.L @ design.H)
    assert np.max(np.abs(np.linalg.eigvals(A_err))) < 1.0


def test_observer_converges_on_its_own_linear_model(design):
    """Noise-free measurements of the observer's own model: the estimate
    converges to the true state from a wrong start (ring torques known)."""
    rng = np.random.default_rng(1)
    nz = design.Ad.shape[0]
    x = rng.standard_normal(nz) * 0.1
    st = fb.FeedbackState.initial(design)
    u = np.zeros(design.Bd.shape[1])
    e0 = np.linalg.norm(st.z - x)
    for _ in range(3000):
        y = design.H @ x
        zf = st.z + design.L @ (y - design.H @ st.z)
        st.z = design.Ad @ zf + design.Bd @ u
        x = design.Ad @ x + design.Bd @ u
    assert np.linalg.norm(st.z - x) < 1e-6 * e0


def test_observer_tracks_the_plants_modal_speeds(rig, design):
    """Against the full plant (motor, load, rings, all modes): the filtered
    speeds of modes 1 and 2 follow the plant's within a few % (RMS)."""
    from mrdrive_core.plant.plant import Plant, simulate

    pl = Plant(rig)
    law = fb.FeedbackLaw(design)
    nm = design.n_modes
    est, true = [], []

    assert pl.schema.sensor_names == design.sensor_names

    def ctrl(s):
        zf = fb.estimate(design, law.state, s.sensor_speeds)
        k = law(s.sensor_names, s.sensor_speeds, s.ring_speeds)
        est.append(zf[nm + 1:nm + 3])
        true.append(pl.qdot[1:3].copy())
        return k

    simulate(rig, duration_s=0.2, controller=ctrl, plant=pl)
    est, true = np.array(est[5:]), np.array(true[5:])
    err = np.sqrt(np.mean((est - true) ** 2, axis=0)) / np.sqrt(np.mean(true ** 2, axis=0))
    assert np.all(err < 0.05), err


@pytest.mark.parametrize("law", fb.LAWS)
def test_k_within_bounds_and_slew_limited(rig, law):
    """Adversarial speeds: every command within [k_min, k_max] and never
    changing faster than the device's lag can follow."""
    d = fb.rig_design(rig, fb.FeedbackGains(law=law, slip_on=0.05))
    st = fb.FeedbackState.initial(d)
    rng = np.random.default_rng(2)
    ks = [st.k_cmd.copy()]
    for _ in range(400):
        speeds = rng.normal(100.0, 30.0, len(d.sensor_names))
        rings = rng.normal(100.0, 30.0, len(d.k_min))
        k9 = rng.uniform(0.0, 12.0, len(d.k_min)) if law == "spectral" else None
        ks.append(fb.step(d, st, speeds, rings, k9))
    ks = np.array(ks)
    assert np.all(ks >= d.k_min) and np.all(ks <= d.k_max)
    assert np.all(np.abs(np.diff(ks, axis=0)) <= d.max_step + 1e-12)


def test_slew_limit_is_the_lags_fastest_change(design, rig):
    """max_step = (k_max - k_min) T / lag: the largest change of k_eff of a
    first-order lag in one period, (k_max - k_min)(1 - exp(-T/lag)), is below it."""
    lag = np.array([d.lag_s for d in rig.dampers])
    full = design.k_max - design.k_min
    np.testing.assert_allclose(design.max_step, full * design.period_s / lag)
    assert np.all(full * (1.0 - design.decay) <= design.max_step)
    np.testing.assert_allclose(design.decay, np.exp(-design.period_s / lag))


def test_realise_gives_the_damper_torque_or_clips():
    """k = -M*/s when reachable (M_D = -k s = M*), else the nearest bound."""
    k = fb.realise(np.array([-2.0, 3.0, -500.0]), np.array([1.0, 1.0, 1.0]), 0.02, 10.0)
    np.testing.assert_allclose(k, [2.0, 0.02, 10.0])


def test_law_reorders_sensors_by_name(design):
    names = design.sensor_names
    rng = np.random.default_rng(3)
    speeds = rng.normal(50.0, 5.0, len(names))
    rings = np.array([49.0, 51.0])
    a = fb.FeedbackLaw(design)(names, speeds, rings)
    perm = np.arange(len(names))[::-1]
    b = fb.FeedbackLaw(design)(tuple(names[i] for i in perm), speeds[perm], rings)
    assert np.array_equal(a, b)


def test_controller_paths(rig, design):
    with pytest.raises(ValueError, match="Controller"):
        command_k(None, "feedback")
    with pytest.raises(ValueError, match="FeedbackDesign"):
        Controller(None, "feedback")
    ctrl = make_controller(rig, "feedback", design=design)
    assert ctrl.mode == "feedback" and ctrl.law.design is design


def test_rig_gains_and_the_spectral_law_needs_eq9():
    """reverse runs law "spectral" (its control keys), nominal the default "tuned";
    "spectral" switches eq. 9's command: k9 (1 + beta) or k9 (1 - beta)."""
    rev = load_rig("reverse")
    assert fb.gains_from_rig(rev).law == "spectral"
    assert fb.gains_from_rig(load_rig("nominal")).law == "tuned"
    d = fb.rig_design(rev)
    with pytest.raises(ValueError, match="ControlSetup"):
        Controller(None, "feedback", design=d)
    st = fb.FeedbackState.initial(d)
    with pytest.raises(ValueError, match="k_base"):
        fb.step(d, st, np.zeros(len(d.sensor_names)), np.zeros(2))
    k9 = np.array([0.0101, 0.0101])   # half of k_min: 2 k9 within one slew step
    k = fb.step(d, fb.FeedbackState.initial(d), np.zeros(len(d.sensor_names)), np.zeros(2), k9)
    np.testing.assert_allclose(k, d.k_min)  # nothing vibrates: (1 - beta) k9, clipped


def test_compare_reports_mode_feedback(rig):
    from mrdrive_core.experiments import closed_loop

    cmp = closed_loop.compare(rig, duration_s=0.15, modes=("off", "feedback"))
    m = cmp.modes["feedback"]
    assert 0.0 < m.dynamic_percent_of_off < 150.0
    k = np.asarray(cmp.traces["feedback"].k_command)[1:]  # row 0: before the first command
    assert np.all(k >= 0.02 - 1e-12) and np.all(k <= 10.0 + 1e-12)
    assert len(cmp.controllers["feedback"].log) == 150


def test_supply_phase_is_a_time_shift():
    """v(t; phi) = v(t + phi/omega_s; 0): the same derivatives."""
    from mrdrive_core.plant import motor

    p0 = motor.MotorParams()
    phi = 1.1
    p1 = replace(p0, supply_phase_rad=phi)
    x = np.linspace(0.1, 0.6, 6)
    d0, d1 = np.zeros(6), np.zeros(6)
    t = 0.013
    te1 = motor.motor_rhs_py(x, t, 0.0, 30.0, p1.as_array(), d1)
    te0 = motor.motor_rhs_py(x, t + phi / p0.omega_s, 0.0, 30.0, p0.as_array(), d0)
    np.testing.assert_allclose(d1, d0, rtol=1e-12, atol=1e-9)
    assert te1 == pytest.approx(te0)


def test_load_phase_is_an_angle_shift():
    """sgn(sin(k theta + phi)) = sgn(sin(k (theta + phi/k)))."""
    from mrdrive_core.plant import load

    lp0 = load.LoadParams()
    phi = 0.7
    lp1 = replace(lp0, phase_rad=phi)
    for th in np.linspace(0.05, 6.0, 37):
        assert load.retarding_torque_py(100.0, th, lp1.as_array()) == \
            load.retarding_torque_py(100.0, th + phi / lp0.k, lp0.as_array())


def test_tuning_rig_changes_only_the_phases(rig):
    from mrdrive_core.experiments.feedback_study import tuning_rig

    r = tuning_rig(rig, 1.5)
    assert r.load["phase_rad"] == 1.5 and r.motor == rig.motor
    assert r.dampers == rig.dampers and r.elements == rig.elements


def test_tuning_and_scored_load_phases_are_disjoint():
    """No run a law is scored on (phase 0, the 8 scoreboard phases) is a
    tuning run, and the tuning runs vary the load phase only."""
    from mrdrive_core.experiments import feedback_study, phases

    assert feedback_study.TUNING_PHASES is phases.TUNING_PHASES
    scored = (0.0, *phases.SCORE_PHASES)
    assert len(set(phases.SCORE_PHASES)) == 8
    for t in phases.TUNING_PHASES:
        assert all(abs(np.remainder(t - s + np.pi, 2 * np.pi) - np.pi) > 0.1 for s in scored)


def test_perturbed_line_scales_frequencies(rig):
    from mrdrive_core.experiments.feedback_study import perturbed_line

    line = modal_line(rig)
    p = perturbed_line(line, 1.2, 3.0)
    np.testing.assert_allclose(p.omega, line.omega * math.sqrt(1.2))
    np.testing.assert_allclose(np.sqrt(np.diag(p.K) / np.diag(p.M)), p.omega, rtol=1e-9)
    np.testing.assert_allclose(p.C, 3.0 * line.C)


def test_encoder_counts_and_resolution():
    """Constant speed: each reading is a whole number of counts per period,
    and the readings average to the true speed (no drift)."""
    from mrdrive_core.experiments.feedback_study import Encoder

    enc = Encoder(counts_per_rev=2048, noise=0.0, period_s=1e-3)
    w = 157.3
    reads = np.array([enc.read([w], [])[0][0] for _ in range(200)])
    res = 2.0 * np.pi / 2048 / 1e-3
    np.testing.assert_allclose(reads / res, np.round(reads / res), atol=1e-9)
    assert abs(reads[1:].mean() - w) < res / 199 + 1e-9


@pytest.mark.slow
def test_robustness_runs_a_short_case(rig):
    from mrdrive_core.experiments import feedback_study as fs

    case = (("all", 0.8, 0.3, True, 0.005),)
    out = fs.robustness(rig, cases=case, duration_s=0.1)
    c = out["cases"][0]
    assert c["stable"] and c["delay_s"] == 0.005 and c["encoder"]
    assert np.isfinite(c["dynamic_percent_of_off"])
    assert set(c["peaks"]) == set(out["passive"]["peaks"])


@pytest.mark.slow
def test_tuning_table_applies_the_rule(rig):
    """tuning_table: per grid point the tuning runs with and without the
    extra delay next to passive; "chosen" = lowest mean among the robust."""
    from mrdrive_core.experiments import feedback_study as fs

    out = fs.tuning_table(rig, grid={"beta": (0.0, 1.0)}, duration_s=0.1,
                          phases=fs.TUNING_PHASES[:1])
    assert out["law"] == "tuned" and len(out["rows"]) == 2 and len(out["passive"]) == 1
    ok = [r for r in out["rows"] if r["robust"]] or out["rows"]
    assert out["chosen"] == min(ok, key=lambda r: r["mean"])["gains"]
    for r in out["rows"]:
        assert r["robust"] == (r["percent_delayed"][0] <= out["passive"][0])
