"""The limit of semi-active control: the best open-loop k(t) of a run.

With full knowledge of the plant and of the run (the switch-on, the tool's
load steps), the best the two MR dampers can do is the open-loop schedule

    k_j(t) = K[i, j]  for  t in [i tau, (i + 1) tau),   K[i, j] in [k_min,j, k_max,j]

minimising the paper's measure R(K) (``analysis.measures``: the pooled RMS
of the dynamic torques T - T_qs of the three segments over the window 0-1 s,
% of the uncontrolled run), with tau the actuator's lag (no command faster
than the device follows) and the plant as it is, lag included
(``plant.Plant``, the hybrid model, the rig's defaults).  No causal law with
these actuators can do better, so this is the yardstick (issue 13).

Gradient.  T_qs is the zero-phase Butterworth low-pass of the window
(``butter_lowpass_filtfilt``), a linear map F of the window's samples, so
D = (I - F) T =: A T and dR/dT = A^T D / (R N_D) (N_D the number of
samples of D); dR/dK follows from the discrete adjoint of the plant's RK4
(``plant.adjoint``), summed over the steps of each interval.  The
optimiser is L-BFGS-B in u = ln K with the device bounds, from several
starts (eq. 10's constant k, k_max, eq. 9's trajectory, the time-domain best
constant); ``experiments.limit_runs`` spreads the starts over worker
processes and keeps the results in the disk cache (``limit_for``).

Second objective: the peak, as a smooth maximum (the p-norm of each
segment's torque over the window, % of the uncontrolled run's, averaged
over the segments), added with ``peak_weight``.

Units: k in N m s/rad, times in s, torques in N m; measures in %.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..analysis.measures import (PEAK_RATE_HZ, WINDOW_S, butter_lowpass_filtfilt,
                                 measure_parts, paper_summary)
from ..model.lines import build_line, first_elastic_hz
from ..model.rig import with_parameters
from ..plant import plant as _plant
from ..plant.adjoint import Sensitivity

#: bump when the computation changes (invalidates the disk cache)
LIMIT_VERSION = 2
#: p of the smooth peak (p-norm over the window's samples)
PEAK_P = 16.0
#: every start the multi-start optimisation knows
ALL_STARTS = ("passive", "k_max", "semi-active", "best-constant")
#: the default starts: one per core of a 2-core machine.  Of the four, these
#: two won on the bundled rigs (nominal: semi-active 64.433 %, best-constant
#: 64.436 %; reverse: best-constant 51.124 %, the others 51.235-51.275 %, 300
#: iterations each, LIMIT_VERSION 1); passive and k_max stay available by name
STARTS = ("semi-active", "best-constant")


@dataclass(frozen=True)
class LimitSettings:
    """What defines one limit computation.

    lag_s : actuator lag of every damper [s] (None: the rig's).
    interval_s : length of the schedule's intervals [s] (None: the lag).
    ring_inertia_kgm2 : ring inertia of every damper [kg m^2] (None: the rig's).
    duration_s : run length [s] (the measure's window, 1.0 s).
    window_s : end of the measure's window [s].
    output_rate_hz : row rate of the run [Hz] (as ``compare``).
    peak_weight : weight of the smooth-peak objective (0: dynamic RMS only).
    max_iter : L-BFGS-B iterations per start (at most).
    starts : names of the starts (``STARTS``; any of ``ALL_STARTS``).
    stop_points, stop_window : early stop: a start ends once its objective
        fell by less than ``stop_points`` [points of %] over the last
        ``stop_window`` iterations (0: run to max_iter or L-BFGS-B's own
        convergence).  On the bundled rigs' histories of 300 iterations the
        default (0.01 over 20) ends 0.01-0.02 points above the full run.
    """

    lag_s: float | None = None
    interval_s: float | None = None
    ring_inertia_kgm2: float | None = None
    duration_s: float = WINDOW_S
    window_s: float = WINDOW_S
    output_rate_hz: float = 2000.0
    peak_weight: float = 0.0
    max_iter: int = 300
    starts: tuple = STARTS
    stop_points: float = 0.01
    stop_window: int = 20


def rig_variant(rig, lag_s: float | None = None, ring_inertia_kgm2: float | None = None):
    """The Rig with every damper's lag [s] and / or ring inertia [kg m^2] set."""
    vals = {}
    for i in range(len(rig.dampers)):
        if lag_s is not None:
            vals[f"dampers[{i}].lag_s"] = float(lag_s)
        if ring_inertia_kgm2 is not None:
            vals[f"dampers[{i}].ring_inertia_kgm2"] = float(ring_inertia_kgm2)
    return with_parameters(rig, vals) if vals else rig


class Schedule:
    """Picklable open-loop controller: k(t) = k[i] on [times[i], times[i+1])."""

    def __init__(self, times, k):
        self.times = np.asarray(times, dtype=float)
        self.k = np.asarray(k, dtype=float)
        self.tau = float(self.times[1] - self.times[0]) if self.times.size > 1 else 1.0

    def __call__(self, sample):
        i = int(math.floor(float(sample.t) / self.tau + 1e-6))
        return self.k[min(max(i, 0), len(self.k) - 1)].copy()


def filter_operator(n: int, fs: float, fc: float) -> np.ndarray:
    """A = I - F (n, n): the dynamic part D = A x of a window of n samples
    at fs [Hz] (F the measure's zero-phase low-pass at fc [Hz], linear)."""
    return np.eye(n) - butter_lowpass_filtfilt(np.eye(n), fs, fc)


class LimitProblem:
    """The objective and its gradient for one rig and settings.

    ``value_grad(u)`` with u = ln K flattened (n_int * nd,) returns
    (J, dJ/du), J = dynamic RMS % of the uncontrolled run (+ peak_weight x
    the smooth peak %).  ``schedule(u)`` the K (n_int, nd) of u, ``times`` the
    intervals' starts [s].  ``motor_jacobian``: how the adjoint takes the
    motor's derivatives (``plant.adjoint.Sensitivity``: "closed", the
    default, or "central", the reference; the same gradient to rounding).
    """

    def __init__(self, rig, settings: LimitSettings = LimitSettings(),
                 motor_jacobian: str = "closed"):
        if any(getattr(d, "model", "viscous") == "bingham" for d in rig.dampers):
            raise ValueError(f"rig {rig.name}: the limit needs viscous dampers (the adjoint "
                             "of the Bingham plant is not derived, docs/actuator.md)")
        self.rig = rig_variant(rig, settings.lag_s, settings.ring_inertia_kgm2)
        self.settings = settings
        self.plant = _plant.Plant(self.rig)
        bank = self.plant.bank
        lag = float(np.max(bank.lag_s))
        tau = settings.interval_s if settings.interval_s is not None else lag
        if tau <= 0:
            raise ValueError("the schedule's interval must be > 0 s (a rig without lag "
                             "needs interval_s)")
        self.tau = float(tau)
        self.sens = Sensitivity(self.plant, settings.duration_s, settings.output_rate_hz,
                                control_period_s=self.tau, motor_jacobian=motor_jacobian)
        self.spi = self.sens.steps_per_control
        self.n_int = int(math.ceil(self.sens.n_steps / self.spi))
        self.nd = self.plant.nd
        self.k_min, self.k_max = bank.k_min.copy(), bank.k_max.copy()
        self.times = np.arange(self.n_int) * self.tau
        t_rows = np.arange(self.sens.n_rows) / settings.output_rate_hz
        self.n_w = int(np.count_nonzero(t_rows <= settings.window_s + 1e-9))
        self.fc = 0.25 * first_elastic_hz(self.plant.line)
        self.A = filter_operator(self.n_w, settings.output_rate_hz, self.fc)
        self.mn = float(self.rig.rated_torque_nm)
        T0 = self.sens.torques(np.zeros((self.sens.n_steps, self.nd)))
        D0 = self.A @ T0[:self.n_w]
        self.r_off = float(np.sqrt(np.mean(D0 ** 2)))
        self.p_off = self._pnorm(T0[:self.n_w])
        self.n_evals = 0

    # -- parametrisation ---------------------------------------------------
    def bounds(self):
        lo = np.tile(np.log(self.k_min), self.n_int)
        hi = np.tile(np.log(self.k_max), self.n_int)
        return list(zip(lo, hi))

    def to_u(self, K) -> np.ndarray:
        K = np.broadcast_to(np.asarray(K, dtype=float), (self.n_int, self.nd))
        return np.log(np.clip(K, self.k_min, self.k_max)).ravel()

    def schedule(self, u) -> np.ndarray:
        """K (n_int, nd) [N m s/rad] of u, inside the device range."""
        K = np.exp(np.asarray(u, dtype=float).reshape(self.n_int, self.nd))
        return np.clip(K, self.k_min, self.k_max)

    def per_step(self, K) -> np.ndarray:
        return np.repeat(K, self.spi, axis=0)[:self.sens.n_steps]

    # -- objective -----------------------------------------------------------
    def _pnorm(self, Tw):
        return np.mean(np.abs(Tw) ** PEAK_P, axis=0) ** (1.0 / PEAK_P)

    def objective(self, T, grad: bool = True):
        """(J [%], dJ/dT or None) of the rows' segment torques T (n_rows, n_seg)."""
        Tw = T[:self.n_w]
        D = self.A @ Tw
        R = float(np.sqrt(np.mean(D ** 2)))
        J = 100.0 * R / self.r_off
        w = self.settings.peak_weight
        if w > 0:
            p = self._pnorm(Tw)
            J += w * 100.0 * float(np.mean(p / self.p_off))
        if not grad:
            return J, None
        gTw = self.A.T @ (100.0 / self.r_off * D / (R * D.size))
        if w > 0:
            # d p_s / dT = p_s^(1-P) |T|^(P-1) sgn(T) / N
            gp = (p ** (1.0 - PEAK_P) * np.abs(Tw) ** (PEAK_P - 1.0) * np.sign(Tw)
                  / Tw.shape[0])
            gTw += w * 100.0 / Tw.shape[1] * gp / self.p_off
        gT = np.zeros_like(T)
        gT[:self.n_w] = gTw
        return J, gT

    def value_grad(self, u):
        """(J [%], dJ/du) of the schedule u = ln K."""
        K = self.schedule(u)
        J, gT = self.objective(self.sens.torques(self.per_step(K)))
        gk = self.sens.gradient(gT)
        pad = self.n_int * self.spi - gk.shape[0]
        if pad:
            gk = np.vstack([gk, np.zeros((pad, self.nd))])
        gK = gk.reshape(self.n_int, self.spi, self.nd).sum(axis=1)
        self.n_evals += 1
        return J, (gK * K).ravel()

    def value(self, u) -> float:
        """J [%] of the schedule u = ln K (no gradient)."""
        self.n_evals += 1
        return self.objective(self.sens.torques(self.per_step(self.schedule(u))), False)[0]


# ---------------------------------------------------------------------------
# Optimisation
# ---------------------------------------------------------------------------
def optimise(problem: LimitProblem, K0, max_iter: int = 300, on_iteration=None,
             stop_points: float = 0.0, stop_window: int = 20) -> dict:
    """L-BFGS-B from the schedule K0 (n_int, nd) or a constant (nd,);
    ``on_iteration()`` is called after each iteration (progress).  Early
    stop (``stop_points`` > 0): once the objective fell by less than
    ``stop_points`` [points] over the last ``stop_window`` iterations.

    Returns {"K": (n_int, nd), "objective", "start_objective", "iterations",
    "evaluations", "history" (objective per iteration, the start first)}."""
    from scipy.optimize import minimize

    u0 = problem.to_u(K0)
    j0 = problem.value(u0)
    hist = [j0]
    last = {"J": j0}

    def fun(u):
        J, g = problem.value_grad(u)
        last["J"] = J
        return J, g

    def cb(_u):
        hist.append(float(last["J"]))
        if on_iteration is not None:
            on_iteration()
        if (stop_points > 0 and len(hist) > stop_window
                and hist[-1 - stop_window] - hist[-1] < stop_points):
            raise StopIteration     # scipy >= 1.11: ends the run at this iterate

    e0 = problem.n_evals
    res = minimize(fun, u0, jac=True, method="L-BFGS-B", bounds=problem.bounds(),
                   callback=cb, options=dict(maxiter=int(max_iter), maxcor=20,
                                             ftol=1e-10, gtol=1e-8))
    u = res.x
    J = problem.value(u)
    if J > j0:           # never worse than the start
        u, J = u0, j0
    return {"K": problem.schedule(u), "objective": float(J), "start_objective": float(j0),
            "iterations": int(res.nit), "evaluations": int(problem.n_evals - e0),
            "history": [float(h) for h in hist], "message": str(res.message)}


def best_constant(problem: LimitProblem, n_grid: int = 7, polish: int = 2) -> dict:
    """The time-domain best constant k (nd,) on the problem's measure: a log
    grid over the device box, then L-BFGS-B in ln k from the best ``polish``
    grid points (the gradient of a constant k is the sum over the intervals).

    Returns {"k", "objective", "grid": {"axes", "values"}}."""
    from scipy.optimize import minimize

    axes = [np.geomspace(max(a, 1e-3 * b), b, n_grid) for a, b in
            zip(problem.k_min, problem.k_max)]
    mesh = np.array(np.meshgrid(*axes, indexing="ij")).reshape(problem.nd, -1).T
    vals = np.array([problem.value(problem.to_u(k)) for k in mesh])
    lo, hi = np.log(problem.k_min), np.log(problem.k_max)

    def fun(x):
        J, g = problem.value_grad(problem.to_u(np.exp(x)))
        return J, g.reshape(problem.n_int, problem.nd).sum(axis=0)

    best_k, best_j = mesh[int(np.argmin(vals))], float(np.min(vals))
    for i in np.argsort(vals)[:polish]:
        r = minimize(fun, np.log(mesh[i]), jac=True, method="L-BFGS-B",
                     bounds=list(zip(lo, hi)), options=dict(maxiter=60))
        if r.fun < best_j:
            best_k, best_j = np.exp(r.x), float(r.fun)
    return {"k": np.clip(best_k, problem.k_min, problem.k_max).tolist(),
            "objective": best_j,
            "grid": {"axes": [a.tolist() for a in axes],
                     "values": vals.reshape([n_grid] * problem.nd).tolist()}}


def starting_points(problem: LimitProblem, names=STARTS, setup=None) -> dict:
    """{name: K0 (n_int, nd) or None} of the named starts: "passive" (eq. 10's
    constant), "k_max", "semi-active" (eq. 9's commands of a closed-loop
    run, averaged over each interval); "best-constant" maps to None (found
    by ``best_constant`` in the worker that optimises from it)."""
    from ..control.controllers import control_setup, make_controller

    out = {}
    ones = np.ones((problem.n_int, problem.nd))
    if ("passive" in names or "semi-active" in names) and setup is None:
        setup = control_setup(problem.rig)
    for name in names:
        if name == "passive":
            out[name] = ones * setup.passive.k
        elif name == "k_max":
            out[name] = ones * problem.k_max
        elif name == "semi-active":
            tr = _plant.simulate(problem.rig, duration_s=problem.settings.duration_s,
                                 controller=make_controller(problem.rig, "semi-active",
                                                            setup=setup))
            kc = np.asarray(tr.k_command, dtype=float)
            idx = np.minimum((np.asarray(tr.t) / problem.tau + 1e-6).astype(int),
                             problem.n_int - 1)
            K = np.array([kc[idx == i].mean(axis=0) if np.any(idx == i)
                          else setup.passive.k for i in range(problem.n_int)])
            out[name] = np.clip(K, problem.k_min, problem.k_max)
        elif name == "best-constant":
            out[name] = None
        else:
            raise ValueError(f"unknown start {name!r}; one of {ALL_STARTS}")
    return out


# ---------------------------------------------------------------------------
# The result
# ---------------------------------------------------------------------------
@dataclass
class LimitResult:
    """The offline limit of one rig.

    times : (n_int,) start of each interval [s]; k : (n_int, nd) schedule
    [N m s/rad]; interval_s, lag_s [s]; dynamic_percent_of_off (the paper's
    measure), total_percent_of_off [%]; peaks_over_mn {segment: max |T|/Mn};
    objective : the optimiser's value [%]; iterations : L-BFGS-B iterations of
    the best start; history : its objective per iteration [%]; starts :
    per start {objective, start_objective, iterations, history, elapsed_s};
    best_start; best_constant {k, objective}; settings; elapsed_s : wall
    time of the computation [s]; cache : the file it was read from or
    stored to (``experiments.limit_runs``); problem_key : what the problem
    is (the rig's content and the settings that define the problem, not
    the code's version nor the solver's settings; "" in files written
    before it): an earlier schedule warm-starts only the same problem.
    """

    rig: str
    times: list
    k: list
    interval_s: float
    lag_s: float
    ring_inertia_kgm2: list
    dynamic_percent_of_off: float
    total_percent_of_off: float
    peaks_over_mn: dict
    objective: float
    iterations: int
    history: list
    starts: dict
    best_start: str
    best_constant: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
    elapsed_s: float = 0.0
    cache: str = ""
    problem_key: str = ""

    def as_dict(self) -> dict:
        return asdict(self)


def limit_trace(rig, result: "LimitResult", duration_s: float | None = None, **sim_kw):
    """The Trace of a limit's schedule run through ``plant.simulate`` on the
    rig variant it was computed for (for ``compare``'s results dict: its
    summary, figures and fatigue take it like any mode's run); ``sim_kw``
    as the other runs it is compared with (e.g. ``output_rate_hz``)."""
    s = result.settings
    var = rig_variant(rig, s.get("lag_s"), s.get("ring_inertia_kgm2"))
    return run_schedule(var, result.times, result.k,
                        duration_s or s.get("duration_s", WINDOW_S), **sim_kw)


def run_schedule(rig, times, K, duration_s: float = WINDOW_S, **sim_kw):
    """``plant.simulate`` with the open-loop schedule (control period = the
    interval); returns the Trace."""
    sched = Schedule(times, K)
    return _plant.simulate(rig, duration_s=duration_s, controller=sched,
                           control_period_s=sched.tau, **sim_kw)


def evaluate_schedule(rig, times, K, duration_s: float = WINDOW_S,
                      window_s: float = WINDOW_S) -> dict:
    """The paper's summary (``paper_summary``) of an open-loop schedule run
    through ``plant.simulate`` (control period = the interval), against the
    uncontrolled run: the same path as ``compare``'s modes (recorded at
    PEAK_RATE_HZ: the RMS figures from the rows at 2 kHz, the peaks from
    every integrator step, ``measures.measure_parts``)."""
    tr = run_schedule(rig, times, K, duration_s, output_rate_hz=PEAK_RATE_HZ)
    off = _plant.simulate(rig, duration_s=duration_s, output_rate_hz=PEAK_RATE_HZ)
    line = build_line(rig, "hybrid")
    parts, peaks = measure_parts(tr, window_s, line)
    return paper_summary(parts, measure_parts(off, window_s, line)[0],
                         list(tr.segment_names), float(rig.rated_torque_nm),
                         peak_parts=peaks)


def settings_dict(s: LimitSettings) -> dict:
    """The settings as JSON-ready values (the LimitResult's ``settings``)."""
    d = asdict(s)
    d["starts"] = list(s.starts)
    return d


__all__ = ["ALL_STARTS", "LIMIT_VERSION", "LimitSettings", "LimitProblem", "LimitResult", "Schedule",
           "best_constant", "limit_trace", "run_schedule", "evaluate_schedule",
           "filter_operator", "optimise", "rig_variant", "settings_dict", "starting_points"]
