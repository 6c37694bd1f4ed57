"""SCHED_FIFO by default (mrdrive_common.scheduling, issue 24 "The defaults a
user gets"): which nodes ask for which priority, that ``off`` turns it off,
that a refusal is one warning line and leaves the process SCHED_OTHER, and
that a permitted request covers every thread of the process (also one
started later).  The permitted case runs in a child process, so that this
test process stays SCHED_OTHER."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from mrdrive_common import scheduling as sch


class FakeNode:
    """What apply_scheduling reads of a node: its name, its wish, its logger."""

    def __init__(self, name: str, realtime: bool = True):
        self.name, self.wants_realtime_scheduling = name, realtime
        self.lines = []

    def get_name(self) -> str:
        return self.name

    def get_logger(self):
        node = self

        class Log:
            def info(self, text):
                node.lines.append(("info", text))

            def warning(self, text):
                node.lines.append(("warning", text))
        return Log()


def test_unset_gives_the_default_priorities_of_the_loops_nodes():
    table, default = sch.priorities({})
    assert default and table == sch.DEFAULT_PRIORITIES
    # one priority for the whole loop: no node of it preempts another, so none
    # of them is the one left without CPU (docs/performance.md)
    assert set(table) >= {"plant", "driver", "estimator", "controller", "recorder"}
    assert len(set(table.values())) == 1 and 1 <= table["plant"] <= 99
    assert "viewer" not in table and "replayer" not in table


@pytest.mark.parametrize("text", ["off", "OFF", "0", "", "none"])
def test_off_asks_for_nothing(text):
    assert sch.priorities({sch.SCHED_ENV: text}) == ({}, False)
    assert sch.wanted_priority([FakeNode("plant")], {sch.SCHED_ENV: text}) == (None, False)


def test_a_given_list_names_exactly_its_nodes():
    env = {sch.SCHED_ENV: "plant=30, recorder=5"}
    assert sch.priorities(env) == ({"plant": 30, "recorder": 5}, False)
    assert sch.wanted_priority([FakeNode("estimator")], env) == (None, False)
    # a named node gets its priority in lockstep too: the user asked for it
    assert sch.wanted_priority([FakeNode("plant", realtime=False)], env) == (30, False)


@pytest.mark.parametrize("text", ["plant", "plant=0", "plant=100", "plant=x", "=5"])
def test_a_bad_entry_is_named(text):
    with pytest.raises(ValueError, match=sch.SCHED_ENV):
        sch.priorities({sch.SCHED_ENV: text})


def test_the_default_skips_a_lockstep_plant_and_a_process_takes_its_highest():
    assert sch.wanted_priority([FakeNode("plant", realtime=False)], {}) == (None, True)
    assert sch.wanted_priority([FakeNode("estimator"), FakeNode("controller")], {}) == (
        sch.DEFAULT_PRIORITIES["estimator"], True)
    # a process of two nodes (estimator_controller, a combined graph) takes the higher
    env = {sch.SCHED_ENV: "plant=30,estimator=10"}
    assert sch.wanted_priority([FakeNode("plant"), FakeNode("estimator")], env)[0] == 30
    assert sch.wanted_priority([FakeNode("estimator"), FakeNode("plant")], env)[0] == 30


def test_a_refusal_is_one_warning_and_leaves_the_policy(monkeypatch):
    def refuse(tid, policy, param):
        if policy == os.SCHED_FIFO:
            raise PermissionError(1, "Operation not permitted")
    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    node = FakeNode("plant")
    sch.apply_scheduling([node], {})
    assert len(node.lines) == 1
    level, text = node.lines[0]
    assert level == "warning"
    assert "not permitted" in text and f"{sch.SCHED_ENV}=off" in text


def test_a_bad_variable_is_one_warning_not_an_error():
    node = FakeNode("plant")
    sch.apply_scheduling([node], {sch.SCHED_ENV: "plant=fast"})
    assert [lv for lv, _ in node.lines] == ["warning"]


CHILD = r"""
import json, os, threading, time
from mrdrive_common import scheduling as sch
from tests.ros.test_scheduling import FakeNode

stop = threading.Event()
before = threading.Thread(target=stop.wait)
before.start()
node = FakeNode("plant")
sch.apply_scheduling([node], {})
after = threading.Thread(target=stop.wait)   # created after: inherits the policy
after.start()
time.sleep(0.05)
policies = {t: os.sched_getscheduler(int(t)) for t in os.listdir("/proc/self/task")}
stop.set()
print(json.dumps({"lines": node.lines, "policies": list(policies.values()),
                  "fifo": os.SCHED_FIFO}))
"""


def test_a_permitted_request_covers_every_thread():
    try:   # probe in a child: may this user use SCHED_FIFO at all?
        subprocess.run([sys.executable, "-c", "import os; os.sched_setscheduler(0, "
                        "os.SCHED_FIFO, os.sched_param(20))"], check=True,
                       capture_output=True, timeout=60)
    except subprocess.CalledProcessError:
        pytest.skip("SCHED_FIFO not permitted here (the refusal is tested above)")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                         timeout=120, cwd=root, env={**os.environ, "PYTHONPATH": os.pathsep.join(
                             [root, os.environ.get("PYTHONPATH", "")])}, check=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert [lv for lv, _ in res["lines"]] == ["info"]
    assert len(res["policies"]) >= 3   # main, the one before, the one after
    assert set(res["policies"]) == {res["fifo"]}


@pytest.mark.parametrize("flag,expected", [(True, 20), (False, None)])
def test_the_estimator_takes_the_default_only_with_realtime_scheduling(domain_id, flag,
                                                                         expected):
    """An estimator with ``realtime_scheduling`` false (a graph in mode
    receding, whose controller does not read the spectra) asks for no
    SCHED_FIFO priority; with the default it asks for the loop's."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from mrdrive_controller.estimator_node import EstimatorNode

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = EstimatorNode(context=ctx, parameter_overrides=[
            Parameter("realtime_scheduling", value=flag)])
        try:
            assert node.wants_realtime_scheduling is flag
            assert sch.wanted_priority([node], {}) == (expected, True)
        finally:
            node.destroy_node()
    finally:
        ctx.try_shutdown()


def test_a_graph_in_mode_receding_runs_its_estimator_without_the_default():
    from mrdrive_launch.graph import estimator_defaults

    assert estimator_defaults("receding") == {"realtime_scheduling": False}
    assert estimator_defaults("receding", {"realtime_scheduling": True}) == {
        "realtime_scheduling": True}
    for mode in ("semi-active", "feedback", "passive", "plugin", "off"):
        assert estimator_defaults(mode, {"decimation": 2}) == {"decimation": 2}
