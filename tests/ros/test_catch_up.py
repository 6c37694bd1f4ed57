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
CATCH_UP = 20        # catch_up_states, given explicitly (the default is 100)


def _run_with_a_stall(graph, catch_up: int, answer: bool = False, timeout_s: float = 60.0,
                      ticks: list | None = None):
    """A realtime plant whose executor is held up once for STALL_S; with
    ``ticks`` a list, its ticks are recorded there (_watch_ticks)."""
    from mrdrive_common import contract
    from mrdrive_common.messages import command_message, time_ns
    from mrdrive_msgs.msg import DamperCommand, DriveState
    from mrdrive_sim.plant_node import PlantNode

    plant = graph.add(PlantNode, rig="nominal", time_mode="realtime", control_period_s=PERIOD_S,
                      min_subscribers=1, discovery_s=0.5, command_timeout_s=timeout_s,
                      catch_up_states=catch_up)
    if ticks is not None:
        _watch_ticks(plant, ticks)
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
    """The stall's states are published late, up to catch_up_states (20 here) of
    them in the tick after it, and only beyond that skipped.  On a quiet
    machine nothing is skipped; on a loaded one the load adds stalls of its
    own, so what is asserted per tick holds at any speed: a tick that found
    n periods due published min(n, 20) states (n - 1 of them late) and
    skipped the rest.  The probe's best-effort subscription may lose states
    under load, so it checks their order only."""
    ticks: list[dict] = []
    plant, stamps = _run_with_a_stall(graph, catch_up=CATCH_UP, ticks=ticks)
    seen = list(ticks)
    stall = max(seen, key=lambda tk: tk["periods"])
    assert stall["periods"] >= 8 and stall["late"] == min(stall["periods"], CATCH_UP) - 1
    for tk in (tk for tk in seen if tk["periods"]):   # (a tick finding none due does nothing)
        published = min(tk["periods"], CATCH_UP)
        assert (tk["late"], tk["skipped"]) == (published - 1, tk["periods"] - published), tk
    assert plant.counts["late_states"] >= 8, plant.counts
    assert min(_gaps(stamps)) >= 0 and stamps == sorted(set(stamps))   # in order


@pytest.mark.parametrize("catch_up", [1])
def test_without_catch_up_the_states_of_a_stall_are_skipped(graph, catch_up):
    plant, stamps = _run_with_a_stall(graph, catch_up=catch_up)
    assert plant.counts["overruns"] >= 8, plant.counts
    assert plant.counts["late_states"] == 0, plant.counts
    assert max(_gaps(stamps)) >= 8


def _watch_ticks(plant, ticks: list) -> None:
    """Wrap the plant's realtime tick (before its timer is made): per tick the
    plant time at its start [s], the valid commands received before it, the
    periods it advanced (due: published or skipped) and the fail-safe trips
    in it (the plant checks the command timeout at the start of a tick), the
    states it published late and those it skipped."""
    tick = plant._realtime_tick

    def watched():
        c = plant.counts
        t0, valid, step, trips, late, skipped = (plant.plant.t, c["valid"], plant.step,
                                                 c["failsafe_trips"], c["late_states"],
                                                 c["overruns"])
        tick()
        ticks.append({"t": t0, "valid": valid, "periods": plant.step - step,
                      "trips": c["failsafe_trips"] - trips, "late": c["late_states"] - late,
                      "skipped": c["overruns"] - skipped})

    plant._realtime_tick = watched


def _own_silence_at_trips(ticks) -> list[float]:
    """For each trip, the controller's own silence [s]: plant time since the
    last valid command arrived, less the periods of the plant's own stalls
    in between (a tick that advanced n periods held the plant up for n - 1
    periods in which no state was published, so nobody could answer)."""
    out = []
    for i, tk in enumerate(ticks):
        if not tk["trips"]:
            continue
        j = max((j for j in range(1, i + 1) if ticks[j]["valid"] > ticks[j - 1]["valid"]),
                default=0)
        held = sum(ticks[k]["periods"] - 1 for k in range(j, i)) * PERIOD_S
        out.append(tk["t"] - ticks[j]["t"] - held)
    return out


def test_the_plants_own_stall_does_not_trip_the_fail_safe(graph):
    """A controller answering every state, a command timeout (0.03 s) shorter
    than the plant's stall (0.06 s): the silence was the plant's, not the
    controller's, so it does not trip the fail-safe.

    On a loaded machine the answers themselves can come late (the probe, the
    plant and DDS share the cores) and trip it for real; what holds at any
    speed is that every trip follows a silence of the controller's own
    longer than the timeout, the plant's stalls not counted."""
    timeout_s = 0.03
    ticks: list[dict] = []
    plant, _stamps = _run_with_a_stall(graph, catch_up=CATCH_UP, answer=True, timeout_s=timeout_s,
                                       ticks=ticks)
    # every state the probe got is answered; on a loaded machine many answers
    # arrive too late (stale, counted), which is no part of this test
    wait_for(lambda: plant.counts["valid"] + plant.counts["stale"] >= 60, 90,
             "the answers to 60 states")
    seen = list(ticks)
    assert plant.counts["late_states"] >= 8, plant.counts
    assert max(tk["periods"] for tk in seen) >= 8      # the plant saw its stall
    own = _own_silence_at_trips(seen)
    # (the plant compares plant times in floating point: 1 ns of rounding)
    assert all(s > timeout_s - 1e-9 for s in own), (own, plant.counts)


def test_a_plant_slower_than_its_period_stays_responsive(graph):
    """A realtime plant whose every read costs three periods (a patched slow
    step) falls behind the wall clock for good.  Without a cap each tick
    would read three times the periods of the last one (a tick of 3**n
    periods: the soak saw one of 249 s, and a deactivate that took 28 s to
    act).  With the catch-up capped (``tick_budget_s``) the plant drops the
    periods it cannot read, counts them as skipped and as dropped periods,
    and a lifecycle deactivate takes effect.  What holds at any speed: the
    plant's time advances at most a third as fast as the wall clock, and
    each tick ends (the deactivate is answered within the deadline)."""
    from mrdrive_sim.plant_node import PlantNode

    from tests.ros.test_lifecycle import Lifecycle

    period_s = 1e-3
    plant = graph.add(PlantNode, rig="nominal", time_mode="realtime", control_period_s=period_s,
                      min_subscribers=0, discovery_s=0.5, command_timeout_s=60.0,
                      tick_budget_s=0.05)
    backend = plant.backend
    read = backend.read

    def slow_read():
        time.sleep(3 * period_s)     # the step costs three periods of wall time
        return read()

    backend.read = slow_read
    probe = graph.probe()
    graph.start()
    lc = Lifecycle(probe, "plant")
    wait_for(lambda: plant.counts.get("dropped_periods", 0) > 0
             and plant.counts.get("budget_ticks", 0) >= 3, 60,
             "a plant behind the wall clock dropping periods")
    assert lc.set("deactivate")
    assert lc.state() == "inactive"
    c = dict(plant.counts)
    assert c["overruns"] >= c["dropped_periods"] > 0, c
    stats = plant.statistics()
    assert stats["speed"] < 0.5 and stats["degraded"], stats
    held = plant.step
    assert lc.set("activate") and lc.state() == "active"
    wait_for(lambda: plant.step > held, 60, "the plant stepping again")
