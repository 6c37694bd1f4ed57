"""`mrdrive eigen`: natural frequencies and eigenfunctions of a rig."""
from __future__ import annotations

import math
import sys

import numpy as np

from mrdrive_cli.output import emit_json, print_table

HELP = ("natural frequencies of the rig (hybrid and FEM side by side), total "
        "inertia, and a Fig. 3-like plot of the first eigenfunctions")


def add_arguments(parser) -> None:
    parser.add_argument("--rig", default="nominal",
                        help="bundled rig name (nominal, reverse) or a YAML path")
    parser.add_argument("--elements", type=int, default=74,
                        help="rod elements of the FEM model (default 74, as in the paper)")
    parser.add_argument("--f-max", type=float, default=1500.0, dest="f_max",
                        help="list natural frequencies up to this frequency [Hz] "
                        "(default 1500)")
    parser.add_argument("--modes", type=int, default=3,
                        help="eigenfunctions to plot (default 3)")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object instead of the table")
    parser.add_argument("--plot", metavar="FILE.png",
                        help="write a figure of the first eigenfunctions along the shaft")


def analyse(rig, n_elements: int = 74, f_max_hz: float = 1500.0) -> dict:
    """Frequencies [Hz] of both models and the checks of the calibration."""
    from mrdrive_sim.core import calibrate, fem, hybrid

    model = hybrid.build(rig)
    wh = model.natural_frequencies(f_max_hz)[1:]
    wf = fem.natural_frequencies(rig, n_elements)[1:]
    n = min(len(wh), len(wf))
    fh = wh[:n] / (2 * math.pi)
    ff = wf[:n] / (2 * math.pi)
    rel = (ff - fh) / fh
    rings = sum(d.ring_inertia_kgm2 for d in rig.dampers)
    targets = {}
    for m, f in calibrate.PAPER_TARGETS_HZ.items():
        if m <= n:
            targets[f"f{m}_hz"] = {"target": f, "hybrid": float(fh[m - 1]),
                                   "relative_error": float(fh[m - 1] / f - 1.0)}
    ti = calibrate.PAPER_TOTAL_INERTIA_KGM2
    targets["total_inertia_kgm2"] = {
        "target": ti, "model": rig.total_inertia_kgm2,
        "relative_error": rig.total_inertia_kgm2 / ti - 1.0}
    return {
        "rig": rig.name, "layout": rig.layout, "source": rig.source,
        "total_inertia_kgm2": rig.total_inertia_kgm2,
        "ring_inertia_kgm2": rings,
        "ring_to_line_inertia": rings / rig.total_inertia_kgm2,
        "length_m": rig.length_m,
        "f_max_hz": f_max_hz, "fem_elements": n_elements,
        "hybrid_hz": fh.tolist(), "fem_hz": ff.tolist(),
        "relative_difference": rel.tolist(),
        "max_relative_difference_first6": float(np.max(np.abs(rel[:6]))) if n else None,
        "targets": targets,
    }


