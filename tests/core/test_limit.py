"""The offline limit: the plant's discrete adjoint against a closed form and
finite differences, its forward run against ``plant.simulate``, the
measure's filter operator, and the optimiser's guarantees (never worse than
its start, inside the device range), the disk cache."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests.core._plant_fixtures import bank
from mrdrive_core.analysis.measures import dynamic_in_window
from mrdrive_core.experiments import limit_runs
from mrdrive_core.optimal import limit
from mrdrive_core.model.linear import LinearLine
from mrdrive_core.model.rig import load_rig
from mrdrive_core.plant import plant as P
from mrdrive_core.plant.adjoint import Sensitivity


@pytest.fixture(scope="module")
def rig():
    return load_rig("nominal")


@pytest.fixture(scope="module")
def short(rig):
    """A 0.25 s run of the nominal rig, command intervals of 5 ms."""
    sens = Sensitivity(P.Plant(rig), 0.25, control_period_s=0.005)
    n_int = sens.n_steps // sens.steps_per_control
    K = np.exp(np.random.default_rng(3).uniform(math.log(0.1), math.log(10.0), (n_int, 2)))
    return sens, K


def _per_step(sens, K):
    return np.repeat(K, sens.steps_per_control, axis=0)[:sens.n_steps]


@pytest.mark.slow
def test_adjoint_matches_closed_form_on_one_dof_ring(rig):
    """Shaft inertia m spinning at v0, a free ring J coupled by k_eff(t) =
    c (1 - exp(-t/lag)), nothing else: the slip decays as exp(-a c g(t)),
    a = 1/m + 1/J, g = t - lag (1 - exp(-t/lag)); the shaft speed v(T) and
    dv(T)/dc have closed forms."""
    m, J, v0, lag, c, T = 0.05, 0.02, 10.0, 0.004, 0.3, 0.05
    line = LinearLine(kind="lumped", M=np.array([[m]]), C=np.zeros((1, 1)),
                      K=np.zeros((1, 1)), b_motor=np.ones(1), b_tool=np.ones(1),
                      B_damper=np.ones((1, 1)), C_sensor=np.ones((1, 1)),
                      S_k=np.zeros((1, 1)), S_c=np.ones((1, 1)), sensor_names=("s",),
                      segment_names=("v",), damper_names=("d0",), omega=np.zeros(1))
    pl = P.Plant(rig, line=line, dampers=bank(1, ring_inertia=J, k_max=1.0, lag_s=lag),
                 supply=False, load_on=False)
    sens = Sensitivity(pl, T, control_period_s=0.001)
    y0 = np.zeros(pl.ny)
    y0[1] = v0
    sens.y0 = y0
    Tq = sens.torques(np.full((sens.n_steps, 1), c))
    a = 1.0 / m + 1.0 / J
    g = T - lag * (1.0 - math.exp(-T / lag))
    vbar = m * v0 / (m + J)
    v_T = vbar + J / (m + J) * v0 * math.exp(-a * c * g)
    assert Tq[-1, 0] == pytest.approx(v_T, rel=1e-9)
    gT = np.zeros_like(Tq)
    gT[-1, 0] = 1.0
    dvdc = -J / (m + J) * v0 * a * g * math.exp(-a * c * g)
    assert sens.gradient(gT).sum() == pytest.approx(dvdc, rel=1e-7)


def test_forward_is_the_plant_of_simulate(rig, short):
    """The adjoint's forward run steps the plant's own kernel: the segment
    torques equal those of ``simulate`` with the schedule as controller."""
    sens, K = short
    T = sens.torques(_per_step(sens, K))
    sched = limit.Schedule(np.arange(len(K)) * 0.005, K)
    tr = P.simulate(rig, duration_s=0.25, controller=sched, control_period_s=0.005)
    np.testing.assert_allclose(T, tr.segment_torques, rtol=0, atol=1e-9 * np.abs(T).max())


def test_gradient_matches_finite_differences(short):
    """dJ/dK_ij of J = sum(w * T) by the adjoint against central differences,
    on a run that crosses eq. 12's load steps (split steps)."""
    sens, K = short
    w = np.random.default_rng(5).normal(size=(sens.n_rows, sens.P.Sk.shape[0]))
    sens.torques(_per_step(sens, K))
    switch = sens.plant._kern.load_switch
    assert sum(switch(sens.Y[s], sens.dt, sens.P)[0] >= 0 for s in range(sens.n_steps)) > 0
    G = sens.gradient(w).reshape(len(K), sens.steps_per_control, 2).sum(axis=1)

    def J(KK):
        return float(np.sum(w * sens.torques(_per_step(sens, KK))))

    for i, d in ((2, 0), (17, 1), (35, 0), (48, 1)):
        h = 1e-4 * K[i, d]
        Kp, Km = K.copy(), K.copy()
        Kp[i, d] += h
        Km[i, d] -= h
        fd = (J(Kp) - J(Km)) / (2 * h)
        assert G[i, d] == pytest.approx(fd, rel=1e-4, abs=1e-6 * np.abs(G).max())


