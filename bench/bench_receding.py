"""Decision cost of the receding-horizon law, today's and the fast variants
side by side (issue 22 item 3; docs/control.md section 9.8 "Decision speed").

Run:  .venv/bin/python bench/bench_receding.py [--rig nominal,reverse]
          [--variants today,reduced-rti-motor,...]
          [--duration 1.0] [--json] [--out FILE] [--parts]

For every rig and variant: one closed-loop start-up (load phase 0, the
rig's defaults; ``plant.simulate`` at the 1 ms control period, 2 kHz rows
as ``compare``) under mode receding's causal law (observer ``model``,
``receding.make_controller``; the fast variants through
``horizon_fast.make_controller``).  Every decision (one call in five) is
timed with ``time.process_time`` (CPU of this process) and
``time.perf_counter`` (wall), the observer's update excluded (it runs
every 1 ms call and is printed apart: "observer/1ms", CPU p99); printed: p50 / p99 /
max [ms] against the 5 ms decision period, the number of decisions over 5 ms,
the mean objective-and-gradient evaluations per decision, and the run's
dynamic RMS % of off (the paper's measure, ``feedback_study.percent_and_peaks``)
next to the limit (``limit_runs``' disk cache, if it holds it).

BLAS and numba are pinned to one thread before numpy is imported, and the
process to one CPU when the OS allows; the 1-minute load average of the
machine is printed before and after every run (the figures are only as
good as the machine is quiet).  Timings live here, never in tests.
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

PERIOD_MS = 5.0
ALL = ("today", "matrix-free", "reduced", "reduced-lbfgs1", "rti-full", "reduced-rti",
       "reduced-rti-motor", "reduced-rti-motor-H20", "reduced-rti2-motor-H20",
       "reduced-rti-motor-prep", "reduced-rti-motor-H20-prep", "reduced-rti-motor-H30-prep",
       "reduced-rti2-motor-H20-prep",
       "reduced800", "reduced800-rti2-motor-H20",
       "compiled-rti-motor-prep", "compiled-rti-prep", "compiled-rti-motor-H30-prep",
       "compiled-rti-motor-H20-prep")


class TimedLaw:
    """Stands in for a CausalLaw's decision law: times each decision."""

    def __init__(self, law):
        self.law = law
        self.cpu, self.wall = [], []

    def __call__(self, sample):
        c0, w0 = time.process_time(), time.perf_counter()
        k = self.law(sample)
        self.cpu.append(time.process_time() - c0)
        self.wall.append(time.perf_counter() - w0)
        return k

    def __getattr__(self, name):
        return getattr(self.law, name)


class Timed:
    """Wraps a CausalLaw: its decisions timed by ``TimedLaw``, and every
    1 ms call (observer update + time update, decision excluded) as well."""

    def __init__(self, ctrl):
        self.ctrl = ctrl
        self.law = ctrl.law = TimedLaw(ctrl.law)
        self.period_cpu = []

    def __call__(self, sample):
        n = len(self.law.cpu)
        c0 = time.process_time()
        k = self.ctrl(sample)
        c = time.process_time() - c0
        if len(self.law.cpu) > n:
            c -= self.law.cpu[-1]
        self.period_cpu.append(c)
        return k


def _stats(x):
    import numpy as np

    a = 1e3 * np.asarray(x, float)
    return {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max()), "over_period": int(np.count_nonzero(a > PERIOD_MS)),
            "n": int(a.size)}


def _parts(law, sample, reps: int = 20) -> dict:
    """CPU [ms] of the pieces of one decision of ``law`` (a fast law) on its
    last state: the horizon's forward run, the measure with its gradient,
    the adjoint sweep, the measure alone, and the whole decision."""
    import numpy as np

    y, t0 = law.source(sample, law)
    _, run, grad, value, u, _, _ = law._problem(y, t0)

    def cpu(f, n=reps):
        c = time.process_time()
        for _ in range(n):
            r = f()
        return 1e3 * (time.process_time() - c) / n, r

    fwd, (K, T) = cpu(lambda: run(u))
    both, _ = cpu(lambda: grad(K, T))
    gT = np.ones_like(T)
    adj, _ = cpu(lambda: law.model.grad_K(gT))
    val, _ = cpu(lambda: value(T))
    K0 = law.K.copy()

    def whole():
        law.K = K0.copy()
        return law.decide(y, t0)

    dec, _ = cpu(whole, 5)
    return {"forward_ms": fwd, "measure_grad_ms": both - adj, "adjoint_ms": adj,
            "measure_ms": val, "decision_ms": dec}


