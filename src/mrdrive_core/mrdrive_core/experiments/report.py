"""The main job's report: tables and Fig. 3-9-like figures from recordings.

Everything measured comes from the MCAP files (so a replayed log, or one from
the real rig, gets the same report); model tables (natural frequencies, the
motor's figures, FRFs) come from the ROS-free cores for the recorded rig.
The RMS measure is the batch core's (``closed_loop.summarise``) applied to
the recorded histories, so the report and ``mrdrive compare`` agree for the
same configuration; a batch column shows that side by side when given.
"""
from __future__ import annotations

import hashlib
import math
import sys
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..analysis.eigen import analyse as eigen_analyse
from ..analysis.eigen import first_elastic_hz
from ..analysis.measures import WINDOW_S
from ..control.controllers import control_setup
from ..io.channels import Trace, absent
from ..io.coverage import coverage_of_run
from ..io.runlog import read_run, rig_of
from ..plant import load, motor
from . import fatigue as fatigue_runs
from . import figures
from .identification import motor as motor_figures
from ..control.registry import PAPER_MODES as MODES
from .closed_loop import summarise


def _log(msg: str) -> None:
    print(f"report: {msg}", file=sys.stderr, flush=True)


def run_trace(log, rig) -> Trace:
    """A recording's states as a run-relative Trace (t from 0) with the
    rig's quasi-static cut-off (f1/4), the input of the batch metrics."""
    data = log.data.copy()
    if len(data):
        data[:, 0] -= data[0, 0]
    settings = dict(log.settings, quasi_static_cutoff_hz=0.25 * first_elastic_hz(rig))
    return Trace(log.schema, data, settings)


def log_gaps(trace, rig) -> dict:
    """{figure: why this log cannot give it} for the fields a recording does
    not carry (a rig's log, real sensing: ``model.sensing``; the fields it
    does not measure are empty, docs/topic-contract.md).  Keys:
    "paper_measure" (the rig's named segments' torques), "resonant" (needs
    T_e and M_r), "drive_torques" (Fig. 4), "k_effective" (Fig. 6),
    "fatigue" (the named segments' torques).  Empty for a full log."""
    out = {}
    names = list(trace.segment_names)
    T = np.asarray(trace.segment_torques, dtype=float)
    lacking = [g.name for g in rig.segments
               if g.name not in names or np.isnan(T[:, names.index(g.name)]).all()]
    if lacking:
        why = (f"the log has no torque of the segment(s) {', '.join(lacking)} (its "
               f"segment torques are {', '.join(names) or 'none'}: a rig measures its "
               "torque meters only)")
        out["paper_measure"] = why
        out["fatigue"] = why
    drive = [c for c in ("motor_torque", "retarding_torque") if absent(trace, c)]
    if drive:
        out["drive_torques"] = f"{' and '.join(drive)} not measured (NaN in the log)"
        out["resonant"] = ("the static response needs the motor and retarding torques, "
                           "not measured")
    if absent(trace, "k_effective"):
        out["k_effective"] = "k_effective not measured (empty in the log)"
    return out


def _gaps_section(name: str, gaps: dict) -> list[str]:
    if not gaps:
        return []
    what = {"paper_measure": "the paper's measure over the named segments",
            "resonant": "the resonant RMS", "drive_torques": "Fig. 4 (drive torques)",
            "k_effective": "Fig. 6 (k in effect)", "fatigue": "the fatigue analysis"}
    return ([f"Rig `{name}`: what its recordings cannot give (fields not measured; the "
             "rest is computed):", ""]
            + _md_table(["figure", "why not"], [[what.get(k, k), v] for k, v in gaps.items()]))


def _md_table(headers, rows) -> list[str]:
    def fmt(v):
        if isinstance(v, float):
            return "-" if not math.isfinite(v) else f"{v:.4g}"
        return "-" if v is None else str(v)

    out = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    out += ["| " + " | ".join(fmt(v) for v in r) + " |" for r in rows]
    return out + [""]


