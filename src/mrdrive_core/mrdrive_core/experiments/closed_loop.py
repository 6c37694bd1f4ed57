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

The results are typed: ``summarise`` returns a ``Comparison`` of
``ModeSummary`` (each with its ``SegmentSummary`` per segment), ``compare``
the same with the runs, controllers and set-up attached.  Their
``to_json()`` is the one definition of the JSON that ``mrdrive compare
--json`` prints (docs/results.md).

Rig ``control`` keys read here and in ``control.frf`` / ``control.estimator``:
``f_max_hz`` (FRF band, default 400), ``df_hz`` (0.5), ``k_grid`` (log points
per damper axis, 16), ``a_fs`` (5.8), ``a_slip`` (0.25), ``breakdown_ratio``
(4.65), ``line_width_hz`` (2.0), ``speed_filter_s`` (0.01), ``duration_s``
(compare's run length, default the measure's window, 1.0).

Every function takes a loaded ``model.rig.Rig`` (names and paths are
resolved by the caller: the CLI, a node parameter, a test fixture).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from ..analysis.measures import (PEAK_RATE_HZ, STARTUP_S, WINDOW_S, measure_every,
                                 measure_parts, paper_summary)
from ..analysis.measures import static_response  # noqa: F401  (re-exported)
from ..control.controllers import ControlSetup, control_setup, make_controller
from ..control.registry import COMPILED, DEFAULT_LAWS, LAWS, MODES, PAPER_MODES, PLUGIN  # noqa: F401
from ..model.sections import CONTROL
from ..plant import plant as _plant


#: the paper's RMS results, % of the undamped (uncontrolled) system
PAPER_PERCENT = {
    "nominal": {"semi-active": 51.4, "passive": 49.7},
    "reverse": {"semi-active": 42.9, "passive": 41.7},
}

#: what the measure is (the ``measure`` entry of ``Comparison.to_json``)
MEASURE = ("the paper's measure: RMS of the dynamic elastic torques "
           "(T minus its zero-phase low-pass at f1/4, computed on the "
           "window only) of the three named segments together over the "
           "window [0, t_end] from switch-on, % of the uncontrolled run; "
           "total = nothing subtracted; resonant = minus the static "
           "response to the instantaneous loads; all over the same window")

#: the ``note`` of ``LimitFacts.to_json``
LIMIT_NOTE = ("offline optimum of the open-loop k(t) with full "
              "knowledge of the plant: no causal law with these "
              "actuators can beat it")


# ---------------------------------------------------------------------------
# Typed results (the JSON schema: their to_json, docs/results.md)
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class SegmentSummary:
    """The paper's measure of one segment of one run against the "off" run.

    dynamic / total / resonant_percent_of_off : RMS of T - T_qs / T /
        T - T_static as % of the uncontrolled run's [%] (resonant: None
        without a line).
    peak_over_mn, peak_dynamic_over_mn : max |T| / Mn, max |T - T_qs| / Mn [-].
    rms_dynamic_over_mn : RMS(T - T_qs) / Mn [-].
    """

    dynamic_percent_of_off: float | None
    total_percent_of_off: float | None
    resonant_percent_of_off: float | None
    peak_over_mn: float
    peak_dynamic_over_mn: float
    rms_dynamic_over_mn: float

    def to_json(self) -> dict:
        return {"dynamic_percent_of_off": self.dynamic_percent_of_off,
                "total_percent_of_off": self.total_percent_of_off,
                "resonant_percent_of_off": self.resonant_percent_of_off,
                "peak_over_mn": self.peak_over_mn,
                "peak_dynamic_over_mn": self.peak_dynamic_over_mn,
                "rms_dynamic_over_mn": self.rms_dynamic_over_mn}


