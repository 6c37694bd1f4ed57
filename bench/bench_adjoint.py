"""One evaluation of the limit's objective and gradient, the adjoint's motor
derivatives by central differences (the reference, "central") and in closed
form (the default, "closed") side by side (issue 22 item 6; docs/limit.md
"Speed").

Run:  .venv/bin/python bench/bench_adjoint.py [--rig nominal,reverse]
          [--repeat 5] [--json]

For each rig: the limit's problem at its default settings
(``optimal.limit.LimitProblem``, 1 s at 2 kHz rows, intervals of the lag),
built twice, once per ``motor_jacobian``.  At one schedule (the constant
k = 1 N m s/rad with every third interval at the device maximum, so the run
crosses eq. 12's load steps with some damping), each repeat times, for the
two alternately, the forward run (``Sensitivity.torques``), the backward
sweep (``Sensitivity.gradient``) and the whole ``value_grad``, with
``time.process_time`` (CPU of this process) and ``time.perf_counter``
(wall); printed: the median over the repeats [s] and the ratio central /
closed, plus the largest relative difference of the two gradients.  The
first call of each (compilation, or the disk cache's load) is not timed.

BLAS and numba are pinned to one thread before numpy is imported, and the
process to one CPU when the OS allows; the 1-minute load average is printed
before and after.  Timings live here, never in tests.
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
           "NUMBA_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src/mrdrive_core"))

KINDS = ("central", "closed")


def _timed(fn):
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.process_time() - c0, time.perf_counter() - w0


def bench_rig(name: str, repeat: int) -> dict:
    import numpy as np

    from mrdrive_core.model.rig import load_rig
    from mrdrive_core.optimal.limit import LimitProblem

    rig = load_rig(name)
    probs = {k: LimitProblem(rig, motor_jacobian=k) for k in KINDS}
    p0 = probs["closed"]
    K = np.ones((p0.n_int, p0.nd))
    K[::3] = p0.k_max
    u = p0.to_u(K)
    grads = {}
    for k, pr in probs.items():          # compile / load, untimed
        grads[k] = pr.value_grad(u)[1]
    times = {k: {"forward": [], "backward": [], "value_grad": []} for k in KINDS}
    for _ in range(repeat):
        for k in KINDS:
            pr = probs[k]
            kc = pr.per_step(pr.schedule(u))
            T, c, w = _timed(lambda: pr.sens.torques(kc))
            times[k]["forward"].append((c, w))
            gT = pr.objective(T)[1]
            _, c, w = _timed(lambda: pr.sens.gradient(gT))
            times[k]["backward"].append((c, w))
            _, c, w = _timed(lambda: pr.value_grad(u))
            times[k]["value_grad"].append((c, w))
    med = {k: {part: {"cpu_s": float(np.median([c for c, _ in v])),
                      "wall_s": float(np.median([w for _, w in v]))}
               for part, v in times[k].items()} for k in KINDS}
    ratio = {part: med["central"][part]["cpu_s"] / med["closed"][part]["cpu_s"]
             for part in ("forward", "backward", "value_grad")}
    gc, gd = grads["closed"], grads["central"]
    return {"rig": name, "n_steps": int(p0.sens.n_steps), "n_int": int(p0.n_int),
            "median": med, "cpu_ratio_central_over_closed": ratio,
            "gradient_max_rel_diff": float(np.max(np.abs(gc - gd)) / np.max(np.abs(gd)))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default="nominal,reverse")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    except (AttributeError, OSError):
        pass
    out = {"load_before": os.getloadavg()[0], "rigs": []}
    for name in a.rig.split(","):
        out["rigs"].append(bench_rig(name.strip(), a.repeat))
    out["load_after"] = os.getloadavg()[0]
    if a.json:
        print(json.dumps(out))
        return 0
    print(f"load (1 min) {out['load_before']:.1f} -> {out['load_after']:.1f}; "
          f"median of {a.repeat}, CPU [s] (wall [s])")
    for r in out["rigs"]:
        print(f"{r['rig']}: {r['n_steps']} steps, {r['n_int']} intervals; gradients "
              f"differ by {r['gradient_max_rel_diff']:.1e} (max relative)")
        for part in ("forward", "backward", "value_grad"):
            m = r["median"]
            print(f"  {part:10s} central {m['central'][part]['cpu_s']:.3f} "
                  f"({m['central'][part]['wall_s']:.3f})  closed "
                  f"{m['closed'][part]['cpu_s']:.3f} ({m['closed'][part]['wall_s']:.3f})"
                  f"  ratio {r['cpu_ratio_central_over_closed'][part]:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
