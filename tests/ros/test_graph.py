"""Launch-free integration tests of the node graph (node-graph issue, item 8).

Every test has its own ROS_DOMAIN_ID, waits with deadlines and leaves no
process behind (the supervisor fixture stops what it started).
"""
from __future__ import annotations

import math
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from tests.ros.conftest import assert_recording_equals_batch, wait_for
from tests.timing import deadline

DURATION = 0.8  # s of simulated start-up per closed-loop run


def _rms_percent(seg, seg_off):
    return 100.0 * np.sqrt(np.mean(seg ** 2)) / np.sqrt(np.mean(seg_off ** 2))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Off and semi-active lockstep runs of the installed graph (one domain each)."""
    from mrdrive_launch.graph import run_graph

    from tests.ros.conftest import claim_test_domain

    out = tmp_path_factory.mktemp("graph")
    runs = {}
    for mode, name in (("off", None), ("semi-active", None), ("semi-active", "again")):
        with claim_test_domain() as claim:
            runs[mode if name is None else f"{mode} {name}"] = run_graph(
                "nominal", mode, DURATION, out, domain_id=claim.domain_id, name=name)
    return runs


def test_graph_runs_cleanly_and_records_complete_mcap(recorded):
    from mrdrive_core.io import mcaplog
    from mrdrive_core.io.runlog import read_run

    for key, run in recorded.items():
        mode = run.mode
        assert mcaplog.is_complete(run.mcap), "SIGINT must close the MCAP cleanly"
        log = read_run(run.mcap)
        n = int(round(DURATION / 1e-3)) + 1
        assert len(log.t) == n, (mode, len(log.t))
        assert np.allclose(np.diff(log.t), 1e-3, atol=1e-9)
        assert len(log.command_k) == n  # lockstep: one command answered every state
        np.testing.assert_allclose(log.command_state_t, log.t, atol=1e-9)
        assert set(log.command_modes) == {mode}
        meta = log.metadata
        assert meta["mode"] == mode and "rig_yaml" in meta and meta["software"].startswith("mrdrive")
        # the installed executables stopped by SIGINT: nothing of an unclean shutdown
        from tests.ros.test_shutdown import FORBIDDEN

        for f in sorted(run.log_dir.glob("*.log")):
            text = f.read_text(errors="replace")
            assert not [s for s in FORBIDDEN if s in text], (f.name, text[-1500:])


def test_lockstep_commands_are_bit_identical(recorded):
    """The same inputs in lockstep give bit-identical recorded commands."""
    from mrdrive_core.io.runlog import read_run

    a = read_run(recorded["semi-active"].mcap)
    b = read_run(recorded["semi-active again"].mcap)
    assert np.array_equal(a.command_state_t, b.command_state_t)
    assert np.array_equal(a.command_k, b.command_k)
    assert np.array_equal(a.segment_torques, b.segment_torques)


def test_report_from_recordings(recorded, tmp_path):
    """`mrdrive report` builds the tables and figures from the recordings alone."""
    from mrdrive_core.experiments.report import build_report

    path = build_report([recorded["off"].mcap, recorded["semi-active"].mcap], tmp_path).path
    text = path.read_text()
    for heading in ("## Natural frequencies", "## Motor figures", "## Vibration reduction",
                    "## Frequency response functions", "## Fatigue durability"):
        assert heading in text
    figs = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    for stem in ("fig3_", "fig4_", "fig5_", "fig6_", "fig7_", "fig8_", "fatigue_"):
        assert any(f.startswith(stem) for f in figs), (stem, figs)
    for f in figs:
        assert f"figures/{f}" in text


def test_closed_loop_matches_batch_compare(recorded):
    """Lockstep through DDS = the batch core, bit for bit: the same states,
    the same commands, hence the same RMS reduction."""
    from mrdrive_core.control.controllers import control_setup
    from mrdrive_core.experiments import closed_loop
    from mrdrive_core.io.channels import stamp_ns, stamp_time
    from mrdrive_core.io.runlog import read_run

    logs = {m: read_run(r.mcap) for m, r in recorded.items()}
    ros_pct = _rms_percent(logs["semi-active"].segment_torques, logs["off"].segment_torques)
    from mrdrive_core.model.rig import load_rig

    rig = load_rig("nominal")
    setup = control_setup(rig)
    batch, ctrls = {}, {}
    for mode in ("off", "semi-active"):
        batch[mode], ctrls[mode] = closed_loop.run_mode(rig, mode, duration_s=DURATION,
                                                        setup=setup, output_rate_hz=1000.0)
    batch_pct = _rms_percent(batch["semi-active"].segment_torques,
                             batch["off"].segment_torques)
    assert ros_pct == batch_pct
    for mode in ("off", "semi-active"):
        a, b = logs[mode], batch[mode]
        assert a.data.shape == b.data.shape
        # time travels as integer nanoseconds
        assert np.array_equal(a.t, [stamp_time(stamp_ns(t)) for t in b.t])
        for ch in ("sensor_speeds", "ring_speeds", "segment_torques", "motor_torque",
                   "retarding_torque", "damper_torques", "k_effective"):
            assert np.array_equal(getattr(a, ch), getattr(b, ch)), (mode, ch)
    # the commands: the batch controller's log is the recorded DamperCommands
    k_batch = np.array([k for _, k, _ in ctrls["semi-active"].log])
    rec = logs["semi-active"]
    assert np.array_equal(rec.command_k[:len(k_batch)], k_batch)


@pytest.fixture(scope="module", params=["nominal", "reverse"])
def recorded_feedback(request, tmp_path_factory):
    """A lockstep run of the installed graph in mode feedback (its own domain);
    nominal runs law "tuned", reverse law "spectral" (eq. 9 inside)."""
    from mrdrive_launch.graph import run_graph

    from tests.ros.conftest import claim_test_domain

    with claim_test_domain() as claim:
        return run_graph(request.param, "feedback", DURATION,
                         tmp_path_factory.mktemp("feedback"), domain_id=claim.domain_id)


def test_feedback_closed_loop_matches_batch(recorded_feedback):
    """Mode feedback: the controller answers every drive_state from its speeds;
    lockstep through DDS = the batch core's feedback run, bit for bit (states,
    commands, hence the paper's measure)."""
    from mrdrive_core.experiments import closed_loop
    from mrdrive_core.io.runlog import read_run

    log = read_run(recorded_feedback.mcap)
    from mrdrive_core.model.rig import load_rig

    batch, ctrl = closed_loop.run_mode(load_rig(recorded_feedback.rig), "feedback",
                                       duration_s=DURATION,
                                       output_rate_hz=1000.0)
    assert set(log.command_modes) == {"feedback"}
    assert_recording_equals_batch(log, batch, ctrl)


