"""How long a new plant takes to see a plant already on its domain.

The plant does not switch its motor on before it is ``discovery_s`` old
(wall time), so that discovery has shown a second plant, or another
publisher of /clock, on the domain (issue 15, item 4).  This bench measures
what that window must cover: a first "plant" (a process with a node named
``plant`` publishing /clock) runs; then, ``--repeat`` times, a fresh
participant (a node in a new process, as a new plant is) is created and the time from its creation until
``graph_checks.duplicate_clock_source`` reports the first one is taken:
*seen* (a /clock publisher, its node not identified yet) and *identified*
(the node's name known).  ``--hogs K`` keeps K busy processes running
meanwhile (a loaded 2-core machine).  Both with Fast DDS's default discovery
timing and with the graph's profile (src/mrdrive_common/config/
fastdds_discovery.xml), side by side.

Usage: source scripts/env.sh && python bench/bench_discovery.py [--repeat 20] [--hogs 2] [--json]
(DDS on loopback, on a ROS domain claimed for the bench).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

_FIRST = """
import rclpy
from rosgraph_msgs.msg import Clock
from mrdrive_common import contract
rclpy.init()
node = rclpy.create_node("plant")
pub = node.create_publisher(Clock, contract.CLOCK, contract.CLOCK_QOS)
node.create_timer(0.01, lambda: pub.publish(Clock()))
print("up", flush=True)
rclpy.spin(node)
"""


_PROBE = """
import sys, time
import rclpy
from mrdrive_common.graph_checks import duplicate_clock_source
rclpy.init()
t0 = time.monotonic()
node = rclpy.create_node("plant_probe")
seen = ident = float("nan")
while ident != ident and time.monotonic() - t0 < float(sys.argv[1]):
    if seen != seen and duplicate_clock_source(node, unknown_too=True):
        seen = time.monotonic() - t0
    if duplicate_clock_source(node, unknown_too=False):
        ident = time.monotonic() - t0
    time.sleep(0.002)
print(seen, ident, flush=True)
"""


def one_probe(env: dict, timeout: float = 30.0) -> tuple[float, float]:
    """(seen, identified) seconds after the creation of a node in a fresh
    process (a new participant, as a new plant process has)."""
    out = subprocess.run([sys.executable, "-c", _PROBE, str(timeout)], env=env,
                         capture_output=True, text=True, timeout=timeout + 30)
    seen, ident = (float(x) for x in out.stdout.split())
    return seen, ident


def _percentile(x: list[float], q: float) -> float:
    import numpy as np
    return float(np.percentile(np.asarray(x), q))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--hogs", type=int, default=0, help="busy processes meanwhile")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from mrdrive_launch.domains import claim_domain
    from mrdrive_launch.supervisor import loopback_env

    claim = claim_domain(200, 230)
    os.environ["ROS_DOMAIN_ID"] = str(claim.domain_id)
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
            for _ in range(args.hogs)]
    out = {"domain_id": claim.domain_id, "repeat": args.repeat, "hogs": args.hogs,
           "profiles": {}}
    try:
        for label in ("fastdds_defaults", "mrdrive_profile"):
            env = loopback_env(claim.domain_id)     # sets the graph's profile
            if label == "fastdds_defaults":
                env.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
            out["profiles"][label] = _measure(env, args.repeat)
    finally:
        for p in hogs:
            p.kill()
            p.wait()
        claim.close()
    out["load_average_1min"] = os.getloadavg()[0]
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{args.repeat} fresh participants per profile, {args.hogs} busy processes, "
          f"load {out['load_average_1min']:.1f}")
    for label, r in out["profiles"].items():
        for key in ("seen_s", "identified_s"):
            v = r[key]
            print(f"  {label:<17} {key[:-2]:<11} p50 {v['p50'] * 1e3:7.1f} ms  p99 "
                  f"{v['p99'] * 1e3:7.1f} ms  max {v['max'] * 1e3:7.1f} ms")
    return 0


def _measure(env: dict, repeat: int) -> dict:
    """The first plant up, then ``repeat`` probes, in environment ``env``."""
    first = subprocess.Popen([sys.executable, "-c", _FIRST], env=env, stdout=subprocess.PIPE,
                             text=True)
    try:
        if first.stdout.readline().strip() != "up":
            raise RuntimeError("the first plant did not start")
        time.sleep(1.0)
        runs = [one_probe(env) for _ in range(repeat)]
    finally:
        first.kill()
        first.wait()
    seen = [r[0] for r in runs]
    ident = [r[1] for r in runs]
    return {"seen_s": {"p50": _percentile(seen, 50), "p99": _percentile(seen, 99),
                       "max": max(seen)},
            "identified_s": {"p50": _percentile(ident, 50), "p99": _percentile(ident, 99),
                             "max": max(ident)}}


if __name__ == "__main__":
    sys.exit(main())
