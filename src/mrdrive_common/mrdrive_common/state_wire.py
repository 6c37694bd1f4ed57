"""A DriveState serialised without building the message (ROS shell code).

The plant publishes one DriveState per control period (1 kHz).  Building
the Python message (``messages.state_message``: a list per field, rosidl's
per-element checks) and converting it to CDR in ``publish`` took about
0.2 ms of the plant's ~0.8 ms per state.  :class:`StateWire` writes the
same bytes directly: the serialised message of a schema is laid out once
(names, frame_id, the lengths of the sequences) as a template, and each
state only writes its stamp and its float64 values into the template, in
one indexed numpy assignment.  ``Publisher.publish`` takes the bytes as
they are (rclpy publishes ``bytes`` raw), so the subscribers and the
recorder receive exactly what a published ``state_message`` gives:
tests/ros/test_state_wire.py compares the bytes with
``rclpy.serialization.serialize_message(state_message(sample))`` for the
ideal and the rig's sensing, NaN, empty channels and stamps.

The encoding is the one rmw_fastrtps writes: an encapsulation header
(CDR little endian, ``00 01 00 00``), then the fields in message order,
each primitive aligned to its size from the start of the body; a string is
its uint32 length (with the NUL), its bytes and a NUL; a sequence its
uint32 count and its elements (float64 aligned to 8).  A channel the sample
does not measure (every value NaN) goes as an empty sequence, a scalar one
as NaN (``state_message``'s rules); a change of which channels are empty
lays the template out anew.
"""
from __future__ import annotations

import struct

import numpy as np

from mrdrive_core.io.channels import CHANNELS, GROUP_NAMES_FIELD, stamp_ns

#: the CDR encapsulation header of a little-endian plain CDR payload
CDR_LE = b"\x00\x01\x00\x00"
_HEADER = len(CDR_LE)


class _Writer:
    """Plain CDR (little endian) into a bytearray, aligned from the body's start."""

    def __init__(self) -> None:
        self.buf = bytearray(CDR_LE)

    def _align(self, n: int) -> None:
        pad = (-(len(self.buf) - _HEADER)) % n
        self.buf += b"\x00" * pad

    def u32(self, v: int) -> None:
        self._align(4)
        self.buf += struct.pack("<I", v)

    def i32(self, v: int) -> None:
        self._align(4)
        self.buf += struct.pack("<i", v)

    def string(self, s: str) -> None:
        b = s.encode("utf-8")
        self.u32(len(b) + 1)
        self.buf += b + b"\x00"

    def strings(self, names) -> None:
        self.u32(len(names))
        for s in names:
            self.string(s)

    def f64(self, n: int) -> int:
        """Room for ``n`` float64 (aligned, zeros); their first index in a
        float64 view of the body."""
        if n:
            self._align(8)
        at = (len(self.buf) - _HEADER) // 8
        self.buf += b"\x00" * (8 * n)
        return at

    def f64_seq(self, n: int) -> int:
        self.u32(n)
        return self.f64(n)


