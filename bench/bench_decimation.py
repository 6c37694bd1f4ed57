"""What one command per N states costs in the paper's reduction (batch core).

For each rig and N, the batch closed loop (plant.simulate + the same
estimator and eq. 9 controller as the nodes; the estimator sees every 1 ms
state, a new k every N-th state, held in between: the graph's plant
``command_every`` = estimator ``decimation`` = N, which a lockstep graph run
reproduces bit for bit) and the paper's measure: dynamic RMS of the three
named segments over 0-1 s, % of the uncontrolled run.  Passive (eq. 10) is a
constant k, unaffected by N.

Usage: source scripts/env.sh && python bench/bench_decimation.py [--every 1,2,5,10,20]
           [--rigs nominal,reverse] [--json]
"""
from __future__ import annotations

import argparse
import json
import sys


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--every", default="1,2,5,10,20")
    ap.add_argument("--rigs", default="nominal,reverse")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from mrdrive_core.experiments import closed_loop
    from mrdrive_core.model.rig import load_rig

    out = {}
    for name in args.rigs.split(","):
        rig = load_rig(name)
        setup = closed_loop.control_setup(rig)
        off, _ = closed_loop.run_mode(rig, "off", setup=setup, output_rate_hz=1000.0)
        out[name] = {}
        for n in (int(x) for x in args.every.split(",")):
            semi, _ = closed_loop.run_mode(rig, "semi-active", setup=setup,
                                           output_rate_hz=1000.0, command_every=n)
            s = closed_loop.summarise(rig, {"off": off, "semi-active": semi})
            out[name][n] = s.modes["semi-active"].dynamic_percent_of_off
            if not args.json:
                print(f"{name:<9} command every {n:>3} states ({n:g} ms): semi-active dynamic "
                      f"RMS {out[name][n]:.2f} % of off", flush=True)
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
