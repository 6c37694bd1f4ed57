"""Fatigue core: closed-form checks of rainflow, Goodman, Basquin, Miner."""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
import pytest

from mrdrive_core.analysis import fatigue as fa

Segment = namedtuple("Segment", "name x_m outer_radius_m polar_moment_m4 "
                                "stress_concentration description")

R = 0.015
SEG = Segment("test", 0.1, R, math.pi * R ** 4 / 2, 1.0, "solid shaft")
SN = fa.SNCurve(material="steel", source="test", shear_fatigue_coefficient_pa=
                600e6, basquin_exponent=-0.09, ultimate_shear_strength_pa=
                0.8 * 650e6, endurance_cycles=2e6)


def test_shear_stress_solid_shaft_closed_form():
    torque = np.array([0.0, 21.5, -100.0])
    tau = fa.shear_stress(torque, SEG)
    np.testing.assert_allclose(tau, 16 * torque / (math.pi * (2 * R) ** 3))
    notched = SEG._replace(stress_concentration=1.7)
    np.testing.assert_allclose(fa.shear_stress(torque, notched), 1.7 * tau)
    with pytest.raises(ValueError):
        fa.shear_stress(torque, SEG._replace(stress_concentration=0.5))


def test_hand_counted_history():
    # ASTM E1049-85 style history, counted by hand with the 5.4.4 rules:
    # half 3 (-2..1), half 4 (1..-3), full 4 (-1..3), half 8 (-3..5), then
    # residue halves 9 (5..-4), 8 (-4..4), 6 (4..-2).
    ranges, means, counts = fa.rainflow_cycles([-2, 1, -3, 5, -1, 3, -4, 4, -2])
    got = {}
    for r, c in zip(ranges, counts):
        got[r] = got.get(r, 0.0) + c
    assert got == {3.0: 0.5, 4.0: 1.5, 6.0: 0.5, 8.0: 1.0, 9.0: 0.5}
    full = counts == 1.0
    assert ranges[full].tolist() == [4.0] and means[full].tolist() == [1.0]
    # interior samples between the turning points change nothing
    dense = np.interp(np.linspace(0, 8, 801), np.arange(9),
                      [-2, 1, -3, 5, -1, 3, -4, 4, -2])
    r2, m2, c2 = fa.rainflow_cycles(dense)
    np.testing.assert_allclose(sorted(r2), sorted(ranges))
    assert c2.sum() == counts.sum()
    # the rainflow matrix bins exactly these counts
    cd = fa.stress_damage([-2, 1, -3, 5, -1, 3, -4, 4, -2], SN)
    mat = fa.rainflow_matrix(cd, np.arange(0, 11), np.arange(-5, 6))
    assert mat.sum() == 4.0 and mat[4].sum() == 1.5
    with pytest.raises(ValueError):
        fa.rainflow_cycles([0.0, np.nan, 1.0])


@pytest.mark.parametrize("mean_pa", [0.0, 80e6, -80e6])
def test_constant_amplitude_sine_count_and_miner(mean_pa):
    n_periods, amp = 50, 120e6
    t = np.arange(n_periods * 40 + 1) / 40.0       # 40 samples a period
    x = mean_pa + amp * np.cos(2 * np.pi * t)      # starts and ends at a peak
    ranges, means, counts = fa.rainflow_cycles(x)
    assert counts.sum() == n_periods
    np.testing.assert_allclose(ranges, 2 * amp, rtol=1e-12)
    np.testing.assert_allclose(means, mean_pa, atol=1e-6 * amp)
    cd = fa.stress_damage(x, SN)
    a_eq = amp / (1 - abs(mean_pa) / SN.ultimate_shear_strength_pa)
    n_f = 0.5 * (a_eq / SN.shear_fatigue_coefficient_pa) ** (1 / SN.basquin_exponent)
    assert cd.total == pytest.approx(n_periods / n_f, rel=1e-9)


def test_zero_torque_zero_damage():
    t = np.linspace(0, 2, 2001)
    sd = fa.segment_damage(t, np.zeros_like(t), SEG, SN, steady_from_s=1.0)
    assert sd.damage_per_startup == 0.0 and sd.damage_per_hour == 0.0
    assert fa.miner_damage([], []) == 0.0
    assert fa.basquin_cycles_to_failure(0.0, SN) == math.inf


