"""Closed-loop latency, skips and speed of the node graph, against the rclpy floor.

In one run, side by side on the same machine:

1. the floor (bench/relay_floor.py): three minimal rclpy processes relaying
   DriveState -> ExcitationSpectrum -> DamperCommand -> back with the
   contract's QoS and the real message sizes, no computation,
   SingleThreadedExecutor (whatever MRDRIVE_EXECUTOR the graph runs with;
   ``--floor-events`` measures the EventsExecutor relay too), the next
   state sent when the loop closed;
2. the installed graph (plant, estimator, controller, recorder) for each
   run of ``--runs``: ``time_mode:period_ms:command_every[:c]`` (``c``:
   estimator and controller in one process; default
   realtime 1 ms, realtime 5 ms, lockstep 1 ms, and lockstep 1 ms with one
   command per 10 states);
3. the ROS-free batch core (plant.simulate + the same controller) at a 1 ms
   control period.

Per graph run: loop latency p50/p99 (the plant: state published -> the
command answering it received) and their ratio to the floor's, skipped
states (realtime), fail-safe trips, stale and rejected commands, sim s per
wall s (and states per wall s as a ratio to the floor's loops per wall s),
and the CPU time per state of each node (process CPU from the first to the
last message, from each node's statistics line at stop).  The 1-minute
load average is printed next to each measurement (the machine is shared).

``--hogs 1,3``: every run once per entry, with that many CPU hogs
(``python3 -c 'while True: pass'``) started by the bench 5 s before the graph
and stopped after it (the 1-minute load is recorded before and after each
run).  A run spec's option ``fixed`` runs the plant with
``widen_age_to_periods=0`` and the estimator with ``max_decimation`` = its
decimation: the fixed command age limit and command rate of the graph
before the graceful degradation (docs/nodes.md), so ``realtime:1:1:fixed``
and ``realtime:1:1`` compare before and after side by side; ``nohold`` runs
the plant with ``slow_command_timeout_s=0`` (a late controller trips the
fail-safe after ``command_timeout_s`` as a silent one does); ``noscale`` runs
it with ``scale_command_timeout=false`` (the silence time-out stays
``command_timeout_s`` at a lowered command rate).  ``--no-floor``
skips the relay floor.  ``old`` runs the graph with the defaults before
issue 24's change (``MRDRIVE_SCHED_FIFO=off``, ``joint_states_every`` and
``clock_every`` 1), so ``realtime:1:1:old,realtime:1:1`` compares old and new
defaults side by side; ``nofifo`` only turns the default SCHED_FIFO off; ``plantfifo`` leaves it on
for the plant and the recorder only (estimator and controller SCHED_OTHER);
``fifoequal`` puts every node of the loop at the plant's priority 20;
``reclow`` puts the recorder below the loop (priority 10, the loop's nodes
at 20), ``plantup`` the plant above it (21, the others at 20), ``tiered``
both (plant 21, estimator and controller 20, recorder 10).

``--mode receding`` (or any mode) with ``--law-params JSON`` (the
controller's ``law_params``) and ``--score``: each graph run's dynamic RMS
as % of the batch core's uncontrolled run over the paper's window (the
recorded states; skipped ones interpolated), beside the batch core's run of
the same mode and law parameters; the controller's decision cost (its CPU
per command) is in ``cpu_per_state_s`` and ``controller_cpu_per_command_s``,
and a law's own (``decision_cost``, mode receding: each decision's CPU on its
thread and wall time, p50 / p99 / max) in ``controller_decision_cost``.
``--load-phases``: the runs (and their scores) again at each of the
scoreboard's 8 load phases (``experiments.phases.SCORE_PHASES``, the rig
file written with ``load.phase_rad`` changed), scored against each phase's
own uncontrolled run; ``load_phases`` in the JSON has every phase's runs and
score, and the mean, min and max per run spec of the graph's and the batch
core's figures over the phases, beside the offline limit's at the same
phases (``scoreboard.limit_phase_spread``: from the disk cache, else
computed after the graph runs, about 100-140 s on 2 cores; ``--no-limit``:
only from the cache).
A receding controller can take over a minute to build on a loaded machine;
the plant starts anyway after ``start_timeout_s`` (60 s), so give it
``--plant-param start_timeout_s=900.0``.

Usage: source scripts/env.sh && python bench/bench_graph.py [--duration 2]
           [--runs realtime:1:1,lockstep:1:10] [--floor-loops 2000] [--timer-floor 30] [--json]
           [--plant-param joint_states_every=10 ...] [--no-batch] [--hogs 1,3] [--no-floor]
           [--mode receding --law-params '{"horizon": 20}' --score] [--rig FILE]
           [--load-phases [--no-limit]]
(DDS stays on loopback; domains 150-159.)
"""
from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "scripts"))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

