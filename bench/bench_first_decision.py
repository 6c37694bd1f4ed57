"""A process's first decision of mode receding against the next ones, and
what ``warm_up`` leaves of it (issue 22: the first command of a realtime
graph came 15-25 ms after the switch-on).

Run:  .venv/bin/python bench/bench_first_decision.py [--rig nominal] [--json]

Two fresh processes, side by side in one run: in each, mode receding's law
is built as the controller node builds it
(``control.controllers.make_controller(rig, "receding")``), in the second
with its ``warm_up()`` called (as the node does before the first state,
timed apart), and the calls of a 20 ms start-up are timed (wall,
``perf_counter``).  Printed per process: the warm-up, the first call and
the largest of the later decisions (every 5th call) [ms].
Timings live here, never in tests.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src/mrdrive_core"))


def _one(rig_arg: str, warm: bool) -> dict:
    from mrdrive_core.control import controllers
    from mrdrive_core.model.rig import load_rig
    from mrdrive_core.plant import plant as P

    rig = load_rig(rig_arg)
    ctrl = controllers.make_controller(rig, "receding")
    warm_ms = None
    if warm:
        t0 = time.perf_counter()
        ctrl.runner.law.warm_up()
        warm_ms = (time.perf_counter() - t0) * 1e3
    ms = []

    def timed(sample):
        t0 = time.perf_counter()
        k = ctrl(sample)
        ms.append((time.perf_counter() - t0) * 1e3)
        return k

    P.simulate(rig, duration_s=0.02, controller=timed, control_period_s=1e-3)
    return {"warm_up_ms": warm_ms, "first_call_ms": ms[0],
            "later_decisions_max_ms": max(ms[5::5])}


def main(argv=None) -> int:
    import subprocess

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default="bench/rigs/nominal_index.yaml")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--one", choices=("cold", "warm"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(_one(args.rig, args.one == "warm")))
        return 0
    out = {"rig": args.rig, "load1_before": os.getloadavg()[0], "runs": {}}
    for name in ("cold", "warm"):
        res = subprocess.run([sys.executable, __file__, "--rig", args.rig, "--one", name],
                             capture_output=True, text=True, check=True)
        out["runs"][name] = json.loads(res.stdout.strip().splitlines()[-1])
    out["load1_after"] = os.getloadavg()[0]
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"rig {out['rig']}, load {out['load1_before']:.2f} -> {out['load1_after']:.2f}; "
          "a fresh process each [ms]")
    for name, r in out["runs"].items():
        w = "-" if r["warm_up_ms"] is None else f"{r['warm_up_ms']:.1f}"
        print(f"  {name}: warm-up {w:>6s}, first call {r['first_call_ms']:6.2f}, later "
              f"decisions max {r['later_decisions_max_ms']:6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