def test_basquin_and_goodman_closed_form():
    n = np.array([1e3, 1e6, 1e9])
    a = fa.basquin_amplitude(n, SN)
    np.testing.assert_allclose(fa.basquin_cycles_to_failure(a, SN), n, rtol=1e-10)
    assert a[0] == pytest.approx(600e6 * (2e3) ** -0.09)
    tau_u = SN.ultimate_shear_strength_pa
    assert fa.goodman_equivalent_amplitude(50e6, 0.0, tau_u) == 50e6
    assert fa.goodman_equivalent_amplitude(50e6, tau_u / 2, tau_u) == pytest.approx(100e6)
    assert fa.goodman_equivalent_amplitude(50e6, -tau_u / 2, tau_u) == pytest.approx(100e6)
    assert fa.goodman_equivalent_amplitude(50e6, tau_u, tau_u) == math.inf
    # elementary Miner: an amplitude below the endurance amplitude still counts
    small = 0.5 * SN.endurance_amplitude_pa
    assert 0 < fa.miner_damage([1.0], fa.basquin_cycles_to_failure(small, SN))


def test_sn_curve_from_rig_mapping():
    sn = fa.sn_curve_from_rig({"material": "C45", "source": "x",
                               "ultimate_tensile_strength_pa": 650e6,
                               "shear_fatigue_coefficient_pa": 600e6,
                               "basquin_exponent": -0.09,
                               "endurance_cycles": 2e6})
    assert sn.ultimate_shear_strength_pa == pytest.approx(520e6)
    with pytest.raises(ValueError):
        fa.sn_curve_from_rig({"basquin_exponent": 0.1,
                              "shear_fatigue_coefficient_pa": 1.0,
                              "ultimate_tensile_strength_pa": 1.0})


def test_segment_damage_split_and_life_table():
    # start-up: 10 cycles of 100 MPa; steady: 2 s of 20 cycles/s of 50 MPa
    fs = 4000.0
    t1 = np.arange(0, 1.0, 1 / fs)
    t2 = np.arange(1.0, 3.0 + 0.5 / fs, 1 / fs)
    k = SEG.polar_moment_m4 / SEG.outer_radius_m        # torque per stress
    tq = np.concatenate([100e6 * np.sin(2 * np.pi * 10 * t1),
                         50e6 * np.sin(2 * np.pi * 20 * (t2 - 1.0))]) * k
    t = np.concatenate([t1, t2])
    sd = fa.segment_damage(t, tq, SEG, SN, steady_from_s=1.0)
    d_cycle = lambda a: 1 / fa.basquin_cycles_to_failure(a, SN)  # noqa: E731
    # 10 full periods from 0 to 0 => 10 cycles up to end effects of a half
    assert sd.damage_per_startup == pytest.approx(10 * d_cycle(100e6), rel=0.06)
    assert sd.damage_per_hour == pytest.approx(20 * 3600 * d_cycle(50e6), rel=0.03)
    # same run scaled by 0.5 in torque: the "controlled" mode
    # (Goodman switched off by a huge tau_u: its factor is not scale-free)
    sn = fa.SNCurve("steel", "test", 600e6, -0.09, 1e30)
    sd = fa.segment_damage(t, tq, SEG, sn, steady_from_s=1.0)
    sd2 = fa.segment_damage(t, 0.5 * tq, SEG, sn, steady_from_s=1.0)
    table = fa.life_table({"test": {"off": sd, "passive": sd2}})
    row = table["test"]["passive"]
    assert row["life_factor_hour_vs_off"] == pytest.approx(
        2 ** (-1 / SN.basquin_exponent), rel=1e-6)   # Basquin: D ~ tau^(-1/b)
    assert row["life_factor_startup_vs_off"] == pytest.approx(
        2 ** (-1 / SN.basquin_exponent), rel=1e-6)
    assert table["test"]["off"]["life_factor_vs_off"] == 1.0
    assert row["life_hours"] == pytest.approx(1 / sd2.damage_per_hour)


def test_run_up_end_from_speed():
    t = np.linspace(0, 2, 2001)
    w = 176.0 * np.minimum(t / 0.5, 1.0)
    assert fa.run_up_end_s(t, w, tol=0.02) == pytest.approx(0.49, abs=2e-3)
    sd = fa.segment_damage(t, np.zeros_like(t), SEG, SN, speed_rad_s=w)
    assert sd.steady_from_s == pytest.approx(0.49, abs=2e-3)


