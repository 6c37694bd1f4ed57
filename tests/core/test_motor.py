"""Induction motor (double cage): the alpha-beta model (plant.motor) against
the equivalent circuit (plant.motor_steady) and the rigid run-up
(plant.motor_runup), eq. 11, energy; the paper's figures and the fit
(experiments.identification.motor)."""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from mrdrive_core.experiments.identification import motor as motor_figures
from mrdrive_core.plant import load, motor, motor_runup, motor_steady

MP = motor.MotorParams()
PA = MP.as_array()
#: a genuine double cage (outer: resistive, low leakage; inner: the
#: opposite; some common leakage), so that the checks below see two
#: different rotor loops, not the identical halves of the default
DC = motor.MotorParams(R_s=0.9, L_ls=4e-3, L_m=0.18, R_r1=6.0, L_lr1=1.5e-3,
                       R_r2=1.2, L_lr2=9e-3, L_lr12=0.6e-3)
BOTH = pytest.mark.parametrize("mp", [MP, DC], ids=["default", "double"])


def _circuit_torque(mp, s):
    """Air-gap torque from the full per-phase circuit, cage by cage, s != 0:
    T = 3 (|I_1|^2 R_r1 + |I_2|^2 R_r2)/(s omega_sync)."""
    w = mp.omega_s
    z1 = mp.R_r1 / s + 1j * w * mp.L_lr1
    z2 = mp.R_r2 / s + 1j * w * mp.L_lr2
    zr = 1j * w * mp.L_lr12 + z1 * z2 / (z1 + z2)
    zm = 1j * w * mp.L_m
    i_s = (mp.V_ll / math.sqrt(3)) / (mp.R_s + 1j * w * mp.L_ls + zm * zr / (zm + zr))
    i_r = i_s * zm / (zm + zr)
    i1, i2 = i_r * z2 / (z1 + z2), i_r * z1 / (z1 + z2)
    return 3 * (abs(i1) ** 2 * mp.R_r1 + abs(i2) ** 2 * mp.R_r2) / s / mp.omega_sync


def _single_cage_torque(mp, r_r, l_lr, s):
    """Thevenin torque of a single cage (R_r, L_lr), the textbook formula."""
    w = mp.omega_s
    zs, zm = mp.R_s + 1j * w * mp.L_ls, 1j * w * mp.L_m
    vth = abs(mp.V_ll / math.sqrt(3) * zm / (zs + zm))
    zth = zs * zm / (zs + zm)
    return 3 * vth ** 2 * r_r / s / (mp.omega_sync * ((zth.real + r_r / s) ** 2
                                                      + (zth.imag + w * l_lr) ** 2))


def _random_states(n=20, seed=1):
    rng = np.random.default_rng(seed)
    return rng.normal(0, 1.0, (n, motor.N_STATES)), rng.uniform(0, 0.1, n), \
        rng.uniform(-10, 10, n), rng.uniform(-50, 250, n)


@BOTH
def test_thevenin_torque_equals_full_circuit(mp):
    for s in (1.0, 0.6, 0.3, 0.0611, 0.01, -0.2, -1.0):
        assert motor_steady.steady_state_torque(mp, s) == pytest.approx(_circuit_torque(mp, s),
                                                                 rel=1e-11)
    s = np.array([0.0, 0.5, 1.0])
    t = motor_steady.steady_state_torque(mp, s)
    assert t.shape == (3,) and t[0] == 0.0


def test_identical_cages_are_one_cage():
    """single_cage(R, L): the textbook single-cage curve, and the two cages
    carry equal currents at every instant of a start-up."""
    r, lr = 2.1, 5e-3
    mp = motor.single_cage(MP, R_r=r, L_lr=lr)
    for s in (1.0, 0.4, 0.05, -0.3):
        assert motor_steady.steady_state_torque(mp, s) == pytest.approx(
            _single_cage_torque(mp, r, lr, s), rel=1e-11)
    run = motor_runup.simulate_rigid(mp, t_end=0.05, dt=2e-5)
    _, i1, i2 = motor.cage_currents(run.x_end, mp)
    np.testing.assert_allclose(i1, i2, rtol=1e-9, atol=1e-9)


