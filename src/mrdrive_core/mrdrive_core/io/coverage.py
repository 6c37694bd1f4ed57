"""How much of its run a recording holds: truncated, short and gapped MCAP files.

A recorder killed by a crash leaves a file without its MCAP footer (readable
up to its last complete chunk, ``mcaplog``); a run stopped early leaves a
complete file that holds less simulated time than the run declared.  A run
started by ``mrdrive run`` declares its ``duration_s`` and
``control_period_s`` in the recording's metadata record; :func:`coverage`
compares the time span of the recorded ``DriveState`` messages with them,
so the report and the replayer can say so instead of treating a short run
as a whole one.

Times in seconds, from the messages' header stamps.
"""
from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass
from pathlib import Path

from . import mcaplog
from .channels import stamp_time

DRIVE_STATE = "mrdrive_msgs/msg/DriveState"
#: MCAP magic bytes at the start (and the end) of every MCAP file
MAGIC = b"\x89MCAP0\r\n"


class NotARecording(ValueError):
    """The file is empty, not MCAP, or holds no messages (the reason says which)."""


@dataclass(frozen=True)
class Coverage:
    """What a recording holds against what its run declared.

    path : the file.
    complete : the file ends with its MCAP footer (closed cleanly).
    n_messages : messages of every topic in the file.
    n_states : DriveState messages (a lockstep resend counted once).
    first_s, last_s : stamps of the first and last DriveState [s] (None: none).
    declared_s : the run's ``duration_s`` from the metadata [s] (None: not declared).
    period_s : the run's ``control_period_s`` [s] (None: not declared).
    time_mode : the run's ``time_mode`` (``lockstep`` or ``realtime``; None:
        not declared, e.g. a rig driver's recording).
    """

    path: str
    complete: bool
    n_messages: int
    n_states: int
    first_s: float | None
    last_s: float | None
    declared_s: float | None
    period_s: float | None
    time_mode: str | None = None

    @property
    def held_s(self) -> float:
        """Time span of the recorded states [s] (0 with fewer than two)."""
        if self.first_s is None or self.last_s is None:
            return 0.0
        return self.last_s - self.first_s

    @property
    def expected_states(self) -> int | None:
        """States of the declared run (t = 0 .. duration every period), if declared."""
        if not self.declared_s or not self.period_s:
            return None
        return int(round(self.declared_s / self.period_s)) + 1

    @property
    def short(self) -> bool:
        """The states end more than half a period (or 1 ms) before the declared
        duration."""
        if not self.declared_s:
            return False
        tol = 0.5 * (self.period_s or 1e-3)
        return self.held_s < self.declared_s - tol

    @property
    def span_states(self) -> int | None:
        """States from the first to the last recorded one, one per period (None:
        no period declared, or fewer than two states)."""
        if not self.period_s or self.first_s is None or self.n_states < 2:
            return None
        return int(round(self.held_s / self.period_s)) + 1

    @property
    def missing_states(self) -> int:
        """States within the recorded span that the file does not hold; 0 when
        the span is not known.  Either never published (a realtime plant that
        falls behind publishes only the newest of the states due in one tick
        and counts the others ``skipped`` on /diagnostics) or lost on the way
        to the recorder (a best-effort state while it was starved): ``why_missing``."""
        span = self.span_states
        return 0 if span is None else max(0, span - self.n_states)

    def why_missing(self) -> str:
        """Where the missing states went, as far as the run's time mode tells."""
        if self.time_mode == "lockstep":
            return "lost on the way to the recorder"
        skipped = ("skipped by the realtime plant when it fell behind, or lost on the way "
                   "to the recorder; the plant's /diagnostics count its skips")
        if self.time_mode == "realtime":
            return skipped
        return "not published (" + skipped.replace(", or lost", ") or lost", 1)

    def warning(self) -> str | None:
        """One line saying what is missing, or None for a whole recording."""
        name = Path(self.path).name
        parts = []
        if not self.complete:
            parts.append("is truncated (no MCAP footer: the recorder did not close it, "
                         f"e.g. it was killed; `scripts/mrdrive recover {name}` rewrites it "
                         "for other readers)")
        if self.short:
            exp = self.expected_states
            parts.append(f"holds {self.held_s:.3f} s of the {self.declared_s:g} s its run "
                         f"declared ({self.n_states}"
                         + (f" of {exp}" if exp else "") + " states)")
        elif not self.complete:
            parts.append(f"holds {self.held_s:.3f} s ({self.n_states} states)")
        if self.missing_states:
            parts.append(f"misses {self.missing_states} of the {self.span_states} states "
                         f"between t = {self.first_s:.3f} and {self.last_s:.3f} s "
                         f"({self.why_missing()})")
        if not parts:
            return None
        return f"{name} " + "; ".join(parts)


