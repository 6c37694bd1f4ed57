"""Sensitivity of the response to the damper characteristics (the paper's
method): the RMS elastic torque of each named segment during a start-up
with constant damping coefficients, over a (k1, k2) grid.

Each grid point is one independent plant run, so the grid is spread by
``map_parallel``, the one runner of every study that fans out (the limit's
starts, the load phases, the design chart, ``predict``, ``robustness``,
``identify``): over worker processes (``concurrent.futures.
ProcessPoolExecutor``, default: all the machine's cores) or over a Dask
cluster when a scheduler address is given (``dask.distributed``, pinned in
requirements.lock, imported lazily).  Each local worker process runs its
maths library (OpenBLAS) on ``WORKER_BLAS_THREADS`` thread (``_limit_threads``,
threadpoolctl): 2 workers with a BLAS pool of one thread per core each
oversubscribe a 2-core machine, and under load a threaded 256 x 256 eigh
took 30x the CPU of the single-threaded one (docs/performance.md).

Units: k in N m s/rad, torques in N m, RMS reported over Mn [-].
"""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np

from . import progress

#: BLAS threads of each local worker process (the workers are the parallelism)
WORKER_BLAS_THREADS = 1
_LIMITS = []        # the worker's threadpoolctl limiter, kept alive


def _limit_threads(n: int = WORKER_BLAS_THREADS) -> None:
    """Initializer of a local worker process: its BLAS / OpenMP pools to
    ``n`` threads (``threadpoolctl.threadpool_limits``; the workers are
    forked with numpy loaded, so the environment variables would come too
    late)."""
    from threadpoolctl import threadpool_limits
    _LIMITS.append(threadpool_limits(limits=int(n)))


@dataclass(frozen=True)
class SweepResult:
    """RMS response over the grid.

    k1, k2 : (n1,), (n2,) damping coefficients of dampers 1, 2 [N m s/rad].
    rms_over_mn : (n1, n2, n_seg) RMS(T_s)/Mn of each segment [-].
    rms_all_over_mn : (n1, n2) RMS over the segments together / Mn [-].
    peak_over_mn : (n1, n2, n_seg) max |T_s| / Mn [-].
    off_rms_over_mn : (n_seg,) the uncontrolled (k = 0) run, for reference.
    segment_names : names of the last axis; duration_s, model : run setup.
    """

    k1: np.ndarray
    k2: np.ndarray
    rms_over_mn: np.ndarray
    rms_all_over_mn: np.ndarray
    peak_over_mn: np.ndarray
    off_rms_over_mn: np.ndarray
    segment_names: tuple
    duration_s: float
    model: str

    def as_dict(self) -> dict:
        """JSON-ready form."""
        i, j = np.unravel_index(int(np.argmin(self.rms_all_over_mn)),
                                self.rms_all_over_mn.shape)
        return {
            "k1": self.k1.tolist(), "k2": self.k2.tolist(),
            "segment_names": list(self.segment_names),
            "duration_s": self.duration_s, "model": self.model,
            "rms_over_mn": {n: self.rms_over_mn[:, :, s].tolist()
                            for s, n in enumerate(self.segment_names)},
            "rms_all_over_mn": self.rms_all_over_mn.tolist(),
            "peak_over_mn": {n: self.peak_over_mn[:, :, s].tolist()
                             for s, n in enumerate(self.segment_names)},
            "off_rms_over_mn": dict(zip(self.segment_names,
                                        self.off_rms_over_mn.tolist())),
            "best": {"k": [float(self.k1[i]), float(self.k2[j])],
                     "rms_all_over_mn": float(self.rms_all_over_mn[i, j])},
        }


class ConstantK:
    """Picklable constant-k controller [N m s/rad] (None = off)."""

    def __init__(self, k):
        self.k = None if k is None else np.array(k, dtype=float)

    def __call__(self, sample):
        return None if self.k is None else self.k.copy()


def run_point(rig, k, duration_s: float, model: str = "hybrid",
              sim_kw: dict | None = None) -> dict:
    """One start-up with constant k (None: off); returns per-segment RMS,
    peak (both / Mn) and the RMS of all segments together / Mn."""
    from ..plant import plant
    ctrl = None if k is None else ConstantK(k)
    res = plant.simulate(rig, duration_s=duration_s, controller=ctrl,
                         model=model, **(sim_kw or {}))
    T = res.segment_torques
    mn = float(rig.rated_torque_nm)
    return {"k": None if k is None else list(map(float, k)),
            "rms": (np.sqrt(np.mean(T ** 2, axis=0)) / mn).tolist(),
            "peak": (np.max(np.abs(T), axis=0) / mn).tolist(),
            "rms_all": float(np.sqrt(np.mean(T ** 2)) / mn),
            "segment_names": list(res.segment_names)}


