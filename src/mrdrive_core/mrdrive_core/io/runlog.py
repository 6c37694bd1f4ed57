"""Read a recorded run (MCAP) back into a ``Trace``, without ROS.

The recorder writes serialized ``mrdrive_msgs`` messages with their complete
``ros2msg`` definitions; this module decodes them with ``mcap_ros2``'s
dynamic decoder from those definitions alone (no rclpy, no built workspace),
so a log from the simulator and one from the real rig are analysed alike.
The DriveState fields are read by the output schema (``channels``): the
message carries every channel with ``in_message``; ``k_command`` is
reconstructed from the recorded DamperCommands.  Truncated files (a killed
recorder) are read up to their last full chunk.

``rig_of(log)`` is the rig a recording was made with (``model.rig.recorded_rig``).
"""
from __future__ import annotations

from collections import Counter

import numpy as np

from . import mcaplog
from .channels import CHANNELS, GROUP_NAMES_FIELD, OPTIONAL, Schema, Trace, stamp_time

DRIVE_STATE = "mrdrive_msgs/msg/DriveState"
DAMPER_COMMAND = "mrdrive_msgs/msg/DamperCommand"


class RunLog(Trace):
    """The histories of one recorded run (SI units): a ``Trace`` of the
    states, plus the commands and the run's metadata.

    t : (n,) state time, ``DriveState.header.stamp`` [s]; the channels as in
    every Trace (``sensor_speeds``, ``segment_torques``, ...; ``k_command``
    the command answering the latest state at or before each row);
    command_state_t : (m,) state stamps the commands answer [s];
    command_k : (m, n_dampers) [N m s/rad]; command_modes : (m,) str;
    metadata : the run's configuration record; log_time_ns : (n,) receipt
    times of the states; path : the file.
    """

    __slots__ = ("path", "command_state_t", "command_k", "command_modes",
                 "log_time_ns", "metadata")

    def __init__(self, schema, data, *, path, command_state_t, command_k, command_modes,
                 log_time_ns, metadata, settings=None):
        super().__init__(schema, data, settings)
        self.path = str(path)
        self.command_state_t = np.asarray(command_state_t, dtype=float)
        self.command_k = np.asarray(command_k, dtype=float)
        self.command_modes = tuple(command_modes)
        self.log_time_ns = np.asarray(log_time_ns, dtype=np.int64)
        self.metadata = dict(metadata)

    @property
    def mode(self) -> str:
        """The control mode: from the metadata, else the commands' majority."""
        if self.metadata.get("mode"):
            return self.metadata["mode"]
        if self.command_modes:
            return Counter(self.command_modes).most_common(1)[0][0]
        return "recorded"


def _stamp_s(stamp) -> float:
    return stamp_time(int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec))


def _decoders(path):
    from mcap_ros2._dynamic import generate_dynamic

    out = {}
    for topic, (type_name, text) in mcaplog.read_schemas(path).items():
        if type_name in (DRIVE_STATE, DAMPER_COMMAND):
            out[topic] = (type_name, generate_dynamic(type_name, text)[type_name])
    return out


def state_row(schema: Schema, msg, row: np.ndarray) -> None:
    """Fill ``row`` (the schema's layout) from a decoded DriveState ``msg``;
    a channel the message leaves empty (not measured, docs/topic-contract.md)
    or does not have (a recording older than the field) is NaN."""
    row[schema.columns("t")] = _stamp_s(msg.header.stamp)
    for ch in CHANNELS[1:]:
        if ch.in_message:
            width = schema.width(ch.name)
            if not width:
                continue
            vals = getattr(msg, ch.name, None)
            cols = schema.columns(ch.name)
            if vals is None:
                row[cols] = np.nan
            elif width == 1 and not isinstance(vals, (list, tuple)) and \
                    not hasattr(vals, "__len__"):
                row[cols] = float(vals)
            elif len(vals) == width:
                row[cols] = vals
            else:          # empty (not measured) or malformed
                row[cols] = np.nan


def schema_of_message(msg) -> Schema:
    """The schema a DriveState message is laid out by (its name arrays; the
    optional channels its first message carries, ``channels.OPTIONAL``;
    ``read_run`` adds those a later state carries)."""
    optional = tuple(n for n in OPTIONAL if len(getattr(msg, n, None) or ()) > 0)
    return Schema(**{field: tuple(getattr(msg, field))
                     for field in GROUP_NAMES_FIELD.values()}, optional=optional)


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
    rows, logs, last_t, msgs, carried = [], [], None, [], set()
    cmd_t, cmd_k, cmd_mode = [], [], []
    last_state = last_cmd = None   # the bytes of the last state / command kept
    schema = None
    for topic, _type, log_ns, data in mcaplog.read_messages(path, list(dec)):
        type_name, decode = dec[topic]
        msg = decode(data)
        if type_name == DAMPER_COMMAND:
            answered = _stamp_s(msg.state_stamp)
            if cmd_t and answered == cmd_t[-1] and (answered > 0 or data == last_cmd):
                continue  # the answer to a state published again (lockstep resend)
            last_cmd = data
            cmd_t.append(answered)
            cmd_k.append(list(msg.k))
            cmd_mode.append(msg.mode)
            continue
        if topic != state_topic:
            continue
        if schema is None:
            schema = schema_of_message(msg)
        t = _stamp_s(msg.header.stamp)
        if last_t is not None and t == last_t and (t > 0 or data == last_state):
            # the same state published again (lockstep resend; at t = 0, the
            # first state, only a byte-identical repeat: a zero stamp may be unset)
            continue
        last_t, last_state = t, data
        carried.update(n for n in OPTIONAL if len(getattr(msg, n, None) or ()) > 0)
        msgs.append(msg)
        logs.append(log_ns)
    if schema is None:
        raise ValueError(f"{path}: no DriveState messages on {state_topic}")
    # an optional channel any state carries (e.g. the tool's angle from its
    # index mark, empty until the mark is passed) is a column of every row
    schema = schema.with_optional(*(n for n in OPTIONAL
                                    if n in carried and n not in schema.optional))
    for msg in msgs:
        row = np.zeros(schema.n_columns)
        state_row(schema, msg, row)
        rows.append(row)
    data = np.asarray(rows).reshape(-1, schema.n_columns)
    nd = len(schema.damper_names)
    k = np.asarray(cmd_k, dtype=float).reshape(-1, nd) if cmd_k else np.zeros((0, nd))
    ct = np.asarray(cmd_t, dtype=float)
    if len(k) and len(data):
        # the command in effect at each state: the one answering the latest
        # state at or before it
        idx = np.clip(np.searchsorted(ct, data[:, 0], side="right") - 1, 0, len(k) - 1)
        data[:, schema.columns("k_command")] = k[idx]
    return RunLog(schema, data, path=path, command_state_t=ct, command_k=k,
                  command_modes=cmd_mode, log_time_ns=logs, metadata=meta,
                  settings={"source": str(path)})


def rig_of(log):
    """The Rig a recording was made with (``model.rig.recorded_rig`` of its
    metadata): the bundled rig of its name (when the recorded rig text is
    the bundled file's, or none was recorded), else the merged rig mapping
    or the rig file text stored in its metadata (so a modified copy of a
    bundled rig that kept its name is not mistaken for it)."""
    from ..model import rig as rigmod

    meta = log.metadata if hasattr(log, "metadata") else dict(log)
    return rigmod.recorded_rig(meta, str(getattr(log, "path", "recording")))
