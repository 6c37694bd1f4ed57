"""The generic driver next to a rig that is not the simulator (issue 20,
items 2 and 4; issue 24, item 2): the minimal rig driver of tests/ through
``mrdrive_driver``'s DriverNode, in one process with the nodes of the loop.

* a DamperCommand with a mode outside the message's constants (``turbo``)
  is rejected and counted, and the last valid command kept;
* ``mode feedback`` set on the controller (as `ros2 param set` does,
  through its SetParameters service) is refused with the reason, since the
  rig measures only the motor and tool speeds; the previous mode is kept
  and the controller keeps answering.
"""
from __future__ import annotations

import numpy as np

from tests.ros.conftest import wait_for
from tests.ros.minimal_driver import DAMPERS
from tests.ros.test_contract import MINIMAL
from tests.ros.test_interface import Params

#: a slow rig (5 ms) keeps the in-process loop light on a busy machine
PERIOD_S = 5e-3


def _driver(graph, **params):
    from mrdrive_driver.driver_node import DriverNode

    return graph.add(DriverNode, backend=MINIMAL, **{"backend.rig_name": "nominal",
                                                      "backend.period_s": PERIOD_S},
                     discovery_s=0.2, **params)


def _collect(probe, topic: str) -> list:
    """Every message of ``topic`` (a contract topic) the probe receives."""
    from mrdrive_common import contract
    from mrdrive_msgs.msg import DamperCommand, DriveState

    msg_type, qos = {contract.DRIVE_STATE: (DriveState, contract.STATE_SUB_QOS),
                     contract.DAMPER_COMMAND: (DamperCommand, contract.COMMAND_QOS)}[topic]
    out: list = []
    probe.create_subscription(msg_type, topic, out.append, qos)
    return out


def test_a_command_with_an_unknown_mode_is_rejected_and_counted(graph):
    from mrdrive_common import contract
    from mrdrive_common.messages import command_message
    from mrdrive_msgs.msg import DamperCommand, DriveState

    driver = _driver(graph, min_subscribers=1, command_timeout_s=600.0,
                     max_command_age_periods=1e6)
    probe = graph.probe()
    pub = probe.create_publisher(DamperCommand, contract.DAMPER_COMMAND, contract.COMMAND_QOS)
    last = {}
    probe.create_subscription(DriveState, contract.DRIVE_STATE,
                              lambda m: last.__setitem__("stamp", m.header.stamp),
                              contract.STATE_SUB_QOS)
    graph.start()
    wait_for(lambda: "stamp" in last, 120, "the minimal driver's states")
    assert driver.device.simulated is False and driver.pub_clock is None

    def send(k, mode):
        pub.publish(command_message(probe.get_clock().now().to_msg(), last["stamp"], DAMPERS,
                                    k, mode, frame_id="nominal"))

    wait_for(lambda: (send([1.0, 2.0], "passive"), driver.counts["valid"] >= 1)[1], 30,
             "a valid command to be applied")
    assert driver.k_cmd.tolist() == [1.0, 2.0] and not driver.failsafe
    for i, mode in enumerate(("turbo", "", "OFF")):
        send([5.0, 5.0], mode)
        wait_for(lambda: driver.counts["rejected"] >= i + 1, 30, f"mode {mode!r} rejected")
    assert driver.counts["rejected"] == 3
    assert driver.k_cmd.tolist() == [1.0, 2.0], "a rejected command changed k"
    wait_for(lambda: np.allclose(driver.backend.k, [1.0, 2.0]), 30, "k applied to the device")


def test_feedback_is_refused_next_to_a_rig_without_its_sensors(graph):
    from mrdrive_common import contract
    from mrdrive_controller.controller_node import ControllerNode
    from mrdrive_controller.estimator_node import EstimatorNode

    _driver(graph, min_subscribers=2)
    graph.add(EstimatorNode, rig="nominal")
    ctl = graph.add(ControllerNode, rig="nominal", mode="passive")
    probe = graph.probe()
    commands = _collect(probe, contract.DAMPER_COMMAND)
    graph.start()
    wait_for(lambda: ctl.offer is not None and len(commands) >= 5, 180,
             "the controller's first drive_state and its passive commands")
    params = Params(probe, "controller")
    res = params.set("mode", "feedback")
    assert not res.successful
    assert "overload_coupling_left" in res.reason and "brake_input" in res.reason, res.reason
    assert "keeping mode passive" in res.reason
    assert ctl.mode == "passive" and params.get("mode") == "passive"
    n = len(commands)
    wait_for(lambda: len(commands) >= n + 5, 60, "the controller to keep answering")
    assert all(c.mode == "passive" for c in commands[n:])
    # a mode whose needs the rig meets is taken
    assert params.set("mode", "off").successful and ctl.mode == "off"


def test_feedback_at_start_up_is_an_invalid_configuration(graph):
    """-p mode:=feedback next to the same rig: refused on the first state
    with the reason, as an invalid configuration (exit code 2)."""
    from mrdrive_controller.controller_node import ControllerNode

    from mrdrive_common import contract

    _driver(graph, min_subscribers=1)
    ctl = graph.add(ControllerNode, rig="nominal", mode="feedback")
    states = _collect(graph.probe(), contract.DRIVE_STATE)
    graph.start()
    wait_for(lambda: ctl.exit_code is not None, 180,
             "the controller's verdict on the first drive_state")
    assert ctl.exit_code == 2 and ctl.offer is not None
    assert ctl.why_refused("feedback") and ctl.why_refused("passive") is None
    # the states after the verdict are not answered (no exception in the executor)
    n = len(states)
    wait_for(lambda: len(states) >= n + 20, 60, "20 more states")
    assert graph._thread.is_alive(), "a callback raised in the executor"
