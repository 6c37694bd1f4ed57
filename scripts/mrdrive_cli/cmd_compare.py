"""`mrdrive compare`: off / passive / semi-active start-ups, RMS vs the paper."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from mrdrive_cli.control_plots import out_dir, pyplot, save
from mrdrive_cli.output import emit_json, print_table

HELP = ("run the uncontrolled, passive (eq. 10) and semi-active (eq. 9) "
        "start-ups and report the segments' RMS torque as % of uncontrolled")


def add_arguments(p) -> None:
    p.add_argument("--rig", default="nominal", help="nominal | reverse | YAML path")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time [s] (default rig control.duration_s or 1.5)")
    p.add_argument("--model", choices=("modal", "fem"), default="modal",
                   help="plant model (the controller always uses the modal FRFs)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--plot", metavar="DIR",
                   help="write Fig. 5/9-like torque plots and the Fig. 6-like k(t)")


def _plots(d: Path, rig, results, ctrls) -> None:
    plt = pyplot()

    mn = float(rig.rated_torque_nm)
    fig_no = 9 if getattr(rig, "layout", "") == "reverse" else 5
    off = results["off"]
    for mode in ("semi-active", "passive"):
        if mode not in results:
            continue
        res = results[mode]
        n = len(res.segment_names)
        fig, axes = plt.subplots(n, 1, figsize=(9, 2.6 * n), sharex=True)
        for i, ax in enumerate(np.atleast_1d(axes)):
            ax.plot(off.t, off.segment_torques[:, i] / mn, color="black", lw=0.6,
                    label="uncontrolled (k = 0)")
            ax.plot(res.t, res.segment_torques[:, i] / mn, color="0.6", lw=0.6,
                    label=mode)
            ax.set_ylabel(f"T / Mn [-]\n{res.segment_names[i]}")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="upper right")
        np.atleast_1d(axes)[-1].set_xlabel("time t [s]")
        fig.suptitle(f"Fig. {fig_no}-like: elastic torques, {rig.name}, {mode}")
        save(fig, d / f"torques_{rig.name}_{mode}.png")
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for mode, style in (("semi-active", "-"), ("passive", "--")):
        if mode not in results:
            continue
        res = results[mode]
        for j, name in enumerate(res.damper_names):
            ax.plot(res.t, res.k_effective[:, j], style,
                    color="black" if j == 0 else "0.55", lw=0.9,
                    label=f"{mode}: {name} (effective)")
    ctrl = ctrls.get("semi-active")
    if ctrl is not None and getattr(ctrl, "log", None):
        tt = np.array([r[0] for r in ctrl.log])
        kk = np.array([r[1] for r in ctrl.log])
        ax.plot(tt, kk[:, 0], ":", color="tab:blue", lw=0.7,
                label="semi-active: damper_1 command")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("damping coefficient k [N m s/rad]")
    ax.set_title(f"Fig. 6-like: control damping coefficients, {rig.name}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    save(fig, d / f"k_{rig.name}.png")


def run(args) -> int:
    from mrdrive_sim.core.rig import load_rig
    from mrdrive_controller.core import closed_loop

    rig = load_rig(args.rig)
    print(f"compare: {rig.name}, plant {args.model}: building FRF tables ...",
          file=sys.stderr)
    setup = closed_loop.control_setup(rig)
    print(f"compare: passive k0 = {setup.passive.k.round(4).tolist()} N m s/rad; "
          "running off, passive, semi-active ...", file=sys.stderr)
    summary, results, ctrls, _ = closed_loop.compare(
        rig, duration_s=args.duration, model=args.model, setup=setup)
    summary["plant_model"] = args.model
    if args.plot:
        d = out_dir(args.plot)
        _plots(d, rig, results, ctrls)
    if args.json:
        emit_json(summary)
        return 0
    rows = []
    for mode, m in summary["modes"].items():
        rows.append([mode, "all", m["rms_percent_of_off"], m["rms_dynamic_percent_of_off"],
                     "-", m["paper_percent_of_off"] if m["paper_percent_of_off"]
                     is not None else "-"])
        for name, s in m["segments"].items():
            rows.append([mode, name, s["rms_percent_of_off"],
                         s["rms_dynamic_percent_of_off"], s["peak_over_mn"], "-"])
    print_table(["mode", "segment", "RMS % of off", "dyn. RMS % of off",
                 "peak |T|/Mn", "paper %"], rows,
                title=f"{rig.name}: elastic torque RMS over {summary['duration_s']:.3g} s "
                      f"start-up (passive k0 = {np.round(setup.passive.k, 4).tolist()})")
    return 0