DEFAULT_RUNS = "realtime:1:1,realtime:5:1,lockstep:1:1,lockstep:1:10"
NODES = ("plant", "estimator", "controller", "recorder")


def _executor() -> str:
    """The executor the graph's node processes use (mrdrive_common.executors)."""
    from mrdrive_common.executors import DEFAULT_EXECUTOR, EXECUTOR_ENV

    return os.environ.get(EXECUTOR_ENV, DEFAULT_EXECUTOR)


def load1() -> float:
    return round(os.getloadavg()[0], 2)


def floor(loops: int, executor: str = "single") -> dict:
    """The relay floor: loop latency p50/p99 [s], loops per s, CPU per loop
    (on a free domain of `mrdrive run`'s range, held while it runs)."""
    from mrdrive_launch.domains import claim_domain, run_range

    with claim_domain(*run_range()) as claim:
        return _floor(claim.domain_id, loops, executor)


def _floor(domain: int, loops: int, executor: str) -> dict:
    from mrdrive_launch.supervisor import loopback_env

    env = loopback_env(domain)
    cmd = [sys.executable, str(HERE / "relay_floor.py")]
    relays = {r: subprocess.Popen(cmd + [r, "--seconds", "600", "--executor", executor],
                                  env=env, text=True,
                                  stdout=subprocess.PIPE, start_new_session=True)
              for r in ("estimator", "controller")}
    try:
        load = load1()
        out = subprocess.run(cmd + ["plant", "--loops", str(loops), "--executor", executor],
                             env=env, text=True,
                             capture_output=True, timeout=600)
        res = json.loads(out.stdout.strip().splitlines()[-1])
    finally:
        for p in relays.values():
            os.killpg(p.pid, signal.SIGTERM)
        for r, p in relays.items():
            text, _ = p.communicate(timeout=30)
            try:
                res[f"{r}_cpu_per_loop_s"] = json.loads(text.strip().splitlines()[-1])[
                    "cpu_per_message_s"]
            except (ValueError, IndexError):
                res[f"{r}_cpu_per_loop_s"] = None
    res["load1"] = load
    return res


def statistics(log_dir: Path) -> dict:
    """{node: its last ``<node> (<why>) statistics: {json}`` line} of a graph
    run's logs; estimator and controller in one process (one log) count as
    one node ``estimator_controller`` (their CPU is the process's)."""
    out = {}
    for f in sorted(log_dir.glob("*.log")):
        found = re.findall(r"\]: (\w+) \([^)]*\) statistics: (\{.*\})",
                           f.read_text(errors="replace"))
        per_file = {node: json.loads(text) for node, text in found}
        if len(per_file) > 1:
            per_file = {f.stem: max(per_file.values(), key=lambda d: d.get("cpu_s", 0.0))}
        out.update(per_file)
    return out


