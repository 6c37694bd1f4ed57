"""`mrdrive robustness`: the feedback law against the true plant with its
model off, its speeds read like an encoder and an extra delay, vs passive."""
from __future__ import annotations

import sys

from mrdrive_cli import checks
from mrdrive_cli.output import emit_json, print_table

HELP = ("the feedback law (docs/control.md section 9) with its model's stiffnesses "
        "x0.8/x1.2 and damping x0.3/x3, encoder-read speeds (2048 counts/rev at the "
        "control rate + 0.1 % noise) and 5 ms extra delay: stable? dynamic RMS and "
        "peaks vs passive (eq. 10)")


def add_arguments(p) -> None:
    p.add_argument("--rig", default="nominal", help="nominal | reverse | YAML path")
    p.add_argument("--counts", type=checks.integer(16, 1 << 24), default=2048,
                   help="encoder counts per revolution (default 2048: a 2048-line "
                        "encoder read without quadrature; 8192 with x4 decoding)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")


def run(args) -> int:
    from mrdrive_core.experiments import feedback_study

    rig = checks.load_rig(args.rig)
    checks.need_dampers(rig, "robustness (the feedback law)")
    print(f"robustness: {rig.name}: passive and {len(feedback_study.ROBUSTNESS_CASES)} "
          "feedback runs of 1 s ...", file=sys.stderr)
    out = feedback_study.robustness(rig, counts_per_rev=args.counts)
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
