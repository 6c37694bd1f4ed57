"""`mrdrive motor`: the induction motor's figures against the paper's."""
from __future__ import annotations

import sys

from mrdrive_cli import checks
from mrdrive_cli.output import emit_json, print_table

HELP = ("induction-motor figures (rated speed, starting, breakdown and transient "
        "torque, run-up time) against the paper's, pass/fail; --fit refits")

_UNITS = {"rated_speed_rpm": "rpm", "runup_time_s": "s"}


#: rigid-line inertia [kg m^2]: up to 100 times the paper's 0.215
INERTIA = checks.number(0.0, 21.5, lo_open=True, unit="kg m^2")
#: RK4 step [s]: the figures agree to 4 digits from 1e-5 to 5e-5 s (docs/motor.md)
#: and at 1e-4 s still to 3 with the default's (`mrdrive motor --dt 1e-4`); 1e-6
#: makes the start-up simulation 20 times longer than the default
DT = checks.number(1e-6, 1e-4, unit="s")
#: run-up band: a fraction of the final speed
BAND = checks.number(0.0, 1.0, lo_open=True, hi_open=True)


def add_arguments(parser) -> None:
    parser.add_argument("--rig", default=None,
                        help="take the nameplate, the motor/load sections and the total "
                        "inertia from this rig (bundled name or YAML path); default: the "
                        "nominal rig's nameplate and motor with the paper's 0.215 kg m^2")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a motor parameter (MotorParams field, SI), repeatable")
    parser.add_argument("--inertia", type=INERTIA, default=None,
                        help="rigid-line inertia for the run-up [kg m^2], "
                        f"{INERTIA.text} (default 0.215)")
    parser.add_argument("--dt", type=DT, default=2e-5,
                        help=f"fixed RK4 step of the start-up simulation [s], {DT.text} "
                        "(default 2e-5)")
    parser.add_argument("--band", type=BAND, default=0.10,
                        help="run-up criterion: speed first within this fraction of its "
                        f"final mean, {BAND.text} (default 0.10)")
    parser.add_argument("--fit", action="store_true",
                        help="refit R_s, L_ls = L_lr and R_r (single-cage equivalent in the "
                        "double-cage model) to the targets first (scipy, deterministic "
                        "start) and report the fitted set")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object instead of the table")
    parser.add_argument("--plot", metavar="FILE.png",
                        help="write a Fig. 4-like plot: start-up torques and speed, and "
                        "the quasi-static torque-speed curve")


def _overrides(items) -> dict:
    out = {}
    for item in items:
        key, sep, val = item.partition("=")
        if not sep:
            raise checks.UsageError(f"--set expects KEY=VALUE, not {item!r}")
        try:
            out[key.strip()] = float(val)
        except ValueError:
            raise checks.UsageError(f"--set {item}: {val!r} is not a number") from None
    return out


def run(args) -> int:
    from mrdrive_core.experiments import figures
    from mrdrive_core.experiments.identification import motor as motor_figures
    from mrdrive_core.model.natural_frequencies import PAPER_TOTAL_INERTIA_KGM2
    from mrdrive_core.plant import load, motor, motor_steady

    rig = checks.load_rig(args.rig or "nominal")
    if args.plot:
        checks.writable_file(args.plot, "--plot")
    try:
        inertia = PAPER_TOTAL_INERTIA_KGM2
        if args.rig:
            inertia = rig.total_inertia_kgm2
        if args.inertia is not None:
            inertia = args.inertia
        mp = motor.MotorParams.from_rig(rig)
        if args.set:
            try:
                mp = motor.MotorParams.from_dict({**mp.to_dict(), **_overrides(args.set)})
            except ValueError as exc:
                raise checks.UsageError(f"--set: {exc}") from None
        lp = load.LoadParams.from_rig(rig)
        fit_info = None
        if args.fit:
            print("mrdrive motor: fitting R_s, L_ls = L_lr, R_r ...", file=sys.stderr)
            mp, fit_info = motor_figures.fit_params(base=mp, inertia=inertia, load=lp,
                                                    dt=args.dt, runup_band=args.band)
        figs = motor_figures.figures(mp, inertia=inertia, load=lp, dt=args.dt,
                                     runup_band=args.band)
    except ValueError as exc:
        raise checks.UsageError(str(exc)) from None
    rows = motor_figures.compare(figs)
    res = dict(figs)
    res.update({
        "params": mp.to_dict(), "inertia_kgm2": inertia, "load": lp.__dict__.copy(),
        "dt_s": args.dt, "targets": rows, "all_pass": all(r["pass"] for r in rows),
        "fitted": fit_info is not None,
    })
    if fit_info is not None:
        res["fit_nfev"] = fit_info["nfev"]
        res["fit_normalised_residuals"] = [float(v) for v in fit_info["residuals"]]
    if args.plot:
        figures.motor_startup(mp, lp, inertia, args.plot, args.dt)
        print(f"mrdrive motor: wrote {args.plot}", file=sys.stderr)
        res["plot"] = args.plot
    if args.json:
        emit_json(res)
        return 0
    table = []
    for r in rows:
        unit = _UNITS.get(r["name"], "x M_n")
        table.append((r["name"], unit, r["target"], r["obtained"], r["tolerance"],
                      r["error"], "pass" if r["pass"] else "FAIL"))
    print_table(["figure", "unit", "target", "obtained", "tolerance (+-)", "error", "result"],
                table, title=f"induction motor vs the paper (rigid line {inertia:g} kg m^2, "
                f"load '{lp.type}', dt {args.dt:g} s)")
    print("definitions: rated speed under a constant M_n (equivalent circuit); "
          "transient = half the first swing of T_e after switch-on; run-up = speed "
          f"first within {100 * args.band:g} % of its final mean")
    print(f"  run-up within 5 %: {figs['runup_time_5pct_s']:.3f} s, within 2 %: "
          f"{figs['runup_time_2pct_s']:.3f} s; final mean speed under the load "
          f"{figs['final_speed_rpm']:.1f} rpm")
    print(f"  transient envelope at t=0: {figs['transient_envelope0_ratio']:.2f} M_n, decay "
          f"{figs['transient_tau_s']:.3f} s, {figs['transient_freq_hz']:.1f} Hz; breakdown "
          f"slip {figs['breakdown_slip']:.3f}, rated slip {figs['rated_slip']:.4f}")
    print(f"  Kloss bound: no cage rotor with this breakdown torque and rated slip starts "
          f"below {figs['kloss_start_bound_ratio']:.3f} M_n (paper's pair: "
          f"{motor_steady.kloss_start_bound(1 - 1680 / 1800, 4.65) * 4.65:.3f} M_n > 3.9 M_n)")
    print(f"  time-domain readings: envelope centre / half-width at the first trough "
          f"{figs['td_initial_centre_ratio']:.3f} / {figs['td_initial_amplitude_ratio']:.3f} "
          f"M_n, mean over periods 2-6 {figs['td_mean_2_6_ratio']:.3f} M_n, largest "
          f"one-period mean {figs['td_max_quasistatic_ratio']:.3f} M_n")
    print("parameters" + (" (fitted)" if fit_info else "") + ": " + ", ".join(
        f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in mp.to_dict().items()))
    return 0   # a report that ran; which figures miss the paper's is in it
