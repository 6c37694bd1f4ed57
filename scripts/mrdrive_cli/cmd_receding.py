"""`mrdrive receding`: the receding-horizon (model-predictive) semi-active law,
on the true state (oracle) and on causal estimates, per horizon; its jobs
`robustness`: the robustness cases of the causal law; `measured`: mode
receding, from what a rig measures, per robustness case (issue 22, item 7)."""
from __future__ import annotations

import sys

from mrdrive_cli import checks, jobs
from mrdrive_cli.output import emit_json, print_table

HELP = ("the receding-horizon law (docs/control.md section 9.8): every actuator lag "
        "the next H intervals of k optimised on the plant's model and adjoint, the "
        "first applied; from the true state (oracle) or a causal estimate (kalman, "
        "model); dynamic RMS %, dynamic peaks, wall time per decision")


def add_arguments(p) -> None:
    _law_options(p)
    p.add_argument("--tuning", action="store_true",
                   help="on the tuning runs (other tool-step phases) instead")
    jobs.add_jobs(p, {"robustness": (
        "the robustness cases of `mrdrive robustness` for the causal law (--source "
        "kalman|model, the first --horizon)", _robustness_args, _robustness_job),
        "measured": (
        "mode receding as the controller node runs it (the load phase measured from "
        "the tool's index) per robustness case: index +-10 deg or none, 2048-line "
        "encoders, the delay not told / told / told -50 % / +50 %, the model's "
        "stiffness and damping, the Bingham actuator (docs/control.md section 9.8); "
        "dynamic RMS % of off against passive and the no-fault case",
        _measured_args, _measured_job)})


def _law_options(p, job: bool = False) -> None:
    """The options of the law and its runs (the subcommand's and its job's)."""
    jobs.rig_option(p, job)
    p.add_argument("--horizon", type=checks.integer_list(1, 1000),
                   default=jobs.default((10, 20, 40), job),
                   help="horizons H [intervals of one lag], comma-separated (10,20,40)")
    p.add_argument("--source", default=jobs.default("oracle,kalman,model", job),
                   help="state sources, comma-separated: oracle (the true state), kalman "
                        "(the feedback law's modal observer + motor model), model (the "
                        "plant's model propagated, Kalman-corrected)")
    p.add_argument("--max-iter", type=checks.integer(1, 1000), default=jobs.default(5, job),
                   help="L-BFGS-B iterations per decision (5)")
    jobs.json_option(p, job)


def _robustness_args(p) -> None:
    _law_options(p, job=True)
    p.add_argument("--known-delay", action="store_true",
                   help="the law is told each case's extra delay and plans after the "
                        "commands in flight")


def _rig_and_sources(args, receding):
    """The rig (with dampers) and the state sources of ``args``; UsageError
    for an unknown source."""
    rig = checks.load_rig(args.rig)
    checks.need_dampers(rig, "receding")
    sources = tuple(s.strip() for s in args.source.split(",") if s.strip())
    bad = [s for s in sources if s not in receding.SOURCES]
    if bad:
        raise checks.UsageError(f"--source: unknown source(s) {bad}; of {receding.SOURCES}")
    return rig, sources


def _robustness_job(args) -> int:
    from mrdrive_core.optimal import receding

    rig, sources = _rig_and_sources(args, receding)
    return _robustness(rig, args, sources[0], receding)


def run(args) -> int:
    from mrdrive_core.experiments import receding_study
    from mrdrive_core.optimal import receding

    rig, sources = _rig_and_sources(args, receding)
    out = receding_study.study(rig, args.horizon, sources, args.max_iter, args.tuning,
                               log=lambda m: print(f"receding: {m}", file=sys.stderr))
    if args.json:
        emit_json(out)
        return 0
    rows = [[r["run"], r["source"], r["horizon"], r["dynamic_percent_of_off"],
             " / ".join(f"{v:.2f}" for v in r["peaks"].values()), r["decision_ms"],
             r["wall_s"]] for r in out["runs"]]
    print_table(["run", "state", "H", "dynamic RMS % of off", "dyn. peaks / Mn",
                 "ms per decision", "run wall s"], rows,
                title=f"{rig.name}: receding-horizon law, {args.max_iter} L-BFGS-B "
                      "iterations per decision (window 0-1 s)")
    return 0


