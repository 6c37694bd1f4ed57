"""`mrdrive simulate`: one start-up plus steady operation of the uncontrolled rig."""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from mrdrive_cli.output import emit_json, print_table

HELP = ("start-up and steady operation, dampers off (k = 0), passive or semi-active: "
        "peak, RMS and dynamic RMS of the named segments' elastic torques over Mn (Figs. 4, 5)")


def add_arguments(p) -> None:
    p.add_argument("--rig", default="nominal", help="nominal, reverse or a rig YAML path")
    p.add_argument("--mode", choices=("off", "passive", "semi-active"), default="off",
                   help="damper mode: off = k = 0 exactly (rings decoupled), the paper's "
                        "uncontrolled rig; passive = the eq. 10 optimum; semi-active = "
                        "eq. 9 every control period from the measured speeds")
    p.add_argument("--control-period", type=float, default=1e-3, metavar="S",
                   help="control period of passive/semi-active [s] (default 1e-3)")
    p.add_argument("--model", choices=("modal", "fem"), default="modal",
                   help="hybrid model in modal coordinates (default) or the FEM model")
    p.add_argument("--duration", type=float, default=2.0, metavar="S",
                   help="simulated time [s] (default 2)")
    p.add_argument("--n-modes", type=int, default=None,
                   help="modal coordinates incl. the rigid-body mode (default: all "
                        "modes up to 1500 Hz)")
    p.add_argument("--n-elements", type=int, default=74, help="FEM rod elements (74)")
    p.add_argument("--fem-mass", choices=("consistent", "lumped"), default="consistent",
                   help="FEM mass matrix: consistent (default) or row-sum lumped "
                        "(about 6x faster, same low modes)")
    p.add_argument("--dt", type=float, default=None,
                   help="integration step [s] (default: automatic, <= 1e-4)")
    p.add_argument("--output-rate", type=float, default=2000.0,
                   help="recording rate [Hz] (2000)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--plot", metavar="DIR",
                   help="write simulate_torques.png (Fig. 4-like) and "
                        "simulate_segments.png (Fig. 5-like)")


def _plots(res, mn: float, rig_name: str, model: str, outdir: str,
           damper_text: str = "dampers off") -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = Path(outdir)
    d.mkdir(parents=True, exist_ok=True)
    files = []
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(res.t, res.motor_torque / mn, color="black", lw=0.8,
            label="electromagnetic (driving) torque T_e")
    ax.plot(res.t, res.retarding_torque / mn, color="0.6", lw=0.8,
            label="retarding torque M_r (eq. 12)")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("torque / Mn [-]")
    ax.set_title(f"Fig. 4-like: driving and retarding torques, {rig_name} rig, "
                 f"{model} model, {damper_text}")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right")
    fig.tight_layout()
    f = d / "simulate_torques.png"
    fig.savefig(f, dpi=120)
    plt.close(fig)
    files.append(str(f))

    nseg = len(res.segment_names)
    fig, axes = plt.subplots(nseg, 1, figsize=(9, 2.6 * nseg), sharex=True, squeeze=False)
    qs = res.quasi_static(res.segment_torques)
    for i, name in enumerate(res.segment_names):
        ax = axes[i, 0]
        ax.plot(res.t, res.segment_torques[:, i] / mn, color="black", lw=0.7,
                label=f"elastic torque, {name}")
        ax.plot(res.t, qs[:, i] / mn, color="tab:orange", lw=1.2,
                label=f"quasi-static (low-pass {res.quasi_static_cutoff_hz:.1f} Hz)")
        ax.set_ylabel("torque / Mn [-]")
        ax.set_title(f"({chr(ord('a') + i)}) {name}", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time t [s]")
    fig.suptitle(f"Fig. 5-like: elastic torques of the named segments, {rig_name} rig, "
                 f"{model} model, {damper_text}")
    fig.tight_layout()
    f = d / "simulate_segments.png"
    fig.savefig(f, dpi=120)
    plt.close(fig)
    files.append(str(f))
    return files


def run(args) -> int:
    from mrdrive_sim.core import plant
    from mrdrive_sim.core.rig import load_rig

    rig = load_rig(args.rig)
    mn = float(rig.rated_torque_nm)
    controller, damper_text = None, "dampers off"
    if args.mode != "off":
        from mrdrive_controller.core.closed_loop import make_controller

        controller = make_controller(rig, args.mode)
        damper_text = f"dampers {args.mode}"
    print(f"simulate: {rig.name}, {args.model} model, {args.duration:g} s, {damper_text} "
          "(compiling the kernel on first use) ...", file=sys.stderr)
    t0 = time.perf_counter()
    res = plant.simulate(rig, duration_s=args.duration, controller=controller,
                         control_period_s=args.control_period,
                         output_rate_hz=args.output_rate, model=args.model,
                         n_modes=args.n_modes, n_elements=args.n_elements, dt=args.dt,
                         fem_mass=args.fem_mass)
    wall = time.perf_counter() - t0
    stats = res.segment_stats(mn)
    tool = res.sensor_names.index("tool") if "tool" in res.sensor_names else -1
    final_rpm = float(np.mean(res.sensor_speeds[res.t >= res.t[-1] - 0.2, tool])) * 30 / np.pi
    settings = dict(res.settings)
    settings.update({"rig": rig.name, "mode": args.mode, "rated_torque_nm": mn,
                     "wall_time_s": wall,
                     "quasi_static": "zero-phase 2nd-order Butterworth low-pass at "
                                     f"{res.quasi_static_cutoff_hz:.2f} Hz (f1/4)",
                     "final_tool_speed_rpm": final_rpm,
                     "motor_torque_peak_over_mn": float(np.max(res.motor_torque) / mn)})
    out = {"segments": stats, "settings": settings}
    if args.plot:
        out["figures"] = _plots(res, mn, rig.name, settings["model"], args.plot, damper_text)
        for f in out["figures"]:
            print(f"wrote {f}", file=sys.stderr)
    if args.json:
        emit_json(out)
        return 0
    rows = [[name, s["peak_over_mn"], s["rms_over_mn"], s["rms_dynamic_over_mn"]]
            for name, s in stats.items()]
    print_table(["segment", "peak/Mn", "RMS/Mn", "RMS dynamic/Mn"], rows,
                title=f"{rig.name} rig, {settings['model']} model (n={settings['n']}), "
                      f"{damper_text}, {args.duration:g} s, dt={settings['dt_s']:.3g} s")
    print(f"quasi-static torque: {settings['quasi_static']}; RMS over the whole run")
    print(f"peak motor torque {settings['motor_torque_peak_over_mn']:.2f} Mn, tool speed "
          f"at the end {final_rpm:.0f} rpm, wall time {wall:.2f} s")
    return 0
