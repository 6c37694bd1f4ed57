"""`mrdrive run`: the main job, the paper's experiment matrix on the node graph.

Checks its input first (rig, duration, output folder, ROS domain: bad input
is one line and exit code 2 before anything starts), builds if needed, then
for each rig (nominal, reverse, or a rig file) and mode (off, passive,
semi-active) starts the installed executables with the launch library
(``mrdrive_launch.matrix``, no launch files), records the run to its own MCAP under
``runs/<timestamp>/``, and finally writes ``report.md`` there, with the
batch core's numbers for the same configuration next to the recorded ones.

Every invocation runs its nodes on a ROS domain of its own: a free one
claimed from MRDRIVE_RUN_DOMAINS (default 50-99,
``mrdrive_launch.domains.claim_domain``)
or ``--domain N``; so two runs on one machine never see each other's nodes.
``--jobs`` graphs run at the same time (default 2, one per core of the
2-core target machine), each on a domain of its own; ``--domain N`` runs
them one after the other on N.  Before the first graph starts, the caches
the nodes start from (plant kernels and line, FRF tables, passive optimum:
``mrdrive_core.experiments.warm``, run as ``python -m mrdrive_cli.warm``) are filled once.
After Ctrl-C (SIGTERM, SIGHUP) it lists the runs it finished and the `report` command that
builds the report from them.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from mrdrive_cli import checks, progress
from mrdrive_cli.output import MISSING, emit_json, print_table

HELP = ("the main job: emulate the rig end to end (nominal/reverse x off/passive/"
        "semi-active/feedback), record every run to MCAP and write the report")

RIGS = ("nominal", "reverse")
#: the modes a run has by default and can have: the built-in laws (feedback:
#: docs/control.md section 9; a plug-in law runs with the controller's mode plugin);
#: by default without the slow ones (receding: registry.SLOW_LAWS)
MODES = tuple(checks.control_registry().DEFAULT_LAWS)
ALL_MODES = tuple(checks.control_registry().LAWS)
ROOT = Path(__file__).resolve().parents[2]
#: highest ROS domain id, as in the help text; parsing checks against
#: mrdrive_launch.domains.MAX_DOMAIN_ID itself (imported then: the help needs
#: no installed package), tests/core/test_cli.py that the two agree
MAX_DOMAIN_ID = 232
#: the graph's control period = the plant's state rate (1 kHz) [s]
CONTROL_PERIOD_S = 1e-3


def add_arguments(p) -> None:
    p.add_argument("--rig", default="all",
                   help="nominal, reverse, a rig file (.yaml) or all (default: nominal and "
                        "reverse)")
    p.add_argument("--mode", type=_modes, default="all",
                   help=f"all (default: {', '.join(MODES)}) or a comma-separated list of "
                        f"{', '.join(ALL_MODES)} (e.g. off,feedback)")
    p.add_argument("--duration", type=checks.DURATION, default=2.0,
                   help="simulated time per run: start-up + steady operation [s], > 0 and "
                        "at most what keeps a run's recorded 1 kHz history within "
                        f"{checks.HISTORY_BUDGET_BYTES >> 30} GiB (default 2: the paper's "
                        "measure reads the window 0-1 s of it, as compare does; the rest "
                        "is the steady operation the report's fatigue per hour needs)")
    p.add_argument("--time-mode", choices=("lockstep", "realtime"), default="lockstep",
                   help="plant time mode (default lockstep: deterministic)")
    p.add_argument("--model", choices=("hybrid", "fem"), default="hybrid",
                   help="plant structural model (default hybrid)")
    p.add_argument("--out", default=None, help="output folder (default runs/<timestamp>)")
    p.add_argument("--domain", type=_domain_id, default=None,
                   help=f"ROS domain id of the run's nodes, 0 to {MAX_DOMAIN_ID} (default: a "
                        "free one claimed from MRDRIVE_RUN_DOMAINS, 50-99); refused when "
                        "another mrdrive process on this machine holds it")
    p.add_argument("--limit", action="store_true",
                   help="compute the offline limit (the best open-loop k(t), `mrdrive "
                        "limit`) for the report if it is not in the cache: 1-1.5 min "
                        "of CPU per rig the first time (default: shown when cached)")
    p.add_argument("--jobs", type=checks.integer(1, 8), default=2,
                   help="graphs running at the same time, each on a ROS domain of its own "
                        "(default 2; 1 with --domain)")
    p.add_argument("--live", action="store_true",
                   help="watch each run live in Foxglove: the viewer node serves the graph's "
                        "topics on ws://127.0.0.1:PORT (docs/live-view.md); one graph at a "
                        "time (--jobs 1)")
    p.add_argument("--live-port", type=checks.integer(1, 65535), default=8765,
                   help="TCP port of the live view, 1 to 65535 (default 8765)")
    p.add_argument("--no-report", action="store_true", help="record only")
    p.add_argument("--no-build", action="store_true", help="skip scripts/setup")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout at the end")


def _err(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


@dataclass(frozen=True)
class RigRef:
    """A rig of the run: its name (run names, report), what the nodes are
    given (a bundled name or an absolute path) and the validated Rig."""

    name: str
    ref: str
    rig: object


def _batch(rig, modes, duration: float, model: str, limit="cached") -> dict:
    """The ROS-free core's compare for the same configuration, at the recording
    rate, with the offline limit (from the cache, or computed if ``limit`` is
    True)."""
    from mrdrive_core.experiments import closed_loop

    return closed_loop.compare(
        rig, duration_s=duration, model=model, modes=modes, output_rate_hz=1000.0,
        limit=limit, limit_log=lambda msg: _err(f"mrdrive run: limit: {msg}")).to_json()


def check(args) -> tuple[list[RigRef], Path]:
    """Every input of the run, before anything starts (UsageError: one line)."""
    refs = RIGS if args.rig == "all" else (args.rig,)
    rigs = []
    for given in refs:
        ref = given
        if given not in RIGS:
            if Path(given).suffix not in (".yaml", ".yml"):
                raise checks.UsageError(f"--rig {given}: neither nominal, reverse, all nor a "
                                        "rig file ending in .yaml or .yml")
            ref = str(Path(given).resolve())   # the nodes get the absolute path
        rig = checks.load_rig(given, "--rig")
        checks.need_dampers(rig, "run (its controller commands them)")
        checks.check_history(rig, args.duration, 1.0 / CONTROL_PERIOD_S)
        rigs.append(RigRef(rig.name, ref, rig))
    if getattr(args, "live", False):
        check_live_port(args.live_port)
    out = Path(args.out) if args.out else ROOT / "runs" / datetime.now().strftime("%Y%m%d-%H%M%S")
    checks.writable_dir(out, "--out")
    _fresh_out(out)
    return rigs, out


def _fresh_out(out: Path) -> None:
    """A run folder that already holds recordings would mix two runs in one
    report (and a leftover recorder could append to them): refused."""
    try:
        held = sorted(p.name for p in out.rglob("*.mcap")) if out.is_dir() else []
    except OSError as exc:
        raise checks.UsageError(f"--out {out}: {exc.strerror or exc}") from None
    if held:
        more = f" and {len(held) - 1} more" if len(held) > 1 else ""
        raise checks.UsageError(f"--out {out}: already holds a run ({held[0]}{more}); "
                                "give a new folder or remove that one")


def claim(args):
    """The run's ROS domain: ``--domain N`` or a free one of MRDRIVE_RUN_DOMAINS."""
    from mrdrive_launch.domains import claim_domain, node_processes, run_range

    if args.domain is not None:
        left = node_processes().get(args.domain)
        if left:
            raise checks.UsageError(
                f"--domain {args.domain}: {len(left)} mrdrive node process(es) still on it "
                f"(pid {', '.join(map(str, sorted(left)))}), left by an earlier run or "
                "started by hand; stop them (kill PID) or choose another domain")
        try:
            return claim_domain(args.domain, args.domain)
        except RuntimeError:
            raise checks.UsageError(f"--domain {args.domain}: another mrdrive process on this "
                                    "machine is using it; choose another or leave --domain "
                                    "out (a free one is chosen)") from None
    try:
        lo, hi = run_range()
        return claim_domain(lo, hi)
    except (RuntimeError, ValueError) as exc:
        raise checks.UsageError(f"{exc} (MRDRIVE_RUN_DOMAINS); give --domain N") from None