def test_motor_vjp_matches_central_differences():
    """The motor's closed-form vector-Jacobian product (``motor_rhs_vjp``,
    compiled and plain) against central differences of its equations
    (``motor_rhs_py``) at several states, speeds and supply times."""
    from mrdrive_core.plant import motor as mm

    p = mm.MotorParams(L_lr1=0.01, L_lr2=0.03, L_lr12=0.004, R_r1=1.5, R_r2=0.4).as_array()
    rng = np.random.default_rng(11)
    for _ in range(6):
        x = rng.normal(size=6) * rng.uniform(0.1, 3.0)
        t, th, om = rng.uniform(0, 1), rng.uniform(-5, 5), rng.uniform(-20, 200)
        xb, teb = rng.normal(size=6), float(rng.normal())
        g, gpy = np.zeros(8), np.zeros(8)
        mm.motor_rhs_vjp(x, t, th, om, p, xb, teb, g)
        mm.motor_rhs_vjp_py(x, t, th, om, p, xb, teb, gpy)
        z = np.r_[x, th, om]

        def f(z):
            dx = np.zeros(6)
            te = mm.motor_rhs_py(z[:6], t, z[6], z[7], p, dx)
            return teb * te + xb @ dx

        fd = np.zeros(8)
        for c in range(8):
            h = 1e-6 * max(1.0, abs(z[c]))
            zp, zm = z.copy(), z.copy()
            zp[c] += h
            zm[c] -= h
            fd[c] = (f(zp) - f(zm)) / (2 * h)
        np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
        np.testing.assert_array_equal(g, gpy)


@pytest.mark.slow
def test_closed_form_motor_adjoint_equals_central_differences(rig, short):
    """The whole adjoint with the motor's closed form (the default) and with
    its central differences (the reference): the same gradient to rounding."""
    sens, K = short
    ref = Sensitivity(P.Plant(rig), 0.25, control_period_s=0.005, motor_jacobian="central")
    w = np.random.default_rng(7).normal(size=(sens.n_rows, sens.P.Sk.shape[0]))
    kc = _per_step(sens, K)
    np.testing.assert_array_equal(sens.torques(kc), ref.torques(kc))
    g, gref = sens.gradient(w), ref.gradient(w)
    assert np.max(np.abs(g - gref)) <= 1e-8 * np.max(np.abs(gref))
    with pytest.raises(ValueError, match="motor_jacobian"):
        Sensitivity(P.Plant(rig), 0.25, control_period_s=0.005, motor_jacobian="exact")


def test_filter_operator_is_the_measure():
    """A x equals the measure's dynamic part of x (dynamic_in_window)."""
    fs, n = 2000.0, 801
    t = np.arange(n) / fs
    x = np.column_stack([np.sin(2 * np.pi * 43 * t) * t + 3 * t, np.cos(9 * t) + t ** 2])
    A = limit.filter_operator(n, fs, 10.0)
    np.testing.assert_allclose(A @ x, dynamic_in_window(t, x, 10.0, t[-1]), atol=1e-12)


