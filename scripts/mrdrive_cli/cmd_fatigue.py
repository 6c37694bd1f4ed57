"""`mrdrive fatigue`: Miner damage and lives of the named shaft segments.

Per rig, control mode and named segment: damage per start-up and per hour
of steady operation, the lives in start-ups and in hours, and the life
factors over the uncontrolled rig (``off``).  Input: simulated runs
(``mrdrive_sim.core.plant.simulate``) or MCAP recordings (``--mcap``) with
``mrdrive_msgs/msg/DriveState`` messages, so a real-rig log gets the same
analysis.  Method and data: docs/fatigue.md.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from mrdrive_cli.output import emit_json, print_table

HELP = ("fatigue damage per start-up and per hour, lives and life factors "
        "of each named shaft segment and control mode (rainflow + Goodman + "
        "Basquin + Miner)")

MODES = ("off", "passive", "semi-active")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rig", action="append", default=None,
                        help="bundled rig name or YAML path (repeatable; "
                        "default: every bundled rig; with --mcap: the rig "
                        "named in the recording, else nominal)")
    parser.add_argument("--modes", default=",".join(MODES),
                        help="comma-separated control modes to simulate "
                        "(default: off,passive,semi-active)")
    parser.add_argument("--mcap", nargs="+", metavar="FILE",
                        help="analyse these recordings instead of simulating "
                        "(one run per file; mode from the recording)")
    parser.add_argument("--duration", type=float, default=3.0,
                        help="simulated time per run [s] (default 3.0)")
    parser.add_argument("--output-rate", type=float, default=10000.0,
                        help="recording rate of the simulation [Hz] "
                        "(default 10000: peaks of the 296 Hz mode within "
                        "0.5 %%)")
    parser.add_argument("--model", default="modal", choices=("modal", "fem"),
                        help="structural model (default modal)")
    parser.add_argument("--steady-from", type=float, default=None,
                        metavar="S", help="time splitting start-up and steady "
                        "operation [s] (default: run-up end, motor speed "
                        "within 2 %% of its final value)")
    parser.add_argument("--starts-per-hour", type=float, default=1.0,
                        help="duty cycle for the combined life factor "
                        "life_factor_vs_off (default 1 start per operating "
                        "hour)")
    parser.add_argument("--upsample", type=int, default=None, metavar="N",
                        help="band-limited reconstruction on an N times "
                        "finer grid before rainflow counting (default: "
                        "recordings to >= 10 kHz, simulations 1)")
    parser.add_argument("--json", action="store_true",
                        help="print exactly one JSON object")
    parser.add_argument("--plot", metavar="DIR",
                        help="write damage-contribution figures (PNG) here")


def _log(msg: str) -> None:
    print(f"mrdrive fatigue: {msg}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------
# Runs: simulated or recorded
# ---------------------------------------------------------------------------
class Run:
    """One run's histories: t [s], segment names/torques [N m], speed."""

    def __init__(self, mode, t, segment_names, segment_torques, speed, origin):
        self.mode = mode
        self.t = np.asarray(t, dtype=float)
        self.segment_names = tuple(segment_names)
        self.segment_torques = np.asarray(segment_torques, dtype=float)
        self.speed = None if speed is None else np.asarray(speed, dtype=float)
        self.origin = origin


def _motor_speed(sensor_names, sensor_speeds):
    names = list(sensor_names)
    col = names.index("motor") if "motor" in names else 0
    return np.asarray(sensor_speeds)[:, col]


def simulate_runs(rig, modes, duration_s, output_rate_hz, model) -> list[Run]:
    """Simulate a start-up + steady run of every mode (clear errors if the
    plant or the controllers are not available)."""
    try:
        from mrdrive_sim.core import plant
    except ImportError as exc:
        raise SystemExit(f"mrdrive fatigue: the plant is not available "
                         f"(mrdrive_sim.core.plant: {exc}); use --mcap FILE")
    runs = []
    for mode in modes:
        controller = None
        if mode != "off":
            try:
                from mrdrive_controller.core.closed_loop import make_controller
            except ImportError as exc:
                raise SystemExit(
                    f"mrdrive fatigue: mode {mode!r} needs "
                    f"mrdrive_controller.core.closed_loop.make_controller, "
                    f"not available ({exc}); try --modes off")
            controller = make_controller(rig, mode)
        _log(f"simulating {rig.name} / {mode}: {duration_s:g} s at "
             f"{output_rate_hz:g} Hz ({model})")
        try:
            res = plant.simulate(rig, duration_s, controller,
                                 output_rate_hz=output_rate_hz, model=model)
        except ImportError as exc:
            raise SystemExit(f"mrdrive fatigue: the {model} model is not "
                             f"available ({exc})")
        runs.append(Run(mode, res.t, res.segment_names, res.segment_torques,
                        _motor_speed(res.sensor_names, res.sensor_speeds),
                        f"simulate({rig.name}, {mode})"))
    return runs