def start_hogs(n: int) -> list[subprocess.Popen]:
    """``n`` busy processes (``while True: pass``), each in its own session."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"],
                             start_new_session=True) for _ in range(n)]


def stop_hogs(hogs: list[subprocess.Popen]) -> None:
    for h in hogs:
        h.kill()
        h.wait()


#: ``old``: the defaults before issue 24's change (SCHED_FIFO off, the
#: JointState mirror and /clock with every state)
OLD_PLANT_DEFAULTS = {"joint_states_every": 1, "clock_every": 1}
SCHED_ENV = "MRDRIVE_SCHED_FIFO"
#: run options that set MRDRIVE_SCHED_FIFO for one graph (module doc)
SCHED_OPTIONS = {
    "old": "off",
    "nofifo": "off",
    "plantfifo": "plant=20,recorder=20",   # estimator and controller SCHED_OTHER
    "fifoequal": "plant=20,estimator=20,controller=20,recorder=20",
    "reclow": "plant=20,estimator=20,controller=20,recorder=10",
    "plantup": "plant=21,estimator=20,controller=20,recorder=20",
    "tiered": "plant=21,estimator=20,controller=20,recorder=10",
}


def graph_run(spec: str, duration: float, out: Path, domain: int, rig: str, mode: str,
              plant_params: dict, hogs: int = 0, controller_params: dict | None = None,
              timeout_s: float | None = None, repeat: int = 0, tag: str = "") -> dict:
    from mrdrive_launch.graph import run_graph

    tm, period_ms, every, *opt = spec.split(":")
    period, every = float(period_ms) * 1e-3, int(every)
    params = dict(plant_params)
    est_params = {}
    sched_before = os.environ.get(SCHED_ENV)
    if "old" in opt:
        params = {**OLD_PLANT_DEFAULTS, **params}
    for name, table in SCHED_OPTIONS.items():
        if name in opt:
            os.environ[SCHED_ENV] = table
    if "fixed" in opt:   # the graph before the graceful degradation: fixed age limit and rate
        params["widen_age_to_periods"] = 0.0
        est_params["max_decimation"] = every
    if "nohold" in opt:  # no hold of the fail-safe for a late controller (before it came)
        params["slow_command_timeout_s"] = 0.0
    if "noscale" in opt:  # the silence time-out not scaled with a lowered command rate
        params["scale_command_timeout"] = False
    running = start_hogs(hogs)
    try:
        if hogs:
            time.sleep(5.0)
        load = load1()
        r = run_graph(rig, mode, duration, out, time_mode=tm, domain_id=domain,
                      name=(f"{tag}_" if tag else "") + f"{spec.replace(':', '_')}_hogs{hogs}"
                      + (f"_{repeat}" if repeat else ""), control_period_s=period,
                      command_every=every, plant_params=params, combined="c" in opt,
                      estimator_params=est_params, controller_params=controller_params,
                      timeout_s=timeout_s)
        load_after = load1()
    finally:
        stop_hogs(running)
        if sched_before is None:
            os.environ.pop(SCHED_ENV, None)
        else:
            os.environ[SCHED_ENV] = sched_before
    st = statistics(r.log_dir)
    p = st["plant"]
    states = max(1, p["published"])
    cpu = {n: (s.get("cpu_s", 0.0) / states) for n, s in st.items()}
    e = st.get("estimator") or st.get("estimator_controller") or {}
    c = st.get("controller") or {}
    return {"run": spec, "mcap": str(r.mcap), "sched_fifo": _fifo_lines(r.log_dir),
            "recorded_states": _recorded_states(r.mcap),
            "controller_cpu_per_command_s": c.get("cpu_per_message_s"),
            "controller_backlog_dropped": c.get("backlog_dropped"),
            # a law with decision_cost (mode receding): its decisions' count and CPU on
            # their thread / wall time p50, p99, max [s]
            "controller_decision_cost": next(iter((c.get("decision_cost") or {}).values()),
                                             None),
            "controller_commands": c.get("messages"),
            "valid_commands": p.get("valid"),
            "planned_delay_commands": p.get("planned_delay_commands"), "time_mode": tm, "period_s": period, "command_every": every,
            "duration_s": duration, "latency_p50_s": p["latency_p50_s"],
            "latency_p99_s": p["latency_p99_s"], "answered": p["latency_n"],
            "states": p["published"], "skipped_states": p["overruns"],
            "skipped_fraction": p["skipped_fraction"],
            "late_states": p.get("late_states", 0),
            "late_fraction": p.get("late_states", 0) / max(1, p["overruns"] + p["published"]),
            "tick_late_max_s": p.get("tick_late_p100_s"),
            "failsafe_trips": p["failsafe_trips"],
            "failsafe_trips_per_min": p["failsafe_trips"] / max(1e-9, p["wall_s"] / 60.0),
            "stale_commands": p["stale"], "rejected_commands": p["rejected"],
            "stale_fraction": p["stale"] / max(1, p["stale"] + p["valid"]),
            "degraded": p.get("degraded"), "age_limit_widened": p.get("age_limit_widened"),
            "slow_holds": p.get("slow_holds"), "scaled_holds": p.get("scaled_holds"),
            "dropped_periods": p.get("dropped_periods"),
            "answers_deferred": e.get("answers_deferred"),
            "age_limit_max_periods": p.get("age_limit_max_periods"), "hogs": hogs,
            "decimation_max_used": e.get("decimation_max_used"),
            "decimation_raised": e.get("decimation_raised"),
            "lockstep_timeouts": p["lockstep_timeouts"], "sim_s_per_wall_s": p["speed"],
            "states_per_wall_s": p["published"] / p["wall_s"] if p["wall_s"] else None,
            "cpu_per_state_s": cpu, "load1_before": load, "load1_after": load_after}


def _fifo_lines(log_dir: Path) -> dict:
    """{log name: its scheduling line} (SCHED_FIFO set, or refused)."""
    out = {}
    for f in sorted(log_dir.glob("*.log")):
        found = re.findall(r"scheduling: (.*)", f.read_text(errors="replace"))
        if found:
            out[f.stem] = found[0].strip()
    return out


def _recorded_states(mcap: Path) -> int | None:
    """How many distinct states the run's recording holds (None: unreadable)."""
    from mrdrive_core.io.runlog import read_run

    try:
        return int(len(read_run(mcap).data))
    except (OSError, ValueError):
        return None


