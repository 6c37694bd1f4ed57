"""Control library on the real rigs and closed-loop runs with the plant
core (no ROS)."""
from types import SimpleNamespace

import numpy as np
import pytest

from mrdrive_core.model import hybrid
from mrdrive_core.plant import plant
from mrdrive_core.model.rig import load_rig, with_parameters
from mrdrive_core.experiments import closed_loop as CL
from mrdrive_core.control import laws as C
from mrdrive_core.control import frf as F


@pytest.fixture(scope="module")
def nominal():
    rig = load_rig("nominal")
    return rig, CL.control_setup(rig)


def _peaks(f, g):
    i = np.flatnonzero((g[1:-1] > g[:-2]) & (g[1:-1] > g[2:])) + 1
    return f[i]


def _match(peaks, fn):
    """Every resonance peak is a natural frequency (0.4 %) and the two
    lowest natural frequencies all show as peaks."""
    d = np.abs(peaks[:, None] - fn[None, :])
    assert np.all(d.min(axis=1) <= 0.004 * peaks + 0.1)
    assert np.all(d[:, :2].min(axis=0) <= 0.004 * fn[:2] + 0.1)


def test_limits_on_rig_line():
    rig = load_rig("nominal")
    line = hybrid.modal_line(rig)
    J = np.array([d.ring_inertia_kgm2 for d in rig.dampers])
    f = F.frequency_grid(400, 0.05)
    m = F.frf_model(line, J, f)
    fn = line.omega[1:] / (2 * np.pi)
    fn = fn[fn < 399]
    # k -> 0: a free ring, the line's undamped natural frequencies
    def both(k):  # motor and tool excitation together: every mode shows
        return F.frf(m, k, "e") + F.frf(m, k, "r")

    _match(_peaks(f, both([0.0, 0.0])), fn)
    # k -> inf: the ring locked to the shaft as added inertia
    Madd = line.M + line.B_damper @ np.diag(J) @ line.B_damper.T
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(Madd, line.K)).real)
    fl = np.sqrt(np.clip(w2, 0, None))[1:] / (2 * np.pi)
    fl = fl[fl < 399]
    _match(_peaks(f, both([1e9, 1e9])), fl)
    assert fl[0] < fn[0]


# On the identified nominal rig eq. 10 returns k2 = k_min (its objective is
# flat there: the tie-break fragility of docs/identification.md, left to its
# own issue), so the interior property is checked on the assumed nominal line.
@pytest.mark.parametrize("name", ["nominal_assumed", "reverse"])
def test_eq10_optimum_strictly_inside(name):
    rig = load_rig(name)
    # a range wide enough to contain the FRF optimum of both layouts
    rig = with_parameters(rig, {"dampers[0].k_max": 400.0,
                                "dampers[1].k_max": 400.0})
    s = CL.control_setup(rig)
    assert np.all(s.passive.k > s.k_min * 1.01)
    assert np.all(s.passive.k < s.k_max * 0.99)
    m = s.model
    # both ends of the range are worse than the optimum for the peaks
    # the dampers can reach (the objective used: peak, or secondary peak
    # when eq. 10's maximum is flat)
    f = m.freq_hz
    out = np.abs(f - s.passive.f_peak_hz) > 0.1 * s.passive.f_peak_hz

    def crit(k):
        r = F.frf(m, np.asarray(k, float), "r")
        return r[out].max() if s.passive.tie_break else r.max()

    c0 = crit(s.passive.k)
    assert crit(s.k_min) > 1.05 * c0 and crit(s.k_max) > 1.05 * c0
    assert s.passive.peak <= s.passive.grid_peak.max()


def test_controllers_never_leave_range(nominal):
    rig, setup = nominal
    ctrl = CL.make_controller(rig, "semi-active", setup=setup)
    names = tuple(s.name for s in rig.sensors)
    rng = np.random.default_rng(3)
    weird = [0.0, -50.0, np.nan, np.inf, -np.inf, 1e300, -1e300, 1e-300]
    for i in range(400):
        v = rng.choice(weird + list(rng.normal(100, 300, 6)), size=len(names))
        t = rng.choice([i * 1e-3, np.nan, -1.0, np.inf])
        k = ctrl(SimpleNamespace(t=t, sensor_names=names, sensor_speeds=v))
        assert k.shape == (2,) and np.all(np.isfinite(k))
        assert np.all(k >= setup.k_min) and np.all(k <= setup.k_max)
    k = ctrl(SimpleNamespace(t=0.0, sensor_names=(), sensor_speeds=None))
    assert np.all(np.isfinite(k)) and np.all(k >= setup.k_min)
    assert CL.make_controller(rig, "off")(None) is None
    kp = CL.make_controller(rig, "passive", setup=setup)(None)
    np.testing.assert_allclose(kp, setup.passive.k)
    with pytest.raises(ValueError):
        CL.make_controller(rig, "active")


