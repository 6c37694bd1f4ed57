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
from mrdrive_core.optimal import limit, receding, receding_mode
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
    with pytest.raises(ValueError, match="law_params.decision"):
        receding_mode.Receding(decision="warp-drive")


@pytest.mark.slow
def test_receding_law_builds_the_fast_decision(rig):
    """Mode receding's law with law parameter decision = a variant: its
    controller decides with RTILaw on the reduced model, on the variant's
    horizon unless law_params name one; "full" is today's decision."""
    law = receding_mode.Receding(decision="reduced-rti2-motor-H20")
    assert law.horizon == 20
    law.rig, law.period_s, law.r_off = rig, 1e-3, receding.off_rms(rig)
    law.s = law.settings(0.005)
    law.reset()
    assert isinstance(law.law.law, hf.RTILaw)
    assert isinstance(law.law.law.model, hf.ReducedHorizonModel)
    assert law.law.law.model.H == 20
    assert receding_mode.Receding(decision="reduced-rti2-motor-H20", horizon=7).horizon == 7
    full = receding_mode.Receding(decision="full")
    assert full.make is None and full.horizon == receding.DEFAULT_SETTINGS.horizon


# ---------------------------------------------------------------------------
# The compiled horizon kernel (optimal._horizon_kernel) against the generic one
# ---------------------------------------------------------------------------
#: torques: both kernels do the same operations, in nearly the same order
TOL_T = 1e-12
#: dJ/dK: both adjoints take the tool's dM_r/domega_r by central differences
#: (step 1e-6 rad/s), which turn the stages' round-off differences into
#: up to ~1e-9 of max |dJ/dK| (measured 1.5e-11 to 1.4e-9, worst in the
#: start-up, where the tool is slow)
TOL_G = 1e-8
#: with the motor in the adjoint the generic one also takes the motor's
#: products by central differences (step 1e-5 of ~1 Wb fluxes, ~300 V
#: slopes), the compiled one writes them out (measured 5.9e-11 to 1.6e-10
#: from running states)
TOL_G_MOTOR = 1e-8


def _pair(rig, motor_adjoint, H=40):
    red = hf.ReducedHorizonModel(rig, H, TAU, motor_adjoint=motor_adjoint)
    comp = hf.CompiledHorizonModel(rig, H, TAU, motor_adjoint=motor_adjoint)
    return red, comp


def _case(rig, t0, H=40, seed=0):
    y0 = _mid_run(rig, t0, 1e-4)
    K = np.exp(np.random.default_rng(seed).uniform(np.log(0.02), np.log(10.0), (H, 2)))
    return y0, K


def _jumps(model, y0, t0, K):
    """Steps of the model's run in which eq. 12's torque jumps (split steps)."""
    from mrdrive_core.optimal import _horizon_kernel as hk
    model.torques(y0, t0, K)
    P = model._P0
    return sum(hk.load_switch(y, model.sens.dt, model.plant.n, P.bt, P.pl)[0] >= 0.0
               for y in model.sens.Y[:-1])


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.slow
@pytest.mark.parametrize("rig_name", ["nominal", "reverse"])
@pytest.mark.parametrize("motor_adjoint", [False, True])
@pytest.mark.parametrize("t0", [0.03, 0.3])
def test_compiled_kernel_equals_the_reduced_model(rig_name, motor_adjoint, t0):
    """CompiledHorizonModel's torques and dJ/dK (random dJ/dT) equal
    ReducedHorizonModel's over 200 ms of random commands, from the start-up
    and from a running state, with the motor in the adjoint and reduced;
    the running horizon crosses eq. 12's load jumps (split steps)."""
    r = load_rig(rig_name)
    red, comp = _pair(r, motor_adjoint)
    y0, K = _case(r, t0)
    if t0 > 0.1:
        assert _jumps(red, y0, t0, K) > 0
    T0, T1 = red.torques(y0, t0, K), comp.torques(y0, t0, K)
    assert T1.shape == T0.shape and _rel(T1, T0) < TOL_T
    gT = np.random.default_rng(1).standard_normal(T0.shape)
    g0, g1 = red.grad_K(gT), comp.grad_K(gT)
    assert g1.shape == g0.shape == (40, 2)
    assert _rel(g1, g0) < (TOL_G_MOTOR if motor_adjoint else TOL_G)


@pytest.mark.slow
def test_compiled_kernel_reads_the_load_array_in_place(rig):
    """The observer switches the horizon's load phase in place (``_P0.pl``);
    the compiled kernel reads it at every call, as the generic one does."""
    red, comp = _pair(rig, False)
    y0, K = _case(rig, 0.3)
    T_before = comp.torques(y0, 0.3, K)
    for m in (red, comp):
        m._P0.pl[6] += 0.7
    T0, T1 = red.torques(y0, 0.3, K), comp.torques(y0, 0.3, K)
    assert _rel(T1, T0) < TOL_T
    assert _rel(T1, T_before) > 1e-3


def _fd_check(model, rig, t0=0.3, H=10, seed=2):
    """Largest error of dJ/dK (J = sum(w T), w random) against central
    differences in K over every command, as a fraction of max |dJ/dK|."""
    y0, K = _case(rig, t0, H, seed)
    w = np.random.default_rng(seed).standard_normal(model.torques(y0, t0, K).shape)
    model.torques(y0, t0, K)
    g = model.grad_K(w)
    fd = np.zeros_like(g)
    for i in range(H):
        for d in range(2):
            h = 1e-6 * K[i, d]
            Kp, Km = K.copy(), K.copy()
            Kp[i, d] += h
            Km[i, d] -= h
            fd[i, d] = (np.sum(w * model.torques(y0, t0, Kp))
                        - np.sum(w * model.torques(y0, t0, Km))) / (2 * h)
    return _rel(g, fd)