def _rms_section(rig_name, summary, batch, gaps=None, rig=None) -> list[str]:
    w = summary["window_s"]
    gaps = gaps or {}
    meters = ([f"**Not the paper's segments:** {gaps['paper_measure']}. The measure below "
               "is the same RMS over the recorded torque meters; the named segments' rows "
               "are \u2013 (not measured). It is not comparable with the paper's value.", ""]
              if "paper_measure" in gaps else [])
    lines = [f"### Rig `{rig_name}`", ""] + meters + [
             "The paper's measure: RMS of the dynamic elastic torques T − T_qs (T_qs: "
             "zero-phase low-pass at f1/4 computed on the window only) of the three "
             f"segments together (`all`) over the window {w[0]:g}–{w[1]:.3g} s from "
             f"switch-on (run {summary['duration_s']:.3g} s), as % of the uncontrolled run "
             "(docs/identification.md); beside it the total RMS and the resonant RMS (the "
             "line's static response to the instantaneous loads removed) over the same "
             "window, and the peaks of |T − T_qs| and |T| over Mn of the recorded (1 kHz) "
             "samples." + (" `batch` is the ROS-free core's compare (`mrdrive compare`'s "
                            "runs) for the same configuration, recorded like the graph at "
                            "1 kHz: its peaks are maxima of those samples, so they can be "
                            "below the peaks `mrdrive compare` prints from its 2 kHz samples."
                            if batch else ""), ""]
    if "paper_measure" in gaps:
        summary = {**summary, "modes": {m: {**v, "paper_percent_of_off": None}
                                        for m, v in summary["modes"].items()}}
    headers = ["mode", "segment", "dynamic RMS % of off", "total RMS %", "resonant RMS %",
               "dyn. peak/Mn", "peak |T|/Mn", "paper %"] + (
                   ["batch dynamic %", "batch dyn. peak/Mn (1 kHz)"] if batch else [])
    rows = []
    for mode, m in summary["modes"].items():
        b = batch["modes"].get(mode) if batch else None
        rows.append([mode, "all", m["dynamic_percent_of_off"], m["total_percent_of_off"],
                     m.get("resonant_percent_of_off"), None, None,
                     m.get("paper_percent_of_off")]
                    + ([b["dynamic_percent_of_off"] if b else None, None] if batch else []))
        for seg, s in m["segments"].items():
            bs = b["segments"][seg] if b else None
            rows.append([mode, seg, s["dynamic_percent_of_off"], s["total_percent_of_off"],
                         s.get("resonant_percent_of_off"), s["peak_dynamic_over_mn"],
                         s["peak_over_mn"], None]
                        + ([bs["dynamic_percent_of_off"] if bs else None,
                            bs["peak_dynamic_over_mn"] if bs else None] if batch else []))
        if "paper_measure" in gaps and rig is not None:
            for g in rig.segments:
                if g.name not in m["segments"]:
                    rows.append([mode, f"{g.name} (not measured)"] + [None] * 6
                                + ([None, None] if batch else []))
    for mode, b in (batch or {}).get("modes", {}).items():
        if mode in summary["modes"]:
            continue  # batch-only modes (the offline limit): no recording
        rows.append([f"{mode} (batch only)", "all"] + [None] * 6
                    + [b["dynamic_percent_of_off"], None])
        for seg, bs in b["segments"].items():
            rows.append([f"{mode} (batch only)", seg] + [None] * 6
                        + [bs["dynamic_percent_of_off"], bs["peak_dynamic_over_mn"]])
    if batch and "limit" in batch.get("modes", {}):
        lim = batch.get("limit", {})
        lines_lim = [f"`limit` is the offline optimum of the open-loop k(t) through the same "
                     f"plant ({lim.get('intervals', '?')} intervals of "
                     f"{1e3 * lim.get('interval_s', float('nan')):.3g} ms, docs/limit.md): "
                     "no causal law with these dampers can beat it. It is not a recorded run.",
                     ""]
    else:
        lines_lim = []
    return lines + _md_table(headers, rows) + lines_lim


class DuplicateRun(ValueError):
    """Two recordings of one rig and mode given to one report."""


def _spans(by_mode: dict) -> dict:
    """{mode: recorded span [s]} of {mode: Trace}."""
    return {mode: float(r.t[-1] - r.t[0]) if len(r.t) else 0.0 for mode, r in by_mode.items()}


def _window_end(by_mode: dict) -> float:
    """The end of the window every recording of a rig is scored on [s]: the
    measure's (``WINDOW_S``), or where the shortest recording ends."""
    return min(WINDOW_S, min(_spans(by_mode).values()))


def _durations_warning(name: str, by_mode: dict) -> str | None:
    """A warning when the recordings of rig ``name`` ({mode: Trace}) last
    differently (by more than one state period); all of them are then scored
    on the window that the shortest holds (:func:`_window_end`)."""
    spans = _spans(by_mode)
    periods = [float(np.median(np.diff(r.t))) for r in by_mode.values() if len(r.t) > 1]
    tol = 1.5 * max(periods, default=0.0) + 1e-9
    if max(spans.values()) - min(spans.values()) <= tol:
        return None
    shortest = min(spans, key=spans.get)
    return (f"rig {name}: its recordings last differently ("
            + ", ".join(f"{m} {s:.3g} s" for m, s in spans.items())
            + f"); all of them are scored on the window 0–{_window_end(by_mode):.3g} s"
            + (f", where {shortest} ends" if spans[shortest] < WINDOW_S else ""))


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _version(dist: str) -> str:
    """The installed version of distribution ``dist`` (read from its metadata,
    nothing imported), or "-"."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return "-"


def provenance_rows(logs, rigs: dict, given: dict | None) -> list[list]:
    """(what, value) rows of the report's provenance: ``given`` first (the
    caller's command line, git commit, ...), then the ROS domain(s) the
    recordings were made on, each rig file's sha256, the numpy and rclpy
    versions of this process's environment."""
    rows = [[k, v] for k, v in (given or {}).items()]
    domains = sorted({str(log.metadata.get("ros_domain_id", "-")) for log in logs})
    rows.append(["ROS domain (from the recordings)", ", ".join(domains)])
    for name, rig in rigs.items():
        text = getattr(rig, "text", "") or ""
        rows.append([f"rig `{name}` file sha256", _sha256(text) if text else "-"])
    rows.append(["numpy", np.__version__])
    rows.append(["rclpy", _version("rclpy")])
    return rows


