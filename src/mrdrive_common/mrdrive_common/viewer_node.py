"""`ros2 run mrdrive_common viewer`: the graph's topics, live, in Foxglove.

Subscribes to each topic in its serialized (CDR) form, as the recorder
does, and hands the bytes to the ROS-free
:class:`mrdrive_core.io.live.LiveServer`: a Foxglove WebSocket server with
one ``cdr`` channel per topic and its ``ros2msg`` schema (the same schema a
recording holds, so docs/foxglove/mrdrive.layout.json opens both).  The
server binds a loopback address only (``host``; another one is refused in
one line, exit code 2); the start-up log line says which URL to open.
docs/live-view.md.

A message reaches a client only if that client subscribed its channel; the
SDK queues at most a bounded backlog per client and drops the oldest
message beyond it, so a slow viewer never holds up the graph.  At stop the
node logs ``viewer (<why>) statistics: {...}`` (messages per topic, CPU
time from the first to the last message), read by bench/bench_viewer.py.
"""
from __future__ import annotations

import time

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile

from mrdrive_common import contract
from mrdrive_common.config_errors import ConfigError, reports_config_errors
from mrdrive_common.node_main import exit_process, run_node
from mrdrive_common.params import Param, declare_all

#: what the live view serves by default: the whole graph's output
VIEWED_TOPICS = [contract.DRIVE_STATE, contract.EXCITATION_SPECTRUM, contract.DAMPER_COMMAND,
                 contract.DIAGNOSTICS, contract.JOINT_STATES]

PARAMS = [
    Param("host", "127.0.0.1", "address the WebSocket server binds; loopback only "
          "(127.0.0.0/8 or ::1; anything else is refused)", read_only=True),
    Param("port", 8765, "TCP port of the WebSocket server; 0 = any free port (the start-up "
          "log line names it) [1]", lo=0, hi=65535, read_only=True),
    Param("topics", list(VIEWED_TOPICS), "topics to serve (relative names are resolved in the "
          "node's namespace); types from the topic contract", read_only=True),
]

#: the layout that shows these topics (in the repository, docs/live-view.md)
LAYOUT = "docs/foxglove/mrdrive.layout.json"


class ViewerNode(Node):
    """One node, one job: serialized messages in, Foxglove WebSocket out."""

    @reports_config_errors
    def __init__(self, **node_kwargs):
        super().__init__("viewer", **node_kwargs)
        p = self.cfg = declare_all(self, PARAMS)
        from mrdrive_core.io import live

        try:
            host = live.check_loopback(p["host"])
        except ValueError as exc:
            raise ConfigError(f"parameter 'host': {exc}") from None
        types = {}
        for topic in p["topics"]:
            type_name = (contract.KNOWN_TOPICS.get(topic.lstrip("/"))
                         or contract.KNOWN_TOPICS.get(topic))
            if type_name is None:
                raise ConfigError(f"parameter 'topics': no contract type known for {topic!r}")
            types[topic] = type_name
        from mrdrive_common.diagnostics import MessageCost

        self.cost = MessageCost()
        self.server = None
        self.counts: dict[str, int] = {}
        self._subs = []
        names = {t: self.resolve_topic_name(t) for t in types}
        try:
            served = live.live_topics({names[t]: ty for t, ty in types.items()})
        except (OSError, ValueError) as exc:
            raise ConfigError(f"parameter 'topics': no message definition: {exc}") from None
        try:
            self.server = live.LiveServer(topics=served, host=host, port=p["port"])
        except (OSError, RuntimeError) as exc:   # the port is taken
            raise ConfigError(f"parameter 'port': cannot serve on {host}:{p['port']}: "
                              f"{exc}") from None
        for topic, type_name in types.items():
            qos = contract.qos_for(topic)
            qos = QoSProfile(depth=max(int(qos.depth), 100), reliability=qos.reliability,
                             durability=qos.durability, history=HistoryPolicy.KEEP_LAST)
            name = names[topic]
            self.counts[name] = 0
            self._subs.append(self.create_subscription(
                contract.message_class(type_name), topic,
                self.cost.wrap(lambda data, t=name: self._on_message(t, data)), qos, raw=True))
        chosen = " (port 0: a free one was chosen)" if p["port"] == 0 else ""
        self.get_logger().info(
            f"viewer: Foxglove live view of {len(types)} topics at {self.server.url}"
            f"{chosen}; open it in the Foxglove app (Open connection > Foxglove WebSocket > "
            f"{self.server.url}) or {live.web_app_url(host, self.server.port)}; "
            f"layout: {LAYOUT}")

    def _on_message(self, topic: str, data: bytes) -> None:
        self.counts[topic] += 1
        self.server.publish(topic, data, time.time_ns())

    def close(self) -> None:
        """Stop the server (idempotent): the end of a run."""
        for sub in self._subs:
            self.destroy_subscription(sub)
        self._subs = []
        if self.server is not None:
            self.server.close()
            self.server = None
            from mrdrive_common.diagnostics import log_statistics

            stats = dict(self.cost.totals())
            stats["per_topic"] = dict(self.counts)
            log_statistics(self, "viewer (" + getattr(self, "stop_reason", "stopped") + ")",
                           stats)


def main(args=None):
    exit_process(run_node(ViewerNode, args))