@pytest.mark.slow
@pytest.mark.parametrize("rig_name", ["nominal", "reverse"])
def test_compiled_gradient_against_finite_differences(rig_name):
    """With the motor in the adjoint, the compiled dJ/dK is the derivative
    of the compiled torques: central differences over all 20 commands of a
    50 ms horizon across load jumps, within 1e-5 of max |dJ/dK|."""
    r = load_rig(rig_name)
    comp = hf.CompiledHorizonModel(r, 10, TAU, motor_adjoint=True)
    assert _jumps(comp, *_case(r, 0.3, 10, 2)[:1], 0.3, _case(r, 0.3, 10, 2)[1]) > 0
    assert _fd_check(comp, r) < 1e-5


@pytest.mark.slow
def test_a_wrong_kernel_fails_the_checks(rig):
    """The checks discriminate: a kernel with one actuator lag 1 % off
    misses TOL_T on the torques, and the reduced motor's gradient (not the
    derivative: the motor's sensitivity dropped) misses the finite
    differences' 1e-5."""
    red, comp = _pair(rig, False)
    y0, K = _case(rig, 0.3)
    T0 = red.torques(y0, 0.3, K)
    dp = comp._mech[8]
    dp[1, 0] *= 1.01
    try:
        assert _rel(comp.torques(y0, 0.3, K), T0) > 1e3 * TOL_T
    finally:
        dp[1, 0] /= 1.01
    reduced_motor = hf.CompiledHorizonModel(rig, 10, TAU, motor_adjoint=False)
    assert _fd_check(reduced_motor, rig) > 1e-3


@pytest.mark.slow
def test_compiled_variant_decides_on_the_compiled_model(rig):
    """The "compiled-..." variants decide with RTILaw on CompiledHorizonModel."""
    law = receding_mode.Receding(decision="compiled-rti-motor-prep")
    law.rig, law.period_s, law.r_off = rig, 1e-3, receding.off_rms(rig)
    law.s = law.settings(0.005)
    law.reset()
    assert isinstance(law.law.law, hf.RTILaw)
    assert isinstance(law.law.law.model, hf.CompiledHorizonModel)


def _rti_stub(nd=2, memory=10):
    """An RTILaw with only what ``_direction`` reads (the model's nd, the
    settings, the trust), and an empty memory."""
    from types import SimpleNamespace
    law = hf.RTILaw.__new__(hf.RTILaw)
    law.model = SimpleNamespace(nd=nd)
    law.fast = hf.FastSettings(memory=memory)
    law.du = 0.5
    law._prev = None
    law._mem = np.empty((0, 2, 0))
    return law


def test_rti_shift_drops_pairs_without_curvature_and_does_not_warn():
    """A stored (s, y) pair that lives on the first interval only has s . y
    = 0 after the plan's shift by one interval; the two-loop recursion then
    divided by it (``RuntimeWarning: divide by zero``, seen on the reverse
    rig).  Such a pair is dropped: no warning, and the direction is the
    a finite descent direction from the pairs that are left."""
    import warnings
    law = _rti_stub()
    nd, H = 2, 3
    u0 = np.zeros(nd * H)
    g0 = np.zeros(nd * H)
    g0[:nd] = 1.0
    law._direction(u0, g0, shifted=False)          # steepest descent, no memory
    law._prev = (u0, g0)
    u1 = u0.copy()
    u1[:nd] = 1.0                                  # s = y on interval 0 only
    g1 = g0.copy()
    g1[:nd] = 2.0
    law._direction(u1, g1, shifted=False)
    assert law._mem.shape[0] == 1                 # the pair is stored (s . y = 2)
    law._prev = (u1, g1)
    g2 = np.arange(1.0, nd * H + 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        d = law._direction(u1, g2, shifted=True)
    assert np.all(np.isfinite(d)) and float(d @ g2) < 0.0
    # only the new pair (this decision's step) is left
    assert law._mem.shape[0] == 1
    assert np.array_equal(law._mem[0, 0], u1 - law._shift(u1))


def test_rti_shift_keeps_pairs_with_curvature():
    """The filter is not a reset: a pair whose s . y stays positive after
    the shift is kept and used (the direction is not steepest descent)."""
    law = _rti_stub()
    nd, H = 2, 3
    rng = np.random.default_rng(3)
    u0, g0 = np.zeros(nd * H), rng.standard_normal(nd * H)
    law._prev = (u0, g0)
    s = np.ones(nd * H)
    u1, g1 = u0 + s, g0 + np.arange(1.0, nd * H + 1.0) * s   # s . y > 0 on every interval
    law._direction(u1, g1, shifted=False)
    assert law._mem.shape[0] == 1
    law._prev = (u1, g1)
    g2 = rng.standard_normal(nd * H)
    d = law._direction(u1 + 0.1, g2, shifted=True)
    assert law._mem.shape[0] >= 1
    sd = -law.du / np.max(np.abs(g2)) * g2
    assert not np.allclose(d, sd) and float(d @ g2) < 0.0
