"""`mrdrive identify`: the rig's unknown parameters from the paper's data.

Each unknown with its bound and where the bound comes from, the paper datum
it is fitted to, the identified value and the residual; uncontrolled runs
only (``mrdrive_core.experiments.identification.unknowns``).  ``--write`` puts the
identified values into the rig file (the bundled ``nominal.yaml`` of the
source tree, which ``reverse.yaml`` extends).
"""
from __future__ import annotations

import sys
from pathlib import Path

from mrdrive_cli import checks
from mrdrive_cli.output import emit_json, print_table

HELP = ("identify the rig's unknowns (f2, line damping, ring inertia) from the "
        "paper's data with uncontrolled runs; --write puts them into the rig file")

ROOT = Path(__file__).resolve().parents[2]
RIG_DIR = ROOT / "src" / "mrdrive_core" / "mrdrive_core" / "rigs"


def add_arguments(p) -> None:
    p.add_argument("--rig", default="nominal",
                   help="the rig whose line is refitted (default nominal; bundled name or "
                        "YAML path)")
    p.add_argument("--workers", type=checks.integer(1, 256), default=2,
                   help="worker processes of the f2 scan, 1 to 256 (default 2)")
    p.add_argument("--write", action="store_true",
                   help="write the identified values into the rig file (bundled rigs: "
                        "src/mrdrive_core/mrdrive_core/rigs/<rig>.yaml)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--plot", metavar="DIR", help="write the f2 scan figure identify_f2.png")


def _rig_file(name: str) -> Path:
    p = Path(name)
    if p.suffix in (".yaml", ".yml") and p.is_file():
        return p
    return RIG_DIR / f"{name}.yaml"


def run(args) -> int:
    from mrdrive_core.experiments import figures
    from mrdrive_core.experiments.identification import unknowns as idf

    rig = checks.load_rig(args.rig)
    missing = [e for e in ("shaft_between_dampers", "overload_coupling", "coupling_1",
                           "coupling_2", "inertial_disk_1", "inertial_disk_2")
               if e not in {el.name for el in rig.elements}]
    if missing:
        raise checks.UsageError(f"--rig {args.rig}: the identification refits the bundled "
                                f"line's elements; rig {rig.name} has no {missing}")
    checks.need_dampers(rig, "identify (the ring inertia)")
    if args.plot:
        checks.writable_dir(args.plot, "--plot")
    if args.write:
        checks.writable_file(_rig_file(args.rig), "--write")
    print(f"identify: {rig.name}: scanning f2 with uncontrolled start-ups "
          f"({args.workers} workers) ...", file=sys.stderr)
    out = idf.identify(rig, workers=args.workers)
    rows = out["unknowns"]
    in_file = idf.rig_values(rig, out["values"])
    differs = {p: (in_file[p], v) for p, v in out["values"].items()
               if abs(in_file[p] - v) > 1e-6 * max(abs(v), 1e-300)}
    written = None
    if args.write:
        path = _rig_file(args.rig)
        written = idf.write_rig_values(path, out["values"])
        print(f"identify: wrote {len(written)} values into {path}", file=sys.stderr)
    if args.plot:
        figures.identification_f2(out["f2"], idf.PEAK_SEGMENTS, idf.PEAK_RANGE_MN,
                                  idf.MODE2_SHARE_MIN,
                                  Path(args.plot) / "identify_f2.png")
    if not out["all_inside_bounds"]:
        bad = [u.name for u in rows if not u.inside_bound]
        print(f"identify: OUTSIDE THE BOUND: {bad}", file=sys.stderr)
    if args.json:
        f2 = out["f2"]
        emit_json({"rig": rig.name, "unknowns": [u.as_dict() for u in rows],
                   "values": out["values"], "all_inside_bounds": out["all_inside_bounds"],
                   "rig_file_holds_identified_values": not differs,
                   "rig_file_differs": {p: {"file": a, "identified": b}
                                        for p, (a, b) in differs.items()},
                   "written": written, "zeta": out["zeta"],
                   "damping_peak_sensitivity": out["damping_peaks"], "drum": out["drum"],
                   "f2": {"identified_hz": f2["f2_hz"], "best": f2["best"],
                          "peaks_only": f2["peaks_only"],
                          "scan": f2["scan"], "fine": f2["fine"]}})
        return 0 if out["all_inside_bounds"] else 1
    print_table(["unknown", "value", "unit", "bound", "kind", "in bound"],
                [[u.name, u.value, u.unit, f"{u.bound[0]:.4g} .. {u.bound[1]:.4g}", u.kind,
                  "yes" if u.inside_bound else "NO"] for u in rows],
                title=f"identify {rig.name}: every unknown, its bound and value "
                      "(uncontrolled runs only)")
    print()
    for u in rows:
        print(f"{u.name}:\n  bound: {u.bound_source}\n  datum: {u.datum}\n"
              f"  residual: {u.residual}")
    print()
    print("rig file holds the identified values: "
          + ("yes" if not differs else f"no ({len(differs)} differ; --write)"))
    return 0 if out["all_inside_bounds"] else 1
