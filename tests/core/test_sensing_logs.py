"""Absent fields (issue 21, item 4): a log of a rig with real sensing leaves
what the rig does not measure empty; the reader, the estimator, the
controller and the report cope (tests/core/test_sensing.py: the model)."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from mrdrive_core.experiments import closed_loop as cl
from mrdrive_core.io.channels import absent
from mrdrive_core.model.rig import load_rig

DURATION = 0.12


@pytest.fixture(scope="module")
def sensed_runs():
    """{mode: (measured Trace, exact Trace, controller)} of nominal_sensed."""
    rig = load_rig("nominal_sensed")
    out = {}
    for mode in ("passive", "semi-active", "feedback"):
        meas, ctrl = cl.run_mode(rig, mode, duration_s=DURATION, output_rate_hz=1000.0,
                                 measured=True)
        exact, _ = cl.run_mode(rig, mode, duration_s=DURATION, output_rate_hz=1000.0)
        out[mode] = (meas, exact, ctrl)
    return rig, out


def test_estimator_and_controller_run_on_measured_states(sensed_runs):
    """The eq. 9 estimator and the feedback observer read only the encoder
    cross-sections and rings: every command is finite, the states they saw
    carry NaN for the fields a rig does not measure."""
    rig, runs = sensed_runs
    for mode, (meas, exact, ctrl) in runs.items():
        assert meas.sensor_names == ("motor", "damper_1", "damper_2", "tool")
        assert meas.segment_names == ("coupling_1", "coupling_2")
        assert np.isfinite(meas.sensor_speeds).all() and np.isfinite(meas.ring_speeds).all()
        assert np.isfinite(meas.k_command).all(), mode
        for ch in ("damper_torques", "k_effective", "motor_currents", "motor_torque",
                   "retarding_torque"):
            assert absent(meas, ch), (mode, ch)
        # the exact trace is the plant's: full, and the same run
        assert not absent(exact, "motor_torque")
        assert np.array_equal(exact.k_command[1:len(meas)], meas.k_command[1:])


def test_sensing_changes_what_the_controller_sees(sensed_runs):
    """The measured speeds are the count differences (multiples of the
    quantisation step), not the plant's speeds."""
    rig, runs = sensed_runs
    meas = runs["semi-active"][0]
    step = rig.sensing.speed_step(1e-3)
    n = meas.sensor_speeds / step
    assert np.allclose(n, np.round(n), rtol=0, atol=1e-6)
    exact = runs["semi-active"][1].sensor_speeds[:len(meas), :4] / step
    assert not np.allclose(exact, np.round(exact), rtol=0, atol=1e-6)


def test_summarise_a_sensed_log_uses_the_meters_without_resonant(sensed_runs):
    """The measure over a measured trace: the torque meters' dynamic RMS is
    computed, the resonant RMS (needs T_e and M_r) is None, no NaN."""
    rig, runs = sensed_runs
    # an uncontrolled log of the same rig: its meters read through the sensors
    meas_off = _measured_off(rig)
    res = {"off": meas_off, "semi-active": runs["semi-active"][0]}
    summ = cl.summarise(rig, res, t_end=DURATION).to_json()
    for mode, m in summ["modes"].items():
        assert set(m["segments"]) == {"coupling_1", "coupling_2"}
        assert m["resonant_percent_of_off"] is None
        assert m["dynamic_percent_of_off"] is not None and math.isfinite(
            m["dynamic_percent_of_off"])
        assert m["k_mean"] == []


def _measured_off(rig):
    from mrdrive_core.plant.plant import simulate

    return simulate(rig, duration_s=DURATION, output_rate_hz=1000.0, measured=True)


def test_measured_off_run_is_the_uncontrolled_plant(sensed_runs):
    """simulate(measured=True) without a controller: the uncontrolled run
    (k = 0 held period by period) read every period; its plant is the one of
    the ordinary uncontrolled run (the same exact trace)."""
    from mrdrive_core.plant.plant import ClosedLoop, Plant, simulate

    rig, _ = sensed_runs
    meas = _measured_off(rig)
    assert len(meas) == round(DURATION / 1e-3) + 1
    assert np.array_equal(meas.k_command, np.zeros_like(meas.k_command))
    exact = simulate(rig, duration_s=DURATION, output_rate_hz=1000.0)
    plant = Plant(rig)
    run = ClosedLoop(plant, duration_s=DURATION, control_period_s=1e-3,
                     output_rate_hz=1000.0)
    while not run.done:
        run.observe()
        run.step(None)
    assert np.array_equal(run.trace().segment_torques, exact.segment_torques)