def read_mcap_run(path) -> tuple[Run, dict]:
    """A Run from the DriveState messages of a recording, and its metadata.

    Decoding is ``mrdrive_sim.core.runlog.read_run`` (header stamps as time,
    mode from the metadata or the commands' majority).
    """
    from mrdrive_sim.core.runlog import read_run

    try:
        log = read_run(path)
    except ValueError as exc:
        raise SystemExit(f"mrdrive fatigue: {exc}")
    if len(log.t) < 3:
        raise SystemExit(f"mrdrive fatigue: {path}: fewer than 3 DriveState messages")
    speed = (_motor_speed(log.sensor_names, log.sensor_speeds)
             if log.sensor_speeds.shape[1] else None)
    return Run(log.mode, log.t - log.t[0], log.segment_names, log.segment_torques, speed,
               str(path)), log.metadata


def _rig_for_recording(meta: dict, explicit):
    from mrdrive_sim.core import rig as rigmod

    if explicit:
        return rigmod.load_rig(explicit[0])
    name = meta.get("rig_name") or meta.get("rig")
    if name and name in rigmod.rig_names():
        return rigmod.load_rig(name)
    if meta.get("rig_file") and Path(meta["rig_file"]).is_file():
        return rigmod.load_rig(meta["rig_file"])
    text = meta.get("rig_yaml") or meta.get("rig_text") or meta.get("rig_file")
    if text is None and name and "\n" in name:
        text = name
    if text:
        # Rig.text: the file's own YAML document first, then its bases
        with tempfile.TemporaryDirectory() as d:
            f = Path(d) / f"{meta.get('rig_name', 'recorded')}.yaml"
            f.write_text(text.split("\n---\n")[0])
            return rigmod.load_rig(f)
    return rigmod.load_rig("nominal")


# ---------------------------------------------------------------------------
# Analysis
# ---------------------------------------------------------------------------
def upsample_run(run: Run, factor: int | None, target_hz: float = 1e4) -> Run:
    """The run reconstructed on a finer grid (`fatigue.band_limited_upsample`).

    ``factor`` None: the smallest integer bringing the rate to ``target_hz``.
    The motor speed is resampled too, so the run-up end is unchanged.
    """
    from mrdrive_sim.core import fatigue as fa

    fs = 1.0 / float(np.median(np.diff(run.t)))
    if factor is None:
        factor = max(1, int(math.ceil(target_hz / fs - 1e-9)))
    if factor <= 1:
        return run
    tf, tq = fa.band_limited_upsample(run.t, run.segment_torques, factor)
    speed = None
    if run.speed is not None:
        speed = np.interp(tf, run.t, run.speed)
    _log(f"{run.origin}: {fs:.0f} Hz record upsampled x{factor} "
         f"(band-limited) for rainflow counting")
    return Run(run.mode, tf, run.segment_names, tq, speed,
               run.origin + f" (x{factor})")


def analyse(rig, runs, steady_from_s=None, starts_per_hour=1.0):
    """Damage objects and the life table of one rig's runs.

    Returns
    -------
    (damage, table): damage = segment -> mode -> SegmentDamage;
    table = `fatigue.life_table` output.
    """
    from mrdrive_sim.core import fatigue as fa

    sn = fa.sn_curve_from_rig(rig.fatigue)
    damage: dict = {}
    for run in runs:
        per_seg = fa.run_damage(run.t, run.segment_names, run.segment_torques,
                                rig.segments, sn, steady_from_s=steady_from_s,
                                speed_rad_s=run.speed)
        for seg, sd in per_seg.items():
            damage.setdefault(seg, {})[run.mode] = sd
    table = fa.life_table(damage, reference_mode="off",
                          starts_per_hour=starts_per_hour)
    return damage, table, sn


