"""The offline limit computed: its starts in parallel, its results on disk.

``optimal.limit`` is the problem (the best open-loop k(t) of a run, the
paper's measure, the plant's adjoint) and its optimiser; here every
(case, start) pair of a computation is one L-BFGS-B task over at most
``workers`` processes (``sweep.map_parallel``), the best start of each case
is re-run through the plant and summarised as ``compare`` does
(``compute_limits``), and the results are kept in the disk cache
(``limit_for``, ``cached_limit``: ``cache_dir()``, a key of the code of
the stages it depends on, the rig, the settings and
``optimal.limit.LIMIT_VERSION``).  Finished tasks are kept as well, so an
interrupted computation resumes.

Units: k in N m s/rad, times in s; measures in %.
"""
from __future__ import annotations

import hashlib
import json
import os
import threading
import time
from pathlib import Path

import numpy as np

from ..analysis.measures import WINDOW_S
from ..optimal.limit import (LIMIT_VERSION, LimitProblem, LimitResult, LimitSettings,
                             best_constant, evaluate_schedule, optimise, settings_dict,
                             starting_points)
from . import progress
from .sweep import map_parallel

_PROBLEMS: dict = {}


def _problem(rig, settings) -> LimitProblem:
    """A per-process, per-thread LimitProblem (the compiled plant and adjoint
    reused; worker processes forked after the first build inherit the
    compiled code; a problem's work arrays are never shared between the
    threads of a Dask worker)."""
    key = (json.dumps(rig.data, sort_keys=True, default=str), settings,
           threading.get_ident())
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
    with progress.Steps("optimiser iterations (at most)", int(settings.max_iter)) as steps:
        out = optimise(prob, K0, settings.max_iter, on_iteration=steps.advance,
                       stop_points=settings.stop_points, stop_window=settings.stop_window)
    out["name"] = name
    out["best_constant"] = None if bc is None else {"k": bc["k"], "objective": bc["objective"]}
    out["elapsed_s"] = time.perf_counter() - t0
    return out


#: settings that do not change the problem, only how far it is solved: an
#: earlier schedule differing in these (or in the code) is a warm start
_SOLVER_FIELDS = ("max_iter", "starts", "stop_points", "stop_window")


def problem_key(rig, settings) -> str:
    """sha256 (24 hex) of what defines the limit's problem: the rig's content
    (``io.diskcache.rig_fingerprint``: a rig at another load phase, or with
    any other parameter changed, is another problem) and the settings but
    ``_SOLVER_FIELDS``; not the code's version."""
    from ..io.diskcache import rig_fingerprint

    want = {k: v for k, v in settings_dict(settings).items() if k not in _SOLVER_FIELDS}
    h = hashlib.sha256(rig_fingerprint(rig).encode())
    h.update(json.dumps(want, sort_keys=True).encode())
    return h.hexdigest()[:24]


def previous_schedule(rig, settings) -> tuple | None:
    """(K (n_int, nd), file name) of the newest earlier limit in
    ``cache_dir()`` of the same problem (``problem_key``: the same rig
    content and problem settings, any code version, any solver settings),
    or None: a warm start (the optimiser still runs on the current code,
    from there).  Files written without a problem key start nothing."""
    d = cache_dir()
    if d is None or not d.is_dir():
        return None
    want = problem_key(rig, settings)
    files = [f for f in d.glob("limit-*.json") if not f.name.startswith("limit-task-")]
    for f in sorted(files, key=lambda f: f.stat().st_mtime, reverse=True):
        try:
            r = json.loads(f.read_text())
            if r.get("problem_key") == want:
                return np.asarray(r["k"], dtype=float), f.name
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            continue
    return None


