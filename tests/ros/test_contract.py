"""A running driver checked against the topic contract (docs/topic-contract.md).

Checked: the simulated plant (``mrdrive_sim plant``), the ``udp`` driver
next to the virtual rig (docs/rig-protocol.md) and the minimal rig
driver kept in tests/ (``tests/ros/minimal_driver.py`` through the generic
``mrdrive_driver driver``: no /clock, stamps from its own clock, no segment
torques, two encoders).  Point the test at another driver, e.g. your rig's, with

    MRDRIVE_PLANT_CMD="/path/to/driver --ros-args -p x:=y" scripts/test tests/ros/test_contract.py

(``MRDRIVE_PLANT_SIMULATED=1`` if it is a simulator: it must then publish
/clock).  The test acts as the controller: it answers every state with a
valid DamperCommand, so a lockstep plant advances too.
"""
from __future__ import annotations

import math
import os
import shlex
from pathlib import Path

import numpy as np
import pytest

from tests.ros.conftest import spin_until

ROOT = Path(__file__).resolve().parents[2]
#: what every driver must publish (the estimator reads these two speeds)
REQUIRED_SENSORS = {"motor", "tool"}
MINIMAL = "tests.ros.minimal_driver:MinimalRig"


def minimal_driver(supervisor, *more_args: str):
    """The minimal rig driver of tests/ through the generic driver node."""
    env = dict(supervisor.env)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    supervisor.env = env
    return supervisor.start("driver", "mrdrive_driver", "driver", ros_args=[
        "-p", f"backend:={MINIMAL}", "-p", "backend.rig_name:=nominal", *more_args])


def udp_driver(request, supervisor):
    """The generic driver with backend:=udp next to the virtual rig
    (docs/rig-protocol.md), the rig stopped at the test's end.  The link
    time-out is wide (30 s): this test checks the contract, not the link
    (tests/ros/test_udp_driver.py does), and a rig process starved by a
    busy machine must not end the driver's run before it is checked."""
    from tests.core.test_virtual_rig import Rig

    rig = Rig(request.getfixturevalue("tmp_path"))
    request.addfinalizer(rig.stop)
    return supervisor.start("driver", "mrdrive_driver", "driver", ros_args=[
        "-p", "backend:=udp", "-p", f"backend.port:={rig.port}",
        "-p", "backend.link_timeout_s:=30.0", "-p", "backend.connect_timeout_s:=60.0"])


