"""Synthetic DriveState recordings for the tests (no ROS): the recorder's file
layout (mcaplog), states every ``period_s`` with the run's declared metadata."""
from __future__ import annotations

from pathlib import Path

from mcap_ros2._dynamic import serialize_dynamic

from mrdrive_core.io import mcaplog

DRIVE_STATE = "mrdrive_msgs/msg/DriveState"


def write_states(path, n_states: int, period_s: float = 1e-3, *, declared_s: float | None,
                 resend_every: int = 0, cut_fraction: float | None = None,
                 drop: range | tuple = (), meta: dict | None = None) -> Path:
    """Write ``n_states`` DriveStates at t = i * period_s (``resend_every``: each
    such state published twice, as the lockstep plant resends); metadata
    duration_s = ``declared_s``.  ``cut_fraction``: keep only that fraction
    of the file's bytes afterwards, as a crash leaves it (no footer).  ``drop``:
    indices of states not written (lost on the way to the recorder).  ``meta``:
    further metadata (e.g. ``rig_name``)."""
    path = Path(path)
    enc = serialize_dynamic(DRIVE_STATE, mcaplog.message_definition(DRIVE_STATE))[DRIVE_STATE]
    meta = {"mode": "off", "control_period_s": repr(period_s), **(meta or {})}
    if declared_s is not None:
        meta["duration_s"] = repr(declared_s)
    t0 = 1_700_000_000_000_000_000
    with mcaplog.McapLog(path, meta, chunk_flush_s=0.05, background_flush=False) as log:
        cid = log.add_topic("/drive_state", DRIVE_STATE, type_hash_str="RIHS01_" + "0" * 64)
        for i in range(n_states):
            if i in drop:
                continue
            ns = int(round(i * period_s * 1e9))
            msg = {"header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}},
                   "sensor_names": ["motor", "tool"], "sensor_speeds": [0.1 * i, 0.1 * i],
                   "motor_torque": 1.0}
            for _ in range(2 if resend_every and i and i % resend_every == 0 else 1):
                log.write(cid, enc(msg), t0 + ns)
    if cut_fraction is not None:
        data = path.read_bytes()
        path.write_bytes(data[:int(len(data) * cut_fraction)])
    return path


def write_trace(path, trace, meta: dict | None = None, definition: str | None = None) -> Path:
    """Write a Trace's rows as DriveStates, packed as the driver packs them
    (``mrdrive_common.messages.state_message``: a channel with every value
    NaN, or one its schema does not carry, as an empty array; scalars as
    they are).  ``definition``: the DriveState definition to write with
    (default the installed one; an older one makes an old recording)."""
    import numpy as np

    from mrdrive_core.io.channels import CHANNELS, GROUP_NAMES_FIELD

    path = Path(path)
    text = definition or mcaplog.message_definition(DRIVE_STATE)
    enc = serialize_dynamic(DRIVE_STATE, text)[DRIVE_STATE]
    t0 = 1_700_000_000_000_000_000
    sc = trace.schema
    with mcaplog.McapLog(path, dict(meta or {}), chunk_flush_s=0.05,
                         background_flush=False) as log:
        cid = log.add_topic("/drive_state", DRIVE_STATE, definition=text,
                            type_hash_str="RIHS01_" + "0" * 64)
        for row in trace.data:
            ns = int(round(row[0] * 1e9))
            msg = {"header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}}}
            for group, field in GROUP_NAMES_FIELD.items():
                msg[field] = list(sc.labels(group))
            for ch in CHANNELS[1:]:
                if not ch.in_message or (definition and ch.name not in definition):
                    continue
                v = row[sc.columns(ch.name)]
                if sc.is_scalar(ch.name):
                    msg[ch.name] = float(v[0])
                elif v.size and not np.isnan(v).all():
                    msg[ch.name] = v.tolist()
            log.write(cid, enc(msg), t0 + ns)
    return path