def plot(rig, path: str, n_modes: int = 3, n_elements: int = 74) -> None:
    """Fig. 3-like figure: Theta_m(x) of the first modes (hybrid lines, FEM
    markers) with the element layout and the named segments below."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from mrdrive_sim.core import fem, hybrid

    model = hybrid.build(rig)
    ms, wf, vf = fem.modes(rig, n_elements)
    x = np.linspace(0.0, rig.length_m, 1500)
    fig, axes = plt.subplots(n_modes + 1, 1, sharex=True, figsize=(9, 2.2 * n_modes + 2.4),
                             gridspec_kw={"height_ratios": [3] * n_modes + [2]})
    for k in range(1, n_modes + 1):
        ax = axes[k - 1]
        th = model.eigenfunction(k, x)
        f_h = model.omega(k) / (2 * math.pi)
        ax.plot(x, th, "k-", lw=1.6, label=f"hybrid  {f_h:.1f} Hz")
        v = vf[:, k]
        sign = np.sign(v @ model.eigenfunction(k, ms.x_m)) or 1.0
        ax.plot(ms.x_m, sign * v, "o", ms=3, mfc="none", color="tab:red",
                label=f"FEM({n_elements})  {wf[k] / (2 * math.pi):.1f} Hz")
        ax.axhline(0.0, color="0.6", lw=0.6)
        for seg in rig.segments:
            ax.axvline(seg.x_m, color="tab:blue", ls="--", lw=0.8)
        ax.set_ylabel(f"$\\Theta_{k}$ [-]")
        ax.set_ylim(-1.15, 1.15)
        ax.legend(loc="lower left", fontsize=8)
        ax.set_title(f"mode {k}: {f_h:.1f} Hz", fontsize=9, loc="right")
    ax = axes[-1]
    _draw_layout(ax, rig, Rectangle)
    ax.set_xlabel("x along the shaft [m]")
    fig.suptitle(f"Eigenfunctions of the drive system, rig '{rig.name}' "
                 f"(total inertia {rig.total_inertia_kgm2:.3f} kg m$^2$)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _draw_layout(ax, rig, Rectangle) -> None:
    """Element layout: shafts (height = diameter, shaded = J_I layer), disks,
    couplings, motor/tool segments, dampers and the named segments."""
    dmax = max((2 * e.outer_radius_m for e in rig.shafts()), default=0.05)
    for e in rig.elements:
        if e.kind == "shaft":
            h = 2 * e.outer_radius_m / dmax * 0.35
            fc = "0.55" if e.inertia_layer_m4 > 0 else "0.8"
            ax.add_patch(Rectangle((e.x_start_m, -h / 2), e.length_m, h, fc=fc,
                                   ec="k", lw=0.6))
        elif e.kind == "disk":
            h = 0.5 + 0.4 * min(1.0, e.inertia_kgm2 / 0.08)
            ax.add_patch(Rectangle((e.x_m - 0.006, -h / 2), 0.012, h, fc="k"))
        else:
            w = max(e.length_m, 0.01)
            ax.add_patch(Rectangle((e.x_start_m, -0.25), w, 0.5, fc="none",
                                   ec="tab:green", hatch="////", lw=0.8))
    labels = ((rig.motor_segment, "motor", "tab:orange"),
              (rig.tool_segment, "tool", "tab:purple"))
    for (a, b), name, col in labels:
        ax.plot([a, b], [-0.62, -0.62], color=col, lw=4, solid_capstyle="butt")
        ax.text(0.5 * (a + b), -0.8, name, ha="center", va="top", fontsize=8, color=col)
    for d in rig.dampers:
        ax.plot([d.x_m], [0.62], "v", color="tab:red", ms=7)
        ax.text(d.x_m, 0.72, d.name, ha="center", va="bottom", fontsize=7, color="tab:red")
    for seg in rig.segments:
        ax.axvline(seg.x_m, color="tab:blue", ls="--", lw=0.8)
        ax.text(seg.x_m, -1.0, seg.name, rotation=0, ha="center", va="bottom",
                fontsize=7, color="tab:blue")
    ax.set_ylim(-1.05, 1.05)
    ax.set_yticks([])
    ax.set_xlim(-0.02 * rig.length_m, 1.02 * rig.length_m)
    ax.set_ylabel("layout")


def run(args) -> int:
    from mrdrive_sim.core.rig import RigError, load_rig

    try:
        rig = load_rig(args.rig)
    except RigError as exc:
        print(f"mrdrive eigen: {exc}", file=sys.stderr)
        return 2
    try:
        res = analyse(rig, args.elements, args.f_max)
    except ValueError as exc:
        print(f"mrdrive eigen: {exc}", file=sys.stderr)
        return 2
    if args.plot:
        plot(rig, args.plot, args.modes, args.elements)
        print(f"mrdrive eigen: wrote {args.plot}", file=sys.stderr)
        res["plot"] = args.plot
    if args.json:
        emit_json(res)
        return 0
    rows = [(m + 1, fh, ff, 100.0 * r) for m, (fh, ff, r) in
            enumerate(zip(res["hybrid_hz"], res["fem_hz"], res["relative_difference"]))]
    print_table(["mode", "hybrid [Hz]", f"FEM({args.elements}) [Hz]", "FEM-hybrid [%]"],
                rows, title=f"natural frequencies of rig '{rig.name}' ({rig.layout}) "
                f"up to {args.f_max:g} Hz")
    print(f"total inertia of the line: {rig.total_inertia_kgm2:.4f} kg m^2 "
          f"(+ rings {res['ring_inertia_kgm2']:.4f} kg m^2, "
          f"{100 * res['ring_to_line_inertia']:.1f} %)")
    for key, t in res["targets"].items():
        val = t.get("hybrid", t.get("model"))
        print(f"  {key}: {val:.4g} (paper {t['target']:g}, "
              f"{100 * t['relative_error']:+.3f} %)")
    return 0
