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
