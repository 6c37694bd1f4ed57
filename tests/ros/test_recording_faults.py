"""The recorder and the replayer under faults a user meets (issue 24):
a full disk or a file-size limit, an output that cannot be written or
already exists, a file that is not MCAP, the end of a normal replay, and
a configure after a cleanup.  Each ends with one line and the documented
exit code, never a traceback, and nothing recorded is lost or overwritten.
"""
from __future__ import annotations

import os
import secrets
import shlex
import subprocess
from pathlib import Path

import pytest

from tests.ros.conftest import wait_for

FAULT_WORDS = ("Traceback", "FATAL", "Exception in")


def _exe(package: str, executable: str) -> str:
    from ament_index_python.packages import get_package_prefix

    return str(Path(get_package_prefix(package)) / "lib" / package / executable)


def _finished(proc, timeout: float = 120.0) -> int:
    wait_for(lambda: proc.proc.poll() is not None, timeout, f"{proc.name} to exit")
    return proc.proc.returncode


def _log(proc) -> str:
    return proc.log_path.read_text(errors="replace")


def _big_state(i: int):
    """A DriveState with an incompressible 20 kB frame id (fills a file fast)."""
    from tests.ros.test_shutdown import _state

    m = _state(i)
    m.header.frame_id = secrets.token_hex(10_000)
    return m


@pytest.fixture
def tmpfs(tmp_path):
    """mount(size, read_only) -> a fresh tmpfs folder; skipped without the
    privilege to mount (the file-size-limit test covers the same path)."""
    mounted = []

    def mount(size: str, read_only: bool = False) -> Path:
        d = tmp_path / f"fs{len(mounted)}"
        d.mkdir()
        opts = f"size={size}" + (",ro" if read_only else "")
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(d)],
                           capture_output=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
        mounted.append(d)
        return d

    yield mount
    for d in mounted:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


def _recorder(supervisor, out, *, prefix: str = "", topics: str = "[drive_state]"):
    cmd = (f"{prefix}exec {shlex.quote(_exe('mrdrive_common', 'recorder'))} --ros-args "
           f"-p output:={shlex.quote(str(out))} -p topics:='{topics}'")
    return supervisor.start_cmd("recorder", ["bash", "-c", cmd])


def _feed_until_exit(rclpy_node, proc, make, timeout: float = 120.0) -> int:
    from mrdrive_common import contract
    from mrdrive_msgs.msg import DriveState

    pub = rclpy_node.create_publisher(DriveState, contract.DRIVE_STATE, contract.STATE_QOS)
    i = [0]

    def feed():
        i[0] += 1
        pub.publish(make(i[0]))

    timer = rclpy_node.create_timer(0.005, feed)
    ex = rclpy_node.executor_for_test
    try:
        wait_for(lambda: (ex.spin_once(timeout_sec=0.01), proc.proc.poll() is not None)[1],
                 timeout, "the recorder to stop on its own")
    finally:
        rclpy_node.destroy_timer(timer)
    return proc.proc.returncode


def _assert_one_line_exit(proc, code: int, needle: str) -> str:
    log = _log(proc)
    assert code == 2, log
    assert needle in log, log
    for word in FAULT_WORDS:
        assert word not in log, log
    return log


def test_a_file_size_limit_ends_the_recording_validly_with_exit_2(supervisor, rclpy_node,
                                                                   tmp_path):
    from mrdrive_core.io import mcaplog

    out = tmp_path / "limited.mcap"
    rec = _recorder(supervisor, out, prefix="ulimit -f 400; ")   # 400 KiB
    code = _feed_until_exit(rclpy_node, rec, _big_state)
    log = _assert_one_line_exit(rec, code, "cannot write the recording")
    assert log.count("cannot write the recording") == 1
    assert out.stat().st_size <= 400 * 1024 and mcaplog.is_complete(out)
    kept = list(mcaplog.read_messages(out))
    assert len(kept) > 0 and all(m[0] == "/drive_state" for m in kept)


def test_a_full_disk_ends_the_recording_validly_with_exit_2(supervisor, rclpy_node, tmpfs):
    from mrdrive_core.io import mcaplog

    out = tmpfs("300k") / "full.mcap"
    rec = _recorder(supervisor, out)
    code = _feed_until_exit(rclpy_node, rec, _big_state)
    _assert_one_line_exit(rec, code, "No space left on device")
    assert mcaplog.is_complete(out) and len(list(mcaplog.read_messages(out))) > 0


def test_an_output_on_a_read_only_file_system_is_refused_with_exit_2(supervisor, tmpfs):
    out = tmpfs("1m", read_only=True) / "ro.mcap"
    rec = _recorder(supervisor, out)
    _assert_one_line_exit(rec, _finished(rec), "Read-only file system")


