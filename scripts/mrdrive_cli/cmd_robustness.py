"""`mrdrive robustness`: the feedback law against the true plant with its
model off, its speeds read like an encoder and an extra delay, vs passive;
its jobs: the tuning runs of its gains (`tuning`), the candidate laws
(`candidates`)."""
from __future__ import annotations

import sys

from mrdrive_cli import checks, jobs
from mrdrive_cli.output import emit_json, print_table

HELP = ("the feedback law (docs/control.md section 9) with its model's stiffnesses "
        "x0.8/x1.2 and damping x0.3/x3, encoder-read speeds (2048 counts/rev at the "
        "control rate + 0.1 % noise) and 5 ms extra delay: stable? dynamic RMS and "
        "peaks vs passive (eq. 10)")


def add_arguments(p) -> None:
    jobs.rig_option(p)
    p.add_argument("--counts", type=checks.integer(16, 1 << 24), default=2048,
                   help="encoder counts per revolution (default 2048: a 2048-line "
                        "encoder read without quadrature; 8192 with x4 decoding)")
    p.add_argument("--workers", type=checks.integer(1, 256), default=2,
                   help="worker processes of the cases, 1 to 256 (default 2)")
    jobs.scheduler_option(p, what="the cases")
    jobs.json_option(p)
    jobs.add_jobs(p, {
        "tuning": ("the gains of the rig's feedback law over its grid on the tuning runs "
                   "(other supply and tool-step phases), without and with 5 ms extra delay, "
                   "vs passive, and the grid point the rule chooses", _job_args, _tuning_job),
        "candidates": ("the candidate feedback laws on the scored run (dynamic % and "
                       "dynamic peaks / Mn)", _job_args, _candidates_job),
    })


def _job_args(p) -> None:
    jobs.rig_option(p, job=True)
    jobs.json_option(p, job=True)


def _feedback_rig(args):
    rig = checks.load_rig(args.rig)
    checks.need_dampers(rig, "robustness (the feedback law)")
    return rig


def _tuning_job(args) -> int:
    return _tuning(_feedback_rig(args), args)


def _candidates_job(args) -> int:
    return _candidates(_feedback_rig(args), args)


def run(args) -> int:
    from mrdrive_core.experiments import feedback_study

    rig = _feedback_rig(args)
    print(f"robustness: {rig.name}: passive and {len(feedback_study.ROBUSTNESS_CASES)} "
          "feedback runs of 1 s ...", file=sys.stderr)
    out = feedback_study.robustness(rig, counts_per_rev=args.counts, workers=args.workers,
                                    scheduler=args.scheduler)
    if args.json:
        emit_json(out)
        return 0
    p = out["passive"]
    rows = [["passive (eq. 10)", "-", "-", "-", "-", "yes", p["dynamic_percent_of_off"],
             "1", "-", "-"]]
    for c in out["cases"]:
        rows.append([c["name"], c["stiffness"], c["damping"],
                     "yes" if c["encoder"] else "no", f"{1e3 * c['delay_s']:g}",
                     "yes" if c["stable"] else "NO", c["dynamic_percent_of_off"],
                     c["peak_ratio_to_passive"],
                     "yes" if c["not_worse_than_passive"] else "NO",
                     "yes" if c["peaks_not_higher"] else "no"])
    print_table(["case", "stiffness x", "damping x", "encoder", "extra delay [ms]", "stable",
                 "dynamic RMS % of off", "max peak / passive", "RMS <= passive",
                 "peaks <= passive"], rows,
                title=f"{rig.name}: feedback law robustness (window 0-1 s, the paper's "
                      f"measure; encoder {args.counts} counts/rev at 1 kHz + 0.1 % noise)")
    return 0


def _tuning(rig, args) -> int:
    from mrdrive_core.experiments import feedback_study

    print(f"robustness tuning: {rig.name}: grid on the tuning runs ...", file=sys.stderr)
    out = feedback_study.tuning_table(rig)
    if args.json:
        emit_json(out)
        return 0
    rows = [[", ".join(f"{k}={v:g}" for k, v in r["gains"].items()),
             " / ".join(f"{x:.2f}" for x in r["percent"]), r["mean"],
             " / ".join(f"{x:.2f}" for x in r["percent_delayed"]),
             "yes" if r["robust"] else "no",
             "<-" if r["gains"] == out["chosen"] else ""] for r in out["rows"]]
    print_table(["gains", "dynamic % per tuning run", "mean", "with +5 ms", "below passive "
                 "with +5 ms", "chosen"], rows,
                title=f"{rig.name}: law {out['law']} on the tuning runs (tool-step phases "
                      f"{[round(p, 4) for p in out['phases']]} rad); passive "
                      + " / ".join(f"{x:.2f}" for x in out["passive"]))
    return 0


def _candidates(rig, args) -> int:
    from mrdrive_core.experiments import feedback_study

    print(f"robustness candidates: {rig.name} ...", file=sys.stderr)
    out = feedback_study.candidates(rig)
    if args.json:
        emit_json({n: {"dynamic_percent_of_off": p, "peaks": pk} for n, (p, pk) in out.items()})
        return 0
    names = list(next(iter(out.values()))[1])
    print_table(["law", "dynamic RMS % of off"] + [f"{n} peak/Mn" for n in names],
                [[n, p] + [pk[s] for s in names] for n, (p, pk) in out.items()],
                title=f"{rig.name}: candidate feedback laws (window 0-1 s)")
    return 0
