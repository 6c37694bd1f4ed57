"""The fast receding-horizon decision (optimal.horizon_fast) against the
references it replaces: the matrix-free measure against the (n, n) filter
operator, the reduced horizon model against the full plant model (torques
and gradient over a 200 ms horizon, with a stated tolerance that a coarser
truncation fails), the real-time iteration against the converged optimum of
the same horizon, and the commands of a short run in the device range.
No timings here (bench/bench_receding.py)."""
from __future__ import annotations

import numpy as np
import pytest

from mrdrive_core.model.rig import load_rig
from mrdrive_core.optimal import horizon_fast as hf
from mrdrive_core.optimal import limit, receding
from mrdrive_core.plant import plant as P

TAU = 0.005
FS = 2000.0
#: the reduced model's tolerance over a 40-interval (200 ms) horizon: the RMS
#: of its dynamic torques' error and its largest torque error, as fractions
#: of the full model's dynamic RMS and largest torque
TOL = 0.05


@pytest.fixture(scope="module")
def rig():
    return load_rig("nominal")


@pytest.mark.parametrize("n", [2, 7, 300, 901])
def test_filter_and_its_transpose_are_the_measures_operator(n):
    """D = x - F x and x - F^T x equal A x and A^T x of limit.filter_operator
    (the measure's filter applied to the identity), to round-off."""
    rng = np.random.default_rng(n)
    A = limit.filter_operator(n, FS, 10.65)
    F = hf._Filter(n, FS, 10.65)
    x = rng.standard_normal((n, 3))
    np.testing.assert_allclose(x - F.apply(x), A @ x, rtol=0, atol=1e-11)
    np.testing.assert_allclose(x - F.apply_T(x), A.T @ x, rtol=0, atol=1e-11)


def test_fast_measure_equals_the_local_measure():
    """FastLocalMeasure.value_grad (and value, and local) = LocalMeasure.value_grad with
    a past, a future and the window's end inside the future."""
    rng = np.random.default_rng(1)
    kw = dict(rate_hz=FS, fc=16.7, r_off=3.0, window_s=0.4)
    ref, fast = receding.LocalMeasure(**kw), hf.FastLocalMeasure(**kw)
    Tp, Tf = rng.standard_normal((301, 3)), rng.standard_normal((400, 3))
    for r0 in (0, 200):          # r0 = 200: the window ends 300 rows into the future
        J0, g0 = ref.value_grad(Tp, Tf, r0)
        J1, g1 = fast.value_grad(Tp, Tf, r0)
        assert J1 == pytest.approx(J0, rel=1e-12)
        assert fast.value(Tp, Tf, r0) == pytest.approx(J0, rel=1e-12)
        J2, g2 = fast.local(np.vstack([Tp, Tf]), len(Tp), r0)
        assert J2 == pytest.approx(J0, rel=1e-12)
        np.testing.assert_allclose(g2, g0, rtol=0, atol=1e-12 * np.max(np.abs(g0)))
        np.testing.assert_allclose(g1, g0, rtol=0, atol=1e-12 * np.max(np.abs(g0)))
    assert np.all(g1[300:] == 0.0) and np.any(g1[:300] != 0.0)


def _mid_run(rig, t0, dt):
    p = P.Plant(rig)
    p.dt = dt
    p.advance(t0, [1.0, 1.0])
    return p.state


def _errors(rig, f_max_hz, t0=0.1, H=40, seed=0):
    """(dynamic RMS error, peak error) of the reduced model's torques over H
    intervals of random commands, relative to the full model's."""
    full = receding.HorizonModel(rig, H, TAU)
    red = hf.ReducedHorizonModel(rig, H, TAU, f_max_hz=f_max_hz)
    y0 = _mid_run(rig, t0, full.sens.dt)
    K = np.exp(np.random.default_rng(seed).uniform(np.log(0.02), np.log(10.0), (H, 2)))
    Tf, Tr = full.torques(y0, t0, K), red.torques(y0, t0, K)
    A = limit.filter_operator(len(Tf), FS, 10.65)
    dyn = np.sqrt(np.mean((A @ (Tf - Tr)) ** 2)) / np.sqrt(np.mean((A @ Tf) ** 2))
    peak = np.max(np.abs(Tf - Tr)) / np.max(np.abs(Tf))
    return dyn, peak, full, red, y0, K


@pytest.mark.slow
@pytest.mark.parametrize("rig_name", ["nominal", "reverse"])
@pytest.mark.parametrize("t0", [0.03, 0.2, 0.4, 0.7])
def test_reduced_model_torques_match_the_full_model(rig_name, t0):
    """Modes <= 800 Hz (7 of 11) at a 0.25 ms step: the segment torques over
    200 ms of random commands from a mid-run state (start-up transient at
    30 ms, running later) within TOL of the full model's."""
    r = load_rig(rig_name)
    dyn, peak, full, red, _, _ = _errors(r, 800.0, t0=t0)
    assert red.n == 7 and red.sens.dt == pytest.approx(2.5 * full.sens.dt)
    assert dyn < TOL and peak < TOL


