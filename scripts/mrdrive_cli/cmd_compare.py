"""`mrdrive compare`: off / passive / semi-active / feedback start-ups, the paper's
measure (RMS of the dynamic torques of the three segments together over
the window 0-1 s from switch-on, % of uncontrolled) vs the paper, with the
total and resonant RMS alongside."""
from __future__ import annotations

import sys

import numpy as np

from mrdrive_cli import checks, jobs
from mrdrive_cli.output import emit_json, print_table

HELP = ("run the uncontrolled, passive (eq. 10), semi-active (eq. 9) and feedback "
        "(state feedback of the measured speeds, docs/control.md section 9) "
        "start-ups and report the paper's measure (RMS of the dynamic torques, "
        "window 0-1 s) as % of uncontrolled, total and resonant RMS alongside")



def add_arguments(p) -> None:
    p.add_argument("--rig", default="nominal", help="nominal | reverse | YAML path")
    p.add_argument("--duration", type=checks.DURATION, default=None,
                   help=checks.duration_help("the rig's control.duration_s, 1.0: the "
                                             "measure's window; a longer run gives the "
                                             "same figures"))
    p.add_argument("--model", choices=("hybrid", "fem"), default="hybrid",
                   help="plant model (the controller always uses the hybrid model's FRFs)")
    p.add_argument("--no-limit", action="store_true",
                   help="leave out the offline limit (the best open-loop k(t), "
                        "`mrdrive limit`; read from the disk cache, else computed: "
                        "1-1.5 min of CPU per rig the first time, less from an earlier "
                        "schedule in the cache, docs/limit.md)")
    p.add_argument("--receding", action="store_true",
                   help="run mode receding (the default; kept for old command lines)")
    p.add_argument("--no-receding", action="store_true",
                   help="leave out mode receding: the receding-horizon law from what the rig "
                        "measures, its default decision (docs/control.md section 9.8; "
                        "batch only, 5-10 s of CPU per run and load phase)")
    p.add_argument("--law", metavar="PACKAGE.MODULE:CLASS",
                   help="add mode plugin: a control law of the plug-in protocol "
                        "(docs/control.md, 'Bring your own law'), loaded as the controller "
                        "node loads it (e.g. mrdrive_core.examples.skyhook:ClippedSkyhook)")
    p.add_argument("--law-params", metavar="JSON", default="",
                   help="the law's own parameters: one JSON/YAML mapping passed as keyword "
                        "arguments to its class (e.g. '{\"c\": 2.0}'): the --law's, else "
                        "mode receding's (e.g. '{\"decision\": \"full\"}')")
    p.add_argument("--rate", type=checks.number(2000.0, 100000.0, unit="Hz"), default=None,
                   help="recording rate of the runs [Hz], 2000 to 100000 (default 10000: "
                        "every step of the plant's integrator). The peaks are read from "
                        "every recorded row, the RMS figures from the rows at 2 kHz when "
                        "the rate is a multiple of 2 kHz; --rate 2000 reads the peaks at "
                        "2 kHz too, which under-reads the brake input's by up to 5.2 %% "
                        "(docs/results.md)")
    p.add_argument("--no-phases", action="store_true",
                   help="leave out the 8 load phases of the scoreboard (every mode again "
                        "with the tool's steps at (2j+1) pi/8, disjoint from the tuning "
                        "phases; about 8 times the run time of the modes): load phase 0 only")
    p.add_argument("--limit-phases", action="store_true",
                   help="add the offline limit at the 8 load phases too (8 optimisations, "
                        "each cached on disk: 97 s nominal, 141 s reverse on 2 quiet cores "
                        "with the adjoint's kernels compiled, docs/limit.md)")
    jobs.scheduler_option(p, what="the 8 load phases and the limit's starts")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--plot", metavar="DIR",
                   help="write Fig. 5/9-like torque plots and the Fig. 6-like k(t)")


def _limit_log(msg: str) -> None:
    print(f"compare: limit: {msg}", file=sys.stderr)