@dataclass(frozen=True)
class ModeSummary:
    """The paper's measure of one mode's run (``analysis.measures.
    paper_summary``: the three segments pooled) and its segments.

    dynamic_percent_of_off : the headline [%]; total_ / resonant_percent_of_off
    [%]; dynamic_startup_ / dynamic_steady_percent_of_off : the dynamic RMS
    of t < STARTUP_S and of the rest of the window [%]; samples_dropped,
    samples_filled : recorded samples lost / filled in the window;
    segments : {name: SegmentSummary}; paper_percent_of_off : the paper's
    value [%] (100 for "off", None where it gives none); k_mean : (n_d,)
    mean k_eff over the run [N m s/rad] (empty without dampers).
    """

    dynamic_percent_of_off: float | None
    total_percent_of_off: float | None
    resonant_percent_of_off: float | None
    dynamic_startup_percent_of_off: float | None
    dynamic_steady_percent_of_off: float | None
    samples_dropped: int
    samples_filled: int
    segments: Mapping[str, SegmentSummary]
    paper_percent_of_off: float | None = None
    k_mean: tuple = ()

    @classmethod
    def of(cls, summary: dict, paper_percent_of_off: float | None = None,
           k_mean=()) -> "ModeSummary":
        """From a ``paper_summary`` dict."""
        segs = {n: SegmentSummary(**s) for n, s in summary["segments"].items()}
        rest = {k: v for k, v in summary.items() if k != "segments"}
        return cls(**rest, segments=segs, paper_percent_of_off=paper_percent_of_off,
                   k_mean=tuple(float(v) for v in k_mean))

    def to_json(self) -> dict:
        return {"dynamic_percent_of_off": self.dynamic_percent_of_off,
                "total_percent_of_off": self.total_percent_of_off,
                "resonant_percent_of_off": self.resonant_percent_of_off,
                "dynamic_startup_percent_of_off": self.dynamic_startup_percent_of_off,
                "dynamic_steady_percent_of_off": self.dynamic_steady_percent_of_off,
                "samples_dropped": self.samples_dropped,
                "samples_filled": self.samples_filled,
                "segments": {n: s.to_json() for n, s in self.segments.items()},
                "paper_percent_of_off": self.paper_percent_of_off,
                "k_mean": list(self.k_mean)}


@dataclass(frozen=True)
class LimitFacts:
    """The optimisation facts of the offline limit in a comparison
    (``optimal.limit.LimitResult``): lag_s, interval_s [s]; intervals
    of the schedule; iterations of the best start; best_start;
    objective_percent : the optimiser's value [%]; starts : {start:
    objective [%]}; result : the LimitResult itself (not in the JSON)."""

    lag_s: float
    interval_s: float
    intervals: int
    iterations: int
    best_start: str
    objective_percent: float
    starts: Mapping[str, float | None]
    result: Any = field(default=None, repr=False, compare=False)

    @classmethod
    def of(cls, best) -> "LimitFacts":
        """From a ``LimitResult``."""
        return cls(lag_s=best.lag_s, interval_s=best.interval_s, intervals=len(best.times),
                   iterations=best.iterations, best_start=best.best_start,
                   objective_percent=best.objective,
                   starts={k: v.get("objective") for k, v in best.starts.items()},
                   result=best)

    def to_json(self) -> dict:
        return {"lag_s": self.lag_s, "interval_s": self.interval_s,
                "intervals": self.intervals, "iterations": self.iterations,
                "best_start": self.best_start, "objective_percent": self.objective_percent,
                "starts": dict(self.starts), "note": LIMIT_NOTE}


