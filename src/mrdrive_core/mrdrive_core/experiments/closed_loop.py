"""Closed-loop batch runs of the whole pipeline, without ROS, and ``compare``.

``run_mode(rig, mode)`` is one start-up from standstill through the plant
(``plant.simulate``) with the controller of ``control.controllers`` in the
loop: the same estimator, laws and command path as the node graph.
``compare`` runs the paper's three modes (or ``modes``, e.g. with
``"feedback"``, the state feedback of ``control.feedback``) and ``summarise`` reports the paper's
measure (``analysis.measures``: the RMS of the *dynamic* elastic torques of
the three named segments together over the window [0, 1.0 s] from
switch-on, as % of the uncontrolled run) next to the paper's values, with
the total and the resonant RMS over the same window alongside, per segment
and for the three together.

Rig ``control`` keys read here and in ``control.frf`` / ``control.estimator``:
``f_max_hz`` (FRF band, default 400), ``df_hz`` (0.5), ``k_grid`` (log points
per damper axis, 16), ``a_fs`` (5.8), ``a_slip`` (0.25), ``breakdown_ratio``
(4.65), ``line_width_hz`` (2.0), ``speed_filter_s`` (0.01), ``duration_s``
(compare's run length, default the measure's window, 1.0).
"""
from __future__ import annotations

import numpy as np

from ..analysis.measures import STARTUP_S, WINDOW_S, paper_parts, paper_summary
from ..analysis.measures import static_response  # noqa: F401  (re-exported)
from ..control.controllers import MODES, ControlSetup, control_setup, make_controller  # noqa: F401
from ..model.lines import build_line
from ..model.rig import load_rig
from ..model.sections import CONTROL
from ..plant import plant as _plant

#: the modes ``compare`` runs by default: the paper's (``MODES`` adds feedback)
PAPER_MODES = ("off", "passive", "semi-active")

#: the paper's RMS results, % of the undamped (uncontrolled) system
PAPER_PERCENT = {
    "nominal": {"semi-active": 51.4, "passive": 49.7},
    "reverse": {"semi-active": 42.9, "passive": 41.7},
}


def _load(rig):
    return load_rig(rig) if isinstance(rig, str) else rig


def run_mode(rig, mode: str, duration_s: float = WINDOW_S, model: str = "hybrid",
             setup: ControlSetup | None = None, command_every: int = 1, **sim_kw):
    """One closed-loop start-up run; returns (Trace, controller).

    ``command_every`` N: one new command per N control periods, the
    estimator fed every period (the graph's plant ``command_every``).
    Mode ``"receding"`` (batch only, docs/control.md section 9.8): the
    receding-horizon law of ``experiments.receding`` (tens of seconds per run)."""
    rig = _load(rig)
    if mode == "receding":      # the plant's model in the loop: experiments stage
        from .receding import make_controller as receding_controller
        ctrl = receding_controller(rig)
    else:
        ctrl = make_controller(rig, mode, setup=setup, command_every=command_every)
    res = _plant.simulate(rig, duration_s=duration_s,
                         controller=None if mode == "off" else ctrl,
                         model=model, **sim_kw)
    return res, ctrl


