"""The ROS interface as a ROS 2 user meets it (issue 15, items 1-3, 6, 7).

Parameters are set the way `ros2 param set` sets them: through the node's
rcl_interfaces/SetParameters service, from another node.
"""
from __future__ import annotations

import importlib
import math
import re
from pathlib import Path

import numpy as np
import pytest

from tests.ros.conftest import wait_for

ROOT = Path(__file__).resolve().parents[2]
NODE_MODULES = {"plant": "mrdrive_sim.plant_node",
                "estimator": "mrdrive_controller.estimator_node",
                "controller": "mrdrive_controller.controller_node",
                "recorder": "mrdrive_common.recorder_node",
                "replayer": "mrdrive_common.replayer_node"}


def _another_value(p):
    """A valid value other than the default (what a user would try)."""
    d = p.default
    if p.choices:
        return next(c for c in p.choices if c != d)
    if isinstance(d, bool):
        return not d
    if isinstance(d, int):
        return int(d + 1 if p.hi is None or d + 1 <= p.hi else d - 1)
    if isinstance(d, float):
        return float(min(p.hi, d * 2 or 1.0) if p.hi is not None else d * 2 + 1.0)
    if isinstance(d, list):
        return ["drive_state"]
    if p.name == "rig":
        return "reverse"
    return d + "x" if d else "something"


class Params:
    """Remote set_parameters / get_parameters of one node, from the probe."""

    def __init__(self, probe, node_name: str):
        from rcl_interfaces.srv import GetParameters, SetParameters

        self.probe = probe
        self.set_client = probe.create_client(SetParameters, f"/{node_name}/set_parameters")
        self.get_client = probe.create_client(GetParameters, f"/{node_name}/get_parameters")
        wait_for(lambda: self.set_client.service_is_ready() and self.get_client.service_is_ready(),
                 30, f"the parameter services of /{node_name}")

    def _call(self, client, request):
        future = client.call_async(request)
        wait_for(future.done, 10, "a parameter service answer")
        return future.result()

    def set(self, name, value):
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        return self._call(self.set_client, req).results[0]

    def get(self, name):
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        res = self._call(self.get_client, GetParameters.Request(names=[name]))
        return parameter_value_to_python(res.values[0])


def _replay_input(path):
    from mrdrive_core.io.mcaplog import McapLog, qos_profile_yaml
    from tests.ros.test_shutdown import _state
    from rclpy.serialization import serialize_message

    with McapLog(path, {}) as log:
        cid = log.add_topic("/drive_state", "mrdrive_msgs/msg/DriveState",
                            qos_profile_yaml("best_effort", "volatile", "keep_last", 5))
        log.write(cid, serialize_message(_state(1)), 1_000_000)
    return path


def test_parameters_start_up_only_are_refused_run_time_ones_apply(graph, tmp_path):
    """Items 1, 2: `ros2 param set` of a start-up-only parameter is refused with
    a reason and changes nothing; a run-time one takes effect; the plant (the
    clock) refuses use_sim_time; an invalid run-time value is refused."""
    from mrdrive_common import contract
    from mrdrive_msgs.msg import DriveState

    mods = {n: importlib.import_module(m) for n, m in NODE_MODULES.items()}
    plant = graph.add(mods["plant"].PlantNode, rig="nominal", min_subscribers=0,
                      lockstep_timeout_s=0.01)   # running: steps without a controller
    nodes = {
        "plant": plant,
        "estimator": graph.add(mods["estimator"].EstimatorNode, rig="nominal"),
        "controller": graph.add(mods["controller"].ControllerNode, rig="nominal"),
        "recorder": graph.add(mods["recorder"].RecorderNode, output=str(tmp_path / "r.mcap")),
        "replayer": graph.add(mods["replayer"].ReplayerNode,
                              input=str(_replay_input(tmp_path / "in.mcap")),
                              min_subscribers=5, start_timeout_s=600.0),
    }
    probe = graph.probe()
    states = []
    probe.create_subscription(DriveState, contract.DRIVE_STATE, states.append,
                              contract.STATE_SUB_QOS)
    graph.start()
    wait_for(lambda: len(states) > 3, 60, "the plant running")
    refused = 0
    for name, node in nodes.items():
        remote = Params(probe, name)
        for p in mods[name].PARAMS:
            if not p.read_only:
                continue
            before = node.get_parameter(p.name).value
            res = remote.set(p.name, _another_value(p))
            assert not res.successful, (name, p.name)
            assert "read-only" in res.reason and p.name in res.reason, res.reason
            assert remote.get(p.name) == before == node.get_parameter(p.name).value
            refused += 1
    assert refused >= 20
    # the case: a running plant refuses a new control period
    res = Params(probe, "plant").set("control_period_s", 0.002)
    assert not res.successful and plant.device.period_s == 1e-3

    # the plant is the clock: use_sim_time true is refused with the reason
    res = Params(probe, "plant").set("use_sim_time", True)
    assert not res.successful and "clock" in res.reason, res.reason
    assert plant.get_parameter("use_sim_time").value is False
    # ... and `ros2 param describe /plant use_sim_time` says so
    assert "false only" in plant.describe_parameter("use_sim_time").additional_constraints
    # start-up parameters are refused once the motor is on (issue 24)
    for name, value in (("min_subscribers", 0), ("start_timeout_s", 1.0), ("discovery_s", 0.1)):
        before = plant.cfg[name]
        res = Params(probe, "plant").set(name, value)
        assert not res.successful and "start-up only" in res.reason and name in res.reason
        assert plant.cfg[name] == before
    n = len(states)
    wait_for(lambda: len(states) > n + 3, 30, "the plant to go on publishing")
    # ... the estimator follows a clock: it may switch
    assert Params(probe, "estimator").set("use_sim_time", True).successful

    # run-time parameters take effect
    ctrl = nodes["controller"]
    res = Params(probe, "controller").set("mode", "passive")
    assert res.successful and ctrl.mode == "passive"
    res = Params(probe, "plant").set("command_timeout_s", 0.2)
    assert res.successful and plant.cfg["command_timeout_s"] == 0.2
    res = Params(probe, "plant").set("command_timeout_s", -1.0)
    assert not res.successful and "command_timeout_s" in res.reason
    assert plant.cfg["command_timeout_s"] == 0.2
    res = Params(probe, "replayer").set("min_subscribers", 0)
    assert res.successful and nodes["replayer"].cfg["min_subscribers"] == 0