def _uniform(trace, period_s: float):
    """A recorded trace on its uniform grid of ``period_s`` from its first
    state: the skipped states linearly interpolated (their count returned)."""
    import numpy as np

    from mrdrive_core.io.channels import Trace

    data = np.asarray(trace.data, dtype=float)
    t = data[:, 0]
    n = int(round((t[-1] - t[0]) / period_s)) + 1
    grid = t[0] + period_s * np.arange(n)
    if n == len(t) and np.allclose(t, grid, rtol=0.0, atol=1e-9):
        return trace, 0
    out = np.empty((n, data.shape[1]))
    out[:, 0] = grid
    for j in range(1, data.shape[1]):
        out[:, j] = np.interp(grid, t, data[:, j])
    return Trace(trace.schema, out, trace.settings), n - len(t)


def score_runs(rig_name: str, mode: str, runs: list, law_params: str | None,
               period_s: float = 1e-3) -> dict:
    """The paper's measure (dynamic RMS % of the batch core's uncontrolled
    run over the window) of each graph run's recording, and of the batch
    core's run of the same mode and law parameters; both recorded at the
    graph's 1 kHz."""
    from mrdrive_core.analysis.measures import WINDOW_S
    from mrdrive_core.experiments import closed_loop
    from mrdrive_core.experiments.report import run_trace
    from mrdrive_core.io.runlog import read_run
    from mrdrive_core.model.rig import load_rig

    rig = load_rig(rig_name)
    rate = 1.0 / period_s
    off, _ = closed_loop.run_mode(rig, "off", duration_s=WINDOW_S, output_rate_hz=rate)
    t0 = time.process_time()
    try:   # what the instruments read, as the graph publishes it (a sensed rig)
        batch, _ = closed_loop.run_mode(rig, mode, duration_s=WINDOW_S, output_rate_hz=rate,
                                        measured=True, law_params=law_params)
    except ValueError:   # ideal sensing: the plant's own outputs
        batch, _ = closed_loop.run_mode(rig, mode, duration_s=WINDOW_S, output_rate_hz=rate,
                                        law_params=law_params)
    batch_cpu = time.process_time() - t0
    results = {"batch": closed_loop.summarise(rig, {"off": off, mode: batch}).to_json()}
    out = {"batch_percent_of_off": results["batch"]["modes"][mode]["dynamic_percent_of_off"],
           "batch_cpu_s": batch_cpu, "runs": []}
    for r in runs:
        if abs(r["period_s"] - period_s) > 1e-12:
            out["runs"].append(None)
            continue
        try:
            trace, filled = _uniform(run_trace(read_run(r["mcap"]), rig), period_s)
        except ValueError as exc:   # e.g. a recording with no DriveState: one line, no score
            print(f"bench_graph: {r['run']}: not scored: {exc}", file=sys.stderr)
            out["runs"].append({"run": r["run"], "hogs": r["hogs"], "percent_of_off": None,
                                "not_scored": str(exc)})
            continue
        summary = closed_loop.summarise(rig, {"off": off, mode: trace}).to_json()
        out["runs"].append({"run": r["run"], "hogs": r["hogs"], "interpolated_states": filled,
                            "percent_of_off": summary["modes"][mode]["dynamic_percent_of_off"]})
    return out


