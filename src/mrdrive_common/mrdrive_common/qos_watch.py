"""rclpy's warnings on an incompatible peer (QoS or type), by graph
inspection, for nodes without the default QoS event handlers
(:class:`QosWatch`)."""
from __future__ import annotations

import time


class QosWatch:
    """rclpy's warnings on an incompatible peer, by graph inspection, for the
    nodes that have no default QoS event handlers
    (:func:`without_default_qos_event_handlers`).

    At ``first_s`` after start-up and then every ``every_s``, :meth:`check`
    compares each publisher and subscription of the nodes with the peers on
    its topic and warns once per peer whose QoS cannot match ours (no
    message would flow between them) or whose type differs.
    """

    def __init__(self, nodes, first_s: float = 1.0, every_s: float = 10.0):
        self.nodes, self.every_s = list(nodes), every_s
        self._next = time.monotonic() + first_s
        self._warned: set = set()

    def poll(self) -> None:
        now = time.monotonic()
        if now >= self._next:
            self._next = now + self.every_s
            self.check()

    def check(self) -> list[str]:
        """The warnings logged by this check (new peers only)."""
        from rclpy.qos import QoSCompatibility, qos_check_compatible

        new = []
        for node in self.nodes:
            ends = [(p, "publisher", node.get_publishers_info_by_topic,
                     node.get_subscriptions_info_by_topic) for p in node.publishers]
            ends += [(s, "subscription", node.get_subscriptions_info_by_topic,
                      node.get_publishers_info_by_topic) for s in node.subscriptions]
            me = (node.get_name(), node.get_namespace())
            for end, kind, ours_of, peers_of in ends:
                try:
                    # our endpoint as the graph has it: the QoS a peer is matched
                    # against (defaults resolved, e.g. deadline 0 -> infinite)
                    ours = [e for e in ours_of(end.topic_name)
                            if (e.node_name, e.node_namespace) == me]
                    peers = peers_of(end.topic_name)
                except Exception:   # destroyed meanwhile
                    continue
                if not ours:
                    continue        # not in the graph yet
                mine = end.msg_type.__module__.split(".")[0] + "/msg/" + end.msg_type.__name__
                for peer in peers:
                    key = (end.topic_name, kind, bytes(peer.endpoint_gid))
                    if key in self._warned or peer.node_name == "_NODE_NAME_UNKNOWN_":
                        continue   # said already, or its node is not identified yet
                    offer, ask = ((ours[0].qos_profile, peer.qos_profile)
                                  if kind == "publisher"
                                  else (peer.qos_profile, ours[0].qos_profile))
                    compat, why = qos_check_compatible(offer, ask)
                    who = f"{peer.node_namespace.rstrip('/')}/{peer.node_name}"
                    text = None
                    if compat == QoSCompatibility.ERROR:
                        text = (f"{kind} on {end.topic_name}: the peer of node {who} has an "
                                f"incompatible QoS, no message will flow between them ({why})")
                    elif peer.topic_type != mine:
                        text = (f"{kind} on {end.topic_name}: the peer of node {who} has type "
                                f"{peer.topic_type}, not {mine}")
                    if text is not None:
                        self._warned.add(key)
                        node.get_logger().warning(text)
                        new.append(text)
        return new
