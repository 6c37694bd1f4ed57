"""The UDP link between a rig's DAQ and the driver: frames of protocol version 1.

ROS-free (no rclpy): the virtual rig (``mrdrive_sim.virtual_rig``) and the
driver's ``udp`` backend (``mrdrive_driver.device.udp``) both speak it; every
field, unit and version rule is documented in docs/rig-protocol.md, which is
the normative text (this module implements it).

A frame is one UDP datagram, little-endian throughout::

    offset  size  field
    0       4     magic b"MRDR"
    4       1     version (VERSION = 1)
    5       1     frame type (FrameType)
    6       2     payload length L [bytes] (u16)
    8       4     sequence number (u32, +1 per frame sent by that side, wrapping)
    12      L     payload (layout per frame type, below)
    12+L    4     CRC-32 (zlib.crc32, IEEE 802.3) of bytes 0 .. 12+L-1

Frame types: HELLO (host -> rig: open a session), INFO (rig -> host: the
rig's channels and calibration, answer to HELLO), SETPOINT (host -> rig:
coil-current set-points [A] per damper), MEASUREMENT (rig -> host, once per
period: encoder counters, torque meters [N m], coil currents [A], rig time
[ns], status flags and the rig's link counters).

``decode`` raises ``FrameError`` (a ValueError) for every bad frame, with
its reason in ``FrameError.reason`` (one of ``BAD_REASONS``); a receiver
counts it and carries on.  ``SequenceCheck`` counts the frames lost on the
way (sequence gaps) and rejects duplicates and frames older than the newest.
"""
from __future__ import annotations

import enum
import ipaddress
import socket
import struct
import zlib
from dataclasses import dataclass, field

MAGIC = b"MRDR"
#: the protocol version this module speaks; a frame of any other version is rejected
VERSION = 1
#: quadrature decoding: counts per encoder line (both edges of both channels)
QUADRATURE = 4
#: the largest frame either side sends or accepts [bytes] (below an Ethernet MTU)
MAX_FRAME = 1472

HEADER = struct.Struct("<4sBBHI")
CRC = struct.Struct("<I")
OVERHEAD = HEADER.size + CRC.size

_U32 = 0xFFFFFFFF


class FrameType(enum.IntEnum):
    HELLO = 1
    INFO = 2
    SETPOINT = 3
    MEASUREMENT = 4


# status flags of a MEASUREMENT (u32 bit field)
#: the hardware watchdog has tripped: no valid set-point for the watchdog
#: time, every coil current set to 0 A (k_min) until the next set-point
STATUS_WATCHDOG = 1 << 0
#: the motor is switched on (the rig runs; time_ns counts from the switch-on)
STATUS_RUNNING = 1 << 1
#: the set-point in effect was clipped to [0, i_max] for at least one damper
STATUS_CLIPPED = 1 << 2
#: the rig's loop fell behind real time since the previous frame
STATUS_OVERRUN = 1 << 3

#: the reasons ``decode`` gives for a bad frame
BAD_REASONS = ("length", "magic", "version", "crc", "type", "payload")

#: encoder kinds (INFO): an instrumented cross-section of the shaft, a damper's ring
KIND_SHAFT, KIND_RING = 0, 1


class FrameError(ValueError):
    """A frame that is not a valid version-1 frame; ``reason`` in BAD_REASONS."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f"bad frame ({reason}): {detail}")
        self.reason = reason


@dataclass(frozen=True)
class Hello:
    """host -> rig: open (or re-open) a session.  The rig answers with INFO,
    sends its MEASUREMENTs to the sender's address from then on and restarts
    its check of the host's sequence numbers.  Empty payload."""


@dataclass(frozen=True)
class Info:
    """rig -> host: what the rig measures and its actuators' calibration.

    rig_name : the rig's name (the driver's frame_id).
    period_ns : acquisition period [ns] (one MEASUREMENT per period).
    watchdog_ns : hardware watchdog time [ns].
    encoder_names, encoder_kinds, encoder_lines : per encoder counter, in
        MEASUREMENT order: name (a cross-section, or a damper for its ring),
        KIND_SHAFT / KIND_RING, lines per revolution (counts per revolution
        = QUADRATURE * lines).
    torque_meter_names : the torque meters, in MEASUREMENT order.
    damper_names : the dampers, in SETPOINT and MEASUREMENT order.
    i_max_a : largest coil current per damper [A] (set-points are clipped to
        [0, i_max]).
    k_at_zero, k_at_max : damping coefficient at 0 A and at i_max
        [N m s/rad] per damper (the actuator's calibration; linear between).
    """

    rig_name: str
    period_ns: int
    watchdog_ns: int
    encoder_names: tuple[str, ...]
    encoder_kinds: tuple[int, ...]
    encoder_lines: tuple[int, ...]
    torque_meter_names: tuple[str, ...]
    damper_names: tuple[str, ...]
    i_max_a: tuple[float, ...]
    k_at_zero: tuple[float, ...]
    k_at_max: tuple[float, ...]


