"""Every node stops cleanly on SIGINT, every time, under load (issue 15, item 5).

Each node kind (plant in lockstep, plant in real time, estimator,
controller, recorder, replayer) is started and stopped ten times while
messages flow through it; every stop must exit 0 with none of the strings
of an unclean shutdown in the node's output.  Half of the starts inherit
SIGINT *ignored* (a background job of a non-interactive shell), half the
default.

The node processes come from the warm-start fork server (warm_start.py):
each is the installed executable's ``main()`` in a process of its own, but
without paying the imports and the plant's kernel compilation (8 s) sixty
times.  The six kinds run side by side, two starts of a kind overlapping:
each kind on a domain of its own, with one probe node there (with the
runner's EventsExecutor guards, 4 of 4 runs passed on six domains and 1 of
2 on three, where a start could go 90 s without its traffic), every start in a namespace of its own (a plant with its /clock
remapped into it).  The test's own nodes generate the load (states, spectra
at 250 Hz) and answer the plants (commands); each stop comes after 60-200
messages went through the node (0.2-0.3 s of traffic).
"""
from __future__ import annotations

import signal
import threading
import time

import pytest

from tests.ros.conftest import InProcessGraph, claim_test_domain, wait_for
from tests.timing import deadline

N_STOPS = 10
#: strings of an unclean shutdown (rclpy: publishing on a dead context,
#: logging to /rosout after it, an executor task left behind)
FORBIDDEN = ("Failed to publish", "RCLError", "never awaited", "Traceback", "Exception")


def _state(i: int):
    from mrdrive_msgs.msg import DriveState

    m = DriveState()
    m.header.stamp.sec, m.header.stamp.nanosec = i // 1000, (i % 1000) * 1_000_000
    m.header.frame_id = "nominal"
    m.sensor_names = ["motor", "tool"]
    m.sensor_speeds = [150.0 + 0.1 * (i % 7), 149.0]
    return m


def _spectrum(i: int):
    from mrdrive_msgs.msg import ExcitationSpectrum

    s = ExcitationSpectrum()
    s.header.stamp.sec, s.header.stamp.nanosec = i // 1000, (i % 1000) * 1_000_000
    s.header.frame_id = "nominal"
    s.frequencies = [24.0, 48.0, 96.0]
    s.electric_torque_spectrum = [1.0, 0.4, 0.0]
    s.retarding_torque_spectrum = [0.0, 0.0, 0.3]
    s.slip = 0.03
    s.supply_frequency = 50.0
    s.motor_speed, s.tool_speed = 150.0, 149.0
    return s


WORKERS_PER_KIND = 2   # starts of one kind overlapping (each in its own namespace)


def _replay_file(path, topic: str):
    """An MCAP of 30 s of ``topic`` (DriveState) at 100 Hz for a replayer to play:
    long enough that no replay ends before the test's SIGINT, however late a
    loaded machine lets the test send it (a 3 s file at 1 kHz once did)."""
    from rclpy.serialization import serialize_message

    from mrdrive_core.io.mcaplog import McapLog, qos_profile_yaml

    with McapLog(path, {"mode": "test"}) as log:
        cid = log.add_topic(topic, "mrdrive_msgs/msg/DriveState",
                            qos_profile_yaml("best_effort", "volatile", "keep_last", 5))
        for i in range(3000):
            log.write(cid, serialize_message(_state(i)), 1_000_000_000 + i * 10_000_000)
    return path


def _n_recorded(path) -> int:
    """Messages in a recorder's file so far (it flushes its chunks as it goes)."""
    from mrdrive_core.io import mcaplog

    try:
        return sum(1 for _ in mcaplog.read_messages(path))
    except Exception:  # not there yet, or a record being written
        return 0