def batch_speed(rig: str, mode: str, duration: float, every: int = 1,
                repeat: int = 3) -> float:
    """Simulated s per wall s of the batch closed loop, best of ``repeat``
    (the rig file parsed and the control set-up built before timing)."""
    from mrdrive_core.experiments import closed_loop
    from mrdrive_core.model.rig import load_rig

    rig = load_rig(rig)
    setup = closed_loop.control_setup(rig)
    closed_loop.run_mode(rig, mode, duration_s=0.01, setup=setup)  # JIT warm-up
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        closed_loop.run_mode(rig, mode, duration_s=duration, setup=setup, output_rate_hz=1000.0,
                             command_every=every)
        best = min(best, time.perf_counter() - t0)
    return duration / best


def _ratio(a, b):
    return None if a is None or not b else a / b


def phase_rig_files(rig_arg: str, out: Path) -> list[tuple[float, str]]:
    """[(phase [rad], rig file)] of ``rig_arg`` at each of the scoreboard's
    load phases, written under ``out``."""
    import yaml
    from mrdrive_core.experiments.phases import SCORE_PHASES, load_phase_rig
    from mrdrive_core.model.rig import load_rig

    base = load_rig(rig_arg)
    files = []
    for j, phase in enumerate(SCORE_PHASES):
        rig = load_phase_rig(base, phase)
        path = out / f"rig-phase{j}.yaml"
        path.write_text(yaml.safe_dump(rig.data, sort_keys=False))   # data has the name
        files.append((float(phase), str(path)))
    return files


def _stats(values: list) -> dict | None:
    """``scoreboard.spread`` of the figures that are there (None: none)."""
    from mrdrive_core.experiments.scoreboard import spread

    v = [x for x in values if x is not None]
    return spread(v) if v else None


def phase_summary(rig_arg: str, phases: list, limit: bool = True) -> dict:
    """Over the load phases' results [{"phase_rad", "runs", "score"}]: per run
    spec the mean, min and max of its graph figure (the mean of its scored
    runs at each phase), the batch core's figure likewise, and the offline
    limit's at the same phases (``scoreboard.limit_phase_spread``: read from
    the disk cache, else computed now, after every graph run; ``limit``
    False: only when all of them are in the cache, else None)."""
    from mrdrive_core.experiments import scoreboard
    from mrdrive_core.experiments.limit_runs import cached_limit
    from mrdrive_core.experiments.phases import load_phase_rig
    from mrdrive_core.model.rig import load_rig

    per_spec: dict = {}
    for ph in phases:
        scored: dict = {}
        for r in (ph["score"] or {}).get("runs", []):
            if r and r.get("percent_of_off") is not None:
                scored.setdefault(r["run"], []).append(r["percent_of_off"])
        for spec, v in scored.items():
            per_spec.setdefault(spec, []).append(sum(v) / len(v))
    base = load_rig(rig_arg)
    angles = [ph["phase_rad"] for ph in phases]
    cached = all(cached_limit(load_phase_rig(base, a)) is not None for a in angles)
    lim, note = None, ("not every phase's limit is in the disk cache (run without "
                       "--no-limit, or scripts/mrdrive compare --limit-phases)")
    if cached or limit:
        print(f"bench_graph: the offline limit at {len(angles)} load phases "
              f"({'cached' if cached else 'computing: about 100-140 s on 2 cores'}) ...",
              file=sys.stderr)
        try:
            lim = scoreboard.limit_phase_spread(base, phases=angles)
            note = "each phase's own offline limit (scoreboard.limit_phase_spread)"
        except ValueError as exc:      # e.g. a rig whose dampers have no adjoint (Bingham)
            note = f"no limit for this rig: {exc}"
    return {"graph": {spec: _stats(v) for spec, v in per_spec.items()},
            "batch": _stats([(ph["score"] or {}).get("batch_percent_of_off") for ph in phases]),
            "limit": lim, "limit_note": note}