def _run_point_task(task):
    """``run_point`` of one task tuple (rig, k, duration_s, model, sim_kw):
    the picklable function the process pool and Dask map."""
    return run_point(*task)


def default_grid(rig, n: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """Log-spaced k axes over each damper's device range [N m s/rad]."""
    d1, d2 = rig.dampers[0], rig.dampers[1]
    ax = [np.geomspace(max(d.k_min, 1e-3 * d.k_max), d.k_max, n) for d in (d1, d2)]
    return ax[0], ax[1]


def map_parallel(fn, tasks, workers: int | None = None, label: str = "runs",
                 scheduler: str | None = None) -> list:
    """``[fn(t) for t in tasks]``: the one runner of every study that fans out.

    Over ``workers`` local processes (default os.cpu_count(); 1: in this
    process; each with ``WORKER_BLAS_THREADS`` BLAS thread), or, when ``scheduler`` is a Dask scheduler address
    (tcp://host:8786), over that cluster (``workers`` is then ignored; the
    workers need mrdrive_core importable and the same pinned
    dask/distributed).  ``fn`` and the tasks must be picklable
    (module-level functions); the order of the results is the order of the
    tasks.  Each finished task advances the ``progress`` steps ``label``
    (``experiments.progress``; nothing when nobody listens)."""
    tasks = list(tasks)
    if scheduler:
        return _map_dask(fn, tasks, scheduler, label)
    workers = min(int(workers or os.cpu_count() or 1), max(len(tasks), 1))
    with progress.Steps(label, len(tasks)) as steps:
        if workers <= 1:
            out = []
            for t in tasks:
                out.append(fn(t))
                steps.advance()
            return out
        with ProcessPoolExecutor(max_workers=workers, initializer=_limit_threads) as ex:
            futures = [ex.submit(fn, t) for t in tasks]
            for _ in as_completed(futures):
                steps.advance()
            return [f.result() for f in futures]


class SchedulerError(RuntimeError):
    """``--scheduler``: dask.distributed missing or the scheduler unreachable
    (one line, the CLI's exit code 2)."""


def _map_dask(fn, tasks, address: str, label: str = "runs") -> list:
    """``map_parallel`` on the Dask cluster of the scheduler at ``address``."""
    try:
        from dask.distributed import Client, as_completed as dask_completed
    except ImportError as exc:  # pragma: no cover - depends on environment
        raise SchedulerError(
            "--scheduler needs dask.distributed, which is not installed "
            "(pip install 'distributed==2026.11.0' on the client and the "
            "workers; the workers also need mrdrive_core "
            "importable)") from exc
    if not tasks:
        return []
    try:
        client = Client(address, timeout="30s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise SchedulerError(f"--scheduler {address}: cannot reach the Dask scheduler "
                           f"({type(exc).__name__}: {exc})") from None
    with client, progress.Steps(label, len(tasks)) as steps:
        futs = client.map(fn, tasks, pure=False)
        for _ in dask_completed(futs):
            steps.advance()
        return client.gather(futs)


def sweep(rig, k1, k2, duration_s: float = 1.0, model: str = "hybrid",
          workers: int | None = None, scheduler: str | None = None,
          sim_kw: dict | None = None) -> SweepResult:
    """RMS response of a Rig over the (k1, k2) grid plus one uncontrolled run
    (the Rig travels to the workers pickled).

    ``workers``: local processes (default: os.cpu_count()); ``scheduler``:
    a Dask scheduler address (then ``workers`` is ignored).
    """
    k1 = np.asarray(k1, dtype=float)
    k2 = np.asarray(k2, dtype=float)
    tasks = [(rig, None, duration_s, model, sim_kw)]
    tasks += [(rig, (a, b), duration_s, model, sim_kw) for a in k1 for b in k2]
    out = map_parallel(_run_point_task, tasks, workers, label="sweep runs",
                       scheduler=scheduler)
    off, pts = out[0], out[1:]
    ns = len(off["rms"])
    rms = np.array([p["rms"] for p in pts]).reshape(k1.size, k2.size, ns)
    peak = np.array([p["peak"] for p in pts]).reshape(k1.size, k2.size, ns)
    rall = np.array([p["rms_all"] for p in pts]).reshape(k1.size, k2.size)
    return SweepResult(k1=k1, k2=k2, rms_over_mn=rms, rms_all_over_mn=rall,
                       peak_over_mn=peak, off_rms_over_mn=np.array(off["rms"]),
                       segment_names=tuple(off["segment_names"]),
                       duration_s=float(duration_s), model=model)