@dataclass(frozen=True)
class Comparison:
    """The paper's measure of the runs of one rig, mode by mode.

    rig, layout : the rig's name and layout; rated_torque_nm : Mn [N m];
    duration_s : run length [s]; window_s : (0, t_end) the measure's
    window [s]; quasi_static_cutoff_hz : the low-pass of T_qs [Hz];
    startup_s : end of the start-up part [s]; paper_percent_of_off : {mode:
    %} the paper's values for the layout; modes : {mode: ModeSummary};
    k_passive, k_min, k_max : (n_d,) eq. 10's k and the device range
    [N m s/rad] (None without a set-up); limit : LimitFacts (None: no limit
    run); plant_model : "hybrid" | "fem" (None: not stated).
    actuator : a rig with current-driven dampers (``dampers.model: bingham``):
    the drum's figures and why there is no limit (None: viscous dampers);
    naive_modes : {mode: ModeSummary} of the same laws through the naive
    constant current map (``modes`` are through the inverse model).
    sensing : a rig with real sensing (``sensing: {model: rig}``): what the
    controllers read and why there is no limit (``sensing_facts``; None:
    ideal sensing).
    Not in the JSON: traces {mode: Trace} (the naive runs as "<mode>@naive"),
    controllers {mode: controller},
    setup : the ControlSetup used (``compare`` fills them).
    """

    rig: str
    layout: str
    rated_torque_nm: float
    duration_s: float
    window_s: tuple
    quasi_static_cutoff_hz: float
    startup_s: float
    paper_percent_of_off: Mapping[str, float]
    modes: Mapping[str, ModeSummary]
    k_passive: tuple | None = None
    k_min: tuple | None = None
    k_max: tuple | None = None
    limit: LimitFacts | None = None
    plant_model: str | None = None
    law: str | None = None
    actuator: Mapping[str, Any] | None = None
    naive_modes: Mapping[str, ModeSummary] | None = None
    sensing: Mapping[str, Any] | None = None
    traces: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)
    controllers: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)
    setup: ControlSetup | None = field(default=None, repr=False, compare=False)

    def to_json(self) -> dict:
        """The JSON object of ``mrdrive compare --json`` (docs/results.md)."""
        out = {"rig": self.rig, "layout": self.layout,
               "rated_torque_nm": self.rated_torque_nm, "duration_s": self.duration_s,
               "window_s": list(self.window_s),
               "quasi_static_cutoff_hz": self.quasi_static_cutoff_hz,
               "measure": MEASURE, "startup_s": self.startup_s,
               "paper_percent_of_off": dict(self.paper_percent_of_off),
               "modes": {m: s.to_json() for m, s in self.modes.items()}}
        for key in ("k_passive", "k_min", "k_max"):
            if getattr(self, key) is not None:
                out[key] = list(getattr(self, key))
        if self.limit is not None:
            out["limit"] = self.limit.to_json()
        if self.plant_model is not None:
            out["plant_model"] = self.plant_model
        if self.law is not None:
            out["law"] = self.law
        if self.actuator is not None:
            out["actuator"] = dict(self.actuator)
        if self.naive_modes is not None:
            out["modes_naive_map"] = {m: s.to_json() for m, s in self.naive_modes.items()}
        if self.sensing is not None:
            out["sensing"] = dict(self.sensing)
        return out

    def uncontrolled_peaks(self) -> dict:
        """{segment: (dynamic, total) peak over Mn} of the "off" run (over
        the measure's window)."""
        return {n: (s.peak_dynamic_over_mn, s.peak_over_mn)
                for n, s in self.modes["off"].segments.items()}


# ---------------------------------------------------------------------------
# Runs
# ---------------------------------------------------------------------------
def run_mode(rig, mode: str, *, duration_s: float = WINDOW_S, model: str = "hybrid",
             setup: ControlSetup | None = None, command_every: int = 1,
             law: str | None = None, law_params=None, **sim_kw):
    """One closed-loop start-up run of a Rig; returns (Trace, controller).

    Mode ``"plugin"``: the law ``law`` (``package.module:Class``) with its
    own parameters ``law_params`` (a mapping or JSON/YAML text), loaded and
    guarded as the controller node does (``control.plugin``; no wall-clock
    budget in a batch run).  ``law_params`` also of mode ``"receding"``
    (``optimal.receding_mode.Receding``: decision, horizon, max_iter, past_s,
    delay_s, phase).

    ``command_every`` N: one new command per N control periods, the
    estimator fed every period (the graph's plant ``command_every``).
    Every mode's controller is ``control.controllers.make_controller``'s
    (mode ``"receding"``: the receding-horizon law of ``optimal.receding``,
    tens of seconds per run; docs/control.md section 9.8); one that is
    ``uncontrolled`` (mode off) runs as the plant's uncontrolled run.
    ``sim_kw``: further ``plant.simulate`` / ``Plant`` keywords (checked
    before anything runs, ``plant.check_options``)."""
    _plant.check_options(sim_kw, _plant.SIMULATE_OPTIONS, "run_mode")
    ctrl = make_controller(rig, mode, setup=setup, command_every=command_every,
                           **({"law": law, "law_params": law_params}
                              if mode == PLUGIN else
                              {"law_params": law_params} if mode not in COMPILED else {}))
    res = _plant.simulate(rig, duration_s=duration_s,
                          controller=None if getattr(ctrl, "uncontrolled", False) else ctrl,
                          model=model, **sim_kw)
    return res, ctrl


