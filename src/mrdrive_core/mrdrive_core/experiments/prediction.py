"""The prediction on the identified rigs (issue 12): the uncontrolled peaks
and the four dynamic reductions (nominal / reverse x passive eq. 10 /
semi-active eq. 9) under the paper's measure, next to the paper; the bound
checks that need controlled runs (the run-up retardation at the passive
optimum, the torque the laws ask of the MR dampers); the chart of the
dynamic reduction over (ring inertia, mode-1 damping) and the tornado
(each unknown across its bound).

This module runs controlled runs (``closed_loop.compare``); the
identification (``experiments.identification``) never does, and nothing
here feeds back into it.

The grids run on local worker processes (``sweep.map_parallel``, default 2).

Units: SI (N m, N m s/rad, kg m^2, s, Hz); reductions in % of the
uncontrolled run.
"""
from __future__ import annotations

import math

import numpy as np

from ..analysis import measures as ms
from ..control.controllers import control_setup
from ..model import hybrid
from ..model.rig import with_parameters
from . import closed_loop
from .identification import unknowns as idf
from .sweep import ConstantK, map_parallel

PAPER = closed_loop.PAPER_PERCENT
#: the bundled identified rigs (nominal first: its line is the f2 refit's)
RIGS = ("nominal", "reverse")
CONTROLLED = ("passive", "semi-active")
#: the paper's goal for the uncontrolled dynamic peaks of the most affected
#: segments [Mn] (issue 12: 14-21, around the paper's "almost 15-20")
PEAK_GOAL_MN = (14.0, 21.0)
#: the issue's goal: each reduction within this many points of the paper
GOAL_POINTS = 5.0
#: run length of the run-up checks [s] (the run-up needs a steady end)
RUNUP_RUN_S = 1.5


def damper_demand(res) -> dict:
    """What the dampers were asked for in a run (a Trace): max |M_D| [N m]
    and the largest slip max |omega_shaft - Omega_ring| [rad/s] per damper."""
    md = np.abs(np.asarray(res.damper_torques))
    names = list(res.sensor_names)
    slip = []
    for j, dn in enumerate(res.damper_names):
        w = np.asarray(res.sensor_speeds)[:, names.index(dn)]
        slip.append(float(np.max(np.abs(w - np.asarray(res.ring_speeds)[:, j]))))
    return {"torque_max_nm": md.max(axis=0).tolist() if md.size else [],
            "slip_max_rad_s": slip}


def evaluate(rig, t_end: float = ms.WINDOW_S, setup=None, **sim_kw) -> dict:
    """``closed_loop.compare`` over [0, t_end] (the paper's measure) plus
    the damper demand of each controlled run and the passive optimum's
    tie-break flag.  Returns the compare JSON (``Comparison.to_json``) with
    "demand" per controlled mode; ``sim_kw``: compare's (e.g.
    ``output_rate_hz``: the chart's runs at 2 kHz, its figures are RMS)."""
    setup = setup or control_setup(rig)
    cmp = closed_loop.compare(rig, duration_s=t_end, setup=setup, window_s=t_end, **sim_kw)
    summary = cmp.to_json()
    summary["passive_tie_break"] = bool(setup.passive.tie_break)
    for m in CONTROLLED:
        summary["modes"][m]["demand"] = damper_demand(cmp.traces[m])
    return summary


def passive_retardation(rig, setup=None) -> dict:
    """Run-up retardation at the passive (eq. 10) optimum: the 10 %-band
    run-up of the motor speed (``measures.runup_time``, 1.5 s runs) with
    the dampers at the constant eq. 10 k against the uncontrolled run
    (rings free).  A bound check on the ring inertia (the paper's "slight
    run-up retardation"), not identification data.

    ``retardation`` (what the 20 % bound is checked on) reads the speed
    after the 10 Hz zero-phase low-pass of ``runup_time`` (the torsional
    ripple would cross the band early); ``retardation_raw`` the same
    from the unsmoothed speed (``smooth_hz=None``), reported beside it."""
    from ..plant import plant as _plant
    setup = setup or control_setup(rig)

    def t_up(ctrl):
        r = _plant.simulate(rig, duration_s=RUNUP_RUN_S, controller=ctrl)
        w = idf.motor_speed(r)
        return ms.runup_time(r.t, w), ms.runup_time(r.t, w, smooth_hz=None)

    (t0, t0_raw), (tp, tp_raw) = t_up(None), t_up(ConstantK(setup.passive.k))
    return {"runup_off_s": t0, "runup_passive_s": tp, "retardation": tp / t0 - 1.0,
            "runup_off_raw_s": t0_raw, "runup_passive_raw_s": tp_raw,
            "retardation_raw": tp_raw / t0_raw - 1.0,
            "smooth_hz": ms.RUNUP_SMOOTH_HZ, "k_passive": setup.passive.k.tolist()}


