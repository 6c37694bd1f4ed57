"""Fixtures for the launch-free ROS 2 tests: own domain, supervised processes,
in-process rclpy contexts.  Deadlines, never bare sleeps."""
from __future__ import annotations

import itertools
import os
import warnings
from pathlib import Path

import pytest

_counter = itertools.count()


def _require_workspace():
    prefix = os.environ.get("AMENT_PREFIX_PATH", "")
    if "ros2_ws/install" not in prefix:
        pytest.fail("ROS tests need the built workspace: run them through scripts/test "
                    "(or source scripts/env.sh after scripts/setup)", pytrace=False)


def claim_test_domain():
    """Claim a ROS domain id no other mrdrive process on this machine uses
    (range MRDRIVE_TEST_DOMAINS, default 100-199); close() frees it."""
    from mrdrive_launch.domains import claim_domain, test_range

    lo, hi = test_range()
    return claim_domain(lo, hi, start=lo + (os.getpid() * 13 + next(_counter)) % (hi - lo + 1))


@pytest.fixture
def domain_id() -> int:
    """A ROS_DOMAIN_ID of this test alone, claimed for its duration."""
    claim = claim_test_domain()
    yield claim.domain_id
    claim.close()


@pytest.fixture
def ros_env(domain_id):
    _require_workspace()
    from mrdrive_launch.supervisor import loopback_env

    return loopback_env(domain_id)


@pytest.fixture
def supervisor(ros_env, tmp_path):
    from mrdrive_launch.supervisor import Supervisor

    sup = Supervisor(env=ros_env, log_dir=tmp_path / "logs")
    yield sup
    sup.stop_all()


@pytest.fixture
def rclpy_node(domain_id):
    """An in-process node in its own context on the test's domain."""
    _require_workspace()
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node(f"test_probe_{os.getpid()}", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    node.executor_for_test = executor
    yield node
    executor.shutdown()
    node.destroy_node()
    ctx.try_shutdown()


def spin_until(node, predicate, timeout: float, what: str):
    """Spin the node's executor until predicate() is truthy, or fail at the
    deadline: ``timeout`` on a quiet machine, scaled (tests/timing.py)."""
    import time

    from tests.timing import deadline as scaled

    timeout = scaled(timeout)
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:.1f} s waiting for {what}")
        node.executor_for_test.spin_once(timeout_sec=0.05)
    return predicate()



def statistics_lines(text: str, node: str, why: str | None = None) -> list[dict]:
    """Every ``<node> (<why>) statistics: {json}`` line of a node's log text
    (mrdrive_common.diagnostics.log_statistics), parsed; ``why`` None: any."""
    import json
    import re

    reason = r"[^)]*" if why is None else re.escape(why)
    return [json.loads(m) for m in
            re.findall(rf"{re.escape(node)} \({reason}\) statistics: (\{{.*\}})", text)]

class InProcessGraph:
    """Nodes of the graph in one process and context, spun in a thread."""

    def __init__(self, domain_id: int):
        import threading

        import rclpy
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.nodes = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._started = False

    def add(self, cls, **params):
        from rclpy.parameter import Parameter

        overrides = [Parameter(k, value=v) for k, v in params.items()]
        node = cls(context=self.ctx, parameter_overrides=overrides)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def probe(self, name="probe"):
        import rclpy

        node = rclpy.create_node(f"{name}_{os.getpid()}", context=self.ctx)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def start(self):
        self._started = True
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set() and self.ctx.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except SystemExit:
                pass

    def close(self):
        self._stop.set()
        if self._started:
            self.executor.wake()          # a wait in progress returns now
            self._thread.join(timeout=10)
        stuck = self._started and self._thread.is_alive()
        for n in self.nodes:
            self.executor.remove_node(n)
        self.executor.shutdown(timeout_sec=5)
        if stuck:
            # The spin thread never left its wait set (seen once in a quiet
            # CI rehearsal: test_shutdown's graphs, the thread idle in
            # WaitSet.wait for minutes).  That wait set holds the nodes'
            # handles, and destroying a publisher waits until its handle is
            # no longer in use: it would block this process for ever.  The
            # nodes and the context are left to the process's exit (the
            # thread is a daemon; the test's domain is its own).
            warnings.warn(f"InProcessGraph: its spin thread did not stop within 10 s; "
                          f"{len(self.nodes)} node(s) left to the process's exit")
            return
        for n in self.nodes:
            closer = getattr(n, "close", None)
            if closer is not None:
                closer()
            n.destroy_node()
        self.ctx.try_shutdown()


@pytest.fixture
def graph(domain_id):
    _require_workspace()
    g = InProcessGraph(domain_id)
    yield g
    g.close()


def wait_for(predicate, timeout: float, what: str, poll: float = 0.02):
    """Poll predicate() until truthy; fail at the deadline (no bare sleeps):
    ``timeout`` on a quiet machine, scaled to this one (tests/timing.py)."""
    from mrdrive_launch.supervisor import wait_until

    from tests.timing import deadline

    return wait_until(predicate, deadline(timeout), poll=poll, what=what)


@pytest.fixture(scope="session")
def warm_starter():
    """The warm-start fork server of node processes (tests/ros/warm_start.py),
    shared by the tests that start many nodes; its children get their
    ROS_DOMAIN_ID per start."""
    _require_workspace()
    from mrdrive_launch.supervisor import loopback_env

    from tests.ros.warm_start import WarmStarter

    starter = WarmStarter(loopback_env())
    yield starter
    starter.close()


@pytest.fixture
def warm(warm_starter, domain_id):
    """The warm starter for one test on its domain: whatever the test started
    and left running is stopped at its end, before the domain is given back."""
    n = len(warm_starter.children)
    yield warm_starter
    warm_starter.stop_started_since(n)


def assert_recording_equals_batch(log, batch, ctrl) -> None:
    """A recorded lockstep run (``runlog.RunLog``) equals the batch core's run
    of the same law bit for bit: every state channel (a channel not measured,
    NaN in both, counts as equal: real sensing), the commands the batch
    controller logged, and one command per state."""
    import numpy as np

    assert log.data.shape == batch.data.shape
    assert log.schema == batch.schema
    for ch in ("sensor_speeds", "ring_speeds", "segment_torques", "damper_torques",
               "k_effective", "coil_currents", "sensor_angles"):
        assert np.array_equal(getattr(log, ch), getattr(batch, ch), equal_nan=True), ch
    k_batch = np.array([k for _, k, _ in ctrl.log])
    assert np.array_equal(log.command_k[:len(k_batch)], k_batch)
    assert np.array_equal(log.command_state_t, log.t)  # one command per state