def test_joint_names_unique_and_mirror_the_state():
    """Item 3: sensor and segment of the same name (brake_input) no longer collide."""
    from mrdrive_common.joint_states import joint_names, joint_state_mirror
    from mrdrive_common.messages import state_message
    from mrdrive_common.params import load_rig_param
    from mrdrive_core.plant.plant import Plant

    rig = load_rig_param("nominal")
    msg = state_message(Plant(rig).sample(), frame_id=rig.name)
    assert set(msg.sensor_names) & set(msg.segment_names)   # the collision of the issue
    js = joint_state_mirror(msg)
    assert len(set(js.name)) == len(js.name) == len(js.velocity) == len(js.effort)
    assert "brake_input_sensor" in js.name and "brake_input_segment" in js.name
    assert js.header.frame_id == "nominal"
    i = js.name.index("tool_sensor")
    assert js.velocity[i] == msg.sensor_speeds[list(msg.sensor_names).index("tool")]
    with pytest.raises(ValueError):
        joint_names(("a", "a"), (), ())
    assert len(js.position) == len(js.name)   # robot_state_publisher needs one per name


def test_joint_angles_integrate_the_speeds():
    """issue 24: positions are the speeds integrated (rad): a speed linear
    in time, w = a + b*t, gives the angle a*t + b*t**2/2 (trapezoidal rule
    exact), a resent stamp changes nothing, a jump back starts anew."""
    from types import SimpleNamespace

    from mrdrive_common.joint_states import JointAngles

    def state(t_ns, w, ring):
        stamp = SimpleNamespace(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
        return SimpleNamespace(header=SimpleNamespace(stamp=stamp), sensor_speeds=[w, np.nan],
                               ring_speeds=[ring], damper_names=["d"], segment_names=["s"])

    a, b, dt_ns = 3.0, 40.0, 1_000_000
    angles = JointAngles()
    for n in range(1501):
        t = n * dt_ns * 1e-9
        out = angles.update(state(n * dt_ns, a + b * t, -2.0))
    t = 1.5
    assert out[0] == pytest.approx(a * t + b * t * t / 2, rel=1e-12)
    assert math.isnan(out[1]) and math.isnan(out[3])   # not measured; a segment
    assert out[2] == pytest.approx(-2.0 * t, rel=1e-12)
    assert angles.update(state(1500 * dt_ns, 0.0, 0.0)) == out   # the same state again
    assert angles.update(state(0, 5.0, 5.0))[:3:2] == [0.0, 0.0]  # a new run


def _contract_table() -> dict[str, str]:
    """topic -> "publisher -> subscribers" column of docs/topic-contract.md."""
    rows = {}
    for line in (ROOT / "docs" / "topic-contract.md").read_text().splitlines():
        m = re.match(r"\| `([^`]+)` \| `[^`]+` \| ([^|]+) \|", line)
        if m:
            rows[m[1]] = m[2]
    return rows


def test_contract_and_recorder_agree_on_what_is_recorded():
    """Item 3: the recorder's default topics = the contract's = the page's."""
    from mrdrive_common import contract
    from mrdrive_common.recorder_node import PARAMS

    table = _contract_table()
    assert set(table) == {t for t in contract.KNOWN_TOPICS}
    on_page = {t for t, flow in table.items()
               if "recorder" in [x.strip() for x in flow.split("→", 1)[1].split(",")]}
    default = next(p.default for p in PARAMS if p.name == "topics")
    assert on_page == set(contract.RECORDED_TOPICS) == set(default)
    assert contract.JOINT_STATES not in on_page


def test_qos_of_joint_states_is_what_default_subscribers_accept():
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_check_compatible

    from mrdrive_common import contract

    pub = contract.PLANT_PUBLISHES[contract.JOINT_STATES][1]
    assert pub.reliability == ReliabilityPolicy.RELIABLE
    for sub in (QoSProfile(depth=10), contract.STATE_SUB_QOS):   # reliable, best effort
        compatibility, reason = qos_check_compatible(pub, sub)
        assert compatibility.name != "ERROR", reason


def test_damper_command_modes_and_range_agree():
    """Item 7: the message's mode constants are the core's modes and the
    driver's command gate's; the gate accepts k in [0, k_max] as the
    message and the contract say, and rejects any other mode (issue 24)."""
    from mrdrive_core.control.controllers import MODES
    from mrdrive_driver.device.gate import VALID_MODES, CommandGate
    from mrdrive_msgs.msg import DamperCommand

    consts = (DamperCommand.MODE_OFF, DamperCommand.MODE_PASSIVE,
              DamperCommand.MODE_SEMI_ACTIVE, DamperCommand.MODE_FEEDBACK,
              DamperCommand.MODE_RECEDING, DamperCommand.MODE_PLUGIN)
    assert set(consts) == set(MODES) == set(VALID_MODES) and len(MODES) == 6
    msg_text = (ROOT / "src" / "mrdrive_msgs" / "msg" / "DamperCommand.msg").read_text()
    page = (ROOT / "docs" / "topic-contract.md").read_text()
    assert "[0, k_max]" in msg_text and "[0, k_max]" in page
    assert "[k_min, k_max]" not in msg_text
    k_max = np.array([10.0, 8.0])
    check = CommandGate(names=("d1", "d2"), k_min=np.array([0.02, 0.02]), k_max=k_max,
                        period_s=1e-3)
    for ok in ([0.0, 0.0], [0.01, 0.01], [10.0, 8.0]):   # 0.01 < k_min: accepted
        assert check.why_invalid(("d1", "d2"), ok, "passive") is None, ok
    for bad in ([-1e-9, 0.0], [10.0, 8.0001], [np.nan, 1.0]):
        assert check.why_invalid(("d1", "d2"), bad, "passive") is not None, bad
    for bad_mode in ("turbo", "", "OFF"):
        assert check.why_invalid(("d1", "d2"), [1.0, 1.0], bad_mode) is not None, bad_mode


def test_start_up_error_reaches_rosout(ros_env, rclpy_node):
    """Item 6: a bad start-up value is logged through the node's logger: the
    ERROR line is on /rosout (and stderr), the exit code is 2.

    The failing node stays up at most node_main.ERROR_LINGER_S (a bound by
    design: a failed node must not hang) for a /rosout subscriber to be
    discovered; on a machine so loaded that discovery takes longer the line
    does not arrive. So starts are tried until one delivers it, at least
    three and for as long as a scaled deadline allows: each start must exit
    2 with the line on stderr, and one of them must bring it to /rosout."""
    import subprocess
    import time

    from rcl_interfaces.msg import Log
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from mrdrive_launch.supervisor import executable_path
    from tests.ros.conftest import spin_until
    from tests.timing import deadline

    logs = []
    rclpy_node.create_subscription(Log, "/rosout", logs.append, QoSProfile(
        depth=100, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def errors():
        return [m for m in logs if m.name == "estimator" and m.level == Log.ERROR]

    give_up = time.monotonic() + deadline(60.0)
    attempts = 0
    while attempts < 3 or time.monotonic() < give_up:
        attempts += 1
        proc = subprocess.Popen([str(executable_path("mrdrive_controller", "estimator")),
                                 "--ros-args", "-p", "decimation:=0"], env=ros_env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        spin_until(rclpy_node, lambda: proc.poll() is not None, 60, "the estimator to exit")
        _out, err = proc.communicate(timeout=deadline(10))
        assert proc.returncode == 2
        assert re.search(r"^\[ERROR\] \[\d+\.\d+\] \[estimator\]: invalid configuration: "
                         r"parameter 'decimation'", err, re.M), err
        try:
            spin_until(rclpy_node, errors, 1.0, "the ERROR line on /rosout")
            break
        except TimeoutError:
            continue
    assert errors(), f"the start-up error never reached /rosout in {attempts} starts"
    assert errors()[0].msg.startswith("invalid configuration: parameter 'decimation'")


def test_joint_state_mirror_of_a_state_without_ring_speeds():
    """A driver that measures no ring (ring_speeds empty: not measured,
    docs/topic-contract.md) still gets one velocity per joint: NaN for each
    ring, so the mirror's arrays keep the length of its names."""
    from mrdrive_msgs.msg import DriveState

    from mrdrive_common.joint_states import JointAngles, joint_state_mirror

    msg = DriveState(sensor_names=["motor", "tool"], sensor_speeds=[1.0, 2.0],
                     damper_names=["damper_1", "damper_2"], ring_speeds=[],
                     segment_names=["coupling_1"], segment_torques=[3.0])
    js = joint_state_mirror(msg, JointAngles().update(msg))
    assert len(js.name) == len(js.velocity) == len(js.effort) == len(js.position) == 5
    assert list(js.velocity[:2]) == [1.0, 2.0]
    assert all(math.isnan(v) for v in js.velocity[2:])
    assert js.effort[4] == 3.0