def _declared_text(meta: dict, key: str) -> str | None:
    """A metadata entry as text (JSON strings decoded), None if absent."""
    value = meta.get(key)
    if value is None:
        return None
    try:
        value = json.loads(value) if isinstance(value, str) else value
    except ValueError:
        pass
    return str(value) if value not in ("", None) else None


def _declared(meta: dict, key: str) -> float | None:
    try:
        value = float(json.loads(meta[key]) if isinstance(meta.get(key), str) else meta[key])
    except (KeyError, TypeError, ValueError):
        return None
    return value if math.isfinite(value) and value > 0 else None


def header_stamp_ns(cdr: bytes) -> int:
    """The header stamp [ns] of a CDR-serialised message whose first field is a
    ``std_msgs/Header`` (DriveState): int32 sec, uint32 nanosec right after the
    4-byte encapsulation header (byte 1: 0 big-, 1 little-endian)."""
    endian = "<" if cdr[1] & 1 else ">"
    sec, nanosec = struct.unpack_from(endian + "iI", cdr, 4)
    return sec * 1_000_000_000 + nanosec


def check_mcap(path) -> None:
    """Raise NotARecording unless ``path`` is a non-empty file starting with
    the MCAP magic."""
    p = Path(path)
    if p.is_dir():
        raise NotARecording(f"{p}: is a folder, not a recording")
    if not p.is_file():
        raise NotARecording(f"{p}: no such file")
    size = p.stat().st_size
    if size == 0:
        raise NotARecording(f"{p}: empty file (0 bytes)")
    with open(p, "rb") as f:
        head = f.read(len(MAGIC))
    if head != MAGIC:
        raise NotARecording(f"{p}: not an MCAP file (it does not start with the MCAP magic)")


def coverage(path, state_topic: str | None = None) -> Coverage:
    """Scan a recording (complete or truncated) and return its Coverage.

    Reads the raw messages once (no decoding; stamps from the CDR header).
    Raises NotARecording for an empty or non-MCAP file or one without any
    message.
    """
    check_mcap(path)
    schemas = mcaplog.read_schemas(path)
    states = [t for t, (ty, _) in schemas.items() if ty == DRIVE_STATE]
    topic = state_topic or (states[0] if states else None)
    n_msgs, n_states, first, last, last_data = 0, 0, None, None, None
    for t, _type, _log_ns, data in mcaplog.read_messages(path):
        n_msgs += 1
        if t != topic:
            continue
        ns = header_stamp_ns(data)
        if last is not None and ns == last and (ns > 0 or data == last_data):
            continue  # the same state published again (lockstep resend; at 0: byte-identical)
        n_states += 1
        first = ns if first is None else first
        last, last_data = ns, data
    if n_msgs == 0:
        raise NotARecording(f"{path}: holds no messages")
    try:
        meta = mcaplog.read_metadata(path)
    except KeyError:
        meta = {}
    return Coverage(str(path), mcaplog.is_complete(path), n_msgs, n_states,
                    None if first is None else stamp_time(first),
                    None if last is None else stamp_time(last),
                    _declared(meta, "duration_s"), _declared(meta, "control_period_s"),
                    _declared_text(meta, "time_mode"))


def coverage_of_run(log) -> Coverage:
    """The Coverage of an already decoded ``runlog.RunLog`` (no second read)."""
    t = log.t
    return Coverage(str(log.path), mcaplog.is_complete(log.path), -1, len(t),
                    float(t[0]) if len(t) else None, float(t[-1]) if len(t) else None,
                    _declared(log.metadata, "duration_s"),
                    _declared(log.metadata, "control_period_s"),
                    _declared_text(log.metadata, "time_mode"))
