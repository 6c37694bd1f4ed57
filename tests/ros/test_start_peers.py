"""Issue 24 leftovers around the plant's start and its lockstep resend.

- ``min_subscribers`` counts the NODES subscribing to drive_state, not their
  subscriptions: a node with two subscriptions counts once, and so does a
  recorder that re-created its subscription while discovery still lists the
  old one (before, such a re-subscription started a lockstep run before its
  last peer had subscribed).
- A state the plant publishes again (the lockstep resend, byte for byte the
  same message) is recorded once: a recording holds one row per state,
  the first state (t = 0, stamp 0) included.
"""
from __future__ import annotations

from collections import namedtuple

from tests.ros.conftest import wait_for

Endpoint = namedtuple("Endpoint", "node_name node_namespace")


def test_subscribing_nodes_counts_nodes_not_subscriptions():
    from mrdrive_common.graph_checks import UNKNOWN_NODE, subscribing_nodes

    assert subscribing_nodes([]) == 0
    rec, est = Endpoint("recorder", "/"), Endpoint("estimator", "/")
    assert subscribing_nodes([rec, est]) == 2
    # a node with two subscriptions (or an old and a re-created one) is one node
    assert subscribing_nodes([rec, rec, est]) == 2
    assert subscribing_nodes([rec, rec]) == 1
    # the same name in two namespaces is two nodes; "/a" + "b" is not "/" + "a/b"
    assert subscribing_nodes([rec, Endpoint("recorder", "/rig2")]) == 2
    assert subscribing_nodes([Endpoint("b", "/a"), Endpoint("a_b", "/")]) == 2
    assert subscribing_nodes([Endpoint("b", "/a"), Endpoint("b", "/a/")]) == 1
    # a subscription whose node discovery has not named yet does not count
    assert subscribing_nodes([Endpoint(UNKNOWN_NODE, "/"), Endpoint(UNKNOWN_NODE, "/")]) == 0
    assert subscribing_nodes([Endpoint(UNKNOWN_NODE, "/"), rec]) == 1


def test_one_node_with_two_subscriptions_does_not_satisfy_two(graph):
    """min_subscribers = 2 with one node holding two drive_state subscriptions:
    the plant waits (its start check runs on while the two subscriptions are
    listed), and starts once a second node subscribes."""
    from mrdrive_common import contract
    from mrdrive_msgs.msg import DamperCommand, DriveState
    from mrdrive_sim.plant_node import PlantNode

    plant = graph.add(PlantNode, rig="nominal", duration_s=0.005, exit_when_done=False,
                      min_subscribers=2, discovery_s=0.2, start_timeout_s=3600.0,
                      lockstep_resend_s=0.05, lockstep_timeout_s=0.1)
    probe = graph.probe("twice")
    probe.create_publisher(DamperCommand, contract.DAMPER_COMMAND, contract.COMMAND_QOS)
    got = []
    for _ in range(2):
        probe.create_subscription(DriveState, contract.DRIVE_STATE, got.append,
                                  contract.STATE_QOS)
    checks = [0]
    count_nodes = plant.subscribing_nodes

    def counted():
        checks[0] += 1
        return count_nodes()

    plant.subscribing_nodes = counted   # called by every start check (20 ms timer)
    graph.start()
    wait_for(lambda: len(plant.get_subscriptions_info_by_topic(contract.DRIVE_STATE)) == 2
             and plant.count_publishers(contract.DAMPER_COMMAND) >= 1, 60,
             "the plant to see both subscriptions and the command publisher")
    assert count_nodes() == 1
    # the old count (subscriptions) would start after discovery_s + 0.3 s of
    # peers seen: 25 start checks of 20 ms are 0.5 s of such checks at least
    seen = checks[0]
    wait_for(lambda: checks[0] >= seen + 25, 120, "25 more start checks")
    assert not plant.loop.started and not got
    second = graph.probe("second")
    second.create_subscription(DriveState, contract.DRIVE_STATE, lambda _m: None,
                               contract.STATE_QOS)
    wait_for(lambda: plant.loop.started, 60, "the start once a second node subscribes")
    assert count_nodes() == 2


def test_a_resent_state_is_recorded_once(graph, tmp_path):
    """Lockstep with no controller: every state, the first (t = 0) included,
    goes unanswered, is published again after lockstep_resend_s and advanced
    after lockstep_timeout_s.  The recording holds each state once, read
    back as one row per state; the recorder counts the repeats it dropped."""
    from mrdrive_common import contract
    from mrdrive_common.recorder_node import RecorderNode
    from mrdrive_core.io import mcaplog
    from mrdrive_core.io.runlog import read_run
    from mrdrive_msgs.msg import DamperCommand
    from mrdrive_sim.plant_node import PlantNode

    out = tmp_path / "resent.mcap"
    rec = graph.add(RecorderNode, output=str(out), topics=["drive_state"])
    probe = graph.probe()
    # a command publisher that never answers: the plant starts, every state waits
    probe.create_publisher(DamperCommand, contract.DAMPER_COMMAND, contract.COMMAND_QOS)
    n_steps = 5
    plant = graph.add(PlantNode, rig="nominal", duration_s=n_steps * 1e-3,
                      control_period_s=1e-3, exit_when_done=False, min_subscribers=1,
                      discovery_s=0.2, lockstep_resend_s=0.05, lockstep_timeout_s=0.3)
    graph.start()
    wait_for(lambda: plant.done, 120, "the plant to reach its duration")
    resends = plant.counts["resends"]
    assert resends == n_steps   # every state waited, t = 0 included; the last needs no answer
    wait_for(lambda: rec.counts.get("drive_state", 0) == n_steps + 1, 60,
             "every state recorded")
    wait_for(lambda: rec.repeats_dropped == resends, 60, "every resend received")
    rec.close()
    stamps = [mcaplog_stamp(data) for topic, _ty, _t, data in mcaplog.read_messages(str(out))
              if topic.endswith("drive_state")]
    assert stamps == sorted(set(stamps)) and len(stamps) == n_steps + 1
    log = read_run(out)
    assert len(log.t) == n_steps + 1 and len(set(log.t)) == n_steps + 1
    assert log.t[0] == 0.0


def mcaplog_stamp(cdr: bytes) -> int:
    """header.stamp [ns] of a little-endian CDR DriveState."""
    import struct

    sec, nsec = struct.unpack_from("<iI", cdr, 4)
    return sec * 1_000_000_000 + nsec