def _limit(rig):
    """The cached limit's dynamic % (None if the disk cache does not hold it)."""
    try:
        from mrdrive_core.experiments import limit_runs
        res = limit_runs.cached_limit(rig)
        return None if res is None else float(res.dynamic_percent_of_off)
    except Exception:  # noqa: BLE001 - a bench reports what it can
        return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default="nominal,reverse")
    ap.add_argument("--variants", default=",".join(ALL))
    ap.add_argument("--duration", type=float, default=1.0, help="run length [s]")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--out", default=None, help="also write the JSON object to this file")
    ap.add_argument("--parts", action="store_true",
                    help="after each fast variant's run: CPU of the pieces of one decision")
    args = ap.parse_args(argv)
    pinned = None
    try:
        cpu = sorted(os.sched_getaffinity(0))[0]
        os.sched_setaffinity(0, {cpu})
        pinned = cpu
    except (AttributeError, OSError):
        pass
    from mrdrive_core.experiments import feedback_study
    from mrdrive_core.model.rig import load_rig
    from mrdrive_core.optimal import horizon_fast, receding
    from mrdrive_core.plant import plant as P

    variants = [v for v in args.variants.split(",") if v]
    for v in variants:
        if v != "today" and v not in horizon_fast.VARIANTS:
            print(f"--variants: unknown variant {v!r} (of {', '.join(ALL)})", file=sys.stderr)
            return 2
    out = {"config": {"period_ms": PERIOD_MS, "duration_s": args.duration,
                      "pinned_cpu": pinned, "cpus": os.cpu_count(),
                      "base_settings": repr(receding.DEFAULT_SETTINGS),
                      "observer": "model", "control_period_s": 1e-3,
                      "load_phase": "rig default (phase 0)"},
           "runs": []}
    for name in [r for r in args.rig.split(",") if r]:
        rig = load_rig(name)
        runner = feedback_study.Runner(rig, args.duration)
        r_off = receding.off_rms(rig)
        lim = _limit(rig)
        for v in variants:
            if v == "today":
                ctrl = receding.make_controller(rig, r_off=r_off)
            else:
                ctrl = horizon_fast.make_controller(rig, v, r_off=r_off)
            timed = Timed(ctrl)
            load0 = os.getloadavg()[0]
            t0 = time.perf_counter()
            tr = P.simulate(rig, duration_s=args.duration, controller=timed,
                            control_period_s=1e-3)
            run_s = time.perf_counter() - t0
            load1 = os.getloadavg()[0]
            pct, peaks = feedback_study.percent_and_peaks(rig, runner.off, tr)
            parts = None
            if args.parts and v != "today":
                parts = _parts(ctrl.law.law, None)
            import numpy as np
            row = {"rig": name, "variant": v, "horizon": ctrl.law.model.H,
                   "max_iter": ctrl.law.s.max_iter,
                   "model_states": int(ctrl.law.model.plant.ny),
                   "step_ms": 1e3 * float(ctrl.law.model.sens.dt),
                   "cpu": _stats(timed.law.cpu), "wall": _stats(timed.law.wall),
                   "observer_cpu": _stats(timed.period_cpu),
                   "evaluations": float(np.mean(ctrl.law.law.stats["nfev"])),
                   "dynamic_percent_of_off": pct, "limit_percent": lim,
                   "prepare_cpu_s": ctrl.law.law.stats.get("prepare_cpu_s"),
                   "parts_cpu_ms": parts,
                   "run_wall_s": run_s, "load1_before": load0, "load1_after": load1}
            out["runs"].append(row)
            if not args.json:
                c, w = row["cpu"], row["wall"]
                print(f"{name:8s} {v:16s} H={row['horizon']:2d} it={row['max_iter']} "
                      f"step {row['step_ms']:.2f} ms ny={row['model_states']:2d} | cpu p50 "
                      f"{c['p50_ms']:7.2f} p99 {c['p99_ms']:7.2f} max {c['max_ms']:7.1f} | wall "
                      f"p50 {w['p50_ms']:7.2f} p99 {w['p99_ms']:7.2f} | >5ms {c['over_period']:3d}"
                      f"/{c['n']} | evals {row['evaluations']:.1f} | {pct:6.2f} % of off "
                      f"(limit {lim if lim is None else f'{lim:.2f}'}) | observer/1ms p99 "
                      f"{row['observer_cpu']['p99_ms']:.2f} ms | load {load0:.1f}"
                      f"->{load1:.1f}", flush=True)
                if parts:
                    print("    parts (CPU ms): " + ", ".join(
                        f"{k[:-3]} {x:.2f}" for k, x in parts.items()), flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1))
    if args.json:
        print(json.dumps(out))
    else:
        print(f"decision period {PERIOD_MS} ms; pinned to cpu {pinned} of {os.cpu_count()}; "
              f"base settings {receding.DEFAULT_SETTINGS} (each row: its horizon and iterations)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
