"""`mrdrive frf`: FRF_e(f, k) and FRF_r(f, k) of the damped line (Figs. 7, 8)."""
from __future__ import annotations

import sys

import numpy as np

from mrdrive_cli import checks
from mrdrive_cli.output import emit_json, print_table

HELP = ("frequency response functions FRF_e/FRF_r of the damped drive line "
        "for several damping coefficients k, eq. 10 optimum (Figs. 7, 8)")


def add_arguments(p) -> None:
    p.add_argument("--rig", default="nominal", help="bundled rig name or YAML path")
    p.add_argument("--model", choices=("hybrid", "fem"), default="hybrid",
                   help="line used for the FRFs (default hybrid)")
    p.add_argument("--k", type=checks.K_VALUE, nargs="*", default=None,
                   help=f"k values [N m s/rad], each {checks.K_VALUE.text}, applied to "
                        "every damper (default: 0, k_min, 0.1, 0.3, 1, k_max, 1e6)")
    p.add_argument("--fmax", type=checks.number(0.0, lo_open=True, unit="Hz"), default=300.0,
                   help="plot/peak band [Hz], from 4 grid spacings (control.df_hz) up to "
                        "the rig's FRF band control.f_max_hz (default 300)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--plot", metavar="DIR",
                   help="write frf_<rig>_e/r.png (curves) and frf_<rig>_e/r_map.png")


def run(args) -> int:
    from mrdrive_core.experiments import figures, frfs
    from mrdrive_core.model.sections import CONTROL

    rig = checks.load_rig(args.rig)
    checks.need_dampers(rig, "frf (FRFs over the damper coefficients)")
    f_max, df = CONTROL.get(rig.control, "f_max_hz"), CONTROL.get(rig.control, "df_hz")
    if not 4 * df <= args.fmax <= f_max:
        raise checks.UsageError(f"--fmax {args.fmax:g} Hz must be in [{4 * df:g}, {f_max:g}] "
                                f"Hz, the FRF band of rig {rig.name} (control.df_hz, "
                                "control.f_max_hz)")
    if args.plot:
        checks.writable_dir(args.plot, "--plot")
    print(f"frf: {rig.name}, {args.model} line", file=sys.stderr)
    out, curves, f, setup = frfs.frf_curves(rig, args.model, args.k, args.fmax)
    if args.plot:
        figures.frf_figures(args.plot, rig, curves, f, setup)
    if args.json:
        emit_json(out)
        return 0
    rows = [[name, c["max_frf_e"], " ".join(f"{a:.1f}" for a, _ in c["peaks_e"]),
             c["max_frf_r"], " ".join(f"{a:.1f}" for a, _ in c["peaks_r"])]
            for name, c in out["curves"].items()]
    print_table(["k [N m s/rad]", "max FRF_e", "peaks_e [Hz]", "max FRF_r",
                 "peaks_r [Hz]"], rows,
                title=f"FRFs of {rig.name} (RMS over {', '.join(out['segments'])}); "
                      f"eq. 10 optimum k0 = {np.round(setup.passive.k, 4).tolist()}")
    return 0
