"""Every law over the tool's load phases: the scoreboard beside phase 0.

``compare`` scores each law on one run, the paper's: the tool's load steps
at phase 0.  The result depends on that phase (on the reverse rig strongly),
so ``load_phase_spread`` runs the same laws at each of
``phases.SCORE_PHASES`` (8 phases, none of them 0 or a tuning phase) and
reports per mode the paper's measure (dynamic RMS % of that phase's own
uncontrolled run, window 0-1 s) as mean, min and max over the phases, and
per phase.  The controllers are designed as for phase 0 (the rig's control
set-up does not depend on the load phase: eq. 10 / eq. 9 / the observer
know the rig, not the run); mode ``receding`` measures each run's phase
from the tool's index mark (``sensing.tool_index`` of the rig file; its law
parameter ``phase: given`` would be given it), as at phase 0.

The offline limit is in the spread only when asked (``limit=True``,
``limit_phase_spread``): it is one optimisation per phase (its two starts
each, ``experiments.limit_runs``, cached on disk per phase): 97 s
(nominal) and 141 s (reverse) for the 8 phases on 2 quiet cores with the
adjoint's kernels compiled (docs/limit.md).

The phases fan out over ``sweep.map_parallel`` (``workers`` processes, or
the Dask cluster of ``scheduler``).
Units: phases in rad; measures in %.
"""
from __future__ import annotations

import numpy as np

from ..analysis.measures import MEASURE_RATE_HZ, WINDOW_S
from .phases import SCORE_PHASES, TUNING_PHASES, load_phase_rig
from .sweep import map_parallel

#: why the limit has no phase-averaged figure (the JSON's ``limit_note``)
LIMIT_NOTE = ("the limit is at phase 0 only: its 8 phases are 8 optimisations, about 100-140 s "
              "per rig on 2 cores the first time (compare --limit-phases)")
#: what the phase-averaged limit is (``limit_note`` when it ran)
LIMIT_PHASES_NOTE = ("the limit at each load phase is that phase's own offline optimum (the "
                     "best open-loop k(t) of its starts, limit_runs.limits_for): a schedule "
                     "that knows the run in advance; a local optimum, not a proven bound")


def _phase_task(task) -> dict:
    """{mode: dynamic % of off} of the modes at one load phase."""
    from ..control.controllers import control_setup
    from . import closed_loop

    rig, phase, modes, kw = task
    setup = control_setup(rig)          # the design of the rig file (phase-free)
    cmp = closed_loop.compare(load_phase_rig(rig, phase), modes=modes, setup=setup,
                              limit=False, naive_map=False, **kw)
    return {m: float(s.dynamic_percent_of_off) for m, s in cmp.modes.items()}


def spread(values) -> dict:
    """{"mean", "min", "max", "percent": the values as a list} of figures [%]
    (one per load phase)."""
    v = np.asarray(values, dtype=float)
    return {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max()),
            "percent": v.tolist()}


def limit_phase_spread(rig, *, phases=SCORE_PHASES, workers: int = 2,
                       scheduler: str | None = None, refresh: bool = False, log=None,
                       **settings_kw) -> dict:
    """The offline limit at each load phase: {"mean", "min", "max": dynamic
    % of that phase's own uncontrolled run, "percent": [% per phase]}.

    One ``optimal.limit`` optimisation per phase (``limit_runs.limits_for``:
    every phase's starts fan out together over ``workers`` processes or the
    Dask cluster of ``scheduler``; each phase's result is cached on disk as
    the phase-0 limit is).  ``settings_kw``: ``LimitSettings`` fields (e.g.
    ``lag_s``).  The rig must have viscous dampers (the adjoint's actuator)."""
    from ..optimal.limit import LimitSettings
    from .limit_runs import limits_for

    settings = LimitSettings(**settings_kw)
    res = limits_for([(load_phase_rig(rig, float(p)), settings) for p in phases], workers,
                     refresh, log, scheduler)
    return spread([r.dynamic_percent_of_off for r in res])


def load_phase_spread(rig, modes, *, phases=SCORE_PHASES, workers: int = 2,
                      scheduler: str | None = None,
                      duration_s: float | None = None, model: str = "hybrid",
                      window_s: float = WINDOW_S, law: str | None = None,
                      law_params=None, receding_params=None, limit: bool = False,
                      limit_log=None, **sim_kw) -> dict:
    """The modes of ``compare`` (must include "off") at each load phase.

    Returns {"phases_rad": [...], "tuning_phases_rad": [...], "modes":
    {mode: {"mean", "min", "max": dynamic % of off, "percent": [% per
    phase]}}, "limit_note"}; ``law`` / ``law_params`` / ``receding_params`` /
    ``sim_kw`` as ``compare``'s (mode "plugin" with a law, mode receding).
    ``limit``: add mode "limit", ``limit_phase_spread`` at the same phases
    (``limit_log``: its progress lines).
    """
    phases = [float(p) for p in phases]
    sim_kw.setdefault("output_rate_hz", MEASURE_RATE_HZ)   # RMS figures only: no peaks
    kw = dict(duration_s=duration_s, model=model, window_s=window_s, law=law,
              law_params=law_params, receding_params=receding_params, **sim_kw)
    outs = map_parallel(_phase_task, [(rig, p, tuple(modes), kw) for p in phases],
                        workers, label="load phases", scheduler=scheduler)
    table = {mode: spread([o[mode] for o in outs]) for mode in outs[0]}
    if limit:
        table["limit"] = limit_phase_spread(rig, phases=phases, workers=workers,
                                            scheduler=scheduler, log=limit_log)
    return {"phases_rad": phases, "tuning_phases_rad": [float(p) for p in TUNING_PHASES],
            "modes": table, "limit_note": LIMIT_PHASES_NOTE if limit else LIMIT_NOTE}