@dataclass(frozen=True)
class Setpoint:
    """host -> rig: coil-current set-points [A], one per damper (INFO order).

    echo_seq : sequence number of the newest MEASUREMENT the host had when it
        sent this (0 before any); the rig does not act on it (latency probes).
    """

    currents_a: tuple[float, ...]
    echo_seq: int = 0


@dataclass(frozen=True)
class Measurement:
    """rig -> host, one per period.

    time_ns : rig time of the acquisition [ns] (u64; 0 at the motor's switch-on).
    status : STATUS_* flags.
    setpoint_seq : sequence number of the SETPOINT in effect (0 before any).
    rx_bad, rx_lost, overruns : the rig's counters since it started (u32,
        wrapping): bad host frames, host frames lost (sequence gaps), periods
        in which its loop fell behind real time.
    counts : per encoder, the quadrature counter (u32, wrapping; 0 at the
        rig's start, increasing in the positive sense of rotation).
    index_latch : per encoder, the counter's value at the latest index pulse.
    index_events : per encoder, index pulses seen (u32, wrapping; 0: none yet,
        index_latch then undefined).
    torques_nm : per torque meter [N m] (f32).
    currents_a : coil-current read-back per damper [A] (f32).
    """

    time_ns: int
    status: int
    setpoint_seq: int
    rx_bad: int
    rx_lost: int
    overruns: int
    counts: tuple[int, ...]
    index_latch: tuple[int, ...]
    index_events: tuple[int, ...]
    torques_nm: tuple[float, ...]
    currents_a: tuple[float, ...]


Message = Hello | Info | Setpoint | Measurement

_SETPOINT_HEAD = struct.Struct("<IHH")                 # echo_seq, n_dampers, reserved
_MEAS_HEAD = struct.Struct("<QIIIIIHHHH")              # time .. overruns, n_enc, n_tm, n_d, res
_INFO_HEAD = struct.Struct("<QQHHHH")                  # period, watchdog, n_enc, n_tm, n_d, res
_TYPES = {Hello: FrameType.HELLO, Info: FrameType.INFO, Setpoint: FrameType.SETPOINT,
          Measurement: FrameType.MEASUREMENT}


# ---------------------------------------------------------------------------
# payloads
# ---------------------------------------------------------------------------
def _pack_payload(msg: Message) -> bytes:
    if isinstance(msg, Hello):
        return b""
    if isinstance(msg, Setpoint):
        n = len(msg.currents_a)
        return (_SETPOINT_HEAD.pack(msg.echo_seq & _U32, n, 0)
                + struct.pack(f"<{n}f", *msg.currents_a))
    if isinstance(msg, Measurement):
        ne, nt, nd = len(msg.counts), len(msg.torques_nm), len(msg.currents_a)
        if not len(msg.index_latch) == len(msg.index_events) == ne:
            raise ValueError("counts, index_latch and index_events differ in length")
        enc = [v & _U32 for trio in zip(msg.counts, msg.index_latch, msg.index_events)
               for v in trio]
        return (_MEAS_HEAD.pack(msg.time_ns, msg.status & _U32, msg.setpoint_seq & _U32,
                                msg.rx_bad & _U32, msg.rx_lost & _U32, msg.overruns & _U32,
                                ne, nt, nd, 0)
                + struct.pack(f"<{3 * ne}I{nt}f{nd}f", *enc, *msg.torques_nm,
                              *msg.currents_a))
    if isinstance(msg, Info):
        ne, nt, nd = len(msg.encoder_names), len(msg.torque_meter_names), len(msg.damper_names)
        if not len(msg.encoder_kinds) == len(msg.encoder_lines) == ne:
            raise ValueError("encoder names, kinds and lines differ in length")
        if not len(msg.i_max_a) == len(msg.k_at_zero) == len(msg.k_at_max) == nd:
            raise ValueError("i_max_a, k_at_zero and k_at_max need one value per damper")
        names = (msg.rig_name,) + msg.encoder_names + msg.torque_meter_names + msg.damper_names
        if any("\n" in s for s in names):
            raise ValueError("names must not contain a newline")
        text = "\n".join(names).encode("utf-8")
        return (_INFO_HEAD.pack(msg.period_ns, msg.watchdog_ns, ne, nt, nd, 0)
                + struct.pack(f"<{ne}I{ne}B{3 * nd}d", *msg.encoder_lines,
                              *msg.encoder_kinds, *msg.i_max_a, *msg.k_at_zero,
                              *msg.k_at_max)
                + struct.pack("<H", len(text)) + text)
    raise TypeError(f"not a frame message: {type(msg).__name__}")


