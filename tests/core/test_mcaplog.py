"""MCAP log library: rosbag2 conventions, independent readers, crash safety."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from mrdrive_core.io import mcaplog as ml

CORE_SRC = str(Path(__file__).resolve().parents[2] / "src" / "mrdrive_core")
JS = "sensor_msgs/msg/JointState"
F64 = "std_msgs/msg/Float64"


def _encoder(type_name):
    return serialize_dynamic(type_name, ml.message_definition(type_name))[type_name]


def _joint_state(i):
    return {"header": {"stamp": {"sec": i, "nanosec": 5}, "frame_id": "rig"},
            "name": ["motor", "tool"], "position": [0.1 * i, -0.2 * i],
            "velocity": [176.0, 175.5], "effort": []}


def test_message_definition_is_complete_and_parsable():
    text = ml.message_definition(JS)
    own = ml._find_interface_file("sensor_msgs", "JointState", ".msg")
    assert text.startswith(own.read_text().rstrip("\n"))
    blocks = text.split(ml.DEFINITION_SEPARATOR + "\n")
    assert [b.splitlines()[0] for b in blocks[1:]] == [
        "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    # an independent parser accepts it and knows every nested type
    assert {"std_msgs/Header", "builtin_interfaces/Time"} <= set(generate_dynamic(JS, text))
    assert ml.message_definition("std_msgs/Float64").strip().endswith("float64 data")


def test_type_hash_from_type_description():
    h = ml.type_hash(JS)
    data = json.loads(ml._find_interface_file("sensor_msgs", "JointState", ".json").read_text())
    assert h.startswith("RIHS01_") and len(h) == 7 + 64
    assert h == next(e["hash_string"] for e in data["type_hashes"] if e["type_name"] == JS)


def test_roundtrip_read_by_rosbags_and_mcap(tmp_path):
    path = tmp_path / "run.mcap"
    enc_js, enc_f = _encoder(JS), _encoder(F64)
    meta = {"rig": "name: test\n", "version": "0.1", "mode": "off"}
    qos = ml.qos_profile_yaml("best_effort", "transient_local", "keep_last", 5)
    t0 = 1_700_000_000_000_000_000
    with ml.McapLog(path, meta, chunk_flush_s=0.25, background_flush=False) as log:
        c_js = log.add_topic("/joint_states", JS, qos)
        c_f = log.add_topic("/value", F64)
        for i in range(100):
            t = t0 + i * 10_000_000                      # 1 s of log time
            log.write(c_js, enc_js(_joint_state(i)), t, t - 1000)
            log.write(c_f, enc_f({"data": 0.5 * i}), t)
        assert log.write(c_f, enc_f({"data": -1.0}), t - 5) == t   # clamped
        assert log.n_clamped == 1
    assert ml.is_complete(path)

    # our reader
    msgs = list(ml.read_messages(path))
    assert len(msgs) == 201
    times = [m[2] for m in msgs]
    assert times == sorted(times)
    assert ml.read_metadata(path) == meta
    assert [m[1] for m in msgs[:2]] == [JS, F64]

    # the mcap library: profile, schema encoding, channel metadata, summary
    with open(path, "rb") as f:
        r = make_reader(f)
        assert r.get_header().profile == "ros2"
        s = r.get_summary()
        assert len(s.chunk_indexes) >= 4          # flushed every 0.25 s of log time
        assert all(ci.message_index_offsets for ci in s.chunk_indexes)
        assert s.statistics.message_count == 201
        chans = {c.topic: c for c in s.channels.values()}
        assert chans["/value"].message_encoding == "cdr"
        assert chans["/joint_states"].metadata["topic_type_hash"] == ml.type_hash(JS)
        assert s.schemas[chans["/joint_states"].schema_id].encoding == "ros2msg"
        assert s.schemas[chans["/joint_states"].schema_id].name == JS

    # an independent reader: rosbags builds its types from our definitions
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability, QosReliability
    with AnyReader([path]) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert conns["/joint_states"].msgtype == JS
        q = conns["/joint_states"].ext.offered_qos_profiles[0]
        assert q.reliability == QosReliability.BEST_EFFORT
        assert q.durability == QosDurability.TRANSIENT_LOCAL and q.depth == 5
        got = [(c.topic, reader.deserialize(raw, c.msgtype))
               for c, _, raw in reader.messages()]
    js = [m for tp, m in got if tp == "/joint_states"]
    assert len(js) == 100 and js[7].position.tolist() == pytest.approx([0.7, -1.4])
    assert js[7].header.stamp.sec == 7 and js[7].name == ["motor", "tool"]
    vals = [m.data for tp, m in got if tp == "/value"]
    assert vals[:3] == [0.0, 0.5, 1.0] and vals[-1] == -1.0


CHILD = textwrap.dedent("""
    import signal, sys, time
    # SIGINT raises KeyboardInterrupt even if this process was started with it ignored
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.path.insert(0, {src!r})
    from mcap_ros2._dynamic import serialize_dynamic
    from mrdrive_core.io import mcaplog as ml
    enc = serialize_dynamic("std_msgs/msg/Float64",
                            ml.message_definition("std_msgs/msg/Float64"))["std_msgs/msg/Float64"]
    log = ml.McapLog(sys.argv[1], {{"k": "v"}}, chunk_flush_s=0.25)
    try:
        cid = log.add_topic("/value", "std_msgs/msg/Float64")
        i = 0
        while True:
            # a message is written and its stamp printed, or neither: SIGINT is
            # held back between the two (delivered at the unblock, as an rclpy
            # node takes it between callbacks), SIGKILL is not
            signal.pthread_sigmask(signal.SIG_BLOCK, {{signal.SIGINT}})
            t = time.time_ns()
            log.write(cid, enc({{"data": float(i)}}), t)
            print(t, flush=True)
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {{signal.SIGINT}})
            i += 1
            time.sleep(0.004)
    except KeyboardInterrupt:
        log.close()
        print("closed", flush=True)
