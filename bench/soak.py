"""Soak: the realtime graph with the recorder for N minutes, with faults on a schedule.

The graph is the default realtime one a user gets (plant realtime 1 ms with
its default parameters, estimator, controller semi-active, recorder), started
by the project's supervisor (:mod:`mrdrive_launch.supervisor`) on a claimed ROS
domain, DDS on loopback.  After a warm-up the soak injects, in turn, every
``--every`` s of wall time:

controller_kill    SIGKILL of the controller, restarted at once;
estimator_stop     SIGSTOP of the estimator for 0.5 s, then SIGCONT;
recorder_kill      SIGKILL of the recorder, restarted at once on a new file;
                   the killed file is recovered (``scripts/mrdrive recover``);
invalid_commands   40 DamperCommands on damper_command, 10 ms apart: 20 of mode
                   ``turbo`` (k = [1, 1]) and 20 with a NaN k (mode semi-active);
                   reaction: the plant's rejected count first rising on /diagnostics;
plant_pause        ``plant/change_state`` deactivate, 1 s held, activate.

Each fault's reaction and recovery are timed from the nodes' own log lines
(wall-time stamps of the ROS log): a fail-safe trip (``no valid
DamperCommand for T s (> limit)``; not the hold of a late controller, ``...
but stale ones keep arriving``), its release (``fail-safe released``), the plant's
``deactivated`` / ``activated again``, the recorder's ``recording ->``; the
rejections from the plant's ``/diagnostics`` counts (1 s resolution).

The report: the 1-minute load (``os.getloadavg``) over the run; per process
RSS at the start (``RSS_SETTLE_S`` = 10 s after the process's first log line:
its node is up; a node restarted under load imports for longer than that) and
the end, and its growth; the plant's
published, skipped, late, stale and rejected counts and fail-safe trips (from
its statistics line at stop), trips outside every fault's window
(spontaneous); every fault with its reaction and recovery [s]; and the
recordings: per recorder file the messages it said it had (the close line of a
cleanly stopped recorder; for a killed one its last ``/diagnostics`` report
sent at least ``chunk_flush_s`` + 0.1 s before the kill, i.e. everything
that must be in a chunk on disk) against the messages in the file (the
recovered file for a killed recorder).  ``lost`` is what the recorder had and
the file has not: it must be 0.  States published that no recorder received
(while none ran, or a recorder its peers did not deliver them to: ``starved``,
one that ran over 10 s without a state) are counted apart: they never reached
a recorder.  ``--faults`` picks the faults, ``--recorder-restart-delay`` waits
before the recorder's restart.

Usage: source scripts/env.sh && python bench/soak.py [--minutes 30] [--every 20]
           [--json] [--out DIR] [--faults recorder_kill,...] [--recorder-restart-delay S]
(``--minutes 10`` is the quick mode; DDS on loopback, a domain claimed in 200-229.)
"""
from __future__ import annotations

import argparse
import ast
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

FAULTS = ("controller_kill", "estimator_stop", "recorder_kill", "invalid_commands",
          "plant_pause")
#: RSS growth over the run called bounded: at most this many bytes, or this share of the start
RSS_BOUND_BYTES, RSS_BOUND_SHARE = 30e6, 0.10
#: the recorder's default topics, as named in its files
RECORDED = ("/drive_state", "/excitation_spectrum", "/damper_command", "/clock")
LOG_LINE = re.compile(r"^\[(\w+)\] \[(\d+\.\d+)\] \[([^\]]+)\]: (.*)$")
#: the plant's fail-safe trip (device/gate.py), not its "late, not silent" hold
#: ("no valid DamperCommand for 0.050 s, but stale ones keep arriving: ... held")
TRIP_LINE = r"no valid DamperCommand for [0-9.]+ s \(> "
#: a process's start RSS is read this long after its node is up (its first log line) [s]
RSS_SETTLE_S = 10.0


