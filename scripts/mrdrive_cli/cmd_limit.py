"""`mrdrive limit`: the offline limit of semi-active control (the best
open-loop k(t) with full plant knowledge), next to off / eq. 10 / eq. 9;
its jobs: the design chart over actuator lag x ring inertia (`chart`), the
feedback law over that grid (`feedback-grid`), eq. 10 examined (`eq10`),
the limit's figures (`figures`)."""
from __future__ import annotations

import sys

from mrdrive_cli import checks, jobs
from mrdrive_cli.output import emit_json, print_table

HELP = ("the limit of semi-active control: the best open-loop k(t) (intervals "
        "of the actuator lag, adjoint gradient, L-BFGS-B) on the paper's measure, "
        "with off / passive / semi-active alongside; jobs: chart (the design chart), "
        "feedback-grid, eq10 (eq. 10 examined), figures")

LAG_MS = checks.number(0.1, 100.0, unit="ms")


def add_arguments(p) -> None:
    jobs.rig_option(p)
    p.add_argument("--lag-ms", type=LAG_MS, default=None,
                   help=f"actuator lag of every damper, {LAG_MS.text} (default: the rig's); "
                        "the schedule's intervals are as long as the lag")
    p.add_argument("--peak-weight", type=checks.number(0.0, 10.0), default=0.0,
                   help="weight of the smooth-peak objective next to the dynamic RMS "
                        "(default 0: the dynamic RMS alone)")
    p.add_argument("--max-iter", type=checks.integer(1, 5000), default=300,
                   help="L-BFGS-B iterations per start (default 300)")
    _workers(p)
    jobs.scheduler_option(p, what="the optimiser's starts")
    _refresh(p)
    jobs.json_option(p)
    jobs.add_jobs(p, {
        "chart": ("the design chart: the limit over actuator lag 0.5-10 ms x ring inertia, "
                  "both rigs (table + PNG; half an hour the first time)", _chart_args, _chart),
        "feedback-grid": ("the feedback law (mode feedback) over the design chart's grid "
                          "(lag x ring inertia, both rigs) without the limits: minutes",
                          _feedback_grid_args, _feedback_grid),
        "eq10": ("eq. 10 examined: its k vs the time-domain best constant and other "
                 "passive criteria", _eq10_args, _eq10_job),
        "figures": ("the gradient check, the convergence and the schedule figures of both "
                    "rigs' limits (computed or cached)", _figures_args, _figures),
    })


def _workers(p, job: bool = False) -> None:
    p.add_argument("--workers", type=checks.integer(1, 2), default=jobs.default(2, job),
                   help="worker processes, 1 or 2 (default 2)")


def _refresh(p, job: bool = False) -> None:
    p.add_argument("--refresh", action="store_true", default=jobs.default(False, job),
                   help="recompute even if the result is in the cache")


def _chart_args(p) -> None:
    p.add_argument("chart", metavar="PNG", help="the chart's PNG file")
    _workers(p, job=True)
    jobs.scheduler_option(p, job=True, what="the limits' starts")
    _refresh(p, job=True)
    jobs.json_option(p, job=True)


def _feedback_grid_args(p) -> None:
    _workers(p, job=True)
    jobs.scheduler_option(p, job=True, what="the grid's runs")
    jobs.json_option(p, job=True)


def _eq10_args(p) -> None:
    jobs.rig_option(p, job=True)
    p.add_argument("--damping-scale", type=checks.number(0.0, 10.0, lo_open=True),
                   default=None,
                   help="every coupling's dashpot times this factor (e.g. 0.1, a lightly "
                        "damped line)")
    jobs.json_option(p, job=True)


def _figures_args(p) -> None:
    p.add_argument("figures", metavar="DIR", help="the folder the figures are written to")
    _workers(p, job=True)
    jobs.scheduler_option(p, job=True, what="the limits' starts")
    jobs.json_option(p, job=True)


def _say(msg: str) -> None:
    print(f"limit: {msg}", file=sys.stderr)


def _bundled_rigs() -> list:
    """The two bundled rigs (the chart's, the figures')."""
    return [checks.load_rig(name) for name in ("nominal", "reverse")]


