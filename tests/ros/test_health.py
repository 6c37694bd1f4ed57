"""The estimator's and the controller's /diagnostics levels follow what they
can observe (issue 24, "Health that tells the truth"; docs/nodes.md,
"Health"): WARN without input, ERROR when most answers are older than the
plant accepts, WARN on dropped inputs, OK when every answer is fresh; the
status is named ``<node>: <task>`` and stamped with wall time.

Launch-free: the node under test and a probe in one process, the probe
playing the plant (/clock and the node's input).  The answers' ages come
from the stamps the probe chooses, not from how fast the machine is: every
answer is fresh (its state is newer than the node's /clock) or late (its
state 100 s older), so each level holds at any speed.  Waits on the status
with deadlines; the first period of a node may be partial, so each test
waits for the first status of the expected level."""
from __future__ import annotations

import time

import pytest

from tests.ros.conftest import wait_for

CLOCK_S = 1000          # the plant time the probe's /clock says [s]
FEED_PERIOD_S = 0.01    # one input message per 10 ms of wall time


def _node_case(which: str):
    from mrdrive_common import contract
    from mrdrive_controller.controller_node import ControllerNode
    from mrdrive_controller.estimator_node import EstimatorNode
    from mrdrive_msgs.msg import DriveState, ExcitationSpectrum

    if which == "estimator":
        def state():
            return DriveState(sensor_names=["motor", "tool"], sensor_speeds=[150.0, 148.0])
        return (EstimatorNode, {}, state, contract.DRIVE_STATE, contract.STATE_QOS,
                "estimator: excitation spectra")

    def spectrum():   # mode passive answers without reading the lines
        return ExcitationSpectrum()
    return (ControllerNode, {"mode": "passive"}, spectrum, contract.EXCITATION_SPECTRUM,
            contract.SPECTRUM_QOS, "controller: damper commands")