def rss_bytes(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def log_events(path: Path, pattern: str) -> list[float]:
    """Wall times [s, unix] of the log lines of ``path`` matching ``pattern``."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text(errors="replace").splitlines():
        m = LOG_LINE.match(line)
        if m and re.search(pattern, m.group(4)):
            out.append(float(m.group(2)))
    return out


def first_log_time(path) -> float | None:
    """Wall time [s, unix] of the first ROS log line of ``path`` (the node is
    up: its imports and set-up are done), or None before it."""
    try:
        with open(path, errors="replace") as f:
            for line in f:
                m = LOG_LINE.match(line.rstrip("\n"))
                if m:
                    return float(m.group(2))
    except OSError:
        pass
    return None


def first_after(times: list[float], t0: float, before: float | None = None) -> float | None:
    for t in sorted(times):
        if t >= t0 and (before is None or t < before):
            return t
    return None


def _like_the_loop():
    """A ``preexec_fn`` giving a child the highest SCHED_FIFO priority the
    loop's nodes ask for (mrdrive_common.scheduling's table), or None where
    none is asked for.  Decided here, in the parent: a forked child must not
    import."""
    from mrdrive_common.scheduling import priorities

    table, _default = priorities()
    if not table:
        return None
    prio = max(table.values())

    def preexec() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
        except OSError:
            pass   # not permitted: the normal policy
    return preexec


class Probe:
    """The soak's own node: /diagnostics in, invalid commands and lifecycle calls out."""

    def __init__(self, domain: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from lifecycle_msgs.srv import ChangeState
        from mrdrive_common import contract
        from mrdrive_msgs.msg import DamperCommand

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node("soak_probe", context=self.ctx)
        self.lock = threading.Lock()
        self.latest: dict[str, tuple[float, dict]] = {}     # status name -> (wall, values)
        self.recorder_reports: list[tuple[float, dict]] = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag,
                                      contract.DIAGNOSTICS_QOS)
        self.pub = self.node.create_publisher(DamperCommand, contract.DAMPER_COMMAND,
                                              contract.COMMAND_QOS)
        self.change = self.node.create_client(ChangeState, "/plant/change_state")
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while self.running and self.ctx.ok():
            self.executor.spin_once(timeout_sec=0.1)

    def _on_diag(self, msg):
        now = time.time()
        with self.lock:
            for st in msg.status:
                values = {kv.key: kv.value for kv in st.values}
                values["_level"] = int.from_bytes(st.level, "little") if isinstance(
                    st.level, bytes) else int(st.level)
                values["_message"] = st.message
                self.latest[st.name] = (now, values)
                if st.name.startswith("recorder"):
                    self.recorder_reports.append((now, values))

    def value(self, name_prefix: str, key: str):
        with self.lock:
            for name, (_, values) in self.latest.items():
                if name.startswith(name_prefix) and key in values:
                    return values[key]
        return None

    def invalid_commands(self, n: int = 20) -> int:
        from mrdrive_msgs.msg import DamperCommand

        sent = 0
        for i in range(2 * n):
            c = DamperCommand()
            c.damper_names = ["damper_1", "damper_2"]
            if i % 2 == 0:
                c.mode, c.k = "turbo", [1.0, 1.0]
            else:
                c.mode, c.k = "semi-active", [float("nan"), 1.0]
            self.pub.publish(c)
            sent += 1
            time.sleep(0.01)   # the command QoS keeps 10: no burst past it
        return sent

    def transition(self, transition_id: int, timeout: float = 30.0) -> bool:
        from lifecycle_msgs.srv import ChangeState

        if not self.change.wait_for_service(timeout_sec=timeout):
            return False
        req = ChangeState.Request()
        req.transition.id = transition_id
        fut = self.change.call_async(req)
        deadline = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        return bool(fut.done() and fut.result() is not None and fut.result().success)

    def close(self):
        self.running = False
        self.thread.join(5)
        self.executor.shutdown()
        self.node.destroy_node()
        self.ctx.try_shutdown()


