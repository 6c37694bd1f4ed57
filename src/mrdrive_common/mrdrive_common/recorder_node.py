"""`ros2 run mrdrive_common recorder`: record the graph's topics to MCAP.

Subscribes to each topic in its serialized (CDR) form and hands the bytes to
the ROS-free :class:`mrdrive_core.io.mcaplog.McapLog` (ros2 profile,
ros2msg schemas, QoS and type-hash channel metadata, chunks flushed at least
every ``chunk_flush_s``).  SIGINT closes the file cleanly; after a SIGKILL
the file is readable up to the last flushed chunk.  A state received
again byte for byte (a lockstep resend: the plant publishes the same
message once more) is written once; the repeat is counted
(``repeats_dropped``), so that a recording holds one message per state.

A managed (lifecycle) node: configure = validate the parameters, open the
file and subscribe; activate = record; deactivate = pause (messages
arriving are dropped, counted); cleanup = close the file.  With
``autostart`` (default) it is configured and activated at once.

Nothing recorded is ever overwritten: an ``output`` that exists when the
node starts is refused (exit 2, as ``ros2 bag record`` refuses an existing
bag); a configure after a cleanup writes the next free name
``<stem>.1.mcap``, ``<stem>.2.mcap``, … and logs it.  A full disk or a
file-size limit closes a valid file with every chunk written so far, logs
one line and ends the node with exit code 2.  ``/diagnostics`` reports what
was written, what was dropped and the disk space left (levels:
docs/recording.md).
"""
from __future__ import annotations

import json
import shutil
import struct
import time
from pathlib import Path

import yaml
from rclpy.clock import Clock as RclClock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from mrdrive_common import __version__, contract
from mrdrive_common.managed import AUTOSTART, ManagedNode
from mrdrive_common.config_errors import ConfigError, reports_config_errors
from mrdrive_common.node_main import exit_process, run_node
from mrdrive_common.params import Param, declare_all, load_rig_param

PARAMS = [
    Param("output", "", "MCAP file to write (required; its folder is created)", read_only=True),
    Param("topics", list(contract.RECORDED_TOPICS), "topics to record (relative names are "
          "resolved in the node's namespace); types from the topic contract", read_only=True),
    Param("rig", "", "rig file name or path whose content goes into the run metadata "
          "(empty: none)", read_only=True),
    Param("run_config", "{}", "JSON object of further run configuration for the metadata "
          "record (mode, rates, parameters)", read_only=True),
    Param("chunk_flush_s", 0.25, "longest time a chunk stays unwritten: what a crash can lose "
          "[s]", lo=0.01, hi=10.0, read_only=True),
    Param("resubscribe_after_s", 0.0, "the data watch, for a recorder (re)started into a "
          "running graph: while recording, when drive_state has publishers but none of its "
          "messages arrived for this long (wall time), the recorder destroys and re-creates all "
          "its subscriptions (counted: resubscriptions); still nothing after another such "
          "period: /diagnostics ERROR and one logged line; it keeps re-subscribing every period "
          "until data arrives; 0 = off, the default (a recorder started with its graph sees "
          "drive_state's publisher before t = 0, when nothing is published yet, and would "
          "re-subscribe for nothing) [s]", lo=0.0, hi=3600.0,
          read_only=True),
    AUTOSTART,
]

#: free space on the output's file system below which /diagnostics warns [B]
LOW_DISK_BYTES = 100_000_000


def _qos_yaml(qos) -> str:
    from mrdrive_core.io.mcaplog import qos_profile_yaml

    rel = "reliable" if qos.reliability == ReliabilityPolicy.RELIABLE else "best_effort"
    dur = "transient_local" if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL else "volatile"
    hist = "keep_all" if qos.history == HistoryPolicy.KEEP_ALL else "keep_last"
    return qos_profile_yaml(rel, dur, hist, int(qos.depth))


