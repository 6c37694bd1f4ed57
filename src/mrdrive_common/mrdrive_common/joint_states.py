"""The sensor_msgs/JointState mirror of a DriveState, for off-the-shelf tools.

Joint names carry the kind of the quantity as a suffix, so that they are
unique even where a sensor and a segment share a name (the nominal rig has
a sensor and a segment both called ``brake_input``):

=====================  =============  =================  ====================
joint                  position [rad] velocity [rad/s]   effort [N*m]
=====================  =============  =================  ====================
``<sensor>_sensor``    angle          measured speed     NaN
``<damper>_ring``      angle          ring speed         NaN
``<segment>_segment``  NaN            NaN                elastic torque
=====================  =============  =================  ====================

in this order (sensors, rings, segments).  The angles are the speeds
integrated over the state stamps by the publisher (:class:`JointAngles`,
trapezoidal rule, 0 at the first state and anew after a jump back in
time); NaN where the speed is not measured (NaN), so that
robot_state_publisher, which ignores a JointState whose ``position`` does
not hold one value per name, takes every message.  A plant or
a real-rig driver publishes it with ``contract.JOINT_STATE_QOS``.
"""
from __future__ import annotations

import math
from functools import lru_cache

from sensor_msgs.msg import JointState

SENSOR_SUFFIX, RING_SUFFIX, SEGMENT_SUFFIX = "_sensor", "_ring", "_segment"


@lru_cache(maxsize=16)
def joint_names(sensors: tuple[str, ...], dampers: tuple[str, ...],
                segments: tuple[str, ...]) -> tuple[str, ...]:
    """Joint names of the mirror (see the module doc); ValueError if two
    coincide (a name repeated within one group)."""
    names = (tuple(s + SENSOR_SUFFIX for s in sensors) + tuple(d + RING_SUFFIX for d in dampers)
             + tuple(s + SEGMENT_SUFFIX for s in segments))
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"joint names not unique: {dup}")
    return names


class JointAngles:
    """The joint angles [rad] of a stream of DriveStates: each speed
    [rad/s] integrated over the stamps by the trapezoidal rule (exact for a
    speed linear in time), starting at 0 with the first state; a stamp not
    after the previous one (a resent state) leaves the angles as they are, a
    jump back in time starts them anew at 0 (a new run).  Segments have no
    angle (NaN)."""

    def __init__(self) -> None:
        self.t_ns: int | None = None
        self.speeds: list[float] = []
        self.angles: list[float] = []

    def update(self, msg) -> list[float]:
        """The angles after ``msg`` (one per joint of the mirror, in its order)."""
        t_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        return self.update_speeds(t_ns, list(msg.sensor_speeds) + ring_speeds(msg),
                                  len(msg.segment_names))

    def update_speeds(self, t_ns: int, speeds: list[float], n_segments: int) -> list[float]:
        """``update`` of a state given by its stamp [ns], its sensor then ring
        speeds [rad/s] (as ``update`` reads them from a message) and its
        number of segments."""
        if self.t_ns is None or len(speeds) != len(self.speeds) or t_ns < self.t_ns:
            self.angles = [0.0] * len(speeds)
        elif t_ns > self.t_ns:
            h = 0.5e-9 * (t_ns - self.t_ns)
            self.angles = [a + h * (w0 + w1) for a, w0, w1 in
                           zip(self.angles, self.speeds, speeds)]
        else:   # the same state again
            return self.angles + [math.nan] * n_segments
        self.t_ns, self.speeds = t_ns, speeds
        return self.angles + [math.nan] * n_segments


def ring_speeds(msg) -> list[float]:
    """The ring speeds [rad/s] of ``msg``, one per damper: NaN each when the
    driver measures none (an empty array: not measured, docs/topic-contract.md)."""
    return ring_speeds_of(msg.ring_speeds, len(msg.damper_names))


def ring_speeds_of(values, n_dampers: int) -> list[float]:
    """``ring_speeds`` of a message's ring_speeds values and its number of dampers."""
    if len(values) == n_dampers:
        return list(values)
    return [math.nan] * n_dampers


def joint_state_mirror(msg, position: list[float] | None = None) -> JointState:
    """JointState of a DriveState (same header: stamp and frame_id);
    ``position`` the angles from :meth:`JointAngles.update` (None: the
    angle of this state alone, 0, as the first of a stream)."""
    js = JointState()
    js.header = msg.header
    js.name = list(joint_names(tuple(msg.sensor_names), tuple(msg.damper_names),
                               tuple(msg.segment_names)))
    nan = math.nan
    n_speed = len(msg.sensor_names) + len(msg.damper_names)
    js.velocity = list(msg.sensor_speeds) + ring_speeds(msg) + [nan] * len(msg.segment_names)
    js.effort = [nan] * n_speed + list(msg.segment_torques)
    js.position = (list(position) if position is not None
                   else [0.0] * n_speed + [nan] * len(msg.segment_names))
    return js