class Soak:
    def __init__(self, args, out: Path):
        from mrdrive_launch.domains import claim_domain
        from mrdrive_launch.supervisor import Supervisor, loopback_env

        self.args, self.out = args, out
        self.claim = claim_domain(200, 229)
        self.domain = self.claim.domain_id
        self.env = loopback_env(self.domain)
        self.logs = out / "logs"
        self.sup = Supervisor(env=self.env, log_dir=self.logs, hold_fds=(self.claim.fileno(),))
        self.procs: dict[str, object] = {}       # role -> current Managed
        self.instances: list[dict] = []          # every process started: name, role, rss
        self.recordings: list[dict] = []
        self.faults: list[dict] = []
        self.loads: list[float] = []
        self.ctl_args = ["-p", "use_sim_time:=true", "-p", "rig:=nominal",
                         "-p", "mode:=semi-active"]
        self.n = {"controller": 0, "recorder": 0}

    # -- processes ---------------------------------------------------------------------
    def _start(self, role: str, name: str, pkg: str, exe: str, ros_args: list[str]):
        m = self.sup.start(name, pkg, exe, ros_args=ros_args)
        self.procs[role] = m
        self.instances.append({"name": name, "role": role, "pid": m.proc.pid,
                               "started": time.time(), "up": None, "rss_start": None,
                               "rss_end": None, "rss_max": 0, "m": m})
        return m

    def start_recorder(self):
        i = self.n["recorder"]
        self.n["recorder"] += 1
        path = self.out / f"rec_{i}.mcap"
        self._start("recorder", f"recorder_{i}", "mrdrive_common", "recorder",
                    ["-p", f"output:={path}", "-p", "rig:=nominal"]
                    # a restart joins a running graph: the data watch (docs/recording.md)
                    + (["-p", "resubscribe_after_s:=5.0"] if i > 0 else []))
        self.recordings.append({"file": str(path), "started": time.time(), "killed": None,
                                "recovered": None, "said": None, "said_how": None})

    def start_controller(self):
        i = self.n["controller"]
        self.n["controller"] += 1
        self._start("controller", f"controller_{i}", "mrdrive_controller", "controller",
                    self.ctl_args)

    def _log(self, role: str) -> Path:
        return self.procs[role].log_path

    def sample(self, final: bool = False):
        self.loads.append(os.getloadavg()[0])
        for inst in self.instances:
            if inst["m"].alive():
                rss = rss_bytes(inst["pid"])
                if rss is None:
                    continue
                if inst["rss_start"] is None:
                    if inst["up"] is None:
                        inst["up"] = first_log_time(inst["m"].log_path)
                    if inst["up"] is not None and time.time() - max(
                            inst["started"], inst["up"]) > RSS_SETTLE_S:
                        inst["rss_start"] = rss
                inst["rss_max"] = max(inst["rss_max"], rss)
                inst["rss_end"] = rss

    def wait(self, seconds: float):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            dead = [i["name"] for i in self.instances
                    if not i["m"].alive() and not i.get("expected_end")]
            if dead:
                raise RuntimeError(f"soak: {dead} exited on its own: "
                                   + self.procs_by_name(dead[0]).log_tail())
            time.sleep(min(1.0, max(0.0, end - time.monotonic())))
            self.sample()

    def procs_by_name(self, name):
        return next(i["m"] for i in self.instances if i["name"] == name)

    def _mark_ended(self, m):
        for inst in self.instances:
            if inst["m"] is m:
                inst["expected_end"] = True
                inst["ended"] = time.time()

    # -- faults --------------------------------------------------------------------------
    def controller_kill(self) -> dict:
        m = self.procs["controller"]
        self._mark_ended(m)
        t0 = time.time()
        os.killpg(m.proc.pid, signal.SIGKILL)
        m.proc.wait(10)
        self.start_controller()
        return {"t0": t0, "restarted": time.time()}

    def estimator_stop(self) -> dict:
        m = self.procs["estimator"]
        t0 = time.time()
        os.kill(m.proc.pid, signal.SIGSTOP)
        time.sleep(0.5)
        os.kill(m.proc.pid, signal.SIGCONT)
        return {"t0": t0, "resumed": time.time()}

    def recorder_kill(self) -> dict:
        m = self.procs["recorder"]
        rec = self.recordings[-1]
        self._mark_ended(m)
        t0 = time.time()
        os.killpg(m.proc.pid, signal.SIGKILL)
        m.proc.wait(10)
        rec["killed"] = t0
        if self.args.recorder_restart_delay > 0:
            time.sleep(self.args.recorder_restart_delay)
        self.start_recorder()
        # recover the cut file
        # at the loop's priority: a SCHED_OTHER process beside a SCHED_FIFO graph that
        # needs more than the cores gets ~5 % of a core (docs/nodes.md), and a recover
        # at load 36 did not finish in 300 s
        try:
            res = subprocess.run([str(ROOT / "scripts" / "mrdrive"), "recover", rec["file"]],
                                 capture_output=True, text=True, env=self.env, timeout=600,
                                 preexec_fn=_like_the_loop())
        except subprocess.TimeoutExpired:
            rec["recover_rc"], rec["recover_said"] = None, "timed out after 600 s"
            rec["recovered"] = None
            return {"t0": t0, "restarted": self.recordings[-1]["started"]}
        rec["recover_rc"] = res.returncode
        rec["recover_said"] = (res.stderr.strip().splitlines() or [""])[-1][:300]
        lines = res.stdout.strip().splitlines()
        rec["recovered"] = lines[-1] if res.returncode == 0 and lines else None
        return {"t0": t0, "restarted": self.recordings[-1]["started"]}

    def invalid_commands(self) -> dict:
        before = int(self.probe.value("plant", "rejected commands (invalid) total") or 0)
        t0 = time.time()
        sent = self.probe.invalid_commands()
        # the plant's /diagnostics count (1 s resolution): when it first rose, and how
        # many it counted (the command QoS keeps 10: a starved plant can miss some)
        seen, now = None, before
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and now < before + sent:
            now = int(self.probe.value("plant", "rejected commands (invalid) total") or 0)
            if now > before and seen is None:
                seen = time.time()
            time.sleep(0.05)
        return {"t0": t0, "sent": sent, "rejected": now - before, "counted": seen}

    def plant_pause(self) -> dict:
        t0 = time.time()
        ok_d = self.probe.transition(4)   # deactivate
        time.sleep(1.0)
        t1 = time.time()
        ok_a = self.probe.transition(3)   # activate
        return {"t0": t0, "activate": t1, "ok": ok_d and ok_a}

    def judge(self, f: dict, next_t0: float | None) -> None:
        """Reaction and recovery [s] of fault ``f`` from the log lines."""
        plant_log = self.logs / "plant.log"
        trips = log_events(plant_log, TRIP_LINE)
        releases = log_events(plant_log, r"fail-safe released")
        t0, kind = f["t0"], f["fault"]
        end = next_t0
        react = recover = None
        if kind in ("controller_kill", "estimator_stop"):
            trip = first_after(trips, t0, end)
            react = None if trip is None else trip - t0
            after = f.get("restarted") or f.get("resumed")
            rel = first_after(releases, max(after, trip or t0), end)
            recover = None if rel is None else rel - after
            f["recover_from"] = "restart" if kind == "controller_kill" else "SIGCONT"
        elif kind == "recorder_kill":
            rec_on = None
            for r in self.recordings:
                if r["started"] >= f["restarted"] - 1e-3:
                    name = Path(r["file"]).stem.replace("rec_", "recorder_")
                    rec_on = first_after(log_events(self.logs / f"{name}.log",
                                                    r"recording ->"), t0)
                    break
            recover = None if rec_on is None else rec_on - t0
            f["recover_from"] = "kill (the new recorder recording)"
        elif kind == "invalid_commands":
            # reaction: all of them counted as rejected on /diagnostics; nothing to recover
            # (the controller's valid commands kept coming); a trip here would be a failure
            react = None if f.get("counted") is None else f["counted"] - t0
            f["recover_from"] = "- (rejected, nothing applied)"
        elif kind == "plant_pause":
            held = first_after(log_events(plant_log, r"deactivated, held"), t0, end)
            react = None if held is None else held - t0
            on = first_after(log_events(plant_log, r"activated again"), f["activate"], end)
            trip = first_after(trips, f["activate"], end)
            rel = first_after(releases, trip, end) if trip is not None else None
            last = rel if trip is not None else on
            recover = None if last is None else last - f["activate"]
            f["recover_from"] = "activate"
        f["trips_in_window"] = sum(1 for t in trips if t0 <= t < (end or 1e18))
        f["react_s"], f["recover_s"] = react, recover

    # -- the run ---------------------------------------------------------------------------
    def run(self) -> dict:
        from mrdrive_launch.supervisor import wait_until

        a = self.args
        t_start = time.time()
        self.loads.append(os.getloadavg()[0])
        self.start_recorder()
        self._start("estimator", "estimator", "mrdrive_controller", "estimator", self.ctl_args)
        self.start_controller()
        self._start("plant", "plant", "mrdrive_sim", "plant",
                    ["-p", "rig:=nominal", "-p", "time_mode:=realtime",
                     "-p", "min_subscribers:=3"])
        self.probe = Probe(self.domain)
        plant_log = self.logs / "plant.log"
        wait_until(lambda: log_events(plant_log, r"motor on \(t = 0\)"), 180, 0.5,
                   "the plant's motor start")
        t_on = time.time()
        self.wait(a.warmup)
        end = t_on + 60.0 * a.minutes
        i = 0
        while time.time() + a.every < end:
            kind = a.faults[i % len(a.faults)]
            f = getattr(self, kind)()
            f["fault"] = kind
            f["n"] = i
            f["load1"] = round(os.getloadavg()[0], 2)
            self.faults.append(f)
            self.wait(max(0.0, f["t0"] + a.every - time.time()))
            i += 1
        self.wait(max(0.0, end - time.time()))
        self.sample()
        for inst in self.instances:
            if inst["m"].alive():
                inst["rss_end"] = rss_bytes(inst["pid"]) or inst["rss_end"]
        for j, f in enumerate(self.faults):
            self.judge(f, self.faults[j + 1]["t0"] if j + 1 < len(self.faults) else None)
        # stop: plant first (its statistics line), then the others; the recorder closes its file
        t_stop = time.time()
        codes = {}
        for role in ("plant", "controller", "estimator", "recorder"):
            m = self.procs[role]
            self._mark_ended(m)
            codes[m.name] = self.sup.stop(m, timeout=20.0)
        self.probe.close()
        self.sup.stop_all()
        self.claim.close()
        return self.report(t_start, t_on, t_stop, codes)

    # -- the report ---------------------------------------------------------------------
    def _file_counts(self, path: str) -> tuple[dict, set]:
        from mrdrive_core.io.mcaplog import read_messages

        counts, stamps = {}, set()
        for topic, _type, _t, data in read_messages(path):
            counts[topic] = counts.get(topic, 0) + 1
            if topic.endswith("drive_state") and len(data) >= 12:
                import struct
                sec, nsec = struct.unpack_from("<iI", data, 4)
                stamps.add(sec * 1_000_000_000 + nsec)
        return counts, stamps

    def report(self, t_start, t_on, t_stop, codes) -> dict:
        plant_text = (self.logs / "plant.log").read_text(errors="replace")
        found = re.findall(r"\]: \w+ \([^)]*\) statistics: (\{.*\})", plant_text)
        st = json.loads(found[-1]) if found else {}
        trips = log_events(self.logs / "plant.log", TRIP_LINE)
        windows = [(f["t0"], f["t0"] + (f.get("recover_s") or 0.0) + 2.0 + 1.0)
                   for f in self.faults]
        spont = [t for t in trips if not any(lo <= t <= hi for lo, hi in windows)]
        chunk_flush_s = 0.25
        recs, all_states, lost_total = [], set(), 0
        for r in self.recordings:
            name = Path(r["file"]).stem.replace("rec_", "recorder_")
            if r["killed"] is None:   # stopped cleanly: its close line
                m = re.findall(r"recorder: closed \S+ \((\{.*\})\)",
                               (self.logs / f"{name}.log").read_text(errors="replace"))
                said = ast.literal_eval(m[-1]) if m else None
                how, path = "close line", r["file"]
            else:
                safe = r["killed"] - chunk_flush_s - 0.1
                reps = [v for t, v in self.probe.recorder_reports
                        if t <= safe and v.get("file") == r["file"]]
                said = ({k[len("written "):]: int(v) for k, v in reps[-1].items()
                         if k.startswith("written ")} if reps else {})
                how, path = (f"last /diagnostics report >= {chunk_flush_s + 0.1:g} s before "
                             "the kill"), r["recovered"]
            counts, stamps = self._file_counts(path) if path else ({}, set())
            all_states |= stamps
            lost = {}
            for topic, n in (said or {}).items():
                key = topic if topic in counts else "/" + topic.lstrip("/")
                lost[topic] = max(0, int(n) - counts.get(key, 0))
            lost_total += sum(lost.values())
            lived = (r["killed"] or t_stop) - r["started"]
            recs.append({"file": path, "recorder": name, "killed": r["killed"] is not None,
                         "lived_s": round(lived, 1),
                         # ran for 10 s or more and received no state: its peers never
                         # delivered drive_state to it (not a loss of what it received)
                         "starved": lived > 10.0 and len(stamps) == 0,
                         # topics it ran over 10 s without (a peer never delivered them)
                         "topics_missing": sorted(t for t in RECORDED if lived > 10.0
                                                  and not counts.get(t)),
                         "recover_rc": r.get("recover_rc"), "recover_said": r.get("recover_said"),
                         "had": said, "had_from": how,
                         "in_file": counts, "states_in_file": len(stamps), "lost": lost,
                         "said_missing": said is None})
        rss = []
        for inst in self.instances:
            s0, s1 = inst["rss_start"], inst["rss_end"]
            growth = None if s0 is None or s1 is None else s1 - s0
            rss.append({"process": inst["name"], "rss_start_mb": s0 and s0 / 1e6,
                        "rss_end_mb": s1 and s1 / 1e6, "rss_max_mb": inst["rss_max"] / 1e6,
                        "growth_mb": None if growth is None else growth / 1e6,
                        "bounded": None if growth is None else
                        growth <= max(RSS_BOUND_BYTES, RSS_BOUND_SHARE * s0),
                        "lived_s": round(inst.get("ended", t_stop) - inst["started"], 1)})
        faults = [{k: (round(v, 4) if isinstance(v, float) else v) for k, v in f.items()
                   if k not in ("t0", "restarted", "resumed", "activate", "counted")}
                  | {"at_s": round(f["t0"] - t_on, 2)} for f in self.faults]
        published = st.get("published", 0)
        return {
            "minutes": self.args.minutes, "every_s": self.args.every, "domain": self.domain,
            "out": str(self.out),
            "load1": {"min": min(self.loads), "max": max(self.loads),
                      "mean": sum(self.loads) / len(self.loads)},
            "cpus": os.cpu_count(), "wall_s": round(t_stop - t_on, 1),
            "exit_codes": codes,
            "plant": {k: st.get(k) for k in (
                "published", "overruns", "late_states", "skipped_fraction", "stale", "rejected",
                "valid", "failsafe_trips", "ignored_inactive", "latency_p50_s", "latency_p99_s",
                "speed", "age_limit_widened", "age_limit_max_periods", "degraded")},
            "late_fraction": st.get("late_states", 0) / max(1, published + st.get("overruns", 0)),
            "stale_fraction": st.get("stale", 0) / max(1, st.get("stale", 0) + st.get("valid", 0)),
            "trips_spontaneous": len(spont), "trips_total_logged": len(trips),
            "faults": faults, "rss": rss,
            "rss_bounded": all(r["bounded"] is not False for r in rss),
            "recordings": recs, "states_recorded": len(all_states),
            "states_not_recorded": max(0, published - len(all_states)),
            "recorders_starved": sum(1 for x in recs if x["starved"]),
            "recorders_missing_a_topic": sum(1 for x in recs if x["topics_missing"]),
            "lost": lost_total,
            "nothing_lost": lost_total == 0 and not any(r["said_missing"] for r in recs),
        }


