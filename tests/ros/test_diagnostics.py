"""Health while running: /diagnostics, and the plant's statistics at every stop
(issue 14, items 4).  Launch-free; every test on a domain of its own."""
from __future__ import annotations

import math
import signal
import time

import pytest

from tests.ros.conftest import statistics_lines, wait_for

PLANT_KEYS = ("plant time [s]", "states published", "skipped states", "skipped fraction [1]",
              "skipped states total", "loop latency p50 [s]", "loop latency p99 [s]",
              "fail-safe trips total", "rejected commands (invalid) total",
              "rejected commands (stale) total", "real-time factor [1]")
#: the estimator's and the controller's status names (diagnostic_updater's "node: task")
ESTIMATOR, CONTROLLER = "estimator: excitation spectra", "controller: damper commands"
COST_KEYS = ("messages", "messages total", "callback mean [s]", "callback p99 [s]",
             "process cpu per message [s]")


def _values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def test_plant_estimator_controller_report_on_diagnostics(graph):
    """A realtime run: the plant's status (skips, latency, trips, rejections,
    real-time factor) and the estimator's and controller's per-message cost
    appear on /diagnostics once a second, with sane values."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    from mrdrive_common.diagnostics import DIAGNOSTICS, DIAGNOSTICS_QOS
    from mrdrive_controller.controller_node import ControllerNode
    from mrdrive_controller.estimator_node import EstimatorNode
    from mrdrive_sim.plant_node import PlantNode

    graph.add(EstimatorNode, rig="nominal")
    graph.add(ControllerNode, rig="nominal", mode="passive")
    probe = graph.probe()
    seen: dict[str, list] = {}

    def on_diag(arr: DiagnosticArray):
        for st in arr.status:
            seen.setdefault(st.name, []).append(st)

    probe.create_subscription(DiagnosticArray, DIAGNOSTICS, on_diag, DIAGNOSTICS_QOS)
    # every answer counts, however late (a loaded machine answers after more
    # than 5 periods): the latency figures then exist at any speed
    plant = graph.add(PlantNode, rig="nominal", time_mode="realtime", control_period_s=5e-3,
                      min_subscribers=1, discovery_s=0.5, diagnostics_period_s=0.5,
                      max_command_age_periods=1e6, command_timeout_s=600.0)
    graph.start()

    def running_reports():
        return [s for s in seen.get("plant: rig", [])
                if _values(s).get("active") == "True" and float(_values(s)["plant time [s]"]) > 0]

    wait_for(lambda: len(running_reports()) >= 3, 90, "three plant reports while running")
    wait_for(lambda: len(seen.get(ESTIMATOR, [])) >= 2 and len(seen.get(CONTROLLER, [])) >= 2,
             30, "the estimator's and the controller's reports")
    # a report of a period with answered states
    wait_for(lambda: any(int(_values(s)["answered states"]) > 0 for s in running_reports()),
             120, "a plant report with answered states")
    last = [s for s in running_reports() if int(_values(s)["answered states"]) > 0][-1]
    assert last.hardware_id == "nominal"
    # ERROR only while stuck in fail-safe (no valid command over a period: a loaded machine)
    assert last.level in (DiagnosticStatus.OK, DiagnosticStatus.WARN) or \
        (last.level == DiagnosticStatus.ERROR and "fail-safe" in last.message), last.message
    v = _values(last)
    assert set(PLANT_KEYS) <= set(v), sorted(v)
    assert int(v["states published"]) > 0 and int(v["skipped states"]) >= 0
    assert 0.0 <= float(v["skipped fraction [1]"]) <= 1.0
    assert int(v["skipped states total"]) <= plant.counts["overruns"]
    p50, p99 = float(v["loop latency p50 [s]"]), float(v["loop latency p99 [s]"])
    if int(v["answered states"]):   # on a loaded machine a period may have no fresh answer
        assert 0.0 < p50 <= p99 < 60.0
    else:
        assert math.isnan(p50) and math.isnan(p99)
    assert int(v["fail-safe trips total"]) >= 0
    assert int(v["rejected commands (invalid) total"]) == 0
    assert int(v["rejected commands (stale) total"]) >= 0
    rtf = float(v["real-time factor [1]"])
    assert math.isfinite(rtf) and rtf > 0.0  # realtime: paced to the wall clock
    times = [float(_values(s)["plant time [s]"]) for s in running_reports()]
    assert times == sorted(times)
    for name in (ESTIMATOR, CONTROLLER):
        c = _values(seen[name][-1])
        assert set(COST_KEYS) <= set(c), (name, sorted(c))
        assert int(c["messages total"]) > 0
        assert float(c["callback mean [s]"]) >= 0.0 and float(c["callback p99 [s]"]) >= 0.0


def _statistics(text: str, what: str) -> dict:
    found = statistics_lines(text, "plant", what)
    assert len(found) == 1, text[-3000:]
    return found[0]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_plant_prints_statistics_when_stopped_by_a_signal(warm, domain_id, tmp_path, sig):
    log = tmp_path / "plant.log"
    proc = warm.start("plant", ["-p", "time_mode:=realtime", "-p", "min_subscribers:=0",
                                "-p", "discovery_s:=0.3", "-p", "start_timeout_s:=0.0"],
                      log, env={"ROS_DOMAIN_ID": str(domain_id)})
    wait_for(lambda: "motor on" in log.read_text(), 90, "the motor start")
    time.sleep(0.3)   # let it run a moment; nothing below depends on how far it got
    proc.signal(sig)
    assert proc.wait(20) == 0
    st = _statistics(log.read_text(), signal.Signals(sig).name)
    # the t = 0 state is published with "motor on"; a loaded machine may not
    # have stepped before the signal, so t_s >= 0 (not > 0)
    assert st["published"] > 0 and st["t_s"] >= 0.0 and st["time_mode"] == "realtime"
    assert st["latency_n"] == 0  # nobody answered


def test_plant_prints_statistics_when_the_duration_is_reached(warm, domain_id, tmp_path):
    log = tmp_path / "plant.log"
    proc = warm.start("plant", ["-p", "min_subscribers:=0", "-p", "discovery_s:=0.3",
                                "-p", "start_timeout_s:=0.0", "-p", "lockstep_timeout_s:=0.001",
                                "-p", "duration_s:=0.01"],
                      log, env={"ROS_DOMAIN_ID": str(domain_id)})
    assert proc.wait(90) == 0
    st = _statistics(log.read_text(), "duration reached")
    assert st["steps"] == 10 and st["published"] == 11 and st["lockstep_timeouts"] == 10
    assert "statistics" not in log.read_text().split("duration reached) statistics")[1]