class Probe:
    """The test's side of every start, one node per domain: it feeds and
    counts per namespace ``/<prefix><i>`` (one namespace per start, so that
    starts overlap and a node that left no trace in the graph yet is never in
    the way); only the namespaces in ``active`` are fed."""

    def __init__(self, graph: InProcessGraph, name: str):
        self.node = graph.probe(name)
        self.count: dict[str, int] = {}
        self.active: set[str] = set()
        self._feeds = []      # (ns, publisher, make message)
        self._answers = {}    # ns -> (command publisher, newest state or None)
        self._tick = 0
        self.node.create_timer(0.002, self._on_timer)

    def _counter(self, ns):
        self.count.setdefault(ns, 0)

        def inc(*_):
            self.count[ns] += 1
        return inc

    def counts(self, ns, msg_type, topic, qos):
        self.node.create_subscription(msg_type, f"{ns}/{topic}", self._counter(ns), qos)

    def feeds(self, ns, msg_type, topic, qos, make):
        """Publish ``make(tick)`` to ``ns`` while it is active."""
        pub = self.node.create_publisher(msg_type, f"{ns}/{topic}", qos)
        self._feeds.append((ns, pub, make))
        self.count.setdefault(ns, 0)

    def answers_plant(self, ns):
        """Count the states of the plant in ``ns``; answer the newest one with
        a valid command every 2 ms (a lockstep plant runs at <= 500 Hz)."""
        from mrdrive_common import contract
        from mrdrive_msgs.msg import DamperCommand, DriveState

        pub = self.node.create_publisher(DamperCommand, f"{ns}/{contract.DAMPER_COMMAND}",
                                         contract.COMMAND_QOS)
        self._answers[ns] = [pub, None]
        count = self._counter(ns)

        def on_state(msg):
            count()
            self._answers[ns][1] = msg

        self.node.create_subscription(DriveState, f"{ns}/{contract.DRIVE_STATE}", on_state,
                                      contract.STATE_SUB_QOS)

    def _on_timer(self):
        from mrdrive_msgs.msg import DamperCommand

        self._tick += 1
        for ns, (pub, msg) in self._answers.items():
            if msg is None:
                continue
            self._answers[ns][1] = None
            cmd = DamperCommand()
            cmd.state_stamp = msg.header.stamp
            cmd.damper_names = list(msg.damper_names)
            cmd.k = [0.5] * len(msg.damper_names)
            cmd.mode = DamperCommand.MODE_PASSIVE
            pub.publish(cmd)
        if self._tick % 2:
            return
        for ns, pub, make in self._feeds:   # 250 Hz
            if ns in self.active:
                pub.publish(make(self._tick))