def print_table(result: dict) -> None:
    f = result["floor"]
    print(f"{result['rig']} / {result['mode']}, {result['duration_s']:g} s simulated per run")
    if f:
        print(f"floor (3 relay processes, no computation): loop p50 "
              f"{f['latency_p50_s'] * 1e3:.3f} ms, p99 {f['latency_p99_s'] * 1e3:.3f} ms, "
              f"{f['loops_per_s']:.0f} loops/s; CPU per loop [us]: plant "
              f"{f['plant_cpu_per_loop_s'] * 1e6:.0f}, estimator "
              f"{(f['estimator_cpu_per_loop_s'] or 0) * 1e6:.0f}, controller "
              f"{(f['controller_cpu_per_loop_s'] or 0) * 1e6:.0f} (load {f['load1']})")
    fe = result.get("floor_events_executor")
    if fe:
        print(f"floor with rclpy's EventsExecutor: loop p50 {fe['latency_p50_s'] * 1e3:.3f} ms, "
              f"p99 {fe['latency_p99_s'] * 1e3:.3f} ms, {fe['loops_per_s']:.0f} loops/s")
    print(f"graph nodes' executor: {result['executor']}")
    tf = result.get("timer_floor")
    if tf:
        print(f"timer floor (a bare {tf['period_s'] * 1e3:g} ms sleep loop, no ROS, SCHED_FIFO "
              f"{tf['fifo']}): {100 * tf['missed_fraction']:.3f} % of the deadlines missed, "
              f"late p99 {tf['late_p99_s'] * 1e3:.3f} ms, max {tf['late_max_s'] * 1e3:.1f} ms "
              f"(load {tf['load_average_1min']:.1f})")
    print(f"{'run':<23}{'p50 ms':>8}{'x fl':>6}{'p99 ms':>8}{'x fl':>6}{'skipped':>9}{'late':>8}"
          f"{'trips':>6}{'stale':>8}{'widened':>9}{'sim/wall':>9}{'st/s x fl':>10}  "
          f"CPU us/state plant/est/ctrl/rec   load")
    for r in result["runs"]:
        c = r["cpu_per_state_s"]
        cpu = "/".join(f"{c.get(n, 0) * 1e6:.0f}" for n in NODES)
        if "estimator_controller" in c:
            cpu = (f"{c['plant'] * 1e6:.0f}/{c['estimator_controller'] * 1e6:.0f} (est+ctrl)/"
                   f"{c.get('recorder', 0) * 1e6:.0f}")
        p50, p99 = r["latency_p50_s"] or float("nan"), r["latency_p99_s"] or float("nan")
        widened = ((f"{r['age_limit_max_periods']:.0f}p" if r.get("degraded") else "-") + "/"
                   + (f"{r['decimation_max_used']}" if r.get("decimation_raised") else "-"))
        print(f"{r['run'] + ' hogs ' + str(r.get('hogs', 0)):<23}{p50 * 1e3:>8.2f}"
              f"{r['p50_x_floor'] or 0:>6.1f}{p99 * 1e3:>8.2f}"
              f"{r['p99_x_floor'] or 0:>6.1f}{100 * r['skipped_fraction']:>8.2f}%"
              f"{100 * r.get('late_fraction', 0):>7.2f}%"
              f"{r['failsafe_trips']:>6}{100 * r.get('stale_fraction', 0):>7.2f}%{widened:>9}"
              f"{r['sim_s_per_wall_s']:>9.3f}"
              f"{r['states_per_s_x_floor'] or 0:>10.2f}  {cpu:<32}"
              f"{r['load1_before']}->{r['load1_after']}  recorded {r.get('recorded_states')}")
        dc = r.get("controller_decision_cost")
        if dc and dc.get("decisions"):
            print(f"{'':<23}{dc['decisions']} decisions: CPU on their thread p50 "
                  f"{dc['cpu_p50_s'] * 1e3:.2f} ms, p99 {dc['cpu_p99_s'] * 1e3:.2f} ms; wall "
                  f"p50 {dc['wall_p50_s'] * 1e3:.2f} ms, p99 {dc['wall_p99_s'] * 1e3:.2f} ms")
    sc = result.get("score")
    if sc:
        print(f"dynamic RMS % of off over the window, mode {result['mode']}: batch core "
              f"{sc['batch_percent_of_off']:.2f}")
        for r in (x for x in sc["runs"] if x):
            if r["percent_of_off"] is None:
                print(f"  {r['run']} hogs {r['hogs']}: not scored ({r['not_scored']})")
                continue
            print(f"  {r['run']} hogs {r['hogs']}: {r['percent_of_off']:.2f} "
                  f"({r['interpolated_states']} skipped states interpolated)")
    lp = result.get("load_phase_summary")
    if lp:
        def fmt(x):
            return "-" if not x else f"{x['mean']:.2f} ({x['min']:.2f}-{x['max']:.2f})"
        print(f"over the {len(result['load_phases'])} load phases, mean (min-max) dynamic "
              f"RMS % of off: batch core {fmt(lp['batch'])}; limit {fmt(lp['limit'])}")
        for spec, x in lp["graph"].items():
            print(f"  {spec}: {fmt(x)}")
        if lp["limit"] is None:
            print(f"  ({lp['limit_note']})")
    if result.get("batch_sim_s_per_wall_s"):
        print(f"batch core (plant + estimator + eq. 9 every 1 ms): "
              f"{result['batch_sim_s_per_wall_s']:.2f} sim s per wall s")
    print("x fl = ratio to the floor; st/s x fl = states per wall s over the floor's loops "
          "per wall s; skipped = realtime states not published (graph too slow); late = "
          "published after a stall (catch_up_states); stale = share of the well-formed "
          "commands too old; widened = the widest command age limit of a degraded run "
          "[periods] / the largest decimation the estimator lowered the rate to (fixed: "
          "widen_age_to_periods=0 and max_decimation=N, the graph before issue 24's change)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0, help="simulated time per run [s]")
    ap.add_argument("--mode", default="semi-active",
                    choices=("off", "passive", "semi-active", "feedback", "receding"))
    ap.add_argument("--rig", default="nominal", help="bundled rig name or rig file")
    ap.add_argument("--law-params", default=None, metavar="JSON",
                    help="the controller's law_params (mode receding: horizon, max_iter, "
                    "past_s, delay_s, phase, ...)")
    ap.add_argument("--score", action="store_true",
                    help="each graph run's dynamic RMS %% of off against the batch core's "
                    "run of the same mode (default with --mode receding)")
    ap.add_argument("--no-score", action="store_true", help="no --score, also in mode receding")
    ap.add_argument("--runs", default=DEFAULT_RUNS,
                    help="comma-separated time_mode:period_ms:command_every[:c] (c: estimator "
                    "and controller in one process)")
    ap.add_argument("--floor-loops", type=int, default=2000)
    ap.add_argument("--plant-param", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--no-batch", action="store_true")
    ap.add_argument("--floor-events", action="store_true",
                    help="also measure the relay floor with rclpy's EventsExecutor")
    ap.add_argument("--timer-floor", type=float, default=0.0, metavar="S",
                    help="also run bench_timer_floor.py for S s (SCHED_FIFO 20): the share of "
                    "1 ms deadlines a bare loop misses on this machine")
    ap.add_argument("--hogs", default="0", help="comma-separated numbers of CPU hogs; "
                    "every run once per entry (e.g. 1,3)")
    ap.add_argument("--no-floor", action="store_true", help="skip the relay floor")
    ap.add_argument("--timeout", type=float, default=None, metavar="S",
                    help="wall time a graph run may take, start-up included (default "
                    "run_graph's 120 s + 40 s per simulated s)")
    ap.add_argument("--load-phases", action="store_true",
                    help="the runs again at each of the scoreboard's 8 load phases, scored "
                    "against each phase's own off run (mean, min, max beside the batch core's "
                    "and the cached limit's)")
    ap.add_argument("--no-limit", action="store_true",
                    help="with --load-phases: the limit only if all its phases are in the disk "
                    "cache (else it is computed after the graph runs)")
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    args = ap.parse_args()
    # the batch runs compute with one BLAS thread, as the nodes do
    # (mrdrive_core.blas_threads: the pool's size changes mode receding's rounding)
    from mrdrive_core.blas_threads import limit_blas_threads
    limit_blas_threads()

    plant_params = dict(kv.split("=", 1) for kv in args.plant_param)
    if args.law_params is not None:
        try:
            json.loads(args.law_params)
        except ValueError as exc:
            ap.error(f"--law-params: not JSON ({exc})")
    ctl_params = {"law_params": args.law_params} if args.law_params else None
    out = Path(tempfile.mkdtemp(prefix="mrdrive-bench-"))
    result = {"rig": args.rig, "mode": args.mode, "duration_s": args.duration,
              "plant_params": plant_params, "cpus": os.cpu_count(),
              "executor": _executor(),
              "floor": (None if args.no_floor else floor(args.floor_loops)), "runs": [],
              "load1_start": load1()}
    if args.floor_events:
        result["floor_events_executor"] = floor(args.floor_loops, "events")
    if args.timer_floor > 0:
        res = subprocess.run([sys.executable, str(HERE / "bench_timer_floor.py"), "--json",
                              "--duration", str(args.timer_floor), "--fifo", "20"],
                             capture_output=True, text=True, check=True)
        result["timer_floor"] = json.loads(res.stdout)
    fl = result["floor"] or {}
    hogs = [int(h) for h in args.hogs.split(",") if h.strip()]
    specs = [s for s in args.runs.split(",") if s]
    from mrdrive_launch.domains import claim_domain, run_range

    seen: dict = {}
    scoring = (args.score or args.mode == "receding") and not args.no_score

    def runs_on(rig_file: str, tag: str) -> list:
        runs = []
        for n_hogs, spec in ((h, s) for h in hogs for s in specs):
            key = (tag, n_hogs, spec)
            seen[key] = seen.get(key, -1) + 1   # a repeated run: own file
            # a free domain of `mrdrive run`'s range, held for the run: not a test's
            # (100-199), nor another bench's or run's
            with claim_domain(*run_range()) as claim:
                r = graph_run(spec, args.duration, out, claim.domain_id, rig_file, args.mode,
                              plant_params, hogs=n_hogs, controller_params=ctl_params,
                              timeout_s=args.timeout, repeat=seen[key], tag=tag)
            r["p50_x_floor"] = _ratio(r["latency_p50_s"], fl.get("latency_p50_s"))
            r["p99_x_floor"] = _ratio(r["latency_p99_s"], fl.get("latency_p99_s"))
            r["states_per_s_x_floor"] = _ratio(r["states_per_wall_s"], fl.get("loops_per_s"))
            runs.append(r)
        return runs

    if args.load_phases:
        result["load_phases"] = []
        for j, (phase, rig_file) in enumerate(phase_rig_files(args.rig, out)):
            runs = runs_on(rig_file, f"phase{j}")
            result["runs"] += runs
            result["load_phases"].append({
                "phase_rad": phase, "rig_file": rig_file, "runs": runs,
                "score": (score_runs(rig_file, args.mode, runs, args.law_params)
                          if scoring else None)})
        if scoring:
            result["load_phase_summary"] = phase_summary(args.rig, result["load_phases"],
                                                         limit=not args.no_limit)
    else:
        result["runs"] = runs_on(args.rig, "")
        if scoring:
            result["score"] = score_runs(args.rig, args.mode, result["runs"], args.law_params)
    if not args.no_batch:
        result["batch_sim_s_per_wall_s"] = batch_speed(args.rig, args.mode, args.duration)
    result["logs"] = str(out)
    if args.json:
        print(json.dumps(result))
    else:
        print_table(result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