def test_an_unwritable_output_is_refused_with_exit_2(supervisor, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    rec = _recorder(supervisor, blocker / "run.mcap")
    _assert_one_line_exit(rec, _finished(rec), "parameter 'output'")


def test_an_existing_output_is_never_overwritten(supervisor, tmp_path):
    out = tmp_path / "old.mcap"
    out.write_bytes(b"an earlier recording" * 1000)
    before = out.read_bytes()
    rec = _recorder(supervisor, out)
    _assert_one_line_exit(rec, _finished(rec), "refusing to overwrite")
    assert out.read_bytes() == before


def test_the_replayer_refuses_a_file_that_is_not_mcap(supervisor, tmp_path):
    bad = tmp_path / "notes.mcap"
    bad.write_text("this is not a recording\n")
    rep = supervisor.start("replayer", "mrdrive_common", "replayer",
                           ros_args=["-p", f"input:={bad}"])
    _assert_one_line_exit(rep, _finished(rep), "not an MCAP file")
    d = supervisor.start("replayer_dir", "mrdrive_common", "replayer",
                         ros_args=["-p", f"input:={tmp_path}"])
    _assert_one_line_exit(d, _finished(d), "Is a directory")


def test_a_normal_replay_ends_with_exit_0_and_logs_no_error(supervisor, tmp_path):
    from rclpy.serialization import serialize_message

    from mrdrive_common import contract
    from mrdrive_core.io import mcaplog
    from tests.ros.test_shutdown import _state

    path = tmp_path / "short.mcap"
    with mcaplog.McapLog(path, {"mode": "off"}, background_flush=False) as log:
        cid = log.add_topic("/drive_state", contract.KNOWN_TOPICS[contract.DRIVE_STATE])
        for i in range(200):
            log.write(cid, serialize_message(_state(i)), i * 1_000_000)
    rep = supervisor.start("replayer", "mrdrive_common", "replayer",
                           ros_args=["-p", f"input:={path}", "-p", "settle_s:=0.0",
                                     "--log-level", "info"])
    assert _finished(rep) == 0, _log(rep)
    log = _log(rep)
    assert "done, 200 messages published" in log, log
    for word in FAULT_WORDS + ("[ERROR]", "[WARN]"):
        assert word not in log, log


def test_stamp_gaps_count_the_states_missing_from_the_grid():
    from rclpy.serialization import serialize_message

    from mrdrive_common.recorder_node import _StampGaps
    from tests.ros.test_shutdown import _state

    gaps = _StampGaps()
    kept = [i for i in range(1, 101) if i not in (10, 11, 12, 50)]
    missing = sum(gaps.add(serialize_message(_state(i))) for i in kept)
    assert missing == 4


def test_recorder_health_levels_follow_its_state():
    from diagnostic_msgs.msg import DiagnosticStatus as S

    from mrdrive_common.recorder_node import recorder_health

    ok = dict(state="active", failure=None, got=10, missed=0, free_bytes=10**10,
              low_bytes=10**8)
    assert recorder_health(**ok)[0] == S.OK
    assert recorder_health(**{**ok, "failure": "full"})[0] == S.ERROR
    assert recorder_health(**{**ok, "state": "inactive (paused)"})[0] == S.WARN
    assert recorder_health(**{**ok, "free_bytes": 10**6})[0] == S.WARN
    assert recorder_health(**{**ok, "got": 0})[0] == S.WARN
    assert recorder_health(**{**ok, "missed": 3})[0] == S.WARN


def test_replayer_start_up_parameters_are_refused_after_the_start(graph, tmp_path):
    from rclpy.serialization import serialize_message

    from mrdrive_common import contract
    from mrdrive_common.replayer_node import ReplayerNode
    from mrdrive_core.io import mcaplog
    from tests.ros.test_interface import Params
    from tests.ros.test_shutdown import _state

    path = tmp_path / "long.mcap"
    with mcaplog.McapLog(path, {}, background_flush=False) as log:
        cid = log.add_topic("/drive_state", contract.KNOWN_TOPICS[contract.DRIVE_STATE])
        for i in range(100):
            log.write(cid, serialize_message(_state(i)), i * 1_000_000_000)   # 100 s
    rep = graph.add(ReplayerNode, input=str(path), min_subscribers=0, settle_s=0.0)
    probe = graph.probe()
    graph.start()
    params = Params(probe, "replayer")
    wait_for(lambda: rep._t0_wall is not None, 60, "the replay to start")
    for name, value in (("min_subscribers", 3), ("settle_s", 2.0), ("start_timeout_s", 5.0)):
        res = params.set(name, value)
        assert not res.successful and name in res.reason and "started" in res.reason, res
    assert rep.cfg["min_subscribers"] == 0


def test_replayer_counts_subscribing_nodes_not_subscriptions(graph, tmp_path):
    """min_subscribers = 2: one node with two subscriptions to the first
    topic is one node, and the replay waits; a second node starts it."""
    from rclpy.serialization import serialize_message

    from mrdrive_common import contract
    from mrdrive_common.replayer_node import ReplayerNode
    from mrdrive_core.io import mcaplog
    from mrdrive_msgs.msg import DriveState
    from tests.ros.test_shutdown import _state

    path = tmp_path / "short.mcap"
    with mcaplog.McapLog(path, {}, background_flush=False) as log:
        cid = log.add_topic("/drive_state", contract.KNOWN_TOPICS[contract.DRIVE_STATE])
        for i in range(10):
            log.write(cid, serialize_message(_state(i)), i * 1_000_000)
    rep = graph.add(ReplayerNode, input=str(path), min_subscribers=2, settle_s=0.0,
                    start_timeout_s=3600.0)
    one = graph.probe("one")
    for _ in range(2):
        one.create_subscription(DriveState, "/drive_state", lambda m: None,
                                contract.STATE_SUB_QOS)
    graph.start()
    infos = lambda: rep.get_subscriptions_info_by_topic("/drive_state")   # noqa: E731
    wait_for(lambda: sum(i.node_name.startswith("one") for i in infos()) == 2, 60,
             "the replayer to see both subscriptions of one node")
    assert not rep.subscribers_ready()
    assert rep._t0_wall is None
    two = graph.probe("two")
    two.create_subscription(DriveState, "/drive_state", lambda m: None,
                            contract.STATE_SUB_QOS)
    wait_for(lambda: rep._t0_wall is not None, 120, "the replay to start with two nodes")
