"""The platform's own real-time floor: how often a bare 1 ms loop misses.

A loop with no ROS and no work sleeps until each 1 ms deadline of a fixed
grid (time.monotonic) and records how late it woke.  A wake-up more than one
period late is a deadline the plant's realtime tick would have missed too
(it skips a state), so this is the skip rate no node on this machine can go
below.  ``--fifo P`` runs the loop under SCHED_FIFO priority P (as
``MRDRIVE_SCHED_FIFO`` does for the plant), ``--hogs K`` keeps K busy
processes (normal priority) running meanwhile.

Usage: python bench/bench_timer_floor.py [--duration 30] [--period-ms 1] [--fifo 20] [--hogs 0] [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time


def run_loop(duration_s: float, period_s: float) -> dict:
    """Lateness of every wake-up [s] summarised, and the deadlines missed."""
    n = int(round(duration_s / period_s))
    late = [0.0] * n
    t0 = time.monotonic() + period_s
    missed = 0
    i = 0
    while i < n:
        due = t0 + i * period_s
        wait = due - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        now = time.monotonic()
        lt = now - due
        late[i] = lt
        skip = int(lt / period_s)         # further deadlines already passed
        missed += skip
        i += 1 + skip
    late = sorted(late[:i])
    q = lambda f: late[min(len(late) - 1, int(f * len(late)))]
    return {"deadlines": n, "missed": missed, "missed_fraction": missed / n,
            "late_p50_s": q(0.5), "late_p99_s": q(0.99), "late_max_s": late[-1]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--period-ms", type=float, default=1.0)
    ap.add_argument("--fifo", type=int, default=0, help="SCHED_FIFO priority (0: normal)")
    ap.add_argument("--hogs", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.fifo:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.fifo))
        except OSError as exc:
            print(f"SCHED_FIFO refused: {exc}", file=sys.stderr)
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
            for _ in range(args.hogs)]
    try:
        out = run_loop(args.duration, args.period_ms * 1e-3)
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    out.update(period_s=args.period_ms * 1e-3, fifo=args.fifo, hogs=args.hogs,
               load_average_1min=os.getloadavg()[0])
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{out['deadlines']} deadlines of {args.period_ms:g} ms (fifo {args.fifo}, "
              f"{args.hogs} hogs, load {out['load_average_1min']:.1f}): missed "
              f"{out['missed']} = {100 * out['missed_fraction']:.3f} %, late p50 "
              f"{out['late_p50_s'] * 1e3:.3f} ms, p99 {out['late_p99_s'] * 1e3:.3f} ms, "
              f"max {out['late_max_s'] * 1e3:.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