def _shown(path: Path) -> str:
    """A path as the user would type it from here."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def interrupted_message(done, total: int, current: str | None, out: Path) -> str:
    """What `run` says after Ctrl-C: the runs it finished and how to build
    their report."""
    lines = [f"mrdrive run: interrupted; all nodes stopped. Finished {len(done)} of {total} "
             "run(s)" + (":" if done else ".")]
    lines += [f"  {name:24s} {_shown(r.mcap)}" for name, r in done]
    if current:
        lines.append(f"  (interrupted: {current}; its partial recording is not listed)")
    if done:
        mrdrive = "scripts/mrdrive" if Path.cwd().resolve() == ROOT else \
            str(ROOT / "scripts" / "mrdrive")
        lines.append("Build the report from them with:")
        lines.append(f"  {mrdrive} report " + " ".join(_shown(r.mcap) for _, r in done)
                     + f" --out {_shown(out)}")
    else:
        lines.append(f"Nothing to report; {_shown(out)} holds the logs.")
    return "\n".join(lines)


def run(args) -> int:
    """Check the input, claim the domains, run the matrix, report, print."""
    from mrdrive_launch import matrix

    # Ctrl-C, SIGTERM and SIGHUP stop the graphs cleanly, also while the
    # report is built
    with matrix.stop_on_signals(), contextlib.ExitStack() as claims:
        rigs, out = check(args)
        domain = claims.enter_context(claim(args))
        rc = _setup(args)
        if rc != 0:
            return rc
        jobs = [matrix.Job(f"{r.name}_{mode}", r.ref, r.name, mode)
                for r in rigs for mode in args.mode]
        out.mkdir(parents=True, exist_ok=True)
        n_jobs = 1 if args.live else args.jobs   # one viewer port: one graph at a time
        domains = [domain] + [claims.enter_context(d) for d in (
            _extra_domains(n_jobs - 1, len(jobs)) if args.domain is None else [])]
        more = (f" (and {', '.join(str(d.domain_id) for d in domains[1:])}: "
                f"{len(domains)} graphs at a time)" if len(domains) > 1 else "")
        _err(f"mrdrive run: {len(jobs)} run(s) of {args.duration:g} s "
             f"({args.time_mode}, {args.model}) on ROS domain {domain.domain_id}{more} -> {out}")
        if args.live:
            _err(f"mrdrive run: {live_message(args.live_port)}")
        t0 = time.monotonic()
        _warm_caches(rigs, args.model)
        try:
            res = matrix.run_matrix(jobs, out, domains,
                                    duration_s=args.duration, time_mode=args.time_mode,
                                    model=args.model, control_period_s=CONTROL_PERIOD_S,
                                    bar=progress.bar if progress.wanted(args) else None,
                                    live_port=args.live_port if args.live else None)
        except matrix.Interrupted as exc:
            _err(interrupted_message([(job.name, g) for job, g in exc.done], len(jobs),
                                     ", ".join(exc.running) or None, out))
            return 130
        claims.close()     # the domains are free once the graphs are stopped
        done = [(job.rig_name, g) for job, g in res.done]
        result = {"out": str(out), "domain_id": domain.domain_id,
                  "runs": [{"rig": rn, "mode": g.mode, "mcap": str(g.mcap),
                            "wall_s": g.wall_s} for rn, g in done],
                  "failed": [{"run": n, "reason": why} for n, why in res.failed]}
        try:
            report = _report(rigs, done, out, args, result) if done and not args.no_report \
                else None
        except KeyboardInterrupt:
            _err(interrupted_message([(job.name, g) for job, g in res.done], len(jobs),
                                     None, out))
            return 130
    _print(args, result, done, res.failed, time.monotonic() - t0, report)
    return 1 if res.failed else 0


def check_live_port(port: int) -> None:
    """--live-port: refused in one line when something listens on it already."""
    from mrdrive_core.io.live import port_in_use

    if port_in_use("127.0.0.1", port):
        raise checks.UsageError(f"--live-port {port}: 127.0.0.1:{port} is in use (another "
                                "live view?); give another port")


def live_message(port: int) -> str:
    """The line `run --live` and `replay --live` print: where to look."""
    from mrdrive_core.io.live import web_app_url, ws_url

    return (f"live view at {ws_url('127.0.0.1', port)} (Foxglove app: Open "
            f"connection > Foxglove WebSocket; or {web_app_url('127.0.0.1', port)}); "
            "layout: docs/foxglove/mrdrive.layout.json (docs/live-view.md)")


def _setup(args) -> int:
    """scripts/setup unless --no-build or just run by scripts/mrdrive (which
    then sets MRDRIVE_SETUP_DONE); its exit code."""
    if args.no_build or os.environ.get("MRDRIVE_SETUP_DONE"):
        return 0
    rc = subprocess.run([str(ROOT / "scripts" / "setup")]).returncode
    if rc != 0:
        _err(f"mrdrive run: scripts/setup failed (exit code {rc}); its output is above")
    return rc


def _print(args, result: dict, done, failed, wall_s: float, report) -> None:
    """The end of a run on stdout: one JSON object, or the table and the
    failed runs."""
    if args.json:
        emit_json(result)
        return
    rows = result.get("summary") or [[rn, g.mode, None, None, None, None, None,
                                      f"{g.wall_s:.1f}"] for rn, g in done]
    print_table(["rig", "mode", "dynamic RMS % of off", "batch core", "total RMS %",
                 "resonant RMS %", "paper %", "wall [s]"], rows,
                title=f"mrdrive run: {len(done)} run(s) in {wall_s:.0f} s; the paper's "
                      "measure (RMS of the dynamic torques of the three segments"
                      f"{_window_text(result.get('window_s'))}); report: {report or MISSING}")
    for n, why in failed:
        print(f"FAILED {n}: {why}")


def _window_text(windows: dict | None) -> str:
    """", window 0-1 s" (the report's measure window of every rig; per rig
    when they differ), "" without a report."""
    if not windows:
        return ""
    texts = {name: f"{w[0]:g}-{w[1]:.3g} s" for name, w in windows.items()}
    if len(set(texts.values())) == 1:
        return f", window {next(iter(texts.values()))}"
    return ", window " + ", ".join(f"{t} ({name})" for name, t in texts.items())


def _domain_id(text: str) -> int:
    """--domain: an id 0 to the highest Fast DDS accepts."""
    from mrdrive_launch.domains import MAX_DOMAIN_ID as highest

    return checks.integer(0, highest)(text)


def _modes(text: str) -> tuple:
    """--mode: "all" (the default matrix) or a comma-separated list of modes."""
    if text == "all":
        return MODES
    modes = tuple(m.strip() for m in text.split(",") if m.strip())
    bad = [m for m in modes if m not in ALL_MODES]
    if bad or not modes:
        raise argparse.ArgumentTypeError(f"unknown mode(s) {bad}; choose all or from "
                                         f"{', '.join(ALL_MODES)}" if bad else "no mode given")
    return modes


def _extra_domains(n: int, runs: int) -> list:
    """Up to ``n`` more free domains of MRDRIVE_RUN_DOMAINS (fewer if taken)."""
    from mrdrive_launch.domains import claim_domain, run_range

    out = []
    try:
        lo, hi = run_range()
    except ValueError:
        return out
    for _ in range(max(0, min(n, runs - 1))):
        try:
            out.append(claim_domain(lo, hi))
        except RuntimeError:
            break
    return out


def _warm_caches(rigs, model: str) -> None:
    """Fill the caches the nodes start from, once, in a fresh process (so it
    imports what scripts/setup just installed); a failure only costs speed."""
    refs = [r.ref for r in rigs]
    t0 = time.monotonic()
    rc = subprocess.run([sys.executable, "-m", "mrdrive_cli.warm", *refs,
                         "--model", model], stdout=subprocess.DEVNULL,
                        stderr=subprocess.PIPE, text=True)
    if rc.returncode != 0:
        _err(f"mrdrive run: warming the caches failed (the nodes build their own):\n"
             f"{rc.stderr.strip()}")
    else:
        _err(f"mrdrive run: caches ready in {time.monotonic() - t0:.1f} s")


def _report(rigs, done, out: Path, args, result: dict) -> Path:
    """The batch core's compare for each rig with an uncontrolled run, then
    report.md from the recordings; fills ``result`` (report, summary)."""
    batch = {}
    for r in rigs:
        rig_modes = [g.mode for rn, g in done if rn == r.name]
        if "off" in rig_modes:
            _err(f"mrdrive run: batch core compare for {r.name} (same configuration)")
            batch[r.name] = _batch(r.rig, rig_modes, args.duration, args.model,
                                   True if args.limit else "cached")
    from mrdrive_cli.provenance import of_command
    from mrdrive_core.experiments.report import build_report

    rep = build_report([g.mcap for _, g in done], out, batch=batch,
                       runs_info=[[f"{rn}/{g.mode}", f"{g.wall_s:.1f}"] for rn, g in done],
                       provenance=of_command(args))
    result["report"] = str(rep.path)
    result["window_s"] = {name: s["window_s"] for name, s in rep.summaries.items()}
    result["summary"] = _summary_rows(rep.summaries, done, batch)
    return rep.path


def _summary_rows(summaries: dict, done, batch) -> list[list]:
    """(rig, mode, recorded dynamic %, batch dynamic %, total %, resonant %, paper %,
    wall s) of each run: the paper's measure (the three segments together over
    the window, % of the uncontrolled run) and the total / resonant RMS."""
    rows = []
    for rig_name, r in done:
        m = summaries.get(rig_name, {}).get("modes", {}).get(r.mode)
        if m is None:
            continue
        b = batch.get(rig_name, {}).get("modes", {}).get(r.mode, {})
        rows.append([rig_name, r.mode, m["dynamic_percent_of_off"],
                     b.get("dynamic_percent_of_off"), m["total_percent_of_off"],
                     m.get("resonant_percent_of_off"), m.get("paper_percent_of_off"),
                     f"{r.wall_s:.1f}"])
    for rig_name, b in batch.items():
        lim = b.get("modes", {}).get("limit")
        if lim is not None:
            rows.append([rig_name, "limit (batch only)", None, lim["dynamic_percent_of_off"],
                         lim["total_percent_of_off"], lim.get("resonant_percent_of_off"),
                         None, None])
    return rows
