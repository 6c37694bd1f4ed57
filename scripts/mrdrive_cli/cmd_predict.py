"""`mrdrive predict`: the prediction on the (identified) rigs, paper beside
ours; the chart over (ring inertia, mode-1 damping) and the tornado.

``mrdrive_core.experiments.prediction``: the uncontrolled peaks of the most
affected segments, the four dynamic reductions (the paper's measure), the
run-up retardation at the passive optimum and the torque the laws ask of
the dampers; ``--chart`` and ``--tornado`` run grids on worker processes.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from mrdrive_cli import checks, jobs
from mrdrive_cli.output import emit_json, print_table

HELP = ("the prediction on the identified rigs against the paper; --chart "
        "(reduction over ring inertia x mode-1 damping) and --tornado PNGs")


def add_arguments(p) -> None:
    p.add_argument("--rigs", nargs="+", default=["nominal", "reverse"],
                   help="rigs to predict (default nominal reverse)")
    p.add_argument("--chart", metavar="PNG", help="compute and write the reduction chart of "
                   "the bundled nominal and reverse rigs (112 points, about 5 min on 2 "
                   "workers); its data go to PNG.json")
    p.add_argument("--tornado", metavar="PNG", help="compute and write the tornado chart of "
                   "the bundled nominal and reverse rigs (about 2 min on 2 workers); its data "
                   "go to PNG.json")
    p.add_argument("--workers", type=checks.integer(1, 256), default=2,
                   help="worker processes, 1 to 256 (default 2)")
    jobs.scheduler_option(p, what="the chart's and the tornado's runs")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")


def _err(msg: str) -> None:
    print(f"predict: {msg}", file=sys.stderr, flush=True)


def _bundled() -> list:
    """The bundled identified rigs (nominal first) of the chart and the tornado."""
    from mrdrive_core.experiments.prediction import RIGS

    return [checks.load_rig(name) for name in RIGS]


def _admissible_best(data: dict) -> dict:
    """Per rig and mode, the lowest reduction of the chart inside the bounds
    (ring <= cap, zeta1 in the bound, run-up retardation <= max)."""
    cap, (zlo, zhi) = data["ring_cap_kgm2"], data["zeta_bounds"]
    out = {}
    for r in data["rows"]:
        ok = (r["ring_kgm2"] <= cap * (1 + 1e-9) and zlo * 0.999 <= r["zeta"][0] <= zhi * 1.001
              and r["retardation"] <= data["retardation_max"])
        if not ok:
            continue
        for mode, v in r["reduction"].items():
            key = f"{r['rig']}/{mode}"
            if key not in out or v < out[key]["percent"]:
                out[key] = {"percent": v, "ring_kgm2": r["ring_kgm2"],
                            "zeta1": r["zeta"][0], "retardation": r["retardation"],
                            "paper": data["paper"][r["rig"]][mode]}
    return out


def run(args) -> int:
    from mrdrive_core.experiments import figures, prediction
    from mrdrive_core.experiments.identification import unknowns as idf

    rigs = [checks.load_rig(name, "--rigs") for name in args.rigs]
    for rig in rigs:
        checks.need_dampers(rig, "predict")
    for opt in ("chart", "tornado"):
        if getattr(args, opt):
            checks.writable_file(getattr(args, opt), f"--{opt}")
    _err(f"rigs {args.rigs}: off / passive / semi-active over the measure's window ...")
    pred = prediction.predict(rigs)
    result = {"prediction": pred}
    if args.chart:
        _err(f"chart: {len(prediction.CHART_RINGS) * len(prediction.CHART_ZETA1) * 2} points "
             f"on {args.workers} workers ...")
        data = prediction.chart(_bundled(), workers=args.workers, scheduler=args.scheduler)
        figures.reduction_chart(data, args.chart,
                                identified=prediction.identified_point(_bundled()[0]))
        Path(str(args.chart) + ".json").write_text(json.dumps(data, indent=1, default=float))
        result["chart"] = {"png": args.chart, "admissible_best": _admissible_best(data)}
    if args.tornado:
        _err(f"tornado on {args.workers} workers ...")
        nominal = _bundled()[0]
        f2_id, f2_free = prediction.f2_pair(nominal, workers=args.workers,
                                            scheduler=args.scheduler)
        data = prediction.tornado(_bundled(), nominal, f2_id, f2_free, workers=args.workers,
                                  scheduler=args.scheduler)
        figures.tornado_chart(data, args.tornado)
        Path(str(args.tornado) + ".json").write_text(json.dumps(data, indent=1, default=float))
        result["tornado"] = data
    if args.json:
        emit_json(result)
        return 0
    rows = []
    for name, ev in pred.items():
        for mode in prediction.CONTROLLED:
            m = ev["modes"][mode]
            d = m["demand"]
            j = max(range(len(d["torque_max_nm"])), key=lambda i: d["torque_max_nm"][i])
            rows.append([name, mode, m["dynamic_percent_of_off"], m["paper_percent_of_off"],
                         ev["verdict"][mode]["points_above_paper"], m["total_percent_of_off"],
                         m["resonant_percent_of_off"], f"{d['torque_max_nm'][j]:.1f} (#{j + 1})",
                         d["slip_max_rad_s"][j]])
    print_table(["rig", "mode", "dynamic %", "paper %", "points above", "total %",
                 "resonant %", "max |M_D| [N m] (damper)", "its max slip [rad/s]"], rows,
                title="prediction: RMS of the dynamic torques of the three segments "
                      "together, window 0-1 s, % of uncontrolled")
    print()
    rows = []
    for name, ev in pred.items():
        for seg, s in ev["modes"]["off"]["segments"].items():
            rows.append([name, seg, s["peak_dynamic_over_mn"], s["peak_over_mn"]])
    print_table(["rig", "segment", "dynamic peak / Mn", "total peak / Mn"], rows,
                title="uncontrolled peaks over the window (paper: 'almost 15-20' Mn for the "
                      "most affected segments; goal 14-21)")
    print()
    for name, ev in pred.items():
        r = ev["retardation"]
        print(f"{name}: eq. 10 k = {[round(k, 3) for k in ev['k_passive']]} "
              f"(tie-break {ev['passive_tie_break']}); passive run-up "
              f"{r['runup_passive_s']:.3f} s vs {r['runup_off_s']:.3f} s uncontrolled "
              f"({100 * r['retardation']:+.1f} % after the {r['smooth_hz']:g} Hz smoothing the "
              f"bound +{100 * idf.RETARDATION_MAX:.0f} % is checked on; raw "
              f"{r['runup_passive_raw_s']:.3f} s vs {r['runup_off_raw_s']:.3f} s, "
              f"{100 * r['retardation_raw']:+.1f} %)")
    if args.chart:
        print()
        best = result["chart"]["admissible_best"]
        print_table(["rig/mode", "best inside the bounds %", "paper %", "at ring [kg m2]",
                     "zeta1 [%]"],
                    [[k, v["percent"], v["paper"], v["ring_kgm2"], 100 * v["zeta1"]]
                     for k, v in best.items()], title="chart: the lowest reduction the bounds allow")
    if args.tornado:
        print()
        t = result["tornado"]
        rows = [[c["label"]] + [f"{c['low'][r][m]:+.1f} / {c['high'][r][m]:+.1f}"
                                for r, m in (("nominal", "passive"), ("nominal", "semi-active"),
                                             ("reverse", "passive"), ("reverse", "semi-active"))]
                for c in t["cases"]]
        b = t["base"]
        print_table(["unknown (low / high end)",
                     f"nominal passive ({b['nominal']['passive']:.1f})",
                     f"nominal semi ({b['nominal']['semi-active']:.1f})",
                     f"reverse passive ({b['reverse']['passive']:.1f})",
                     f"reverse semi ({b['reverse']['semi-active']:.1f})"], rows,
                    title="tornado: change of each reduction [points]")
    return 0