def print_table(r: dict) -> None:
    p = r["plant"]
    print(f"soak {r['minutes']:g} min (faults every {r['every_s']:g} s), domain {r['domain']}, "
          f"load {r['load1']['min']:.1f}-{r['load1']['max']:.1f} (mean "
          f"{r['load1']['mean']:.1f}) on {r['cpus']} cpus; {r['wall_s']} s")
    print(f"plant: {p['published']} states, skipped {p['overruns']} "
          f"({100 * (p['skipped_fraction'] or 0):.3f} %), late {p['late_states']} "
          f"({100 * r['late_fraction']:.2f} %), stale {p['stale']} "
          f"({100 * r['stale_fraction']:.2f} %), rejected {p['rejected']}, trips "
          f"{p['failsafe_trips']} ({r['trips_spontaneous']} outside the faults), "
          f"degraded {p['degraded']} (age limit up to {p['age_limit_max_periods']} periods)")
    print(f"{'fault':<18}{'at s':>8}{'react s':>9}{'recover s':>11}{'trips':>6}{'load':>7}  "
          "recovery from / detail")
    for f in r["faults"]:
        fmt = (lambda v: "-" if v is None else f"{v:.3f}")
        detail = f["recover_from"]
        if f["fault"] == "invalid_commands":
            detail = f"{f['rejected']} of {f['sent']} counted rejected"
        print(f"{f['fault']:<18}{f['at_s']:>8.1f}{fmt(f['react_s']):>9}"
              f"{fmt(f['recover_s']):>11}{f['trips_in_window']:>6}{f['load1']:>7}  {detail}")
    print(f"{'process':<16}{'RSS start MB':>13}{'end MB':>8}{'growth':>8}  bounded")
    for x in r["rss"]:
        fmt = (lambda v: "-" if v is None else f"{v:.1f}")
        print(f"{x['process']:<16}{fmt(x['rss_start_mb']):>13}{fmt(x['rss_end_mb']):>8}"
              f"{fmt(x['growth_mb']):>8}  {x['bounded']}")
    for rec in r["recordings"]:
        print(f"{Path(rec['file'] or '?').name} ({rec['lived_s']} s"
              f"{', STARVED: no state received' if rec['starved'] else ''}"
              f"{', missing ' + ','.join(rec['topics_missing']) if rec['topics_missing'] else ''}"
              f"): had {rec['had']} "
              f"({rec['had_from']}), in file {rec['in_file']}, lost {rec['lost']}")
    print(f"states recorded {r['states_recorded']}, published but never received by a "
          f"recorder {r['states_not_recorded']} (recorders that ran > 10 s without a state: "
          f"{r['recorders_starved']}, without one of its topics: "
          f"{r['recorders_missing_a_topic']}); nothing that reached a recorder lost: "
          f"{r['nothing_lost']}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0,
                    help="wall minutes from the motor start (default 30; 10 = quick mode)")
    ap.add_argument("--every", type=float, default=20.0, help="wall s between two faults")
    ap.add_argument("--warmup", type=float, default=15.0, help="wall s before the first fault")
    ap.add_argument("--out", default=None, help="folder of the recordings and logs "
                    "(default a new temporary one)")
    ap.add_argument("--faults", default=",".join(FAULTS),
                    help="comma-separated faults to inject, in turn (default all: "
                    + ", ".join(FAULTS) + ")")
    ap.add_argument("--recorder-restart-delay", type=float, default=0.0, metavar="S",
                    help="wall s between the recorder's kill and its restart (default 0)")
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    args = ap.parse_args()
    args.faults = [f for f in args.faults.split(",") if f]
    unknown = [f for f in args.faults if f not in FAULTS]
    if unknown or not args.faults:
        print(f"soak: --faults: unknown {unknown}; choose from {list(FAULTS)}", file=sys.stderr)
        return 2
    if not (args.minutes > 0 and args.every > 0 and args.warmup >= 0):
        print("soak: --minutes and --every must be > 0, --warmup >= 0", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="mrdrive-soak-"))
    out.mkdir(parents=True, exist_ok=True)
    soak = Soak(args, out)
    try:
        result = soak.run()
    finally:
        soak.sup.stop_all()
    if args.json:
        print(json.dumps(result))
    else:
        print_table(result)
    return 0 if result["nothing_lost"] else 1


if __name__ == "__main__":
    sys.exit(main())
