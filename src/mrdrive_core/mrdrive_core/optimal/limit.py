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
constant), spread over ``experiments.sweep.map_parallel``.

Second objective: the peak, as a smooth maximum (the p-norm of each
segment's torque over the window, % of the uncontrolled run's, averaged
over the segments), added with ``peak_weight``.

Units: k in N m s/rad, times in s, torques in N m; measures in %.
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..analysis.measures import WINDOW_S, butter_lowpass_filtfilt, paper_parts, paper_summary
from ..model.lines import build_line, first_elastic_hz
from ..model.rig import with_parameters
from ..plant import plant as _plant
from ..plant.adjoint import Sensitivity
from ..experiments import progress
from ..experiments.sweep import map_parallel

#: bump when the computation changes (invalidates the disk cache)
LIMIT_VERSION = 1
#: p of the smooth peak (p-norm over the window's samples)
PEAK_P = 16.0
#: the starts of the multi-start optimisation
STARTS = ("passive", "k_max", "semi-active", "best-constant")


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
    max_iter : L-BFGS-B iterations per start.
    starts : names of the starts (``STARTS``).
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
    intervals' starts [s].
    """

    def __init__(self, rig, settings: LimitSettings = LimitSettings()):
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
                                control_period_s=self.tau)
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
def optimise(problem: LimitProblem, K0, max_iter: int = 300) -> dict:
    """L-BFGS-B from the schedule K0 (n_int, nd) or a constant (nd,).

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

    steps = progress.Steps("optimiser iterations (at most)", int(max_iter))

    def cb(_u):
        hist.append(float(last["J"]))
        steps.advance()

    e0 = problem.n_evals
    with steps:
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
    from ..control.controllers import control_setup
    from ..experiments.closed_loop import run_mode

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
            tr, _ = run_mode(problem.rig, "semi-active",
                             duration_s=problem.settings.duration_s, setup=setup)
            kc = np.asarray(tr.k_command, dtype=float)
            idx = np.minimum((np.asarray(tr.t) / problem.tau + 1e-6).astype(int),
                             problem.n_int - 1)
            K = np.array([kc[idx == i].mean(axis=0) if np.any(idx == i)
                          else setup.passive.k for i in range(problem.n_int)])
            out[name] = np.clip(K, problem.k_min, problem.k_max)
        elif name == "best-constant":
            out[name] = None
        else:
            raise ValueError(f"unknown start {name!r}; one of {STARTS}")
    return out


_PROBLEMS: dict = {}


def _problem(rig, settings) -> LimitProblem:
    """A per-process LimitProblem (the compiled plant and adjoint reused;
    worker processes forked after the first build inherit the compiled code)."""
    key = (json.dumps(rig.data, sort_keys=True, default=str), settings)
    if key not in _PROBLEMS:
        if len(_PROBLEMS) > 4:
            _PROBLEMS.clear()
        _PROBLEMS[key] = LimitProblem(rig, settings)
    return _PROBLEMS[key]


def _task_path(rig, settings, name) -> Path:
    """Where a finished (case, start) task is kept, so an interrupted
    computation resumes (``cache_dir()``, next to the results)."""
    d = cache_dir()
    return None if d is None else d / f"limit-task-{cache_key(rig, settings)}-{name}.json"


def _optimise_task(task):
    rig, settings, name, K0 = task
    path = _task_path(rig, settings, name)
    if path is not None and path.is_file():
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError):
            pass
    out = _optimise_fresh(rig, settings, name, K0)
    if path is None:
        return out
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps({**out, "K": np.asarray(out["K"]).tolist()}))
        tmp.replace(path)
    except OSError:
        pass
    return out


