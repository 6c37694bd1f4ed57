"""Real sensing (issue 21, item 4): encoder counts, torque meters, the rig
file's ``sensing`` section (model.sensing, plant.sensing)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mrdrive_core.model import sensing as ms
from mrdrive_core.model.rig import RigError, load_rig, rig_from_dict


def _sensed(base="nominal", **section):
    rig = load_rig(base)
    data = dict(rig.data)
    data["sensing"] = {"model": "rig", **section}
    return rig_from_dict(data, source=f"{base} (sensed)")


# -- encoders: exact count arithmetic -----------------------------------------
def test_count_speed_of_a_constant_speed_shaft_is_the_count_difference():
    """theta = w t: the count is floor(w t 4 L / 2 pi) and the speed of each
    period is 2 pi (c_k - c_k-1) / (4 L T), exactly; over K periods the mean
    speed is w within one quantisation step 2 pi / (4 L K T)."""
    lines, T = 2048, 1e-3
    cpr = 4 * lines
    w = 2 * math.pi * (23 + 0.3712345) / (cpr * T)     # 23.37 counts per period
    t = np.arange(51) * T
    c = ms.encoder_count(w * t, lines)
    expect = np.floor(w * t * cpr / (2 * math.pi))
    assert np.array_equal(c, expect.astype(np.int64))
    v = ms.count_speed(c[1:], c[:-1], lines, T)
    assert set(np.round(v * cpr * T / (2 * math.pi)).astype(int)) <= {23, 24}
    assert abs(v.mean() - w) <= 2 * math.pi / (cpr * 50 * T) + 1e-12
    assert np.allclose(ms.count_angle(c, lines), 2 * math.pi * expect / cpr, rtol=0, atol=1e-12)


def test_sensors_on_a_rigidly_rotating_plant_read_the_closed_form():
    """A plant state of rigid rotation theta(t) = w t (the hybrid line's mode
    0, rings at w): every encoder reads the closed-form counts and speeds,
    the torque meters read only their noise, the unmeasured fields are NaN."""
    from mrdrive_core.io.channels import absent
    from mrdrive_core.plant.plant import Plant
    from mrdrive_core.plant.sensing import Sensors

    rig = _sensed(torque_noise_nm=0.0)
    plant = Plant(rig, kernel="numpy")
    T = 1e-3
    sen = Sensors.of(plant, T)
    assert sen.schema.sensor_names == ("motor", "damper_1", "damper_2", "tool")
    assert sen.schema.segment_names == ("coupling_1", "coupling_2")
    lines = rig.sensing.encoder_lines
    cpr = 4 * lines
    w = 2 * math.pi * (180 + 0.3712345) / (cpr * T)
    phi0 = float(plant.params.Cs[0, 0])     # the rigid-body mode's angle per unit
    assert np.allclose(plant.params.Cs[:, 0], phi0)
    prev = None
    for k in range(40):
        th = w * k * T
        q = np.zeros(plant.n)
        qd = np.zeros(plant.n)
        q[0], qd[0] = th / phi0, w / phi0
        plant.set_state(q=q, qdot=qd, ring_speeds=np.full(plant.nd, w))
        s = sen.measure(plant)
        c = np.floor(plant.params.Cs[[0, 1, 2, 3]] @ q * cpr / (2 * math.pi))
        assert np.array_equal(s.sensor_angles, 2 * math.pi * c / cpr)
        if prev is None:
            assert np.array_equal(s.sensor_speeds, np.zeros(4))   # at rest before t = 0
        else:
            assert np.array_equal(s.sensor_speeds, 2 * math.pi * (c - prev) / (cpr * T))
            ring_c = np.floor(np.full(2, th) * cpr / (2 * math.pi))
            ring_p = np.floor(np.full(2, th - w * T) * cpr / (2 * math.pi))
            assert np.allclose(s.ring_speeds, 2 * math.pi * (ring_c - ring_p) / (cpr * T),
                               rtol=0, atol=2 * math.pi / (cpr * T) + 1e-9)
        prev = c
        assert np.allclose(s.segment_torques, 0.0, atol=1e-6 * abs(w))   # no twist
        for ch in ("damper_torques", "k_effective", "motor_currents", "motor_torque",
                   "retarding_torque"):
            assert absent(s, ch), ch


# -- torque meters --------------------------------------------------------------
def test_torque_meter_noise_statistics_and_seed():
    """Zero torque through a wide-band meter: the readings are N(0, sigma^2)
    (mean within 5 standard errors, sigma within 5 %); the same seed gives
    the same readings, another seed others."""
    sigma, n = 0.05, 20000
    m = ms.TorqueMeters(2, 1e9, sigma, seed=7, dt_s=1e-3)
    x = np.array([m.update([0.0, 0.0]) for _ in range(n)])
    assert np.all(np.abs(x.mean(axis=0)) < 5 * sigma / math.sqrt(n))
    assert np.all(np.abs(x.std(axis=0) / sigma - 1.0) < 0.05)
    again = ms.TorqueMeters(2, 1e9, sigma, seed=7, dt_s=1e-3)
    assert np.array_equal(np.array([again.update([0.0, 0.0]) for _ in range(n)]), x)
    other = ms.TorqueMeters(2, 1e9, sigma, seed=8, dt_s=1e-3)
    assert not np.array_equal(other.update([0.0, 0.0]), x[0])


def test_torque_meter_low_pass_step_response():
    """Noise-free meter of bandwidth f: a unit step reads 1 - exp(-2 pi f k T)."""
    f, T = 200.0, 1e-3
    m = ms.TorqueMeters(1, f, 0.0, seed=0, dt_s=T)
    y = np.array([m.update([1.0])[0] for _ in range(20)])
    k = np.arange(1, 21)
    assert np.allclose(y, 1.0 - np.exp(-2 * math.pi * f * k * T), rtol=0, atol=1e-12)


def test_meter_readings_reproducible_through_sensors():
    """Two Sensors of the same rig and seed give the same readings (the
    lockstep graph and the batch run draw the same noise)."""
    from mrdrive_core.plant.plant import Plant
    from mrdrive_core.plant.sensing import Sensors

    rig = _sensed(seed=3)
    plant = Plant(rig, kernel="numpy")
    a, b = Sensors.of(plant, 1e-3), Sensors.of(plant, 1e-3)
    ra = [a.measure(plant).segment_torques for _ in range(5)]
    rb = [b.measure(plant).segment_torques for _ in range(5)]
    assert np.array_equal(ra, rb) and np.std(ra) > 0
    a.reset()
    assert np.array_equal([a.measure(plant).segment_torques for _ in range(5)], ra)


# -- the rig file ----------------------------------------------------------------
def test_default_sensing_is_ideal_and_bundled_sensed_rigs_load():
    assert load_rig("nominal").sensing == ms.SensingSpec()
    assert not load_rig("nominal").sensing.real
    for name in ("nominal_sensed", "reverse_sensed", "nominal_bingham_sensed",
                 "reverse_bingham_sensed"):
        s = load_rig(name).sensing
        assert s.real and s.encoder_lines == 2048
        assert s.torque_meters == ("coupling_1", "coupling_2")


@pytest.mark.parametrize("section, path, reason", [
    ({"model": "perfect"}, "sensing.model", "must be one of ideal, rig"),
    ({"encoder_lines": 0}, "sensing.encoder_lines", "whole number >= 1"),
    ({"encoder_lines": 20.5}, "sensing.encoder_lines", "whole number >= 1"),
    ({"encoders": ["motor", "shaft_b"]}, "sensing.encoders[1]", "no sensor"),
    ({"encoders": ["motor", "motor"]}, "sensing.encoders[1]", "duplicate"),
    ({"encoders": "motor"}, "sensing.encoders", "list of names"),
    ({"encoders": []}, "sensing.encoders", "at least one encoder"),
    ({"torque_meters": ["shaft_b"]}, "sensing.torque_meters[0]", "no coupling element"),
    ({"torque_noise_nm": -0.1}, "sensing.torque_noise_nm", ">= 0"),
    ({"torque_bandwidth_hz": 0}, "sensing.torque_bandwidth_hz", "> 0"),
    ({"seed": -1}, "sensing.seed", ">= 0"),
    ({"encoder": 2048}, "sensing.encoder", "unknown field"),
])
def test_rig_file_errors_name_field_and_reason(section, path, reason):
    with pytest.raises(RigError) as exc:
        _sensed(**section)
    errs = exc.value.errors
    assert len(errs) == 1, errs
    assert errs[0][0] == path and reason in errs[0][1], errs


def test_sensing_section_must_be_a_mapping():
    data = dict(load_rig("nominal").data)
    data["sensing"] = "rig"
    with pytest.raises(RigError) as exc:
        rig_from_dict(data)
    assert exc.value.errors == [("sensing", "must be a mapping")]