@pytest.fixture(params=["sim", "minimal", "udp"])
def driver_under_test(request, supervisor):
    """(the process, simulated?)"""
    cmd = os.environ.get("MRDRIVE_PLANT_CMD")
    if cmd:
        if request.param != "sim":
            pytest.skip("MRDRIVE_PLANT_CMD given: only that driver is checked")
        return (supervisor.start_cmd("plant", shlex.split(cmd)),
                bool(os.environ.get("MRDRIVE_PLANT_SIMULATED")))
    if request.param == "sim":
        return supervisor.start("plant", "mrdrive_sim", "plant",
                                ros_args=["-p", "rig:=nominal"]), True
    if request.param == "udp":
        return udp_driver(request, supervisor), False
    return minimal_driver(supervisor), False


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_driver_honours_the_topic_contract(driver_under_test, rclpy_node):
    from diagnostic_msgs.msg import DiagnosticArray
    from lifecycle_msgs.srv import GetState
    from rclpy.qos import ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from mrdrive_msgs.msg import DamperCommand, DriveState
    from mrdrive_common import contract

    proc, simulated = driver_under_test
    node = rclpy_node
    states, joints, clocks, diags = [], [], [], []
    cmd_pub = node.create_publisher(DamperCommand, contract.DAMPER_COMMAND, contract.COMMAND_QOS)

    def on_state(msg):
        states.append(msg)
        answer = DamperCommand()
        answer.state_stamp = msg.header.stamp
        answer.damper_names = list(msg.damper_names)
        answer.k = [0.5] * len(msg.damper_names)
        answer.mode = "passive"
        cmd_pub.publish(answer)

    node.create_subscription(DriveState, contract.DRIVE_STATE, on_state, contract.STATE_SUB_QOS)
    # what robot_state_publisher, rviz and `ros2 topic echo` subscribe with:
    # the rclpy/rclcpp default, reliable keep-last 10
    node.create_subscription(JointState, contract.JOINT_STATES, joints.append, 10)
    node.create_subscription(Clock, contract.CLOCK, clocks.append, contract.CLOCK_QOS)
    node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, diags.append,
                             contract.DIAGNOSTICS_QOS)
    spin_until(node, lambda: len(states) >= 200 or not proc.alive(), 120,
               "200 DriveState messages")
    assert proc.alive(), proc.log_tail()

    # names, types and QoS on the graph: what every driver publishes and takes
    types = dict(node.get_topic_names_and_types())
    for topic, (type_name, _qos) in contract.DRIVER_PUBLISHES.items():
        full = topic if topic.startswith("/") else "/" + topic
        assert type_name in types.get(full, []), (full, types.get(full))
    for topic, (type_name, qos) in contract.PLANT_SUBSCRIBES.items():
        subs = node.get_subscriptions_info_by_topic("/" + topic)
        assert subs, f"the driver does not subscribe /{topic}"
        assert all(s.qos_profile.reliability == ReliabilityPolicy.RELIABLE for s in subs)
    state_pubs = node.get_publishers_info_by_topic("/" + contract.DRIVE_STATE)
    assert len(state_pubs) == 1, "one driver publishes drive_state"
    assert state_pubs[0].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    joint_pubs = node.get_publishers_info_by_topic("/" + contract.JOINT_STATES)
    assert all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in joint_pubs)
    name = state_pubs[0].node_name
    ns = state_pubs[0].node_namespace.rstrip("/")
    # /clock: the simulator's only
    clock_pubs = node.get_publishers_info_by_topic(contract.CLOCK)
    if simulated:
        assert clock_pubs and clocks, "a simulated driver publishes /clock"
    else:
        assert not clock_pubs and not clocks, "a rig's driver publishes no /clock"

    # a lifecycle node, in state active
    client = node.create_client(GetState, f"{ns}/{name}/get_state")
    spin_until(node, client.service_is_ready, 30, "the driver's lifecycle services")
    future = client.call_async(GetState.Request())
    spin_until(node, future.done, 30, "the driver's lifecycle state")
    assert future.result().current_state.label == "active"

    # message content: names, lengths, units (plausible SI magnitudes), finiteness
    first = states[0]
    assert REQUIRED_SENSORS <= set(first.sensor_names)
    assert first.header.frame_id != "", "frame_id is the rig's name"
    n_d = len(first.damper_names)
    assert n_d >= 1
    for s in states:
        assert s.header.frame_id == first.header.frame_id
        assert list(s.sensor_names) == list(first.sensor_names)
        assert len(s.sensor_speeds) == len(s.sensor_names)
        assert len(s.segment_torques) == len(s.segment_names)
        # one entry per damper, or empty: not measured (docs/topic-contract.md)
        for arr in (s.ring_speeds, s.damper_torques, s.k_effective):
            assert len(arr) in (n_d, 0)
        speeds = dict(zip(s.sensor_names, s.sensor_speeds))
        assert all(math.isfinite(speeds[n]) for n in REQUIRED_SENSORS)
        # segment torques only where published: a published segment is measured
        assert all(math.isfinite(v) for v in s.segment_torques)
        assert all(math.isfinite(k) and k >= 0 for k in s.k_effective)
        finite = [abs(v) for v in (*s.sensor_speeds, *s.ring_speeds) if math.isfinite(v)]
        assert max(finite) < 1000.0  # rad/s, not rpm
    if simulated:   # the simulator measures everything
        for s in states:
            assert len(s.ring_speeds) == len(s.damper_torques) == len(s.k_effective) == n_d
            assert all(math.isfinite(v) for v in (*s.sensor_speeds, *s.ring_speeds,
                                                    *s.damper_torques, s.motor_torque,
                                                    s.retarding_torque))

    # time: stamps strictly increasing (the device's clock); the simulator's
    # on the 1 ms grid, and /clock carries them
    stamps = np.array([_ns(s.header.stamp) for s in states])
    assert np.all(np.diff(stamps) > 0)
    if simulated and not os.environ.get("MRDRIVE_PLANT_CMD"):
        periods = np.diff(stamps) / (contract.DEFAULT_CONTROL_PERIOD_S * 1e9)
        assert np.all(np.abs(periods - np.round(periods)) < 1e-3), "off the 1 ms grid"
        ticks = {_ns(c.clock) for c in clocks} - {0}
        assert ticks and {t for t in ticks if t <= stamps[-1]} <= set(stamps.tolist())

    # the mirror agrees with the state it mirrors; joint names are unique
    # (the nominal rig has a sensor and a segment both named brake_input)
    assert joints, "no JointState through a default (reliable) subscription"
    js = joints[-1]
    n_speed = len(first.sensor_names) + n_d
    assert js.name[:len(first.sensor_names)] == [f"{n}_sensor" for n in first.sensor_names]
    assert js.name[n_speed:] == [f"{n}_segment" for n in first.segment_names]
    assert len(set(js.name)) == len(js.name), js.name
    assert js.header.frame_id == first.header.frame_id
    assert len(js.velocity) == len(js.effort) == len(js.name)

    # positions: one angle [rad] per speed joint (robot_state_publisher takes it)
    assert len(js.position) == len(js.name)

    # health on /diagnostics: "<node>: <task>" (diagnostic_updater's form), hardware_id the rig
    def ours():
        return [st for a in diags for st in a.status if st.name.startswith(f"{name}: ")]
    spin_until(node, ours, 30, "the driver's /diagnostics")
    assert ours()[-1].hardware_id == first.header.frame_id

    # commands are applied: k_effective moves towards the commanded 0.5 N*m*s/rad
    # in some state.  On a loaded machine the test's own answers can all come
    # too late for a while (the gate rejects them as stale and holds k_min),
    # so wait for the first one that is applied rather than judge the states
    # seen so far
    start_gap = abs(states[0].k_effective[0] - 0.5)
    spin_until(node, lambda: any(abs(s.k_effective[0] - 0.5) < start_gap for s in states),
               120, "a state whose k moved towards the commanded one")
    assert proc.alive(), proc.log_tail()
