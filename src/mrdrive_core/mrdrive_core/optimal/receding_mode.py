"""Mode ``receding`` of the control registry: the receding-horizon law of
``optimal.receding`` from what a rig measures, with its decision chosen by
name (docs/control.md section 9.8).

The observer, the load phase (given, or measured from the tool's index
mark), the delay and the bookkeeping are ``receding.CausalLaw``'s; the
decision, the optimisation of one horizon every actuator lag, is either
``"full"`` (``receding.RecedingLaw``: the full plant model, L-BFGS-B) or one
of ``horizon_fast.VARIANTS`` (the reduced horizon model, real-time
iteration, ...).  Both run the measured phase alike: the horizon model's
load is linked to the observer's (``CausalState.link``).

Units: SI; k in N m s/rad, times in s.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..plant import plant as _plant
from . import horizon_fast as _hf
from . import receding as _rh

#: the decision of today's law, by name: the full model, L-BFGS-B
FULL = "full"

#: the decision of mode receding when ``law_params`` name none: the reduced
#: horizon model (modes <= 400 Hz, the motor in the adjoint) on the compiled
#: horizon kernel, one real-time iteration per decision, a first plan before
#: the switch-on (H = 40); with the measured phase it meets issue 22's goal
#: at load phase 0 on both rigs (docs/control.md section 9.8, "The default
#: decision"); "reduced-rti-prep" is the same decision on the generic kernel
DEFAULT_DECISION = "compiled-rti-prep"


def decisions() -> tuple[str, ...]:
    """The names law parameter ``decision`` takes: "full", then the fast
    variants (``horizon_fast.VARIANTS``)."""
    return (FULL, *_hf.VARIANTS)


def decision_settings(decision: str) -> _rh.RecedingSettings:
    """The horizon settings a decision runs by default: ``receding.
    DEFAULT_SETTINGS`` with the variant's changes (e.g. its horizon)."""
    if decision == FULL:
        return _rh.DEFAULT_SETTINGS
    return replace(_rh.DEFAULT_SETTINGS, **_hf.VARIANTS[decision][1])


#: law parameter ``lead_s``'s default: one actuator lag less one control period
AUTO = "auto"


def _whole(name, v):
    if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
        raise ValueError(f"law_params.{name}: must be a whole number >= 1, got {v!r}")


