"""ROS-free MCAP log library: rosbag2-compatible writer and a tolerant reader.

The recorder node hands this module already-serialised CDR bytes (from rclpy
raw subscriptions); nothing here imports rclpy.  Files follow the MCAP
``ros2`` profile as rosbag2's MCAP storage plugin writes it, so that
``ros2 bag``, Foxglove and the ``rosbags`` library read them:

* header profile ``ros2``; one Schema per message type, named
  ``pkg/msg/Type``, encoding ``ros2msg``, data = the complete concatenated
  definition (`message_definition`);
* Channels with message encoding ``cdr`` and metadata
  ``offered_qos_profiles`` (rosbag2 YAML, `qos_profile_yaml`) and
  ``topic_type_hash`` (``RIHS01_...``, `type_hash`);
* non-decreasing log times (later-than-last is enforced by clamping);
* chunks (zstd) with message indexes, chunk indexes and a summary;
* one Metadata record (name `RUN_METADATA_NAME`) with the run's
  configuration, written right after the header.

Crash safety: the open chunk is closed and flushed to the operating system
whenever it holds more than ``chunk_flush_s`` of log time or has been open
for ``chunk_flush_s`` of wall time (checked on every write and by a small
background thread), so a SIGKILLed recorder loses at most about
``chunk_flush_s`` of data; `read_messages` reads such a truncated file up
to its last complete chunk.

A full disk (ENOSPC, EDQUOT) or a file-size limit (EFBIG, ``ulimit -f``)
does not empty the file: the writer cuts it back to the end of the last
chunk that was written whole, appends a Data End record and a summary-less
Footer (50 bytes, a valid MCAP file without a summary section) and raises
`LogFullError`; every message of the chunks written before stays readable.
Chunks are also closed by size (``chunk_size``, 256 KiB uncompressed by
default), so the first chunk reaches the disk early even when the start-up
messages are large.

Times: nanoseconds (int).  See ``docs/recording.md``.
"""
from __future__ import annotations

import errno
import os
import re
import struct
import sys
import threading
import time
import warnings
from pathlib import Path
from typing import Iterable, Iterator, Mapping

from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

#: Name of the one Metadata record holding the run's configuration.
RUN_METADATA_NAME = "mrdrive_run"
#: Separator between the blocks of a concatenated ros2msg definition.
DEFINITION_SEPARATOR = "=" * 80
#: RMW_DURATION_INFINITE as rosbag2 writes it {sec, nsec}.
DURATION_INFINITE = (9223372036, 854775807)
#: MCAP magic bytes; a complete file ends with them.
_MAGIC = b"\x89MCAP0\r\n"
MCAP_MAGIC = _MAGIC

_PRIMITIVES = frozenset((
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
    "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring",
))
_LIBRARY = "mrdrive mcaplog"
#: errno values that mean "no room for the file" (full disk, quota, size limit)
_NO_ROOM = frozenset((errno.ENOSPC, errno.EFBIG, errno.EDQUOT))


class LogFullError(OSError):
    """The log could not be written (full disk, quota or file-size limit).

    The file was closed as a valid MCAP file holding every chunk written
    before the failure; ``n_kept`` messages of ``n_messages`` are in it.
    """

    def __init__(self, path, cause: OSError, n_kept: int, n_messages: int):
        super().__init__(cause.errno, f"{path}: {cause.strerror or cause}; closed with "
                         f"{n_kept} of {n_messages} messages")
        self.cause = cause
        self.n_kept = n_kept
        self.n_messages = n_messages


class _Sink:
    """An unbuffered file for the mcap Writer: every ``write`` goes to the
    OS at once (the Writer hands over whole records), and ``tell`` is the
    offset of the bytes the OS took.  Unbuffered so that after a failed
    write nothing is left in a Python buffer that a later flush or close
    would try to write again."""

    def __init__(self, path: Path):
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.offset = 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self.fd, view)
            self.offset += n
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self.offset

    def flush(self) -> None:
        pass

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def _summaryless_end() -> bytes:
    """Data End (crc 0) + Footer (no summary) + magic: 50 bytes."""
    data_end = struct.pack("<BQI", 0x0F, 4, 0)
    footer = struct.pack("<BQQQI", 0x02, 20, 0, 0, 0)
    return data_end + footer + _MAGIC