class RecorderNode(ManagedNode):
    """One node, one job: serialized messages in, MCAP out (managed, see
    the module doc)."""

    @reports_config_errors
    def __init__(self, **node_kwargs):
        super().__init__("recorder", **node_kwargs)
        self.cfg = declare_all(self, PARAMS)
        self.log = None
        self._subs = []
        self._recording = False
        self.counts = {}
        self.dropped_inactive = 0
        self.missed_states = 0          # drive_state stamps missing from the grid
        self.repeats_dropped = 0        # states received again (lockstep resends), not written
        self._last_state: dict[str, bytes] = {}   # per state topic: the last state written
        self._gaps = _StampGaps()
        self._written: list[Path] = []  # the files this node wrote (never overwritten)
        self.failure: str | None = None
        self._period_counts = 0
        self._types: dict = {}
        self.watch = DataWatch(after_s=self.cfg["resubscribe_after_s"])
        self._watch_timer = None
        self.health = _health_reporter(self)
        if self.cfg["autostart"]:
            self.autostart()

    # -- lifecycle ---------------------------------------------------------
    def do_activate(self) -> None:
        self._recording = True
        self.get_logger().info(f"recorder: recording -> {self.log.path}")

    def do_deactivate(self) -> None:
        self._recording = False
        self.get_logger().info(f"recorder: paused ({self.counts})")

    def release(self) -> None:  # cleanup, shutdown, error
        self.close()

    def do_configure(self) -> None:
        p = self.cfg
        from mrdrive_core.io.mcaplog import McapLog

        if not p["output"]:
            raise ConfigError("parameter 'output': an MCAP file path is required")
        try:
            extra = json.loads(p["run_config"])
            if not isinstance(extra, dict):
                raise ValueError("not a JSON object")
        except ValueError as exc:
            raise ConfigError(f"parameter 'run_config': {exc}") from None
        meta = {"software": f"mrdrive {__version__}", "recorder_started_unix_s": f"{time.time():.3f}",
                "topics": json.dumps(list(p["topics"]))}
        meta.update({str(k): v if isinstance(v, str) else json.dumps(v) for k, v in extra.items()})
        if p["rig"]:
            rig = load_rig_param(p["rig"])  # validated: a bad rig fails at start-up
            meta["rig_name"] = meta.get("rig_name", rig.name)
            meta["rig_file"] = rig.source
            meta["rig_yaml"] = rig.text  # the file, then the bases it extends
            meta["rig_merged_yaml"] = yaml.safe_dump(rig.data, sort_keys=False)
        types = {}
        for topic in p["topics"]:
            short = topic.lstrip("/")
            type_name = contract.KNOWN_TOPICS.get(short) or contract.KNOWN_TOPICS.get(topic)
            if type_name is None:
                raise ConfigError(f"parameter 'topics': no contract type known for {topic!r}")
            types[topic] = type_name
        out = self._output_path(Path(p["output"]))
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            self.log = McapLog(out, metadata=meta, chunk_flush_s=p["chunk_flush_s"])
        except OSError as exc:
            raise ConfigError(f"parameter 'output': cannot write {str(out)!r}: "
                              f"{exc.strerror or exc}") from None
        self._written.append(out)
        try:
            self._subscribe(types)
        except BaseException:  # also a stop (SIGINT) while starting: a complete file
            self.close()
            raise
        self.get_logger().info(f"recorder: {len(p['topics'])} topics -> {out} "
                               f"(chunks flushed every {p['chunk_flush_s']} s)")

    def _output_path(self, out: Path) -> Path:
        """``out``, or the next free rotated name if this node wrote ``out``
        before (configure after cleanup); an ``out`` that existed before is
        refused: a recording is never overwritten."""
        if not out.exists():
            return out
        if out.resolve() not in [w.resolve() for w in self._written]:
            raise ConfigError(f"parameter 'output': {str(out)!r} exists; refusing to "
                              "overwrite a recording (give a new file name)")
        for n in range(1, 10000):
            cand = out.with_name(f"{out.stem}.{n}{out.suffix}")
            if not cand.exists():
                self.get_logger().info(f"recorder: {out} was written before the cleanup; "
                                       f"this configure writes {cand}")
                return cand
        raise ConfigError(f"parameter 'output': no free name next to {str(out)!r}")

    def _subscribe(self, types: dict) -> None:
        from mrdrive_common.diagnostics import MessageCost

        self.cost = MessageCost()  # per-message cost, in the statistics at close
        self.counts = {}
        self._last_state = {}
        self._channels = {}
        self._types = dict(types)
        self._create_subscriptions()
        for (topic, type_name), sub in zip(types.items(), self._subs):
            self._channels[topic] = self.log.add_topic(sub.topic_name, type_name,
                                                       _qos_yaml(contract.qos_for(topic)))
            self.counts[topic] = 0
        self._state_topics = {t for t, ty in types.items() if ty == contract.KNOWN_TOPICS.get(
            contract.DRIVE_STATE)}
        self.watch.start(time.monotonic())
        if self.watch.after_s > 0 and self._state_topics and self._watch_timer is None:
            self._watch_timer = self.create_timer(
                min(1.0, self.watch.after_s / 4), self._check_data,
                clock=RclClock(clock_type=ClockType.STEADY_TIME))

    def _callback(self, topic: str):
        """The subscription callback of ``topic`` (a test replaces it with
        one that delivers nothing)."""
        return self.cost.wrap(lambda data, t=topic: self._on_message(t, data))

    def _create_subscriptions(self) -> None:
        for topic, type_name in self._types.items():
            # the contract's reliability and durability, a deep queue: never drop
            # while a chunk is being compressed and written
            qos = contract.qos_for(topic)
            qos = QoSProfile(depth=max(int(qos.depth), 10000), reliability=qos.reliability,
                             durability=qos.durability, history=HistoryPolicy.KEEP_LAST)
            self._subs.append(self.create_subscription(contract.message_class(type_name), topic,
                                                       self._callback(topic), qos, raw=True))

    def _destroy_subscriptions(self) -> None:
        for sub in self._subs:
            self.destroy_subscription(sub)
        self._subs = []

    def _check_data(self) -> None:
        """The data watch (steady-clock timer): re-subscribe when drive_state
        has publishers but no message came for ``resubscribe_after_s``."""
        if not self._recording or self.log is None:
            return
        publishers = sum(self.count_publishers(t) for t in self._state_topics)
        act = self.watch.check(time.monotonic(), publishers=publishers)
        if act is None:
            return
        self._destroy_subscriptions()   # first: no message is written twice
        self._create_subscriptions()
        if act == "resubscribe" and self.watch.episode == 1:
            self.get_logger().warning(
                f"recorder: no drive_state for {self.watch.after_s:g} s although it has "
                f"{publishers} publisher(s); subscriptions re-created (counted: resubscriptions)")
        elif act == "error":   # once per silent episode
            self.get_logger().error(
                f"recorder: still no drive_state {self.watch.silent_s(time.monotonic()):.1f} s "
                f"after {self.watch.episode} re-subscription(s), although it has {publishers} "
                "publisher(s): this process receives nothing (/diagnostics ERROR; restart it)")

    def _on_message(self, topic: str, data: bytes) -> None:
        if topic in self._state_topics:
            self.watch.received(time.monotonic())
        if not self._recording:
            self.dropped_inactive += 1
            return
        if self.log is None:
            return
        if topic in self._state_topics:
            if self._last_state.get(topic) == data:
                # the same state once more (a lockstep resend publishes the very
                # message again, byte for byte): written once, nothing is lost
                self.repeats_dropped += 1
                return
            self._last_state[topic] = bytes(data)
        now = time.time_ns()
        try:
            self.log.write(self._channels[topic], data, now, now)
        except OSError as exc:  # LogFullError: the file is closed, valid, with what fitted
            self._fail(exc)
            return
        self.counts[topic] += 1
        self._period_counts += 1
        if topic in self._state_topics:
            self.missed_states += self._gaps.add(data)

    def _fail(self, exc: OSError) -> None:
        """The file could not be written: one line, then exit code 2."""
        self._recording = False
        self.failure = f"{exc}"
        self.get_logger().error(f"recorder: cannot write the recording: {exc}; "
                                "stopping (exit 2)")
        if self.health is not None:
            self.health.report()
        self.log = None
        self.exit_code = 2  # run_node ends the process with it

    def health_values(self) -> tuple[int, str, dict]:
        out = Path(self.cfg["output"] or ".")
        try:
            free = shutil.disk_usage(out.parent if out.parent.exists() else ".").free
        except OSError:
            free = None
        got, self._period_counts = self._period_counts, 0
        state = ("active" if self._recording else
                 "inactive (paused)" if self.log is not None else "unconfigured")
        level, message = recorder_health(state=state, failure=self.failure, got=got,
                                         missed=self.missed_states, free_bytes=free,
                                         low_bytes=LOW_DISK_BYTES,
                                         starved=self.watch.failed and self._recording,
                                         starved_s=self.watch.silent_s(time.monotonic()))
        vals = {"file": str(self.log.path) if self.log is not None else
                (str(self._written[-1]) if self._written else ""),
                "messages_written": sum(self.counts.values()),
                "bytes_written": self.log.bytes_written if self.log is not None else 0,
                "dropped_while_inactive": self.dropped_inactive,
                "states_missing": self.missed_states,
                "repeats_dropped": self.repeats_dropped,
                "disk_free_bytes": free if free is not None else "unknown",
                "resubscriptions": self.watch.total,
                "drive_state silent [s]": self.watch.silent_s(time.monotonic())}
        vals.update({f"written {t}": n for t, n in self.counts.items()})
        return level, message, vals

    def close(self) -> None:
        """Close the file (idempotent): the end of a run, or cleanup."""
        self._recording = False
        self._destroy_subscriptions()
        if self._watch_timer is not None:
            self.destroy_timer(self._watch_timer)
            self._watch_timer = None
        if self.log is not None:
            try:
                self.log.close()
            except OSError as exc:     # the last chunk did not fit
                self._fail(exc)
                return
            self.get_logger().info(f"recorder: closed {self.log.path} ({self.counts})")
            self.log = None
            from mrdrive_common.diagnostics import log_statistics

            log_statistics(self, "recorder (" + getattr(self, "stop_reason", "stopped") + ")",
                           self.cost.totals())


