"""Graceful degradation of a loop that cannot keep up (issue 24, "the defaults a
user gets"; docs/nodes.md): the plant widens its command age limit for a slow
loop, the estimator lowers the command rate for late states, and each says so
on /diagnostics and in its statistics.

The slowness is forced, not waited for, so each test holds at any machine
speed: the probe playing the controller answers every state with the command
for the state 8 states before it (a loop 8 periods late, whatever the
machine does on top only makes it later), and the probe playing the plant
stamps the estimator's states 100 ms behind its own /clock (every state is
late by construction).  Nothing asserts how fast anything happened."""
from __future__ import annotations

from tests.ros.conftest import wait_for

CLOCK_S = 1000          # the plant time of the probe's /clock [s]


def _diagnostics(probe, name: str) -> list:
    from diagnostic_msgs.msg import DiagnosticArray

    from mrdrive_common.diagnostics import DIAGNOSTICS, DIAGNOSTICS_QOS

    seen = []
    probe.create_subscription(DiagnosticArray, DIAGNOSTICS,
                              lambda arr: seen.extend(st for st in arr.status if st.name == name),
                              DIAGNOSTICS_QOS)
    return seen


def _values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def _slow_answerer(probe, lag: int, from_the_first: bool = False) -> None:
    """The probe answers every state with a command for the state ``lag``
    states before it: a loop at least ``lag`` periods late (``from_the_first``:
    the first ``lag`` states are answered too, each with a command for the
    first state, so that the loop starts fresh and then falls behind)."""
    from mrdrive_common import contract
    from mrdrive_msgs.msg import DamperCommand, DriveState

    pub = probe.create_publisher(DamperCommand, contract.DAMPER_COMMAND, contract.COMMAND_QOS)
    stamps = []

    def on_state(msg):
        stamps.append(msg.header.stamp)
        if from_the_first and len(stamps) <= lag:
            pub.publish(DamperCommand(state_stamp=stamps[0], k=[1.0, 1.5],
                                      damper_names=["damper_1", "damper_2"], mode="semi-active"))
        if len(stamps) > lag:
            pub.publish(DamperCommand(state_stamp=stamps[-1 - lag], k=[1.0, 1.5],
                                      damper_names=["damper_1", "damper_2"], mode="semi-active"))

    probe.create_subscription(DriveState, contract.DRIVE_STATE, on_state, contract.STATE_SUB_QOS)


def test_a_slow_loop_widens_the_plants_age_limit_and_says_so(graph):
    from diagnostic_msgs.msg import DiagnosticStatus as S

    from mrdrive_sim.plant_node import PlantNode

    # [s], [states]: the answers are >= 8 periods old; the bound is far above what a
    # loaded machine adds on top (its own bound is tested in tests/core/test_driver_device.py)
    period, lag = 5e-3, 8
    probe = graph.probe()
    _slow_answerer(probe, lag)
    seen = _diagnostics(probe, "plant: rig")
    plant = graph.add(PlantNode, rig="nominal", time_mode="realtime", control_period_s=period,
                      min_subscribers=1, discovery_s=0.5, command_timeout_s=60.0,
                      diagnostics_period_s=0.2, widen_age_to_periods=1e5)
    graph.start()
    wait_for(lambda: plant.counts["age_limit_widened"] >= 1, 90, "the age limit to widen")
    # the widened limit applies the slow loop's commands instead of rejecting them all
    wait_for(lambda: plant.counts["valid"] >= 5, 90, "late commands applied")
    gate = plant.loop.gate
    assert gate.age_limit_max >= 2 * gate.max_command_age_periods
    assert gate.age_limit_max <= gate.widen_age_to_periods

    def degraded_status():
        return next((st for st in list(seen) if st.level == S.WARN
                     and "degraded: command age limit widened" in st.message), None)

    st = wait_for(degraded_status, 90, "a WARN 'degraded' status on /diagnostics")
    assert _values(st)["degraded"] == "True"
    assert int(_values(st)["command age limit widened total"]) >= 1
    stats = plant.statistics()
    assert stats["degraded"] and stats["age_limit_widened"] >= 1
    assert "degraded" in plant.loop.degraded_text()


def test_a_fixed_limit_rejects_the_slow_loop_instead(graph):
    """The control case: with widen_age_to_periods at the base the same
    answers are all stale and nothing is reported degraded."""
    from mrdrive_sim.plant_node import PlantNode

    period, lag = 5e-3, 8
    _slow_answerer(graph.probe(), lag)
    plant = graph.add(PlantNode, rig="nominal", time_mode="realtime", control_period_s=period,
                      min_subscribers=1, discovery_s=0.5, command_timeout_s=60.0,
                      widen_age_to_periods=5.0)
    graph.start()
    wait_for(lambda: plant.counts["stale"] >= 20, 90, "stale commands")
    assert plant.counts["valid"] == 0 and plant.counts["age_limit_widened"] == 0
    # the gate's degradations (a plant starved by the machine may drop periods at
    # tick_budget_s, which is degraded too, but no part of this test)
    assert not plant.loop.gate.degraded
    assert plant.statistics()["age_limit_max_periods"] == 5.0