def run(args) -> int:
    rig = checks.load_rig(args.rig)
    checks.need_dampers(rig, "limit")
    out = _limit_with_laws(rig, None if args.lag_ms is None else args.lag_ms * 1e-3, args)
    if args.json:
        emit_json(out)
        return 0
    names = list(out["segment_names"])
    rows = [[m["mode"], m["dynamic_percent_of_off"], m["total_percent_of_off"]]
            + [m["peaks_over_mn"][n] for n in names] for m in out["rows"]]
    print_table(["mode", "dynamic %", "total %"] + [f"peak/Mn {n}" for n in names], rows,
                title=f"{rig.name}: the paper's measure (dynamic RMS, window 0-1 s, % of "
                      f"off); limit: {out['limit']['k_intervals']} intervals of "
                      f"{out['limit']['interval_s'] * 1e3:g} ms (lag "
                      f"{out['limit']['lag_s'] * 1e3:g} ms)")
    lim = out["limit"]
    print(f"\nconvergence (start {lim['best_start']}, {lim['iterations']} iterations): "
          + " ".join(f"{v:.2f}" for v in lim["history"][::max(1, len(lim['history']) // 12)])
          + f" -> {lim['objective']:.3f} %")
    for name, s in lim["starts"].items():
        print(f"  start {name:14s} {s['start_objective']:7.2f} % -> {s['objective']:7.3f} % "
              f"in {s['iterations']} iterations ({s['elapsed_s']:.0f} s)")
    print(f"cache: {lim['cache']} (computed in {lim['elapsed_s']:.0f} s; this call "
          f"{out['call_s']:.1f} s)")
    return 0


def _limit_with_laws(rig, lag_s, args) -> dict:
    """The limit next to off / eq. 10 / eq. 9 on the rig (its lag set to
    ``lag_s`` if given): one ``closed_loop.compare(limit=True)``; {"rig",
    "segment_names", "rows": [{mode, dynamic_percent_of_off,
    total_percent_of_off, peaks_over_mn}] (the limit's row: the optimiser's
    own evaluation, ``LimitResult``), "limit": LimitResult as a dict (+
    k_intervals), "call_s"}."""
    import time

    from mrdrive_core.experiments import closed_loop
    from mrdrive_core.optimal import limit

    t0 = time.perf_counter()
    cmp = closed_loop.compare(
        limit.rig_variant(rig, lag_s), limit=True, limit_log=_say,
        limit_options=dict(lag_s=lag_s, workers=args.workers, scheduler=args.scheduler,
                           refresh=args.refresh,
                           peak_weight=args.peak_weight, max_iter=args.max_iter))
    rows = [{"mode": mode, "dynamic_percent_of_off": m.dynamic_percent_of_off,
             "total_percent_of_off": m.total_percent_of_off,
             "peaks_over_mn": {n: v.peak_over_mn for n, v in m.segments.items()}}
            for mode, m in cmp.modes.items() if mode != "limit"]
    lim = cmp.limit.result
    rows.append({"mode": "limit", "dynamic_percent_of_off": lim.dynamic_percent_of_off,
                 "total_percent_of_off": lim.total_percent_of_off,
                 "peaks_over_mn": lim.peaks_over_mn})
    d = lim.as_dict()
    d["k_intervals"] = len(lim.times)
    return {"rig": rig.name, "segment_names": list(lim.peaks_over_mn), "rows": rows,
            "limit": d, "call_s": time.perf_counter() - t0}


def _eq10_job(args) -> int:
    rig = checks.load_rig(args.rig)
    checks.need_dampers(rig, "limit eq10")
    return _eq10(args, rig)


def _eq10(args, rig) -> int:
    from mrdrive_core.experiments import passive_design

    if args.damping_scale is not None:
        rig = passive_design.coupling_damping_variant(rig, args.damping_scale)
        _say(f"couplings' dashpots x {args.damping_scale:g}")
    _say(f"{rig.name}: eq. 10 vs the time-domain best constant ...")
    out = passive_design.examine_eq10(rig)
    if args.json:
        emit_json(out)
        return 0
    rows = [[r["criterion"], round(r["k"][0], 3), round(r["k"][1], 3),
             r["dynamic_percent_of_off"], r["predicted_percent_of_off"]] for r in out["rows"]]
    print_table(["criterion", "k1", "k2", "dynamic % (plant)", "dynamic % (predicted)"],
                rows, title=f"{rig.name}: constant k by each passive criterion, scored "
                            "through the plant on the paper's measure")
    return 0


def _chart(args) -> int:
    from mrdrive_core.experiments import design_chart

    checks.writable_file(args.chart, "PNG")
    out = design_chart.design_chart(_bundled_rigs(), workers=args.workers,
                                    scheduler=args.scheduler,
                                    refresh=args.refresh, log=_say,
                                    causal=design_chart.feedback_percent)
    design_chart.chart_png(out, args.chart)
    if args.json:
        emit_json(out)
        return 0
    rows = [[r["rig"], r["ring_inertia_kgm2"], r["lag_s"] * 1e3, r["limit_percent"],
             r["laws_percent"], r["gap_same_rings_points"], r["reference_percent"],
             r["gap_points"], "-" if r["causal_percent"] is None else r["causal_percent"]]
            for r in out["rows"]]
    print_table(["rig", "J ring", "lag ms", "limit %", "laws % (this J)", "below them",
                 "laws % (rig)", "below rig's laws", "causal %"], rows,
                title="design chart: the limit over actuator lag x ring inertia "
                      "(dynamic RMS, % of off); laws = the better of eq. 9 / eq. 10")
    for line in out["verdict"]:
        print(line)
    print(f"chart: {args.chart}")
    return 0


def _feedback_grid(args) -> int:
    from mrdrive_core.experiments import design_chart

    rows = design_chart.feedback_grid(_bundled_rigs(), workers=args.workers,
                                      scheduler=args.scheduler)
    if args.json:
        emit_json({"rows": rows})
        return 0
    print_table(["rig", "J ring", "lag ms", "feedback %"],
                [[r["rig"], r["ring_inertia_kgm2"], r["lag_s"] * 1e3, r["feedback_percent"]]
                 for r in rows],
                title="the feedback law over actuator lag x ring inertia (dynamic RMS, "
                      "% of off)")
    return 0


def _figures(args) -> int:
    from mrdrive_core.experiments import limit_figures, limit_runs

    checks.writable_dir(args.figures, "DIR")
    rigs = _bundled_rigs()
    res = {rig.name: limit_runs.limit_for(rig, workers=args.workers, log=_say,
                                          scheduler=args.scheduler).as_dict()
           for rig in rigs}
    _say("gradient check (adjoint vs central differences, 0.4 s nominal run) ...")
    paths, chk = limit_figures.write_all(args.figures, rigs[0], results=res)
    if args.json:
        emit_json({"figures": [str(p) for p in paths],
                   "gradient_max_rel_error": chk["max_rel_error"]})
        return 0
    print(f"gradient check: max relative error {chk['max_rel_error']:.2e} over "
          f"{len(chk['times'])} intervals x 2 dampers")
    for p in paths:
        print(f"wrote {p}")
    return 0
