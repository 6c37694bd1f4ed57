"""Read a recorded run (MCAP) back into arrays, without ROS.

The recorder writes serialized ``mrdrive_msgs`` messages with their complete
``ros2msg`` definitions; this module decodes them with ``mcap_ros2``'s
dynamic decoder from those definitions alone (no rclpy, no built workspace),
so a log from the simulator and one from the real rig are analysed alike.
Truncated files (a killed recorder) are read up to their last full chunk.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from . import mcaplog

DRIVE_STATE = "mrdrive_msgs/msg/DriveState"
DAMPER_COMMAND = "mrdrive_msgs/msg/DamperCommand"


@dataclass(frozen=True)
class RunLog:
    """The histories of one recorded run (SI units).

    t : (n,) state time, ``DriveState.header.stamp`` [s];
    sensor_speeds : (n, n_sensors) [rad/s]; ring_speeds, damper_torques,
    k_effective : (n, n_dampers) [rad/s], [N m], [N m s/rad];
    segment_torques : (n, n_segments) [N m]; motor_torque, retarding_torque :
    (n,) [N m]; command_state_t : (m,) state stamps the commands answer [s];
    command_k : (m, n_dampers) [N m s/rad]; command_modes : (m,) str;
    metadata : the run's configuration record; log_time_ns : (n,) receipt
    times of the states.
    """

    path: str
    t: np.ndarray
    sensor_names: tuple
    sensor_speeds: np.ndarray
    damper_names: tuple
    ring_speeds: np.ndarray
    damper_torques: np.ndarray
    k_effective: np.ndarray
    segment_names: tuple
    segment_torques: np.ndarray
    motor_torque: np.ndarray
    retarding_torque: np.ndarray
    command_state_t: np.ndarray
    command_k: np.ndarray
    command_modes: tuple
    log_time_ns: np.ndarray
    metadata: dict = field(default_factory=dict)

    @property
    def mode(self) -> str:
        """The control mode: from the metadata, else the commands' majority."""
        if self.metadata.get("mode"):
            return self.metadata["mode"]
        if self.command_modes:
            return Counter(self.command_modes).most_common(1)[0][0]
        return "recorded"


def _stamp_s(stamp) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def _decoders(path):
    from mcap_ros2._dynamic import generate_dynamic

    out = {}
    for topic, (type_name, text) in mcaplog.read_schemas(path).items():
        if type_name in (DRIVE_STATE, DAMPER_COMMAND):
            out[topic] = (type_name, generate_dynamic(type_name, text)[type_name])
    return out


def _stack(rows, width) -> np.ndarray:
    if not rows:
        return np.zeros((0, width))
    return np.asarray(rows, dtype=float).reshape(len(rows), -1)


def read_run(path, state_topic: str | None = None) -> RunLog:
    """Decode the DriveState and DamperCommand messages of a recording.

    Parameters
    ----------
    path : MCAP file written by the recorder (or any rosbag2-style MCAP with
        these types).
    state_topic : the DriveState topic to use (default: the first one).
    """
    dec = _decoders(path)
    states = [t for t, (ty, _) in dec.items() if ty == DRIVE_STATE]
    if not states:
        raise ValueError(f"{path}: no {DRIVE_STATE} topic in the recording")
    state_topic = state_topic or states[0]
    try:
        meta = mcaplog.read_metadata(path)
    except KeyError:
        meta = {}
    cols = {k: [] for k in ("t", "log", "sp", "ring", "dt", "ke", "seg", "te", "mr")}
    cmd_t, cmd_k, cmd_mode = [], [], []
    names = None
    for topic, _type, log_ns, data in mcaplog.read_messages(path, list(dec)):
        type_name, decode = dec[topic]
        msg = decode(data)
        if type_name == DAMPER_COMMAND:
            answered = _stamp_s(msg.state_stamp)
            if cmd_t and answered == cmd_t[-1] and answered > 0:
                continue  # the answer to a state published again (lockstep resend)
            cmd_t.append(answered)
            cmd_k.append(list(msg.k))
            cmd_mode.append(msg.mode)
            continue
        if topic != state_topic:
            continue
        if names is None:
            names = (tuple(msg.sensor_names), tuple(msg.damper_names), tuple(msg.segment_names))
        t = _stamp_s(msg.header.stamp)
        if cols["t"] and t == cols["t"][-1] and t > 0:
            continue  # the same state published again (lockstep resend)
        cols["t"].append(t)
        cols["log"].append(log_ns)
        cols["sp"].append(list(msg.sensor_speeds))
        cols["ring"].append(list(msg.ring_speeds))
        cols["dt"].append(list(msg.damper_torques))
        cols["ke"].append(list(msg.k_effective))
        cols["seg"].append(list(msg.segment_torques))
        cols["te"].append(msg.motor_torque)
        cols["mr"].append(msg.retarding_torque)
    if names is None:
        raise ValueError(f"{path}: no DriveState messages on {state_topic}")
    ns, nd, nseg = (len(n) for n in names)
    return RunLog(
        path=str(path), t=np.asarray(cols["t"]), sensor_names=names[0],
        sensor_speeds=_stack(cols["sp"], ns), damper_names=names[1],
        ring_speeds=_stack(cols["ring"], nd), damper_torques=_stack(cols["dt"], nd),
        k_effective=_stack(cols["ke"], nd), segment_names=names[2],
        segment_torques=_stack(cols["seg"], nseg), motor_torque=np.asarray(cols["te"]),
        retarding_torque=np.asarray(cols["mr"]), command_state_t=np.asarray(cmd_t),
        command_k=_stack(cmd_k, nd), command_modes=tuple(cmd_mode),
        log_time_ns=np.asarray(cols["log"], dtype=np.int64), metadata=dict(meta))
