"""The generic driver with ``backend:=udp`` against the virtual rig,
launch-free (issue 20, item 4): start-up, a semi-active closed loop recorded
to MCAP (estimator, controller, recorder next to a rig: no /clock, no sim
time), a burst of lost frames, a rig crash that ends the driver's run with
the fail-safe and one clear error, and a restart.

The rig's end is docs/rig-protocol.md, the driver's docs/rig-driver.md.
Deadlines only, no timing thresholds.
"""
from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from tests.core.test_virtual_rig import Rig
from tests.ros.conftest import spin_until

ROOT = Path(__file__).resolve().parents[2]
#: cold start of a node graph on a loaded machine (numba kernels, discovery)
START_S = 900.0


def wait_for(predicate, timeout_s: float, what: str, procs=()):
    """Poll ``predicate`` until truthy; fail at the deadline or when one of
    ``procs`` exits meanwhile (with its log)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        dead = [m for m in procs if not m.alive()]
        if dead:
            pytest.fail(f"{dead[0].name} exited ({dead[0].proc.returncode}) while waiting "
                        f"for {what}:\n{dead[0].log_tail(40)}")
        if time.monotonic() > deadline:
            pytest.fail(f"{what}: not within {timeout_s:.0f} s")
        time.sleep(0.1)


def udp_driver(sup, port: int, *, duration_s: float = 0.0, link_timeout_s: float = 2.0,
               min_subscribers: int = 1, name: str = "driver"):
    """``ros2 run mrdrive_driver driver`` with the udp backend on ``port``."""
    return sup.start(name, "mrdrive_driver", "driver", ros_args=[
        "-p", "backend:=udp", "-p", f"backend.port:={port}",
        "-p", f"backend.link_timeout_s:={link_timeout_s}",
        "-p", "backend.connect_timeout_s:=60.0",
        "-p", f"duration_s:={duration_s}", "-p", f"min_subscribers:={min_subscribers}",
        "-p", f"start_timeout_s:={START_S}"])


def start_udp_graph(sup, port: int, mcap: Path, duration_s: float,
                    mode: str = "semi-active"):
    """Recorder, estimator, controller and the udp driver (the driver last);
    returns (driver, the others)."""
    config = {"rig_name": "nominal", "mode": mode, "time_mode": "realtime",
              "duration_s": duration_s, "model": "hybrid", "control_period_s": 1e-3,
              "command_every": 1, "backend": "udp"}
    others = [
        sup.start("recorder", "mrdrive_common", "recorder", ros_args=[
            "-p", f"output:={mcap}", "-p", "rig:=nominal",
            "-p", f"run_config:='{json.dumps(config)}'"]),
        sup.start("estimator", "mrdrive_controller", "estimator",
                  ros_args=["-p", "rig:=nominal"]),
        sup.start("controller", "mrdrive_controller", "controller",
                  ros_args=["-p", "rig:=nominal", "-p", f"mode:={mode}"]),
    ]
    return udp_driver(sup, port, duration_s=duration_s, min_subscribers=2), others


class Answerer:
    """The test as the controller: every DriveState answered with k = 0.5
    (passive); keeps the states' stamps [ns] and the driver's /diagnostics."""

    def __init__(self, node):
        from diagnostic_msgs.msg import DiagnosticArray

        from mrdrive_common import contract
        from mrdrive_msgs.msg import DamperCommand, DriveState

        self.node, self.stamps, self.frames, self.diag = node, [], set(), {}
        self._cmd = DamperCommand
        self.pub = node.create_publisher(DamperCommand, contract.DAMPER_COMMAND,
                                         contract.COMMAND_QOS)
        self._subscribe = lambda: [
            node.create_subscription(DriveState, contract.DRIVE_STATE, self.on_state,
                                     contract.STATE_SUB_QOS),
            node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diag, 10)]
        self.subs = self._subscribe()

    def renew(self) -> None:
        """New subscriptions, so that what a dead driver sent and was not
        spun yet is not taken for the next driver's."""
        for sub in self.subs:
            self.node.destroy_subscription(sub)
        self.stamps, self.frames, self.diag = [], set(), {}
        self.subs = self._subscribe()

    def on_state(self, msg):
        self.stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        self.frames.add(msg.header.frame_id)
        answer = self._cmd()
        answer.state_stamp = msg.header.stamp
        answer.damper_names = list(msg.damper_names)
        answer.k = [0.5] * len(msg.damper_names)
        answer.mode = "passive"
        self.pub.publish(answer)

    def on_diag(self, msg):
        for status in msg.status:
            if "driver" in status.name:
                self.diag = {kv.key: kv.value for kv in status.values}

    def spin_for_states(self, n: int, what: str, driver):
        want = len(self.stamps) + n

        def enough():
            if not driver.alive():
                pytest.fail(f"the driver exited ({driver.proc.returncode}) while waiting for "
                            f"{what}:\n{driver.log_tail(40)}")
            return len(self.stamps) >= want
        spin_until(self.node, enough, START_S, what)