def test_a_late_controller_holds_the_fail_safe_off_and_says_so_but_not_for_ever(graph):
    """Commands that keep coming, all far older than the widest age limit: the
    controller is late, not dead.  Past command_timeout_s the plant holds the
    last valid k (counted, WARN 'degraded' on /diagnostics) and trips only after
    slow_command_timeout_s.  A silent controller's trip at command_timeout_s is
    tested in tests/core/test_driver_device.py."""
    from diagnostic_msgs.msg import DiagnosticStatus as S

    from mrdrive_sim.plant_node import PlantNode

    # [s], [states]: the answers age from 0 to 200 periods (1 s) and stay there, far past
    # the widening bound of 100 periods, which in turn is far above what a loaded machine
    # adds to the first answers; command_timeout_s is 40 periods of plant time, so only a
    # probe stalled that long reads as silent
    period, lag = 5e-3, 200
    probe = graph.probe()
    _slow_answerer(probe, lag, from_the_first=True)
    seen = _diagnostics(probe, "plant: rig")
    plant = graph.add(PlantNode, rig="nominal", time_mode="realtime", control_period_s=period,
                      min_subscribers=1, discovery_s=0.5, command_timeout_s=40 * period,
                      slow_command_timeout_s=4.0, diagnostics_period_s=0.2,
                      widen_age_to_periods=100.0)
    graph.start()
    wait_for(lambda: plant.counts["slow_holds"] >= 1, 120, "the fail-safe held off")
    valid = plant.counts["valid"]

    def held_status():
        return next((st for st in list(seen) if st.level == S.WARN
                     and "fail-safe held" in st.message), None)

    st = wait_for(held_status, 90, "a WARN 'fail-safe held' status on /diagnostics")
    assert _values(st)["degraded"] == "True"
    assert int(_values(st)["fail-safe held for a late controller total"]) >= 1
    # not for ever: with no valid command the fail-safe trips in the end
    wait_for(lambda: plant.counts["failsafe_trips"] >= 1, 120, "the fail-safe to trip")
    assert plant.counts["valid"] == valid, "a stale command is never applied"
    assert plant.counts["stale"] >= 1
    stats = plant.statistics()
    assert stats["degraded"] and stats["slow_holds"] >= 1
    assert "held" in plant.loop.degraded_text()


def test_late_states_lower_the_estimators_command_rate_and_it_says_so(graph):
    from diagnostic_msgs.msg import DiagnosticStatus as S
    from rosgraph_msgs.msg import Clock

    from mrdrive_common import contract
    from mrdrive_common.messages import time_msg
    from mrdrive_controller.estimator_node import EstimatorNode
    from mrdrive_msgs.msg import DriveState, ExcitationSpectrum

    est = graph.add(EstimatorNode, rig="nominal", use_sim_time=True)
    probe = graph.probe()
    seen = _diagnostics(probe, "estimator: excitation spectra")
    clock = probe.create_publisher(Clock, contract.CLOCK, contract.CLOCK_QOS)
    pub = probe.create_publisher(DriveState, contract.DRIVE_STATE, contract.STATE_QOS)
    spectra = []
    probe.create_subscription(ExcitationSpectrum, contract.EXCITATION_SPECTRUM,
                              spectra.append, contract.SPECTRUM_QOS)
    sent = [0]

    def feed():   # every state 100 ms behind the clock: late for max_answer_age_s = 5 ms
        for _ in range(5):
            clock.publish(Clock(clock=time_msg(CLOCK_S + 1e-3 * sent[0])))
            msg = DriveState(sensor_names=["motor", "tool"], sensor_speeds=[150.0, 148.0])
            msg.header.stamp = time_msg(CLOCK_S - 0.100 + 1e-3 * sent[0])
            msg.header.frame_id = "nominal"
            pub.publish(msg)
            sent[0] += 1

    probe.create_timer(0.01, feed)
    graph.start()
    wait_for(lambda: est.governor.value >= 4, 120, "the decimation to rise")
    assert est.governor.degraded and est.governor.raised >= 2
    assert est.governor.value <= est.governor.top

    def degraded_status():
        return next((st for st in list(seen) if st.level in (S.WARN, S.ERROR)
                     and "degraded: one spectrum per" in st.message), None)

    st = wait_for(degraded_status, 90, "a 'degraded' status on /diagnostics")
    assert _values(st)["degraded"] == "True" and int(_values(st)["decimation in effect"]) >= 2
    # fewer spectra than states handled: the rate really is lower
    n_states = est.n
    assert 0 < len(spectra) < n_states
    # a late state's answer goes to a newer state (the plant would reject it as stale),
    # counted and reported; but the estimator never falls silent: one answer at least
    # per decimation in effect + max_decimation states (both <= max_decimation)
    answers, handled, top = est.cost.answers_total, est.n, est.governor.top
    assert est.deferred > 0
    assert "answers deferred to a newer state total" in _values(st)
    assert answers >= handled // (2 * top) - 1, (answers, handled, top)
