"""Receding-horizon (model-predictive) semi-active control, measured.

At every decision instant t_i = i tau (tau = the actuator's lag, 5 ms on
the rigs), from a state y_i of the plant, the next H intervals of the
command K[i..i+H-1] (piecewise constant, in [k_min, k_max]) are optimised
on a model of the plant, the first interval is applied, and the horizon
moves on by one interval (warm start: the previous solution shifted by one).
The model is the plant itself (``plant.Plant``'s kernel, actuator lag
included) and the gradient its discrete adjoint (``plant.adjoint``), so the
only differences to the offline limit (``optimal.limit``) are the
horizon and the objective.

Objective: the paper's measure restricted to a sliding window.  The
measure is D = (I - F) T over 0-1 s with F a zero-phase low-pass (a
non-causal filter, ``analysis.measures``).  Over the local window
[max(0, t_i - past), min(t_i + H tau, window end)] the same filter
operator A_loc = I - F_loc (``limit.filter_operator`` of the local length)
is applied to the torques T_loc of the three segments: the past rows are
those already run (fixed), the future rows the model's prediction, and

    J_i = 100^2 mean(D_loc^2) / R_off^2        (% of off, squared)

is minimised over the future intervals (the past rows' D still depends on
the future through the zero-phase filter, so they stay in the sum).  At the
window's end the local window ends where the measure's does, with the same
mirror extension; at its start, where it starts, with the same odd
extension.  ``past_s`` (a few periods of the filter's cut-off) keeps the
artificial start of the local window away from the decision instant.

State the model starts from:

* ``oracle``: the true plant's state at t_i (full knowledge; bounds what
  any receding-horizon law can reach on this plant);
* ``kalman`` (``CausalState``): what a rig can know: the measured speeds
  of ``drive_state`` (cross-sections, rings), the switch-on time and the
  supply (nameplate): the modal state from the feedback law's Kalman
  observer (``control.feedback``), the rigid-body angle from the measured
  tool speed, the motor's electrical state from its own model driven by
  the known supply and the measured motor speed, k_eff from the commands
  through the known lag;
* ``model`` (``CausalState(observer="model")``): the plant's own model
  propagated from the switch-on with the commands, its low modes corrected
  by the same Kalman gain on the measured speeds.

``MixedState`` replaces parts of the true state by the estimate's (what
each part costs); ``optimal.receding_mode.Receding`` is mode
``receding`` of the control registry (this law, or ``horizon_fast``'s
faster decision of it); ``experiments.receding_study`` has the measurements of
docs/control.md section 9.8.

Time: the horizon model starts at t = 0 of its own clock; the supply's
phase is advanced by omega_s t_i (motor parameter ``supply_phase_rad``, the
only explicit time dependence of the plant), so the model's supply equals
the plant's at every instant.

Units: SI; k in N m s/rad, times in s, torques in N m; measures in %.
"""
from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..analysis.measures import WINDOW_S
from ..model.lines import first_elastic_hz
from ..plant import plant as _plant
from ..plant.adjoint import Sensitivity, integration_step
from .limit import filter_operator, rig_variant

#: motor parameter indices (``plant.motor.MotorParams.as_array``)
_I_OMEGA_S, _I_PHASE = 1, 19
#: load parameter indices (``plant.load.LoadParams.as_array``)
_L_TYPE, _L_MN, _L_Z, _L_K, _L_SCALE, _L_PHASE = 0, 1, 3, 4, 5, 6
#: the load-step phase of the causal law's model: the rig's, or measured (index)
PHASES = ("given", "measured")


def set_mean_load(arr, pl0) -> None:
    """Make the load array ``arr`` eq. 12's mean over a revolution (load
    type "proportional" with M_n m(z) scale) of the step load ``pl0``
    (``LoadParams.as_array``); a load that is not "step" is left as ``pl0``."""
    from ..plant.load import LOAD_TYPES, mean_factor

    arr[:] = pl0
    if int(pl0[_L_TYPE]) == LOAD_TYPES.index("step"):
        arr[_L_TYPE] = float(LOAD_TYPES.index("proportional"))
        arr[_L_MN] = pl0[_L_MN] * mean_factor(float(pl0[_L_Z])) * pl0[_L_SCALE]


def set_step_load(arr, pl0, phase_rad: float) -> None:
    """Make ``arr`` the load ``pl0`` with the step phase ``phase_rad`` [rad]."""
    arr[:] = pl0
    arr[_L_PHASE] = float(phase_rad)


@dataclass(frozen=True)
class RecedingSettings:
    """horizon : H, intervals optimised per decision [-]; past_s : fixed past
    rows in the local window [s]; max_iter : L-BFGS-B iterations per
    decision; interval_s : decision period = interval length [s] (None: the
    actuator lag); window_s : end of the measure's window [s];
    output_rate_hz : row rate of the model's torques [Hz] (the measure's);
    delay_intervals : a known transport delay of the command, in intervals
        [-]: the first ``delay_intervals`` intervals of the horizon hold the
        commands already sent (fixed), and the decision returned is the one
        that will act after them."""

    horizon: int = 20
    past_s: float = 0.25
    max_iter: int = 5
    interval_s: float | None = None
    window_s: float = WINDOW_S
    output_rate_hz: float = 2000.0
    delay_intervals: int = 0


