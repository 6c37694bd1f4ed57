"""`mrdrive frf`: FRF_e(f, k) and FRF_r(f, k) of the damped line (Figs. 7, 8)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from mrdrive_cli.control_plots import out_dir, pyplot, save
from mrdrive_cli.output import emit_json, print_table

HELP = ("frequency response functions FRF_e/FRF_r of the damped drive line "
        "for several damping coefficients k, eq. 10 optimum (Figs. 7, 8)")


def add_arguments(p) -> None:
    p.add_argument("--rig", default="nominal", help="bundled rig name or YAML path")
    p.add_argument("--model", choices=("modal", "fem"), default="modal",
                   help="line used for the FRFs (default modal)")
    p.add_argument("--k", type=float, nargs="*", default=None,
                   help="k values [N m s/rad] applied to both dampers "
                        "(default: 0, k_min, 0.1, 0.3, 1, k_max, 1e6)")
    p.add_argument("--fmax", type=float, default=300.0, help="plot/peak band [Hz]")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--plot", metavar="DIR",
                   help="write frf_<rig>_e/r.png (curves) and frf_<rig>_e/r_map.png")


def _peaks(f, g):
    i = np.flatnonzero((g[1:-1] > g[:-2]) & (g[1:-1] > g[2:])) + 1
    i = i[np.argsort(g[i])[::-1][:3]]
    return sorted((float(f[j]), float(g[j])) for j in i)


def run(args) -> int:
    from mrdrive_sim.core.plant import build_line
    from mrdrive_sim.core.rig import load_rig
    from mrdrive_controller.core import closed_loop, frf

    rig = load_rig(args.rig)
    line = build_line(rig, model=args.model)
    print(f"frf: {rig.name}, {args.model} line n={line.n}", file=sys.stderr)
    setup = closed_loop.control_setup(rig, line=line)
    m = setup.model
    kmin, kmax = float(setup.k_min.min()), float(setup.k_max.max())
    ks = args.k if args.k else [0.0, kmin, 0.1, 0.3, 1.0, kmax, 1e6]
    band = m.freq_hz <= args.fmax
    f = m.freq_hz[band]
    curves = {}
    for k in ks:
        kv = np.full(m.n_dampers, k)
        curves[f"{k:g}"] = {s: frf.frf(m, kv, s)[band] for s in ("e", "r")}
    k0 = setup.passive.k
    curves["k0 " + ", ".join(f"{x:.3g}" for x in k0)] = {
        s: frf.frf(m, k0, s)[band] for s in ("e", "r")}
    rows, out = [], {"rig": rig.name, "model": args.model,
                     "measure": "RMS over the named segments of the elastic "
                                "torque amplitude per unit harmonic torque [-]",
                     "segments": list(m.segment_names),
                     "k_passive": k0.tolist(), "peak_frf_r_at_k_passive": setup.passive.peak,
                     "curves": {}}
    for name, c in curves.items():
        pe, pr = _peaks(f, c["e"]), _peaks(f, c["r"])
        rows.append([name, float(c["e"].max()), " ".join(f"{a:.1f}" for a, _ in pe),
                     float(c["r"].max()), " ".join(f"{a:.1f}" for a, _ in pr)])
        out["curves"][name] = {"max_frf_e": float(c["e"].max()), "peaks_e": pe,
                               "max_frf_r": float(c["r"].max()), "peaks_r": pr}
    if args.plot:
        d = out_dir(args.plot)
        plt = pyplot()
        for s, title, fig_no in (("e", "excited by the electric motor", 7),
                                 ("r", "excited by the power receiver", 8)):
            fig, ax = plt.subplots(figsize=(8, 4.5))
            for name, c in curves.items():
                ax.semilogy(f, c[s], label=f"k = {name} N m s/rad",
                            lw=2.0 if name.startswith("k0") else 1.0)
            ax.set_xlabel("frequency f [Hz]")
            ax.set_ylabel(f"FRF_{s}(f, k) [N m / N m]")
            ax.set_title(f"Fig. {fig_no}-like: FRF of the damped drive line "
                         f"{title} ({rig.name})")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
            save(fig, d / f"frf_{rig.name}_{s}.png")
            # the (f, k) surface as a map, k1 = k2 = k over the device range
            kk = np.geomspace(max(kmin, 1e-3 * kmax), kmax, 60)
            z = frf.frf(m, np.repeat(kk[:, None], m.n_dampers, axis=1), s)[:, band]
            fig, ax = plt.subplots(figsize=(8, 4.5))
            pc = ax.pcolormesh(f, kk, np.log10(z), shading="nearest", cmap="viridis")
            ax.set_yscale("log")
            ax.set_xlabel("frequency f [Hz]")
            ax.set_ylabel("k1 = k2 = k [N m s/rad]")
            ax.axhline(float(np.exp(np.mean(np.log(k0)))), color="w", ls="--", lw=1,
                       label="eq. 10 optimum (geometric mean of k0)")
            ax.legend(fontsize=7, loc="upper left")
            fig.colorbar(pc, ax=ax, label=f"log10 FRF_{s} [-]")
            ax.set_title(f"Fig. {fig_no}-like map: FRF_{s}(f, k), {rig.name}")
            save(fig, d / f"frf_{rig.name}_{s}_map.png")
    if args.json:
        emit_json(out)
    else:
        print_table(["k [N m s/rad]", "max FRF_e", "peaks_e [Hz]", "max FRF_r",
                     "peaks_r [Hz]"], rows,
                    title=f"FRFs of {rig.name} (RMS over {', '.join(m.segment_names)}); "
                          f"eq. 10 optimum k0 = {k0.round(4).tolist()}")
    return 0
