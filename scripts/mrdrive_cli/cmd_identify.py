"""`mrdrive identify`: the rig's unknown parameters from the paper's data.

Each unknown with its bound and where the bound comes from, the paper datum
it is fitted to, the identified value and the residual; uncontrolled runs
only (``mrdrive_core.experiments.identification.unknowns``).  ``--write`` puts the
identified values into the rig file (the bundled ``nominal.yaml`` of the
source tree, which ``reverse.yaml`` extends).

``--from FILE.mcap``: model updating from a rig's own recording of an
uncontrolled (off) or passive start-up instead (issue 21): the stiffnesses,
f1-f3, the modal damping, the ring inertia and the motor's circuit scales
fitted to the encoder speeds and torque meters of the log, each with its
bound and the residual (``identification.from_log``); ``--write NEW.yaml``
writes the updated rig file (validated by the loader).
"""
from __future__ import annotations

import sys
from pathlib import Path

from mrdrive_cli import checks, jobs
from mrdrive_cli.output import emit_json, print_table

HELP = ("identify the rig's unknowns (f2, line damping, ring inertia) from the "
        "paper's data with uncontrolled runs; --write puts them into the rig file; "
        "--from FILE.mcap updates the model from a rig's recorded start-up")

ROOT = Path(__file__).resolve().parents[2]
RIG_DIR = ROOT / "src" / "mrdrive_core" / "mrdrive_core" / "rigs"


def add_arguments(p) -> None:
    p.add_argument("--rig", default=None,
                   help="the rig whose line is refitted (default nominal; with --from the "
                        "recording's rig; bundled name or YAML path)")
    p.add_argument("--from", dest="from_log", metavar="FILE.mcap", action="append",
                   help="fit a recorded uncontrolled (off) or passive start-up of the rig: "
                        "encoder speeds and torque meters only; give it twice (an off and a "
                        "passive start-up) to fit them together (docs/identification.md §9)")
    p.add_argument("--meters", metavar="NAME[,NAME]",
                   help="with --from: the torque meters, named segments or couplings with "
                        "a built-in meter (default: the rig's sensing torque meters, else "
                        "every segment the log carries)")
    p.add_argument("--workers", type=checks.integer(1, 256), default=2,
                   help="worker processes of the f2 scan, 1 to 256 (default 2)")
    jobs.scheduler_option(p, what="the f2 scan's runs (not the --from fit)")
    p.add_argument("--write", nargs="?", const=True, default=None, metavar="NEW.yaml",
                   help="write the identified values into the rig file (bundled rigs: "
                        "src/mrdrive_core/mrdrive_core/rigs/<rig>.yaml); with --from: "
                        "write the updated rig to NEW.yaml")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--plot", metavar="DIR", help="write the f2 scan figure identify_f2.png")


def _rig_file(name: str) -> Path:
    p = Path(name)
    if p.suffix in (".yaml", ".yml") and p.is_file():
        return p
    return RIG_DIR / f"{name}.yaml"


def run(args) -> int:
    if args.from_log is not None:
        return run_from_log(args)
    if args.meters:
        raise checks.UsageError("--meters: only with --from")
    if isinstance(args.write, str):
        raise checks.UsageError(f"--write {args.write}: a file name only with --from "
                                "(without it --write rewrites the rig file itself)")
    args.rig = args.rig or "nominal"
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
    out = idf.identify(rig, workers=args.workers, scheduler=args.scheduler)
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


def run_from_log(args) -> int:
    """``identify --from FILE.mcap``: the model updated from a recording."""
    from mrdrive_core.experiments.identification import from_log as fl
    from mrdrive_core.io import runlog
    from mrdrive_core.model.rig import NoRig, load_rig

    if args.plot:
        raise checks.UsageError("--plot: not with --from (the f2 scan is the paper-data "
                                "identification)")
    if args.write is True:
        raise checks.UsageError("--write: with --from give the new file, --write NEW.yaml")
    paths = [checks.recording(p, "--from") for p in args.from_log]
    out = None
    if args.write:
        out = Path(args.write)
        if out.suffix not in (".yaml", ".yml"):
            raise checks.UsageError(f"--write {out}: a rig file must end in .yaml")
        checks.writable_file(out, "--write")
    logs = []
    for path in paths:
        try:
            logs.append(runlog.read_run(path))
        except Exception as exc:  # a damaged or foreign file: one line, exit 2
            first = str(exc).splitlines()[0] if str(exc) else ""
            raise checks.UsageError(f"--from {path}: cannot read the recording "
                                    f"({type(exc).__name__}: {first})") from None
    if args.rig:
        rig = checks.load_rig(args.rig)
    else:
        try:
            rig = runlog.rig_of(logs[0])
        except NoRig as exc:
            raise checks.UsageError(f"--from {paths[0]}: {exc}; give the model with --rig"
                                    ) from None
    meters = [m.strip() for m in args.meters.split(",") if m.strip()] if args.meters else None
    recs = []
    for log in logs:
        try:
            recs.append(fl.record_from_log(log, rig, meters=meters))
        except fl.RecordError as exc:
            raise checks.UsageError(f"--from {exc}") from None
    for path, rec in zip(paths, recs):
        checks.say("mrdrive identify", f"{rig.name}: the {rec.mode} start-up of {path.name} "
                   f"({len(rec.t)} states, meters {', '.join(rec.meter_names)}, "
                   f"encoders {', '.join(rec.sensor_names)})")
    fit = fl.fit_record(rig, recs, progress=lambda m: checks.say("mrdrive identify", m))
    path = paths[0]
    written = None
    if out is not None:
        out.write_text(fl.rig_file_text(fit, ", ".join(str(p) for p in paths), rig.name))
        load_rig(out)        # the loader validates it
        written = str(out)
        checks.say("mrdrive identify", f"wrote the updated rig to {out}")
    if args.json:
        emit_json({"from": [str(p) for p in paths], "rig": rig.name, **fit.as_dict(),
                   "records": [{"file": str(p), "mode": r.mode, "meters": list(r.meter_names),
                                "encoders": list(r.sensor_names), "k_held": r.k_held.tolist(),
                                "period_s": r.period_s,
                                "coil_currents_in_log": r.coil_currents is not None}
                               for p, r in zip(paths, recs)],
                   "written": written})
        return 0
    print_table(["quantity", "value", "unit", "2-sigma bound", "search box", "model"],
                [[f.name, f"{f.value:.6g}", f.unit, f"{f.bound[0]:.5g} .. {f.bound[1]:.5g}",
                  f"{f.search[0]:.4g} .. {f.search[1]:.4g}" if f.search else "",
                  f"{f.prior:.6g}"] for f in fit.fitted],
                title=f"identify --from {', '.join(p.name for p in paths)}: {rig.name} "
                      f"updated from its {fit.mode} start-up (encoders and torque meters only)")
    r, r0 = fit.residual, fit.initial_residual
    print()
    print(f"residual (RMS, scaled): {r['rms_relative']:.4g} (model rig: "
          f"{r0['rms_relative']:.4g})")
    for q in r["records"]:
        print(f"  {Path(q['source']).name} ({q['mode']}):")
        for m, v in q["meters_rms_nm"].items():
            print(f"    meter {m}: {v:.4g} N m RMS "
                  f"({q['meters_rms_percent_of_signal'][m]:.3g} % of the signal)")
        for s_, v in q["encoders_rms_rad_s"].items():
            print(f"    encoder {s_}: {v:.4g} rad/s RMS")
    print("not identified from the log:")
    for k, why in fit.not_identified.items():
        print(f"  {k}: {why}")
    if written:
        print(f"wrote {written}")
    return 0