def compute_limits(cases, workers: int = 2, log=None, scheduler: str | None = None,
                   warm: bool = True) -> list:
    """The limits of ``cases`` [(rig, LimitSettings)]: every (case, start)
    pair is one L-BFGS-B task over at most ``workers`` processes, or over
    the Dask cluster of ``scheduler`` (``sweep.map_parallel``).  ``warm``:
    a case with an earlier schedule in the cache (``previous_schedule``: an
    older code version) is optimised from that schedule alone (start
    "cached"), else from ``settings.starts``; each case's best schedule is re-run through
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
        prev = previous_schedule(base, settings) if warm else None
        if prev is not None and prev[0].shape == (prob.n_int, prob.nd):
            say(f"limit {base.name}: warm start from the earlier schedule {prev[1]}")
            starts = {"cached": np.clip(prev[0], prob.k_min, prob.k_max)}
        else:
            starts = starting_points(prob, settings.starts)
        for name, K0 in starts.items():
            tasks.append((len(probs) - 1, (base, settings, name, K0)))
    if scheduler is None and min(int(workers or 1), len(tasks)) > 1:
        for _, prob in probs:   # the adjoint compiled (or loaded) once, before the fork:
            prob.value_grad(prob.to_u(prob.k_max))   # the workers inherit it
    outs = map_parallel(_optimise_task, [t for _, t in tasks], workers,
                        label="limit optimisations", scheduler=scheduler)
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
            best_start=best["name"], best_constant=bc, settings=settings_dict(s),
            elapsed_s=time.perf_counter() - t0, problem_key=problem_key(base, settings)))
    return results


def compute_limit(rig, settings: LimitSettings = LimitSettings(), workers: int = 2,
                  log=None, scheduler: str | None = None, warm: bool = True) -> "LimitResult":
    """The limit of one rig (``compute_limits`` of one case)."""
    return compute_limits([(rig, settings)], workers, log, scheduler, warm)[0]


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
                  json.dumps(settings_dict(settings), sort_keys=True),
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


def limits_for(cases, workers: int = 2, refresh: bool = False, log=None,
               scheduler: str | None = None, warm: bool = True) -> list:
    """Cached ``compute_limits``: cases [(rig, LimitSettings)] found under
    ``cache_dir()`` are read back (``refresh``: none, and no warm start),
    the others computed (together, on
    ``workers`` processes or the Dask cluster of ``scheduler``) and stored
    here (a Dask worker keeps its finished tasks under its own cache_dir())."""
    cases = list(cases)
    warm = warm and not refresh        # --refresh: from scratch, no earlier schedule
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
        for i, res in zip(todo, compute_limits([cases[i] for i in todo], workers, log,
                                                   scheduler, warm)):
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
              refresh: bool = False, log=None, scheduler: str | None = None,
              warm: bool = True, **settings_kw) -> LimitResult:
    """The cached limit of a rig (``compute_limit``): the first call computes
    and stores it under ``cache_dir()/limit-<key>.json`` (key: the code of
    CACHE_STAGES, the rig's content, the settings, LIMIT_VERSION); later calls
    read it back.  MRDRIVE_CACHE=off: always computed.  ``settings_kw``:
    further ``LimitSettings`` fields."""
    settings = LimitSettings(lag_s=lag_s, duration_s=duration_s,
                             ring_inertia_kgm2=ring_inertia_kgm2, **settings_kw)
    return limits_for([(rig, settings)], workers, refresh, log, scheduler, warm)[0]


def cached_limit(rig, lag_s: float | None = None, duration_s: float = WINDOW_S,
                 ring_inertia_kgm2: float | None = None, **settings_kw):
    """The limit ``limit_for`` would return if it is in the disk cache, else
    None (nothing is computed)."""
    settings = LimitSettings(lag_s=lag_s, duration_s=duration_s,
                             ring_inertia_kgm2=ring_inertia_kgm2, **settings_kw)
    return _read_cached(_cache_path(rig, settings))


__all__ = ["CACHE_STAGES", "cache_dir", "cache_key", "cached_limit", "compute_limit",
           "compute_limits", "limit_for", "limits_for", "previous_schedule", "problem_key"]