@BOTH
@pytest.mark.parametrize("slip", [1.0, 0.6, 0.3, 0.06, 0.0, -0.1, -0.5])
def test_time_domain_at_forced_speed_equals_circuit(mp, slip):
    """At a forced constant speed the alpha-beta model settles to the circuit
    torque at that slip (motoring, standstill and generating branch); zero
    torque at synchronous speed."""
    w = (1.0 - slip) * mp.omega_sync
    # locked rotor: the slowest electrical mode is the DC flux, ~2 1/s
    t_end = 8.0 if slip == 1.0 else 1.0
    run = motor_runup.simulate_rigid(mp, omega0=w, forced_speed=True, t_end=t_end, dt=5e-5)
    tail = run.T_e[-400:]
    expect = motor_steady.steady_state_torque(mp, slip)
    assert np.max(np.abs(tail - expect)) <= 1e-3 + 1e-6 * abs(expect)  # N m
    assert run.theta[-1] == pytest.approx(w * t_end, abs=1e-9 * max(1.0, w * t_end))
    if slip == 0.0:
        assert np.max(np.abs(tail)) < 1e-5


@BOTH
def test_torque_equals_eq11_in_rotor_axes(mp):
    """Eq. 11 with M = L_m and the total rotor current i_1 + i_2; and the flux
    form 3/2 p psi_s x i_s."""
    pa = mp.as_array()
    dx = np.zeros(motor.N_STATES)
    L = mp.inductance_matrix()
    for x, t, th, w in zip(*_random_states()):
        te = motor.motor_rhs_py(x, t, th, w, pa, dx)
        i_s, i_r = motor.currents(x, mp)
        i_rot = motor.rotor_currents_rotor_axes(i_r, th, mp.p)
        assert te == pytest.approx(motor.torque_eq11(i_s, i_rot, th, mp), rel=1e-10, abs=1e-9)
        assert te == pytest.approx(1.5 * mp.p * (x[0] * i_s[1] - x[1] * i_s[0]), rel=1e-12)
        # the currents reproduce the fluxes through the inductance matrix
        cur = np.array(motor.cage_currents(x, mp))       # (3, 2)
        np.testing.assert_allclose(L @ cur, x.reshape(3, 2), rtol=1e-12, atol=1e-12)


@BOTH
def test_jitted_equals_python(mp):
    pa = mp.as_array()
    d1, d2 = np.zeros(motor.N_STATES), np.zeros(motor.N_STATES)
    o1, o2 = np.zeros(4), np.zeros(4)
    for x, t, th, w in zip(*_random_states(seed=2)):
        assert motor.motor_rhs(x, t, th, w, pa, d1) == pytest.approx(
            motor.motor_rhs_py(x, t, th, w, pa, d2), rel=1e-13, abs=1e-12)
        np.testing.assert_allclose(d1, d2, rtol=1e-13, atol=1e-10)
        motor.motor_power(x, t, th, w, pa, o1)
        motor.motor_power_py(x, t, th, w, pa, o2)
        np.testing.assert_allclose(o1[:3], o2[:3], rtol=1e-13, atol=1e-10)


@BOTH
def test_power_balance(mp):
    """P_in = P_loss + dW_mag/dt + T_e omega (dW/dt by central difference)."""
    pa = mp.as_array()
    dx = np.zeros(motor.N_STATES)
    out, op, om = np.zeros(4), np.zeros(4), np.zeros(4)
    h = 1e-7
    for x, t, th, w in zip(*_random_states(seed=4)):
        te = motor.motor_rhs_py(x, t, th, w, pa, dx)
        motor.motor_power_py(x, t, th, w, pa, out)
        motor.motor_power_py(x + h * dx, t, th, w, pa, op)
        motor.motor_power_py(x - h * dx, t, th, w, pa, om)
        dw = (op[1] - om[1]) / (2 * h)
        assert out[0] == pytest.approx(out[2] + dw + te * w, rel=1e-6,
                                       abs=1e-6 * np.abs(out[:3]).max())


@BOTH
def test_stator_current_map(mp):
    m = motor.stator_current_map(mp)
    assert m.shape == (2, motor.N_STATES)
    for x, *_ in zip(*_random_states(seed=5)):
        np.testing.assert_allclose(m @ x, motor.currents(x, mp)[0], rtol=1e-13)


@BOTH
def test_breakdown_and_rated_slip(mp):
    """Breakdown = the maximum of the circuit curve (brute force on a fine
    grid); slip_at_torque inverts the curve on the stable branch."""
    s = np.linspace(1e-4, 1.0, 200001)
    t = motor_steady.steady_state_torque(mp, s)
    i = int(np.argmax(t))
    assert motor_steady.breakdown_slip(mp) == pytest.approx(s[i], abs=2e-5)
    assert motor_steady.breakdown_torque(mp) == pytest.approx(t[i], rel=1e-8)
    assert motor_steady.breakdown_torque(mp) >= t[i]
    assert motor_steady.pullup_torque(mp) == pytest.approx(t[i:].min(), rel=1e-6)
    s_n = motor_steady.slip_at_torque(mp, 21.5)
    assert motor_steady.steady_state_torque(mp, s_n) == pytest.approx(21.5, rel=1e-12)
    assert s_n < motor_steady.breakdown_slip(mp)
    assert np.all(t[s < s_n] < 21.5)   # the smallest root: stable branch
    with pytest.raises(ValueError):
        motor_steady.slip_at_torque(mp, 2 * motor_steady.breakdown_torque(mp))