class HorizonModel:
    """The plant over H intervals from any state, with its adjoint.

    ``torques(y0, t0, K)``: segment torques (H spi_rows + 1, n_seg) [N m]
    of the model run from the state y0 at time t0 [s] with K (H, nd); row 0
    is y0's.  ``grad_K(gT)``: dJ/dK (H, nd) for dJ/dT = gT of the last run.
    ``plant``: the model's Plant (default: the rig's on ``line``).
    """

    def __init__(self, rig, horizon: int, tau: float, output_rate_hz: float = 2000.0,
                 line=None, plant=None):
        self.plant = _plant.Plant(rig, line=line) if plant is None else plant
        self.H, self.tau = int(horizon), float(tau)
        self.sens = Sensitivity(self.plant, self.H * self.tau, output_rate_hz,
                                control_period_s=self.tau)
        self.spi = self.sens.steps_per_control
        self.rows_per_interval = int(round(self.tau * output_rate_hz))
        self._P0 = self.sens.P
        self.nd = self.plant.nd
        self.k_min, self.k_max = self.plant.bank.k_min.copy(), self.plant.bank.k_max.copy()

    def _at_time(self, t0: float) -> None:
        pm = self._P0.pm.copy()
        pm[_I_PHASE] += pm[_I_OMEGA_S] * float(t0)
        self.sens.P = self._P0._replace(pm=pm)

    def torques(self, y0, t0: float, K) -> np.ndarray:
        self._at_time(t0)
        self.sens.y0 = np.asarray(y0, dtype=float)
        return self.sens.torques(np.repeat(np.asarray(K, float), self.spi, axis=0))

    def state_after(self, intervals: int = 1) -> np.ndarray:
        """The model's state after ``intervals`` of the last run."""
        return self.sens.Y[intervals * self.spi].copy()

    def grad_K(self, gT) -> np.ndarray:
        gk = self.sens.gradient(gT)
        return gk.reshape(self.H, self.spi, self.nd).sum(axis=1)


class LocalMeasure:
    """The paper's measure over a sliding local window (module docstring).

    ``value_grad(T_past, T_future)``: (J, dJ/dT_future) with T_past the
    fixed rows up to and including the decision instant's, T_future the
    predicted rows after it (those beyond the window's end are ignored).
    """

    def __init__(self, rate_hz: float, fc: float, r_off: float, window_s: float):
        self.rate_hz, self.fc, self.r_off = float(rate_hz), float(fc), float(r_off)
        self.n_window = int(round(window_s * rate_hz)) + 1
        self._A = {}

    def A(self, n: int) -> np.ndarray:
        if n not in self._A:
            self._A[n] = filter_operator(n, self.rate_hz, self.fc)
        return self._A[n]

    def value_grad(self, T_past, T_future, row_past0: int):
        """row_past0: global row index of T_past[0] (for the window's end)."""
        n_f = max(0, min(len(T_future), self.n_window - row_past0 - len(T_past)))
        T = np.vstack([T_past, T_future[:n_f]])
        A = self.A(len(T))
        D = A @ T
        c = 1e4 / (self.r_off ** 2 * D.size)
        J = c * float(np.sum(D * D))
        g = 2.0 * c * (A.T @ D)
        gf = np.zeros_like(T_future)
        gf[:n_f] = g[len(T_past):]
        return J, gf


#: per-decision statistics a law keeps (the newest; 500 s of decisions at 5 ms)
STATS_KEPT = 100_000


def decision_stats() -> dict:
    """The per-decision statistics of a receding law, bounded: the newest
    ``STATS_KEPT`` of each (``wall_s``, ``thread_cpu_s`` [s], ``J``, ``nfev``)."""
    return {k: deque(maxlen=STATS_KEPT) for k in ("wall_s", "thread_cpu_s", "J", "nfev")}


def decision_cost(stats: dict, decisions: int) -> dict:
    """What a law's decisions cost: their count, and the p50 / p99 / max of
    the decision's CPU time on its own thread and its wall time [s] over the
    newest ``STATS_KEPT`` (empty statistics: the count only)."""
    out = {"decisions": int(decisions)}
    for key, name in (("thread_cpu_s", "cpu"), ("wall_s", "wall")):
        x = np.asarray(stats.get(key, ()), float)
        if x.size:
            p50, p99 = np.percentile(x, [50, 99])
            out.update({f"{name}_p50_s": float(p50), f"{name}_p99_s": float(p99),
                        f"{name}_max_s": float(x.max())})
    return out


class PastRows:
    """The torque rows [N m] of the applied intervals, (n_seg,) each, row 0 at
    t = 0 on the output grid, of which only the newest ``keep`` are held:
    ``len`` and the row index returned by :meth:`window` count from t = 0, as
    if every row were kept.  (Holding every row kept each decision's whole
    predicted array alive, about 10 kB per decision: 7 GB per hour of a
    realtime graph at 5 ms per decision.)  A row added is a copy."""

    def __init__(self, keep: int):
        if keep < 1:
            raise ValueError(f"keep must be >= 1, got {keep}")
        self.keep = int(keep)
        self._rows: list = []
        self._first = 0          # the row index of self._rows[0]

    def __len__(self) -> int:
        return self._first + len(self._rows)

    def __setitem__(self, i: int, row) -> None:
        if i != -1:
            raise IndexError("only the newest row (-1) can be replaced")
        self._rows[-1] = np.array(row, float)

    def append(self, row) -> None:
        self._rows.append(np.array(row, float))
        self._trim()

    def extend(self, rows) -> None:
        block = np.array(rows, float)      # one copy: none of the caller's array is held
        self._rows.extend(block.reshape(len(block), -1) if block.size else ())
        self._trim()

    def drop_last(self, n: int) -> None:
        """Remove the newest ``n`` rows (no more than are held)."""
        if n > len(self._rows):
            raise IndexError(f"cannot drop {n} rows: {len(self._rows)} are held")
        del self._rows[len(self._rows) - n:]

    def window(self, n: int):
        """(the newest ``n`` rows, at most, as an (m, n_seg) array; the row
        index of its first row).  At least ``keep`` rows are held after a
        trim, so a window of n rows is there while no more than keep - n
        were dropped since (the law: its local window, after one interval's
        drop)."""
        if n > self.keep:
            raise ValueError(f"a window of {n} rows, but only {self.keep} are kept")
        if n > len(self._rows) and self._first:
            raise ValueError(f"a window of {n} rows, but only {len(self._rows)} are held "
                             "(more were dropped since the last trim)")
        i0 = max(0, len(self._rows) - n)
        return np.asarray(self._rows[i0:]), self._first + i0

    def _trim(self) -> None:
        if len(self._rows) > 2 * self.keep:        # amortised: trim by halves
            cut = len(self._rows) - self.keep
            del self._rows[:cut]
            self._first += cut


