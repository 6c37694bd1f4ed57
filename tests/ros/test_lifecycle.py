"""The plant and the recorder as managed (lifecycle) nodes (issue 15, item 8).

Transitions are driven the way `ros2 lifecycle set` drives them: through the
nodes' lifecycle_msgs/ChangeState and GetState services, from another node.
"""
from __future__ import annotations

import time

import numpy as np

from tests.ros.conftest import wait_for


class Lifecycle:
    """Client of one node's lifecycle services."""

    def __init__(self, probe, node_name: str):
        from lifecycle_msgs.srv import ChangeState, GetState

        self.change = probe.create_client(ChangeState, f"/{node_name}/change_state")
        self.get = probe.create_client(GetState, f"/{node_name}/get_state")
        wait_for(lambda: self.change.service_is_ready() and self.get.service_is_ready(), 30,
                 f"the lifecycle services of /{node_name}")

    def _call(self, client, request, timeout=60):
        future = client.call_async(request)
        wait_for(future.done, timeout, "a lifecycle service answer")
        return future.result()

    def state(self) -> str:
        from lifecycle_msgs.srv import GetState

        return self._call(self.get, GetState.Request()).current_state.label

    def set(self, label: str) -> bool:
        """`ros2 lifecycle set <node> <label>`: True on success."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        req = ChangeState.Request(transition=Transition(label=label))
        return self._call(self.change, req).success


def _observe(seconds: float) -> None:
    """A measurement window (nothing is waited for: something must NOT happen)."""
    time.sleep(seconds)


def _t(state) -> float:
    """A state's stamp [s]."""
    return state.header.stamp.sec + 1e-9 * state.header.stamp.nanosec


def test_plant_lifecycle_transitions(graph):
    from mrdrive_common import contract
    from mrdrive_msgs.msg import DriveState
    from mrdrive_sim.plant_node import PlantNode

    plant = graph.add(PlantNode, rig="nominal", autostart=False, time_mode="realtime",
                      control_period_s=0.005, min_subscribers=0, command_timeout_s=10.0)
    probe = graph.probe()
    states = []
    probe.create_subscription(DriveState, contract.DRIVE_STATE, states.append,
                              contract.STATE_SUB_QOS)
    graph.start()
    lc = Lifecycle(probe, "plant")
    assert lc.state() == "unconfigured" and plant.plant is None
    assert not probe.get_publishers_info_by_topic("/" + contract.DRIVE_STATE)

    assert lc.set("configure") and lc.state() == "inactive"
    assert plant.plant is not None and plant.plant.t == 0.0     # built, not stepping
    wait_for(lambda: probe.get_publishers_info_by_topic("/" + contract.DRIVE_STATE), 30,
             "the (inactive) state publisher in the graph")
    _observe(0.3)
    assert not states

    assert lc.set("activate") and lc.state() == "active"
    wait_for(lambda: len(states) >= 20, 60, "states once active")

    assert lc.set("deactivate") and lc.state() == "inactive"
    held_t = plant.plant.t
    _observe(0.3)
    n = len(states)
    # held: time stands still, no state after the held time (the probe may
    # still take states published before the deactivate on a loaded machine)
    assert plant.plant.t == held_t
    assert max(_t(s) for s in states) <= held_t + 1e-9

    assert lc.set("activate")                                   # resumes at the held time
    wait_for(lambda: len(states) >= n + 20, 60, "states again")
    # resumed at the held time: the first state after it is not 0.3 s (the
    # pause) later, as it would be if the pause were skipped
    after = [_t(s) for s in states if _t(s) > held_t + 1e-9]
    assert after and min(after) < held_t + 0.25 and plant.plant.t > held_t

    assert lc.set("deactivate") and lc.set("cleanup") and lc.state() == "unconfigured"
    assert plant.plant is None
    wait_for(lambda: not probe.get_publishers_info_by_topic("/" + contract.DRIVE_STATE), 30,
             "the state publisher to be gone")

    assert lc.set("configure") and plant.plant.t == 0.0          # a new run
    assert lc.set("activate")
    n = len(states)
    # the new run starts at t = 0.  (The first state taken after this point
    # need not be the new run's: on a loaded machine the probe still takes
    # states the first run published before its cleanup, t = 4.135 s at load 18)
    wait_for(lambda: any(_t(s) < 0.1 for s in states[n:]), 60,
             "a state of the new run (t < 0.1 s)")


def test_plant_failed_configure_stays_unconfigured(graph):
    from mrdrive_sim.plant_node import PlantNode

    plant = graph.add(PlantNode, rig="/nonexistent/rig.yaml", autostart=False)
    probe = graph.probe()
    graph.start()
    lc = Lifecycle(probe, "plant")
    assert not lc.set("configure")
    assert lc.state() == "unconfigured" and plant.plant is None
    assert "parameter 'rig'" in str(plant._transition_error)
    assert not lc.set("activate")                               # not from unconfigured