def rig_result(rig, runs, damage, table, sn, starts_per_hour) -> dict:
    """The JSON-ready result of one rig."""
    steady = {run.mode: next(iter(damage.values()))[run.mode].steady_from_s
              for run in runs if damage}
    return {
        "rig": rig.name,
        "segments": table,
        "steady_from_s": steady,
        "runs": {run.mode: {"origin": run.origin,
                            "duration_s": float(run.t[-1] - run.t[0]),
                            "samples": int(run.t.size)} for run in runs},
        "starts_per_hour": starts_per_hour,
        "segment_data": {s.name: {"outer_radius_m": s.outer_radius_m,
                                  "polar_moment_m4": s.polar_moment_m4,
                                  "stress_concentration": s.stress_concentration}
                         for s in rig.segments},
        "sn_curve": {"material": sn.material, "source": sn.source,
                     "shear_fatigue_coefficient_pa": sn.shear_fatigue_coefficient_pa,
                     "basquin_exponent": sn.basquin_exponent,
                     "ultimate_shear_strength_pa": sn.ultimate_shear_strength_pa,
                     "endurance_amplitude_pa": sn.endurance_amplitude_pa,
                     "mean_stress_correction": "Goodman in shear, |tau_m|",
                     "miner_rule": "elementary (no endurance cut-off)"},
    }


def result_from_simresults(rig, sims: dict, steady_from_s=None,
                           starts_per_hour: float = 1.0) -> dict:
    """The fatigue result of already simulated runs (for the main report).

    Parameters
    ----------
    rig : Rig.
    sims : mode -> ``SimResult`` (or anything with ``t``, ``segment_names``,
        ``segment_torques``, ``sensor_names``, ``sensor_speeds``).  Record
        at >= 10 kHz: rainflow peaks of the 296 Hz mode need it.
    steady_from_s, starts_per_hour : see the command's options.
    """
    runs = [Run(mode, r.t, r.segment_names, r.segment_torques,
                _motor_speed(r.sensor_names, r.sensor_speeds),
                f"SimResult({rig.name}, {mode})") for mode, r in sims.items()]
    damage, table, sn = analyse(rig, runs, steady_from_s, starts_per_hour)
    return rig_result(rig, runs, damage, table, sn, starts_per_hour)


def table_rows(result: dict):
    """Rows (segment, mode, D/start, D/h, life starts, life h, factors)."""
    rows = []
    for seg, modes in result["segments"].items():
        for mode, r in modes.items():
            rows.append((seg, mode, r["damage_per_startup"], r["damage_per_hour"],
                         r["life_startups"], r["life_hours"],
                         r["life_factor_startup_vs_off"],
                         r["life_factor_hour_vs_off"], r["life_factor_vs_off"]))
    return rows


HEADERS = ("segment", "mode", "D/start-up", "D/hour", "life [start-ups]",
           "life [h]", "LF start-up", "LF hour", "LF duty")


def markdown_section(results: list[dict]) -> str:
    """The report's fatigue section (Markdown) for the given rig results."""
    lines = ["## Fatigue durability", "",
             "Palmgren-Miner damage from rainflow-counted outer-fibre shear "
             "stress (K_t per segment), Goodman mean-stress correction, "
             "Basquin S-N curve of the rig file (elementary Miner rule, no "
             "cut-off); LF = life factor over the uncontrolled rig (duty: "
             f"{results[0]['starts_per_hour'] if results else 1:g} start-ups "
             "per operating hour). See docs/fatigue.md.", ""]
    for res in results:
        lines += [f"### Rig `{res['rig']}`", "",
                  "| " + " | ".join(HEADERS) + " |",
                  "|" + "---|" * len(HEADERS)]
        for row in table_rows(res):
            lines.append("| " + " | ".join(_fmt(v) for v in row) + " |")
        lines.append("")
    return "\n".join(lines)


def _fmt(v) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "-"
        if math.isinf(v):
            return "inf"
        return f"{v:.3g}"
    return str(v)