def _need(payload: bytes, size: int, what: str) -> None:
    if len(payload) != size:
        raise FrameError("payload", f"{what} payload is {len(payload)} bytes, "
                         f"its counts give {size}")


def _unpack_payload(ftype: FrameType, p: bytes) -> Message:
    if ftype == FrameType.HELLO:
        _need(p, 0, "HELLO")
        return Hello()
    if ftype == FrameType.SETPOINT:
        if len(p) < _SETPOINT_HEAD.size:
            raise FrameError("payload", "SETPOINT payload shorter than its head")
        echo, n, _ = _SETPOINT_HEAD.unpack_from(p)
        _need(p, _SETPOINT_HEAD.size + 4 * n, "SETPOINT")
        return Setpoint(struct.unpack_from(f"<{n}f", p, _SETPOINT_HEAD.size), echo)
    if ftype == FrameType.MEASUREMENT:
        if len(p) < _MEAS_HEAD.size:
            raise FrameError("payload", "MEASUREMENT payload shorter than its head")
        t, st, sp, bad, lost, over, ne, nt, nd, _ = _MEAS_HEAD.unpack_from(p)
        body = struct.Struct(f"<{3 * ne}I{nt}f{nd}f")
        _need(p, _MEAS_HEAD.size + body.size, "MEASUREMENT")
        v = body.unpack_from(p, _MEAS_HEAD.size)
        enc = v[:3 * ne]
        return Measurement(t, st, sp, bad, lost, over, enc[0::3], enc[1::3], enc[2::3],
                           v[3 * ne:3 * ne + nt], v[3 * ne + nt:])
    if ftype == FrameType.INFO:
        if len(p) < _INFO_HEAD.size:
            raise FrameError("payload", "INFO payload shorter than its head")
        period, wd, ne, nt, nd, _ = _INFO_HEAD.unpack_from(p)
        body = struct.Struct(f"<{ne}I{ne}B{3 * nd}dH")
        if len(p) < _INFO_HEAD.size + body.size:
            raise FrameError("payload", "INFO payload shorter than its counts give")
        v = body.unpack_from(p, _INFO_HEAD.size)
        ntext = v[-1]
        _need(p, _INFO_HEAD.size + body.size + ntext, "INFO")
        try:
            names = p[_INFO_HEAD.size + body.size:].decode("utf-8").split("\n")
        except UnicodeDecodeError:
            raise FrameError("payload", "INFO names are not UTF-8") from None
        if len(names) != 1 + ne + nt + nd:
            raise FrameError("payload", f"INFO has {len(names)} names, its counts give "
                             f"{1 + ne + nt + nd}")
        cal = v[2 * ne:2 * ne + 3 * nd]
        return Info(names[0], period, wd, tuple(names[1:1 + ne]), v[ne:2 * ne], v[:ne],
                    tuple(names[1 + ne:1 + ne + nt]), tuple(names[1 + ne + nt:]),
                    cal[0:nd], cal[nd:2 * nd], cal[2 * nd:])
    raise FrameError("type", f"unknown frame type {int(ftype)}")


# ---------------------------------------------------------------------------
# frames
# ---------------------------------------------------------------------------
def encode(msg: Message, seq: int) -> bytes:
    """The frame (bytes of one datagram) carrying ``msg`` with sequence number ``seq``."""
    payload = _pack_payload(msg)
    head = HEADER.pack(MAGIC, VERSION, int(_TYPES[type(msg)]), len(payload), seq & _U32)
    body = head + payload
    frame = body + CRC.pack(zlib.crc32(body) & _U32)
    if len(frame) > MAX_FRAME:
        raise ValueError(f"frame of {len(frame)} bytes exceeds MAX_FRAME = {MAX_FRAME}")
    return frame


