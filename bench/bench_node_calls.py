"""Per-call wall time of what the nodes do per message, outside ROS.

The pieces of one state's handling, each timed alone over many calls
(perf_counter, no profiler): the plant's integration of one 1 ms period,
its sample, the DriveState and JointState builds, the command check, the
CDR (de)serialisation of a DriveState, the estimator's update, the
spectrum message, the controller's lines_from_message, command_k (spread +
eq. 9) and the command message.  The executor's and DDS's share is what
the nodes' CPU per state (bench/bench_graph.py) has beyond these.

Usage: source scripts/env.sh && python bench/bench_node_calls.py [--json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def _per_call_us(f, n: int) -> float:
    f()
    t0 = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t0) / n * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from rclpy.serialization import deserialize_message, serialize_message

    from mrdrive_common.joint_states import joint_state_mirror
    from mrdrive_common.messages import (command_message, lines_from_message,
                                         spectrum_message, state_message)
    from mrdrive_core.control import estimator as est
    from mrdrive_core.control.controllers import command_k, control_setup, estimator_config
    from mrdrive_core.model.rig import load_rig
    from mrdrive_core.plant.plant import Plant
    from mrdrive_msgs.msg import DamperCommand, DriveState
    from mrdrive_driver.device.gate import CommandGate

    rig = load_rig("nominal")
    plant = Plant(rig)
    plant.warm_up()
    k = np.array([1.0, 2.0])
    names = tuple(d.name for d in rig.dampers)
    check = CommandGate(names=names, k_min=np.array([d.k_min for d in rig.dampers]),
                        k_max=np.array([d.k_max for d in rig.dampers]), period_s=1e-3)
    sample = plant.sample()
    state = state_message(sample, rig.name)
    raw = serialize_message(state)
    cmd = DamperCommand(k=[1.0, 2.0], damper_names=list(names))
    cfg = est.with_sensor_rows(estimator_config(rig), tuple(state.sensor_names))
    box = {"st": est.EstimatorState(), "t": 0.0}

    def update():
        box["t"] += 1e-3
        box["st"], box["spec"] = est.update(cfg, box["st"], box["t"], list(state.sensor_speeds))

    update()
    spectrum = spectrum_message(state.header, box["spec"], cfg.supply_hz, box["st"].speeds)
    setup = control_setup(rig)
    lines = lines_from_message(spectrum)
    calls = {
        "plant: advance one 1 ms period": (lambda: plant.advance(1e-3, k), 500),
        "plant: sample": (plant.sample, 2000),
        "plant: state_message (DriveState build)": (lambda: state_message(sample, rig.name), 2000),
        "plant: joint_state_mirror": (lambda: joint_state_mirror(state), 2000),
        "plant: command check": (lambda: check.why_invalid(cmd.damper_names, cmd.k, "passive"), 2000),
        "DriveState serialise (CDR)": (lambda: serialize_message(state), 2000),
        "DriveState deserialise": (lambda: deserialize_message(raw, DriveState), 2000),
        "estimator: update": (update, 2000),
        "estimator: spectrum_message": (lambda: spectrum_message(
            state.header, box["spec"], cfg.supply_hz, box["st"].speeds), 2000),
        "controller: lines_from_message": (lambda: lines_from_message(spectrum), 2000),
        "controller: command_k (spread + eq. 9)": (lambda: command_k(setup, "semi-active",
                                                                     *lines), 500),
        "controller: command_message": (lambda: command_message(
            state.header.stamp, state.header.stamp, names, k, "semi-active"), 2000),
    }
    out = {label: _per_call_us(f, n) for label, (f, n) in calls.items()}
    out["DriveState bytes"] = len(raw)
    if args.json:
        print(json.dumps(out))
    else:
        for label, v in out.items():
            print(f"{label:<45}{v:>9.1f}" + (" us" if "bytes" not in label else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