def test_recorder_lifecycle_transitions(graph, tmp_path):
    from mrdrive_common import contract
    from mrdrive_common.recorder_node import RecorderNode
    from mrdrive_core.io import mcaplog
    from mrdrive_msgs.msg import DriveState
    from tests.ros.test_shutdown import _state

    out = tmp_path / "lc.mcap"
    rec = graph.add(RecorderNode, output=str(out), topics=["drive_state"], autostart=False)
    probe = graph.probe()
    pub = probe.create_publisher(DriveState, contract.DRIVE_STATE, contract.STATE_QOS)
    sent = [0]

    def feed():
        sent[0] += 1
        pub.publish(_state(sent[0]))

    probe.create_timer(0.005, feed)
    graph.start()
    lc = Lifecycle(probe, "recorder")
    assert lc.state() == "unconfigured" and not out.exists()
    assert lc.set("configure") and out.exists() and rec.log is not None
    wait_for(lambda: rec.dropped_inactive >= 10, 30, "messages arriving while inactive")
    assert rec.counts == {"drive_state": 0}                     # configured, not recording
    assert lc.set("activate")
    wait_for(lambda: rec.counts["drive_state"] >= 20, 30, "recording")
    assert lc.set("deactivate")
    recorded = rec.counts["drive_state"]
    dropped = rec.dropped_inactive
    wait_for(lambda: rec.dropped_inactive >= dropped + 10, 30, "messages while paused")
    assert rec.counts["drive_state"] == recorded
    assert lc.set("cleanup") and lc.state() == "unconfigured" and rec.log is None
    assert mcaplog.is_complete(out)
    assert sum(1 for _ in mcaplog.read_messages(out)) == recorded
    # a configure after the cleanup never shortens the file: it writes the next name
    size = out.stat().st_size
    assert lc.set("configure") and lc.set("activate")
    second = tmp_path / "lc.1.mcap"
    assert rec.log is not None and rec.log.path == second
    wait_for(lambda: rec.counts["drive_state"] >= 20, 30, "recording again")
    assert lc.set("deactivate") and lc.set("cleanup")
    assert out.stat().st_size == size
    assert sum(1 for _ in mcaplog.read_messages(out)) == recorded
    assert mcaplog.is_complete(second) and sum(1 for _ in mcaplog.read_messages(second)) >= 20


def test_a_destroyed_plant_leaves_the_graph_while_its_process_goes_on(domain_id, rclpy_node):
    """rclpy's LifecycleNode keeps its rcl node alive in its state machine
    after destroy_node(): the plant stayed listed ("another /plant") for as
    long as the Python object lived.  A test domain handed back would then
    refuse the next test's plant."""
    from mrdrive_sim.plant_node import PlantNode

    from tests.ros.conftest import InProcessGraph

    def listed() -> bool:
        return ("plant", "/") in rclpy_node.get_node_names_and_namespaces()

    g = InProcessGraph(domain_id)
    plant = g.add(PlantNode, rig="nominal", time_mode="realtime", control_period_s=0.005,
                  min_subscribers=1, discovery_s=0.5)
    g.start()
    wait_for(listed, 30, "the plant on the graph")
    g.close()                  # `plant` (a local) still refers to the node object
    wait_for(lambda: not listed(), 10, "the destroyed plant to leave the graph")
    del plant


def test_a_lockstep_pause_resumes_at_the_held_time_bit_for_bit(graph):
    """Issue 24: a lockstep plant deactivated for longer than its
    lockstep_timeout_s and activated again counts no time-out, and the run
    ends in the same state as the batch core's unpaused run, bit for bit."""
    from mrdrive_controller.controller_node import ControllerNode
    from mrdrive_controller.estimator_node import EstimatorNode
    from mrdrive_core.control.controllers import control_setup
    from mrdrive_core.experiments import closed_loop
    from mrdrive_sim.plant_node import PlantNode

    duration, timeout_s = 0.2, 0.5
    graph.add(EstimatorNode, rig="nominal")
    graph.add(ControllerNode, rig="nominal", mode="semi-active")
    plant = graph.add(PlantNode, rig="nominal", duration_s=duration, exit_when_done=False,
                      min_subscribers=2, lockstep_timeout_s=timeout_s)
    probe = graph.probe()
    graph.start()
    lc = Lifecycle(probe, "plant")
    wait_for(lambda: plant.step >= 50, 120, "the plant to pass step 50")
    assert lc.set("deactivate")
    held = plant.step
    _observe(3 * timeout_s)      # the pause: three time-outs long
    assert plant.step == held
    assert lc.set("activate")
    wait_for(lambda: plant.done, 120, "the plant to reach the duration")
    assert plant.counts["lockstep_timeouts"] == 0
    from mrdrive_core.model.rig import load_rig

    rig = load_rig("nominal")
    batch, _ = closed_loop.run_mode(rig, "semi-active", duration_s=duration,
                                    setup=control_setup(rig), output_rate_hz=1000.0)
    last = plant.plant.sample()
    assert last.t == batch.t[-1]
    for ch in ("sensor_speeds", "ring_speeds", "segment_torques", "k_effective"):
        assert np.array_equal(getattr(last, ch), getattr(batch, ch)[-1]), ch