class Receding:
    """Mode ``receding`` as a law of ``control.plugin``'s protocol
    (``control.registry.LAWS``): what the controller node and the batch
    runs (``control.controllers.make_controller``) run alike.

    A state law on what a rig measures: each state's ``Measured`` (t [s]
    since the switch-on, the cross-sections' speeds, the ring speeds
    [rad/s], the tool's angle from its index mark [rad] when the rig has
    one, ``sensing.tool_index``) updates the observer ``model`` of
    ``CausalState`` (the plant's model run from the switch-on at t = 0 with
    the commands, corrected by the Kalman gain on the measured speeds); a
    new horizon is optimised every actuator lag and its first interval held
    in between (``CausalLaw`` at the context's control period).

    Parameters (the controller's ``law_params``, compare's ``--law-params``):
    decision : how a horizon is optimised: "full" (the full plant model,
        L-BFGS-B, ``receding.RecedingLaw``) or a name of
        ``horizon_fast.VARIANTS`` (e.g. "reduced-rti-motor-prep": the
        reduced model, one real-time iteration per decision, a first plan
        before the switch-on); default ``DEFAULT_DECISION``;
    horizon : intervals per decision [-] (None: the decision's, 40 unless
        the variant names another, e.g. "-H20");
    max_iter : L-BFGS-B iterations per decision [-] (None: the decision's,
        5; the real-time-iteration variants do not use it);
    past_s : fixed past of the local window [s] (0.25);
    delay_s : the actuator + transport delay of a command beyond the
        actuator's lag, as configured [s] (0; rounded to whole actuator
        lags, ``RecedingSettings.delay_intervals``);
    lead_s : a transport delay shorter than one actuator lag, in whole
        control periods [s], or "auto" (the default): each decision is made
        that much before its instant from the observer's state predicted
        over it (``receding.CausalLaw.set_lead``), and its command declares
        the instant (``planned_delay_s``), where a device with timed
        commands applies it (``control.timing``), so a transport delay up to
        the lead does not move it.  "auto": one actuator lag less one
        control period (4 ms at the rigs' 5 ms lag and 1 ms), 0 with
        ``delay_s`` or without observer "model"; 0: decide at the instant
        (the law before 2026-12-25);
    estimate_lead : the lead follows the command's delay estimated online
        from the rings' response (``receding.OnlineDelay``), from ``lead_s``
        until it has settled (False);
    phase : "measured" (default: the load-step phase from the tool's index,
        the mean load until it is seen) or "given" (the rig's own load
        phase, the batch law of docs/control.md section 9.8).
    k in N m s/rad.

    make : a controller factory ``make(rig, period_s=..., r_off=...) ->
        CausalLaw`` that replaces the above (None: built from them).
    """

    wants = "state"
    needs_ring_speeds = True
    #: the observer takes the time between states from their t, so the
    #: controller may answer only the newest of a backlog (``control.plugin``)
    answers_newest = True

    def __init__(self, horizon: int | None = None, max_iter: int | None = None,
                 past_s: float = _rh.DEFAULT_SETTINGS.past_s, delay_s: float = 0.0,
                 phase: str = "measured", decision: str = DEFAULT_DECISION, make=None,
                 lead_s: float | str = AUTO, estimate_lead: bool = False):
        if not isinstance(decision, str) or decision not in decisions():
            raise ValueError(f"law_params.decision: must be one of {list(decisions())}, "
                             f"got {decision!r}")
        _whole("horizon", horizon)
        _whole("max_iter", max_iter)
        for name, v in (("past_s", past_s), ("delay_s", delay_s), ("lead_s", lead_s)):
            if name == "lead_s" and isinstance(v, str) and v == AUTO:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 0 \
                    or not np.isfinite(v):
                also = ' or "auto"' if name == "lead_s" else ""
                raise ValueError(f"law_params.{name}: must be a number >= 0 [s]{also}, "
                                 f"got {v!r}")
        if phase not in _rh.PHASES:
            raise ValueError(f"law_params.phase: must be one of {_rh.PHASES}, got {phase!r}")
        base = decision_settings(decision)
        self.decision = decision
        self.horizon = base.horizon if horizon is None else int(horizon)
        self.max_iter = base.max_iter if max_iter is None else int(max_iter)
        self.past_s, self.delay_s, self.phase = float(past_s), float(delay_s), phase
        self.lead_s = AUTO if isinstance(lead_s, str) else float(lead_s)
        if not isinstance(estimate_lead, bool):
            raise ValueError(f"law_params.estimate_lead: must be true or false, got "
                             f"{estimate_lead!r}")
        self.estimate_lead = estimate_lead
        self.make = make

    def settings(self, tau: float) -> _rh.RecedingSettings:
        """The RecedingSettings for an actuator lag ``tau`` [s]."""
        n = int(round(self.delay_s / tau))
        if n >= self.horizon:
            raise ValueError(f"law_params.delay_s: {self.delay_s} s is {n} lags, not less "
                             f"than the horizon of {self.horizon}")
        return replace(decision_settings(self.decision), horizon=self.horizon,
                       max_iter=self.max_iter, past_s=self.past_s, delay_intervals=n)

    def start(self, context) -> None:
        self.rig = context.rig
        self.period_s = float(context.control_period_s)
        self.r_off = _rh.off_rms(self.rig)
        tau = float(np.max(_plant.Plant(self.rig).bank.lag_s))
        self.s = self.settings(tau)
        self.reset()
        d = self.law.est.d
        self.needs_sensors = tuple(dict.fromkeys((*d.sensor_names, "motor", "tool")))

    def reset(self) -> None:
        """A new run: the observer and the horizon from the switch-on."""
        self.law = self._build()

    def _build(self):
        """A new CausalLaw of this law's parameters (from the switch-on)."""
        if self.make is not None:
            return self.make(self.rig, period_s=self.period_s, r_off=self.r_off)
        if self.decision == FULL:
            law = _rh.make_controller(self.rig, self.s, period_s=self.period_s,
                                      r_off=self.r_off, phase=self.phase)
        else:
            law = _hf.make_controller(self.rig, self.decision, self.s, period_s=self.period_s,
                                      r_off=self.r_off, phase=self.phase, changes=False)
        lead = self.lead_for(law)
        if lead or self.estimate_lead:
            try:
                law.set_lead(lead, estimate=self.estimate_lead)
            except ValueError as exc:
                raise ValueError(f"law_params.lead_s: {exc}") from None
        return law

    def lead_for(self, law) -> float:
        """The lead [s] of ``law`` (a CausalLaw): ``lead_s``, or for "auto"
        one actuator lag less one control period (0 with a whole-lag delay
        ``delay_s`` or an observer other than "model")."""
        if self.lead_s != AUTO:
            return float(self.lead_s)
        if self.s.delay_intervals or law.est.observer != "model":
            return 0.0
        return max(0, int(law.every) - 1) * float(law.period_s)

    def warm_up(self) -> None:
        """Pay a process's first-time costs before the first state
        (``control.plugin``): one decision of a throwaway law on the rig at
        rest at t = 0 (speeds 0, no angle measured), which leaves this law
        as started.  A process's first decision took 15-16 ms against 1.7
        ms for the next law's first (numba's first dispatch, first
        allocations; measured 2026-12-24): in a realtime graph the first
        command came 15-25 ms after the switch-on."""
        from ..control.feedback import Measured

        names = tuple(self.needs_sensors)
        nd = len(self.rig.dampers)
        self._build()(Measured(0.0, names, np.zeros(len(names)), np.zeros(nd),
                               np.full(len(names), np.nan)))

    @property
    def planned_delay_s(self) -> float:
        """How long after the last state answered its command is planned to
        act [s] (``control.plugin``): the decision's instant plus the delay
        it plans for (``delay_s`` in whole actuator lags), less the state's
        time; 0 without a planned delay, and between decisions once it acts."""
        law = getattr(self, "law", None)
        if getattr(law, "t_applies", None) is None:
            return 0.0
        return max(0.0, float(law.t_applies) - float(law.t))

    def decision_cost(self) -> dict:
        """What this run's decisions cost (``receding.decision_cost``): their
        count and the p50 / p99 / max of each decision's CPU time on its
        thread and its wall time [s] (the controller node's statistics line
        at stop; bench/bench_graph.py reads it)."""
        inner = getattr(getattr(self, "law", None), "law", None)
        if inner is None or not hasattr(inner, "stats"):
            return {"decisions": 0}
        return _rh.decision_cost(inner.stats, inner.i)

    def command(self, x):
        return self.law(x)