class _StampGaps:
    """States missing from the drive_state grid, counted from the raw CDR
    stamps (little-endian CDR: 4-byte encapsulation, then header.stamp as
    int32 s, uint32 ns).  The grid step is the smallest positive stamp
    difference seen; a difference of n steps counts n - 1 missing states."""

    def __init__(self) -> None:
        self.last_ns: int | None = None
        self.step_ns: int | None = None

    def add(self, cdr: bytes) -> int:
        if len(cdr) < 12 or cdr[1] != 1:    # not CDR_LE: not counted
            return 0
        sec, nsec = struct.unpack_from("<iI", cdr, 4)
        ns = sec * 1_000_000_000 + nsec
        last, self.last_ns = self.last_ns, ns
        if last is None or ns <= last:
            return 0
        dt = ns - last
        if self.step_ns is None or dt < self.step_ns:
            self.step_ns = dt
            return 0
        return max(0, int(round(dt / self.step_ns)) - 1)


class DataWatch:
    """When to re-subscribe (ROS-free; times are wall seconds, monotonic).

    ``received`` at every drive_state message; ``check`` at each watch tick
    with the number of drive_state publishers: None (nothing to do), or
    "resubscribe" when there are publishers and nothing came for
    ``after_s`` since the later of the last message and the last
    (re)subscription, or "error" when that is already the second such
    period of one silent episode (the re-subscription did not help; later
    periods of the episode answer "resubscribe" again, not logged).
    Every non-None answer is one re-subscription (``total``); ``failed``
    holds from the "error" until a message arrives; ``after_s`` <= 0: off."""

    def __init__(self, *, after_s: float) -> None:
        self.after_s = float(after_s)
        self.total = 0          # re-subscriptions, all episodes
        self.episode = 0        # re-subscriptions in the current silent episode
        self.failed = False
        self.last_rx: float | None = None
        self._origin = 0.0      # the first subscription
        self._since = 0.0       # the later of the last message and the last (re)subscription

    def start(self, now: float) -> None:
        """Subscribed (configure)."""
        self._origin = self._since = now
        self.last_rx = None
        self.episode = 0
        self.failed = False

    def received(self, now: float) -> None:
        self.last_rx = self._since = now
        self.episode = 0
        self.failed = False

    def silent_s(self, now: float) -> float:
        """Wall time since the last drive_state, or since subscribing [s]."""
        return now - (self._origin if self.last_rx is None else self.last_rx)

    def check(self, now: float, *, publishers: int) -> str | None:
        if self.after_s <= 0 or publishers <= 0 or now - self._since < self.after_s:
            return None
        self._since = now
        self.total += 1
        self.episode += 1
        if self.episode >= 2 and not self.failed:
            self.failed = True
            return "error"
        return "resubscribe"


def _health_reporter(node: RecorderNode):
    from mrdrive_common.diagnostics import HealthReporter

    return HealthReporter(node, node.health_values, task="recording")


def recorder_health(*, state: str, failure: str | None, got: int, missed: int,
                    free_bytes: int | None, low_bytes: int, starved: bool = False,
                    starved_s: float = 0.0) -> tuple[int, str]:
    """The recorder's /diagnostics level and message (docs/recording.md)."""
    from diagnostic_msgs.msg import DiagnosticStatus as S

    if failure:
        return S.ERROR, f"recording lost its file: {failure}"
    if starved:
        return S.ERROR, (f"recording nothing: no drive_state for {starved_s:.1f} s although it "
                         "has publishers, re-subscribing did not help")
    if state != "active":
        return S.WARN, f"{state}: not recording"
    if free_bytes is not None and free_bytes < low_bytes:
        return S.WARN, f"recording; disk nearly full ({free_bytes / 1e6:.1f} MB left)"
    if got == 0:
        return S.WARN, "recording; no message in the last period"
    if missed:
        return S.WARN, f"recording; {missed} states missing from the grid so far"
    return S.OK, "recording"


def main(args=None):
    exit_process(run_node(RecorderNode, args))
