"""The per-state message costs of the plant and the estimator, in one process.

CPU time per call [us] (median of ``--repeat`` rounds of ``--n`` calls) of:
- the plant's DriveState as a message and its serialisation
  (``messages.state_message`` + ``rclpy.serialization.serialize_message``, the
  cost before issue 24's change) against ``state_wire.StateWire.pack``;
- the estimator's deserialisation of a DriveState (``deserialize_message``)
  against ``state_wire.StateHead.read``;
- ``Plant.sample`` and ``Plant.advance`` of one period (the backend's read).
No ROS graph: the publish itself (the DDS write) is not in these figures.

Usage: source scripts/env.sh && python bench/bench_state_wire.py [--rig nominal]
           [--n 2000] [--repeat 5] [--json]
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np


def _us(fn, n: int, repeat: int) -> float:
    rounds = []
    for _ in range(repeat):
        t0 = time.process_time()
        for _ in range(n):
            fn()
        rounds.append((time.process_time() - t0) / n * 1e6)
    return statistics.median(rounds)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default="nominal")
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from mrdrive_common.messages import state_message
    from mrdrive_common.state_wire import StateHead, StateWire
    from mrdrive_msgs.msg import DriveState
    from mrdrive_sim.backend import SimBackend
    from rclpy.serialization import deserialize_message, serialize_message

    b = SimBackend(rig=args.rig)
    b.start()
    k = np.array([1.0, 2.0])
    b.write(k)
    for _ in range(200):
        s = b.read()
    wire, head = StateWire(frame_id=args.rig), StateHead()
    data, _ = wire.pack(s)
    n, r = args.n, args.repeat
    out = {
        "rig": args.rig,
        "state_message_and_serialise_us": _us(
            lambda: serialize_message(state_message(s, frame_id=args.rig)), n, r),
        "state_wire_pack_us": _us(lambda: wire.pack(s), n, r),
        "deserialise_us": _us(lambda: deserialize_message(data, DriveState), n, r),
        "state_head_read_us": _us(lambda: head.read(data), n, r),
        "plant_sample_us": _us(b.plant.sample, n, r),
        "plant_advance_us": _us(lambda: b.plant.advance(b.period_s, k), n, r),
        "load1": float(open("/proc/loadavg").read().split()[0]),
    }
    if args.json:
        print(json.dumps(out))
    else:
        for key, v in out.items():
            print(f"{key:<34}{v:>10.1f}" if isinstance(v, float) else f"{key:<34}{v:>10}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