def _optimise_fresh(rig, settings, name, K0):
    t0 = time.perf_counter()
    prob = _problem(rig, settings)
    bc = None
    if K0 is None:
        bc = best_constant(prob)
        K0 = np.ones((prob.n_int, prob.nd)) * np.asarray(bc["k"])
    out = optimise(prob, K0, settings.max_iter)
    out["name"] = name
    out["best_constant"] = None if bc is None else {"k": bc["k"], "objective": bc["objective"]}
    out["elapsed_s"] = time.perf_counter() - t0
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
    time of the computation [s].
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
    uncontrolled run: the same path as ``compare``'s modes."""
    tr = run_schedule(rig, times, K, duration_s)
    off = _plant.simulate(rig, duration_s=duration_s)
    line = build_line(rig, "hybrid")
    return paper_summary(paper_parts(tr, window_s, line), paper_parts(off, window_s, line),
                         list(tr.segment_names), float(rig.rated_torque_nm))


def compute_limits(cases, workers: int = 2, log=None) -> list:
    """The limits of ``cases`` [(rig, LimitSettings)]: every (case, start)
    pair is one L-BFGS-B task over at most ``workers`` processes
    (``sweep.map_parallel``); each case's best schedule is re-run through
    ``plant.simulate`` and summarised as ``compare`` does.  Returns a
    LimitResult per case."""
    t0 = time.perf_counter()
    say = log or (lambda msg: None)
    tasks, probs = [], []
    for base, settings in cases:
        prob = _problem(base, settings)
        probs.append((base, prob))
        say(f"limit {base.name}: {prob.n_int} intervals of {prob.tau * 1e3:g} ms x "
            f"{prob.nd} dampers, rings {prob.plant.bank.ring_inertia.tolist()} kg m^2; "
            f"starts {', '.join(settings.starts)}")
        for name, K0 in starting_points(prob, settings.starts).items():
            tasks.append((len(probs) - 1, (base, settings, name, K0)))
    outs = map_parallel(_optimise_task, [t for _, t in tasks], workers,
                        label="limit optimisations")
    results = []
    for c, (base, prob) in enumerate(probs):
        mine = [o for (ci, _), o in zip(tasks, outs) if ci == c]
        best = min(mine, key=lambda o: o["objective"])
        bc = next((o["best_constant"] for o in mine if o["best_constant"]), {})
        s = prob.settings
        summ = evaluate_schedule(prob.rig, prob.times, best["K"], s.duration_s, s.window_s)
        say(f"limit {base.name}: {summ['dynamic_percent_of_off']:.2f} % "
            f"(start {best['name']}, {best['iterations']} iterations)")
        results.append(LimitResult(
            rig=base.name, times=prob.times.tolist(), k=np.asarray(best["K"]).tolist(),
            interval_s=prob.tau, lag_s=float(np.max(prob.plant.bank.lag_s)),
            ring_inertia_kgm2=prob.plant.bank.ring_inertia.tolist(),
            dynamic_percent_of_off=float(summ["dynamic_percent_of_off"]),
            total_percent_of_off=float(summ["total_percent_of_off"]),
            peaks_over_mn={n: v["peak_over_mn"] for n, v in summ["segments"].items()},
            objective=best["objective"], iterations=best["iterations"],
            history=best["history"],
            starts={o["name"]: {k: o[k] for k in ("objective", "start_objective",
                                                  "iterations", "evaluations", "history",
                                                  "elapsed_s", "message")} for o in mine},
            best_start=best["name"], best_constant=bc, settings=_settings_dict(s),
            elapsed_s=time.perf_counter() - t0))
    return results


def compute_limit(rig, settings: LimitSettings = LimitSettings(), workers: int = 2,
                  log=None) -> "LimitResult":
    """The limit of one rig (``compute_limits`` of one case)."""
    return compute_limits([(rig, settings)], workers, log)[0]


def _settings_dict(s: LimitSettings) -> dict:
    d = asdict(s)
    d["starts"] = list(s.starts)
    return d


# ---------------------------------------------------------------------------
# Disk cache
# ---------------------------------------------------------------------------
#: the core stages whose code a cached limit depends on (the plant, its
#: line and the measure); a change of their source misses the cache
CACHE_STAGES = ("model", "plant", "analysis")