def run(args) -> int:
    from mrdrive_core.control.controllers import control_setup, make_controller
    LAWS = checks.control_registry().DEFAULT_LAWS
    from mrdrive_core.experiments import closed_loop, figures
    from mrdrive_core.model.sections import CONTROL

    if args.limit_phases and (args.no_limit or args.no_phases):
        raise checks.UsageError("--limit-phases: given with "
                                + ("--no-limit" if args.no_limit else "--no-phases"))
    rig = checks.load_rig(args.rig)
    checks.need_dampers(rig, "compare (passive and semi-active runs)")
    duration = args.duration or CONTROL.get(rig.control, "duration_s")
    from mrdrive_core.analysis.measures import PEAK_RATE_HZ
    checks.check_history(rig, duration, args.rate or PEAK_RATE_HZ, rate_option="--rate")
    if args.plot:
        checks.writable_dir(args.plot, "--plot")
    print(f"compare: {rig.name}, plant {args.model}: building FRF tables ...",
          file=sys.stderr)
    setup = control_setup(rig)
    if args.receding and args.no_receding:
        raise checks.UsageError("--no-receding: given with --receding")
    receding = not args.no_receding
    if args.law_params and not args.law and not receding:
        raise checks.UsageError("--law-params: given without --law and with --no-receding")
    receding_params = None if args.law else (args.law_params or None)
    if receding and receding_params:   # a bad receding parameter fails at once
        try:
            checks.control_registry()
            from mrdrive_core.control import plugin as _pl
            from mrdrive_core.control.registry import law_spec
            _pl.load_law_class(law_spec("receding", None))(
                **_pl.parse_law_params(receding_params))
        except ValueError as exc:
            field, _, reason = str(exc).partition(": ")
            raise checks.UsageError(f"--{field.replace('_', '-')}: {reason}") from None
        except TypeError as exc:
            raise checks.UsageError(f"--law-params: mode receding does not take them "
                                    f"({exc})") from None
    if args.law:   # load and start it once before the runs: a bad law fails at once
        try:
            make_controller(rig, "plugin", setup=setup, law=args.law,
                            law_params=args.law_params)
        except ValueError as exc:
            field, _, reason = str(exc).partition(": ")
            raise checks.UsageError(f"--{field.replace('_', '-')}: {reason}") from None
    modes = tuple(LAWS) + (("receding",) if receding else ())
    print(f"compare: passive k0 = {setup.passive.k.round(4).tolist()} N m s/rad; "
          f"running {', '.join(modes + ((f'plugin ({args.law})',) if args.law else ()))} ...",
          file=sys.stderr)
    cmp = closed_loop.compare(
        rig, duration_s=duration, model=args.model, setup=setup, modes=modes,
        limit=not args.no_limit, law=args.law or None,
        law_params=args.law_params if args.law else None, receding_params=receding_params,
        limit_options=None if args.scheduler is None else {"scheduler": args.scheduler},
        **({} if args.rate is None else {"output_rate_hz": args.rate}),
        limit_log=_limit_log)
    spread = None
    if not args.no_phases:
        from mrdrive_core.experiments import scoreboard

        print(f"compare: the same modes at {len(scoreboard.SCORE_PHASES)} load phases ...",
              file=sys.stderr)
        spread = scoreboard.load_phase_spread(rig, modes, duration_s=duration,
                                              scheduler=args.scheduler,
                                              model=args.model, law=args.law or None,
                                              law_params=args.law_params if args.law
                                              else None, receding_params=receding_params,
                                              limit=args.limit_phases and "limit" in cmp.modes,
                                              limit_log=_limit_log,
                                              **({} if args.rate is None
                                                 else {"output_rate_hz": args.rate}))
    if args.plot:
        figures.compare_figures(args.plot, rig,
                                {m: t for m, t in cmp.traces.items() if "@" not in m},
                                cmp.controllers)
    if args.json:
        out = cmp.to_json()
        out["passive_tie_break"] = bool(setup.passive.tie_break)
        rc = cmp.controllers.get("receding")
        if rc is not None:       # the law mode receding ran (receding_mode.Receding)
            law = rc.law
            out["receding"] = {"decision": law.decision, "horizon": law.horizon,
                               "phase": law.phase, "delay_s": law.delay_s,
                               "lead_s": float(law.law.lead_periods * law.law.period_s),
                               "index": bool(rig.sensing.tool_index),
                               "phase_read_rad": law.law.est.phase_rad}
        if spread is not None:
            out["load_phases"] = spread
        emit_json(out)
        return 0
    phased = {} if spread is None else spread["modes"]
    rows = []
    tie = bool(setup.passive.tie_break)
    for mode, m in cmp.modes.items():
        paper = m.paper_percent_of_off
        ph = phased.get(mode)
        rows.append([f"{mode} (eq. 10 tie-break)" if mode == "passive" and tie else mode, "all", m.dynamic_percent_of_off, m.total_percent_of_off,
                     m.resonant_percent_of_off, "-", "-",
                     paper if paper is not None else "-",
                     ph["mean"] if ph else "-",
                     f"{ph['min']:.2f}-{ph['max']:.2f}" if ph else "-"])
        for name, s in m.segments.items():
            rows.append([mode, name, s.dynamic_percent_of_off, s.total_percent_of_off,
                         s.resonant_percent_of_off, s.peak_dynamic_over_mn,
                         s.peak_over_mn, "-", "-", "-"])
    for mode, m in (cmp.naive_modes or {}).items():
        if mode != "off":
            rows.append([f"{mode} (naive map)", "all", m.dynamic_percent_of_off,
                         m.total_percent_of_off, m.resonant_percent_of_off, "-", "-", "-",
                         "-", "-"])
    if cmp.actuator is not None:
        a = cmp.actuator
        print(f"compare: bingham actuator ({a['fluid']}, T_y,max {a['yield_torque_max_nm']:.1f} "
              f"N m, I_max {a['i_max_a']:.2f} A): the modes through the inverse model, "
              "'(naive map)' through the constant current map; " + a["limit_note"],
              file=sys.stderr)
    w = cmp.window_s
    print_table(["mode", "segment", "dynamic RMS % of off", "total RMS %", "resonant RMS %",
                 "dyn. peak/Mn", "peak |T|/Mn", "paper %", "8 load phases: mean %",
                 "min-max %"], rows,
                title=f"{rig.name}: the paper's measure, window {w[0]:g}-{w[1]:.3g} s from "
                      f"switch-on (run {cmp.duration_s:.3g} s; passive k0 = "
                      f"{np.round(setup.passive.k, 4).tolist()}); the first columns at load "
                      "phase 0 (the paper's run), the last two over the load phases "
                      "(2j+1) pi/8, j = 0..7"
                      + ("" if spread is None or "limit" not in cmp.modes
                         else f"; {spread['limit_note']}")
                      + ("" if not tie else "; eq. 10's objective is flat here and its "
                         "tie-break picked k0 (docs/control.md section 2): the time-domain "
                         "best constant is lower (`mrdrive limit eq10`)"))
    return 0
