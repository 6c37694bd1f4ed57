"""The plant's serialised DriveState (``mrdrive_common.state_wire.StateWire``)
against the message ``state_message`` builds: deserialised by rclpy it is
that message, field for field and bit for bit (NaN included), for the ideal
and the rig's sensing, current-driven dampers, and channels that become
empty or NaN mid-run; and the JointState mirror built from it is the
mirror of that message."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mrdrive_common.joint_states import JointAngles, joint_state_mirror, ring_speeds_of
from mrdrive_common.messages import state_message
from mrdrive_common.state_wire import StateWire
from mrdrive_msgs.msg import DriveState
from rclpy.serialization import deserialize_message


def _bits(v):
    return np.asarray(v, dtype=float).tobytes()


def _assert_same(got, ref) -> None:
    assert got.header == ref.header
    for field in ref.get_fields_and_field_types():
        if field == "header":
            continue
        a, b = getattr(got, field), getattr(ref, field)
        if isinstance(b, float):
            assert _bits(a) == _bits(b), field
        elif hasattr(b, "typecode"):        # float64[]: array('d')
            assert len(a) == len(b) and _bits(list(a)) == _bits(list(b)), field
        else:
            assert list(a) == list(b), field


def _samples(rig: str, n: int = 40, nan: bool = True):
    """n states of a run of ``rig`` with changing k, some made NaN: a whole
    channel (then not measured: empty), one value, a scalar."""
    from mrdrive_sim.backend import SimBackend

    b = SimBackend(rig=rig)
    b.start()
    for i in range(n):
        b.write(np.array([0.5 + 0.1 * i, 9.0 - 0.1 * i]))
        s = b.read()
        sc = s.schema
        if nan and i == 20:
            s.data[sc.columns("ring_speeds")] = np.nan
        if nan and i == 21:
            s.data[sc.columns("motor_torque")] = np.nan
            s.data[sc.columns("sensor_speeds").start] = np.nan
        if nan and i == 22:
            s.data[sc.columns("segment_torques")] = np.inf
        yield s


@pytest.mark.parametrize("rig", ["nominal", "nominal_bingham", "nominal_sensed"])
def test_the_serialised_state_is_the_message(rig):
    wire = StateWire(frame_id="the_rig")
    seen_empty = set()
    for s in _samples(rig):
        data, ns = wire.pack(s)
        ref = state_message(s, frame_id="the_rig")
        got = deserialize_message(data, DriveState)
        _assert_same(got, ref)
        assert ns == ref.header.stamp.sec * 1_000_000_000 + ref.header.stamp.nanosec
        seen_empty |= {f for f in ("ring_speeds", "coil_currents", "sensor_angles")
                       if not len(getattr(ref, f))}
    assert "ring_speeds" in seen_empty     # the NaN channel went empty, and back


def test_the_joint_state_mirror_from_the_wire_is_the_messages():
    wire = StateWire(frame_id="nominal")
    by_msg, by_wire = JointAngles(), JointAngles()
    for s in _samples("nominal", nan=False):
        _, ns = wire.pack(s)
        msg = state_message(s, frame_id="nominal")
        a = by_msg.update(msg)
        b = by_wire.update_speeds(ns, wire.values("sensor_speeds") + ring_speeds_of(
            wire.values("ring_speeds"), len(wire.names("damper_names"))),
            len(wire.names("segment_names")))
        assert _bits(a) == _bits(b)
        ref, got = joint_state_mirror(msg, a), joint_state_mirror(wire.view(), b)
        assert got.header == ref.header and list(got.name) == list(ref.name)
        for f in ("position", "velocity", "effort"):
            assert _bits(list(getattr(got, f))) == _bits(list(getattr(ref, f))), f
    assert not math.isnan(a[0]) and a[0] != 0.0   # the angles did integrate


@pytest.mark.parametrize("rig", ["nominal", "nominal_sensed"])
def test_the_head_read_from_the_bytes_is_the_messages(rig):
    # the estimator reads stamp, frame_id, sensor_names and sensor_speeds from
    # the bytes: of the plant's wire and of rclpy's own serialisation (whose
    # padding bytes are not zeroed, so the cached prefix is re-read)
    from mrdrive_common.state_wire import StateHead
    from rclpy.serialization import serialize_message

    wire, head = StateWire(frame_id=rig), StateHead()
    for s in _samples(rig):
        ref = state_message(s, frame_id=rig)
        for data in (wire.pack(s)[0], serialize_message(ref)):
            sec, nsec, frame, names, speeds = head.read(data)
            assert (sec, nsec) == (ref.header.stamp.sec, ref.header.stamp.nanosec)
            assert frame == rig and names == tuple(ref.sensor_names)
            assert _bits(list(speeds)) == _bits(list(ref.sensor_speeds))
    data = wire.pack(s)[0]
    assert head.read(b"\x00\x00" + data[2:]) is None      # not little-endian CDR
    assert head.read(data[:40]) is None                     # cut short
    assert head.read(data) is not None                      # and back