@pytest.fixture(scope="module")
def problem(rig):
    return limit.LimitProblem(rig, limit.LimitSettings(duration_s=0.2, window_s=0.2,
                                                       interval_s=0.01))


def test_objective_is_the_paper_measure(problem):
    """The optimiser's objective of a schedule equals the paper's summary of
    the same schedule run through ``simulate`` (the compare path)."""
    K = np.full((problem.n_int, 2), 2.0)
    K[::2, 0] = 8.0
    s = limit.evaluate_schedule(problem.rig, problem.times, K, 0.2, 0.2)
    assert problem.value(problem.to_u(K)) == pytest.approx(s["dynamic_percent_of_off"],
                                                            rel=1e-9)


def test_limit_gradient_matches_finite_differences_of_the_cost(problem):
    """dJ/du of the limit's objective (the paper's measure of the run, u =
    ln K; the adjoint with the motor's closed form) against central
    differences of the objective itself."""
    K = np.full((problem.n_int, 2), 1.5)
    K[::3, 0] = 6.0
    K[1::4, 1] = 0.3
    u = problem.to_u(K)
    _, g = problem.value_grad(u)
    for i in (3, 8, 21, 30, 37):
        h = 1e-5
        up, um = u.copy(), u.copy()
        up[i] += h
        um[i] -= h
        fd = (problem.value(up) - problem.value(um)) / (2 * h)
        assert g[i] == pytest.approx(fd, rel=1e-4, abs=1e-6 * np.abs(g).max())


def test_optimise_never_worse_than_its_start_and_within_bounds(problem):
    K0 = np.full((problem.n_int, 2), 1.0)
    out = limit.optimise(problem, K0, max_iter=4)
    assert out["objective"] <= out["start_objective"]
    assert out["history"][0] == pytest.approx(out["start_objective"])
    K = np.asarray(out["K"])
    assert np.all(K >= problem.k_min - 1e-12) and np.all(K <= problem.k_max + 1e-12)


def test_early_stop_ends_a_start_once_it_gains_less_than_the_tolerance(problem):
    """stop_points larger than any gain: the run ends after stop_window
    iterations (the history: the start and those); 0 (the default of
    ``optimise``): it runs on."""
    K0 = np.full((problem.n_int, 2), 1.0)
    out = limit.optimise(problem, K0, max_iter=8, stop_points=1e9, stop_window=2)
    assert len(out["history"]) == 3 and out["iterations"] == 2
    assert out["objective"] <= out["start_objective"]
    full = limit.optimise(problem, K0, max_iter=8)
    assert len(full["history"]) > 3


@pytest.mark.slow
def test_a_cache_miss_starts_from_the_earlier_schedule(rig, tmp_path, monkeypatch):
    """An earlier limit of the same problem (here: other solver settings, as
    after a code change) is the one start of the next computation, and the
    optimiser starts at that schedule's objective; --refresh starts cold."""
    monkeypatch.setenv("MRDRIVE_CACHE", str(tmp_path))
    s = dict(duration_s=0.1, window_s=0.1, interval_s=0.01, starts=("k_max",))
    first = limit_runs.limit_for(rig, max_iter=3, workers=1, **s)
    assert limit_runs.previous_schedule(rig, limit.LimitSettings(**s))[0].shape == \
        np.asarray(first.k).shape
    second = limit_runs.limit_for(rig, max_iter=4, workers=1, **s)
    assert list(second.starts) == ["cached"]
    assert second.starts["cached"]["start_objective"] == pytest.approx(first.objective,
                                                                       rel=1e-9)
    assert second.objective <= first.objective + 1e-9
    cold = limit_runs.limit_for(rig, max_iter=4, workers=1, refresh=True, **s)
    assert list(cold.starts) == ["k_max"]