class RecedingLaw:
    """``callable(Sample) -> k`` for ``plant.simulate`` with control period
    tau: one horizon optimisation per call.

    state_source : ``callable(sample, law) -> (y, t)``: the state the model
        starts from and its time [s] (``OracleState``, ``CausalState``).
    The past rows are the model's own torques of the intervals applied
    (for the oracle the true ones to round-off; the newest held only,
    ``PastRows``).  ``stats`` collects, per decision, its wall time and CPU
    time on its thread [s], J and the evaluations (the newest
    ``STATS_KEPT``; ``decision_cost``).
    """

    def __init__(self, rig, settings: RecedingSettings, state_source, r_off: float,
                 fc: float | None = None, line=None):
        self.rig = rig
        self.s = settings
        pl = _plant.Plant(self.rig)
        tau = settings.interval_s or float(np.max(pl.bank.lag_s))
        self.model = HorizonModel(self.rig, settings.horizon, tau, settings.output_rate_hz,
                                  line)
        fc = fc if fc is not None else 0.25 * first_elastic_hz(self.model.plant.line)
        self.measure = LocalMeasure(settings.output_rate_hz, fc, r_off, settings.window_s)
        self.source = state_source
        self.n_past = int(round(settings.past_s * settings.output_rate_hz))
        # the torques of the applied intervals, row 0 at t = 0: the newest ones the
        # local window and a late decision's re-write (_rows_since) need
        self.rows = PastRows(self.n_past + 2 * self.model.rows_per_interval + 1)
        self.K = None           # (H, nd) warm start
        self.i = 0
        self.stats = decision_stats()
        self.lo = np.log(self.model.k_min)
        self.hi = np.log(self.model.k_max)
        self.n_fixed = int(settings.delay_intervals)
        if not 0 <= self.n_fixed < self.model.H:
            raise ValueError("need 0 <= delay_intervals < horizon")
        # the commands sent but not acting yet (the device starts at k_min)
        self.sent = [self.model.k_min.copy() for _ in range(self.n_fixed)]
        self._t_decided = None  # time of the last decision [s]
        self._T_last = None     # its predicted rows
        self.late_decisions = 0  # decisions not one interval after the last one

    def _past(self):
        """(the past rows of the local window, (n_past + 1, n_seg) at most, the
        newest being the decision instant's; the row index of the first), or
        (None, 0) before the first decision."""
        if not self.rows:
            return None, 0
        return self.rows.window(self.n_past + 1)

    def decide(self, y, t0):
        from scipy.optimize import minimize

        m, H, nd, nf = self.model, self.model.H, self.model.nd, self.n_fixed
        if self.K is None:
            self.K = np.tile(np.sqrt(m.k_min * m.k_max), (H, 1))
        past, r0 = self._past()
        fixed = np.asarray(self.sent, float).reshape(nf, nd)
        nfree = H - nf

        def full(u):
            return np.vstack([fixed, np.exp(u.reshape(nfree, nd))])

        def fun(u):
            K = full(u)
            T = m.torques(y, t0, K)
            # the decision instant's row from the state the model starts from
            Tp = T[:1] if past is None else np.vstack([past[:-1], T[:1]])
            J, gf = self.measure.value_grad(Tp, T[1:], r0)
            gT = np.zeros_like(T)
            gT[1:] = gf
            return J, (m.grad_K(gT) * K)[nf:].ravel()

        u0 = np.clip(np.log(self.K[nf:]), self.lo, self.hi).ravel()
        res = minimize(fun, u0, jac=True, method="L-BFGS-B",
                       bounds=list(zip(np.tile(self.lo, nfree), np.tile(self.hi, nfree))),
                       options=dict(maxiter=int(self.s.max_iter), maxcor=20))
        K = np.clip(full(res.x), m.k_min, m.k_max)
        T = m.torques(y, t0, K)
        return K, T, float(res.fun), int(res.nfev)

    def _rows_since(self, t0: float) -> None:
        """A decision at ``t0`` [s] that is not one interval after the last
        one (a realtime graph that left states out, ``CausalLaw``): the past
        rows since the last decision are its plan's prediction over the time
        that actually passed (the rows stay on the 2 kHz grid from t = 0),
        and the warm start moves on by every further whole interval passed.
        One interval later (every batch and lockstep run): nothing changes."""
        if self._t_decided is None:
            return
        rpi = self.model.rows_per_interval
        m = int(round((float(t0) - self._t_decided) * rpi / self.model.tau))
        if m == rpi or m < 1:
            return
        self.late_decisions += 1
        T = self._T_last
        self.rows.drop_last(rpi)
        self.rows.extend(T[1:m + 1])
        self.rows.extend([T[-1]] * max(0, m - (len(T) - 1)))
        for _ in range(max(0, int(round(m / rpi)) - 1)):
            self.K = np.vstack([self.K[1:], self.K[-1:]])

    def __call__(self, sample):
        t_start, c_start = time.perf_counter(), time.thread_time()
        y, t0 = self.source(sample, self)
        self._rows_since(t0)
        K, T, J, nfev = self.decide(y, t0)
        rpi = self.model.rows_per_interval
        if not self.rows:
            self.rows.append(T[0])
        self.rows[-1] = T[0]
        self.rows.extend(T[1:rpi + 1])
        self._t_decided, self._T_last = float(t0), T
        self.K = np.vstack([K[1:], K[-1:]])
        nf = self.n_fixed
        self.applied = K[0].copy()          # what acts over this interval
        self.sent = [k.copy() for k in K[1:nf + 1]]
        self.i += 1
        self.stats["wall_s"].append(time.perf_counter() - t_start)
        self.stats["thread_cpu_s"].append(time.thread_time() - c_start)
        self.stats["J"].append(J)
        self.stats["nfev"].append(nfev)
        return K[nf].copy()


