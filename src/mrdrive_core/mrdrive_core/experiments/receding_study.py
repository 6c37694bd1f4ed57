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
