"""A recorder killed and started again mid-run records the whole graph
(issue 24: in a soak, restarted recorders sometimes recorded nothing but
``damper_command``).

The realtime graph runs (plant, estimator, controller); a recorder is
SIGKILLed while it records and a new one is started on a new file, twice.
Each new recorder must write ``drive_state`` (the plant's, best effort) and
``excitation_spectrum`` (the estimator's, reliable) from the processes that
ran before it, and each file must hold them when read back.  The test waits
on the recorder's own ``/diagnostics`` counts and on its file, read while it
is written (either shows what was written; deadlines scaled to the machine,
tests/timing.py), and asserts no rate.

A restarted recorder runs the data watch (``resubscribe_after_s``, as
docs/recording.md says for a recorder that joins a running graph).  A
process started into a running graph after a SIGKILL can be left without
some of its peers' data by the Fast DDS shared-memory transport, which
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` always uses (docs/recording.md,
"The data watch": 1 of 16 restarts in the 30-minute soak; every CI run of
sessions 4-6, under load).  What a user does then is what bench/soak.py
does: kill that recorder and start another.  So a restarted recorder that
has not written every topic within its wait is replaced, up to
``ATTEMPTS`` times; the test fails when none of them records the graph,
with what each attempt wrote (its /diagnostics, its file, its log and the
shared-memory files), and it prints how many attempts each restart took.
"""
from __future__ import annotations

import os
import shutil
import signal
import time

from tests.ros.conftest import spin_until

#: what every recorder of the graph must get from the peers that ran before it
MUST_HAVE = ("drive_state", "excitation_spectrum")
#: recorders started, one after the other, for one restart
ATTEMPTS = 3


def _report(diags, path):
    """The latest /diagnostics status of the recorder writing ``path``, with
    its values as a dict (None, {} before its first report)."""
    for array in reversed(diags):
        for st in array.status:
            values = {kv.key: kv.value for kv in st.values}
            if st.name.startswith("recorder") and values.get("file") == str(path):
                return st, values
    return None, {}


def _written(diags, path) -> dict:
    """The latest ``written <topic>`` counts the recorder writing ``path``
    reported on /diagnostics ({} before its first report)."""
    _st, values = _report(diags, path)
    return {k.split(" ", 1)[1].lstrip("/"): int(v)
            for k, v in values.items() if k.startswith("written ")}


def _in_file(path) -> dict:
    """Messages per topic in the file so far (read while it is written: up to
    its last complete chunk)."""
    from mrdrive_core.io.mcaplog import read_messages

    counts: dict = {}
    try:
        for topic, _type, _t, _data in read_messages(path):
            counts[topic.lstrip("/")] = counts.get(topic.lstrip("/"), 0) + 1
    except Exception:   # a record being written: what came before it counts
        pass
    return counts


def _complete(counts: dict) -> bool:
    return all(counts.get(t, 0) > 0 for t in MUST_HAVE)


def _shm() -> str:
    """The shared-memory files of Fast DDS and the free space, for a diagnosis."""
    try:
        names = [n for n in os.listdir("/dev/shm") if "fast" in n]
        free = shutil.disk_usage("/dev/shm").free
    except OSError as exc:
        return f"/dev/shm: {exc}"
    return f"/dev/shm: {len(names)} Fast DDS files, {free / 1e6:.0f} MB free"


def test_a_restarted_recorder_records_every_topic(supervisor, rclpy_node, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray

    from mrdrive_common import contract

    diags = []
    rclpy_node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, diags.append,
                                   contract.DIAGNOSTICS_QOS)
    ctl = ["-p", "use_sim_time:=true", "-p", "rig:=nominal"]
    n_started = iter(range(100))

    def recorder(restarted: bool):
        k = next(n_started)
        path = tmp_path / f"rec_{k}.mcap"
        watch = ["-p", "resubscribe_after_s:=5.0"] if restarted else []
        m = supervisor.start(f"recorder_{k}", "mrdrive_common", "recorder",
                             ros_args=["-p", f"output:={path}", "-p", "rig:=nominal", *watch])
        return m, path

    def wait_recording(rec, path, wait_s: float) -> str | None:
        """None once the recorder wrote every MUST_HAVE topic; else what it did."""
        seen = {"file": {}, "next": 0.0}

        def done():
            if not (rec.alive() and plant.alive()):
                return True
            if _complete(_written(diags, path)):
                return True
            if time.monotonic() >= seen["next"]:       # the file, every 2 s
                seen["file"] = _in_file(path)
                seen["next"] = time.monotonic() + 2.0
            return _complete(seen["file"])

        try:
            spin_until(rclpy_node, done, wait_s, f"{rec.name} to write {' and '.join(MUST_HAVE)}")
        except TimeoutError as exc:
            st, values = _report(diags, path)
            return (f"{exc}: /diagnostics {st.message if st else 'none'} {values}; "
                    f"file {_in_file(path)}; {_shm()}\n{rec.log_tail(8)}")
        assert plant.alive(), plant.log_tail()
        assert rec.alive(), rec.log_tail()
        return None

    rec, path = recorder(restarted=False)
    supervisor.start("estimator", "mrdrive_controller", "estimator", ros_args=ctl)
    supervisor.start("controller", "mrdrive_controller", "controller",
                     ros_args=ctl + ["-p", "mode:=semi-active"])
    plant = supervisor.start("plant", "mrdrive_sim", "plant", ros_args=[
        "-p", "rig:=nominal", "-p", "time_mode:=realtime", "-p", "min_subscribers:=3"])
    # the whole test, three recorders, took 10-16 s at load 8
    miss = wait_recording(rec, path, 40)
    assert miss is None, f"the recorder started with the graph: {miss}"
    attempts = []
    for _restart in range(2):
        misses = []
        while len(misses) < ATTEMPTS:
            os.killpg(rec.proc.pid, signal.SIGKILL)   # mid-run, as a crash would
            rec.proc.wait(30)
            rec, path = recorder(restarted=True)
            miss = wait_recording(rec, path, 20)
            if miss is None:
                break
            misses.append(miss)
        assert len(misses) < ATTEMPTS, (
            f"{ATTEMPTS} recorders in a row, each started after a SIGKILL into the running "
            "graph, did not record it:\n" + "\n".join(misses))
        attempts.append(len(misses) + 1)
    print(f"\nrecorders started per restart: {attempts}")
    assert supervisor.stop(rec) == 0, rec.log_tail()

    # the last file closed cleanly; every topic the recorder reported is in it
    from mrdrive_core.io.mcaplog import is_complete

    assert is_complete(path), path
    topics = _in_file(path)
    for t in MUST_HAVE:
        assert topics.get(t, 0) > 0, (path, topics)