@pytest.mark.parametrize("every,combined", [(5, False), (1, True)])
def test_decimated_or_combined_lockstep_matches_batch(tmp_path, every, combined):
    """One command per 5 states (plant command_every = estimator decimation
    = 5), or estimator and controller in one process: the lockstep graph
    still equals the batch core run with the same decimation, bit for bit,
    and the plant waited for every N-th state only."""
    from mrdrive_launch.graph import run_graph
    from mrdrive_core.control.controllers import control_setup
    from mrdrive_core.experiments import closed_loop
    from mrdrive_core.io.runlog import read_run

    from tests.ros.conftest import claim_test_domain

    duration = 0.3
    with claim_test_domain() as claim:
        run = run_graph("nominal", "semi-active", duration, tmp_path, domain_id=claim.domain_id,
                        command_every=every, combined=combined)
    log = read_run(run.mcap)
    from mrdrive_core.model.rig import load_rig

    rig = load_rig("nominal")
    batch, ctrl = closed_loop.run_mode(rig, "semi-active", duration_s=duration,
                                       setup=control_setup(rig), output_rate_hz=1000.0,
                                       command_every=every)
    n = int(round(duration / 1e-3)) + 1
    assert len(log.t) == n and len(log.command_k) == (n - 1) // every + 1
    np.testing.assert_allclose(log.command_state_t, log.t[::every], atol=1e-9)
    for ch in ("sensor_speeds", "ring_speeds", "segment_torques", "k_effective"):
        assert np.array_equal(getattr(log, ch), getattr(batch, ch)), ch
    k_batch = np.array([k for _, k, _ in ctrl.log])
    assert np.array_equal(log.command_k[:len(k_batch)], k_batch)