def predict(rigs) -> dict:
    """The prediction on the Rigs ``rigs`` (the CLI's default: the bundled,
    identified ones): per rig the compare summary (``evaluate``), the
    passive-optimum retardation, and a verdict per reduction against the
    paper."""
    out = {}
    for rig in rigs:
        setup = control_setup(rig)
        ev = evaluate(rig, setup=setup)
        ev["retardation"] = passive_retardation(rig, setup)
        ev["verdict"] = {m: _verdict(ev["modes"][m]) for m in CONTROLLED}
        out[rig.name] = ev
    return out


def _verdict(m: dict) -> dict:
    got, paper = m["dynamic_percent_of_off"], m["paper_percent_of_off"]
    if paper is None:
        return {"points_above_paper": None, "within_goal": None}
    return {"points_above_paper": got - paper, "within_goal": abs(got - paper) <= GOAL_POINTS}


# ---------------------------------------------------------------------------
# variants of the identified rig: the chart and the tornado
# ---------------------------------------------------------------------------
def variant(rig, *, f2_base=None, f2_hz: float | None = None, zeta: dict | None = None,
            tau: float | None = None, ring: float | None = None,
            k_max: float | None = None, load_reading: str | None = None):
    """The Rig ``rig`` with one or more unknowns moved: f2 [Hz] (the line of
    ``f2_base`` refitted, f1, f3, J held: the bundled nominal rig, whose
    line both layouts share), {mode: zeta} (the mode's coupling dashpot),
    the Voigt tau [s], the ring inertia [kg m^2], k_max [N m s/rad], eq.
    12's reading ("mean" | "literal")."""
    r = rig
    if f2_hz is not None:
        if f2_base is None:
            raise ValueError("variant: f2_hz needs f2_base, the rig whose line is refitted")
        geo = idf.with_f2(f2_base, f2_hz).path_values()
        r = with_parameters(r, geo)
    if tau is not None:
        r = idf.with_line_damping(r, tau=tau)
    for mode, z in sorted((zeta or {}).items()):
        r = idf.with_mode_damping(r, int(mode), float(z))
    if ring is not None or k_max is not None:
        r = idf.with_rings(r, r.dampers[0].ring_inertia_kgm2 if ring is None else ring, k_max)
    if load_reading is not None:
        data = dict(r.data)
        data["load"] = dict(data.get("load") or {}, reading=load_reading)
        from ..model.rig import rig_from_dict
        r = rig_from_dict(data, source=r.source + " (load reading)")
    return r


def _reductions(ev: dict) -> dict:
    return {m: ev["modes"][m]["dynamic_percent_of_off"] for m in CONTROLLED}


#: the chart's axes: ring inertia per damper [kg m^2] and mode-1 damping [-]
#: (beyond the bounds on both sides, so that the bounds show; 0.0067: the
#: identified zeta1)
CHART_RINGS = (0.005, 0.0107, 0.015, 0.02, 0.03, 0.05, 0.08)
CHART_ZETA1 = (0.0003, 0.0005, 0.001, 0.002, 0.004, 0.0067, 0.01, 0.02)


def chart_k_max(ring: float) -> float:
    """k_max used with a ring J [kg m^2] in the chart: the rig's 10 N m s/rad,
    or 500 J when larger (the Lanchester optimum k ~ J omega grows with J)."""
    return max(10.0, 500.0 * ring)


def _chart_point(args):
    rig, ring, z1, t_end = args
    name = rig.name
    r = variant(rig, ring=ring, k_max=chart_k_max(ring), zeta={1: z1})
    line = closed_loop.line_of(r)       # built once: the set-up's, the runs' (disk), the summary's
    setup = control_setup(r, rig_line=line)
    ev = evaluate(r, t_end, setup, output_rate_hz=ms.MEASURE_RATE_HZ)
    ret = passive_retardation(r, setup)
    return {"rig": name, "ring_kgm2": ring, "zeta1_target": z1,
            "zeta": idf.modal_damping(line).tolist(),
            "reduction": _reductions(ev), "retardation": ret["retardation"],
            "k_passive": ev["k_passive"],
            "torque_max_nm": {m: max(ev["modes"][m]["demand"]["torque_max_nm"])
                              for m in CONTROLLED}}


def chart(rigs, rings=CHART_RINGS, zeta1=CHART_ZETA1, t_end: float = ms.WINDOW_S,
          workers: int = 2, scheduler: str | None = None) -> dict:
    """The four dynamic reductions of the Rigs ``rigs`` (the bundled nominal
    and reverse) over (ring inertia, mode-1 damping), the other unknowns at
    their identified values; with the passive run-up retardation and the
    damper torque asked at every point (the Rigs travel to the workers
    pickled; ``workers`` processes or the Dask cluster of ``scheduler``).
    Returns {"rows": [...], "rings", "zeta1", "paper"}."""
    tasks = [(r, float(J), float(z), t_end) for r in rigs for J in rings for z in zeta1]
    for r in rigs:      # each rig's damping sensitivities (6 lines) once, before the fork
        variant(r, zeta={1: float(zeta1[0])})
    rows = map_parallel(_chart_point, tasks, workers, label="chart points",
                        scheduler=scheduler)
    return {"rows": rows, "rings": list(rings), "zeta1": list(zeta1), "paper": PAPER,
            "t_end": t_end,
            "ring_cap_kgm2": idf.RING_CAP_KGM2, "zeta_bounds": list(idf.ZETA_BOUNDS),
            "retardation_max": idf.RETARDATION_MAX}


