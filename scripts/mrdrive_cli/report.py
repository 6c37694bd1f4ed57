"""The main job's report: tables and Fig. 3-9-like figures from recordings.

Everything measured comes from the MCAP files (so a replayed log, or one from
the real rig, gets the same report); model tables (natural frequencies, the
motor's figures, FRFs) come from the ROS-free cores for the recorded rig.
The RMS measure is the batch core's (``closed_loop.summarise``) applied to
the recorded histories, so the report and ``mrdrive compare`` agree for the
same configuration; a batch column shows that side by side when given.
"""
from __future__ import annotations

import math
import sys
import tempfile
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from mrdrive_cli.control_plots import pyplot, save

MODES = ("off", "passive", "semi-active")


def _log(msg: str) -> None:
    print(f"report: {msg}", file=sys.stderr, flush=True)


def rig_of(log):
    """The Rig a recording was made with (bundled name, else its YAML copy)."""
    from mrdrive_sim.core import rig as rigmod

    import yaml

    meta = log.metadata
    name = meta.get("rig_name", "")
    if name in rigmod.rig_names():
        return rigmod.load_rig(name)
    if meta.get("rig_merged_yaml"):
        return rigmod.rig_from_dict(yaml.safe_load(meta["rig_merged_yaml"]),
                                    source=meta.get("rig_file", log.path),
                                    text=meta.get("rig_yaml"))
    text = meta.get("rig_yaml")
    if not text:
        raise ValueError(f"{log.path}: no rig in the recording's metadata")
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "recorded_rig.yaml"
        f.write_text(text.split("\n---\n")[0])
        return rigmod.load_rig(f)


def as_simresult(log, rig):
    """A ``plant.SimResult`` holding a recording's histories (for the batch metrics)."""
    from mrdrive_sim.core import hybrid, plant

    omega = hybrid.build(rig).natural_frequencies(200.0)
    f1 = float(omega[omega > 1e-6][0]) / (2 * math.pi)
    n = len(log.t)
    k_cmd = np.zeros_like(log.k_effective)
    if len(log.command_k) and log.command_k.shape[1] == k_cmd.shape[1]:
        idx = np.clip(np.searchsorted(log.command_state_t, log.t, side="right") - 1, 0, None)
        k_cmd = log.command_k[np.minimum(idx, len(log.command_k) - 1)]
    return plant.SimResult(
        t=log.t - log.t[0], sensor_names=log.sensor_names, sensor_speeds=log.sensor_speeds,
        damper_names=log.damper_names, ring_speeds=log.ring_speeds,
        segment_names=log.segment_names, segment_torques=log.segment_torques,
        motor_torque=log.motor_torque, motor_currents=np.zeros((n, 2)),
        retarding_torque=log.retarding_torque, damper_torques=log.damper_torques,
        k_effective=log.k_effective, k_command=k_cmd, quasi_static_cutoff_hz=0.25 * f1,
        settings={"source": log.path}, energy={})


def _md_table(headers, rows) -> list[str]:
    def fmt(v):
        if isinstance(v, float):
            return "-" if not math.isfinite(v) else f"{v:.4g}"
        return "-" if v is None else str(v)

    out = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    out += ["| " + " | ".join(fmt(v) for v in r) + " |" for r in rows]
    return out + [""]


def _rms_section(rig_name, summary, batch) -> list[str]:
    lines = [f"### Rig `{rig_name}`", "",
             f"RMS over the {summary['duration_s']:.3g} s run of the elastic torque "
             "(`all` = the three segments together) as % of the uncontrolled run; the "
             "same for its dynamic part T − T_qs (T_qs: low-pass at f1/4) and for its "
             "resonant part (the line's static response to the instantaneous loads "
             "removed, docs/control.md §7); the peak |T|/Mn of the recorded (1 kHz) "
             "samples. The paper's percentages are of its 'dynamic torques'." + (" `batch %` is `mrdrive compare` (ROS-free core) "
                                    "for the same configuration." if batch else ""), ""]
    headers = ["mode", "segment", "RMS % of off", "dyn. RMS % of off",
               "resonant RMS % of off", "peak |T|/Mn", "paper %"] + (
                   ["batch RMS %", "batch peak |T|/Mn"] if batch else [])
    rows = []
    for mode, m in summary["modes"].items():
        b = batch["modes"].get(mode) if batch else None
        rows.append([mode, "all", m["rms_percent_of_off"], m["rms_dynamic_percent_of_off"],
                     m.get("rms_resonant_percent_of_off"), None, m.get("paper_percent_of_off")]
                    + ([b["rms_percent_of_off"] if b else None, None] if batch else []))
        for seg, s in m["segments"].items():
            bs = b["segments"][seg] if b else None
            rows.append([mode, seg, s["rms_percent_of_off"], s["rms_dynamic_percent_of_off"],
                         s.get("rms_resonant_percent_of_off"), s["peak_over_mn"], None]
                        + ([bs["rms_percent_of_off"] if bs else None,
                            bs["peak_over_mn"] if bs else None] if batch else []))
    return lines + _md_table(headers, rows)