@pytest.mark.slow
@pytest.mark.parametrize("f_max_hz, t0", [(400.0, 0.4), (100.0, 0.1)])
def test_a_coarser_truncation_fails_the_tolerance(rig, f_max_hz, t0):
    """The tolerance discriminates: modes <= 400 Hz (5 of 11, the bench's
    fastest variants) miss it on the running nominal rig, modes <= 100 Hz
    (3 of 11) already in the start-up."""
    dyn, peak, *_ = _errors(rig, f_max_hz, t0=t0)
    assert max(dyn, peak) > TOL


@pytest.mark.slow
def test_modes_up_to_400_hz_hold_the_start_up(rig):
    """... but within TOL over the first 100 ms (where the fast variants
    spend their largest dynamic torques)."""
    for t0 in (0.03, 0.1):
        dyn, peak, *_ = _errors(rig, 400.0, t0=t0)
        assert dyn < TOL and peak < TOL


@pytest.mark.slow
@pytest.mark.parametrize("motor_adjoint, min_cos", [(True, 0.999), (False, 0.98)])
def test_reduced_gradient_points_where_the_full_one_does(rig, motor_adjoint, min_cos):
    """dJ/dK of the local measure through the reduced model (with the motor
    in the adjoint, and with it reduced) against the full model's: cosine
    of the two gradients over the 80 commands of the horizon."""
    _, _, full, _, y0, K = _errors(rig, 400.0)
    red = hf.ReducedHorizonModel(rig, 40, TAU, motor_adjoint=motor_adjoint)

    def grad(model):
        T = model.torques(y0, 0.1, K)
        A = limit.filter_operator(len(T), FS, 10.65)
        return model.grad_K(A.T @ (A @ T)).ravel()

    gf, gr = grad(full), grad(red)
    assert gf @ gr / (np.linalg.norm(gf) * np.linalg.norm(gr)) > min_cos


@pytest.mark.slow
def test_real_time_iteration_reaches_the_optimum_of_the_same_horizon(rig):
    """From standstill (no past): one RTILaw step lowers the local J below
    the start's, and 40 steps on the same state reach L-BFGS-B's converged
    J on the same reduced model to 2 %."""
    H = 3
    w = H * TAU
    plant = P.Plant(rig)
    r_off = limit.LimitProblem(rig, limit.LimitSettings(duration_s=w, window_s=w,
                                                        starts=())).r_off
    src = receding.OracleState(plant)
    ref = hf.FastRecedingLaw(rig, receding.RecedingSettings(horizon=H, max_iter=200,
                                                            window_s=w),
                             src, r_off, hf.FastSettings(max_fun=15000))
    _, _, J_opt, _ = ref.decide(plant.state, 0.0)

    def rti(steps):
        law = hf.RTILaw(rig, receding.RecedingSettings(horizon=H, window_s=w), src, r_off,
                        hf.FastSettings(rti_steps=steps))
        K, T, J, n = law.decide(plant.state, 0.0)
        assert n == steps
        assert J == pytest.approx(law.measure.value(T[:1], T[1:], 0), rel=1e-12)
        return law, J

    law, J1 = rti(1)
    K0 = np.tile(np.sqrt(law.model.k_min * law.model.k_max), (H, 1))
    T0 = law.model.torques(plant.state, 0.0, K0)
    assert J1 < law.measure.value(T0[:1], T0[1:], 0)
    _, J40 = rti(40)
    assert J_opt <= J40 <= 1.02 * J_opt


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["reduced-lbfgs1", "reduced-rti2-motor-H20"])
def test_fast_law_commands_stay_in_the_device_range(rig, variant):
    """Every command of a 50 ms run of the causal law with the fast decision
    is inside [k_min, k_max], finite, and not constant (the law decides)."""
    s = receding.RecedingSettings(horizon=6)
    ctrl = hf.make_controller(rig, variant, settings=s)
    tr = P.simulate(rig, duration_s=0.05, controller=ctrl, control_period_s=1e-3)
    k = np.asarray(tr.k_command)[1:]
    lo = np.array([d.k_min for d in rig.dampers])
    hi = np.array([d.k_max for d in rig.dampers])
    assert np.all(np.isfinite(k)) and np.all(np.isfinite(tr.segment_torques))
    assert np.all(k >= lo - 1e-12) and np.all(k <= hi + 1e-12)
    assert np.ptp(k, axis=0).max() > 0.1


def test_unknown_variant_is_named():
    with pytest.raises(ValueError, match="variant"):
        hf.make_controller(load_rig("nominal"), "warp-drive")
    with pytest.raises(ValueError, match="variant"):
        hf.receding_law("warp-drive")


@pytest.mark.slow
def test_receding_law_builds_the_fast_decision(rig):
    """Mode receding's law with make=...: its controller decides with RTILaw
    on the reduced model; the default stays today's decision."""
    law = hf.receding_law("reduced-rti2-motor-H20")
    law.rig, law.period_s, law.r_off = rig, 1e-3, receding.off_rms(rig)
    law.reset()
    assert isinstance(law.law.law, hf.RTILaw)
    assert isinstance(law.law.law.model, hf.ReducedHorizonModel)
    assert receding.Receding().make is None   # None: make_controller, today's decision
