"""A second plant on a domain is refused (issue 15, item 4).

Two plants on one domain were both ``/plant``, ``/clock`` jumped between
them and the estimator logged "time jumped back" about 110 times a second.
"""
from __future__ import annotations

import signal

from tests.ros.conftest import spin_until, wait_for


def test_second_plant_on_the_domain_is_refused(warm, rclpy_node, domain_id, tmp_path):
    """A running plant keeps running; a second one (same name) and a third one
    (another name, the same /clock) exit 2 saying why."""
    from rosgraph_msgs.msg import Clock

    from mrdrive_common import contract
    from mrdrive_msgs.msg import DamperCommand, DriveState

    env = {"ROS_DOMAIN_ID": str(domain_id)}
    clocks = []
    rclpy_node.create_subscription(Clock, contract.CLOCK, clocks.append, contract.CLOCK_QOS)
    # the peers a plant waits for: they are discovered, so is the first plant
    rclpy_node.create_subscription(DriveState, contract.DRIVE_STATE, lambda m: None,
                                   contract.STATE_SUB_QOS)
    rclpy_node.create_publisher(DamperCommand, contract.DAMPER_COMMAND, contract.COMMAND_QOS)
    first = warm.start("plant", ["-p", "time_mode:=realtime"], tmp_path / "first.log",
                               env=env)
    spin_until(rclpy_node, lambda: len(clocks) > 50 or not first.alive(), 60,
               "the first plant's clock")
    assert first.alive(), first.log()
    same_name = "another node named /plant is already running on ROS_DOMAIN_ID"
    same_clock = "/clock is already published by ["   # '/plant' (or not identified yet)
    # a warm-started plant is built in 0.4 s; an installed one compiles its
    # kernels for seconds before its activation, and discovery (seconds on a
    # loaded machine) is done by then: give these the time an installed one has
    for name, args, whys in (("second", [], (same_name, same_clock)),
                             ("third", ["-r", "__node:=plant_b"], (same_clock,))):
        proc = warm.start("plant", args + ["-p", "discovery_s:=6.0"], tmp_path / f"{name}.log",
                          env=env)
        try:
            spin_until(rclpy_node, lambda: not proc.alive(), 60, f"the {name} plant to exit")
        except TimeoutError as exc:
            raise AssertionError(f"{exc}:\n{proc.log()}\nfirst:\n{first.log()}") from None
        assert proc.wait(1) == 2, proc.log()
        assert any(why in proc.log() for why in whys), proc.log()
        assert "[ERROR]" in proc.log() and "motor on" not in proc.log()
    n = len(clocks)
    spin_until(rclpy_node, lambda: len(clocks) > n + 50, 30, "the first plant going on")
    first.signal(signal.SIGINT)
    assert first.wait(20) == 0
    assert "ERROR" not in first.log(), first.log()


def test_estimator_rate_limits_jumps_back(graph, monkeypatch):
    """States of two timelines interleaved (two plants): the estimator resets at
    each jump back but logs the first one and then one line per period.

    The estimator's clock is replaced by one that advances 0.1 s per reading
    (one reading per jump), so that the lines follow from the number of
    jumps alone, at any speed: the first jump is logged, then one summary
    every third jump (0.3 s >= the period 0.25 s)."""
    import itertools
    import time
    import types

    from rcl_interfaces.msg import Log
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from mrdrive_common import contract
    from mrdrive_controller import estimator_node
    from mrdrive_msgs.msg import DriveState
    from tests.ros.test_shutdown import _state

    monkeypatch.setattr(estimator_node, "JUMP_LOG_PERIOD_S", 0.25)
    readings = itertools.count(1)
    monkeypatch.setattr(estimator_node, "time",
                        types.SimpleNamespace(monotonic=lambda: 0.1 * next(readings)))
    est = graph.add(estimator_node.EstimatorNode, rig="nominal")
    probe = graph.probe()
    lines = []
    probe.create_subscription(Log, "/rosout", lambda m: lines.append(m)
                              if m.name == "estimator" and "jumped back" in m.msg else None,
                              QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                                         durability=DurabilityPolicy.TRANSIENT_LOCAL))
    pub = probe.create_publisher(DriveState, contract.DRIVE_STATE, contract.STATE_QOS)
    graph.start()
    wait_for(lambda: pub.get_subscription_count() >= 1, 30, "the estimator")
    from tests.timing import deadline

    def send_pair(i):
        pub.publish(_state(i))
        pub.publish(_state(i + 10_000))

    for i in range(1, 121):   # two plants, 10 s apart in time: one jump back per pair
        send_pair(i)
        give_up = time.monotonic() + deadline(30)
        resend_at = time.monotonic() + 0.5
        while est.resets < i - 1:   # paced by the estimator; a lost state is sent again
            assert time.monotonic() < give_up, f"the estimator did not reset at pair {i}"
            if time.monotonic() > resend_at:
                send_pair(i)
                resend_at = time.monotonic() + 0.5
            time.sleep(0.005)   # (polling)
    assert est.resets >= 119
    wait_for(lambda: len(lines) == 1 + (est.resets - 1) // 3, 10,
             "one line for the first jump and one per third jump after it")
    assert "3 more times" in lines[1].msg and "publisher(s) of drive_state" in lines[1].msg