def _fig_torques(d, rig_name, mn, sims, fig_no):
    plt = pyplot()
    off, ctl = sims.get("off"), sims.get("semi-active")
    ref = off or ctl
    n = len(ref.segment_names)
    fig, axes = plt.subplots(n, 1, figsize=(9, 2.5 * n), sharex=True)
    for i, ax in enumerate(np.atleast_1d(axes)):
        if off is not None:
            ax.plot(off.t, off.segment_torques[:, i] / mn, color="black", lw=0.6,
                    label="uncontrolled (k = 0)")
        if ctl is not None:
            ax.plot(ctl.t, ctl.segment_torques[:, i] / mn, color="0.6", lw=0.6,
                    label="semi-active (eq. 9)")
        ax.set_ylabel(f"T / Mn [-]\n{ref.segment_names[i]}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    np.atleast_1d(axes)[-1].set_xlabel("time t [s]")
    fig.suptitle(f"Fig. {fig_no}-like: elastic torques of the named segments, rig {rig_name}")
    path = d / f"fig{fig_no}_torques_{rig_name}.png"
    save(fig, path)
    return path


def _fig_drive_torques(d, sims_by_rig, mn):
    plt = pyplot()
    fig, axes = plt.subplots(len(sims_by_rig), 1, figsize=(9, 3 * len(sims_by_rig)),
                             squeeze=False)
    for ax, (rig_name, sims) in zip(axes[:, 0], sims_by_rig.items()):
        r = sims.get("off") or next(iter(sims.values()))
        ax.plot(r.t, r.motor_torque / mn, color="black", lw=0.6, label="motor torque T_e")
        ax.plot(r.t, r.retarding_torque / mn, color="0.6", lw=0.6, label="retarding torque M_r")
        ax.set_ylabel("torque / Mn [-]")
        ax.set_title(f"rig {rig_name} (uncontrolled run)", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time t [s]")
    fig.suptitle("Fig. 4-like: driving and retarding torques during the start-up")
    path = d / "fig4_drive_torques.png"
    save(fig, path)
    return path


def _fig_k(d, sims_by_rig):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for (rig_name, sims), color in zip(sims_by_rig.items(), ("black", "0.6")):
        r = sims.get("semi-active")
        if r is None:
            continue
        for j, name in enumerate(r.damper_names):
            ax.plot(r.t, r.k_effective[:, j], color=color, lw=0.9,
                    ls="-" if j == 0 else "--", label=f"{rig_name}: {name}")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("damping coefficient k [N m s/rad]")
    ax.set_title("Fig. 6-like: semi-active damping coefficients k_j(t) in effect "
                 "(nominal black, reverse grey)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    path = d / "fig6_k.png"
    save(fig, path)
    return path


def _fig_frf(d, rig, setup):
    from mrdrive_controller.core import frf

    plt = pyplot()
    m = setup.model
    band = m.freq_hz <= 300.0
    f = m.freq_hz[band]
    ks = [0.0, float(setup.k_min.min()), 0.3, 1.0, float(setup.k_max.max())]
    paths = []
    for s, title, fig_no in (("e", "excited by the electric motor", 7),
                             ("r", "excited by the power receiver", 8)):
        fig, ax = plt.subplots(figsize=(8, 4))
        for k in ks:
            ax.semilogy(f, frf.frf(m, np.full(m.n_dampers, k), s)[band], lw=1.0,
                        label=f"k = {k:g} N m s/rad")
        ax.semilogy(f, frf.frf(m, setup.passive.k, s)[band], lw=2.0, color="black",
                    label=f"k0 (eq. 10) = {np.round(setup.passive.k, 3).tolist()}")
        ax.set_xlabel("frequency f [Hz]")
        ax.set_ylabel(f"FRF_{s}(f, k) [N m / N m]")
        ax.set_title(f"Fig. {fig_no}-like: FRF {title}, rig {rig.name}", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        path = d / f"fig{fig_no}_frf_{s}_{rig.name}.png"
        save(fig, path)
        paths.append(path)
    return paths


@dataclass(frozen=True)
class Report:
    """Where the report was written and the RMS summaries it shows
    ({rig: ``closed_loop.summarise`` dict}, rigs with an uncontrolled run)."""

    path: Path
    summaries: dict


def build_report(mcaps, out_dir, batch: dict | None = None, runs_info=None) -> Report:
    """Write ``report.md`` and its figures into ``out_dir``.

    mcaps : recordings (any number of rigs and modes; one run per rig+mode).
    batch : optional {rig: compare summary} of the batch core for the same
        configuration, shown side by side.
    runs_info : optional rows (run, wall time [s]) of the main job.
    """
    from mrdrive_controller.core import closed_loop
    from mrdrive_sim.core import motor
    from mrdrive_sim.core.runlog import read_run

    from mrdrive_cli import cmd_eigen, cmd_fatigue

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
            raise ValueError(f"two recordings of rig {rig.name}, mode {mode}")
        sims.setdefault(rig.name, {})[mode] = as_simresult(log, rig)
    _log(f"{len(logs)} recordings: " + ", ".join(f"{r}/{m}" for r in sims for m in sims[r]))
    md = ["# mrdrive report", "",
          f"Generated {datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')} from "
          f"{len(logs)} MCAP recording(s). Units SI; torques normalised by the rated "
          "torque Mn. Paper: Szolc et al., MR rotary dampers on a laboratory drive train.",
          "", "## Runs", ""]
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
        eig = cmd_eigen.analyse(rig)
        hz = list(zip(eig["hybrid_hz"], eig["fem_hz"]))[:6]
        md += [f"Rig `{name}`: total inertia of the line {eig['total_inertia_kgm2']:.4f} "
               f"kg m² (paper 0.215); FEM with {eig['fem_elements']} elements.", ""]
        md += _md_table(["mode", "hybrid [Hz]", "FEM [Hz]", "difference [%]", "paper [Hz]"],
                        [[i + 1, h, f, 100 * (f - h) / h,
                          {0: 42.6, 2: 296.4}.get(i, None)] for i, (h, f) in enumerate(hz)])
    first = next(iter(rigs.values()))
    fig3 = fig_dir / f"fig3_eigenfunctions_{first.name}.png"
    cmd_eigen.plot(first, str(fig3))
    md += [f"![Fig. 3-like eigenfunctions](figures/{fig3.name})", "",
           "Fig. 3-like: the first three eigenfunctions Θ_m(x) along the shaft with the "
           "element layout; mode 1 is large at motor and tool, mode 2 has its largest "
           "gradient between the dampers, mode 3 moves the tool and hardly the motor.", ""]

    md += ["## Motor figures (two-axis induction motor, eq. 11)", ""]
    figs = motor.figures()
    md += _md_table(["figure", "target", "obtained", "tolerance (±)", "pass"],
                    [[c["name"], c["target"], c["obtained"], c["tolerance"],
                      "yes" if c["pass"] else "no"] for c in motor.compare(figs)])

    mn = float(first.rated_torque_nm)
    fig4 = _fig_drive_torques(fig_dir, sims, mn)
    md += [f"![Fig. 4-like](figures/{fig4.name})", "",
           "Fig. 4-like: motor torque T_e (black) and retarding torque M_r (grey) over Mn "
           "as recorded in the uncontrolled runs.", ""]

    md += ["## Vibration reduction (RMS of the elastic torque)", ""]
    summaries = {}
    for name, by_mode in sims.items():
        rig = rigs[name]
        if "off" not in by_mode:
            md += [f"Rig `{name}`: no uncontrolled run recorded, no reduction computed.", ""]
            continue
        summaries[name] = closed_loop.summarise(rig, by_mode)
        md += _rms_section(name, summaries[name], (batch or {}).get(name))
        fig_no = 9 if getattr(rig, "layout", "") == "reverse" else 5
        p = _fig_torques(fig_dir, name, float(rig.rated_torque_nm), by_mode, fig_no)
        md += [f"![Fig. {fig_no}-like](figures/{p.name})", "",
               f"Fig. {fig_no}-like: elastic torques over Mn, uncontrolled (black) and "
               "semi-active (grey).", ""]
    p = _fig_k(fig_dir, sims)
    md += [f"![Fig. 6-like](figures/{p.name})", "",
           "Fig. 6-like: damping coefficients in effect during the semi-active runs.", ""]

    md += ["## Frequency response functions", ""]
    for name, rig in rigs.items():
        setup = closed_loop.control_setup(rig)
        for p in _fig_frf(fig_dir, rig, setup):
            md += [f"![{p.stem}](figures/{p.name})", ""]
        md += [f"Rig `{name}`: passive optimum (eq. 10) k0 = "
               f"{np.round(setup.passive.k, 4).tolist()} N m s/rad.", ""]

    fat, fat_figs = [], []
    for name, by_mode in sims.items():
        if "off" not in by_mode:
            continue
        rig = rigs[name]
        # the 1 kHz records are band-limit upsampled before rainflow counting
        runs = [cmd_fatigue.upsample_run(cmd_fatigue.Run(
            mode, r.t, r.segment_names, r.segment_torques,
            cmd_fatigue._motor_speed(r.sensor_names, r.sensor_speeds),
            f"{name}/{mode} recording"), None) for mode, r in by_mode.items()]
        damage, table, sn = cmd_fatigue.analyse(rig, runs)
        fat.append(cmd_fatigue.rig_result(rig, runs, damage, table, sn, 1.0))
        fat_figs.append(cmd_fatigue.plot_damage(name, damage, sn, fig_dir))
    if fat:
        md += [cmd_fatigue.markdown_section(fat), ""]
        md += [f"![{Path(p).stem}](figures/{Path(p).name})" for p in fat_figs] + [""]
    path = out_dir / "report.md"
    path.write_text("\n".join(md) + "\n")
    _log(f"wrote {path}")
    return Report(path, summaries)