def tornado_cases(f2_identified: float, f2_peaks_only: float) -> list:
    """(label, low-end variant kwargs, high-end variant kwargs) of every
    unknown across its bound (t_end: the measure's window end)."""
    zlo, zhi = idf.ZETA_BOUNDS
    return [
        (f"f2: FFT-bound {f2_identified:.1f} -> peaks-only {f2_peaks_only:.1f} Hz",
         {}, {"f2_hz": f2_peaks_only}),
        ("f2: reachable bound 62 / 150 Hz", {"f2_hz": 62.0}, {"f2_hz": 150.0}),
        ("d_overload: zeta1 0.05 / 1 %", {"zeta": {1: zlo}}, {"zeta": {1: zhi}}),
        ("d_coupling_1: zeta2 0.05 / 1 %", {"zeta": {2: zlo}}, {"zeta": {2: zhi}}),
        ("d_coupling_2: zeta3 0.05 / 1 %", {"zeta": {3: zlo}}, {"zeta": {3: zhi}}),
        ("Voigt tau 0 / 1e-6 s", {"tau": 0.0}, {"tau": 1e-6}),
        ("ring J 0.0107 (10 % of the line) / 0.02 kg m^2 (cap)", {"ring": 0.0107}, {}),
        ("k_max 5 / 20 N m s/rad", {"k_max": 5.0}, {"k_max": 20.0}),
        ("window end 0.8 / 1.5 s (the measure)", {"t_end": 0.8}, {"t_end": 1.5}),
        ("eq. 12 reading: mean / literal", {}, {"load_reading": "literal"}),
    ]


def _tornado_point(args):
    rig, f2_base, kw = args
    kw = dict(kw)
    t_end = kw.pop("t_end", ms.WINDOW_S)
    ev = evaluate(variant(rig, f2_base=f2_base, **kw), t_end)
    segs = ev["modes"]["off"]["segments"]
    return {"rig": rig.name, "reduction": _reductions(ev),
            "peaks_dynamic_over_mn": {s: v["peak_dynamic_over_mn"] for s, v in segs.items()}}


def tornado(rigs, f2_base, f2_identified: float, f2_peaks_only: float,
            workers: int = 2, scheduler: str | None = None) -> dict:
    """Each unknown moved to the ends of its bound (the others at their
    identified values) on the Rigs ``rigs`` (f2 refitted on the line of
    ``f2_base``, the bundled nominal): the change [points] of each of the
    four reductions.  Returns {"base": {rig: {mode: %}}, "cases": [{"label",
    "low", "high"}]}, "low"/"high" {rig: {mode: change in points}}."""
    cases = tornado_cases(f2_identified, f2_peaks_only)
    names = [r.name for r in rigs]
    kws = [{}] + [kw for _, lo, hi in cases for kw in (lo, hi)]
    uniq = []
    for kw in kws:
        if kw not in uniq:
            uniq.append(kw)
    tasks = [(r, f2_base, kw) for kw in uniq for r in rigs]
    rows = map_parallel(_tornado_point, tasks, workers, label="tornado runs",
                        scheduler=scheduler)
    by = {(repr(kw), row["rig"]): row for (_, _, kw), row in zip(tasks, rows)}
    base = {n: by[(repr({}), n)]["reduction"] for n in names}
    out = []
    for label, lo, hi in cases:
        ends = {}
        for end, kw in (("low", lo), ("high", hi)):
            ends[end] = {n: {m: by[(repr(kw), n)]["reduction"][m] - base[n][m]
                             for m in CONTROLLED} for n in names}
        out.append({"label": label, **ends})
    return {"base": base, "paper": PAPER, "cases": out}


def identified_point(r) -> tuple[float, float]:
    """(ring inertia [kg m^2], zeta1 [-]) of a Rig (the bundled nominal):
    where the identified rig sits on the chart."""
    return r.dampers[0].ring_inertia_kgm2, float(idf.modal_damping(hybrid.modal_line(r))[0])


def f2_pair(r, workers: int = 2, scheduler: str | None = None) -> tuple[float, float]:
    """(f2 of the rig, the peaks-only f2) [Hz]: the rig's second natural
    frequency and the f2 that fits the peak datum alone (the FFT constraint
    dropped), from ``identification.unknowns.identify_f2`` on a grid around it
    (uncontrolled runs)."""
    from ..model.natural_frequencies import natural_frequencies_hz
    f2 = float(natural_frequencies_hz(r, 2)[1])
    grid = np.arange(math.floor(f2) - 1.0, math.floor(f2) + 6.5, 1.0)
    res = idf.identify_f2(r, grid_hz=grid, workers=workers, scheduler=scheduler)
    return f2, float(res["peaks_only"]["f2_hz"])