# ---------------------------------------------------------------------------
# Message definitions and type hashes from the ament index
# ---------------------------------------------------------------------------

def _split_type(type_name: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (pkg, Type)."""
    parts = type_name.strip().split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f"not a ROS 2 message type name: {type_name!r}")


def _source_tree_share() -> list[Path]:
    """Fallback: ``<repo>/src`` (``src/<pkg>/msg/<Type>.msg``, definitions
    only; type hashes need the built workspace)."""
    here = Path(__file__).resolve()
    try:
        src = here.parents[3]
    except IndexError:  # pragma: no cover
        return []
    return [src] if (src / "mrdrive_msgs" / "msg").is_dir() else []


def interface_search_dirs(extra_prefixes: Iterable[str] = ()) -> list[Path]:
    """``share`` directories searched for ``<pkg>/msg/<Type>.msg|.json``.

    Order: ``extra_prefixes``, ``AMENT_PREFIX_PATH`` (each ``<prefix>/share``),
    the running interpreter's prefix (the project venv is an ament prefix),
    then the repository source tree (definitions of our own messages only).
    """
    prefixes = list(extra_prefixes)
    prefixes += [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(
        os.pathsep) if p]
    prefixes.append(sys.prefix)
    dirs: list[Path] = []
    for p in prefixes:
        d = Path(p) / "share"
        if d.is_dir() and d not in dirs:
            dirs.append(d)
    dirs += [d for d in _source_tree_share() if d not in dirs]
    return dirs


def _find_interface_file(pkg: str, name: str, suffix: str,
                         extra_prefixes: Iterable[str] = ()) -> Path:
    for d in interface_search_dirs(extra_prefixes):
        f = d / pkg / "msg" / f"{name}{suffix}"
        if f.is_file():
            return f
    raise FileNotFoundError(
        f"{pkg}/msg/{name}{suffix} not found under AMENT_PREFIX_PATH "
        f"(source the workspace, or build mrdrive_msgs)")


def _nested_types(pkg: str, text: str) -> list[str]:
    """Non-primitive field types of a .msg text, as ``pkg/Type``, in order."""
    out: list[str] = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        ftype = line.split()[0]       # constants ("int32 X=1") are primitive
        ftype = re.sub(r"\[.*?\]$", "", ftype)        # arrays, bounded arrays
        ftype = re.sub(r"<=\d+$", "", ftype)           # bounded strings
        if ftype in _PRIMITIVES:
            continue
        if "/" in ftype:
            p, t = _split_type(ftype)
        elif ftype == "Header":
            p, t = "std_msgs", "Header"
        else:
            p, t = pkg, ftype
        full = f"{p}/{t}"
        if full not in out:
            out.append(full)
    return out


def message_definition(type_name: str, extra_prefixes: Iterable[str] = ()
                       ) -> str:
    """Complete concatenated ros2msg definition of a message type.

    The type's own ``.msg`` text, followed for every nested type (recursively,
    depth first, each once, ``builtin_interfaces`` included) by::

        ================================================================================
        MSG: pkg/Type
        <its .msg text>

    as rosbag2 stores it in MCAP Schema records.

    Parameters
    ----------
    type_name : "pkg/msg/Type" (or "pkg/Type").
    extra_prefixes : ament prefixes searched before ``AMENT_PREFIX_PATH``.

    Returns
    -------
    str
    """
    pkg, name = _split_type(type_name)
    root = _find_interface_file(pkg, name, ".msg", extra_prefixes).read_text()
    blocks = [root.rstrip("\n")]
    seen = {f"{pkg}/{name}"}

    def visit(p: str, text: str) -> None:
        for dep in _nested_types(p, text):
            if dep in seen:
                continue
            seen.add(dep)
            dp, dn = dep.split("/")
            dtext = _find_interface_file(dp, dn, ".msg", extra_prefixes).read_text()
            blocks.append(f"{DEFINITION_SEPARATOR}\nMSG: {dep}\n{dtext.rstrip(chr(10))}")
            visit(dp, dtext)

    visit(pkg, root)
    return "\n".join(blocks) + "\n"


def type_hash(type_name: str, extra_prefixes: Iterable[str] = ()) -> str:
    """``RIHS01_<hex>`` type hash of a message type.

    Read from ``share/<pkg>/msg/<Type>.json`` (rosidl type description file;
    its ``type_hashes`` list holds {type_name, hash_string} for the type and
    every referenced type).
    """
    import json

    pkg, name = _split_type(type_name)
    f = _find_interface_file(pkg, name, ".json", extra_prefixes)
    data = json.loads(f.read_text())
    full = f"{pkg}/msg/{name}"
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == full:
            return str(entry["hash_string"])
    raise KeyError(f"{full}: no entry in type_hashes of {f}")


# ---------------------------------------------------------------------------
# QoS profile YAML (rosbag2 offered_qos_profiles)
# ---------------------------------------------------------------------------

_RELIABILITY = ("reliable", "best_effort", "system_default", "best_available")
_DURABILITY = ("volatile", "transient_local", "system_default", "best_available")
_HISTORY = ("keep_last", "keep_all", "system_default")
_LIVELINESS = ("automatic", "manual_by_topic", "system_default", "best_available")


def qos_profile_yaml(reliability: str = "reliable", durability: str = "volatile",
                     history: str = "keep_last", depth: int = 10, *,
                     deadline: tuple[int, int] = DURATION_INFINITE,
                     lifespan: tuple[int, int] = DURATION_INFINITE,
                     liveliness: str = "automatic",
                     liveliness_lease_duration: tuple[int, int] = DURATION_INFINITE,
                     avoid_ros_namespace_conventions: bool = False) -> str:
    """rosbag2 ``offered_qos_profiles`` YAML for one publisher.

    The format of rosbag2 (metadata version >= 9, Jazzy/Kilted): a YAML
    sequence of profiles, each a mapping with ``history``, ``depth``,
    ``reliability``, ``durability``, ``deadline``, ``lifespan``,
    ``liveliness``, ``liveliness_lease_duration`` (durations as
    {sec, nsec}) and ``avoid_ros_namespace_conventions``; policies as the
    rmw strings (``reliable``, ``keep_last``, ...).

    Parameters
    ----------
    reliability, durability, history, liveliness : rmw policy strings.
    depth : history depth [messages].
    deadline, lifespan, liveliness_lease_duration : (sec, nsec); default
        RMW_DURATION_INFINITE.
    avoid_ros_namespace_conventions : bool

    Returns
    -------
    str
    """
    for value, allowed, what in ((reliability, _RELIABILITY, "reliability"),
                                 (durability, _DURABILITY, "durability"),
                                 (history, _HISTORY, "history"),
                                 (liveliness, _LIVELINESS, "liveliness")):
        if value not in allowed:
            raise ValueError(f"{what} must be one of {allowed}, got {value!r}")

    def dur(name: str, d: tuple[int, int]) -> str:
        return f"  {name}:\n    sec: {int(d[0])}\n    nsec: {int(d[1])}\n"

    return (f"- history: {history}\n  depth: {int(depth)}\n"
            f"  reliability: {reliability}\n  durability: {durability}\n"
            + dur("deadline", deadline) + dur("lifespan", lifespan)
            + f"  liveliness: {liveliness}\n"
            + dur("liveliness_lease_duration", liveliness_lease_duration)
            + "  avoid_ros_namespace_conventions: "
            + ("true" if avoid_ros_namespace_conventions else "false") + "\n")


# ---------------------------------------------------------------------------
# Writer
# ---------------------------------------------------------------------------

def text_of_schema(writer, schema_id: int) -> bytes:
    """The registered data of a schema of an mcap Writer (private table of
    the pinned mcap 1.6.0; empty bytes if unavailable)."""
    table = getattr(writer, "_Writer__schemas", {})
    sc = table.get(schema_id)
    return sc.data if sc is not None else b""


class McapLog:
    """Crash-safe rosbag2-compatible MCAP writer for serialised CDR messages.

    Parameters
    ----------
    path : output file (``.mcap``), created or truncated.
    metadata : dict[str, str]
        The run's configuration (rig file content, parameters, software
        version), written as the one Metadata record `RUN_METADATA_NAME`
        at the start of the file.
    chunk_flush_s : float
        Maximum log time and wall time [s] a chunk stays open before it is
        written and flushed to the OS (what a SIGKILL can lose).
    compression : "zstd" (default), "lz4" or "" (none), per chunk.
    fsync : also ``os.fsync`` at each flush (survives power loss; slower).
    background_flush : run a daemon thread that flushes a chunk open longer
        than ``chunk_flush_s`` of wall time even if no message arrives.
    chunk_size : a chunk is also closed once it holds more than this many
        uncompressed bytes [B].

    Notes
    -----
    Log times must not decrease.  A log time earlier than the previous one
    is *clamped* to the previous one (the message is kept, its
    ``publish_time`` untouched); `n_clamped` counts such messages.
    The object is a context manager; `close` is idempotent.
    """

    def __init__(self, path, metadata: Mapping[str, str] | None = None,
                 chunk_flush_s: float = 0.25, *, compression: str = "zstd",
                 fsync: bool = False, background_flush: bool = True,
                 chunk_size: int = 256 * 1024) -> None:
        if chunk_flush_s <= 0:
            raise ValueError("chunk_flush_s must be positive")
        self.path = Path(path)
        self.chunk_flush_s = float(chunk_flush_s)
        self._flush_ns = int(round(chunk_flush_s * 1e9))
        self._fsync = bool(fsync)
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "": CompressionType.NONE, "none": CompressionType.NONE}[compression]
        self._file = _Sink(self.path)
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=comp)
        self._good_offset = 0        # end of the last whole chunk on disk [B]
        self._good_messages = 0      # messages up to there
        self.error: LogFullError | None = None
        try:
            from mcap import __version__ as mcap_version
        except ImportError:  # pragma: no cover
            mcap_version = "?"
        self._writer.start(profile="ros2",
                           library=f"{_LIBRARY}; python mcap {mcap_version}")
        md = {str(k): str(v) for k, v in (metadata or {}).items()}
        self._writer.add_metadata(RUN_METADATA_NAME, md)
        self._lock = threading.RLock()
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, int] = {}
        self._last_log_ns: int | None = None
        self._pending = 0
        self._pending_first_log_ns = 0
        self._pending_first_wall = 0.0
        self.n_clamped = 0
        self.n_messages = 0
        self.n_flushes = 0
        self._closed = False
        self._flush_now()
        self._stop = threading.Event()
        self._thread = None
        if background_flush:
            self._thread = threading.Thread(target=self._flusher, daemon=True,
                                            name="mcaplog-flush")
            self._thread.start()

    # -- registration ------------------------------------------------------
    def add_topic(self, topic: str, type_name: str, qos_yaml: str | None = None,
                  *, definition: str | None = None,
                  type_hash_str: str | None = None) -> int:
        """Register a topic; returns its channel id.

        Parameters
        ----------
        topic : "/name".
        type_name : "pkg/msg/Type".
        qos_yaml : ``offered_qos_profiles`` YAML (default
            ``qos_profile_yaml()``: reliable, volatile, keep_last 10).
        definition, type_hash_str : override the look-up in the ament index
            (`message_definition`, `type_hash`).  A missing type hash is
            warned about and the key left out.
        """
        pkg, name = _split_type(type_name)
        full = f"{pkg}/msg/{name}"
        with self._lock:
            self._check_open()
            if topic in self._topics:
                raise ValueError(f"topic {topic} already added")
            if full not in self._schemas:
                text = definition if definition is not None else message_definition(full)
                self._schemas[full] = self._writer.register_schema(
                    full, "ros2msg", text.encode())
            meta = {"offered_qos_profiles": qos_yaml if qos_yaml is not None
                    else qos_profile_yaml()}
            if type_hash_str is None:
                try:
                    type_hash_str = type_hash(full)
                except (FileNotFoundError, KeyError) as exc:
                    warnings.warn(f"{full}: no type hash ({exc})", stacklevel=2)
            if type_hash_str:
                meta["topic_type_hash"] = type_hash_str
            cid = self._writer.register_channel(topic, "cdr", self._schemas[full], meta)
            self._topics[topic] = cid
            self._write_through(Schema(id=self._schemas[full], name=full, encoding="ros2msg",
                                       data=text_of_schema(self._writer, self._schemas[full])),
                                Channel(id=cid, topic=topic, message_encoding="cdr",
                                        schema_id=self._schemas[full], metadata=meta))
            return cid

    def _write_through(self, *records) -> None:
        """Write schema/channel records to the data section at once.

        The mcap Writer keeps them in the open chunk, which is not written
        until it holds a message: a recorder killed before its first message
        would leave a file without its topics.  MCAP allows a schema or
        channel record to be repeated (identical content), so the copies
        written here and the ones in the next chunk do not conflict.  Uses
        the pinned mcap 1.6.0 Writer's record builder; silently skipped if a
        version lacks it.
        """
        rb = getattr(self._writer, "_Writer__record_builder", None)
        if rb is None:  # pragma: no cover - another mcap version
            return
        for rec in records:
            rec.write(rb)
        try:
            self._writer.flush()
        except OSError as exc:
            self._fail(exc)
        self._good_offset = self._file.tell()

    # -- writing -----------------------------------------------------------
    def write(self, channel_id: int, cdr_bytes: bytes, log_time_ns: int,
              publish_time_ns: int | None = None, sequence: int = 0) -> int:
        """Append one serialised message; returns the log time used [ns].

        A log time before the previous one is clamped to it (see class
        notes).  ``publish_time_ns`` defaults to the log time.
        """
        log_time_ns = int(log_time_ns)
        with self._lock:
            self._check_open()
            if self._last_log_ns is not None and log_time_ns < self._last_log_ns:
                log_time_ns = self._last_log_ns
                self.n_clamped += 1
            self._last_log_ns = log_time_ns
            self.n_messages += 1
            try:
                self._writer.add_message(
                    channel_id=channel_id, log_time=log_time_ns, data=bytes(cdr_bytes),
                    publish_time=int(publish_time_ns) if publish_time_ns is not None
                    else log_time_ns, sequence=int(sequence))
            except OSError as exc:     # a chunk closed by size could not be written
                self._fail(exc)
            if self._file.tell() != self._good_offset:   # a chunk was closed by size
                self._good_offset = self._file.tell()
                self._good_messages = self.n_messages
            now = time.monotonic()
            if self._pending == 0:
                self._pending_first_log_ns = log_time_ns
                self._pending_first_wall = now
            self._pending += 1
            if (log_time_ns - self._pending_first_log_ns >= self._flush_ns
                    or now - self._pending_first_wall >= self.chunk_flush_s):
                self._flush_now()
        return log_time_ns

    def flush(self) -> None:
        """Close the open chunk and flush it to the OS now."""
        with self._lock:
            self._check_open()
            self._flush_now()

    def _flush_now(self) -> None:
        try:
            self._writer.flush()          # closes the chunk, writes its indexes
            if self._fsync:
                os.fsync(self._file.fd)
        except OSError as exc:
            self._fail(exc)
        if self._pending:
            self.n_flushes += 1
        self._pending = 0
        self._good_offset = self._file.tell()
        self._good_messages = self.n_messages

    def _fail(self, exc: OSError):
        """A write failed: keep what was written whole, end the file validly
        and raise `LogFullError` (or the error itself if it is not a lack of
        room)."""
        if exc.errno not in _NO_ROOM:
            raise exc
        self._closed = True
        try:
            os.ftruncate(self._file.fd, self._good_offset)
            os.lseek(self._file.fd, self._good_offset, os.SEEK_SET)
            os.write(self._file.fd, _summaryless_end())
        except OSError:
            pass   # the file then ends at the last whole chunk: still readable
        self._file.close()
        self.error = LogFullError(self.path, exc, self._good_messages, self.n_messages)
        raise self.error from exc

    @property
    def bytes_written(self) -> int:
        """Bytes the operating system has taken so far [B]."""
        return self._file.tell()

    def _raise_failed(self) -> None:
        if self.error is not None:
            raise self.error

    def _flusher(self) -> None:
        period = self.chunk_flush_s / 4.0
        while not self._stop.wait(period):
            with self._lock:
                if self._closed:
                    return
                if self._pending and (time.monotonic() - self._pending_first_wall
                                      >= self.chunk_flush_s):
                    try:
                        self._flush_now()
                    except OSError:    # kept in self.error: the next write raises it
                        return

    def _check_open(self) -> None:
        self._raise_failed()
        if self._closed:
            raise ValueError(f"{self.path}: log is closed")

    # -- closing -----------------------------------------------------------
    def close(self) -> None:
        """Write the last chunk, the summary and the footer; close the file."""
        if self._thread is not None:
            self._stop.set()
        with self._lock:
            if self._closed:
                return
            try:
                self._writer.finish()
                if self._fsync:
                    os.fsync(self._file.fd)
            except OSError as exc:
                self._fail(exc)
            self._file.close()
            self._closed = True
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)

    def __enter__(self) -> "McapLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---------------------------------------------------------------------------
# Reader
# ---------------------------------------------------------------------------

def is_complete(path) -> bool:
    """True if the file ends with the MCAP magic (closed cleanly)."""
    with open(path, "rb") as f:
        f.seek(0, os.SEEK_END)
        if f.tell() < 2 * len(_MAGIC):
            return False
        f.seek(-len(_MAGIC), os.SEEK_END)
        return f.read() == _MAGIC


def _records(path) -> Iterator[object]:
    """All records in file order; on a truncated file stop silently at the
    first incomplete record (a complete file's errors propagate)."""
    complete = is_complete(path)
    with open(path, "rb") as f:
        reader = StreamReader(f, skip_magic=False)
        it = reader.records
        while True:
            try:
                rec = next(it)
            except StopIteration:
                return
            except Exception:
                if complete:
                    raise
                return
            yield rec
            if isinstance(rec, Footer):
                return


def read_messages(path, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, str, int, bytes]]:
    """Iterate the messages of an MCAP file in file (= log time) order.

    Works on complete files and on truncated ones (a SIGKILLed recorder):
    everything up to the last complete chunk is returned.

    Parameters
    ----------
    path : file.
    topics : only these topics (default all).

    Yields
    ------
    (topic, type_name, log_time_ns, cdr_bytes)
    """
    wanted = set(topics) if topics is not None else None
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    for rec in _records(path):
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message):
            ch = channels.get(rec.channel_id)
            if ch is None or (wanted is not None and ch.topic not in wanted):
                continue
            sc = schemas.get(ch.schema_id)
            yield ch.topic, (sc.name if sc else ""), rec.log_time, rec.data