def test_kloss_bound_on_random_double_cages():
    """No cage rotor starts with less than Kloss's T(1)/T_b for its breakdown
    torque and rated slip (stator resistance, finite L_m and skin effect all
    raise it); a single cage with R_s -> 0, L_m -> inf attains it."""
    rng = np.random.default_rng(7)
    worst, n = np.inf, 0
    for _ in range(300):
        u = rng.uniform
        mp = motor.MotorParams(R_s=10 ** u(-3, 0.5), L_ls=10 ** u(-4, -1.5),
                               L_m=10 ** u(-1, 0.5), R_r1=10 ** u(-1, 1.7),
                               L_lr1=10 ** u(-4.5, -1.5), R_r2=10 ** u(-1.3, 1),
                               L_lr2=10 ** u(-4, -1.3), L_lr12=10 ** u(-5, -2))
        sb, tb = motor_steady.breakdown_slip(mp), motor_steady.breakdown_torque(mp)
        if sb >= 1.0:
            continue
        k = u(2.0, 8.0)
        sn = motor_steady.slip_at_torque(mp, tb / k)
        ratio = motor_steady.steady_state_torque(mp, 1.0) / tb
        worst = min(worst, ratio / motor_steady.kloss_start_bound(sn, k))
        n += 1
    assert n > 200 and worst >= 1.0 - 1e-9
    ideal = motor.single_cage(motor.MotorParams(R_s=1e-6, L_ls=2e-3, L_m=1e3), R_r=2.0,
                              L_lr=2e-3)
    tb = motor_steady.breakdown_torque(ideal)
    sn = motor_steady.slip_at_torque(ideal, tb / 4.65)
    assert motor_steady.steady_state_torque(ideal, 1.0) / tb == pytest.approx(
        motor_steady.kloss_start_bound(sn, 4.65), rel=1e-5)


@pytest.mark.parametrize("typ", ["constant", "proportional"])
def test_rigid_steady_speed_matches_circuit(typ):
    """Run-up under a smooth load ends at the circuit's operating point."""
    for mp in (MP, DC):
        lp = load.LoadParams(type=typ)
        run = motor_runup.simulate_rigid(mp, 0.215, lp, t_end=2.0, dt=5e-5)
        pa = lp.as_array()
        s = brentq(lambda s: motor_steady.steady_state_torque(mp, s)
                   - load.retarding_torque_py((1 - s) * mp.omega_sync, 0.0, pa),
                   1e-6, motor_steady.breakdown_slip(mp))
        assert run.omega[-1] == pytest.approx((1 - s) * mp.omega_sync, rel=1e-5)
        assert run.T_e[-1] == pytest.approx(run.M_r[-1], rel=1e-4)


def test_step_size_independence_of_the_start():
    """RK4 at 2e-5 s and 5e-5 s give the same direct-on-line start."""
    for mp in (MP, DC):
        a = motor_runup.simulate_rigid(mp, t_end=0.3, dt=2e-5, decim=5)
        b = motor_runup.simulate_rigid(mp, t_end=0.3, dt=5e-5, decim=2)
        np.testing.assert_allclose(a.t, b.t, atol=1e-12)
        assert np.max(np.abs(a.T_e - b.T_e)) < 2e-3 * np.max(np.abs(a.T_e))
        assert np.max(np.abs(a.omega - b.omega)) < 1e-3 * np.max(a.omega)


