"""Motor study behind docs/motor.md: why the paper's five figures cannot all be
met within 2 %, how the fitted motor moves across its assumptions' bounds,
and what the alternative readings of the figures give.

Run (from the worktree, PYTHONPATH as in the docs):

    python scripts/motor_study.py [--quick] [--json]

Modules: ``motor_figures`` is ``experiments.identification.motor`` (the
figures, targets and fit), ``motor_steady`` is ``plant.motor_steady`` (the
equivalent circuit).

Sections (all SI; torques over Mn = 21.5 N m):

1. ``steady``: least squares of the three steady figures alone (start 3.9,
   breakdown 4.65, 1680 rpm under Mn) over all eight circuit parameters of
   the double cage, from ``n_starts`` random starts in wide bounds, no
   time simulation: the smallest reachable relative errors; and Kloss's
   bound (``motor_steady.kloss_start_bound``) for the paper's pair.
2. ``assumptions``: the default fit (``motor_figures.fit_params``: R_s, L_ls = L_lr,
   R_r free) repeated with L_m at 0.12 and 0.3 H, with the leakage split
   L_ls/(L_ls + L_lr) at 0.3 and 0.7 instead of 0.5, and with a genuine
   double cage of fixed shape (R_r1 = 4 R_r2, L_lr2 = 4 L_lr1, L_lr1 + L_lr2
   = L_ls) instead of the single-cage equivalent: the figures and the
   fitted values.
3. ``readings``: for the default motor, the time-domain alternatives of the
   figures (``motor_figures.figures`` keys ``td_*`` and the envelope at t = 0).
4. ``reading_fits`` (``--reading-fits``, a few minutes): ``motor_figures.fit_params``
   with time-domain readings in place of the steady starting / breakdown
   torque (and of the 60 Hz amplitude), all six circuit parameters R_s,
   L_ls, R_r1, L_lr1, R_r2, L_lr2 free, equal weights: the largest
   relative misfit of the five figures.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for sub in ("src/mrdrive_core", "scripts"):
    sys.path.insert(0, str(ROOT / sub))

import numpy as np  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

from mrdrive_core.experiments.identification import motor as motor_figures  # noqa: E402
from mrdrive_core.plant import motor, motor_steady  # noqa: E402

MN = 21.5
FIVE = tuple(motor_figures.TARGETS)


def steady_feasibility(n_starts: int = 40, seed: int = 0) -> dict:
    names = ["R_s", "L_ls", "L_m", "R_r1", "L_lr1", "R_r2", "L_lr2", "L_lr12"]
    lo = np.log([0.01, 0.05e-3, 0.05, 0.05, 0.01e-3, 0.02, 0.01e-3, 0.001e-3])
    hi = np.log([5, 50e-3, 3, 100, 50e-3, 50, 100e-3, 30e-3])
    s_n = 1.0 - 1680.0 / 1800.0

    def res(lx):
        mp = replace(motor.MotorParams(), **dict(zip(names, np.exp(lx))))
        try:
            sn = motor_steady.slip_at_torque(mp, MN)
        except ValueError:
            return np.full(3, 100.0)
        return np.array([motor_steady.steady_state_torque(mp, 1.0) / MN / 3.9 - 1.0,
                         motor_steady.breakdown_torque(mp) / MN / 4.65 - 1.0, sn / s_n - 1.0])

    rng = np.random.default_rng(seed)
    best = None
    for _ in range(n_starts):
        x0 = lo + rng.uniform(0.1, 0.9, lo.size) * (hi - lo)
        s = least_squares(res, x0, bounds=(lo, hi), xtol=1e-12, ftol=1e-12)
        if best is None or np.max(np.abs(s.fun)) < np.max(np.abs(best.fun)):
            best = s
    return {"relative_errors_start_breakdown_slip": [float(v) for v in best.fun],
            "max_abs_relative_error": float(np.max(np.abs(best.fun))),
            "params": dict(zip(names, (float(v) for v in np.exp(best.x)))),
            "kloss_min_start_ratio_for_paper_pair":
                motor_steady.kloss_start_bound(s_n, 4.65) * 4.65,
            "n_starts": n_starts}


def _fit(build, x0, lo, hi, dt):
    w = np.array([motor_figures.FIT_WEIGHTS.get(k, 1.0) for k in FIVE])

    def res(lx):
        try:
            f = motor_figures.figures(build(np.exp(lx)), dt=dt)
        except ValueError:
            return np.full(len(FIVE), 1e3)
        return w * np.array([(f[k] - t) / (tol * abs(t) if kind == "rel" else tol)
                             for k, (t, tol, kind) in motor_figures.TARGETS.items()])

    s = least_squares(res, np.log(x0), bounds=(np.log(lo), np.log(hi)), diff_step=1e-2,
                      jac="3-point", xtol=1e-10, ftol=1e-12, gtol=1e-12)
    mp = build(np.exp(s.x))
    f = motor_figures.figures(mp, dt=dt)
    return {"params": {k: float(v) for k, v in mp.to_dict().items()},
            "figures": {k: float(f[k]) for k in FIVE},
            "relative_errors": {k: float(f[k] / motor_figures.TARGETS[k][0] - 1.0) for k in FIVE}}


def assumptions(dt: float) -> dict:
    base = motor.MotorParams()
    out = {}

    def single(lm=0.2, split=0.5):
        def build(v):
            rs, lsum, rr = v          # lsum = L_ls + L_lr
            mp = replace(base, R_s=rs, L_m=lm, L_ls=split * lsum)
            return motor.single_cage(mp, R_r=rr, L_lr=(1.0 - split) * lsum)
        return build

    x0, lo, hi = (0.8, 9.3e-3, 2.4), (0.3, 3e-3, 0.5), (2.0, 24e-3, 5.0)
    out["default (L_m 0.2 H, split 0.5)"] = _fit(single(), x0, lo, hi, dt)
    for lm in (0.12, 0.3):
        out[f"L_m {lm} H"] = _fit(single(lm=lm), x0, lo, hi, dt)
    for split in (0.3, 0.7):
        out[f"split {split}"] = _fit(single(split=split), x0, lo, hi, dt)

    def double(v):
        rs, lls, r2 = v               # L_lr1 = L_ls/5, L_lr2 = 4 L_ls/5: L_lr1 + L_lr2 = L_ls
        return replace(base, R_s=rs, L_ls=lls, R_r1=4 * r2, R_r2=r2, L_lr1=lls / 5,
                       L_lr2=4 * lls / 5, L_lr12=0.0)

    out["double cage R_r1 = 4 R_r2, L_lr2 = 4 L_lr1"] = _fit(
        double, (0.8, 4.6e-3, 3.0), (0.3, 1.5e-3, 0.3), (2.0, 15e-3, 8.0), dt)
    return out


def readings(dt: float) -> dict:
    """Alternative readings of the default motor, its quasi-static run-up
    times (quadrature of J dOmega/(T(Omega) - mean M_r(Omega)) over the steady
    curve) and the five figures at steps 1e-4, 2e-5 and 5e-6 s."""
    from scipy.integrate import quad

    from mrdrive_core.plant import load

    mp, lp = motor.MotorParams(), load.LoadParams()
    f = motor_figures.figures(mp, dt=dt)
    keys = ("starting_torque_ratio", "td_initial_centre_ratio", "td_mean_2_6_ratio",
            "breakdown_torque_ratio", "td_max_quasistatic_ratio", "transient_60hz_ratio",
            "td_initial_amplitude_ratio", "transient_envelope0_ratio", "runup_time_s",
            "runup_time_5pct_s", "runup_time_2pct_s", "kloss_start_bound_ratio")
    out = {k: float(f[k]) for k in keys}
    wf, ws = f["final_speed_rpm"] * math.pi / 30.0, mp.omega_sync
    for band in (0.10, 0.05, 0.02):
        out[f"quasi_static_runup_{round(100 * band)}pct_s"] = quad(
            lambda w: 0.215 / (motor_steady.steady_state_torque(mp, 1.0 - w / ws)
                               - load.mean_torque(lp, w)), 0.0, (1.0 - band) * wf,
            limit=200)[0]
    for h in (1e-4, 2e-5, 5e-6):
        g = motor_figures.figures(mp, dt=h)
        for k in FIVE:
            out[f"{k} @ dt {h:g}"] = float(g[k])
    return out


READING_SETS = {
    "envelope centre + steady breakdown": ("td_initial_centre_ratio", "breakdown_torque_ratio",
                                           "transient_60hz_ratio"),
    "mean of periods 2-6 + steady breakdown": ("td_mean_2_6_ratio", "breakdown_torque_ratio",
                                               "transient_60hz_ratio"),
    "envelope centre + time-domain maximum": ("td_initial_centre_ratio",
                                              "td_max_quasistatic_ratio",
                                              "transient_60hz_ratio"),
    "envelope centre and half-width + steady breakdown": (
        "td_initial_centre_ratio", "breakdown_torque_ratio", "td_initial_amplitude_ratio"),
}


def reading_fits(dt: float) -> dict:
    free = ("R_s", "L_ls", "R_r1", "L_lr1", "R_r2", "L_lr2")
    out = {}
    for name, (start_key, max_key, amp_key) in READING_SETS.items():
        tg = {"rated_speed_rpm": motor_figures.TARGETS["rated_speed_rpm"],
              start_key: (3.9, 0.02, "rel"), max_key: (4.65, 0.02, "rel"),
              amp_key: (5.8, 0.02, "rel"), "runup_time_s": motor_figures.TARGETS["runup_time_s"]}
        best = None
        for st in ((0.8, 4e-3, 6.0, 1e-3, 1.0, 8e-3), (0.8, 5e-3, 8.0, 5e-3, 2.5, 6e-3)):
            mp, info = motor_figures.fit_params(targets=tg, free=free, start=st, weights={}, dt=dt)
            err = {k: float(info["figures"][k] / t - 1.0) for k, (t, _, _) in tg.items()}
            worst = max(abs(v) for v in err.values())
            if best is None or worst < best["max_abs_relative_error"]:
                best = {"max_abs_relative_error": worst, "relative_errors": err,
                        "params": {k: float(v) for k, v in mp.to_dict().items()}}
        out[name] = best
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10 random starts, dt 5e-5")
    ap.add_argument("--reading-fits", action="store_true", help="also section 4")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    dt = 5e-5 if a.quick else 2e-5
    res = {"steady": steady_feasibility(10 if a.quick else 40),
           "assumptions": assumptions(dt), "readings": readings(dt), "dt_s": dt}
    if a.reading_fits:
        res["reading_fits"] = reading_fits(dt)
    if a.json:
        print(json.dumps(res, indent=1))
        return 0
    st = res["steady"]
    print("1. steady figures alone, all 8 circuit parameters free: relative errors "
          "start %+.2f %%, breakdown %+.2f %%, rated slip %+.2f %%"
          % tuple(100 * v for v in st["relative_errors_start_breakdown_slip"]))
    print("   Kloss: with breakdown 4.65 Mn at 1680 rpm no cage rotor starts below "
          f"{st['kloss_min_start_ratio_for_paper_pair']:.3f} Mn")
    print("2. refits across the assumptions (relative errors in %: "
          + ", ".join(FIVE) + ")")
    for name, r in res["assumptions"].items():
        e = " ".join(f"{100 * r['relative_errors'][k]:+6.2f}" for k in FIVE)
        p = r["params"]
        print(f"   {name:45s} {e}   R_s {p['R_s']:.3f}  L_ls {1e3 * p['L_ls']:.2f} mH  "
              f"R_r1 {p['R_r1']:.3f} R_r2 {p['R_r2']:.3f}  L_lr1 {1e3 * p['L_lr1']:.2f} "
              f"L_lr2 {1e3 * p['L_lr2']:.2f} mH  L_m {p['L_m']:.3f} H")
    print("3. readings of the default motor:")
    for k, v in res["readings"].items():
        print(f"   {k:30s} {v:.4f}")
    for name, r in res.get("reading_fits", {}).items():
        e = ", ".join(f"{k} {100 * v:+.2f}" for k, v in r["relative_errors"].items())
        print(f"4. {name}: largest misfit {100 * r['max_abs_relative_error']:.2f} % ({e})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