def _start(graph, which: str, stamp_of=None):
    """The node with use_sim_time, a probe on /diagnostics and, when
    ``stamp_of`` is given, feeding the input: message i stamped
    ``stamp_of(i)`` [s] with /clock at CLOCK_S before each."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock

    from mrdrive_common import contract
    from mrdrive_common.diagnostics import DIAGNOSTICS, DIAGNOSTICS_QOS
    from mrdrive_common.messages import time_msg

    cls, params, make, topic, qos, name = _node_case(which)
    node = graph.add(cls, rig="nominal", use_sim_time=True, **params)
    probe = graph.probe()
    seen = []
    probe.create_subscription(DiagnosticArray, DIAGNOSTICS,
                              lambda arr: seen.extend((arr.header.stamp, st) for st in arr.status
                                                      if st.name == name), DIAGNOSTICS_QOS)
    if stamp_of is not None:
        clock = probe.create_publisher(Clock, contract.CLOCK, contract.CLOCK_QOS)
        pub = probe.create_publisher(make().__class__, topic, qos)
        sent = [0]

        def feed():
            clock.publish(Clock(clock=time_msg(CLOCK_S)))
            msg = make()
            msg.header.stamp = time_msg(stamp_of(sent[0]))
            msg.header.frame_id = "nominal"
            pub.publish(msg)
            sent[0] += 1

        probe.create_timer(FEED_PERIOD_S, feed)
    graph.start()
    return node, seen


def _first(seen, level, what: str, timeout: float = 60.0):
    """The first status of ``level`` (with its array's stamp), waiting for it."""
    def found():
        return next(((stamp, st) for stamp, st in list(seen) if st.level == level), None)

    return wait_for(found, timeout, what)


def _values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


@pytest.mark.parametrize("which", ["estimator", "controller"])
def test_without_input_the_status_is_warn_not_ok(graph, which):
    from diagnostic_msgs.msg import DiagnosticStatus as S

    t0 = time.time()
    _node, seen = _start(graph, which)
    stamp, st = _first(seen, S.WARN, "a WARN status without input")
    assert st.message.startswith("no ") and "in the last period" in st.message, st.message
    assert _values(st)["messages"] == "0" and st.hardware_id == "nominal"
    assert all(s.level != S.OK for _, s in seen), [(s.level, s.message) for _, s in seen]
    # stamped with wall time, not the node's (sim) time
    assert t0 - 1.0 <= stamp.sec + 1e-9 * stamp.nanosec <= time.time() + 1.0


@pytest.mark.parametrize("which", ["estimator", "controller"])
def test_fresh_answers_are_ok(graph, which):
    """States newer than the node's /clock: every answer's age is 0."""
    from diagnostic_msgs.msg import DiagnosticStatus as S

    _node, seen = _start(graph, which, stamp_of=lambda i: CLOCK_S + 1e-3 * i)
    _stamp, st = _first(seen, S.OK, "an OK status while fed fresh states")
    v = _values(st)
    assert st.message.startswith("running") and int(v["answers"]) > 0
    assert v["late answers"] == "0" and v["answer age measured"] == "True"
    assert all(s.level != S.ERROR for _, s in seen), [(s.level, s.message) for _, s in seen]


@pytest.mark.parametrize("which", ["estimator", "controller"])
def test_answers_too_old_for_the_plant_are_error(graph, which):
    """States 100 s older than the node's /clock: each answer is late, as the
    plant would reject it as stale (older than max_answer_age_s)."""
    from diagnostic_msgs.msg import DiagnosticStatus as S

    node, seen = _start(graph, which, stamp_of=lambda i: CLOCK_S - 100.0 + 1e-3 * i)
    _stamp, st = _first(seen, S.ERROR, "an ERROR status while every answer is late")
    v = _values(st)
    assert st.message.startswith("most answers late"), st.message
    assert int(v["late answers"]) > 0.5 * int(v["answers"])
    assert float(v["answer age max [s]"]) > float(v["max answer age [s]"])
    assert node.cost.late_total > 0


def test_dropped_states_make_the_estimator_warn(graph):
    """Every fifth state is 0.1 s older than the one before: dropped
    (counted), the others answered fresh."""
    from diagnostic_msgs.msg import DiagnosticStatus as S

    def stamp(i):
        return CLOCK_S + 1e-3 * i - (0.1 if i % 5 == 4 else 0.0)

    node, seen = _start(graph, "estimator", stamp_of=stamp)
    _stamp, st = _first(seen, S.WARN, "a WARN status while states are dropped")
    wait_for(lambda: any("repeated or older states" in s.message for _, s in seen), 60,
             "the WARN naming the dropped states")
    assert node.stale > 0
    assert int(_values(seen[-1][1])["repeated or older states total"]) > 0


@pytest.mark.parametrize("late,answers,level", [
    (0, 100, "OK"), (1, 100, "OK"), (2, 100, "WARN"), (50, 100, "WARN"), (51, 100, "ERROR"),
    (100, 100, "ERROR")])
def test_answer_level_thresholds(late, answers, level):
    """The late fractions: at most 1 % OK, above 1 % WARN, above 50 % ERROR."""
    from diagnostic_msgs.msg import DiagnosticStatus as S

    from mrdrive_common.diagnostics import answer_level

    got, message = answer_level(input_topic="drive_state", messages=answers, answers=answers,
                                late=late, age_measured=True, max_age_s=0.005)
    assert got == getattr(S, level), message
    # without sim time the ages are not measured: the late count plays no part
    got, message = answer_level(input_topic="drive_state", messages=answers, answers=answers,
                                late=late, age_measured=False, max_age_s=0.005)
    assert got == S.OK and "not measured" in message


def test_answer_level_without_input_answers_or_with_problems():
    from diagnostic_msgs.msg import DiagnosticStatus as S

    from mrdrive_common.diagnostics import answer_level

    common = dict(input_topic="drive_state", late=0, age_measured=True, max_age_s=0.005)
    assert answer_level(messages=0, answers=0, **common)[0] == S.WARN
    assert answer_level(messages=10, answers=0, **common)[0] == S.WARN
    level, message = answer_level(messages=10, answers=10, problems={"malformed spectra": 2,
                                                                     "other": 0}, **common)
    assert level == S.WARN and message == "2 malformed spectra"
    assert answer_level(messages=10, answers=10, problems={"x": 0}, **common)[0] == S.OK
