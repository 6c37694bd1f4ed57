"""Realtime after a stall: the plant publishes every state that fell due
while it was held up (``catch_up_states``), as a rig's driver delivers the
samples it buffered, instead of skipping them; with ``catch_up_states`` 1
it skips them (counted)."""
from __future__ import annotations

import time

import pytest

from tests.ros.conftest import wait_for

PERIOD_S = 5e-3
STALL_S = 0.06       # 12 periods


def _run_with_a_stall(graph, catch_up: int, answer: bool = False, timeout_s: float = 60.0):
    from mrdrive_common import contract
    from mrdrive_common.messages import command_message, time_ns
    from mrdrive_msgs.msg import DamperCommand, DriveState
    from mrdrive_sim.plant_node import PlantNode

    plant = graph.add(PlantNode, rig="nominal", time_mode="realtime", control_period_s=PERIOD_S,
                      min_subscribers=1, discovery_s=0.5, command_timeout_s=timeout_s,
                      catch_up_states=catch_up)
    probe = graph.probe()
    stamps = []
    pub = probe.create_publisher(DamperCommand, contract.DAMPER_COMMAND, contract.COMMAND_QOS)

    def on_state(m):
        stamps.append(time_ns(m.header.stamp))
        if answer:   # a controller answering every state at once
            pub.publish(command_message(m.header.stamp, m.header.stamp,
                                        ["damper_1", "damper_2"], [1.0, 1.5],
                                        DamperCommand.MODE_SEMI_ACTIVE))

    probe.create_subscription(DriveState, contract.DRIVE_STATE, on_state,
                              contract.STATE_SUB_QOS)
    stalled = []

    def stall():   # holds the executor that spins the plant, once
        if not stalled and plant.step >= 40:
            stalled.append(plant.step)
            time.sleep(STALL_S)

    probe.create_timer(PERIOD_S, stall)
    graph.start()
    wait_for(lambda: plant.step >= 120 and len(stamps) >= 60, 90, "states after the stall")
    return plant, stamps


def _gaps(stamps) -> list[int]:
    """Periods missing between consecutive received states."""
    step = round(PERIOD_S * 1e9)
    return [round((b - a) / step) - 1 for a, b in zip(stamps, stamps[1:])]


def test_states_of_a_stall_are_published_late_not_skipped(graph):
    plant, stamps = _run_with_a_stall(graph, catch_up=20)
    assert plant.counts["late_states"] >= 8, plant.counts
    assert plant.counts["overruns"] == 0, plant.counts
    assert max(_gaps(stamps)) == 0, _gaps(stamps)    # every state, in order
    assert plant.statistics()["skipped_fraction"] == 0.0


@pytest.mark.parametrize("catch_up", [1])
def test_without_catch_up_the_states_of_a_stall_are_skipped(graph, catch_up):
    plant, stamps = _run_with_a_stall(graph, catch_up=catch_up)
    assert plant.counts["overruns"] >= 8, plant.counts
    assert plant.counts["late_states"] == 0, plant.counts
    assert max(_gaps(stamps)) >= 8


def test_the_plants_own_stall_does_not_trip_the_fail_safe(graph):
    """A controller answering every state, a command timeout shorter than the
    plant's stall: the silence was the plant's, not the controller's."""
    plant, stamps = _run_with_a_stall(graph, catch_up=20, answer=True, timeout_s=0.03)
    assert plant.counts["late_states"] >= 8, plant.counts
    assert plant.counts["valid"] > 60 and plant.counts["failsafe_trips"] == 0, plant.counts
