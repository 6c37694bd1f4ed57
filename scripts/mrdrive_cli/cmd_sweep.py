"""`mrdrive sweep`: RMS response of each segment over a (k1, k2) grid."""
from __future__ import annotations

import sys

import numpy as np

from mrdrive_cli import checks, jobs
from mrdrive_cli.output import emit_json, print_table

HELP = ("sensitivity of the start-up response to the damper coefficients: "
        "RMS torque of each segment over a (k1, k2) grid (local cores or Dask)")


#: grid points per axis: the grid is n x n start-ups (20: 400 runs)
GRID_N = checks.integer(2, 20)
#: explicit k values per axis, at most (50 x 50 = 2500 runs)
MAX_AXIS = 50


def add_arguments(p) -> None:
    p.add_argument("--rig", default="nominal", help="nominal | reverse | YAML path")
    p.add_argument("--n", type=GRID_N, default=5,
                   help=f"grid points per damper axis, {GRID_N.text} (default 5)")
    p.add_argument("--k1", type=checks.K_VALUE, nargs="*", default=None,
                   help=f"explicit k1 values [N m s/rad], each {checks.K_VALUE.text}, at most "
                        f"{MAX_AXIS} (default: log grid over the range)")
    p.add_argument("--k2", type=checks.K_VALUE, nargs="*", default=None,
                   help="explicit k2 values [N m s/rad], as --k1")
    p.add_argument("--duration", type=checks.DURATION, default=1.0,
                   help=checks.duration_help("1"))
    p.add_argument("--model", choices=("hybrid", "fem"), default="hybrid",
                   help="plant model (default hybrid)")
    p.add_argument("--workers", type=checks.integer(1, 256), default=None,
                   help="local worker processes, 1 to 256 (default: all cores)")
    jobs.scheduler_option(p, what="the grid's runs")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--plot", metavar="DIR", help="write the RMS map figure")


def run(args) -> int:
    from mrdrive_core.experiments import figures, sweep

    rig = checks.load_rig(args.rig)
    if len(rig.dampers) != 2:
        raise checks.UsageError(f"--rig {args.rig}: the sweep is a (k1, k2) grid over two "
                                f"dampers; rig {rig.name} has {len(rig.dampers)}")
    for opt, ks in (("--k1", args.k1), ("--k2", args.k2)):
        if ks is not None and len(ks) > MAX_AXIS:
            raise checks.UsageError(f"{opt}: {len(ks)} values, at most {MAX_AXIS}")
    checks.check_history(rig, args.duration, checks.SIMULATION_RATE_HZ)
    if args.plot:
        checks.writable_dir(args.plot, "--plot")
    g1, g2 = sweep.default_grid(rig, args.n)
    k1 = np.array(args.k1) if args.k1 else g1
    k2 = np.array(args.k2) if args.k2 else g2
    where = f"Dask at {args.scheduler}" if args.scheduler else \
        f"{args.workers or 'all'} local processes"
    print(f"sweep: {rig.name}, {k1.size}x{k2.size} grid + off, {where}", file=sys.stderr)
    try:
        res = sweep.sweep(rig, k1, k2, duration_s=args.duration, model=args.model,
                          workers=args.workers, scheduler=args.scheduler)
    except RuntimeError as exc:
        print(f"sweep: {exc}", file=sys.stderr)
        return 2
    if args.plot:
        figures.sweep_map(args.plot, rig, res)
    out = res.as_dict()
    out["rig"] = rig.name
    if args.json:
        emit_json(out)
        return 0
    rows = []
    for i, a in enumerate(res.k1):
        for j, b in enumerate(res.k2):
            rows.append([float(a), float(b)] + res.rms_over_mn[i, j].tolist()
                        + [float(res.rms_all_over_mn[i, j])])
    rows.append(["off", "off"] + res.off_rms_over_mn.tolist()
                + [float(np.sqrt(np.mean(res.off_rms_over_mn ** 2)))])
    print_table(["k1", "k2"] + [f"RMS/Mn {n}" for n in res.segment_names] + ["RMS/Mn all"],
                rows, title=f"{rig.name}: RMS elastic torque / Mn, {res.duration_s:g} s "
                            f"start-up; best k = {out['best']['k']}")
    return 0