def test_params_dict_and_array():
    assert motor.MotorParams.from_dict({}) == MP
    mp = motor.MotorParams.from_dict({"R_s": 1, "p": 2, "L_m": 0.25, "L_lr12": 0})
    assert mp.R_s == 1.0 and mp.L_m == 0.25 and isinstance(mp.p, int)
    with pytest.raises(ValueError, match="'R_stator'"):
        motor.MotorParams.from_dict({"R_stator": 1.0})
    with pytest.raises(ValueError, match="'R_r'"):   # the single-cage name is gone
        motor.MotorParams.from_dict({"R_r": 1.0})
    for bad in ({"R_r1": -1.0}, {"L_lr2": 0.0}, {"L_lr12": -1e-3}, {"R_s": math.nan},
                {"V_ll": math.inf}, {"p": 1.5}, {"p": 0}):
        with pytest.raises(ValueError):
            motor.MotorParams(**bad)
    a = MP.as_array()
    assert a.shape == (motor.N_PARAMS,) and motor.N_STATES == 6
    assert a[motor.I_VPK] == pytest.approx(400 * math.sqrt(2 / 3))
    assert a[motor.I_WS] == pytest.approx(2 * math.pi * 60)
    g = np.linalg.inv(DC.inductance_matrix())
    b = DC.as_array()
    for idx, (i, j) in ((motor.I_GSS, (0, 0)), (motor.I_GS1, (0, 1)), (motor.I_GS2, (0, 2)),
                        (motor.I_G11, (1, 1)), (motor.I_G12, (1, 2)), (motor.I_G22, (2, 2))):
        assert b[idx] == pytest.approx(g[i, j], rel=1e-12)
    assert MP.omega_sync * 30 / math.pi == pytest.approx(1800.0)


def test_paper_pair_start_breakdown_is_out_of_reach():
    """The paper's 3.9 Mn start and 4.65 Mn breakdown at 1680 rpm under Mn are
    not a cage motor: Kloss's bound puts the start above 3.9 Mn + 2 %."""
    bound = motor_steady.kloss_start_bound(1.0 - 1680.0 / 1800.0, 4.65) * 4.65
    assert bound > 3.9 * 1.02
    assert bound == pytest.approx(4.143, abs=1e-3)


def test_paper_figures():
    """Rated speed, 60 Hz amplitude and run-up within the 2 % targets; the
    starting and breakdown torques miss them on either side (the Kloss bound
    above), each by less than 7 %, and the start respects the bound."""
    figs = motor_figures.figures(MP)
    rows = {r["name"]: r for r in motor_figures.compare(figs)}
    assert list(rows) == list(motor_figures.TARGETS)
    for name in ("rated_speed_rpm", "transient_60hz_ratio", "runup_time_s"):
        assert rows[name]["pass"], rows[name]
    st, bd = rows["starting_torque_ratio"], rows["breakdown_torque_ratio"]
    assert 0.0 < st["error"] < 0.07 * st["target"]
    assert -0.07 * bd["target"] < bd["error"] < 0.0
    assert figs["starting_torque_ratio"] >= figs["kloss_start_bound_ratio"]
    # the oscillation is at the supply frequency (slightly less: rotor flux
    # at slip frequency) and decays
    assert 55.0 < figs["transient_freq_hz"] <= 60.5
    assert 0.0 < figs["transient_tau_s"] < 1.0
    # under the mean-normalised eq. 12 the drive settles at the nominal speed
    assert figs["final_speed_rpm"] == pytest.approx(1680.0, abs=3.0)


def test_cli_json(capsys):
    import argparse
    import json

    from mrdrive_cli import cmd_motor

    parser = argparse.ArgumentParser()
    cmd_motor.add_arguments(parser)
    rc = cmd_motor.run(parser.parse_args(["--json", "--dt", "5e-5"]))
    res = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert res["all_pass"] == all(r["pass"] for r in res["targets"])
    assert [r["name"] for r in res["targets"]] == list(motor_figures.TARGETS)
    for key in ("rated_speed_rpm", "starting_torque_ratio", "breakdown_torque_ratio",
                "transient_60hz_ratio", "runup_time_s"):
        assert isinstance(res[key], float)
    assert res["params"] == MP.to_dict()
    assert res["load"]["reading"] == "mean"


def test_cli_table_exits_0_when_figures_miss_the_paper(capsys):
    """A report that ran exits 0 (issue 24); which figures miss is in it
    (docs/motor.md: two of the default fit's do)."""
    import argparse

    from mrdrive_cli import cmd_motor

    parser = argparse.ArgumentParser()
    cmd_motor.add_arguments(parser)
    rc = cmd_motor.run(parser.parse_args(["--dt", "5e-5"]))
    out = capsys.readouterr().out
    assert rc == 0 and "result" in out.splitlines()[1]


@pytest.mark.slow
def test_defaults_are_the_frozen_fit():
    """fit_params from its deterministic start reproduces the defaults."""
    mp, info = motor_figures.fit_params(dt=5e-5)
    for name in ("R_s", "L_ls", "R_r1", "R_r2", "L_lr1", "L_lr2"):
        assert getattr(mp, name) == pytest.approx(getattr(MP, name), rel=2e-3)
    assert mp.L_lr12 == MP.L_lr12 == 0.0 and not info["at_bound"]
    passed = {r["name"] for r in info["rows"] if r["pass"]}
    assert passed == {"rated_speed_rpm", "transient_60hz_ratio", "runup_time_s"}
