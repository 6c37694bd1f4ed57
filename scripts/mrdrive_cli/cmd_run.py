"""`mrdrive run`: the main job, the paper's experiment matrix on the node graph.

Checks its input first (rig, duration, output folder, ROS domain: bad input
is one line and exit code 2 before anything starts), builds if needed, then
for each rig (nominal, reverse, or a rig file) and mode (off, passive,
semi-active) starts the installed executables with the project's supervisor
(no launch files), records the run to its own MCAP under
``runs/<timestamp>/``, and finally writes ``report.md`` there, with the
batch core's numbers for the same configuration next to the recorded ones.

Every invocation runs its nodes on a ROS domain of its own: a free one
claimed from MRDRIVE_RUN_DOMAINS (default 50-99, ``domains.claim_domain``)
or ``--domain N``; so two runs on one machine never see each other's nodes.
``--jobs`` graphs run at the same time (default 2, one per core of the
2-core target machine), each on a domain of its own; ``--domain N`` runs
them one after the other on N.  Before the first graph starts, the caches
the nodes start from (plant kernels and line, FRF tables, passive optimum:
``mrdrive_core.experiments.warm``, run as ``python -m mrdrive_cli.warm``) are filled once.
After Ctrl-C it lists the runs it finished and the `report` command that
builds the report from them.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from mrdrive_cli import checks
from mrdrive_cli.domains import MAX_DOMAIN_ID
from mrdrive_cli.output import emit_json, print_table

HELP = ("the main job: emulate the rig end to end (nominal/reverse x off/passive/"
        "semi-active/feedback), record every run to MCAP and write the report")

RIGS = ("nominal", "reverse")
MODES = ("off", "passive", "semi-active", "feedback")
#: every mode a run can have (feedback: docs/control.md section 9)
ALL_MODES = MODES
ROOT = Path(__file__).resolve().parents[2]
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
    p.add_argument("--domain", type=checks.integer(0, MAX_DOMAIN_ID), default=None,
                   help=f"ROS domain id of the run's nodes, 0 to {MAX_DOMAIN_ID} (default: a "
                        "free one claimed from MRDRIVE_RUN_DOMAINS, 50-99); refused when "
                        "another mrdrive process on this machine holds it")
    p.add_argument("--limit", action="store_true",
                   help="compute the offline limit (the best open-loop k(t), `mrdrive "
                        "limit`) for the report if it is not in the cache: 1.5-3 min "
                        "per rig on 2 cores the first time (default: shown when cached)")
    p.add_argument("--jobs", type=checks.integer(1, 8), default=2,
                   help="graphs running at the same time, each on a ROS domain of its own "
                        "(default 2; 1 with --domain)")
    p.add_argument("--no-report", action="store_true", help="record only")
    p.add_argument("--no-build", action="store_true", help="skip scripts/setup")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout at the end")


def _err(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


class Progress:
    """Status lines on stderr: per run its index i/n, its own and the
    overall percentage (runs may overlap)."""

    def __init__(self, n: int):
        self.n, self.i = n, 0
        self.frac: dict[str, float] = {}
        self.index: dict[str, int] = {}
        self.lock = threading.Lock()

    def start(self, name: str) -> int:
        with self.lock:
            self.i += 1
            self.index[name], self.frac[name] = self.i, 0.0
        _err(f"[{self.index[name]}/{self.n}] {name}: starting the graph")
        return self.index[name]

    def tag(self, name: str) -> str:
        return f"[{self.index.get(name, self.i)}/{self.n}]"

    def of(self, name: str, stop: threading.Event):
        """The ``progress`` callback of run ``name``: prints each 10 %;
        raises KeyboardInterrupt once ``stop`` is set (run_graph then stops
        its nodes)."""
        last = [-1]

        def cb(frac: float) -> None:
            if stop.is_set():
                raise KeyboardInterrupt
            pct = int(100 * frac)
            if pct // 10 != last[0] // 10:
                last[0] = pct
                with self.lock:
                    self.frac[name] = frac
                    overall = 100 * sum(self.frac.values()) / self.n
                _err(f"{self.tag(name)} {name}: {pct:3d} %   (overall {overall:5.1f} %)")
        return cb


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


def _interrupt(signum, frame):
    raise KeyboardInterrupt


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
    out = Path(args.out) if args.out else ROOT / "runs" / datetime.now().strftime("%Y%m%d-%H%M%S")
    checks.writable_dir(out, "--out")
    return rigs, out


def claim(args):
    """The run's ROS domain: ``--domain N`` or a free one of MRDRIVE_RUN_DOMAINS."""
    from mrdrive_cli.domains import claim_domain, run_range

    if args.domain is not None:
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
    from mrdrive_cli.graph import RunFailed, run_graph

    # Ctrl-C and SIGTERM stop the graph cleanly, even where the shell started
    # this process with SIGINT ignored (a background job)
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)

    rigs, out = check(args)
    domain = claim(args)
    if not args.no_build and not os.environ.get("MRDRIVE_SETUP_DONE"):
        # (scripts/mrdrive sets MRDRIVE_SETUP_DONE when it has just run it)
        rc = subprocess.run([str(ROOT / "scripts" / "setup")]).returncode
        if rc != 0:
            domain.close()
            _err(f"mrdrive run: scripts/setup failed (exit code {rc}); its output is above")
            return rc
    modes = args.mode
    out.mkdir(parents=True, exist_ok=True)
    prog = Progress(len(rigs) * len(modes))
    matrix = [(r, mode) for r in rigs for mode in modes]
    order = {f"{r.name}_{m}": i for i, (r, m) in enumerate(matrix)}
    done, failed = [], []      # (rig name, GraphRun), (name, reason)
    running: set[str] = set()
    stop = threading.Event()
    domains = [domain] + (_extra_domains(args.jobs - 1, len(matrix))
                          if args.domain is None else [])
    more = (f" (and {', '.join(str(d.domain_id) for d in domains[1:])}: "
            f"{len(domains)} graphs at a time)" if len(domains) > 1 else "")
    _err(f"mrdrive run: {len(rigs) * len(modes)} run(s) of {args.duration:g} s "
         f"({args.time_mode}, {args.model}) on ROS domain {domain.domain_id}{more} -> {out}")
    t0 = time.monotonic()
    _warm_caches(rigs, args.model)
    free = list(domains)

    def one(r, mode, dom):
        name = f"{r.name}_{mode}"
        prog.start(name)
        return run_graph(r.ref, mode, args.duration, out, time_mode=args.time_mode,
                         model=args.model, domain_id=dom.domain_id, name=name,
                         rig_name=r.name, progress=prog.of(name, stop),
                         control_period_s=CONTROL_PERIOD_S)
    pool = ThreadPoolExecutor(max_workers=len(domains))
    try:
        pending, todo = {}, list(matrix)
        try:
            while todo or pending:
                while todo and free:
                    r, mode = todo.pop(0)
                    dom = free.pop(0)
                    running.add(f"{r.name}_{mode}")
                    pending[pool.submit(one, r, mode, dom)] = (r, mode, dom)
                finished, _ = wait(list(pending), timeout=0.2, return_when=FIRST_COMPLETED)
                for fut in finished:
                    r, mode, dom = pending.pop(fut)
                    free.append(dom)
                    name = f"{r.name}_{mode}"
                    try:
                        g = fut.result()
                    except RunFailed as exc:
                        running.discard(name)
                        _err(f"{prog.tag(name)} {name}: FAILED: {exc}")
                        failed.append((name, str(exc).splitlines()[0]))
                        continue
                    done.append((r.name, g))     # first: a Ctrl-C from here on keeps it
                    running.discard(name)
                    _err(f"{prog.tag(name)} {name}: done in {g.wall_s:.1f} s -> {g.mcap.name}")
        except BaseException:                 # Ctrl-C (or a bug): stop every graph
            stop.set()                        # the running graphs stop their nodes
            for fut in list(pending):
                try:
                    fut.result()
                except BaseException:
                    pass
            raise
        finally:
            pool.shutdown(wait=True)
            for d in domains[1:]:
                d.close()
        done.sort(key=lambda rg: order[f"{rg[0]}_{rg[1].mode}"])
        domain.close()
        result = {"out": str(out), "domain_id": domain.domain_id,
                  "runs": [{"rig": rn, "mode": g.mode, "mcap": str(g.mcap),
                            "wall_s": g.wall_s} for rn, g in done],
                  "failed": [{"run": n, "reason": why} for n, why in failed]}
        report = None
        if done and not args.no_report:
            report = _report(rigs, done, out, args, result)
    except KeyboardInterrupt:        # while running, or while building the report
        current = ", ".join(sorted(running, key=order.get)) or None
        done.sort(key=lambda rg: order[f"{rg[0]}_{rg[1].mode}"])
        _err(interrupted_message([(f"{rn}_{g.mode}", g) for rn, g in done], prog.n,
                                 current, out))
        return 130
    finally:
        domain.close()
    if args.json:
        emit_json(result)
    else:
        rows = result.get("summary") or [[rn, g.mode, "-", "-", "-", "-", "-",
                                          f"{g.wall_s:.1f}"] for rn, g in done]
        print_table(["rig", "mode", "dynamic RMS % of off", "batch core", "total RMS %",
                     "resonant RMS %", "paper %", "wall [s]"], rows,
                    title=f"mrdrive run: {len(done)} run(s) in "
                          f"{time.monotonic() - t0:.0f} s; the paper's measure (RMS of the "
                          "dynamic torques of the three segments, window 0-1 s); report: "
                          f"{report or '-'}")
        for n, why in failed:
            print(f"FAILED {n}: {why}")
    return 1 if failed else 0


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
    from mrdrive_cli.domains import claim_domain, run_range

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
    from mrdrive_core.experiments.report import build_report

    rep = build_report([g.mcap for _, g in done], out, batch=batch,
                       runs_info=[[f"{rn}/{g.mode}", f"{g.wall_s:.1f}"] for rn, g in done])
    result["report"] = str(rep.path)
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
                         None, "-"])
    return rows