def test_a_sensed_recording_reads_back_with_its_empty_fields(sensed_runs, tmp_path):
    """Written as the driver packs it and read back: the measured channels
    equal, the empty ones NaN, the encoder angles present."""
    from mrdrive_core.io.runlog import read_run
    from tests.core.recordings import write_trace

    rig, runs = sensed_runs
    meas = runs["feedback"][0]
    p = write_trace(tmp_path / "sensed.mcap", meas,
                    {"mode": "feedback", "rig_name": "nominal_sensed"})
    log = read_run(p)
    assert log.schema.optional == ("sensor_angles",)
    for ch in ("sensor_speeds", "ring_speeds", "segment_torques", "sensor_angles"):
        assert np.array_equal(getattr(log, ch), getattr(meas, ch)), ch
    for ch in ("damper_torques", "k_effective", "motor_currents", "motor_torque"):
        assert absent(log, ch), ch


def test_an_old_recording_without_the_new_fields_reads(tmp_path):
    """A DriveState definition without coil_currents / sensor_angles (a
    recording made before them): read as before, the optional channels not
    carried."""
    from mrdrive_core.io import mcaplog
    from mrdrive_core.io.runlog import read_run
    from mrdrive_core.plant.plant import simulate
    from tests.core.recordings import DRIVE_STATE, write_trace

    full = mcaplog.message_definition(DRIVE_STATE)
    head, rest = full.split("\n=====", 1)
    old = "\n".join(ln for ln in head.splitlines()
                    if "coil_currents" not in ln and "sensor_angles" not in ln)
    old = old + "\n=====" + rest
    assert "sensor_angles" not in old.split("\n=====")[0]
    tr = simulate(load_rig("nominal"), duration_s=0.01, output_rate_hz=1000.0)
    log = read_run(write_trace(tmp_path / "old.mcap", tr, {"mode": "off"}, definition=old))
    assert log.schema.optional == ()
    assert np.array_equal(log.segment_torques, tr.segment_torques)
    assert np.array_equal(log.motor_currents, tr.motor_currents)


def test_report_names_what_a_sensed_log_cannot_give(sensed_runs):
    """log_gaps and the RMS section of a sensed log: the named segments,
    the resonant RMS, Fig. 4 and Fig. 6 and the fatigue analysis are named
    with their reason; the meters' rows are computed; no 'nan' in the table."""
    from mrdrive_core.experiments import report

    rig, runs = sensed_runs
    meas = runs["semi-active"][0]
    gaps = report.log_gaps(meas, rig)
    assert set(gaps) == {"paper_measure", "fatigue", "drive_torques", "resonant",
                         "k_effective"}
    assert "between_dampers" in gaps["paper_measure"]
    assert report.log_gaps(runs["semi-active"][1], rig) == {}
    summ = cl.summarise(rig, {"off": _measured_off(rig), "semi-active": meas},
                        t_end=DURATION).to_json()
    text = "\n".join(report._rms_section(rig.name, summ, None, gaps, rig))
    assert "Not the paper's segments" in text
    assert "between_dampers (not measured)" in text
    assert "| semi-active | coupling_1 |" in text
    assert not re.search(r"\bnan\b", text.lower())
    assert "\n".join(report._gaps_section(rig.name, gaps)).count("|") > 10


def test_sensed_bingham_set_points_follow_the_drive_map():
    """Real sensing + Bingham: the inverse model's set-points come from the
    measured slip (``rig_set_points``), the naive drive's from the constant
    map (no slip): the naive set-point of a held k is I_max (k - k_off) /
    (k_max - k_off)."""
    from mrdrive_core.model.actuator import actuators_of
    from mrdrive_core.plant.plant import ClosedLoop, Plant
    from mrdrive_core.plant.sensing import measured_slip

    rig = load_rig("nominal_bingham_sensed")
    k = np.array([5.0, 2.0])
    out = {}
    for drive in ("inverse", "naive"):
        plant = Plant(rig, drive=drive)
        run = ClosedLoop(plant, duration_s=0.03, control_period_s=1e-3, output_rate_hz=1000.0)
        while not run.done:
            seen = run.observe()
            run.step(k)
        out[drive] = (plant.current_setpoints, measured_slip(seen, ("damper_1", "damper_2")))
    acts = actuators_of(rig)
    naive = np.array([a.naive_current(kd) for a, kd in zip(acts, k)])
    assert np.allclose(out["naive"][0], naive, rtol=0, atol=1e-12)
    slip = out["inverse"][1]
    inverse = np.array([a.current_for(kd, s) for a, kd, s in zip(acts, k, slip)])
    assert np.allclose(out["inverse"][0], inverse, rtol=0, atol=1e-12)
    assert not np.allclose(out["inverse"][0], out["naive"][0])
