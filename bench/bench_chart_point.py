"""CPU of points of ``predict --chart`` from a cold cache (issue 22 item 6;
docs/control.md section 6).

Run:  .venv/bin/python bench/bench_chart_point.py [LABEL]

Calls ``experiments.prediction._chart_point`` (the chart's task: the
variant's control set-up, compare's off / passive / eq. 9 runs at 2 kHz,
the passive run-up) on the nominal rig for two chart points (ring 0.03 kg
m^2 with zeta1 0.004, and 0.05 with 0.001) after one untimed warm-up point,
with the control set-up's disk cache bypassed, so every set-up is built as
in a first chart run (run it with ``MRDRIVE_CACHE`` set to an empty
directory to have the lines built too, as on a first chart run).  BLAS
threads are limited as the chart's workers limit them
(``sweep._limit_threads`` where the tree has it; else left as they are).
Prints one JSON line: LABEL, the 1-minute load average, the BLAS threads,
and per point its CPU (``time.process_time``) and wall [s] and its two
reductions [% of off].  To compare two versions, run each alternately
(side by side), and state the loads.  Timings live here, never in tests.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src/mrdrive_core"))


def main(argv=None) -> int:
    from mrdrive_core.control import cache as control_cache
    from mrdrive_core.experiments import prediction as pr
    from mrdrive_core.experiments import sweep
    from mrdrive_core.model.rig import load_rig

    argv = sys.argv[1:] if argv is None else argv
    if hasattr(sweep, "_limit_threads"):
        sweep._limit_threads()                                   # as a chart worker
    from threadpoolctl import threadpool_info
    blas = sorted({i["num_threads"] for i in threadpool_info()})
    control_cache.cached_setup = lambda rig, build: build(rig)   # cold: every set-up built
    rig = load_rig("nominal")
    pr._chart_point((rig, 0.015, 0.002, 1.0))                    # warm-up (kernels)
    out = []
    for ring, z in ((0.03, 0.004), (0.05, 0.001)):
        c, w = time.process_time(), time.perf_counter()
        r = pr._chart_point((rig, ring, z, 1.0))
        out.append({"ring_kgm2": ring, "zeta1": z, "cpu_s": time.process_time() - c,
                    "wall_s": time.perf_counter() - w, "reduction": r["reduction"]})
    print(json.dumps({"label": argv[0] if argv else "", "load_1min": os.getloadavg()[0],
                      "blas_threads": blas, "points": out}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
