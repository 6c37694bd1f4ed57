"""`ros2 run mrdrive_common replayer`: publish a recorded MCAP with its timing.

Reads the file with the ROS-free :mod:`mrdrive_core.io.mcaplog` reader
(complete or truncated files), publishes the serialized messages unchanged
on their recorded topics, spaced by their recorded log times divided by
``rate`` — ``/clock`` included, so nodes with ``use_sim_time`` follow the
log's time.  Exits 0 when the file is done; a file that is not MCAP (or
cannot be read) is refused with one line and exit code 2.  The start-up
parameters (``min_subscribers``, ``settle_s``, ``start_timeout_s``) can be
set until the replay starts and are refused, with the reason, after it.
"""
from __future__ import annotations

import time

from rclpy.node import Node

from mrdrive_common import contract
from mrdrive_common.config_errors import ConfigError, reports_config_errors
from mrdrive_common.graph_checks import subscribing_nodes
from mrdrive_common.node_main import exit_process, run_node
from mrdrive_common.params import Param, declare_all, refuse_after_start

PARAMS = [
    Param("input", "", "MCAP file to replay (required)", read_only=True),
    Param("rate", 1.0, "replay speed factor (2 = twice as fast) [1]", lo=1e-3, hi=1e3,
          read_only=True),
    Param("topics", [""], "topics to publish (recorded names, e.g. /drive_state); "
          "[''] = all recorded topics", read_only=True),
    Param("min_subscribers", 0, "wait until this many nodes subscribe to the first replayed "
          "topic before starting (nodes, not subscriptions: a node with two counts once) [1]",
          lo=0, hi=100),
    Param("settle_s", 1.0, "after the subscribers are there, wait this long for the rest of "
          "the graph to finish discovery [s]", lo=0.0, hi=60.0),
    Param("start_timeout_s", 30.0, "longest wait for those subscribers [s]", lo=0.0, hi=3600.0),
]


class ReplayerNode(Node):
    """One node, one job: MCAP in, the recorded topics out."""

    @reports_config_errors
    def __init__(self, **node_kwargs):
        super().__init__("replayer", **node_kwargs)
        p = declare_all(self, PARAMS)
        from mrdrive_core.io import mcaplog

        if not p["input"]:
            raise ConfigError("parameter 'input': an MCAP file path is required")
        try:
            with open(p["input"], "rb") as f:
                if f.read(len(mcaplog.MCAP_MAGIC)) != mcaplog.MCAP_MAGIC:
                    raise ValueError("not an MCAP file (no MCAP magic at its start)")
            schemas = mcaplog.read_schemas(p["input"])
        except (OSError, ValueError) as exc:
            raise ConfigError(f"parameter 'input': cannot read {p['input']!r}: {exc}") from None
        wanted = [t for t in p["topics"] if t]
        topics = [t for t in schemas if not wanted or t in wanted]
        missing = [t for t in wanted if t not in schemas]
        if missing:
            raise ConfigError(f"parameter 'topics': not in the recording: {missing}")
        self.pubs = {t: self.create_publisher(contract.message_class(schemas[t][0]), t,
                                              contract.qos_for(t)) for t in topics}
        self.messages = [m for m in mcaplog.read_messages(p["input"], topics)]
        self.rate = float(p["rate"])
        self.i = 0
        self.cfg = p
        self._t0_wall = None
        self._wait0 = time.monotonic()
        self.get_logger().info(f"replayer: {len(self.messages)} messages on {topics} from "
                               f"{p['input']} at rate {self.rate:g}")
        refuse_after_start(self, ("min_subscribers", "settle_s", "start_timeout_s"),
                           lambda: self._t0_wall is not None, "the replay has started")
        self.create_timer(0.0005, self._tick)

    def subscribers_ready(self) -> bool:
        """Whether ``min_subscribers`` nodes subscribe to the first replayed topic."""
        first = next(iter(self.pubs), None)
        return first is None or subscribing_nodes(
            self.get_subscriptions_info_by_topic(first)) >= self.cfg["min_subscribers"]

    def _tick(self) -> None:
        if self._t0_wall is None:
            ready = self.subscribers_ready()
            now = time.monotonic()
            if not ready and now - self._wait0 < self.cfg["start_timeout_s"]:
                return
            if ready and self.cfg["settle_s"] > 0:
                self._ready_at = getattr(self, "_ready_at", None) or now
                if now - self._ready_at < self.cfg["settle_s"]:
                    return
            self._t0_wall = time.monotonic()
            self._t0_log = self.messages[0][2] if self.messages else 0
        elapsed_ns = (time.monotonic() - self._t0_wall) * 1e9 * self.rate
        while self.i < len(self.messages):
            topic, _type, log_ns, data = self.messages[self.i]
            if log_ns - self._t0_log > elapsed_ns:
                return
            self.pubs[topic].publish(data)
            self.i += 1
        if not getattr(self, "_done", False):
            self._done = True
            self.get_logger().info(f"replayer: done, {self.i} messages published")
            self.create_timer(0.5, self._finish)  # let reliable messages drain

    def _finish(self) -> None:
        self.exit_code = 0  # run_node ends the process with it (no exception in a timer)


def main(args=None):
    exit_process(run_node(ReplayerNode, args))