def test_in_process_graph_and_mode_switch(graph):
    """The whole graph in one process; the controller's mode changes while running."""
    from rclpy.parameter import Parameter

    from mrdrive_controller.controller_node import ControllerNode
    from mrdrive_controller.estimator_node import EstimatorNode
    from mrdrive_msgs.msg import DamperCommand, DriveState, ExcitationSpectrum
    from mrdrive_common import contract
    from mrdrive_sim.plant_node import PlantNode

    graph.add(EstimatorNode, rig="nominal")
    ctrl = graph.add(ControllerNode, rig="nominal", mode="semi-active")
    probe = graph.probe()
    cmds, frames = [], set()
    probe.create_subscription(DamperCommand, contract.DAMPER_COMMAND, cmds.append,
                              contract.COMMAND_QOS)
    for msg_type, topic, qos in ((DriveState, contract.DRIVE_STATE, contract.STATE_SUB_QOS),
                                 (ExcitationSpectrum, contract.EXCITATION_SPECTRUM,
                                  contract.SPECTRUM_QOS)):
        probe.create_subscription(msg_type, topic,
                                  lambda m, t=topic: frames.add((t, m.header.frame_id)), qos)
    # lockstep_timeout_s at its maximum: no answer is too slow for it at any
    # speed, so "no lockstep timeout" below means every state was answered
    plant = graph.add(PlantNode, rig="nominal", duration_s=0.6, exit_when_done=False,
                      min_subscribers=1, lockstep_timeout_s=600.0)
    graph.start()
    wait_for(lambda: plant.plant.t > 0.3, 60, "the plant to pass t = 0.3 s")
    ctrl.set_parameters([Parameter("mode", value="passive")])
    switched_at = plant.plant.t
    wait_for(lambda: plant.done, 60, "the plant to reach 0.6 s")
    wait_for(lambda: len(cmds) >= 601, 10, "all commands")
    modes = [c.mode for c in cmds]
    assert modes[0] == "semi-active" and modes[-1] == "passive"
    first_passive = modes.index("passive")
    assert all(m == "semi-active" for m in modes[:first_passive])
    assert all(m == "passive" for m in modes[first_passive:])
    t_switch = cmds[first_passive].state_stamp.sec + 1e-9 * cmds[first_passive].state_stamp.nanosec
    assert abs(t_switch - switched_at) < 0.05
    k_passive = ctrl.setup.passive.k
    assert all(np.allclose(c.k, k_passive) for c in cmds[first_passive:])
    assert plant.counts["lockstep_timeouts"] == 0
    # one frame_id convention: the rig name in every header
    assert {c.header.frame_id for c in cmds} == {"nominal"}
    assert frames == {(contract.DRIVE_STATE, "nominal"),
                      (contract.EXCITATION_SPECTRUM, "nominal")}


def _cmd(k, names=("damper_1", "damper_2"), mode="semi-active", state=None):
    """A command; answering ``state`` (its stamp), else stamped 0."""
    from mrdrive_msgs.msg import DamperCommand

    c = DamperCommand()
    if state is not None:
        c.state_stamp = state.header.stamp
    c.k = [float(v) for v in k]
    c.damper_names = list(names)
    c.mode = mode
    return c