class OracleState:
    """The true plant's state (full knowledge): ``plant`` is the Plant the
    run integrates (``simulate(plant=...)``)."""

    def __init__(self, plant):
        self.plant = plant

    def __call__(self, sample, law):
        return self.plant.state, float(sample.t)


def off_rms(rig, settings: RecedingSettings = RecedingSettings()) -> float:
    """R_off: the pooled dynamic RMS [N m] of the uncontrolled run (as the
    limit's normalisation)."""
    from .limit import LimitProblem, LimitSettings

    return LimitProblem(rig, LimitSettings(max_iter=0, starts=())).r_off


def run_oracle(rig, settings: RecedingSettings = RecedingSettings(),
               duration_s: float = WINDOW_S):
    """One start-up under the receding-horizon law on the true state.
    Returns (Trace, law)."""
    plant = _plant.Plant(rig)
    law = RecedingLaw(rig, settings, OracleState(plant), off_rms(rig, settings))
    tr = _plant.simulate(rig, duration_s=duration_s, controller=law,
                         control_period_s=law.model.tau, plant=plant)
    return tr, law


class CausalState:
    """The state a real rig can know, at every control period T (1 ms).

    * modes 1..m (angles) and 0..m (speeds): the feedback law's steady-state
      Kalman observer (``control.feedback.design``; its measurement update
      at t is the estimate); modes above m: 0;
    * the rigid-body angle: from the tool's angle, the measured tool speed
      integrated (``_tool_angle_step``: trapezoidal for ideal speeds, the
      count differences summed, exactly, for an encoder's), so that
      b_tool . q is the tool angle (eq. 12's steps depend on it);
    * ring speeds: measured; k_eff: the commands through the known lag;
    * the motor's electrical state: its own model (``plant.motor``) run
      from the switch-on with the known supply and the measured motor speed
      (linear between samples, RK4 in ``substeps`` per period).

    ``observer="model"`` instead: the whole state propagated by the plant's
    own model over each period with the held command (its loads from its
    motor and tool models, not Gauss-Markov processes), its modes 0..m
    corrected by the same Kalman gain on the innovation of the measured
    speeds, the rings set to the measured ring speeds.  With an exact model
    and the known switch-on the innovation stays at round-off: the state is
    then known without measurement, and the correction is what is left
    against model errors.

    ``phase`` (observer "model"): "given" (the model rig's load phase, as
    above) or "measured": the load-step phase is not known at the start;
    until the tool's index mark is seen, the model's tool load is eq. 12's
    mean ((M_n/Omega_n) Omega_r, load type "proportional"); at the first
    state whose tool ``sensor_angles`` entry (the angle alpha from the index
    mark, ``model.sensing.tool_index_angle``) is finite, the mark's angle from
    the standstill is theta* = theta_tool - alpha (theta_tool: the measured
    tool speed integrated, above; with an encoder theta_tool - alpha is the
    mark's count's angle 2 pi floor(theta_mark 4 lines / 2 pi) / (4 lines)
    exactly, and half a count is added, the middle of where the mark can
    be: |error| <= pi / (4 lines)), the phase phi = -k theta* mod 2 pi
    (the mark assumed at the zero of the steps, sgn(sin(k theta_r + phi))),
    the model's load (and that of every array in ``linked``, the horizon
    model's) becomes eq. 12 at phi, and the observer is replayed from the
    switch-on over the states and commands so far with it.  A rig without
    an index never measures the phase: the mean load throughout.
    ``phase_rad`` / ``index_t`` : the measured phase [rad] and when [s].

    ``__call__(sample, law)`` returns (y, t) at the last ``update``.
    """

    def __init__(self, rig, period_s: float = 1e-3, gains=None, substeps: int = 10,
                 observer: str = "kalman", line=None, phase: str = "given"):
        if observer not in ("kalman", "model"):
            raise ValueError("observer must be 'kalman' or 'model'")
        if phase not in PHASES:
            raise ValueError(f"phase must be one of {PHASES}, not {phase!r}")
        if phase == "measured" and observer != "model":
            raise ValueError("phase 'measured' needs observer 'model'")
        self.observer = observer
        self.phase = phase
        from ..control import feedback as _fb

        self.d = _fb.rig_design(rig, gains, period_s=period_s, line=line)
        self.plant = _plant.Plant(rig, line=line)   # the model's constants
        # the step simulate takes at this period with 2 kHz rows
        self.plant.dt = integration_step(self.plant, 1.0 / 2000.0, period_s)
        P = self.plant.params
        self.n, self.nd, self.ne = self.plant.n, self.plant.nd, self.plant.ne
        self.bt = np.asarray(P.bt, float)
        self.pm = np.asarray(P.pm, float)
        self.motor_rhs = self.plant.motor.rhs_py
        self.T, self.sub = float(period_s), int(substeps)
        self.z = np.zeros(self.d.Ad.shape[0])
        self.zf = self.z.copy()
        self.k_eff = np.zeros(self.nd)
        self.xe = np.array(self.plant.motor.x0, dtype=float)
        self.theta_tool = 0.0
        # how the tool's speed integrates to its angle (``_tool_angle_step``)
        sensing = getattr(rig, "sensing", None)
        self.count_speeds = bool(sensing is not None and sensing.real
                                 and "tool" in sensing.encoders)
        #: half a count of the tool encoder [rad] (0 for ideal speeds): the
        #: mark's expected place inside its count
        self._half_count = (float(np.pi / sensing.counts_per_rev) if self.count_speeds
                            else 0.0)
        self.prev = None            # (t, omega_motor, omega_tool) of the last sample
        self.rings = np.zeros(self.nd)
        self.t = 0.0
        self._rows = None
        self.linked = []            # load arrays switched with the observer's (horizon model)
        self.phase_rad = None
        self.index_t = None
        self._history = []          # (t, y, rings, k) per period, for the replay
        self._pl0 = np.array(self.plant.params.pl, dtype=float)
        self._k_adv = None          # the command of the last time update
        self.gaps = 0               # states that came more than one period after the last
        if phase == "measured":
            self._k_load = float(self._pl0[_L_K])
            set_mean_load(self.plant.params.pl, self._pl0)

    def link(self, load_array) -> None:
        """Switch ``load_array`` (a kernel's ``pl``) with the observer's load."""
        if self.phase == "measured":
            set_mean_load(load_array, self._pl0)
            if self.phase_rad is not None:
                set_step_load(load_array, self._pl0, self.phase_rad)
        self.linked.append(load_array)

    def _index(self, sample) -> None:
        """The index mark seen (``phase`` "measured"): the phase, then the replay."""
        ang = np.asarray(getattr(sample, "sensor_angles", ()), float)
        if ang.size <= self._it or not np.isfinite(ang[self._it]):
            return
        theta_mark = self.theta_tool - float(ang[self._it]) + self._half_count
        self.phase_rad = float((-self._k_load * theta_mark) % (2.0 * np.pi))
        self.index_t = float(sample.t)
        for arr in [self.plant.params.pl, *self.linked]:
            set_step_load(arr, self._pl0, self.phase_rad)
        if hasattr(self, "yhat"):
            del self.yhat
            for t, y, rings, k in self._history:
                self._catch_up(t)
                self.t = t
                self._model_update(y, rings)
                self.advance(k, _log=False)

    def _catch_up(self, t: float) -> None:
        """Observer "model": a state more than one period after the last one
        (states left out: a realtime plant that skipped them, or a
        controller that answered only the newest of a backlog): the model
        propagated on from the end of the last time update to ``t`` [s] with
        the command of that update held, before the measurement update.  A
        state one period on (every batch and lockstep run): nothing."""
        if self.observer != "model" or not hasattr(self, "yhat"):
            return
        gap = float(t) - (self.t + self.T)
        if gap <= 0.5 * self.T:
            return
        self.gaps += 1
        self.yhat = self.propagate(self.yhat, self.t + self.T, [(gap, self._k_adv)])

    def propagate(self, y, t: float, pieces) -> np.ndarray:
        """The model's state ``y`` at ``t`` [s] run on over ``pieces``, one
        after the other: (duration [s], the command held over it) (observer
        "model"; the model's plant is the integrator, its own state is not
        kept); returns the new state."""
        p = self.plant
        p._y[:] = y
        p._t_base, p._steps = t, 0
        for duration_s, k_cmd in pieces:
            p.advance(duration_s, k_cmd)
        return p.state

    def _tool_angle_step(self, w_before, w_now, dt):
        """The tool's angle gained over the period [rad] from its speeds
        [rad/s] at its two ends, dt [s] apart.  Ideal sensing (the speed at
        the instant): the trapezoid, (w_before + w_now) dt / 2.  An encoder
        (``sensing.model: rig`` with the tool among ``encoders``): the
        published speed is the count difference over the period ending now,
        2 pi (c - c_before) / (4 lines T) (``model.sensing.count_speed``),
        so w_now dt is that difference's angle and the sum over the run is
        the quantised angle 2 pi (c - c_0) / (4 lines) exactly (c_0 = 0 at
        the standstill); the trapezoid instead lags it by about w T / 2."""
        if self.count_speeds:
            return w_now * dt
        return 0.5 * (w_before + w_now) * dt

    def _motor(self, t0, w0, w1):
        h = self.T / self.sub
        x, dx = self.xe, np.zeros(self.ne)
        for s in range(self.sub):
            t = t0 + s * h
            ks = []
            for c in (0.0, 0.5, 0.5, 1.0):
                xs = x if not ks else x + c * h * ks[-1]
                w = w0 + (w1 - w0) * (s + c) / self.sub
                self.motor_rhs(xs, t + c * h, 0.0, w, self.pm, dx)
                ks.append(dx.copy())
            x = x + h / 6.0 * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
        self.xe = x

    def update(self, sample, k_cmd=None):
        """The measurement update at ``sample`` (t, speeds, rings); returns
        the slips at the dampers [rad/s].  (``advance`` is the time update;
        k_cmd is not used here.)"""
        d = self.d
        names = tuple(sample.sensor_names)
        if self._rows is None:
            self._rows = [names.index(n) for n in d.sensor_names]
            self._im, self._it = names.index("motor"), names.index("tool")
        sp = np.asarray(sample.sensor_speeds, float)
        y = sp[self._rows]
        rings = np.asarray(sample.ring_speeds, float)
        t = float(sample.t)
        wm, wt = float(sp[self._im]), float(sp[self._it])
        if self.prev is not None:
            t_p, wm_p, wt_p = self.prev
            if self.observer != "model":   # the model observer's state carries the motor's
                self._motor(t_p, wm_p, wm)
            self.theta_tool += self._tool_angle_step(wt_p, wt, t - t_p)
        self.prev = (t, wm, wt)
        self.zf = self.z + d.L @ (y - d.H @ self.z)
        if self.phase == "measured" and self.phase_rad is None:
            self._index(sample)
        self._catch_up(t)
        self.rings, self.t = rings, t
        slip = y[d.damper_index] - rings
        self._slip = slip
        if self.observer == "model":
            self._model_update(y, rings)
            if self.phase == "measured" and self.phase_rad is None:
                self._pending = (t, y.copy(), rings.copy())
        return slip

    def _model_update(self, y_meas, rings):
        """Observer "model": the Kalman correction of the propagated state."""
        n, nd, nm = self.n, self.nd, self.d.n_modes
        if not hasattr(self, "yhat"):
            self.plant.reset()
            self.yhat = self.plant.state
        yh = self.yhat
        z = np.zeros(self.d.Ad.shape[0])
        z[:nm] = yh[1:nm + 1]
        z[nm:2 * nm + 1] = yh[n:n + nm + 1]
        if not hasattr(self, "_Cs"):       # the model's rows of the design's sensors
            names = list(self.plant.schema.sensor_names)
            self._Cs = self.plant.params.Cs[[names.index(s) for s in self.d.sensor_names]]
        dz = self.d.L @ (y_meas - self._Cs @ yh[n:2 * n])
        yh[1:nm + 1] += dz[:nm]
        yh[n:n + nm + 1] += dz[nm:2 * nm + 1]
        yh[2 * n:2 * n + nd] = rings
        self.zf = z + dz

    def advance(self, k_cmd, _log: bool = True):
        """The observer's time update with the command held over the period."""
        d = self.d
        self._k_adv = None if k_cmd is None else np.asarray(k_cmd, float).copy()
        if _log and getattr(self, "_pending", None) is not None:
            self._history.append((*self._pending, None if k_cmd is None
                                  else np.asarray(k_cmd, float).copy()))
            self._pending = None
        if self.observer == "model":
            self.yhat = self.propagate(self.yhat, self.t, [(self.T, k_cmd)])
            return
        k = np.zeros(self.nd) if k_cmd is None else np.asarray(k_cmd, float)
        self.z = d.Ad @ self.zf + d.Bd @ (-self.k_eff * self._slip)
        self.k_eff = k + (self.k_eff - k) * d.decay

    def __call__(self, sample, law):
        if self.observer == "model":
            return self.yhat.copy(), self.t
        nm, n, nd = self.d.n_modes, self.n, self.nd
        y = np.zeros(self.plant.ny)
        q, v = y[:n], y[n:2 * n]
        q[1:nm + 1] = self.zf[:nm]
        v[:nm + 1] = self.zf[nm:2 * nm + 1]
        q[0] = (self.theta_tool - self.bt[1:] @ q[1:]) / self.bt[0]
        y[2 * n:2 * n + nd] = self.rings
        y[2 * n + nd:2 * n + 2 * nd] = self.k_eff
        y[2 * n + 2 * nd:2 * n + 2 * nd + self.ne] = self.xe
        return y, self.t


