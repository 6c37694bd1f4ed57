"""The executor of every mrdrive node process (MRDRIVE_EXECUTOR), and the
guard that comes with rclpy's EventsExecutor: no default QoS event handlers
(their warnings come from :class:`mrdrive_common.qos_watch.QosWatch`)."""
from __future__ import annotations

import os

from rclpy.executors import SingleThreadedExecutor

#: environment variable choosing the executor of every mrdrive node process:
#: "single" (rclpy's SingleThreadedExecutor) or "events" (rclpy's
#: experimental EventsExecutor, in C++: about half the CPU per message,
#: docs/performance.md)
EXECUTOR_ENV = "MRDRIVE_EXECUTOR"
DEFAULT_EXECUTOR = "events"


def make_executor():
    """The executor named by MRDRIVE_EXECUTOR (default DEFAULT_EXECUTOR)."""
    kind = os.environ.get(EXECUTOR_ENV, DEFAULT_EXECUTOR)
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        without_default_qos_event_handlers()
        return EventsExecutor()
    if kind != "single":
        raise ValueError(f"{EXECUTOR_ENV}={kind!r}: expected 'single' or 'events'")
    return SingleThreadedExecutor()


def is_events(executor) -> bool:
    """Whether ``executor`` is the EventsExecutor (not rclpy's own)."""
    return not isinstance(executor, SingleThreadedExecutor)


def without_default_qos_event_handlers() -> None:
    """From now on, publishers and subscriptions of this process get no QoS
    event handlers unless they ask for some.

    rclpy gives every publisher and subscription two by default (a warning
    on an incompatible QoS or type of a matched peer).  With the
    EventsExecutor each is a Fast DDS listener callback, and destroying one
    while discovery events arrive races with it (rclpy#1644, rclcpp#2437):
    under load a node process then ended with SIGSEGV in ``destroy_node``
    (two processes) or hung there (one) in 2 of 10 runs of
    tests/ros/test_shutdown.py (60 stops each), and in none of 6 runs
    without the handlers (docs/nodes.md).  Their warnings (a peer offering
    an incompatible QoS or type) come from
    :class:`mrdrive_common.qos_watch.QosWatch` instead.
    """
    import functools

    import rclpy.node
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks

    rclpy.node.PublisherEventCallbacks = functools.partial(PublisherEventCallbacks,
                                                           use_default_callbacks=False)
    rclpy.node.SubscriptionEventCallbacks = functools.partial(SubscriptionEventCallbacks,
                                                              use_default_callbacks=False)
