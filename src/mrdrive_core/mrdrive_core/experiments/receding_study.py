"""The receding-horizon law measured (docs/control.md section 9.8).

``study``: the law per state source and horizon on the scored run or on
the tuning runs of the feedback study; ``robustness``: the feedback study's
robustness cases for the causal law.  The law itself is
``optimal.receding``.

Units: SI; k in N m s/rad, times in s; measures in %.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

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
# From what a rig measures (issue 22, items 2 and 7; docs/control.md section 9.8)
# ---------------------------------------------------------------------------
#: what a case varies, for the "binds" column of the docs' table
KINDS = ("reference", "observer", "encoder", "delay", "model", "actuator")


@dataclass(frozen=True)
class MeasuredCase:
    """One robustness case of mode receding (``measured_cases``).

    law_params : the law's own parameters for the case (added to the run's),
        e.g. ``delay_s`` [s] (what the law is told) or ``phase``.
    index_error_rad : the tool index's misalignment [rad of tool angle]
        (``sensing.tool_index_error_rad``, the plant's and the law's rig
        alike: the law cannot know it); None: no index at all.
    encoder_lines : the rig's real sensing with encoders of that many lines
        on the motor, the dampers, the tool and the rings (model.sensing);
        None: ideal speeds.
    delay_s : the plant's extra command delay beyond the actuator's lag [s]
        (the commands arrive delay / 1 ms control periods late, then the
        device's timed rule: ``control.timing.TimedDevice``, k_min before
        the first).
    stiffness, damping : factors of the law's model's stiffnesses and of
        its damping matrix [-] (its natural frequencies times
        sqrt(stiffness)); the plant keeps the rig's (docs/control.md
        section 9.6's model cases, ``model_rig``).
    actuator : the plant's dampers: "viscous" (the rig's) or "bingham" (the
        rig's ``<name>_bingham`` twin, the current-driven drum of
        docs/actuator.md, driven by its inverse model); the law's model stays
        viscous with the drum's k range (``viscous_twin``: the adjoint of the
        Bingham plant is not derived).
    kind : what it varies (KINDS).
    """

    law_params: tuple = ()
    index_error_rad: float | None = 0.0
    encoder_lines: int | None = None
    delay_s: float = 0.0
    stiffness: float = 1.0
    damping: float = 1.0
    actuator: str = "viscous"
    kind: str = "reference"


def _told(delay_s):
    return (("delay_s", float(delay_s)),)


#: the cases of ``measured_cases`` by name (docs/control.md section 9.8,
#: "Robustness"): the references, the tool index, the encoders, the delay
#: (not told, told exactly, told -50 % / +50 %), section 9.6's model cases
#: and the Bingham actuator
MEASURED_CASES = {
    "given phase": MeasuredCase((("phase", "given"),), None),
    "measured": MeasuredCase(),
    "no index": MeasuredCase(index_error_rad=None, kind="observer"),
    "index +10 deg": MeasuredCase(index_error_rad=float(np.radians(10.0)), kind="observer"),
    "index -10 deg": MeasuredCase(index_error_rad=float(np.radians(-10.0)), kind="observer"),
    "encoder 2048": MeasuredCase(encoder_lines=2048, kind="encoder"),
    "delay 5 ms, not told": MeasuredCase(delay_s=0.005, kind="delay"),
    "delay 5 ms, told": MeasuredCase(_told(0.005), delay_s=0.005, kind="delay"),
    "delay 10 ms, not told": MeasuredCase(delay_s=0.010, kind="delay"),
    "delay 10 ms, told": MeasuredCase(_told(0.010), delay_s=0.010, kind="delay"),
    "delay 10 ms, told 5 ms (-50 %)": MeasuredCase(_told(0.005), delay_s=0.010, kind="delay"),
    "delay 10 ms, told 15 ms (+50 %)": MeasuredCase(_told(0.015), delay_s=0.010,
                                                    kind="delay"),
    "stiffness x0.8": MeasuredCase(stiffness=0.8, kind="model"),
    "stiffness x1.2": MeasuredCase(stiffness=1.2, kind="model"),
    "damping x0.3": MeasuredCase(damping=0.3, kind="model"),
    "damping x3": MeasuredCase(damping=3.0, kind="model"),
    "all: x0.8, x0.3, encoder 2048, 5 ms not told": MeasuredCase(
        encoder_lines=2048, delay_s=0.005, stiffness=0.8, damping=0.3, kind="model"),
    "bingham actuator": MeasuredCase(actuator="bingham", kind="actuator"),
}


def measured_rig(rig, index_error_rad=0.0, encoder_lines=None):
    """``rig`` with an index on the tool's encoder (``sensing.tool_index``,
    misaligned by ``index_error_rad`` [rad]; None: none, even where the rig
    file has one) and, with
    ``encoder_lines``, the rig's real sensing (encoders on the motor, the
    dampers, the tool and the rings, model.sensing)."""
    import copy

    from ..model.rig import rig_from_dict

    d = copy.deepcopy(rig.data)
    sensing = dict(d.get("sensing") or {})
    if index_error_rad is not None:
        sensing.update(tool_index=True, tool_index_error_rad=float(index_error_rad))
    else:
        sensing.pop("tool_index_error_rad", None)
        sensing["tool_index"] = False
    if encoder_lines is not None:
        sensing.update(model="rig", encoder_lines=int(encoder_lines),
                       encoders=["motor", "damper_1", "damper_2", "tool"])
    if sensing:
        d["sensing"] = sensing
    return rig_from_dict(d, source=rig.source + " (sensing varied)")


def model_rig(rig, stiffness: float = 1.0, damping: float = 1.0):
    """The law's model of ``rig`` with every stiffness times ``stiffness``
    and every damping times ``damping`` [-]: the shafts' G (and their Voigt
    time tau_s divided by ``stiffness``, so that the shafts' damping tau G
    scales by ``damping`` only), the couplings' stiffness and dashpot, the
    shafts' external damping.  The line's K and C scale so (its modes'
    shapes stay, frequencies times sqrt(stiffness)): section 9.6's
    ``perturbed_line`` as a rig, so that every part of the law (observer,
    horizon model, fast decision) is built on it."""
    import copy

    from ..model.rig import rig_from_dict

    if stiffness == 1.0 and damping == 1.0:
        return rig
    d = copy.deepcopy(rig.data)

    def scale(e, default=False):
        if "G_pa" in e or default:
            e["G_pa"] = float(e.get("G_pa", 80.0e9)) * stiffness
        for key, f in (("tau_s", damping / stiffness), ("c_nms_rad_m", damping)):
            if key in e:
                e[key] = float(e[key]) * f

    scale(d.setdefault("shaft_defaults", {}), default=True)
    for e in d["elements"]:
        if e.get("type") == "shaft":
            scale(e)
        elif e.get("type") == "coupling":
            e["stiffness_nm_rad"] = float(e["stiffness_nm_rad"]) * stiffness
            if "damping_nms_rad" in e:
                e["damping_nms_rad"] = float(e["damping_nms_rad"]) * damping
    return rig_from_dict(d, source=rig.source + f" (model: stiffness x{stiffness:g}, "
                                                f"damping x{damping:g})")


def viscous_twin(rig):
    """``rig`` with every current-driven damper (``model: bingham``) made the
    viscous damper of eq. 6 with the same k range and lag (no yield
    torque): what a law that models dampers as viscous assumes."""
    import copy

    from ..model.rig import rig_from_dict

    d = copy.deepcopy(rig.data)
    for dm in d["dampers"]:
        if dm.pop("model", "viscous") == "bingham":
            dm["yield_torque_nm"] = 0.0
    d.pop("mr_actuator", None)
    return rig_from_dict(d, source=rig.source + " (viscous twin)")


def case_rigs(rig, case: MeasuredCase, load_phase_rad: float = 0.0):
    """(plant rig, law rig) of ``case`` on ``rig`` at the tool's load phase
    ``load_phase_rad`` [rad]: the plant's actuator and sensing, the law's
    model (its sensing the plant's: the law knows its instruments, but
    assumes the index mark at the steps' zero)."""
    from ..model.rig import load_rig
    from .phases import load_phase_rig

    plant = rig
    if case.actuator == "bingham":
        try:
            plant = load_rig(f"{rig.name}_bingham")
        except Exception as e:      # no such rig file: one line naming the case
            raise ValueError(f"case actuator 'bingham': no rig {rig.name}_bingham "
                             f"({type(e).__name__})") from None
    elif case.actuator != "viscous":
        raise ValueError(f"case actuator: must be 'viscous' or 'bingham', "
                         f"got {case.actuator!r}")
    plant = load_phase_rig(plant, load_phase_rad)
    if case.index_error_rad is not None or case.encoder_lines is not None:
        plant = measured_rig(plant, case.index_error_rad, case.encoder_lines)
    law = viscous_twin(plant) if case.actuator == "bingham" else plant
    if case.index_error_rad:        # the law assumes the mark at the steps' zero
        law = measured_rig(law, 0.0, None)
    return plant, model_rig(law, case.stiffness, case.damping)


def case_controller(rig, case: MeasuredCase, load_phase_rad: float = 0.0, law_params=None):
    """(plant rig, law rig, the controller the plant runs, the mode-receding
    Controller): mode receding built on the law rig (``control.controllers.
    make_controller``, as the controller node runs it) with ``law_params``
    and the case's own, recorded (``Tap``: the commands as the law returns
    them), behind the plant's extra delay and the device's timed rule
    (``control.timing.TimedDevice``: a command acts at its planned time,
    or on arrival when that is later)."""
    from ..control.controllers import make_controller as make_mode
    from ..control.timing import TimedDevice

    prig, lrig = case_rigs(rig, case, load_phase_rad)
    ctrl = make_mode(lrig, "receding", law_params={**dict(law_params or {}),
                                                   **dict(case.law_params)})
    ctrl.timed = False                  # the device below applies the rule
    tap = Tap(ctrl, [d.name for d in lrig.dampers])
    kmin = np.array([d.k_min for d in lrig.dampers], dtype=float)
    c = TimedDevice(tap, ctrl.law, kmin, int(round(case.delay_s / 1e-3)))
    return prig, lrig, c, ctrl


def case_facts(prig, lrig, plant_ctrl, ctrl) -> dict:
    """What the built case really differs in, read from what was built (not
    from the case's spec): the plant's extra delay [s] (the transport delay
    of its TimedDevice) and the law's configured one [s]; the law's model's K and C
    over the plant's (the ratio of their diagonals farthest from 1, over
    the modes both keep; 1 = the same) and the modes each keeps;
    the index (the plant's error [rad], whether the law's rig has one and
    the error it assumes);
    the plant's and the law's encoders (lines, None: ideal) and dampers."""
    from ..plant import plant as _plant

    law = ctrl.law          # optimal.receding_mode.Receding
    tau = float(np.max([d.lag_s for d in lrig.dampers]))
    lp, ll = _plant.Plant(prig).line, _plant.Plant(lrig).line

    n = min(lp.n, ll.n)     # a softer model may keep one mode more below the cut-off

    def ratio(a, b):
        da, db = np.diag(a)[:n], np.diag(b)[:n]
        ok = np.abs(db) > 0.0
        r = da[ok] / db[ok]
        return float(r[np.argmax(np.abs(r - 1.0))])

    def lines(r):
        return int(r.sensing.encoder_lines) if r.sensing.real else None

    return {"plant_delay_s": 1e-3 * getattr(plant_ctrl, "delay_periods", 0),
            "law_delay_s": float(law.s.delay_intervals * tau),
            "model_stiffness": ratio(ll.K, lp.K), "model_damping": ratio(ll.C, lp.C),
            "plant_modes": int(lp.n), "law_modes": int(ll.n),
            "plant_index_error_rad": (float(prig.sensing.tool_index_error_rad)
                                      if prig.sensing.tool_index else None),
            "law_has_index": bool(lrig.sensing.tool_index),
            "law_index_error_rad": float(lrig.sensing.tool_index_error_rad),
            "plant_encoder_lines": lines(prig), "law_encoder_lines": lines(lrig),
            "plant_dampers": [getattr(d, "model", "viscous") for d in prig.dampers],
            "law_dampers": [getattr(d, "model", "viscous") for d in lrig.dampers]}


class Tap:
    """``callable(Sample) -> k``: ``ctrl`` with what a rig sees of each
    period recorded for ``delay_estimate``: the stamp t [s], the measured
    slip at each damper and the ring speeds [rad/s], and the k the law
    commanded [N m s/rad] (before any transport delay)."""

    def __init__(self, ctrl, damper_names):
        self.ctrl, self.names = ctrl, tuple(damper_names)
        self.t, self.slip, self.ring, self.k = [], [], [], []

    def __call__(self, sample):
        from ..plant.sensing import measured_slip

        k = self.ctrl(sample)
        self.t.append(float(sample.t))
        self.slip.append(measured_slip(sample, self.names))
        self.ring.append(np.asarray(sample.ring_speeds, float).copy())
        self.k.append(np.asarray(k, float).copy())
        return k


def delay_estimate(rig, t, slip, ring, k_cmd, max_delay_s: float = 0.020):
    """The command's extra transport delay [s] (beyond the actuator's lag)
    from the commanded k and the rings' response: a damper's ring turns
    only by the damper's torque, J_r d(omega_r)/dt = k_eff s (eq. 7, the
    viscous damper of eq. 6), and k_eff follows the command, held n periods
    late, through the known first-order lag.  For every whole n T in [0,
    ``max_delay_s``] the ring speed increments this predicts, T k_mean s_mean
    / J_r per period, are compared with the measured ones; the n with the
    least squared error is the estimate.  Causal and recursive (every
    candidate's sums can be kept online); only what a rig measures: the
    stamps ``t`` (n,) [s], the slips ``slip`` and ring speeds ``ring`` (n,
    nd) [rad/s], the commands ``k_cmd`` (n, nd) [N m s/rad] (sent at each
    stamp, held over the period after it).  The sums are those of the
    online lead's ``optimal.receding.OnlineDelay``, here without forgetting
    over the whole record.  Returns (delay [s], {delay [s]: relative RMS
    error of the increments})."""
    from ..optimal.receding import OnlineDelay

    t = np.asarray(t, float)
    slip, ring, k_cmd = (np.asarray(a, float) for a in (slip, ring, k_cmd))
    T = float(np.median(np.diff(t)))
    d_ring = np.diff(ring, axis=0)
    ok = np.all(np.isfinite(d_ring), axis=1) & np.all(np.isfinite(slip[1:] + slip[:-1]), axis=1)
    scale = float(np.sqrt(np.mean(d_ring[ok] ** 2))) or 1.0
    # the recursive estimate of the online lead, without forgetting, over the run
    est = OnlineDelay(rig.dampers, T, int(round(max_delay_s / T)), memory_s=np.inf)
    n0 = int(round(t[0] / T))
    for i in range(len(t)):
        est.update(n0 + i, slip[i], ring[i])
        est.command(n0 + i, k_cmd[i])
    count = max(1, int(np.count_nonzero(ok))) * len(rig.dampers)
    errors = {round(n * T, 6): float(np.sqrt(e / count)) / scale for n, e in enumerate(est.err)}
    best = min(errors, key=errors.get)
    return best, errors


def _measured_case(task) -> dict:
    """One case of ``measured_cases`` (the task travels to the worker)."""
    rig, name, case, load_phase_rad, law_params, duration_s = task
    prig, lrig, c, ctrl = case_controller(rig, case, load_phase_rad, law_params)
    runner = feedback_study.Runner(prig, duration_s)
    kp = runner.setup.passive.k.copy()
    t0 = time.perf_counter()
    c0 = time.process_time()
    res = _simulate(prig, duration_s, c)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    pct, peaks = feedback_study.percent_and_peaks(prig, runner.off, res)
    p_pct, _ = feedback_study.percent_and_peaks(
        prig, runner.off, _simulate(prig, duration_s, lambda s: kp))
    law = ctrl.law.law
    stats = getattr(getattr(law, "law", None), "stats", {}) or {}
    est = getattr(law, "est", None)
    tap = c if isinstance(c, Tap) else c.ctrl     # behind the delay's Degraded
    delay, _ = delay_estimate(lrig, tap.t, tap.slip, tap.ring, tap.k)
    return {"case": name, "kind": case.kind, "dynamic_percent_of_off": pct, "peaks": peaks,
            "passive_percent_of_off": p_pct, "stable": feedback_study.bounded(res),
            "wall_s": wall, "cpu_s": cpu,
            "decision_ms": (1e3 * float(np.mean(stats["wall_s"])) if stats.get("wall_s")
                            else None),
            "index_t_s": getattr(est, "index_t", None),
            "measured_phase_rad": getattr(est, "phase_rad", None),
            "delay_estimate_s": delay, "facts": case_facts(prig, lrig, c, ctrl)}


def measured_cases(rig, cases=tuple(MEASURED_CASES), load_phase_rad: float = 0.0,
                   law_params=None, duration_s: float = WINDOW_S, log=None,
                   workers: int = 1, scheduler: str | None = None) -> dict:
    """Mode receding (``optimal.receding_mode.Receding`` through
    ``control.controllers.make_controller``, as the controller node runs it)
    on ``rig`` at the tool's load phase ``load_phase_rad`` [rad], per case
    of ``MEASURED_CASES`` (names, or MeasuredCase objects named by their
    repr); ``law_params``: the law's parameters for every case (each case's
    own added).  The cases fan out through ``sweep.map_parallel``
    (``workers`` processes or a Dask ``scheduler``).  Returns {"rig",
    "load_phase_rad", "law_params", "runs": [{case, kind,
    dynamic_percent_of_off, peaks (dynamic / Mn), passive_percent_of_off
    (eq. 10 on the case's plant), stable, wall_s, cpu_s, decision_ms,
    index_t_s, measured_phase_rad, delay_estimate_s (``delay_estimate``
    from the run's commands and ring response), facts (``case_facts``)}]}."""
    from .sweep import map_parallel

    named = []
    for c in cases:
        if isinstance(c, MeasuredCase):
            named.append((repr(c), c))
        elif c in MEASURED_CASES:
            named.append((c, MEASURED_CASES[c]))
        else:
            raise ValueError(f"case: unknown case {c!r}; of {sorted(MEASURED_CASES)}")
    tasks = [(rig, n, c, float(load_phase_rad), dict(law_params or {}), float(duration_s))
             for n, c in named]
    rows = map_parallel(_measured_case, tasks, workers, label="receding cases",
                        scheduler=scheduler)
    say = log or (lambda msg: None)
    for r in rows:
        say(f"{rig.name} phase {load_phase_rad:.4g} {r['case']}: "
            f"{r['dynamic_percent_of_off']:.2f} % ({r['wall_s']:.0f} s)")
    return {"rig": rig.name, "load_phase_rad": float(load_phase_rad),
            "law_params": dict(law_params or {}), "duration_s": float(duration_s),
            "runs": rows}


def _simulate(rig, duration_s, controller):
    from ..plant import plant as _plant

    return _plant.simulate(rig, duration_s=duration_s, controller=controller,
                           control_period_s=1e-3)