class CausalLaw:
    """``callable(Sample) -> k`` for ``plant.simulate`` at the observer's
    period T (1 ms): the estimate is updated every call, a new horizon is
    optimised at the first state at or after each decision instant i tau
    (tau = every T: every ``every`` calls when no state is left out) and
    its first interval held in between.  With ``settings.delay_intervals``
    the law returns the decision that acts after the known delay, and its
    estimate runs with the command acting now.

    States may be left out (a realtime graph: skipped by the plant, or the
    controller answers only the newest of a backlog): the observer
    propagates over the time that passed (``CausalState._catch_up``), the
    decision is made at the first state after its instant and the past rows
    follow the time that passed (``RecedingLaw._rows_since``).
    ``t_applies`` [s]: when the last decision's returned command is planned
    to act (its instant plus the delay planned for); ``t`` [s]: the last
    state's time."""

    def __init__(self, rig, settings: RecedingSettings, r_off: float, period_s: float = 1e-3,
                 gains=None, observer: str = "kalman", line=None, phase: str = "given"):
        self.est = CausalState(rig, period_s, gains, observer=observer, line=line, phase=phase)
        self._dampers = tuple(rig.dampers)
        self.law = RecedingLaw(rig, settings, self.est, r_off, line=line)
        self.est.link(self.law.model._P0.pl)
        self.period_s = float(period_s)
        self.every = int(round(self.law.model.tau / period_s))
        self.calls = 0
        self.k = None
        self._next = 0          # the period index of the next decision instant
        self.t = 0.0
        self.t_applies = 0.0
        self.lead_periods = 0   # set_lead: the transport delay planned by prediction
        self.delay = None       # set_lead(estimate=True): OnlineDelay
        self._acting = None     # lead: the command the observer runs with
        self._pending = []      # lead: [(period index it acts from, command)], in time order

    def set_lead(self, lead_s: float, estimate: bool = False) -> None:
        """Plan for a transport delay shorter than one actuator lag,
        ``lead_s`` [s] (whole control periods), by prediction: each decision
        is made ``lead_s`` before its instant, from the observer's state
        propagated over ``lead_s`` with the command acting (the model
        observer's own plant model), and its horizon starts then; the
        observer runs with a returned command only from ``lead_s`` after the
        state it answers, as the plant gets it.  0: off (the law as
        without it, bit for bit).  ``estimate``: the lead follows the delay
        estimated online from the rings' response (``OnlineDelay``, from the
        states and this law's own commands), at each decision once it has
        settled, up to one lag less one period; ``lead_s`` until then."""
        lead = float(lead_s)
        n = int(round(lead / self.period_s))
        if not (np.isfinite(lead) and lead >= 0 and abs(n * self.period_s - lead) < 1e-9
                and n * self.period_s < self.law.model.tau - 1e-12):
            raise ValueError(f"lead_s must be whole control periods of {self.period_s:g} s, "
                             f">= 0 and less than the actuator lag {self.law.model.tau:g} s, "
                             f"not {lead_s!r}")
        if (n or estimate) and self.est.observer != "model":
            raise ValueError("lead_s needs observer 'model' (its state is propagated)")
        if estimate and self.law.n_fixed:
            raise ValueError("an estimated lead with delay_s (whole lags) is not supported: "
                             "the estimate would count the planned lags as transport delay")
        self.lead_periods = n
        self.delay = OnlineDelay(self._dampers, self.period_s, 2 * self.every) \
            if estimate else None
        self.law.source = _LeadSource(self) if (n or estimate) else self.est
        self._acting = self.law.model.k_min.copy()   # the device starts at k_min
        self._pending = []

    def __call__(self, sample):
        slip = self.est.update(sample, self.k)
        t = float(sample.t)
        n = int(round(t / self.period_s))
        if self.delay is not None:
            self.delay.update(n, slip, np.asarray(sample.ring_speeds, float))
        lead = self.lead_periods
        if self.delay is not None and self.k is not None and n + lead >= self._next:
            d = self.delay.estimate()
            if d is not None:
                lead = self.lead_periods = min(d, self.every - 1)
        if self.k is None or n + lead >= self._next:
            self.k = self.law(sample)
            self._next = ((n + lead) // self.every + 1) * self.every
            self.t_applies = t + self.law.n_fixed * self.law.model.tau + lead * self.period_s
            if lead or self.delay is not None:
                self._pending.append((n + lead, self.law.applied.copy()))
        self.calls += 1
        self.t = t
        if self.delay is not None:
            self.delay.command(n, self.k)
        if not lead and self.delay is None:
            self.est.advance(self.law.applied)
        else:
            while self._pending and n >= self._pending[0][0]:
                self._acting = self._pending.pop(0)[1]
            self.est.advance(self._acting)
        return self.k.copy()


class OnlineDelay:
    """A command's delay [control periods] estimated online from the rings'
    response (``receding_study.delay_estimate`` runs it over a record).  A ring
    turns only by its damper, J_r d(omega_r)/dt = k_eff s (eqs. 6-7), and
    k_eff follows the command through the damper's known first-order lag.
    For every candidate delay d of 0..``max_periods`` the ring-speed
    increments this predicts between two states (the commands acting d
    periods after they were returned, the slip the mean of the two states')
    are compared with the measured ones; the squared errors are summed with
    a forgetting time ``memory_s`` [s].  ``estimate()``: the d of the least
    error once ``settle_s`` [s] of states came (None before).  Only what a
    rig measures: the states' slips and ring speeds [rad/s], and the
    commands [N m s/rad] the law returned."""

    def __init__(self, dampers, period_s: float, max_periods: int,
                 memory_s: float = 0.2, settle_s: float = 0.01):
        self.T = float(period_s)
        self.J = np.array([d.ring_inertia_kgm2 for d in dampers], float)
        lag = np.array([d.lag_s for d in dampers], float)
        self.decay = np.exp(-self.T / np.maximum(lag, 1e-12))
        self.mean_w = np.where(lag > 0, lag / self.T * (1.0 - self.decay), 0.0)
        self.k_min = np.array([d.k_min for d in dampers], float)
        self.D = int(max_periods) + 1
        self.ke = np.zeros((self.D, len(dampers)))
        self.err = np.zeros(self.D)
        self.forget = float(np.exp(-self.T / memory_s))
        self.settle = int(round(settle_s / self.T))
        self.periods = 0            # periods of data so far
        self._n, self._k = [], []   # when each new command was returned, and it
        self._d = np.arange(self.D)
        self.prev = None            # (period index, slip, rings) of the last state

    def command(self, n: int, k) -> None:
        """The law returned ``k`` at period ``n`` (kept when it changed)."""
        if not self._k or not np.array_equal(self._k[-1], k):
            self._n.append(int(n))
            self._k.append(np.asarray(k, float).copy())
            if len(self._n) > 64:
                del self._n[0], self._k[0]
            self._n_arr = np.asarray(self._n)
            self._k_arr = np.vstack([self.k_min, *self._k])   # row 0: before the first

    def _acting(self, j: int) -> np.ndarray:
        """(D, nd): the command acting at period j for each candidate delay."""
        if not self._n:
            return np.broadcast_to(self.k_min, self.ke.shape)
        i = np.searchsorted(self._n_arr, j - self._d, side="right")
        return self._k_arr[i]

    def update(self, n: int, slip, rings) -> None:
        """A state at period ``n``: its slips and ring speeds [rad/s]."""
        n = int(n)
        slip, rings = np.asarray(slip, float), np.asarray(rings, float)
        prev, self.prev = self.prev, (n, slip.copy(), rings.copy())
        if prev is None or n <= prev[0]:
            return
        a, s0, r0 = prev
        s_mean = 0.5 * (s0 + slip)
        pred = np.zeros_like(self.ke)
        for j in range(a, n):
            K = self._acting(j)
            pred += self.T * (K + (self.ke - K) * self.mean_w) * s_mean / self.J
            self.ke = K + (self.ke - K) * self.decay
        e = np.sum((pred - (rings - r0)) ** 2, axis=1)
        if np.all(np.isfinite(e)):
            self.err = self.err * self.forget ** (n - a) + e
            self.periods += n - a

    def estimate(self) -> int | None:
        if self.periods < self.settle or not np.any(self.err > 0):
            return None
        return int(np.argmin(self.err))


class _LeadSource:
    """The state source of ``CausalLaw.set_lead``: the model observer's
    state propagated over the lead with the commands that act then (the one
    the observer runs with, then each decided one from when it acts; the
    observer itself is not moved), at its time plus the lead."""

    def __init__(self, ctrl: CausalLaw):
        self.ctrl = ctrl

    def __call__(self, sample, law):
        c, est = self.ctrl, self.ctrl.est
        if not hasattr(est, "yhat"):
            return est(sample, law)
        T = c.period_s
        n = int(round(est.t / T))
        end = n + c.lead_periods
        pieces, k, at = [], c._acting, n
        for n_act, k_next in c._pending:
            if n_act >= end:
                break
            if n_act > at:
                pieces.append(((n_act - at) * T, k))
                at = n_act
            k = k_next
        pieces.append(((end - at) * T, k))
        return est.propagate(est.yhat, est.t, pieces), end * T


def run_causal(rig, settings: RecedingSettings = RecedingSettings(),
               duration_s: float = WINDOW_S, period_s: float = 1e-3, gains=None,
               model_rig=None, observer: str = "kalman", line=None):
    """One start-up under the causal receding-horizon law (the model and
    observer built on ``model_rig``, default the rig itself, and on its
    hybrid ``line`` if given, e.g. a perturbed one).  Returns
    (Trace, CausalLaw)."""
    mrig = rig if model_rig is None else model_rig
    ctrl = CausalLaw(mrig, settings, off_rms(mrig, settings), period_s, gains, observer,
                     line)
    tr = _plant.simulate(rig, duration_s=duration_s, controller=ctrl, control_period_s=period_s)
    return tr, ctrl


#: the parts of the state ``MixedState`` can take from the causal estimate
STATE_PARTS = ("modal", "high", "angle", "electrical", "k_eff")


class MixedState:
    """The true plant's state with the ``parts`` (of STATE_PARTS) replaced by
    the causal estimate's (which part of the estimate costs what):
    modal = modes 0..m of the observer, high = the modes above m (0 in the
    estimate), angle = the rigid-body angle, electrical = the motor's
    electrical state, k_eff = the observer's copy of k_eff."""

    def __init__(self, plant, est: CausalState, parts=STATE_PARTS):
        bad = set(parts) - set(STATE_PARTS)
        if bad:
            raise ValueError(f"unknown parts {sorted(bad)}; of {STATE_PARTS}")
        self.plant, self.est, self.parts = plant, est, tuple(parts)

    def __call__(self, sample, law):
        y = self.plant.state
        ye, t = self.est(sample, law)
        n, nd, nm = self.est.n, self.est.nd, self.est.d.n_modes
        idx = {"modal": np.r_[1:nm + 1, n:n + nm + 1],
               "high": np.r_[nm + 1:n, n + nm + 1:2 * n],
               "angle": np.r_[0:1],
               "electrical": np.r_[2 * n + 2 * nd:2 * n + 2 * nd + self.est.ne],
               "k_eff": np.r_[2 * n + nd:2 * n + 2 * nd]}
        for p in self.parts:
            y[idx[p]] = ye[idx[p]]
        return y, t


def run_mixed(rig, parts, settings: RecedingSettings = RecedingSettings(),
              duration_s: float = WINDOW_S, period_s: float = 1e-3):
    """``run_causal`` with the true state except ``parts`` (``MixedState``)."""
    plant = _plant.Plant(rig)
    ctrl = CausalLaw(rig, settings, off_rms(rig, settings), period_s)
    ctrl.law.source = MixedState(plant, ctrl.est, parts)
    tr = _plant.simulate(rig, duration_s=duration_s, controller=ctrl, control_period_s=period_s,
                         plant=plant)
    return tr, ctrl


#: the decision settings of mode "receding": H = 40, the lowest mean of every
#: horizon and source on the tuning runs (docs/control.md section 9.8)
DEFAULT_SETTINGS = RecedingSettings(horizon=40, max_iter=5, past_s=0.25)


def make_controller(rig, settings: RecedingSettings = DEFAULT_SETTINGS,
                    observer: str = "model", period_s: float = 1e-3, line=None,
                    r_off: float | None = None, phase: str = "given") -> CausalLaw:
    """The causal receding-horizon controller for ``plant.simulate`` at the
    control period ``period_s`` (the estimate every period, a new horizon
    every actuator lag): ``CausalLaw`` on the rig's own model (or ``line``);
    ``r_off`` [N m]: the normalisation (None: ``off_rms`` of the rig);
    ``phase``: the load-step phase "given" or "measured" (``CausalState``)."""
    r_off = off_rms(rig, settings) if r_off is None else float(r_off)
    return CausalLaw(rig, settings, r_off, period_s, observer=observer, line=line,
                     phase=phase)


# ---------------------------------------------------------------------------
# The study (docs/control.md section 9.8)
# ---------------------------------------------------------------------------
#: the state sources of the study: the true state, and the two causal estimates
SOURCES = ("oracle", "kalman", "model")


def run(rig, source: str, settings: RecedingSettings = DEFAULT_SETTINGS,
        duration_s: float = WINDOW_S, line=None):
    """One start-up of the receding law with the state ``source`` (SOURCES);
    ``line``: the controller's model (causal sources only).  (Trace, law)."""
    if source == "oracle":
        if line is not None:
            raise ValueError("the oracle runs on the true state and model")
        return run_oracle(rig, settings, duration_s)
    if source not in SOURCES:
        raise ValueError(f"source must be one of {SOURCES}, not {source!r}")
    return run_causal(rig, settings, duration_s, observer=source, line=line)