def summarise(rig, results: dict, setup: ControlSetup | None = None,
              t_end: float = WINDOW_S) -> dict:
    """JSON-ready comparison of runs ``{mode: Trace}`` (needs "off").

    The paper's measure over the window [0, t_end] (``analysis.measures``;
    the window is cut before filtering, so longer runs give the same
    figures): per mode the pooled dynamic RMS as % of the "off" run (the
    headline, ``dynamic_percent_of_off``), the total and the resonant RMS
    over the same window, the dynamic reduction of the start-up (t <
    STARTUP_S) and of the rest of the window, per segment the same and the
    peaks |T|/Mn, |T - T_qs|/Mn over the window.
    """
    mn = float(rig.rated_torque_nm)
    lines = {}

    def _parts(res):
        model = res.settings.get("model", "hybrid")
        if model not in lines:
            lines[model] = build_line(rig, model)
        return paper_parts(res, t_end, lines[model])

    off = results["off"]
    p0 = _parts(off)
    paper = PAPER_PERCENT.get(getattr(rig, "layout", rig.name), {})
    out = {"rig": rig.name, "layout": getattr(rig, "layout", ""),
           "rated_torque_nm": mn,
           "duration_s": float(off.t[-1] - off.t[0]),
           "window_s": [0.0, p0["t_end"]],
           "quasi_static_cutoff_hz": float(off.quasi_static_cutoff_hz),
           "measure": "the paper's measure: RMS of the dynamic elastic torques "
                      "(T minus its zero-phase low-pass at f1/4, computed on the "
                      "window only) of the three named segments together over the "
                      "window [0, t_end] from switch-on, % of the uncontrolled run; "
                      "total = nothing subtracted; resonant = minus the static "
                      "response to the instantaneous loads; all over the same window",
           "startup_s": STARTUP_S,
           "paper_percent_of_off": paper, "modes": {}}
    if setup is not None:
        out["k_passive"] = setup.passive.k.tolist()
        out["k_min"] = setup.k_min.tolist()
        out["k_max"] = setup.k_max.tolist()
    names = list(off.segment_names)
    for mode, res in results.items():
        parts = _parts(res)
        n = min(len(parts["t"]), len(p0["t"]))
        if not np.allclose(parts["t"][:n], p0["t"][:n], rtol=0.0, atol=1e-6):
            raise ValueError(f"run {mode!r} and the uncontrolled run are sampled at "
                             "different times (same output rate needed)")
        m = paper_summary(parts, p0, names, mn)
        ke = np.asarray(res.k_effective)
        m["paper_percent_of_off"] = paper.get(mode, 100.0 if mode == "off" else None)
        m["k_mean"] = ke.mean(axis=0).tolist() if ke.size else []
        out["modes"][mode] = m
    return out


def uncontrolled_peaks(summary: dict) -> dict:
    """{segment: (dynamic, total) peak over Mn} of the "off" run of a
    ``summarise`` dict (over the measure's window)."""
    segs = summary["modes"]["off"]["segments"]
    return {n: (s["peak_dynamic_over_mn"], s["peak_over_mn"]) for n, s in segs.items()}


def compare(rig, duration_s: float | None = None, model: str = "hybrid",
            modes=PAPER_MODES, setup: ControlSetup | None = None,
            window_s: float = WINDOW_S, limit: bool = False, limit_log=None,
            **sim_kw):
    """Run ``modes`` (must include "off") for one rig.

    ``duration_s`` defaults to the rig's ``control.duration_s`` (default the
    measure's window, 1.0 s); the summary's window is [0, min(duration,
    window_s)] (``window_s`` default 1.0 s, the paper's measure).
    ``limit``: add the offline limit (``experiments.limit.limit_for``: the
    best open-loop k(t) at the rig's lag, from the disk cache or computed,
    minutes on a cold cache) as mode "limit", its schedule run through the
    same plant; its optimisation facts go to ``summary["limit"]``.
    ``limit="cached"``: only if it is in the cache (nothing computed).
    Returns (summary dict, {mode: Trace}, {mode: controller}, setup).
    """
    rig = _load(rig)
    if duration_s is None:
        duration_s = float(CONTROL.get(rig.control, "duration_s"))
    setup = setup or control_setup(rig)
    results, ctrls = {}, {}
    for mode in modes:
        results[mode], ctrls[mode] = run_mode(rig, mode, duration_s, model,
                                              setup=setup, **sim_kw)
    best = None
    if limit:
        from . import limit as _limit
        best = (_limit.cached_limit(rig) if limit == "cached"
                else _limit.limit_for(rig, log=limit_log))
    if best is not None:
        results["limit"] = _limit.limit_trace(rig, best, duration_s, model=model, **sim_kw)
        ctrls["limit"] = None
    summary = summarise(rig, results, setup, t_end=window_s)
    if best is not None:
        summary["limit"] = {"lag_s": best.lag_s, "interval_s": best.interval_s,
                            "intervals": len(best.times), "iterations": best.iterations,
                            "best_start": best.best_start,
                            "objective_percent": best.objective,
                            "starts": {k: v.get("objective") for k, v in best.starts.items()},
                            "note": "offline optimum of the open-loop k(t) with full "
                                    "knowledge of the plant: no causal law with these "
                                    "actuators can beat it"}
    return summary, results, ctrls, setup
