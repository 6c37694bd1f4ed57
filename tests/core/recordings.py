"""Synthetic DriveState recordings for the tests (no ROS): the recorder's file
layout (mcaplog), states every ``period_s`` with the run's declared metadata."""
from __future__ import annotations

from pathlib import Path

from mcap_ros2._dynamic import serialize_dynamic

from mrdrive_core.io import mcaplog

DRIVE_STATE = "mrdrive_msgs/msg/DriveState"


def write_states(path, n_states: int, period_s: float = 1e-3, *, declared_s: float | None,
                 resend_every: int = 0, resend: tuple = (), cut_fraction: float | None = None,
                 drop: range | tuple = (), meta: dict | None = None) -> Path:
    """Write ``n_states`` DriveStates at t = i * period_s (``resend_every``: each
    such state published twice, as the lockstep plant resends; ``resend``:
    indices of further states published twice, t = 0 included); metadata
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
            twice = i in resend or (resend_every and i and i % resend_every == 0)
            for _ in range(2 if twice else 1):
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


DAMPER_COMMAND = "mrdrive_msgs/msg/DamperCommand"


def write_rig_run(path, *, t, sensor_names, sensor_speeds, segment_names, segment_torques,
                  damper_names, k_held, mode: str, meta: dict | None = None,
                  coil_currents=None) -> Path:
    """Write a start-up as a rig's recorder does (the recorder's layout:
    DriveState on /drive_state, one DamperCommand per state on
    /damper_command answering it, the run's metadata): only the measured
    fields carry data; every model-only field a rig cannot measure
    (ring_speeds, damper_torques, k_effective, motor_torque,
    retarding_torque) is NaN, so a reader that used one would fail.
    t [s], sensor_speeds (n, n_s) [rad/s], segment_torques (n, n_m) [N m],
    k_held (n_d,) [N m s/rad]."""
    import math

    path = Path(path)
    enc_s = serialize_dynamic(DRIVE_STATE, mcaplog.message_definition(DRIVE_STATE))[DRIVE_STATE]
    enc_c = serialize_dynamic(DAMPER_COMMAND,
                              mcaplog.message_definition(DAMPER_COMMAND))[DAMPER_COMMAND]
    period = float(t[1] - t[0])
    meta = {"mode": mode, "control_period_s": repr(period),
            "duration_s": repr(float(t[-1])), **(meta or {})}
    nd = len(damper_names)
    nan = [math.nan] * nd
    t0 = 1_700_000_000_000_000_000
    with mcaplog.McapLog(path, meta, chunk_flush_s=0.5, background_flush=False) as log:
        cs = log.add_topic("/drive_state", DRIVE_STATE, type_hash_str="RIHS01_" + "0" * 64)
        cc = log.add_topic("/damper_command", DAMPER_COMMAND,
                           type_hash_str="RIHS01_" + "1" * 64)
        for i, ti in enumerate(t):
            ns = int(round(float(ti) * 1e9))
            stamp = {"sec": ns // 10**9, "nanosec": ns % 10**9}
            msg = {"header": {"stamp": stamp, "frame_id": "rig"},
                   "sensor_names": list(sensor_names),
                   "sensor_speeds": [float(v) for v in sensor_speeds[i]],
                   "damper_names": list(damper_names), "ring_speeds": nan,
                   "damper_torques": nan, "k_effective": nan,
                   "segment_names": list(segment_names),
                   "segment_torques": [float(v) for v in segment_torques[i]],
                   "motor_torque": math.nan, "retarding_torque": math.nan,
                   "motor_currents": []}
            if coil_currents is not None:
                msg["coil_currents"] = [float(v) for v in coil_currents[i]]
            log.write(cs, enc_s(msg), t0 + ns)
            cmd = {"header": {"stamp": stamp, "frame_id": "rig"}, "state_stamp": stamp,
                   "damper_names": list(damper_names), "k": [float(v) for v in k_held],
                   "mode": mode}
            log.write(cc, enc_c(cmd), t0 + ns + 1000)
    return path