def test_bad_commands_rejected_and_fail_safe(graph):
    """NaN/inf/negative/over-range/wrong-count commands are rejected; silence -> fail-safe."""
    from rclpy.parameter import Parameter

    from mrdrive_msgs.msg import DamperCommand, DriveState
    from mrdrive_common import contract
    from mrdrive_sim.plant_node import PlantNode

    probe = graph.probe()
    pub = probe.create_publisher(DamperCommand, contract.DAMPER_COMMAND, contract.COMMAND_QOS)
    states = []
    probe.create_subscription(DriveState, contract.DRIVE_STATE, states.append, contract.STATE_QOS)
    # (staleness is not tested here: tests/ros/test_stale_commands.py)
    # lockstep, advancing after 10 ms without an answer: time goes on without
    # commands, one period per step at any speed (a realtime plant slower than
    # real time makes few ticks, each a catch-up of seconds on a loaded
    # machine, and counts one period of each towards the time-out: its own
    # stall is excused).  No time-out while the commands are judged (this
    # process may not answer for seconds); once they are, a short one
    plant = graph.add(PlantNode, rig="nominal", lockstep_timeout_s=0.01,
                      command_timeout_s=1e6, min_subscribers=1, max_command_age_periods=1e5)
    graph.start()
    wait_for(lambda: states, 60, "the first state")
    k_max = plant.check.k_max
    good = [1.0, 1.5]
    # valid commands answer the latest state (an older one would be stale)
    wait_for(lambda: (pub.publish(_cmd(good, state=states[-1]))
                      or plant.counts["valid"] > 3), 20, "valid commands to arrive")
    bad = [[math.nan, 1.0], [math.inf, 1.0], [-0.1, 1.0], [k_max[0] * 2, 1.0], [1.0],
           [1.0, 1.0, 1.0]]
    before = plant.counts["rejected"]
    for k in bad:
        pub.publish(_cmd(k, names=() if len(k) != 2 else ("damper_1", "damper_2")))
    pub.publish(_cmd([1.0, 1.0], names=("a", "b")))
    wait_for(lambda: plant.counts["rejected"] - before >= len(bad) + 1, 20, "rejections")
    assert plant.k_cmd.tolist() == good and not plant.failsafe
    # keep commanding until k_effective follows, then stop: fail-safe after the timeout
    wait_for(lambda: (pub.publish(_cmd(good, state=states[-1])) or
                      (states and np.allclose(states[-1].k_effective, good, rtol=0.05))),
             30, "k_effective to follow the command")
    assert not plant.failsafe
    assert plant.set_parameters([Parameter("command_timeout_s", value=0.005)])[0].successful
    wait_for(lambda: plant.failsafe, 30, "the fail-safe after command_timeout_s")
    k_min = plant.k_min
    wait_for(lambda: np.allclose(states[-1].k_effective, k_min, rtol=0.05), 30,
             "k_effective to reach the fail-safe k_min")
    for s in states:
        assert all(math.isfinite(v) for v in s.sensor_speeds)


def test_estimator_and_controller_survive_absurd_speeds(graph):
    from mrdrive_controller.controller_node import ControllerNode
    from mrdrive_controller.estimator_node import EstimatorNode
    from mrdrive_msgs.msg import DamperCommand, DriveState, ExcitationSpectrum
    from mrdrive_common import contract

    graph.add(EstimatorNode, rig="nominal")
    ctrl = graph.add(ControllerNode, rig="nominal", mode="semi-active")
    probe = graph.probe()
    pub = probe.create_publisher(DriveState, contract.DRIVE_STATE, contract.STATE_QOS)
    spectra, cmds = [], []
    probe.create_subscription(ExcitationSpectrum, contract.EXCITATION_SPECTRUM, spectra.append,
                              contract.SPECTRUM_QOS)
    probe.create_subscription(DamperCommand, contract.DAMPER_COMMAND, cmds.append,
                              contract.COMMAND_QOS)
    graph.start()
    wait_for(lambda: pub.get_subscription_count() >= 1, 30, "the estimator to subscribe")
    cases = [0.0, -50.0, math.nan, math.inf, -math.inf, 1e12, -1e300, 150.0]
    for i, v in enumerate(cases * 3):
        m = DriveState()
        m.header.stamp.sec, m.header.stamp.nanosec = 0, (i + 1) * 1_000_000
        m.sensor_names = ["motor", "tool"]
        m.sensor_speeds = [v, v]
        pub.publish(m)
        time.sleep(0.002)  # pace the best-effort stream a little
    wait_for(lambda: len(cmds) >= len(cases) * 2, 30, "commands for the absurd states")
    for s in spectra:
        for arr in (s.frequencies, s.electric_torque_spectrum, s.retarding_torque_spectrum):
            assert all(math.isfinite(x) for x in arr)
        assert math.isfinite(s.slip)
    lo, hi = ctrl.setup.k_min, ctrl.setup.k_max
    for c in cmds:
        k = np.asarray(c.k)
        assert np.all(np.isfinite(k)) and np.all(k >= lo) and np.all(k <= hi)


