"""The receding-horizon law measured (docs/control.md section 9.8).

``study``: the law per state source and horizon on the scored run or on
the tuning runs of the feedback study; ``robustness``: the feedback study's
robustness cases for the causal law.  The law itself is
``optimal.receding``.

Units: SI; k in N m s/rad, times in s; measures in %.
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..analysis.measures import WINDOW_S
from ..optimal.receding import DEFAULT_SETTINGS, SOURCES, RecedingSettings, make_controller, run
from . import feedback_study


def study(rig, horizons=(10, 20, 40), sources=SOURCES, max_iter: int = 5,
          tuning: bool = False, duration_s: float = WINDOW_S, log=None) -> dict:
    """The receding law per (source, horizon) on the scored run, or with
    ``tuning`` on the tuning runs of the feedback study (other tool-step
    phases, ``phases.TUNING_PHASES``).

    Returns {"rig", "runs": [{run, source, horizon, max_iter,
    dynamic_percent_of_off, peaks (dynamic / Mn per segment), wall_s,
    decision_ms (mean wall time per decision), evaluations (mean objective
    and gradient evaluations per decision)}]}."""
    say = log or (lambda msg: None)
    runs = ([("scored", rig)] if not tuning else
            [(f"tool {b:.3g} rad", feedback_study.tuning_rig(rig, b))
             for b in feedback_study.TUNING_PHASES])
    out = {"rig": rig.name, "runs": []}
    for name, r in runs:
        runner = feedback_study.Runner(r, duration_s)
        for source in sources:
            for H in horizons:
                s = RecedingSettings(horizon=int(H), max_iter=int(max_iter),
                                     past_s=DEFAULT_SETTINGS.past_s)
                t0 = time.perf_counter()
                tr, law = run(r, source, s, duration_s)
                wall = time.perf_counter() - t0
                law = getattr(law, "law", law)
                pct, peaks = feedback_study.percent_and_peaks(r, runner.off, tr)
                row = {"run": name, "source": source, "horizon": int(H),
                       "max_iter": int(max_iter), "dynamic_percent_of_off": pct,
                       "peaks": peaks, "wall_s": wall,
                       "decision_ms": 1e3 * float(np.mean(law.stats["wall_s"])),
                       "evaluations": float(np.mean(law.stats["nfev"]))}
                say(f"{rig.name} {name} {source} H={H}: {pct:.2f} % ({wall:.0f} s)")
                out["runs"].append(row)
    return out


def robustness(rig, observer: str = "model", settings: RecedingSettings = DEFAULT_SETTINGS,
               duration_s: float = WINDOW_S, known_delay: bool = False) -> dict:
    """``feedback_study.robustness``'s cases for the causal receding law
    (its model and observer on the perturbed line); ``known_delay``: the
    law is told each case's extra delay (``delay_intervals``, whole
    intervals of the lag), else it plans as if there were none."""
    def controller(r, line, delay_s):
        s = settings
        if known_delay and delay_s > 0:
            tau = float(np.max([d.lag_s for d in r.dampers]))
            s = replace(settings, delay_intervals=int(round(delay_s / tau)))
        return make_controller(r, s, observer=observer, line=line)

    return feedback_study.robustness(rig, duration_s=duration_s, controller=controller)


# ---------------------------------------------------------------------------
# From what a rig measures (issue 22, item 2; docs/control.md section 9.8)
# ---------------------------------------------------------------------------
#: the cases of ``measured_cases``: name -> (law_params of mode receding, the
#: tool index's misalignment [rad], encoder lines (None: ideal speeds), the
#: plant's extra command delay [s])
MEASURED_CASES = {
    "given phase": ({"phase": "given"}, None, None, 0.0),
    "measured": ({}, 0.0, None, 0.0),
    "no index": ({}, None, None, 0.0),
    "index +10 deg": ({}, float(np.radians(10.0)), None, 0.0),
    "index -10 deg": ({}, float(np.radians(-10.0)), None, 0.0),
    "encoder 2048": ({}, 0.0, 2048, 0.0),
    "delay 10 ms, unknown": ({}, 0.0, None, 0.010),
    "delay 10 ms, known": ({"delay_s": 0.010}, 0.0, None, 0.010),
    "delay 10 ms, told 5 ms (-50 %)": ({"delay_s": 0.005}, 0.0, None, 0.010),
    "delay 10 ms, told 15 ms (+50 %)": ({"delay_s": 0.015}, 0.0, None, 0.010),
}


def measured_rig(rig, index_error_rad=0.0, encoder_lines=None):
    """``rig`` with an index on the tool's encoder (``sensing.tool_index``,
    misaligned by ``index_error_rad`` [rad]; None: no index) and, with
    ``encoder_lines``, the rig's real sensing (encoders on the motor, the
    dampers, the tool and the rings, model.sensing)."""
    import copy

    from ..model.rig import rig_from_dict

    d = copy.deepcopy(rig.data)
    sensing = dict(d.get("sensing") or {})
    if index_error_rad is not None:
        sensing.update(tool_index=True, tool_index_error_rad=float(index_error_rad))
    if encoder_lines is not None:
        sensing.update(model="rig", encoder_lines=int(encoder_lines),
                       encoders=["motor", "damper_1", "damper_2", "tool"])
    if sensing:
        d["sensing"] = sensing
    return rig_from_dict(d, source=rig.source + " (sensing varied)")


def measured_cases(rig, cases=tuple(MEASURED_CASES), load_phase_rad: float = 0.0,
                   law_params=None, duration_s: float = WINDOW_S, log=None) -> dict:
    """Mode receding (``optimal.receding.Receding`` through
    ``control.controllers.make_controller``, as the controller node runs it)
    on ``rig`` at the tool's load phase ``load_phase_rad`` [rad], per case
    of ``MEASURED_CASES``; ``law_params``: the law's parameters for every
    case (each case's own added).  The extra delay is the plant's: the
    commands held ``delay / 1 ms`` control periods longer (``Degraded``,
    k_min before the first).  Returns {"rig", "load_phase_rad", "runs":
    [{case, dynamic_percent_of_off, peaks, wall_s, decision_ms,
    index_t_s, measured_phase_rad}]}."""
    from ..control.controllers import make_controller as make_mode
    from .phases import load_phase_rig

    say = log or (lambda msg: None)
    base = load_phase_rig(rig, load_phase_rad)
    runner = feedback_study.Runner(base, duration_s)
    out = {"rig": rig.name, "load_phase_rad": float(load_phase_rad),
           "law_params": dict(law_params or {}), "runs": []}
    for name in cases:
        params, err, lines, delay = MEASURED_CASES[name]
        r = base if err is None and lines is None else measured_rig(base, err, lines)
        ctrl = make_mode(r, "receding", law_params={**(law_params or {}), **params})
        c = ctrl
        if delay > 0:
            kmin = np.array([d.k_min for d in r.dampers], dtype=float)
            c = feedback_study.Degraded(ctrl, None, int(round(delay / 1e-3)), k0=kmin)
        t0 = time.perf_counter()
        res = _simulate(r, duration_s, c)
        wall = time.perf_counter() - t0
        pct, peaks = feedback_study.percent_and_peaks(base, runner.off, res)
        law = ctrl.law.law
        row = {"case": name, "dynamic_percent_of_off": pct, "peaks": peaks, "wall_s": wall,
               "decision_ms": 1e3 * float(np.mean(law.law.stats["wall_s"])),
               "index_t_s": law.est.index_t, "measured_phase_rad": law.est.phase_rad}
        say(f"{rig.name} phase {load_phase_rad:.4g} {name}: {pct:.2f} % ({wall:.0f} s)")
        out["runs"].append(row)
    return out


def _simulate(rig, duration_s, controller):
    from ..plant import plant as _plant

    return _plant.simulate(rig, duration_s=duration_s, controller=controller,
                           control_period_s=1e-3)
