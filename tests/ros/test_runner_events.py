"""The node runner's guards around rclpy's EventsExecutor: no default QoS
event handlers (mrdrive_common.executors; their listener callbacks raced
with destruction: SIGSEGV in destroy_node), and the drain that takes
messages whose event was lost (mrdrive_common.drain)."""
from __future__ import annotations

import subprocess
import sys

from tests.ros.conftest import wait_for

WAITABLES = """
import rclpy
from rclpy.context import Context
from std_msgs.msg import String
from mrdrive_common import executors
if {events}:
    executors.without_default_qos_event_handlers()
ctx = Context(); rclpy.init(context=ctx, domain_id={domain})
node = rclpy.create_node("waitables", context=ctx)
node.create_publisher(String, "x", 10)
node.create_subscription(String, "x", print, 10)
print(len(list(node.waitables)))
node.destroy_node(); ctx.try_shutdown()
"""


def _waitables(events: bool, env) -> int:
    out = subprocess.run([sys.executable, "-c", WAITABLES.format(events=events,
                                                                 domain=env["ROS_DOMAIN_ID"])],
                         env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return int(out.stdout.split()[-1])


def test_events_executor_nodes_get_no_default_qos_event_handlers(ros_env):
    # (a subprocess: the setting is process-wide)
    assert _waitables(False, ros_env) >= 4     # rclpy's default: two per endpoint
    assert _waitables(True, ros_env) == 0


def test_the_drain_takes_a_message_no_event_dispatched(graph):
    """No executor spins the subscriber: only the drain can hand the message
    over, once, and it counts it as recovered."""
    import rclpy
    from std_msgs.msg import String

    from mrdrive_common.drain import LostEventDrain

    node = rclpy.create_node("drained", context=graph.ctx)
    got = []
    node.create_subscription(String, "drain_test", got.append, 10)
    pub = graph.probe("drain_pub").create_publisher(String, "drain_test", 10)
    drain = LostEventDrain([node])
    wait_for(lambda: pub.get_subscription_count() >= 1, 30, "the subscription matched")
    pub.publish(String(data="a"))
    pub.publish(String(data="b"))
    wait_for(lambda: drain.poll(idle=True) or len(got) >= 2, 30, "the drain to take both")
    drain.poll(idle=True)
    assert [m.data for m in got] == ["a", "b"] and drain.recovered == 2
    node.destroy_node()


def test_the_qos_watch_warns_once_of_a_peer_that_cannot_match(graph, rclpy_node):
    """What rclpy's default handlers said, by graph inspection: a best-effort
    publisher cannot serve a reliable subscription; a type differs."""
    import time

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int32, String

    from mrdrive_common.qos_watch import QosWatch

    node = rclpy.create_node("watched", context=graph.ctx)
    node.create_subscription(String, "qos_test", lambda m: None,
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    other = graph.probe("qos_peer")
    other.create_publisher(String, "qos_test",
                           QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    rclpy_node.create_publisher(Int32, "qos_test", 10)   # another participant
    watch = QosWatch([node])
    wait_for(lambda: node.count_publishers("qos_test") >= 2, 30, "both peers in the graph")
    found = []
    # (a peer whose node is not identified yet is looked at again next time)
    wait_for(lambda: found.extend(watch.check()) or len(found) >= 2, 30, "two warnings")
    t0 = time.perf_counter()
    assert watch.check() == []           # once per peer
    cost = time.perf_counter() - t0
    assert len(found) == 2, found
    assert any("incompatible QoS" in w and "qos_peer" in w for w in found), found
    assert any("test_probe" in w and "has type std_msgs/msg/Int32, not std_msgs/msg/String" in w
               for w in found), found
    print(f"QosWatch.check: {cost * 1e3:.2f} ms")
    node.destroy_node()