def resonant_computable(trace, line) -> bool:
    """Whether the resonant RMS (the line's static response to the recorded
    T_e and M_r removed) can be computed for a trace: its segments are the
    line's and both drive torques are measured (not so for a rig's log:
    real sensing, ``model.sensing``)."""
    from ..io.channels import absent
    return (tuple(trace.segment_names) == tuple(line.segment_names)
            and not absent(trace, "motor_torque") and not absent(trace, "retarding_torque"))


_LINES: dict = {}


def line_of(rig, model: str = "hybrid"):
    """``build_line(rig, model)``, kept per process for the rig's content
    (``io.diskcache.rig_fingerprint``): a study summarises many runs of one
    rig variant (a deep copy is returned, so no caller shares arrays).  Built
    through the plant's disk cache of lines (``plant.cache.cached_line``, the
    same object ``build_line`` returns), so the Plant of a run of the same
    rig loads it instead of building it again (the hybrid line's
    eigen-analysis, about 1 s)."""
    import copy

    from ..io.diskcache import rig_fingerprint
    from ..plant.cache import cached_line

    key = (rig_fingerprint(rig), model)
    if key not in _LINES:
        if len(_LINES) > 8:
            _LINES.clear()
        _LINES[key] = cached_line(rig, model, None, 74)    # build_line's defaults
    return copy.deepcopy(_LINES[key])


def summarise(rig, results: dict, setup: ControlSetup | None = None, *,
              t_end: float = WINDOW_S, plant_model: str | None = None) -> Comparison:
    """The Comparison of runs ``{mode: Trace}`` (needs "off") of a Rig.

    The paper's measure over the window [0, t_end] (``analysis.measures``;
    the window is cut before filtering, so longer runs give the same
    figures): per mode the pooled dynamic RMS as % of the "off" run (the
    headline, ``dynamic_percent_of_off``), the total and the resonant RMS
    over the same window, the dynamic reduction of the start-up (t <
    STARTUP_S) and of the rest of the window, per segment the same and the
    peaks |T|/Mn, |T - T_qs|/Mn over the window.  A run recorded at an
    integer multiple of ``measures.MEASURE_RATE_HZ`` (2 kHz) gives its RMS
    figures from its rows at 2 kHz and its peaks from every row
    (``measures.measure_parts``; ``compare`` records at PEAK_RATE_HZ, every
    integrator step).
    """
    mn = float(rig.rated_torque_nm)
    lines = {}

    def _parts(res):
        model = res.settings.get("model", "hybrid")
        if model not in lines:
            lines[model] = line_of(rig, model)
        line = lines[model]
        if not resonant_computable(res, line):
            line = None     # a rig's log: no static response (resonant "-")
        return measure_parts(res, t_end, line)

    off = results["off"]
    p0, _ = _parts(off)
    paper = PAPER_PERCENT.get(getattr(rig, "layout", rig.name), {})
    names = list(off.segment_names)
    modes = {}
    for mode, res in results.items():
        parts, peak_parts = _parts(res)
        n = min(len(parts["t"]), len(p0["t"]))
        if not np.allclose(parts["t"][:n], p0["t"][:n], rtol=0.0, atol=1e-6):
            raise ValueError(f"run {mode!r} and the uncontrolled run are sampled at "
                             "different times (same output rate needed)")
        ke = np.asarray(res.k_effective)[::measure_every(res)]   # at 2 kHz, as the RMS
        ke = ke[:, ~np.isnan(ke).all(axis=0)] if ke.ndim == 2 and ke.size else ke
        modes[mode] = ModeSummary.of(
            paper_summary(parts, p0, names, mn, peak_parts=peak_parts),
            paper.get(mode, 100.0 if mode == "off" else None),
            ke.mean(axis=0).tolist() if ke.size else [])
    ks = {} if setup is None else {"k_passive": tuple(setup.passive.k.tolist()),
                                   "k_min": tuple(setup.k_min.tolist()),
                                   "k_max": tuple(setup.k_max.tolist())}
    return Comparison(rig=rig.name, layout=getattr(rig, "layout", ""), rated_torque_nm=mn,
                      duration_s=float(off.t[-1] - off.t[0]), window_s=(0.0, p0["t_end"]),
                      quasi_static_cutoff_hz=float(off.quasi_static_cutoff_hz),
                      startup_s=STARTUP_S, paper_percent_of_off=paper, modes=modes,
                      plant_model=plant_model, **ks)