def plot_damage(rig_name, damage, sn, out_dir) -> Path:
    """Damage contributions per equivalent amplitude bin, per segment:
    top row per start-up, bottom row per hour of steady operation."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mrdrive_sim.core import fatigue as fa

    segs = list(damage)
    amps = [a for modes in damage.values() for sd in modes.values()
            for a in np.concatenate([sd.startup.amplitudes_eq,
                                     sd.steady.amplitudes_eq])
            if np.isfinite(a) and a > 0]
    hi = max(amps) if amps else 1e6
    edges = np.geomspace(max(hi * 1e-4, 1e3), hi * 1.0001, 41)
    fig, axes = plt.subplots(2, len(segs), figsize=(4.2 * len(segs), 6.5),
                             squeeze=False, sharex="col")
    centers = np.sqrt(edges[1:] * edges[:-1]) / 1e6

    def nz(y):
        y = np.asarray(y, dtype=float)
        return np.where(y > 0, y, np.nan)

    for j, seg in enumerate(segs):
        drawn = [False, False]
        for mode, sd in damage[seg].items():
            top = fa.damage_by_amplitude(sd.startup, edges)
            if np.any(top > 0):
                axes[0, j].step(centers, nz(top), where="mid", label=mode)
                drawn[0] = True
            dur = sd.steady.duration_s
            if dur > 0:
                bot = fa.damage_by_amplitude(sd.steady, edges) * 3600.0 / dur
                if np.any(bot > 0):
                    axes[1, j].step(centers, nz(bot), where="mid", label=mode)
                    drawn[1] = True
        axes[0, j].set_title(seg)
        for i, what in enumerate(("damage per start-up [-]",
                                  "damage per hour [1/h]")):
            ax = axes[i, j]
            ax.set_xscale("log")
            ax.set_ylabel(what)
            ax.grid(True, which="both", alpha=0.3)
            ax.axvline(sn.endurance_amplitude_pa / 1e6, color="k", ls=":",
                       lw=0.8, label="Basquin amplitude at N_e")
            if drawn[i]:
                ax.set_yscale("log")
                top_y = ax.get_ylim()[1]
                ax.set_ylim(top_y * 1e-10, top_y)    # the decades that matter
            else:
                ax.text(0.5, 0.5, "no damage", transform=ax.transAxes,
                        ha="center")
            ax.legend(fontsize=7)
        axes[1, j].set_xlabel("Goodman-equivalent shear amplitude [MPa]")
    fig.suptitle(f"Fatigue damage contributions, rig {rig_name}")
    fig.tight_layout()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"fatigue_{rig_name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------
def run(args) -> int:
    from mrdrive_sim.core import rig as rigmod

    groups = []          # (rig, runs)
    if args.mcap:
        by_rig: dict = {}
        for path in args.mcap:
            run_, meta = read_mcap_run(path)
            run_ = upsample_run(run_, args.upsample)
            rig = _rig_for_recording(meta, args.rig)
            _log(f"{path}: {run_.t.size} DriveState samples, mode "
                 f"{run_.mode}, rig {rig.name}")
            by_rig.setdefault(rig.source, (rig, []))[1].append(run_)
        groups = list(by_rig.values())
    else:
        modes = [m.strip() for m in args.modes.split(",") if m.strip()]
        bad = [m for m in modes if m not in MODES]
        if bad:
            _log(f"unknown mode(s) {bad}; choose from {MODES}")
            return 2
        names = args.rig or rigmod.rig_names()
        for name in names:
            rig = rigmod.load_rig(name)
            runs = simulate_runs(rig, modes, args.duration, args.output_rate,
                                 args.model)
            if args.upsample and args.upsample > 1:
                runs = [upsample_run(r, args.upsample) for r in runs]
            groups.append((rig, runs))
    results = []
    for rig, runs in groups:
        damage, table, sn = analyse(rig, runs, args.steady_from,
                                    args.starts_per_hour)
        res = rig_result(rig, runs, damage, table, sn, args.starts_per_hour)
        if args.plot:
            res["figure"] = str(plot_damage(rig.name, damage, sn, args.plot))
            _log(f"wrote {res['figure']}")
        results.append(res)
    if args.json:
        out = dict(results[0])
        out["rigs"] = {r["rig"]: r for r in results}
        emit_json(out)
    else:
        for res in results:
            print_table(HEADERS, table_rows(res),
                        title=f"rig {res['rig']}: damage, lives and life "
                        f"factors (LF) vs off; duty {res['starts_per_hour']:g} "
                        f"start-ups/h; steady from "
                        + ", ".join(f"{m} {v:.3f} s" for m, v in
                                    res["steady_from_s"].items()))
            print()
    return 0