def test_every_node_stops_cleanly_under_load(warm_starter, tmp_path):
    from mrdrive_common import contract
    from mrdrive_core.io import mcaplog
    from mrdrive_msgs.msg import DamperCommand, DriveState, ExcitationSpectrum

    t_test = time.monotonic()
    n_children = len(warm_starter.children)
    claims = [claim_test_domain() for _ in range(6)]   # one domain per node kind
    graphs = [InProcessGraph(c.domain_id) for c in claims]
    try:
        probes = [Probe(g, f"shutdown_probe_{k}") for k, g in enumerate(graphs)]
        for i in range(N_STOPS):
            probes[0].answers_plant(f"/k{i}")
            probes[1].answers_plant(f"/k{i}")
            probes[2].feeds(f"/e{i}", DriveState, contract.DRIVE_STATE, contract.STATE_QOS, _state)
            probes[2].counts(f"/e{i}", ExcitationSpectrum, contract.EXCITATION_SPECTRUM,
                        contract.SPECTRUM_QOS)
            probes[3].feeds(f"/c{i}", ExcitationSpectrum, contract.EXCITATION_SPECTRUM,
                       contract.SPECTRUM_QOS, _spectrum)
            probes[3].counts(f"/c{i}", DamperCommand, contract.DAMPER_COMMAND, contract.COMMAND_QOS)
            probes[4].feeds(f"/r{i}", DriveState, contract.DRIVE_STATE, contract.STATE_QOS, _state)
            probes[5].counts(f"/p{i}", DriveState, contract.DRIVE_STATE, contract.STATE_SUB_QOS)
            _replay_file(tmp_path / f"replay_{i}.mcap", f"/p{i}/{contract.DRIVE_STATE}")
        for g in graphs:
            g.start()

        def plant(ns, *extra):  # its own clock too: the plants of a domain overlap
            return ["-r", f"/clock:={ns}/clock", "-p", "min_subscribers:=1",
                    "-p", "start_timeout_s:=30.0", "-p", "discovery_s:=0.0", *extra]

        kinds = {
            # label: (node, domain, namespace prefix, extra ros_args(ns, i), messages through)
            "plant lockstep": ("plant", 0, "k", lambda ns, i: plant(ns), 100),
            "plant realtime": ("plant", 1, "k", lambda ns, i: plant(ns, "-p",
                                                                    "time_mode:=realtime"), 200),
            "estimator": ("estimator", 2, "e", lambda ns, i: [], 60),
            "controller": ("controller", 3, "c", lambda ns, i: [], 60),
            "recorder": ("recorder", 4, "r", lambda ns, i: [
                "-p", f"output:={tmp_path / f'rec_{i}.mcap'}", "-p", "topics:=[drive_state]",
                "-p", "chunk_flush_s:=0.05"], 50),
            "replayer": ("replayer", 5, "p", lambda ns, i: [
                "-p", f"input:={tmp_path / f'replay_{i}.mcap'}", "-p", "settle_s:=0.0",
                # replay once the probe's subscription is matched: a replay that ends
                # before discovery (seconds under this load) counts nothing
                "-p", "min_subscribers:=1",
                # at a quarter speed the 30 s file lasts 120 s (25 Hz): at load 16
                # the probe saw fewer than 200 of 3000 states at full speed, and the
                # replay ended before the test's SIGINT; 50 go through in 2 s here
                "-p", "rate:=0.25"], 50),
        }
        results, errors, timeline = [], [], []

        def one_stop(label, i):
            node, d, prefix, extra, n_msgs = kinds[label]
            probe, ns = probes[d], f"/{prefix}{i}"
            t_start = time.monotonic()
            proc = warm_starter.start(node, ["-r", f"__ns:={ns}", *extra(ns, i)],
                                      tmp_path / f"{label.replace(' ', '_')}_{i}.log",
                                      # SCHED_OTHER like the probes: at their default
                                      # SCHED_FIFO (docs/nodes.md) a dozen overlapping
                                      # nodes starved the test's own in-process probes on
                                      # 2 cores (fewer than 200 of a replay's 3000 states
                                      # seen in 30 s, at load 1.3)
                                      env={"ROS_DOMAIN_ID": str(claims[d].domain_id),
                                           "MRDRIVE_SCHED_FIFO": "off"},
                                      sigint_ignored=i % 2 == 0)
            if node == "recorder":  # what went through it: what its file holds so far
                out = tmp_path / f"rec_{i}.mcap"
                through = lambda: _n_recorded(out)  # noqa: E731
            else:
                before = probe.count[ns]
                through = lambda: probe.count[ns] - before  # noqa: E731
            probe.active.add(ns)
            try:
                try:
                    wait_for(lambda: through() >= n_msgs or not proc.alive(), 90,
                             f"{label} #{i}: {n_msgs} messages through it")
                except TimeoutError as exc:  # what the probe sees of the node's graph
                    topics = {t: (len(probe.node.get_publishers_info_by_topic(t)),
                                  len(probe.node.get_subscriptions_info_by_topic(t)))
                              for t, _ in probe.node.get_topic_names_and_types()
                              if t.startswith(ns + "/")}
                    raise AssertionError(f"{exc}; {through()} so far; (publishers, "
                                         f"subscribers) seen by the probe: {topics}\n"
                                         f"{proc.log()}") from None
                assert proc.alive(), f"{label} #{i} exited early:\n{proc.log()}"
                t_int = time.monotonic()
                proc.signal(signal.SIGINT)
                code = proc.wait(20)
            finally:
                probe.active.discard(ns)
            timeline.append((label, i, t_int - t_start, time.monotonic() - t_int))
            results.append((label, i, code, proc.log()))
            if node == "recorder":
                assert mcaplog.is_complete(out), \
                    f"recorder #{i} (exit {code}): file not closed\n{proc.log()}"
                assert _n_recorded(out) >= n_msgs

        def worker(label, first):
            try:
                for i in range(first, N_STOPS, WORKERS_PER_KIND):
                    one_stop(label, i)
            except Exception as exc:  # reported by the main thread
                errors.append(f"{label}: {exc!r}")

        threads = [threading.Thread(target=worker, args=(k, w), daemon=True)
                   for k in kinds for w in range(WORKERS_PER_KIND)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(deadline(600))
        assert not errors, "\n".join(errors)
        assert len(results) == N_STOPS * len(kinds)
        bad = [(label, i, code, [s for s in FORBIDDEN if s in out])
               for label, i, code, out in results
               if code != 0 or any(s in out for s in FORBIDDEN)]
        assert not bad, (bad, [out[-1500:] for label, i, code, out in results
                               if (label, i, code) == bad[0][:3]])
        start_s = sorted(row[2] for row in timeline)
        stop_s = [row[3] for row in timeline]
        print(f"\n{len(results)} stops, all exit 0; start -> under load: median "
              f"{start_s[len(start_s) // 2]:.2f} s; SIGINT -> exit: max {max(stop_s):.2f} s; "
              f"test {time.monotonic() - t_test:.1f} s")
    finally:
        warm_starter.stop_started_since(n_children)   # none left on the domains
        for g in graphs:
            g.close()
        for c in claims:
            c.close()