def test_semi_active_closed_loop_recorded(supervisor, tmp_path):
    """Start-up and a 2 s semi-active closed loop: the driver says what it
    talks to, reaches its duration and exits 0; the recording holds states
    of rig 'nominal' (stamps on the rig's 1 ms grid) with the torque meters
    as segments and semi-active commands answering them; `mrdrive report`
    runs on it."""
    from mrdrive_core.io import runlog

    rig = Rig(tmp_path)
    try:
        mcap = tmp_path / "nominal_semi-active_udp.mcap"
        driver, others = start_udp_graph(supervisor, rig.port, mcap, 2.0)
        wait_for(lambda: not driver.alive(), START_S, "the driver's 2 s run", procs=others)
        log = driver.log_tail(400)
        assert driver.proc.returncode == 0, log
        assert f"udp link to the rig at 127.0.0.1:{rig.port} (protocol v1" in log, log
        assert "realtime" in log and "reached duration 2.0 s" in log, log
        for m in reversed(others):
            assert supervisor.stop(m, timeout=30.0) == 0, m.log_tail(40)
    finally:
        assert rig.stop() == 0
    states = runlog.read_run(mcap)
    assert states.segment_names == ("coupling_1", "coupling_2")   # the torque meters
    # realtime: how many of the 2000 periods were published depends on the
    # machine's speed (the rest are skipped, counted); what holds at any speed
    # is a run of states on the rig's grid
    assert len(states) >= 2
    steps = np.diff(states.t)
    assert np.all(steps > 0)
    assert np.allclose(steps / 1e-3, np.round(steps / 1e-3), atol=1e-6)   # the rig's grid
    assert np.all(np.isfinite(states.sensor_speeds))
    assert np.all(np.isfinite(states.segment_torques))
    assert len(states.command_k) > 0 and set(states.command_modes) == {"semi-active"}
    out = subprocess.run([str(ROOT / "scripts" / "mrdrive"), "report", str(mcap),
                          "--out", str(tmp_path / "report")], capture_output=True, text=True,
                         timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]


def test_a_burst_of_lost_frames_is_counted_and_the_run_goes_on(supervisor, rclpy_node,
                                                               tmp_path):
    """200 MEASUREMENTs dropped by the rig (SIGUSR1): the driver keeps
    running, its states jump the gap on the rig's clock, and /diagnostics
    counts the frames lost."""
    rig = Rig(tmp_path, "--drop-burst", "200")
    try:
        answer = Answerer(rclpy_node)
        driver = udp_driver(supervisor, rig.port, link_timeout_s=5.0)
        answer.spin_for_states(200, "200 states before the burst", driver)
        assert answer.frames == {"nominal"}
        rig.signal(signal.SIGUSR1)
        before = len(answer.stamps)
        answer.spin_for_states(500, "500 states after the burst", driver)

        def lost() -> int:
            return int(answer.diag.get("device lost", "0"))
        spin_until(rclpy_node, lambda: lost() >= 200, 120, "the lost frames on /diagnostics")
        steps = np.diff(answer.stamps[before - 1:])
        assert steps.max() >= 200 * 1_000_000       # the gap, on the rig's clock
        assert np.all(np.diff(answer.stamps) > 0)
        assert int(answer.diag["device bad"]) == 0
        assert supervisor.stop(driver, timeout=30.0) == 0, driver.log_tail(40)
    finally:
        assert rig.stop() == 0


def test_rig_crash_gives_the_fail_safe_and_one_error_then_a_restart_runs(
        supervisor, rclpy_node, tmp_path):
    """The rig killed mid-run: the driver ends its run with exit 1 and one
    line saying the link is lost and the dampers are in their off state.
    A new rig on the same port and a new driver run again."""
    rig = Rig(tmp_path)
    answer = Answerer(rclpy_node)
    try:
        driver = udp_driver(supervisor, rig.port, link_timeout_s=1.0)
        answer.spin_for_states(100, "the driver running", driver)
        rig.proc.send_signal(signal.SIGKILL)
        rig.proc.wait(timeout=60)
        wait_for(lambda: not driver.alive(), 120.0, "the driver's end after the crash")
        assert driver.proc.returncode == 1
        log = driver.log_tail(400)
        errors = [ln for ln in log.splitlines() if "device error:" in ln]
        assert len(errors) == 1, log
        assert "link lost" in errors[0] and "off state" in errors[0], errors[0]
        assert "Traceback" not in log, log
    finally:
        rig.stop()
    answer.renew()
    again = Rig(tmp_path, port=rig.port)
    try:
        driver2 = udp_driver(supervisor, again.port, name="driver2")
        answer.spin_for_states(100, "states after the restart", driver2)
        assert "motor on" in driver2.log_tail(400), driver2.log_tail(40)
        assert answer.frames == {"nominal"} and np.all(np.diff(answer.stamps) > 0)
        assert supervisor.stop(driver2, timeout=30.0) == 0, driver2.log_tail(40)
    finally:
        assert again.stop() == 0