""")


def _run_child(path, sig, run_s=1.2):
    code = CHILD.format(src=CORE_SRC)
    p = subprocess.Popen([sys.executable, "-c", code, str(path)],
                         stdout=subprocess.PIPE, text=True)
    first = p.stdout.readline()           # the child is writing
    assert first.strip()
    time.sleep(run_s)
    p.send_signal(sig)
    out, _ = p.communicate(timeout=20)
    lines = [first] + out.splitlines()
    return p.returncode, lines


@pytest.mark.slow
def test_sigkill_loses_only_the_open_chunk(tmp_path):
    path = tmp_path / "killed.mcap"
    rc, lines = _run_child(path, signal.SIGKILL)
    assert rc == -signal.SIGKILL
    written = [int(x) for x in lines if x.strip().isdigit()]
    assert not ml.is_complete(path)
    got = list(ml.read_messages(path))
    assert len(got) > 0
    assert ml.read_metadata(path) == {"k": "v"}
    lost_s = (written[-1] - got[-1][2]) * 1e-9
    print(f"\nSIGKILL: wrote {len(written)} msgs, recovered {len(got)}, "
          f"lost the last {lost_s:.3f} s")
    assert lost_s >= 0.0
    assert [g[2] for g in got] == written[:len(got)]
    # at any speed: only the open chunk is lost, and a chunk is closed on the
    # write that makes it span chunk_flush_s (0.25 s) of log time (a slow
    # machine writes fewer messages per chunk, the bound is on their stamps)
    lost = written[len(got):]
    assert not lost or (lost[-1] - lost[0]) * 1e-9 < 0.25, lost
    # rosbags refuses a file without footer; the recovered copy it reads
    fixed = tmp_path / "recovered.mcap"
    assert ml.recover(path, fixed) == len(got)
    from rosbags.highlevel import AnyReader
    with AnyReader([fixed]) as reader:
        vals = [reader.deserialize(raw, c.msgtype).data
                for c, _, raw in reader.messages()]
    assert vals == [float(i) for i in range(len(got))]
    assert ml.read_metadata(fixed) == {"k": "v"}


def test_sigint_closes_cleanly(tmp_path):
    path = tmp_path / "stopped.mcap"
    rc, lines = _run_child(path, signal.SIGINT, run_s=0.5)
    assert rc == 0 and lines[-1] == "closed"
    assert ml.is_complete(path)
    written = [int(x) for x in lines if x.strip().isdigit()]
    got = list(ml.read_messages(path))
    assert [g[2] for g in got] == written
    with open(path, "rb") as f:
        assert make_reader(f).get_summary().statistics.message_count == len(written)


def test_qos_yaml_rejects_unknown_policy():
    with pytest.raises(ValueError):
        ml.qos_profile_yaml(reliability="sometimes")
    y = ml.qos_profile_yaml(history="keep_all", depth=0)
    assert y.splitlines()[0] == "- history: keep_all"


def test_topics_are_on_disk_before_the_first_message(tmp_path):
    """A recorder killed before any message arrived leaves a file that still
    lists its topics (the schema and channel records are flushed at once)."""
    path = tmp_path / "early.mcap"
    log = ml.McapLog(path, {"k": "v"}, background_flush=False)
    log.add_topic("/value", F64, type_hash_str="")
    # not closed: what a SIGKILL leaves behind
    assert not ml.is_complete(path)
    assert ml.read_schemas(path)["/value"][0] == F64
    log.close()