def compare(rig, *, duration_s: float | None = None, model: str = "hybrid",
            modes=PAPER_MODES, setup: ControlSetup | None = None,
            window_s: float = WINDOW_S, limit: bool | str = False, limit_log=None,
            limit_options: dict | None = None, law: str | None = None, law_params=None,
            naive_map: bool = True, receding_params=None,
            **sim_kw) -> Comparison:
    """Run ``modes`` (must include "off") for one Rig; returns the Comparison
    (its ``traces``, ``controllers`` and ``setup`` filled).

    ``law``: a plug-in law ``package.module:Class`` (``law_params`` its
    own parameters) run as mode "plugin" after ``modes``; the Comparison's
    ``law`` names it.  ``receding_params``: mode receding's law parameters
    (``optimal.receding_mode.Receding``, e.g. ``{"decision": "full"}``).

    ``duration_s`` defaults to the rig's ``control.duration_s`` (default the
    measure's window, 1.0 s); the summary's window is [0, min(duration,
    window_s)] (``window_s`` default 1.0 s, the paper's measure).
    ``limit``: add the offline limit (``experiments.limit_runs.limit_for``: the
    best open-loop k(t) at the rig's lag, from the disk cache or computed,
    minutes on a cold cache) as mode "limit", its schedule run through the
    same plant; its optimisation facts are ``Comparison.limit``.
    ``limit="cached"``: only if it is in the cache (nothing computed).
    ``limit_options``: keywords of ``limit_for`` / ``cached_limit`` (e.g.
    ``workers``, ``scheduler``, ``refresh``, ``peak_weight``, ``max_iter``).
    ``sim_kw``: ``plant.simulate`` / ``Plant`` keywords of every run
    (checked before anything runs); ``output_rate_hz`` defaults to
    ``measures.PEAK_RATE_HZ`` (10 kHz, every integrator step: the peaks are
    read there, the RMS figures at 2 kHz, ``summarise``).

    A rig with real sensing (``sensing: {model: rig}``, ``model.sensing``):
    the controllers see the measured states, the measure is the plant's
    exact trace; no limit (``sensing_facts``).

    A rig with current-driven dampers (``dampers.model: bingham``, issue 21)
    runs every mode through the inverse model (``drive="inverse"``, the
    headline ``modes``) and again through the naive constant current map
    (``naive_modes``, unless ``naive_map`` is False or a ``drive`` is given);
    it has no limit (``actuator_facts``).
    """
    _plant.check_options(sim_kw, _plant.SIMULATE_OPTIONS, "compare")
    sim_kw.setdefault("output_rate_hz", PEAK_RATE_HZ)
    bingham = any(getattr(d, "model", "viscous") == "bingham" for d in rig.dampers)
    sensed = getattr(getattr(rig, "sensing", None), "real", False)
    if bingham or sensed:
        limit = False
    if duration_s is None:
        duration_s = float(CONTROL.get(rig.control, "duration_s"))
    setup = setup or control_setup(rig)
    if law is not None:
        modes = tuple(m for m in modes if m != PLUGIN) + (PLUGIN,)
    results, ctrls = {}, {}
    def params(mode):
        return receding_params if mode == "receding" else law_params

    for mode in modes:
        results[mode], ctrls[mode] = run_mode(rig, mode, duration_s=duration_s, model=model,
                                              setup=setup, law=law, law_params=params(mode),
                                              **sim_kw)
    best = None
    if limit:
        from ..optimal import limit as _limit
        from . import limit_runs
        lo = dict(limit_options or {})
        if limit == "cached":
            lo.pop("workers", None)
            lo.pop("scheduler", None)
            lo.pop("refresh", None)
            best = limit_runs.cached_limit(rig, **lo)
        else:
            best = limit_runs.limit_for(rig, log=limit_log, **lo)
    if best is not None:
        results["limit"] = _limit.limit_trace(rig, best, duration_s, model=model, **sim_kw)
        ctrls["limit"] = None
    summary = summarise(rig, results, setup, t_end=window_s, plant_model=model)
    extra = {}
    if sensed:
        extra["sensing"] = sensing_facts(rig)
    if bingham:
        extra["actuator"] = actuator_facts(rig)
        if naive_map and "drive" not in sim_kw:
            naive = {"off": results["off"]}
            for mode in modes:
                if mode != "off":
                    naive[mode], _ = run_mode(rig, mode, duration_s=duration_s, model=model,
                                              setup=setup, law=law, law_params=params(mode),
                                              drive="naive", **sim_kw)
            extra["naive_modes"] = dict(summarise(rig, naive, setup, t_end=window_s).modes)
            results.update({f"{m}@naive": tr for m, tr in naive.items() if m != "off"})
    return replace(summary, limit=None if best is None else LimitFacts.of(best),
                   traces=results, controllers=ctrls, setup=setup, law=law, **extra)