def cache_dir() -> Path | None:
    """``io.diskcache.cache_root()``/limit ($MRDRIVE_CACHE or ~/.cache/mrdrive,
    never inside the repository); None when the cache is off."""
    from ..io.diskcache import cache_root

    root = cache_root()
    return None if root is None else root / "limit"


def cache_key(rig, settings: LimitSettings) -> str:
    """sha256 (24 hex) of the code of CACHE_STAGES, the rig's content, the
    settings and LIMIT_VERSION (the limit's own code)."""
    from ..io.diskcache import key_of, rig_fingerprint

    return key_of(CACHE_STAGES, rig_fingerprint(rig),
                  json.dumps(_settings_dict(settings), sort_keys=True),
                  LIMIT_VERSION)[:24]


def _cache_path(rig, settings) -> Path | None:
    d = cache_dir()
    return None if d is None else d / f"limit-{cache_key(rig, settings)}.json"


def _read_cached(path: Path | None):
    if path is None:
        return None
    try:
        d = json.loads(path.read_text())
        d["cache"] = str(path)
        return LimitResult(**d)
    except (OSError, ValueError, TypeError):
        return None


def limits_for(cases, workers: int = 2, refresh: bool = False, log=None) -> list:
    """Cached ``compute_limits``: cases [(rig, LimitSettings)] found under
    ``cache_dir()`` are read back, the others computed (together) and stored."""
    cases = list(cases)
    paths = [_cache_path(r, s) for r, s in cases]
    out = [None if refresh else _read_cached(p) for p in paths]
    todo = [i for i, r in enumerate(out) if r is None]

    def task_files(i):
        d = cache_dir()
        return [] if d is None else d.glob(f"limit-task-{cache_key(*cases[i])}-*.json")

    if refresh:
        for i in todo:
            for f in task_files(i):
                f.unlink(missing_ok=True)
    if todo:
        for i, res in zip(todo, compute_limits([cases[i] for i in todo], workers, log)):
            out[i] = res
            if paths[i] is None:
                continue
            res.cache = str(paths[i])
            paths[i].parent.mkdir(parents=True, exist_ok=True)
            tmp = paths[i].with_suffix(".tmp")
            tmp.write_text(json.dumps(res.as_dict()))
            tmp.replace(paths[i])
            for f in task_files(i):
                f.unlink(missing_ok=True)
    return out


def limit_for(rig, lag_s: float | None = None, duration_s: float = WINDOW_S,
              ring_inertia_kgm2: float | None = None, workers: int = 2,
              refresh: bool = False, log=None, **settings_kw) -> LimitResult:
    """The cached limit of a rig (``compute_limit``): the first call computes
    and stores it under ``cache_dir()/limit-<key>.json`` (key: the code of
    CACHE_STAGES, the rig's content, the settings, LIMIT_VERSION); later calls
    read it back.  MRDRIVE_CACHE=off: always computed.  ``settings_kw``:
    further ``LimitSettings`` fields."""
    settings = LimitSettings(lag_s=lag_s, duration_s=duration_s,
                             ring_inertia_kgm2=ring_inertia_kgm2, **settings_kw)
    return limits_for([(rig, settings)], workers, refresh, log)[0]


def cached_limit(rig, lag_s: float | None = None, duration_s: float = WINDOW_S,
                 ring_inertia_kgm2: float | None = None, **settings_kw):
    """The limit ``limit_for`` would return if it is in the disk cache, else
    None (nothing is computed)."""
    settings = LimitSettings(lag_s=lag_s, duration_s=duration_s,
                             ring_inertia_kgm2=ring_inertia_kgm2, **settings_kw)
    return _read_cached(_cache_path(rig, settings))


__all__ = ["LimitSettings", "LimitProblem", "LimitResult", "Schedule", "best_constant",
           "compute_limit", "compute_limits", "limits_for", "limit_trace", "run_schedule",
           "evaluate_schedule", "filter_operator", "limit_for", "cached_limit",
           "optimise", "rig_variant", "starting_points", "cache_dir"]