def read_schemas(path) -> dict[str, tuple[str, str]]:
    """topic -> (type_name, concatenated definition) of a (truncated) file."""
    schemas: dict[int, Schema] = {}
    out: dict[str, tuple[str, str]] = {}
    for rec in _records(path):
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel) and rec.topic not in out:
            sc = schemas.get(rec.schema_id)
            out[rec.topic] = (sc.name, sc.data.decode()) if sc else ("", "")
    return out


def read_metadata(path, name: str | None = RUN_METADATA_NAME) -> dict:
    """The run's configuration record (``name``) as dict[str, str].

    With ``name=None``: all Metadata records as {name: dict}.  Works on
    truncated files (the record is written right after the header).
    """
    found: dict[str, dict[str, str]] = {}
    for rec in _records(path):
        if isinstance(rec, Metadata) and rec.name not in found:
            found[rec.name] = dict(rec.metadata)
            if name is not None and rec.name == name:
                return found[name]
    if name is None:
        return found
    raise KeyError(f"{path}: no metadata record {name!r}")


def recover(src, dst) -> int:
    """Rewrite a truncated (SIGKILLed) file as a complete one.

    Copies the header profile, every Schema, Channel (with its metadata),
    Metadata record and every message up to the last complete chunk into a
    new file with indexes, summary and footer, which any MCAP reader (also
    ``rosbags``, which refuses truncated files) opens.  Returns the number
    of messages copied.
    """
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    n = 0
    with open(dst, "wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD)
        started = False
        for rec in _records(src):
            if not started:
                profile = getattr(rec, "profile", "ros2")
                w.start(profile=profile, library=f"{_LIBRARY} (recovered)")
                started = True
                if hasattr(rec, "profile"):
                    continue
            if isinstance(rec, Schema) and rec.id not in schemas:
                schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel) and rec.id not in channels:
                channels[rec.id] = w.register_channel(
                    rec.topic, rec.message_encoding, schemas.get(rec.schema_id, 0),
                    dict(rec.metadata))
            elif isinstance(rec, Metadata):
                w.add_metadata(rec.name, dict(rec.metadata))
            elif isinstance(rec, Message) and rec.channel_id in channels:
                w.add_message(channels[rec.channel_id], rec.log_time, rec.data,
                              rec.publish_time, rec.sequence)
                n += 1
        if not started:
            w.start(profile="ros2", library=f"{_LIBRARY} (recovered)")
        w.finish()
    return n


__all__ = [
    "RUN_METADATA_NAME", "DEFINITION_SEPARATOR", "DURATION_INFINITE",
    "interface_search_dirs", "message_definition", "type_hash",
    "qos_profile_yaml", "McapLog", "is_complete", "read_messages",
    "read_schemas", "read_metadata", "recover",
]