@pytest.mark.slow
def test_closed_loop_runs_reduce_vibration(nominal):
    rig, setup = nominal
    cmp = CL.compare(rig, duration_s=0.6, setup=setup)
    results = cmp.traces
    assert cmp.rig == "nominal"
    assert set(cmp.modes) == {"off", "passive", "semi-active"}
    for mode in ("passive", "semi-active"):
        m = cmp.modes[mode]
        assert set(m.segments) == set(rig_seg.name for rig_seg in rig.segments)
        for s in m.segments.values():
            assert np.isfinite(s.total_percent_of_off) and s.peak_over_mn > 0
            assert s.peak_over_mn >= s.peak_dynamic_over_mn * 0.5 > 0
        # damping never pumps energy in: the three together are reduced
        assert m.dynamic_percent_of_off < 100.0
        assert m.resonant_percent_of_off < 100.0
        assert np.isfinite(m.dynamic_startup_percent_of_off)
        assert np.isfinite(m.dynamic_steady_percent_of_off)
        k = results[mode].k_command[1:]  # row 0: before the first call
        assert np.all(k >= setup.k_min - 1e-12) and np.all(k <= setup.k_max + 1e-12)
    assert cmp.modes["off"].dynamic_percent_of_off == pytest.approx(100.0)
    assert cmp.to_json()["window_s"] == [0.0, pytest.approx(0.6)]
    assert np.all(results["off"].k_effective == 0.0)
    log = cmp.controllers["semi-active"].log
    assert len(log) >= 590
    # uses only speeds: the same commands from a sample stripped of all
    # plant internals
    ctrl2 = CL.make_controller(rig, "semi-active", setup=setup)
    pl = plant.Plant(rig)
    s = pl.sample()
    k_full = CL.make_controller(rig, "semi-active", setup=setup)(s)
    k_bare = ctrl2(SimpleNamespace(t=s.t, sensor_names=s.sensor_names,
                                   sensor_speeds=s.sensor_speeds))
    np.testing.assert_array_equal(k_full, k_bare)


def test_eq9_solve_matches_direct_frf_minimum(nominal):
    rig, setup = nominal
    m, law = setup.model, setup.law
    from mrdrive_core.control import estimator as E
    st = E.EstimatorState()
    st, sp = E.update(setup.estimator, st, 0.0, [50.0, 50, 50, 45, 50, 45])
    k = C.solve_eq9(law, sp.e, sp.r)
    df = setup.table.df_hz

    def cost(kk):
        return sp.e @ (F.frf(m, kk, "e") * df) + sp.r @ (F.frf(m, kk, "r") * df)

    fine = np.geomspace(setup.k_min[0], setup.k_max[0], 25)
    best = min(cost(np.array([a, b])) for a in fine for b in fine)
    assert cost(k) <= best * 1.01


def test_sweep_grid_and_dask_message():
    from mrdrive_core.experiments import sweep
    rig = load_rig("nominal")
    res = sweep.sweep(rig, [0.02, 4.0], [4.0], duration_s=0.2, workers=1)
    assert res.rms_over_mn.shape == (2, 1, 3)
    assert res.rms_all_over_mn.shape == (2, 1)
    # the RMS of the three together is the quadratic mean of the segments'
    np.testing.assert_allclose(res.rms_all_over_mn,
                               np.sqrt(np.mean(res.rms_over_mn ** 2, axis=2)))
    d = res.as_dict()
    assert d["best"]["k"] in ([0.02, 4.0], [4.0, 4.0])
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        with pytest.raises(RuntimeError, match="dask"):
            sweep.sweep(rig, [1.0], [1.0], duration_s=0.1,
                        scheduler="tcp://127.0.0.1:1")


