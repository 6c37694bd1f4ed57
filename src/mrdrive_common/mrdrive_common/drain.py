"""Messages whose "new message" event rclpy's EventsExecutor lost, taken by
polling the subscriptions (:class:`LostEventDrain`)."""
from __future__ import annotations

import time

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription


def take_waiting(sub):
    """Yield what waits on the subscription ``sub``, taken one by one
    ((message, info) tuples) until nothing is left or it is destroyed."""
    while True:
        try:
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
        except _rclpy.InvalidHandle:   # destroyed meanwhile
            return
        if taken is None:
            return
        yield taken


class LostEventDrain:
    """Messages whose "new message" event the EventsExecutor lost, taken
    and handled by polling the subscriptions.

    Under heavy discovery churn a subscription of an EventsExecutor node
    sometimes never dispatched again although its publisher was matched
    (tests/ros/test_shutdown.py: a controller idle in ``spin_once`` for 90 s,
    publisher and subscriber matched both ways).  :meth:`poll` takes what is
    still waiting on every subscription when the executor was idle for a
    whole spin period (nothing was dispatched, so a waiting message lost its
    event), and at least every ``every_s`` otherwise.  When the executor has
    the message's event queued, the poll handles the message first and the
    event then finds nothing: no message is handled twice or dropped.
    ``recovered`` counts the messages found on an idle executor (lost
    events, or rarely one that came as the wait ended); the first is logged.
    """

    def __init__(self, nodes, every_s: float = 1.0):
        self.nodes, self.every_s = list(nodes), every_s
        self.recovered = 0
        self._next = time.monotonic() + every_s

    def poll(self, idle: bool) -> None:
        now = time.monotonic()
        if not idle and now < self._next:
            return
        self._next = now + self.every_s
        for node in self.nodes:
            for sub in list(node.subscriptions):
                self._drain(node, sub, idle)

    def _drain(self, node, sub, idle: bool) -> None:
        for taken in take_waiting(sub):
            if idle:
                self.recovered += 1
                if self.recovered == 1:
                    node.get_logger().warning(
                        f"events executor: a message on {sub.topic_name} waited while the "
                        "executor was idle (its event was lost, or it came as the wait "
                        "ended); taken by polling")
            if sub._callback_type == Subscription.CallbackType.MessageOnly:
                sub.callback(taken[0])
            else:
                sub.callback(*taken)