# --- the command on recordings (MCAP with DriveState), no plant needed -------
def _write_recording(path, mode, amp_nm, rig_name="nominal"):
    from mcap_ros2._dynamic import serialize_dynamic
    from mrdrive_core.io import mcaplog

    tname = "mrdrive_msgs/msg/DriveState"
    enc = serialize_dynamic(tname, mcaplog.message_definition(tname))[tname]
    fs, dur, mn = 5000.0, 2.0, 21.5
    t = np.arange(int(dur * fs) + 1) / fs
    w = 176.0 * np.minimum(t / 0.5, 1.0)
    osc = amp_nm * np.sin(2 * np.pi * 60 * t) * np.exp(-t / 0.2) + \
        0.2 * amp_nm * np.sin(2 * np.pi * 42.6 * t)
    tq = np.stack([mn + osc, mn + 0.5 * osc, np.full_like(t, mn)], axis=1)
    names = ["between_dampers", "overload_coupling", "brake_input"]
    with mcaplog.McapLog(path, {"mode": mode, "rig_name": rig_name},
                         background_flush=False) as log:
        cid = log.add_topic("/drive_state", tname, type_hash_str="")
        for i in range(t.size):
            ns = int(round(t[i] * 1e9)) + 1_000_000_000
            log.write(cid, enc({
                "header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9},
                           "frame_id": ""},
                "sensor_names": ["motor"], "sensor_speeds": [w[i]],
                "damper_names": [], "ring_speeds": [], "damper_torques": [],
                "k_effective": [], "segment_names": names,
                "segment_torques": tq[i].tolist(), "motor_torque": 0.0,
                "retarding_torque": 0.0, "motor_currents": []}), ns)
    return t, tq


@pytest.mark.slow
def test_fatigue_command_on_recordings(tmp_path, capsys):
    import argparse
    import json as _json

    from mrdrive_cli import cmd_fatigue
    from mrdrive_core.model import rig as rigmod

    f_off, f_pas = tmp_path / "off.mcap", tmp_path / "passive.mcap"
    _write_recording(f_off, "off", 40.0)
    _write_recording(f_pas, "passive", 20.0)
    parser = argparse.ArgumentParser()
    cmd_fatigue.add_arguments(parser)
    args = parser.parse_args(["--mcap", str(f_off), str(f_pas), "--json",
                              "--upsample", "1", "--plot", str(tmp_path / "fig")])
    assert cmd_fatigue.run(args) == 0
    out = _json.loads(capsys.readouterr().out)
    segs = out["segments"]
    assert set(segs) == {"between_dampers", "overload_coupling", "brake_input"}
    for seg in segs.values():
        for mode in ("off", "passive"):
            assert {"damage_per_startup", "damage_per_hour",
                    "life_factor_vs_off"} <= set(seg[mode])
    # constant torque: no cycles beyond the start-up half cycle, no steady damage
    assert segs["brake_input"]["off"]["damage_per_hour"] == 0.0
    # steady part: constant mean, amplitudes halved => D ratio 2^(-1/b)
    rig = rigmod.load_rig("nominal")
    b = fa.sn_curve_from_rig(rig.fatigue).basquin_exponent
    assert segs["between_dampers"]["passive"]["life_factor_hour_vs_off"] == \
        pytest.approx(2 ** (-1 / b), rel=2e-2)
    assert segs["between_dampers"]["off"]["life_factor_vs_off"] == 1.0
    assert out["steady_from_s"]["off"] == pytest.approx(0.49, abs=2e-3)
    assert (tmp_path / "fig" / "fatigue_nominal.png").stat().st_size > 0
    # the readable table works too; by default the 5 kHz record is upsampled
    args = parser.parse_args(["--mcap", str(f_off)])
    assert cmd_fatigue.run(args) == 0
    cap = capsys.readouterr()
    assert "between_dampers" in cap.out and "upsampled x2" in cap.err


def test_result_of_traces_and_report_section():
    from mrdrive_core.experiments import fatigue as fr
    from mrdrive_core.io.channels import Schema, Trace
    from mrdrive_core.model import rig as rigmod

    rig = rigmod.load_rig("nominal")
    t = np.linspace(0, 1.0, 10001)
    w = 176.0 * np.minimum(t / 0.3, 1.0)
    names = tuple(s.name for s in rig.segments)
    schema = Schema(("motor",), (), names)

    def sim(a):
        tq = 21.5 + a * np.sin(2 * np.pi * 50 * t)[:, None] * np.ones(len(names))
        data = np.zeros((t.size, schema.n_columns))
        data[:, 0] = t
        data[:, schema.columns("sensor_speeds")] = w[:, None]
        data[:, schema.columns("segment_torques")] = tq
        return Trace(schema, data)

    res = fr.result_of_traces(rig, {"off": sim(30.0), "passive": sim(0.0)})
    seg = res["segments"][names[0]]
    assert seg["passive"]["damage_per_hour"] == 0.0
    assert seg["passive"]["life_factor_hour_vs_off"] == math.inf
    md = fr.markdown_section([res])
    assert "## Fatigue durability" in md and f"| {names[0]} | passive |" in md