def _chain_line(J, k):
    """Free-free chain of inertias J [kg m^2] and springs k [N m/rad]; motor
    torque on the first, tool on the last, one damper on the second; the
    segments are the springs, T_i = k_i (q_i - q_{i+1})."""
    from mrdrive_core.model.linear import LinearLine
    n = len(J)
    K = np.zeros((n, n))
    S = np.zeros((n - 1, n))
    for i, ki in enumerate(k):
        K[i:i + 2, i:i + 2] += ki * np.array([[1.0, -1.0], [-1.0, 1.0]])
        S[i, i], S[i, i + 1] = ki, -ki
    e = np.eye(n)
    return LinearLine(kind="fem", M=np.diag(J), C=np.zeros((n, n)), K=K,
                      b_motor=e[0], b_tool=e[-1], B_damper=e[:, 1:2],
                      C_sensor=e[:1], S_k=S, S_c=np.zeros_like(S),
                      sensor_names=("motor",),
                      segment_names=tuple(f"s{i}" for i in range(n - 1)),
                      damper_names=("d",), omega=np.zeros(n))


def test_static_response_is_the_rigid_line_torque():
    """Closed form: under external torques F_j on a rigid chain the
    acceleration is a = sum F / sum J and the torque in the spring after
    inertia i is sum_{j<=i} (F_j - J_j a) (inertia relief)."""
    J = np.array([0.02, 0.01, 0.05, 0.03])
    line = _chain_line(J, [3e4, 5e3, 2e5])
    t = np.linspace(0.0, 1.0, 7)
    Te, Mr, Md = 30 + 5 * t, 10 - 3 * t, np.sin(7 * t)[:, None]
    res = SimpleNamespace(motor_torque=Te, retarding_torque=Mr, damper_torques=Md)
    got = CL.static_response(line, res)
    F = np.stack([Te, Md[:, 0], np.zeros_like(t), -Mr], axis=1)
    a = F.sum(axis=1) / J.sum()
    want = np.cumsum(F - np.outer(a, J), axis=1)[:, :-1]
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    # independent of the stiffnesses (a statically determinate chain)
    np.testing.assert_allclose(CL.static_response(_chain_line(J, [1.0, 2.0, 3.0]), res),
                               want, rtol=1e-7, atol=1e-7 * np.abs(want).max())


def test_ring_authority_two_inertia_closed_form():
    """J1 -k- J2, ring J_r on J2 (the chain's damper node): omega^2 =
    k (J1 + J2)/(J1 J2) and the M-normalised mode has
    Theta(J2)^2 = J1 / (J2 (J1 + J2))."""
    from mrdrive_core.experiments import ring_authority
    J1, J2, k, Jr = 0.03, 0.05, 2e4, 0.004
    line = _chain_line(np.array([J1, J2]), [k])
    (m,) = ring_authority.ring_authority(line, [Jr])
    w = np.sqrt(k * (J1 + J2) / (J1 * J2))
    mu = Jr * J1 / (J2 * (J1 + J2))
    assert m["f_hz"] == pytest.approx(w / (2 * np.pi), rel=1e-9)
    assert m["mu"] == pytest.approx(mu, rel=1e-9)
    assert m["zeta_added_max"] == pytest.approx(mu / (2 * (2 + mu)), rel=1e-9)
    assert m["zeta"] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(m["k_opt"], Jr * w * np.sqrt(2 / ((1 + mu) * (2 + mu))))


def test_band_shares_of_two_tones():
    """A 40 Hz tone of amplitude 2 and a 120 Hz tone of amplitude 1: energy
    shares 4/5 and 1/5 (the quasi-static low-pass removes neither)."""
    from mrdrive_core.experiments import ring_authority
    t = np.arange(0, 2.0, 1 / 2000)
    x = 2 * np.sin(2 * np.pi * 40 * t) + np.sin(2 * np.pi * 120 * t)
    # a 1 Hz quasi-static low-pass passes < 1e-3 of either tone
    res = SimpleNamespace(t=t, segment_torques=x[:, None], segment_names=("s",),
                          quasi_static_cutoff_hz=1.0)
    sh = ring_authority.band_shares(res, [(30, 55), (100, 140), (200, 400)])["s"]
    np.testing.assert_allclose(sh, [0.8, 0.2, 0.0], atol=2e-3)


def test_with_dampers_survives_with_parameters():
    """A damper change is part of the rig's data: a later parameter change
    (which rebuilds the rig from its data) keeps it."""
    from mrdrive_core.experiments import ring_authority
    from mrdrive_core.model.rig import load_rig, with_parameters

    r = ring_authority.with_dampers(load_rig("nominal"), ring_inertia_kgm2=0.02, k_max=50.0)
    r2 = with_parameters(r, {"elements[overload_coupling].damping_nms_rad": 0.03})
    assert [d.ring_inertia_kgm2 for d in r2.dampers] == [0.02, 0.02]
    assert [d.k_max for d in r2.dampers] == [50.0, 50.0]
    assert r2.element("overload_coupling").damping_nms_rad == 0.03