def decode(frame: bytes) -> tuple[int, Message]:
    """(sequence number, message) of a frame; ``FrameError`` if it is bad.

    Checked in this order: length (at least the header and CRC, at most
    MAX_FRAME, and the payload length field), magic, version, CRC, type,
    payload (its counts against its size).
    """
    n = len(frame)
    if n < OVERHEAD or n > MAX_FRAME:
        raise FrameError("length", f"{n} bytes (a frame has {OVERHEAD} to {MAX_FRAME})")
    magic, version, ftype, length, seq = HEADER.unpack_from(frame)
    if n != OVERHEAD + length:
        raise FrameError("length", f"{n} bytes, the header says {OVERHEAD + length}")
    if magic != MAGIC:
        raise FrameError("magic", f"magic {magic!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise FrameError("version", f"protocol version {version}, this side speaks "
                         f"{VERSION}")
    (crc,) = CRC.unpack_from(frame, n - CRC.size)
    if zlib.crc32(frame[:n - CRC.size]) & _U32 != crc:
        raise FrameError("crc", "CRC-32 mismatch")
    try:
        ft = FrameType(ftype)
    except ValueError:
        raise FrameError("type", f"unknown frame type {ftype}") from None
    return seq, _unpack_payload(ft, frame[HEADER.size:n - CRC.size])


def check_loopback(host: str) -> str:
    """``host`` as an IP string if it is a loopback address (127.0.0.0/8,
    ::1), else ValueError: the rig link never leaves this machine."""
    try:
        addr = ipaddress.ip_address(socket.gethostbyname(str(host)))
    except (OSError, ValueError):
        raise ValueError(f"host {host!r} is not an IP address or a resolvable name") from None
    if not addr.is_loopback:
        raise ValueError(f"host {host!r} ({addr}) is not a loopback address: the rig "
                         "link stays on this machine (127.0.0.0/8)")
    return str(addr)


# ---------------------------------------------------------------------------
# sequence numbers and counters
# ---------------------------------------------------------------------------
def wrapped_difference(new: int, old: int) -> int:
    """``new - old`` of two u32 wrapping counters, as a signed 32-bit number
    (exact while the true difference is within +-2**31)."""
    return ((int(new) - int(old) + 0x80000000) & _U32) - 0x80000000


@dataclass
class SequenceCheck:
    """The receiving side's check of one sender's sequence numbers.

    ``accept(seq)``: True for the next frame (counting ``lost`` the frames
    skipped by a gap), False for a duplicate or a frame older than the newest
    accepted (counted ``out_of_order``, to be dropped).  The first frame after
    ``reset()`` is accepted whatever its number.
    """

    last: int | None = None
    lost: int = 0
    out_of_order: int = 0

    def reset(self) -> None:
        """Forget the sender's numbering (a new session); the counts stay."""
        self.last = None

    def accept(self, seq: int) -> bool:
        if self.last is None:
            self.last = seq & _U32
            return True
        gap = (seq - self.last - 1) & _U32
        if gap >= 0x80000000:          # seq <= last: duplicate or late
            self.out_of_order += 1
            return False
        self.lost += gap
        self.last = seq & _U32
        return True


@dataclass
class LinkCounts:
    """Frames seen by one receiver: ``good``, ``bad`` per reason (BAD_REASONS),
    ``lost`` (sequence gaps) and ``out_of_order`` (duplicates, late)."""

    good: int = 0
    bad: dict = field(default_factory=lambda: {r: 0 for r in BAD_REASONS})
    seq: SequenceCheck = field(default_factory=SequenceCheck)

    def receive(self, frame: bytes, session: type | None = None) -> Message | None:
        """The message of ``frame`` if it is good and in sequence, else None
        (counted).  A good frame of type ``session`` (e.g. ``Hello``) opens a
        new session: the sender's numbering starts anew with it."""
        try:
            seq, msg = decode(frame)
        except FrameError as exc:
            self.bad[exc.reason] += 1
            return None
        if session is not None and isinstance(msg, session):
            self.seq.reset()
        if not self.seq.accept(seq):
            return None
        self.good += 1
        return msg

    @property
    def n_bad(self) -> int:
        return sum(self.bad.values())

    def as_dict(self) -> dict:
        """{counter: value}, the bad ones as ``bad_<reason>``."""
        d = {"good": self.good, "bad": self.n_bad, "lost": self.seq.lost,
             "out_of_order": self.seq.out_of_order}
        d.update({f"bad_{r}": v for r, v in self.bad.items()})
        return d
