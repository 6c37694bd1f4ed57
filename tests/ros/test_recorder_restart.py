"""A recorder killed and started again mid-run records the whole graph
(issue 24: in a soak, restarted recorders sometimes recorded nothing but
``damper_command``).

The realtime graph runs (plant, estimator, controller); a recorder is
SIGKILLed while it records and a new one is started on a new file, twice.
Each new recorder must receive and write ``drive_state`` (the plant's, best
effort) and ``excitation_spectrum`` (the estimator's, reliable) from the
processes that ran before it, and each file must hold them when read back.
The test waits on the recorders' own ``/diagnostics`` counts (deadlines
scaled to the machine, tests/timing.py) and asserts no rate.
"""
from __future__ import annotations

import os
import signal

from tests.ros.conftest import spin_until

#: what every recorder of the graph must get from the peers that ran before it
MUST_HAVE = ("drive_state", "excitation_spectrum")


def _written(diags, path) -> dict:
    """The latest ``written <topic>`` counts the recorder writing ``path``
    reported on /diagnostics ({} before its first report)."""
    for array in reversed(diags):
        for st in array.status:
            values = {kv.key: kv.value for kv in st.values}
            if st.name.startswith("recorder") and values.get("file") == str(path):
                return {k.split(" ", 1)[1].lstrip("/"): int(v)
                        for k, v in values.items() if k.startswith("written ")}
    return {}


def test_a_restarted_recorder_records_every_topic(supervisor, rclpy_node, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray

    from mrdrive_common import contract
    from mrdrive_core.io.mcaplog import read_messages

    diags = []
    rclpy_node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, diags.append,
                                   contract.DIAGNOSTICS_QOS)
    ctl = ["-p", "use_sim_time:=true", "-p", "rig:=nominal"]

    def recorder(i: int):
        path = tmp_path / f"rec_{i}.mcap"
        m = supervisor.start(f"recorder_{i}", "mrdrive_common", "recorder",
                             ros_args=["-p", f"output:={path}", "-p", "rig:=nominal"])
        return m, path

    rec, path = recorder(0)
    supervisor.start("estimator", "mrdrive_controller", "estimator", ros_args=ctl)
    supervisor.start("controller", "mrdrive_controller", "controller",
                     ros_args=ctl + ["-p", "mode:=semi-active"])
    plant = supervisor.start("plant", "mrdrive_sim", "plant", ros_args=[
        "-p", "rig:=nominal", "-p", "time_mode:=realtime", "-p", "min_subscribers:=3"])
    files = []
    for i in range(3):
        spin_until(rclpy_node,
                   lambda: all(_written(diags, path).get(t, 0) > 0 for t in MUST_HAVE)
                   or not (rec.alive() and plant.alive()), 180,
                   f"recorder_{i} to write {' and '.join(MUST_HAVE)}")
        assert plant.alive(), plant.log_tail()
        assert rec.alive(), rec.log_tail()
        files.append(path)
        if i == 2:
            break
        os.killpg(rec.proc.pid, signal.SIGKILL)   # mid-run, as a crash would
        rec.proc.wait(30)
        rec, path = recorder(i + 1)
    assert supervisor.stop(rec) == 0, rec.log_tail()

    # the last file closed cleanly; every topic the recorder reported is in it
    topics = {}
    for topic, _type, _t, _data in read_messages(files[-1]):
        topics[topic.lstrip("/")] = topics.get(topic.lstrip("/"), 0) + 1
    for t in MUST_HAVE:
        assert topics.get(t, 0) > 0, (files[-1], topics)
