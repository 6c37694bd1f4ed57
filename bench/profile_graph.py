"""Where the time of the node graph goes, per node and per state.

Runs the installed graph once (plant, estimator, controller, recorder) with
``MRDRIVE_PROFILE_DIR`` set, so every node process runs under cProfile and
times its garbage-collector pauses (``mrdrive_common.profiling``), then
reads the profiles into one table: wall time per state [us] of each cost
of each node (the cumulative time of the functions named in ``COSTS``,
divided by the number of states of the run).  Only the nodes' main thread
is profiled (rclpy's executor runs the callbacks there).

Usage: source scripts/env.sh && python bench/profile_graph.py
           [--duration 2] [--time-mode lockstep] [--period 1e-3] [--mode semi-active]
           [--json] [--top 15]
(``--top N`` also prints the N functions with the largest own time per node).
"""
from __future__ import annotations

import argparse
import json
import os
import pstats
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

LOGGING = [("rcutils_logger.py", "log"), ("rcutils_logger.py", "info"),
           ("rcutils_logger.py", "warning")]
PUBLISH = [("rclpy/publisher.py", "publish")]
#: cost label -> (file suffix, function name) entries whose cumulative times
#: add up (chosen so that none of one label calls another of the same label)
COSTS = {
    "plant": {
        "callbacks (all)": [("device/loop.py", "realtime_tick"), ("driver_node.py", "on_command"),
                            ("device/loop.py", "watchdog")],
        "integration (plant.advance, after warm-up)": [("plant/plant.py", "advance"),
                                                       ("plant/plant.py", "warm_up", -1)],
        "plant.sample": [("plant/plant.py", "sample")],
        "DriveState build (state_message)": [("messages.py", "state_message")],
        "JointState mirror build": [("joint_states.py", "joint_state_mirror")],
        "publish (serialise + DDS write)": PUBLISH,
        "command check (why_invalid)": [("device/gate.py", "why_invalid")],
        "logging": LOGGING,
    },
    "estimator": {
        "callbacks (all)": [("estimator_node.py", "on_state")],
        "estimator update": [("control/estimator.py", "update")],
        "ExcitationSpectrum build": [("messages.py", "spectrum_message")],
        "publish (serialise + DDS write)": PUBLISH,
        "logging": LOGGING,
    },
    "controller": {
        "callbacks (all)": [("controller_node.py", "on_spectrum")],
        "lines_from_message (numpy)": [("messages.py", "lines_from_message")],
        "command_k (spread + eq. 9)": [("controllers.py", "command_k")],
        "of which eq. 9 (solve_eq9)": [("laws.py", "solve_eq9")],
        "DamperCommand build": [("messages.py", "command_message")],
        "publish (serialise + DDS write)": PUBLISH,
        "logging": LOGGING,
    },
    "recorder": {
        "callbacks (all)": [("recorder_node.py", "_on_message")],
    },
}
#: executor costs common to all nodes
EXECUTOR = {
    "spin_once (all)": [("executors.py", "spin_once")],
    "wait set (_wait_for_ready_callbacks)": [("executors.py", "_wait_for_ready_callbacks")],
    "of which blocking in rcl wait": [("~", "<built-in method rclpy._rclpy_pybind11.wait>")],
    "take + deserialise (take_message)": [("~", "<method 'take_message' "),
                                          ("executors.py", "_take_subscription")],
}


def _cum(stats: pstats.Stats, entries) -> tuple[float, int]:
    """Sum of cumulative times [s] and calls of the matching functions."""
    tot, calls = 0.0, 0
    for (fname, _line, func), (cc, nc, tt, ct, _callers) in stats.stats.items():
        for suffix, name, *sign in entries:
            s = sign[0] if sign else 1
            hit = (fname == "~" and func.startswith(name)) if suffix == "~" else \
                (fname.endswith(suffix) and func == name)
            if hit:
                tot += s * ct
                calls += nc if s > 0 else 0
    return tot, calls


def node_table(prof_dir: Path, node: str, n_states: int) -> dict:
    """{cost: {"us_per_state", "calls"}} of one node's profile."""
    path = prof_dir / f"{node}.prof"
    if not path.is_file():
        return {}
    st = pstats.Stats(str(path))
    out = {}
    for label, entries in {**COSTS.get(node, {}), **EXECUTOR}.items():
        t, calls = _cum(st, entries)
        out[label] = {"us_per_state": 1e6 * t / n_states, "calls": calls}
    if out:
        cb = out.get("callbacks (all)", {}).get("us_per_state", 0.0)
        out["executor overhead (spin_once - callbacks - blocking)"] = {
            "us_per_state": out["spin_once (all)"]["us_per_state"] - cb
            - out["of which blocking in rcl wait"]["us_per_state"], "calls": 0}
    gc_file = prof_dir / f"{node}.gc.json"
    if gc_file.is_file():
        g = json.loads(gc_file.read_text())
        out["GC pauses"] = {"us_per_state": 1e6 * g["total_s"] / n_states, "calls": g["count"],
                            "longest_ms": 1e3 * g["longest_s"]}
    return out


def top_functions(prof_dir: Path, node: str, n: int) -> None:
    path = prof_dir / f"{node}.prof"
    if path.is_file():
        print(f"--- {node}: top {n} by own time")
        pstats.Stats(str(path)).sort_stats("tottime").print_stats(n)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0, help="simulated time [s]")
    ap.add_argument("--time-mode", default="lockstep", choices=("lockstep", "realtime"))
    ap.add_argument("--period", type=float, default=1e-3, help="state period [s]")
    ap.add_argument("--mode", default="semi-active", choices=("off", "passive", "semi-active"))
    ap.add_argument("--rig", default="nominal")
    ap.add_argument("--domain", type=int, default=170)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--top", type=int, default=0)
    args = ap.parse_args()

    from mrdrive_launch.graph import run_graph

    out = Path(tempfile.mkdtemp(prefix="mrdrive-profile-"))
    prof_dir = out / "prof"
    os.environ["MRDRIVE_PROFILE_DIR"] = str(prof_dir)
    r = run_graph(args.rig, args.mode, args.duration, out, time_mode=args.time_mode,
                  domain_id=args.domain, name="profile", control_period_s=args.period)
    n_states = int(round(args.duration / args.period)) + 1
    tables = {node: node_table(prof_dir, node, n_states)
              for node in ("plant", "estimator", "controller", "recorder")}
    result = {"rig": args.rig, "mode": args.mode, "time_mode": args.time_mode,
              "period_s": args.period, "duration_s": args.duration, "states": n_states,
              "wall_s": r.wall_s, "nodes": tables}
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(f"{args.rig} / {args.mode}, {args.time_mode}, period {args.period * 1e3:g} ms, "
              f"{args.duration:g} s = {n_states} states (profiles in {prof_dir})")
        print(f"{'node':<11}{'cost':<42}{'us / state':>12}{'calls':>9}")
        for node, tab in tables.items():
            for label, v in tab.items():
                print(f"{node:<11}{label:<42}{v['us_per_state']:>12.1f}{v['calls']:>9}")
    for node in tables:
        if args.top:
            top_functions(prof_dir, node, args.top)
    return 0


if __name__ == "__main__":
    sys.exit(main())