def test_an_earlier_schedule_of_another_problem_starts_nothing(rig, tmp_path, monkeypatch):
    """The warm start is the same problem's only: a rig of the same name at
    another load phase (or with another parameter) and the same settings is
    another problem, and a file without a problem key starts nothing."""
    from mrdrive_core.experiments.phases import load_phase_rig

    monkeypatch.setenv("MRDRIVE_CACHE", str(tmp_path))
    s = limit.LimitSettings(duration_s=0.1, window_s=0.1, interval_s=0.01, starts=("k_max",))
    other = load_phase_rig(rig, 1.0)
    assert other.name == rig.name
    assert limit_runs.problem_key(rig, s) != limit_runs.problem_key(other, s)
    assert limit_runs.problem_key(rig, s) == \
        limit_runs.problem_key(rig, limit.LimitSettings(**{**s.__dict__, "max_iter": 7}))
    res = limit.LimitResult(rig=rig.name, times=[0.0], k=[[1.0, 1.0]], interval_s=0.01,
                            lag_s=0.005, ring_inertia_kgm2=[], dynamic_percent_of_off=50.0,
                            total_percent_of_off=60.0, peaks_over_mn={}, objective=50.0,
                            iterations=1, history=[], starts={}, best_start="k_max",
                            settings=limit.settings_dict(s),
                            problem_key=limit_runs.problem_key(rig, s))
    d = limit_runs.cache_dir()
    d.mkdir(parents=True)
    (d / "limit-a.json").write_text(json.dumps(res.as_dict()))
    assert limit_runs.previous_schedule(rig, s)[1] == "limit-a.json"
    assert limit_runs.previous_schedule(other, s) is None
    (d / "limit-a.json").write_text(json.dumps({**res.as_dict(), "problem_key": ""}))
    assert limit_runs.previous_schedule(rig, s) is None


def test_limit_for_reads_the_cache_the_second_time(rig, tmp_path, monkeypatch):
    monkeypatch.setenv("MRDRIVE_CACHE", str(tmp_path))
    calls = []

    def fake(cases, *args, **kw):
        calls.append(len(cases))
        return [limit.LimitResult(rig=r.name, times=[0.0], k=[[1.0, 1.0]], interval_s=0.005,
                                  lag_s=0.005, ring_inertia_kgm2=[0.02, 0.02],
                                  dynamic_percent_of_off=50.0, total_percent_of_off=60.0,
                                  peaks_over_mn={}, objective=50.0, iterations=1,
                                  history=[60.0, 50.0], starts={}, best_start="k_max")
                for r, _ in cases]

    monkeypatch.setattr(limit_runs, "compute_limits", fake)
    a = limit_runs.limit_for(rig)
    b = limit_runs.limit_for(rig)
    c = limit_runs.limit_for(rig, lag_s=0.002)
    assert calls == [1, 1]
    assert a.dynamic_percent_of_off == b.dynamic_percent_of_off == 50.0
    assert b.cache.startswith(str(tmp_path)) and b.cache != c.cache
    monkeypatch.setenv("MRDRIVE_CACHE", "off")
    limit_runs.limit_for(rig)
    limit_runs.limit_for(rig)
    assert calls == [1, 1, 1, 1]


@pytest.mark.slow
def test_startup_prediction_reproduces_the_uncontrolled_run(rig):
    """The passive start-up criterion's linear prediction (constant k, the
    line's exact FRFs, the run's own excitation) against the plant: at k = 0
    the sources are exactly the uncontrolled run's, so the predicted dynamic
    RMS must be the plant's up to sampling of the load steps and the
    zero-padding (a few per cent at most)."""
    from mrdrive_core.experiments.passive_design import StartupPredictor

    pred = StartupPredictor(rig)
    tr = P.simulate(rig, duration_s=1.0)
    D = pred.A @ tr.segment_torques[:pred.n_w]
    assert pred.r_off == pytest.approx(float(np.sqrt(np.mean(D ** 2))), rel=0.03)
