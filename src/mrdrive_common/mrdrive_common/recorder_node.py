"""`ros2 run mrdrive_common recorder`: record the graph's topics to MCAP.

Subscribes to each topic in its serialized (CDR) form and hands the bytes to
the ROS-free :class:`mrdrive_core.io.mcaplog.McapLog` (ros2 profile,
ros2msg schemas, QoS and type-hash channel metadata, chunks flushed at least
every ``chunk_flush_s``).  SIGINT closes the file cleanly; after a SIGKILL
the file is readable up to the last flushed chunk.

A managed (lifecycle) node: configure = validate the parameters, open the
file (a new configure after a cleanup writes it anew) and subscribe;
activate = record; deactivate = pause (messages arriving are dropped,
counted); cleanup = close the file.  With ``autostart`` (default) it is
configured and activated at once.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import yaml
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from mrdrive_common import __version__, contract
from mrdrive_common.managed import AUTOSTART, ManagedNode
from mrdrive_common.config_errors import ConfigError, reports_config_errors
from mrdrive_common.node_main import run_node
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
    AUTOSTART,
]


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
        if self.cfg["autostart"]:
            self.autostart()

    # -- lifecycle ---------------------------------------------------------
    def on_configure(self, state):
        return self.run_transition("configure", self._configure)

    def on_activate(self, state):
        self._recording = True
        self.get_logger().info(f"recorder: recording -> {self.log.path}")
        return super().on_activate(state)

    def on_deactivate(self, state):
        self._recording = False
        self.get_logger().info(f"recorder: paused ({self.counts})")
        return super().on_deactivate(state)

    def release(self) -> None:  # cleanup, shutdown, error
        self.close()

    def _configure(self) -> None:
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
        out = Path(p["output"])
        out.parent.mkdir(parents=True, exist_ok=True)
        self.log = McapLog(out, metadata=meta, chunk_flush_s=p["chunk_flush_s"])
        try:
            self._subscribe(types)
        except BaseException:  # also a stop (SIGINT) while starting: a complete file
            self.close()
            raise
        self.get_logger().info(f"recorder: {len(p['topics'])} topics -> {out} "
                               f"(chunks flushed every {p['chunk_flush_s']} s)")

    def _subscribe(self, types: dict) -> None:
        from mrdrive_common.diagnostics import MessageCost

        self.cost = MessageCost()  # per-message cost, in the statistics at close
        self.counts = {}
        self._channels = {}
        for topic, type_name in types.items():
            # the contract's reliability and durability, a deep queue: never drop
            # while a chunk is being compressed and written
            qos = contract.qos_for(topic)
            qos = QoSProfile(depth=max(int(qos.depth), 10000), reliability=qos.reliability,
                             durability=qos.durability, history=HistoryPolicy.KEEP_LAST)
            sub = self.create_subscription(contract.message_class(type_name), topic,
                                           self.cost.wrap(
                                               lambda data, t=topic: self._on_message(t, data)),
                                           qos, raw=True)
            self._subs.append(sub)
            cid = self.log.add_topic(sub.topic_name, type_name,
                                     _qos_yaml(contract.qos_for(topic)))
            self.counts[topic] = 0
            self._channels[topic] = cid

    def _on_message(self, topic: str, data: bytes) -> None:
        if not self._recording:
            self.dropped_inactive += 1
            return
        now = time.time_ns()
        self.log.write(self._channels[topic], data, now, now)
        self.counts[topic] += 1

    def close(self) -> None:
        """Close the file (idempotent): the end of a run, or cleanup."""
        self._recording = False
        for sub in self._subs:
            self.destroy_subscription(sub)
        self._subs = []
        if self.log is not None:
            self.log.close()
            self.get_logger().info(f"recorder: closed {self.log.path} ({self.counts})")
            self.log = None
            from mrdrive_common.diagnostics import log_statistics

            log_statistics(self, "recorder (" + getattr(self, "stop_reason", "stopped") + ")",
                           self.cost.totals())


def main(args=None):
    sys.exit(run_node(RecorderNode, args))