@pytest.mark.parametrize("pkg,exe,bad,needle", [
    ("mrdrive_sim", "plant", "model:=bogus", "model"),
    ("mrdrive_sim", "plant", "control_period_s:=-1.0", "control_period_s"),
    ("mrdrive_sim", "plant", "rig:=/nonexistent/rig.yaml", "rig"),
    ("mrdrive_sim", "plant", "use_sim_time:=true", "use_sim_time"),  # the plant is the clock
    ("mrdrive_controller", "controller", "mode:=fast", "mode"),
    ("mrdrive_common", "recorder", "output:=''", "output"),
])
def test_invalid_start_up_configuration_exits_nonzero(ros_env, pkg, exe, bad, needle):
    """Exit code 2; one ERROR line through the node's logger naming the parameter."""
    import re
    import subprocess

    from mrdrive_launch.supervisor import executable_path

    out = subprocess.run([str(executable_path(pkg, exe)), "--ros-args", "-p", bad],
                         env=ros_env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr[-2000:]
    lines = [line for line in out.stderr.splitlines() if "invalid configuration" in line]
    assert len(lines) == 1, out.stderr[-2000:]
    assert re.fullmatch(rf"\[ERROR\] \[\d+\.\d+\] \[{exe}\]: invalid configuration: "
                        rf"parameter '{needle}': .+", lines[0]), lines[0]


def test_killed_recorder_keeps_the_run(supervisor, rclpy_node, tmp_path):
    """SIGKILL mid-run: the file is readable up to at most ~0.5 s before the kill."""
    from diagnostic_msgs.msg import DiagnosticArray

    from mrdrive_msgs.msg import DriveState
    from mrdrive_common import contract
    from mrdrive_core.io.runlog import read_run
    from tests.ros.conftest import spin_until

    out = tmp_path / "killed.mcap"
    rec = supervisor.start("recorder", "mrdrive_common", "recorder",
                           ros_args=["-p", f"output:={out}", "-p", "topics:=[drive_state]"])
    pub = rclpy_node.create_publisher(DriveState, contract.DRIVE_STATE, contract.STATE_QOS)
    written = [0]

    def on_diag(msg):
        for st in msg.status:
            for kv in st.values:
                if st.name.startswith("recorder") and kv.key == "written drive_state":
                    written[0] = int(kv.value)

    rclpy_node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, on_diag,
                                   contract.DIAGNOSTICS_QOS)
    spin_until(rclpy_node, lambda: pub.get_subscription_count() >= 1, 60, "the recorder")
    i = 0

    def publish() -> None:
        nonlocal i
        m = DriveState()
        i += 1
        m.header.stamp.sec, m.header.stamp.nanosec = i // 1000, (i % 1000) * 1_000_000
        m.sensor_names = ["motor"]
        m.sensor_speeds = [float(i)]
        pub.publish(m)

    # counted, not timed: states until the recorder says it wrote 100, then
    # on for longer than the promised bound, so those 100 are in the file
    spin_until(rclpy_node, lambda: publish() or written[0] >= 100, 120,
               "the recorder to write 100 states")
    t_end = time.monotonic() + deadline(1.0)
    while time.monotonic() < t_end:
        publish()
        rclpy_node.executor_for_test.spin_once(timeout_sec=0.002)
    killed_ns = time.time_ns()
    os.killpg(rec.proc.pid, signal.SIGKILL)
    rec.proc.wait(deadline(10))
    log = read_run(out)
    assert len(log.t) >= 100
    lost_s = (killed_ns - int(log.log_time_ns[-1])) * 1e-9
    # the promise (docs/recording.md) is a bound of wall time: the open chunk
    # and what the recorder had not yet written; on a loaded machine its flush
    # timer runs late by as much as the machine is slow
    assert lost_s <= deadline(0.6), lost_s