def _robustness(rig, args, source, receding) -> int:
    if source == "oracle":
        raise checks.UsageError("needs a causal --source (kalman or model)")
    s = receding.RecedingSettings(horizon=args.horizon[0], max_iter=args.max_iter,
                                  past_s=receding.DEFAULT_SETTINGS.past_s)
    from mrdrive_core.experiments import receding_study

    out = receding_study.robustness(rig, source, s, known_delay=args.known_delay)
    if args.json:
        emit_json(out)
        return 0
    rows = [[c["name"], "yes" if c["stable"] else "NO", c["dynamic_percent_of_off"],
             c["peak_ratio_to_passive"], "yes" if c["not_worse_than_passive"] else "NO"]
            for c in out["cases"]]
    print_table(["case", "stable", "dynamic RMS % of off", "max peak / passive",
                 "RMS <= passive"], rows,
                title=f"{rig.name}: receding law ({source}, H={s.horizon}"
                      f"{', delay known' if args.known_delay else ''}) robustness; "
                      f"passive {out['passive']['dynamic_percent_of_off']:.2f} %")
    return 0


def _measured_args(p) -> None:
    jobs.rig_option(p, job=True)
    p.add_argument("--case", action="append", metavar="NAME",
                   help="a case (repeatable; default: all), of "
                        "experiments.receding_study.MEASURED_CASES")
    p.add_argument("--law-params", metavar="JSON", default="",
                   help="mode receding's parameters for every case, e.g. "
                        "'{\"horizon\": 40, \"max_iter\": 5}' (each case adds its own)")
    p.add_argument("--load-phase", type=checks.number(), default=0.0, metavar="RAD",
                   help="the tool's load-step phase [rad] (default 0, the paper's run)")
    p.add_argument("--duration", type=checks.number(0.0, 10.0, lo_open=True), default=1.0,
                   metavar="S", help="run length [s] (default 1, the measure's window)")
    p.add_argument("--workers", type=checks.integer(1, 256), default=2,
                   help="worker processes of the cases, 1 to 256 (default 2)")
    jobs.scheduler_option(p, job=True, what="the cases")
    jobs.json_option(p, job=True)


def _measured_job(args) -> int:
    from mrdrive_core.control.plugin import parse_law_params
    from mrdrive_core.experiments import receding_study as rs

    rig = checks.load_rig(args.rig)
    checks.need_dampers(rig, "receding measured")
    cases = tuple(args.case or rs.MEASURED_CASES)
    bad = [c for c in cases if c not in rs.MEASURED_CASES]
    if bad:
        raise checks.UsageError(f"--case: unknown case {bad[0]!r}; of "
                                f"{'; '.join(rs.MEASURED_CASES)}")
    try:
        params = parse_law_params(args.law_params)
    except ValueError as exc:
        raise checks.UsageError(f"--law-params: {exc}") from None
    print(f"receding measured: {rig.name}: {len(cases)} case(s) of {args.duration:g} s, "
          f"load phase {args.load_phase:g} rad ...", file=sys.stderr)
    out = rs.measured_cases(rig, cases, args.load_phase, params, args.duration,
                            log=lambda m: print(f"receding measured: {m}", file=sys.stderr),
                            workers=args.workers, scheduler=getattr(args, "scheduler", None))
    ref = next((r["dynamic_percent_of_off"] for r in out["runs"] if r["case"] == "measured"),
               None)
    for r in out["runs"]:
        r["minus_no_fault"] = (None if ref is None
                               else r["dynamic_percent_of_off"] - ref)
    if getattr(args, "json", False):
        emit_json(out)
        return 0

    def fmt(v, f="{:.3g}"):
        return "-" if v is None else f.format(v)

    rows = []
    for r in out["runs"]:
        f = r["facts"]
        rows.append([r["case"], r["kind"], "yes" if r["stable"] else "NO",
                     r["dynamic_percent_of_off"], fmt(r["minus_no_fault"], "{:+.2f}"),
                     r["passive_percent_of_off"],
                     " / ".join(f"{v:.2f}" for v in r["peaks"].values()),
                     f"{1e3 * f['plant_delay_s']:g} / {1e3 * f['law_delay_s']:g}",
                     f"{f['model_stiffness']:.3g} / {f['model_damping']:.3g}",
                     fmt(r["measured_phase_rad"], "{:.4f}"), fmt(r["index_t_s"], "{:.3f}"),
                     fmt(r["decision_ms"], "{:.1f}"), r["cpu_s"]])
    print_table(["case", "kind", "stable", "dynamic RMS % of off", "vs measured",
                 "passive %", "dyn. peaks / Mn", "delay ms plant / law",
                 "model K / C x", "phase read rad", "index at s", "ms per decision",
                 "run CPU s"], rows,
                title=f"{rig.name}: mode receding per robustness case, load phase "
                      f"{args.load_phase:g} rad, law_params {out['law_params']} "
                      f"(window 0-{args.duration:g} s)")
    return 0
