"""The topic contract of the mrdrive graph, as code (see docs/topic-contract.md).

Names are relative (remappable with ``--ros-args -r``); ``/clock`` is the
standard absolute topic.  Estimator, controller, recorder and a real-rig
driver share only this module and mrdrive_msgs with the plant.
"""
from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)

DRIVE_STATE = "drive_state"            # mrdrive_msgs/msg/DriveState
JOINT_STATES = "joint_states"          # sensor_msgs/msg/JointState (mirror)
EXCITATION_SPECTRUM = "excitation_spectrum"  # mrdrive_msgs/msg/ExcitationSpectrum
DAMPER_COMMAND = "damper_command"      # mrdrive_msgs/msg/DamperCommand
CLOCK = "/clock"                       # rosgraph_msgs/msg/Clock
DIAGNOSTICS = "/diagnostics"           # diagnostic_msgs/msg/DiagnosticArray (health)

#: state: sensor-data QoS (best effort, keep last 5, volatile)
STATE_QOS: QoSProfile = qos_profile_sensor_data


def _volatile_keep_last(depth: int, reliability: ReliabilityPolicy) -> QoSProfile:
    return QoSProfile(depth=depth, reliability=reliability, history=HistoryPolicy.KEEP_LAST,
                      durability=DurabilityPolicy.VOLATILE)


#: what consumers of the state subscribe with: best effort (compatible with
#: the publisher's sensor-data QoS) but a deeper queue, so that a burst (a
#: replayed log, a busy executor) is not dropped on the receiving side
STATE_SUB_QOS = _volatile_keep_last(100, ReliabilityPolicy.BEST_EFFORT)
#: spectrum: reliable, keep last 10, volatile
SPECTRUM_QOS = _volatile_keep_last(10, ReliabilityPolicy.RELIABLE)
#: commands: reliable, keep last 10, volatile
COMMAND_QOS = _volatile_keep_last(10, ReliabilityPolicy.RELIABLE)
#: joint_states (the JointState mirror for off-the-shelf tools): reliable,
#: keep last 10, volatile, the default of rclcpp/rclpy subscribers, so that
#: robot_state_publisher, rviz and `ros2 topic echo` with a reliable
#: subscription match it (a reliable writer also serves best-effort readers);
#: keep-last: a slow reader loses old samples, it never blocks the plant.
#: Cost at 1 kHz: bench/bench_joint_states_qos.py
JOINT_STATE_QOS = _volatile_keep_last(10, ReliabilityPolicy.RELIABLE)
#: /clock: best effort, keep last 1 (what rclpy's time source subscribes with)
CLOCK_QOS = _volatile_keep_last(1, ReliabilityPolicy.BEST_EFFORT)
#: /diagnostics: reliable, keep last 10, volatile (what diagnostic aggregators use)
DIAGNOSTICS_QOS = _volatile_keep_last(10, ReliabilityPolicy.RELIABLE)

#: topic -> (type name, QoS) of what every driver (the simulator's and a rig's) publishes
DRIVER_PUBLISHES = {
    DRIVE_STATE: ("mrdrive_msgs/msg/DriveState", STATE_QOS),
    JOINT_STATES: ("sensor_msgs/msg/JointState", JOINT_STATE_QOS),
    DIAGNOSTICS: ("diagnostic_msgs/msg/DiagnosticArray", DIAGNOSTICS_QOS),
}
#: ... and what only the simulator publishes (it is the clock; a rig is not)
SIMULATOR_PUBLISHES = {
    CLOCK: ("rosgraph_msgs/msg/Clock", CLOCK_QOS),
}
#: everything the simulated plant offers
PLANT_PUBLISHES = {**DRIVER_PUBLISHES, **SIMULATOR_PUBLISHES}
PLANT_SUBSCRIBES = {
    DAMPER_COMMAND: ("mrdrive_msgs/msg/DamperCommand", COMMAND_QOS),
}

#: default control period = state period [s] (1 kHz); spectrum and command
#: follow each state one-to-one by default
DEFAULT_CONTROL_PERIOD_S = 1e-3

#: topics the recorder knows, with their types
KNOWN_TOPICS = {
    DRIVE_STATE: "mrdrive_msgs/msg/DriveState",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    EXCITATION_SPECTRUM: "mrdrive_msgs/msg/ExcitationSpectrum",
    DAMPER_COMMAND: "mrdrive_msgs/msg/DamperCommand",
    CLOCK: "rosgraph_msgs/msg/Clock",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
}


#: what the recorder records by default: not joint_states, a mirror of
#: drive_state (it would double the file); record it by naming it in the
#: recorder's ``topics``.  docs/topic-contract.md lists the recorder as a
#: subscriber of exactly these (tests/ros/test_interface.py checks it)
RECORDED_TOPICS = [DRIVE_STATE, EXCITATION_SPECTRUM, DAMPER_COMMAND, CLOCK]


def qos_for(topic: str) -> QoSProfile:
    """The contract QoS of a (relative or absolute) topic name."""
    name = topic.lstrip("/")
    return {DRIVE_STATE: STATE_QOS, JOINT_STATES: JOINT_STATE_QOS,
            EXCITATION_SPECTRUM: SPECTRUM_QOS, DAMPER_COMMAND: COMMAND_QOS,
            "clock": CLOCK_QOS, "diagnostics": DIAGNOSTICS_QOS}.get(name, COMMAND_QOS)


def message_class(type_name: str):
    """The Python class of ``pkg/msg/Type``."""
    import importlib

    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)