def test_replay_round_trip_reproduces_commands(recorded, supervisor, rclpy_node, tmp_path):
    """Replay a lockstep log into estimator + controller: the same commands come out.
    Both files are read with rosbags, an independent MCAP/rosbag2 reader."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from mrdrive_msgs.msg import DamperCommand
    from mrdrive_common import contract
    from tests.ros.conftest import spin_until

    src = recorded["semi-active"].mcap
    seen = []
    rclpy_node.create_subscription(DamperCommand, contract.DAMPER_COMMAND, seen.append,
                                   contract.COMMAND_QOS)
    out = tmp_path / "replayed.mcap"
    sim = ["-p", "use_sim_time:=true"]
    supervisor.start("recorder", "mrdrive_common", "recorder", ros_args=[
        "-p", f"output:={out}", "-p", "topics:=[damper_command]"])
    supervisor.start("estimator", "mrdrive_controller", "estimator", ros_args=sim)
    supervisor.start("controller", "mrdrive_controller", "controller",
                     ros_args=sim + ["-p", "mode:=semi-active"])
    # the whole chain discovered before the first state is replayed (else the
    # first commands can miss a subscriber that is not matched yet)
    node = rclpy_node
    spin_until(node, lambda: node.count_subscribers(contract.DRIVE_STATE) >= 1
               and node.count_publishers(contract.EXCITATION_SPECTRUM) >= 1
               and node.count_subscribers(contract.EXCITATION_SPECTRUM) >= 1
               and node.count_publishers(contract.DAMPER_COMMAND) >= 1
               and node.count_subscribers(contract.DAMPER_COMMAND) >= 2, 120,
               "estimator, controller and recorder to be discovered")
    rep = supervisor.start("replayer", "mrdrive_common", "replayer", ros_args=[
        "-p", f"input:={src}", "-p", "topics:=[/drive_state, /clock]", "-p", "rate:=0.25",
        "-p", "min_subscribers:=1"])
    n_expected = int(round(DURATION / 1e-3)) + 1
    spin_until(rclpy_node, lambda: rep.proc.poll() is not None, 300, "the replayer to finish")
    assert rep.proc.returncode == 0, rep.log_tail()
    # the last commands are in flight: wait for them (deadline), then stop cleanly
    try:
        spin_until(rclpy_node, lambda: len(seen) >= n_expected, 20, "every replayed command")
    except TimeoutError:
        pass  # a lost best-effort state is tolerated below
    # the recorder writes what it has received in chunks (at most 0.25 s
    # open): wait until its file holds every command the probe saw
    from mrdrive_core.io import mcaplog

    def n_recorded():
        try:
            return sum(1 for _ in mcaplog.read_messages(out, ["/damper_command"]))
        except (OSError, ValueError):
            return 0
    try:
        spin_until(rclpy_node, lambda: n_recorded() >= len(seen), 30,
                   "the recorder to write every command")
    except TimeoutError:
        pass  # judged below

    def commands(path):
        store = get_typestore(Stores.LATEST)
        with AnyReader([path], default_typestore=store) as reader:
            conns = [c for c in reader.connections if c.topic == "/damper_command"]
            out_ = {}
            for conn, _t, raw in reader.messages(connections=conns):
                m = reader.deserialize(raw, conn.msgtype)
                out_[(m.state_stamp.sec, m.state_stamp.nanosec)] = (tuple(m.k), m.mode)
            return out_

    codes = supervisor.stop_all()
    assert codes["recorder"] == 0
    original, replayed = commands(src), commands(out)
    assert len(original) == n_expected
    assert len(replayed) >= 0.99 * n_expected, len(replayed)
    same = [original[s] == replayed[s] for s in replayed]
    assert all(same), sum(not x for x in same)


def test_params_files(ros_env, tmp_path):
    """Installed --params-file defaults load; an invalid value in a file is refused."""
    import subprocess

    from ament_index_python.packages import get_package_share_directory

    from mrdrive_launch.supervisor import executable_path

    good = Path(get_package_share_directory("mrdrive_controller")) / "config" / "controller.yaml"
    assert good.is_file()
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant:\n  ros__parameters:\n    command_timeout_s: -3.0\n")
    out = subprocess.run([str(executable_path("mrdrive_sim", "plant")), "--ros-args",
                          "--params-file", str(bad)], env=ros_env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 2 and "'command_timeout_s'" in out.stderr, out.stderr[-1500:]
    plant_yaml = Path(get_package_share_directory("mrdrive_sim")) / "config" / "plant.yaml"
    out = subprocess.run([str(executable_path("mrdrive_sim", "plant")), "--ros-args",
                          "--params-file", str(plant_yaml), "-p", "min_subscribers:=0",
                          "-p", "start_timeout_s:=0.0", "-p", "lockstep_timeout_s:=0.001",
                          "-p", "duration_s:=0.005"],
                         env=ros_env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-1500:]
    assert "rig 'nominal'" in out.stderr and "lockstep" in out.stderr


def test_lockstep_resends_a_state_whose_answer_was_lost(graph):
    """An answer lost in lockstep: the plant publishes the state again, the estimator
    answers the repeat with the same spectrum, the run goes on without a timeout."""
    from mrdrive_controller.estimator_node import EstimatorNode
    from mrdrive_msgs.msg import DamperCommand, ExcitationSpectrum
    from mrdrive_common import contract
    from mrdrive_sim.plant_node import PlantNode

    est = graph.add(EstimatorNode, rig="nominal")
    probe = graph.probe()
    pub = probe.create_publisher(DamperCommand, contract.DAMPER_COMMAND, contract.COMMAND_QOS)
    spectra = []

    def answer(msg):  # a controller that loses its very first answer
        spectra.append(msg)
        if len(spectra) == 1:
            return
        cmd = DamperCommand()
        cmd.state_stamp = msg.header.stamp
        cmd.damper_names = ["damper_1", "damper_2"]
        cmd.k = [1.0, 1.0]
        cmd.mode = "passive"
        pub.publish(cmd)

    probe.create_subscription(ExcitationSpectrum, contract.EXCITATION_SPECTRUM, answer,
                              contract.SPECTRUM_QOS)
    plant = graph.add(PlantNode, rig="nominal", duration_s=0.02, exit_when_done=False,
                      lockstep_resend_s=0.3, lockstep_timeout_s=60.0, min_subscribers=1)
    graph.start()
    wait_for(lambda: plant.done, 60, "the plant to finish")
    resends = plant.counts["resends"]  # >= 1: a slow answer may be resent too
    assert resends >= 1 and plant.counts["lockstep_timeouts"] == 0
    assert est.stale == resends
    first, repeat = spectra[0], spectra[1]
    assert (first.header.stamp.sec, first.header.stamp.nanosec) == \
        (repeat.header.stamp.sec, repeat.header.stamp.nanosec)
    assert list(first.electric_torque_spectrum) == list(repeat.electric_torque_spectrum)
    # 21 states (t = 0 ... 0.02 s), each resent one answered twice
    wait_for(lambda: len(spectra) >= 21 + resends, 10, "the last spectrum")
    assert len(spectra) == 21 + resends
