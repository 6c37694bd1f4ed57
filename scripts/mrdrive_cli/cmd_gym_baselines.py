"""`mrdrive gym-baselines`: the baseline policies of the Gymnasium
environment mrdrive/Rig-v0 (docs/gym.md): return and dynamic RMS % of off."""
from __future__ import annotations

import sys

from mrdrive_cli import checks, jobs
from mrdrive_cli.output import emit_json, print_table

HELP = ("the baselines of the Gymnasium environment mrdrive/Rig-v0 (random, k_min, "
        "passive eq. 10, semi-active eq. 9, feedback, the limit's cached schedule): "
        "the episode return (= -dynamic RMS % of off) at load phase 0, which is "
        "compare's run, and its mean over drawn load phases")


def add_arguments(p) -> None:
    jobs.rig_option(p)
    p.add_argument("--seeds", type=checks.integer(0, 100), default=4,
                   help="episodes with a drawn load phase per baseline (reset seeds 0 .. "
                        "N-1), a whole number in [0, 100] (default 4)")
    p.add_argument("--variations", action="store_true",
                   help="draw the robustness study's model and sensor variations too")
    p.add_argument("--limit", action="store_true",
                   help="compute the offline limit when it is not in the disk cache (as "
                        "`mrdrive limit`: minutes); without it the limit row is replayed "
                        "only from the cache")
    jobs.json_option(p)


def run(args) -> int:
    import gymnasium

    import mrdrive_core.envs  # noqa: F401  (registers mrdrive/Rig-v0)
    from mrdrive_core.envs import baselines

    rig = checks.load_rig(args.rig)
    checks.need_dampers(rig, "gym-baselines")
    print(f"gym-baselines: {rig.name}: {len(baselines.BASELINES)} baselines x "
          f"{1 + args.seeds} episodes of 1 s ...", file=sys.stderr)
    env = gymnasium.make("mrdrive/Rig-v0", rig=rig, variations=args.variations)
    limit = "cached"
    if args.limit:
        from mrdrive_core.experiments.limit_runs import limit_for

        limit = limit_for(rig, log=lambda msg: print(f"gym-baselines: {msg}", file=sys.stderr))
    out = baselines.table(env, seeds=range(args.seeds), limit=limit)
    if args.json:
        emit_json(out)
        return 0
    off = out["off"]
    rows = [["off (k = 0, the reference)", off["return"], off["dynamic_percent_of_off"],
             "–", off["note"]]]
    for r in out["rows"]:
        rows.append([r["baseline"], r["return_phase0"], r["dynamic_percent_of_off_phase0"],
                     r["mean_return"], r["note"] or ""])
    print_table(["baseline", "return (phase 0)", "dynamic RMS % of off (phase 0)",
                 f"mean return ({args.seeds} drawn phases)", "note"], rows,
                title=f"{rig.name}: mrdrive/Rig-v0 baselines (1 s window; return = "
                      f"-dynamic RMS % of off{'; with variations' if args.variations else ''})")
    return 0