def test_band_limited_upsample_recovers_peaks():
    # 296.4 Hz (the third mode) recorded at 1 kHz: raw samples miss the peaks
    fs, f, amp = 1000.0, 296.4, 100e6
    t = np.arange(2000) / fs
    x = amp * np.sin(2 * np.pi * f * t + 0.3)
    r_raw, _, _ = fa.rainflow_cycles(x)
    assert np.median(r_raw) < 0.95 * 2 * amp
    tf, xf = fa.band_limited_upsample(t, x, 10)
    assert tf[-1] <= t[-1] and np.allclose(np.diff(tf), 1e-4)
    inner = (tf > 0.05) & (tf < t[-1] - 0.05)          # away from the ends
    r, _, c = fa.rainflow_cycles(xf[inner])
    full = c == 1.0
    np.testing.assert_allclose(r[full], 2 * amp, rtol=0.01)
    # jittered time stamps go through a uniform grid first
    tj = t + np.random.default_rng(0).uniform(-5e-5, 5e-5, t.size)
    tj[0], tj[-1] = t[0], t[-1]
    tf2, xf2 = fa.band_limited_upsample(tj, amp * np.sin(2 * np.pi * 20 * tj), 4)
    mid = (tf2 > 0.05) & (tf2 < t[-1] - 0.05)         # FIR end effects aside
    np.testing.assert_allclose(xf2[mid], amp * np.sin(2 * np.pi * 20 * tf2[mid]),
                               atol=0.01 * amp)


def test_recorded_1khz_run_matches_direct_simulation(tmp_path):
    """The plant's run written as the graph records it (DriveState at 1 kHz)
    and analysed with --mcap gives the damage of the 10 kHz simulation."""
    plant = pytest.importorskip("mrdrive_core.plant.plant")
    from mcap_ros2._dynamic import serialize_dynamic

    from mrdrive_core.experiments import fatigue as cf
    from mrdrive_core.io import mcaplog
    from mrdrive_core.model import rig as rigmod

    rig = rigmod.load_rig("nominal")
    res = plant.simulate(rig, duration_s=1.5, output_rate_hz=10000)
    direct = cf.result_of_traces(rig, {"off": res})["segments"]
    tname = "mrdrive_msgs/msg/DriveState"
    enc = serialize_dynamic(tname, mcaplog.message_definition(tname))[tname]
    path = tmp_path / "rec.mcap"
    with mcaplog.McapLog(path, {"mode": "off", "rig_name": "nominal"},
                         background_flush=False) as log:
        cid = log.add_topic("/drive_state", tname, type_hash_str="")
        for i in range(0, res.t.size, 10):
            ns = int(round(res.t[i] * 1e9))
            log.write(cid, enc({
                "header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9},
                           "frame_id": "nominal"},
                "sensor_names": list(res.sensor_names),
                "sensor_speeds": res.sensor_speeds[i].tolist(),
                "damper_names": [], "ring_speeds": [], "damper_torques": [],
                "k_effective": [], "segment_names": list(res.segment_names),
                "segment_torques": res.segment_torques[i].tolist(),
                "motor_torque": 0.0, "retarding_torque": 0.0,
                "motor_currents": []}), ns + 1)
    ratios = {}
    for up in (1, None):
        run, _ = cf.recorded_run(path)
        _, table, _ = cf.analyse(rig, [cf.upsample_run(run, up)])
        ratios[up] = {s: table[s]["off"]["damage_per_startup"]
                      / direct[s]["off"]["damage_per_startup"] for s in table}
    print("\n1 kHz record / 10 kHz sim, damage per start-up:", ratios)
    for seg, r in ratios[None].items():
        assert abs(r - 1) < 0.1, seg                   # reconstructed: close
        assert abs(r - 1) <= abs(ratios[1][seg] - 1) + 0.02, seg