class StateWire:
    """The serialised DriveState of each Sample of one schema (module doc).

    ``pack(sample)`` -> (bytes, stamp [ns]); ``values(field)`` the float
    values of a field of the last packed state as the message carries them
    (a list; empty when not measured; a float for a scalar field).
    """

    def __init__(self, frame_id: str = "") -> None:
        from mrdrive_msgs.msg import DriveState

        self.frame_id = frame_id
        self._fields = list(DriveState.get_fields_and_field_types().items())
        self._schema = None
        self._key = None
        self._row = None

    # -- layout ---------------------------------------------------------------
    def _set_schema(self, schema) -> None:
        self._schema = schema
        self._names = {field: tuple(schema.labels(group))
                       for group, field in GROUP_NAMES_FIELD.items()}
        chans = [ch for ch in CHANNELS[1:] if ch.in_message]
        self._scalar = {ch.name: schema.columns(ch.name).start for ch in chans
                        if schema.is_scalar(ch.name)}
        self._seq = {ch.name: np.arange(schema.columns(ch.name).start,
                                        schema.columns(ch.name).stop)
                     for ch in chans if not schema.is_scalar(ch.name)}
        # the sequence channels with columns, in one array, and where each starts
        with_cols = [name for name, cols in self._seq.items() if cols.size]
        self._seq_names = with_cols
        self._all_cols = (np.concatenate([self._seq[n] for n in with_cols]) if with_cols
                          else np.zeros(0, dtype=int))
        self._starts = np.cumsum([0] + [self._seq[n].size for n in with_cols[:-1]])
        self._key = None

    def _layout(self, present: dict) -> None:
        """The template for the channels ``present`` (name -> bool)."""
        w = _Writer()
        w.i32(0)     # header.stamp.sec, written per state
        w.u32(0)     # header.stamp.nanosec
        w.string(self.frame_id)
        slots, cols = [], []
        for field, ftype in self._fields[1:]:
            if field in self._names:
                w.strings(self._names[field])
            elif ftype == "sequence<double>":
                c = self._seq.get(field)
                n = c.size if c is not None and present.get(field, False) else 0
                at = w.f64_seq(n)
                if n:
                    slots.extend(range(at, at + n))
                    cols.extend(c.tolist())
            elif ftype == "double":
                at = w.f64(1)
                if field in self._scalar:
                    slots.append(at)
                    cols.append(self._scalar[field])
            else:   # a field type this writer does not know: never guess its bytes
                raise TypeError(f"DriveState.{field}: type {ftype!r} not supported")
        self._buf = w.buf
        self._view = np.frombuffer(self._buf, dtype="<f8", offset=_HEADER,
                                   count=(len(self._buf) - _HEADER) // 8)
        self._slots = np.asarray(slots, dtype=np.intp)
        self._cols = np.asarray(cols, dtype=np.intp)
        self._present = present

    # -- per state ------------------------------------------------------------
    def pack(self, sample) -> tuple[bytes, int]:
        """The serialised DriveState of ``sample`` and its stamp [ns]."""
        if sample.schema is not self._schema:
            self._set_schema(sample.schema)
        row = sample.data
        if self._all_cols.size:
            nan = np.isnan(row[self._all_cols])
            all_nan = np.logical_and.reduceat(nan, self._starts)
            key = all_nan.tobytes()
        else:
            all_nan, key = (), b""
        if key != self._key:
            self._layout({n: not bool(a) for n, a in zip(self._seq_names, all_nan)})
            self._key = key
        self._view[self._slots] = row[self._cols]
        ns = stamp_ns(sample.t)
        struct.pack_into("<iI", self._buf, _HEADER, ns // 1_000_000_000, ns % 1_000_000_000)
        self._row = row
        self._stamp_ns = ns
        return bytes(self._buf), ns

    def values(self, field: str):
        """The values of ``field`` in the last packed state, as its message has them."""
        if field in self._scalar:
            return float(self._row[self._scalar[field]])
        cols = self._seq.get(field)
        if cols is None or not cols.size or not self._present.get(field, False):
            return []
        return self._row[cols].tolist()

    def names(self, field: str) -> tuple[str, ...]:
        """The names of a names field (``sensor_names`` …) of the schema."""
        return self._names[field]

    def view(self):
        """The last packed state as a read-only stand-in of its DriveState
        (``header`` and every field, as the message has them), for the
        consumers that read a message (the JointState mirror)."""
        from types import SimpleNamespace

        from std_msgs.msg import Header

        from mrdrive_common.messages import stamp_msg

        fields = {f: self.values(f) for f, t in self._fields[1:] if f not in self._names}
        fields.update({f: list(v) for f, v in self._names.items()})
        return SimpleNamespace(header=Header(stamp=stamp_msg(self._stamp_ns),
                                             frame_id=self.frame_id), **fields)


class StateHead:
    """The head of a DriveState read from its serialised bytes: stamp,
    frame_id, ``sensor_names`` and ``sensor_speeds`` (what the estimator
    uses), without deserialising the rest of the message.

    ``read(data)`` -> (sec, nanosec, frame_id, sensor_names, sensor_speeds
    [rad/s] as a tuple of floats), or None when ``data`` is not a plain
    little-endian CDR DriveState this reader can walk (the caller then
    deserialises it).  The frame_id and names of the last message are kept:
    a message whose bytes from frame_id to the end of the names are the
    same (every state of one plant) is read with one comparison."""

    def __init__(self) -> None:
        self._prefix = None     # bytes from the frame_id's length to the names' end
        self._frame = ""
        self._names: tuple[str, ...] = ()
        self._speeds_at = 0     # offset of sensor_speeds' count

    @staticmethod
    def _align(off: int, n: int) -> int:
        return off + (-(off - _HEADER)) % n

    def _walk(self, data: bytes):
        """(frame_id, names, offset of the speeds' count) by walking the strings."""
        u32 = struct.Struct("<I").unpack_from
        off = 12
        (n,) = u32(data, off)
        frame = data[off + 4:off + 4 + n - 1].decode("utf-8")
        off = self._align(off + 4 + n, 4)
        (count,) = u32(data, off)
        off += 4
        names = []
        for _ in range(count):
            off = self._align(off, 4)
            (n,) = u32(data, off)
            names.append(data[off + 4:off + 4 + n - 1].decode("utf-8"))
            off += 4 + n
        return frame, tuple(names), off

    def read(self, data: bytes):
        try:
            if data[:4] != CDR_LE:
                return None
            sec, nsec = struct.unpack_from("<iI", data, _HEADER)
            if self._prefix is None or not data.startswith(self._prefix, 12):
                frame, names, end = self._walk(data)
                self._prefix = data[12:end]
                self._frame, self._names = frame, names
                self._speeds_at = self._align(end, 4)
            off = self._speeds_at
            (n,) = struct.unpack_from("<I", data, off)
            off += 4
            if n:
                off = self._align(off, 8)
            speeds = struct.unpack_from(f"<{n}d", data, off)
        except (struct.error, UnicodeDecodeError, IndexError):
            self._prefix = None
            return None
        return sec, nsec, self._frame, self._names, speeds
