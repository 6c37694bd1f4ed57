"""Latency of one eq. 9 solve and one estimator update, on one core.

Run:  .venv/bin/python bench/bench_control.py [--rig nominal] [--n 5000] [--parts]

Prints p50/p99/max [ms] of
  * estimator.update (speeds -> omega_e, omega_r),
  * laws.solve_eq9 on the spread spectra (spreading + weighted FRF-table integral
    + refinement),
  * the whole semi-active controllers.Controller call (both),
over speeds taken along a synthetic start-up (0 -> rated in 0.5 s), next to
the MR actuator lag of the rig (the goal: p99 of one solve < 1 ms, far below
the lag); eq. 9 both through the numpy reference (``estimator.spread`` +
``laws.solve_eq9``) and through the compiled path the controllers use
(``laws.solve_eq9_lines``).

Then the batch closed loop, side by side in one run (``--duration`` s
start-up, control period 1 ms, output 2 kHz as ``compare``; plant and
ControlSetup built before timing, best of ``--repeat``): the plant alone
(mode off), the semi-active loop with eq. 9 through the numpy reference, and
the semi-active loop as shipped, each as simulated s per wall s and per
CPU s of this process (the latter less sensitive to a loaded machine).  BLAS is pinned to one thread before numpy is imported; the
process is pinned to one CPU when the OS allows.
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
           "NUMBA_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from types import SimpleNamespace  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
for sub in ("src/mrdrive_core",):
    sys.path.insert(0, str(ROOT / sub))

import numpy as np  # noqa: E402


def _pct(x):
    x = np.asarray(x) * 1e3
    return np.percentile(x, 50), np.percentile(x, 99), x.max()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default="nominal")
    ap.add_argument("--n", type=int, default=5000, help="calls per measurement")
    ap.add_argument("--duration", type=float, default=1.0, help="closed-loop run [s]")
    ap.add_argument("--repeat", type=int, default=3, help="closed-loop runs, best taken")
    ap.add_argument("--parts", action="store_true",
                    help="also: the shipped loop's time per part (estimator, eq. 9, plant) "
                         "and one compiled solve with the table hot vs evicted")
    args = ap.parse_args(argv)
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    except (AttributeError, OSError):
        pass
    from mrdrive_core.control import controllers, estimator, laws
    from mrdrive_core.model.rig import load_rig

    rig = load_rig(args.rig)
    t0 = time.perf_counter()
    setup = controllers.control_setup(rig)
    t_setup = time.perf_counter() - t0
    cfg = setup.estimator
    n = args.n
    t = np.arange(n) * 1e-3
    om = cfg.rated_speed_rad_s * np.clip(t / 0.5, 0, 1)
    rng = np.random.default_rng(0)
    speeds = np.column_stack([om, om, om, om]) + rng.normal(0, 2.0, (n, 4))
    speeds[:, 3] *= 0.99

    st = estimator.EstimatorState()
    t_upd, specs = [], []
    for i in range(n):
        a = time.perf_counter()
        st, sp = estimator.update(cfg, st, t[i], speeds[i])
        t_upd.append(time.perf_counter() - a)
        specs.append(sp)
    t_solve, t_fast = [], []
    for sp in specs:
        a = time.perf_counter()
        laws.solve_eq9(setup.law, estimator.spread(cfg.freq_hz, sp.lines_e, cfg.line_width_hz),
                       estimator.spread(cfg.freq_hz, sp.lines_r, cfg.line_width_hz))
        t_solve.append(time.perf_counter() - a)
    laws.solve_eq9_lines(setup.law, cfg.freq_hz, cfg.line_width_hz, specs[0].lines_e,
                         specs[0].lines_r)  # load / compile the kernel
    for sp in specs:
        a = time.perf_counter()
        laws.solve_eq9_lines(setup.law, cfg.freq_hz, cfg.line_width_hz, sp.lines_e, sp.lines_r)
        t_fast.append(time.perf_counter() - a)
    ctrl = controllers.Controller(setup, "semi-active", log=False)
    names = ("motor", "damper_1", "damper_2", "tool")
    t_call = []
    for i in range(n):
        s = SimpleNamespace(t=t[i], sensor_names=names, sensor_speeds=speeds[i])
        a = time.perf_counter()
        ctrl(s)
        t_call.append(time.perf_counter() - a)
    lag = min(d.lag_s for d in rig.dampers)
    print(f"rig {rig.name}: table {setup.table.shape} x {setup.table.freq_hz.size} "
          f"frequencies, start-up setup {t_setup:.3f} s; MR lag {lag * 1e3:.1f} ms; "
          f"{n} calls each, one core")
    print(f"{'step':<28}{'p50 [ms]':>10}{'p99 [ms]':>10}{'max [ms]':>10}"
          f"{'p99 / lag':>11}")
    for name, x in (("estimator.update", t_upd), ("spread + laws.solve_eq9", t_solve),
                    ("laws.solve_eq9_lines", t_fast),
                    ("Controller() semi-active", t_call)):
        p50, p99, mx = _pct(x)
        ratio = p99 / (lag * 1e3) if lag > 0 else float("nan")
        print(f"{name:<28}{p50:>10.4f}{p99:>10.4f}{mx:>10.4f}{ratio:>11.3f}")
    loop = closed_loop_speeds(rig, setup, args.duration, args.repeat)
    print(f"batch closed loop, {args.duration:g} s start-up, control period 1 ms, "
          f"best of {args.repeat} (simulated s per wall s):")
    print(f"  {'':<44}{'per wall s':>12}{'per CPU s':>12}")
    for name, (v, vc) in loop.items():
        print(f"  {name:<44}{v:>12.2f}{vc:>12.2f}")
    if args.parts:
        wall, parts = loop_parts(rig, setup, args.duration, args.repeat)
        print(f"shipped loop by part (perf_counter around each call, best of {args.repeat}): "
              f"{wall * 1e3:.1f} ms wall")
        for name, v in parts.items():
            print(f"  {name:<26}{v * 1e6 / (args.duration * 1e3):>8.1f} us/period"
                  f"{100 * v / wall:>6.0f} %")
        hot, cold = table_cache_effect(setup)
        print(f"one compiled eq. 9 solve at rated speed: table hot {hot:.1f} us, "
              f"table evicted (8 MB touched before each solve) {cold:.1f} us")
    return 0


def loop_parts(rig, setup, duration, repeat):
    """(wall [s], {part: seconds}) of the shipped semi-active loop, the
    estimator update, eq. 9 (command_k) and Plant.advance timed in place."""
    from mrdrive_core.control import controllers, estimator
    from mrdrive_core.plant import plant as pl

    acc = {}

    def timed(name, fn):
        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                acc[name] = acc.get(name, 0.0) + time.perf_counter() - t0
        return wrapper
    saved = (estimator.update, controllers.command_k, pl.Plant.advance)
    estimator.update = timed("estimator.update", saved[0])
    controllers.command_k = timed("command_k (eq. 9)", saved[1])
    pl.Plant.advance = timed("Plant.advance", saved[2])
    best = (float("inf"), {})
    try:
        for _ in range(repeat):
            acc.clear()
            p = pl.Plant(rig)
            ctrl = controllers.Controller(setup, "semi-active", log=False)
            t0 = time.perf_counter()
            pl.simulate(rig, duration_s=duration, controller=ctrl, plant=p)
            w = time.perf_counter() - t0
            if w < best[0]:
                best = (w, dict(acc))
    finally:
        estimator.update, controllers.command_k, pl.Plant.advance = saved
    wall, parts = best
    parts["rest (loop, Controller)"] = wall - sum(parts.values())
    return wall, parts


def table_cache_effect(setup, n=2000):
    """Mean [us] of one compiled solve with the table hot and evicted."""
    from mrdrive_core.control import estimator, laws

    cfg = setup.estimator
    _, le, lr = estimator.excitation_lines(cfg, cfg.rated_speed_rad_s, cfg.rated_speed_rad_s)
    junk = np.ones(2 ** 20)   # 8 MB

    def mean(evict):
        tot = 0.0
        for _ in range(n):
            if evict:
                junk.sum()
            a = time.perf_counter()
            laws.solve_eq9_lines(setup.law, cfg.freq_hz, cfg.line_width_hz, le, lr)
            tot += time.perf_counter() - a
        return tot / n * 1e6
    return mean(False), mean(True)


def _reference_eq9_lines(law, freq_hz, width_hz, lines_e, lines_r):
    """eq. 9 of the lines through the numpy reference (spread + solve_eq9)."""
    from mrdrive_core.control import estimator, laws

    def w(x):
        return estimator.spread(freq_hz, np.asarray(x, float).reshape(-1, 2), width_hz)
    return laws.solve_eq9(law, w(lines_e), w(lines_r))


def closed_loop_speeds(rig, setup, duration, repeat) -> dict:
    """Simulated s per wall s of the plant alone and of the semi-active loop
    (eq. 9 through the numpy reference, then as shipped)."""
    from mrdrive_core.control import controllers, laws
    from mrdrive_core.plant import plant as pl

    def run(mode):
        best, best_cpu = float("inf"), float("inf")
        for _ in range(repeat):
            p = pl.Plant(rig)
            ctrl = None if mode == "off" else controllers.Controller(setup, mode, log=False)
            a, c = time.perf_counter(), time.process_time()
            pl.simulate(rig, duration_s=duration, controller=ctrl, plant=p)
            best = min(best, time.perf_counter() - a)
            best_cpu = min(best_cpu, time.process_time() - c)
        return duration / best, duration / best_cpu

    pl.simulate(rig, duration_s=0.01, plant=pl.Plant(rig))   # JIT / cache load
    out = {"plant alone (off)": run("off")}
    fast = laws.solve_eq9_lines
    laws.solve_eq9_lines = _reference_eq9_lines
    try:
        out["semi-active, eq. 9 numpy reference"] = run("semi-active")
    finally:
        laws.solve_eq9_lines = fast
    out["semi-active, compiled eq. 9 (shipped)"] = run("semi-active")
    return out


if __name__ == "__main__":
    sys.exit(main())