#: what the measure of a rig with real sensing is taken from (docs/sensing.md)
SENSING_NOTE = (
    "the controllers read the rig's instruments (encoder count differences, the two "
    "torque meters; the other fields not measured); the measure is taken from the "
    "plant's exact segment torques, which a rig does not record. No limit: the offline "
    "limit is an open-loop schedule that reads no sensor, the ideal rig's limit holds")


def sensing_facts(rig) -> dict:
    """The instruments of a rig with real sensing (the JSON's ``sensing``)."""
    s = rig.sensing
    return {"model": s.model, "encoders": list(s.encoders), "rings": True,
            "encoder_lines": s.encoder_lines, "counts_per_rev": s.counts_per_rev,
            "speed_step_rad_s": s.speed_step(1e-3), "torque_meters": list(s.torque_meters),
            "torque_noise_nm": s.torque_noise_nm,
            "torque_bandwidth_hz": s.torque_bandwidth_hz, "seed": s.seed,
            "note": SENSING_NOTE}


#: why a rig with current-driven dampers has no limit (docs/actuator.md)
BINGHAM_LIMIT_NOTE = (
    "no limit: the offline limit's adjoint (plant.adjoint) is hand-derived for the "
    "viscous damper with k_eff as the actuator state; the Bingham plant's adjoint "
    "(through tanh(slip/omega_s), the yield torque's field law and the coil's clipped "
    "voltage) is not derived yet, and the control (a coil current per interval) would "
    "need its own parametrisation (docs/actuator.md)")


def actuator_facts(rig) -> dict:
    """The drum figures of a rig's current-driven dampers (the JSON's ``actuator``)."""
    from ..model.actuator import actuators_of
    acts = actuators_of(rig)
    out = {"model": [getattr(d, "model", "viscous") for d in rig.dampers],
           "limit_note": BINGHAM_LIMIT_NOTE}
    a = next(x for x in acts if x is not None)
    out.update({"fluid": a.fluid, "yield_torque_max_nm": a.yield_torque_max,
                "i_max_a": a.i_max, "k_off": a.k_off, "omega_s_rad_s": a.omega_s,
                "coil_inductance_h": a.l_coil, "coil_time_constant_s": a.coil_time_constant_s,
                "current_loop_s": a.lag_s, "amplifier_voltage_v": a.v_max})
    return out
