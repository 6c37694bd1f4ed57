"""The messages of the topic contract <-> the core's data (ROS shell code).

``state_message`` packs an ``io.channels.Sample`` into a DriveState by the
output schema (every channel with ``in_message``, its field of the same
name), so the plant node and a real-rig driver publish the same layout and
the MCAP reader (``io.runlog``) reads it back by the same schema.  The
spectrum and command messages carry the excitation lines and k of
``mrdrive_core.control``.  Units SI, as in the message comments.

``header.frame_id`` of all three messages is the name of the rig the
publishing node is configured with (docs/topic-contract.md, "Frames").
"""
from __future__ import annotations

import numpy as np

from builtin_interfaces.msg import Time as TimeMsg
from mrdrive_core.io.channels import CHANNELS, GROUP_NAMES_FIELD, stamp_ns, stamp_time
from mrdrive_msgs.msg import DamperCommand, DriveState, ExcitationSpectrum


def time_msg(t: float) -> TimeMsg:
    """A time [s] as a builtin_interfaces/Time (integer nanoseconds)."""
    return stamp_msg(stamp_ns(t))


def stamp_msg(ns: int) -> TimeMsg:
    """A stamp [ns] as a builtin_interfaces/Time."""
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def time_ns(msg_time) -> int:
    """Nanoseconds of a builtin_interfaces/Time."""
    return int(msg_time.sec) * 1_000_000_000 + int(msg_time.nanosec)


def time_s(msg_time) -> float:
    """Seconds of a builtin_interfaces/Time, as every consumer computes them."""
    return stamp_time(time_ns(msg_time))


def state_message(sample, frame_id: str = "") -> DriveState:
    """DriveState of a Sample (the schema's channels and names).  A channel
    the sample does not measure (every value NaN: real sensing, a rig's DAQ;
    or an optional channel its schema does not carry) goes as an empty
    array; a scalar one as NaN (docs/topic-contract.md)."""
    msg = DriveState()
    msg.header.stamp = time_msg(sample.t)
    msg.header.frame_id = frame_id
    sc = sample.schema
    for group, field in GROUP_NAMES_FIELD.items():
        setattr(msg, field, list(sc.labels(group)))
    row = sample.data
    for ch in CHANNELS[1:]:
        if not ch.in_message:
            continue
        vals = row[sc.columns(ch.name)]
        if sc.is_scalar(ch.name):
            setattr(msg, ch.name, float(vals[0]))
        elif vals.size and not np.isnan(vals).all():
            setattr(msg, ch.name, vals.tolist())
        # else: not measured, the field stays empty
    return msg


def spectrum_message(header, spec, supply_hz: float, speeds,
                     frame_id: str | None = None) -> ExcitationSpectrum:
    """ExcitationSpectrum of estimated lines (``control.estimator.Spectra``):
    the electric lines first (retarding amplitude 0), then the retarding ones.
    ``header``: the state's (its stamp); ``frame_id`` replaces its frame_id."""
    le, lr = np.asarray(spec.lines_e, float), np.asarray(spec.lines_r, float)
    msg = ExcitationSpectrum()
    msg.header.stamp = header.stamp
    msg.header.frame_id = header.frame_id if frame_id is None else frame_id
    msg.frequencies = np.concatenate([le[:, 0], lr[:, 0]]).tolist()
    msg.electric_torque_spectrum = np.concatenate([le[:, 1], np.zeros(len(lr))]).tolist()
    msg.retarding_torque_spectrum = np.concatenate([np.zeros(len(le)), lr[:, 1]]).tolist()
    msg.slip = float(spec.slip)
    msg.supply_frequency = float(supply_hz)
    msg.motor_speed = float(speeds[0])
    msg.tool_speed = float(speeds[1])
    return msg


def lines_from_message(msg: ExcitationSpectrum):
    """(lines_e, lines_r) arrays (n, 2) of (frequency [Hz], amplitude [N*m]);
    None when the message is malformed.  Non-finite amplitudes count as 0
    (``mrdrive_core.control.plugin.clean_lines``: the batch core's spectra
    laws read the same)."""
    from mrdrive_core.control.plugin import clean_lines

    return clean_lines(msg.frequencies, msg.electric_torque_spectrum,
                       msg.retarding_torque_spectrum)


def command_message(stamp, state_stamp, damper_names, k, mode: str,
                    frame_id: str = "", planned_delay_s: float = 0.0) -> DamperCommand:
    """DamperCommand answering the state of ``state_stamp`` (k [N*m*s/rad]);
    ``mode`` one of DamperCommand.MODE_*; ``planned_delay_s`` [s]: the delay
    after that state the law planned k for (0: none declared)."""
    out = DamperCommand()
    out.header.stamp = stamp
    out.header.frame_id = frame_id
    out.state_stamp = state_stamp
    out.damper_names = list(damper_names)
    out.k = [float(v) for v in k]
    out.mode = mode
    out.planned_delay_s = float(planned_delay_s)
    return out