@dataclass(frozen=True)
class Report:
    """Where the report was written and the RMS summaries it shows
    ({rig: ``closed_loop.summarise`` dict}, rigs with an uncontrolled run)."""

    path: Path
    summaries: dict


def build_report(mcaps, out_dir, batch: dict | None = None, runs_info=None,
                 provenance: dict | None = None) -> Report:
    """Write ``report.md`` and its figures into ``out_dir``.

    mcaps : recordings (any number of rigs and modes; one run per rig+mode;
        DuplicateRun otherwise).
    batch : optional {rig: compare summary} of the batch core for the same
        configuration, shown side by side.
    runs_info : optional rows (run, wall time [s]) of the main job.
    provenance : optional {what: value} the caller knows (command line, git
        commit), recorded first in the report's provenance table
        (:func:`provenance_rows`).
    """
    out_dir = Path(out_dir)
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    logs = [read_run(p) for p in mcaps]
    rigs, sims = {}, {}
    for log in logs:
        rig = rig_of(log)
        rigs.setdefault(rig.name, rig)
        mode = log.mode
        if mode in sims.get(rig.name, {}):
            raise DuplicateRun(f"two recordings of rig {rig.name}, mode {mode}")
        sims.setdefault(rig.name, {})[mode] = run_trace(log, rig)
    _log(f"{len(logs)} recordings: " + ", ".join(f"{r}/{m}" for r in sims for m in sims[r]))
    incomplete = [w for w in (coverage_of_run(log).warning() for log in logs) if w]
    for w in incomplete:
        _log(f"WARNING: {w}")
    uneven = [w for w in (_durations_warning(n, by) for n, by in sims.items()) if w]
    for w in uneven:
        _log(f"WARNING: {w}")
    md = ["# mrdrive report", "",
          f"Generated {datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')} from "
          f"{len(logs)} MCAP recording(s). Units SI; torques normalised by the rated "
          "torque Mn. Paper: Szolc et al., MR rotary dampers on a laboratory drive train.",
          ""]
    if incomplete:
        md += ["> **Warning: incomplete recordings.** Their numbers below cover only the "
               "part they hold:", ">"] + [f"> - {w}" for w in incomplete] + [""]
    if uneven:
        md += ["> **Warning: recordings of different durations.**", ">"] + [
            f"> - {w}" for w in uneven] + [""]
    md += ["## Provenance", ""]
    md += _md_table(["what", "value"], provenance_rows(logs, rigs, provenance))
    md += ["## Runs", ""]
    rows = []
    for log in logs:
        meta = log.metadata
        rows.append([Path(log.path).name, rig_of(log).name, log.mode,
                     meta.get("time_mode", "-"), f"{log.t[-1] - log.t[0]:.3f}", len(log.t),
                     len(log.command_k), meta.get("software", "-")])
    md += _md_table(["file", "rig", "mode", "time mode", "duration [s]", "states",
                     "commands", "software"], rows)
    if runs_info:
        md += _md_table(["run", "wall time [s]"], runs_info)

    md += ["## Natural frequencies (hybrid model, eq. 3, vs FEM, eq. 5)", ""]
    for name, rig in rigs.items():
        eig = eigen_analyse(rig)
        hz = list(zip(eig["hybrid_hz"], eig["fem_hz"]))[:6]
        md += [f"Rig `{name}`: total inertia of the line {eig['total_inertia_kgm2']:.4f} "
               f"kg m² (paper 0.215); FEM with {eig['fem_elements']} elements.", ""]
        md += _md_table(["mode", "hybrid [Hz]", "FEM [Hz]", "difference [%]", "paper [Hz]"],
                        [[i + 1, h, f, 100 * (f - h) / h,
                          {0: 42.6, 2: 296.4}.get(i, None)] for i, (h, f) in enumerate(hz)])
    first = next(iter(rigs.values()))
    fig3 = fig_dir / f"fig3_eigenfunctions_{first.name}.png"
    figures.eigenfunctions(first, fig3)
    md += [f"![Fig. 3-like eigenfunctions](figures/{fig3.name})", "",
           "Fig. 3-like: the first three eigenfunctions Θ_m(x) along the shaft with the "
           "element layout; mode 1 is large at motor and tool, mode 2 has its largest "
           "gradient between the dampers, mode 3 moves the tool and hardly the motor.", ""]

    md += ["## Motor figures (two-axis induction motor, eq. 11)", ""]
    figs = motor_figures.figures(motor.MotorParams.from_rig(first),
                                 inertia=first.total_inertia_kgm2,
                                 load=load.LoadParams.from_rig(first))
    md += _md_table(["figure", "target", "obtained", "tolerance (±)", "pass"],
                    [[c["name"], c["target"], c["obtained"], c["tolerance"],
                      "yes" if c["pass"] else "no"] for c in motor_figures.compare(figs)])

    mn = float(first.rated_torque_nm)
    gaps = {}
    for name, by_mode in sims.items():
        for tr in by_mode.values():
            for k, v in log_gaps(tr, rigs[name]).items():
                gaps.setdefault(name, {}).setdefault(k, v)
    if any(gaps.values()):
        md += ["## What the recordings cannot give", ""]
        for name, g in gaps.items():
            md += _gaps_section(name, g)
    with_drive = {n: by for n, by in sims.items() if "drive_torques" not in gaps.get(n, {})}
    if with_drive:
        fig4 = figures.report_drive_torques(fig_dir, with_drive, mn)
        md += [f"![Fig. 4-like](figures/{fig4.name})", "",
               "Fig. 4-like: motor torque T_e (black) and retarding torque M_r (grey) over "
               "Mn as recorded in the uncontrolled runs.", ""]

    md += ["## Vibration reduction (the paper's measure: RMS of the dynamic torques)", ""]
    summaries = {}
    for name, by_mode in sims.items():
        rig = rigs[name]
        if "off" not in by_mode:
            md += [f"Rig `{name}`: no uncontrolled run recorded, no reduction computed.", ""]
            continue
        summaries[name] = summarise(rig, by_mode, t_end=_window_end(by_mode)).to_json()
        md += _rms_section(name, summaries[name], (batch or {}).get(name),
                           gaps.get(name), rig)
        fig_no = 9 if getattr(rig, "layout", "") == "reverse" else 5
        p = figures.report_torques(fig_dir, name, float(rig.rated_torque_nm), by_mode, fig_no)
        md += [f"![Fig. {fig_no}-like](figures/{p.name})", "",
               f"Fig. {fig_no}-like: elastic torques over Mn, uncontrolled (black) and "
               "semi-active (grey).", ""]
    with_k = {n: by for n, by in sims.items() if "k_effective" not in gaps.get(n, {})}
    if with_k:
        p = figures.report_k(fig_dir, with_k)
        md += [f"![Fig. 6-like](figures/{p.name})", "",
               "Fig. 6-like: damping coefficients in effect during the semi-active runs.", ""]

    md += ["## Frequency response functions", ""]
    for name, rig in rigs.items():
        setup = control_setup(rig)
        for p in figures.report_frfs(fig_dir, rig, setup):
            md += [f"![{p.stem}](figures/{p.name})", ""]
        md += [f"Rig `{name}`: passive optimum (eq. 10) k0 = "
               f"{np.round(setup.passive.k, 4).tolist()} N m s/rad.", ""]

    fat, fat_figs = [], []
    for name, by_mode in sims.items():
        if "off" not in by_mode:
            continue
        rig = rigs[name]
        if "fatigue" in gaps.get(name, {}):
            md += [f"Rig `{name}`: no fatigue analysis: {gaps[name]['fatigue']}.", ""]
            continue
        if not rig.fatigue:
            md += [f"Rig `{name}`: its rig file has no fatigue data; no fatigue analysis.", ""]
            continue
        # the 1 kHz records are band-limit upsampled before rainflow counting
        runs = [fatigue_runs.upsample_run(fatigue_runs.Run(mode, r, f"{name}/{mode} recording"),
                                          None) for mode, r in by_mode.items()]
        damage, table, sn = fatigue_runs.analyse(rig, runs)
        fat.append(fatigue_runs.rig_result(rig, runs, damage, table, sn, 1.0))
        fat_figs.append(figures.fatigue_damage(name, damage, sn, fig_dir))
    if fat:
        md += [fatigue_runs.markdown_section(fat), ""]
        md += [f"![{Path(p).stem}](figures/{Path(p).name})" for p in fat_figs] + [""]
    path = out_dir / "report.md"
    path.write_text("\n".join(md) + "\n")
    _log(f"wrote {path}")
    return Report(path, summaries)
