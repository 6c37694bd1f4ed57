"""Every study that fans out gives the same result through a Dask cluster as
through local processes (``experiments.sweep.map_parallel``, the one runner).

The cluster is an in-process LocalCluster bound to 127.0.0.1 (loopback only),
one worker thread (light on a loaded machine); the tasks still travel to it
pickled, as to a remote cluster.
"""
from __future__ import annotations

import numpy as np
import pytest

from mrdrive_core.model.rig import load_rig


@pytest.fixture(scope="module")
def scheduler():
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
                      host="127.0.0.1", dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        yield cluster.scheduler_address


def _square_and_pid(x):
    return x * x


def test_map_parallel_keeps_the_order_of_the_tasks(scheduler):
    from mrdrive_core.experiments.sweep import map_parallel

    tasks = list(range(7, 0, -1))
    assert map_parallel(_square_and_pid, tasks, scheduler=scheduler) == [t * t for t in tasks]
    assert map_parallel(_square_and_pid, [], scheduler=scheduler) == []


def test_sweep_on_a_loopback_dask_cluster_matches_local(scheduler):
    from mrdrive_core.experiments import sweep

    rig = load_rig("nominal")
    k1, k2 = [0.0, 1.0], [0.5]
    remote = sweep.sweep(rig, k1, k2, duration_s=0.05, scheduler=scheduler)
    local = sweep.sweep(rig, k1, k2, duration_s=0.05, workers=1)
    np.testing.assert_array_equal(remote.rms_over_mn, local.rms_over_mn)
    np.testing.assert_array_equal(remote.off_rms_over_mn, local.off_rms_over_mn)
    assert remote.rms_over_mn.shape == (2, 1, len(local.segment_names))


@pytest.mark.slow
def test_the_load_phases_through_dask_match_local(scheduler):
    from mrdrive_core.experiments import scoreboard

    rig = load_rig("reverse")
    kw = dict(phases=(0.4, 2.0), duration_s=0.1, window_s=0.1)
    remote = scoreboard.load_phase_spread(rig, ("off", "passive"), scheduler=scheduler, **kw)
    local = scoreboard.load_phase_spread(rig, ("off", "passive"), workers=1, **kw)
    assert remote == local
    assert remote["modes"]["off"]["percent"] == [100.0, 100.0]


@pytest.mark.slow
def test_the_limit_starts_through_dask_match_local(scheduler, monkeypatch):
    from mrdrive_core.experiments import limit_runs
    from mrdrive_core.optimal.limit import LimitSettings

    monkeypatch.setenv("MRDRIVE_CACHE", "off")      # nothing resumed from a task file
    rig = load_rig("nominal")
    s = LimitSettings(duration_s=0.1, window_s=0.1, max_iter=3, starts=("k_max", "passive"))
    remote = limit_runs.compute_limit(rig, s, scheduler=scheduler)
    local = limit_runs.compute_limit(rig, s, workers=1)
    np.testing.assert_array_equal(remote.k, local.k)
    assert remote.objective == local.objective
    assert set(remote.starts) == {"k_max", "passive"}
    assert {n: v["objective"] for n, v in remote.starts.items()} == \
        {n: v["objective"] for n, v in local.starts.items()}


@pytest.mark.slow
def test_robustness_cases_through_dask_match_local(scheduler):
    from mrdrive_core.experiments import feedback_study as fs

    rig = load_rig("nominal")
    cases = (("stiffness x0.8", 0.8, 1.0, False, 0.0), ("all", 0.8, 0.3, True, 0.005))
    remote = fs.robustness(rig, cases=cases, duration_s=0.1, scheduler=scheduler)
    local = fs.robustness(rig, cases=cases, duration_s=0.1, workers=1)
    assert remote == local
    assert [c["name"] for c in remote["cases"]] == ["stiffness x0.8", "all"]


def _blas_threads(_task):
    from threadpoolctl import threadpool_info
    return sorted({i["num_threads"] for i in threadpool_info()})


def test_local_workers_run_blas_on_their_thread_budget():
    """Two local workers do not oversubscribe 2 cores with a BLAS pool each:
    every worker's BLAS runs ``WORKER_BLAS_THREADS`` thread(s), whatever
    the parent's pool."""
    from threadpoolctl import threadpool_limits

    from mrdrive_core.experiments import sweep

    with threadpool_limits(limits=2):          # the parent's pool: 2 threads
        out = sweep.map_parallel(_blas_threads, range(4), workers=2)
    assert out == [[sweep.WORKER_BLAS_THREADS]] * 4


@pytest.mark.slow
def test_the_limit_starts_on_two_local_workers_match_one(monkeypatch):
    """Two forked workers (the adjoint warmed in the parent before the fork,
    BLAS on one thread) give the one-process result bit for bit."""
    from mrdrive_core.experiments import limit_runs
    from mrdrive_core.optimal.limit import LimitSettings

    monkeypatch.setattr(limit_runs, "_task_path", lambda *a: None)   # nothing resumed
    rig = load_rig("nominal")
    s = LimitSettings(duration_s=0.1, window_s=0.1, max_iter=3, starts=("k_max", "passive"))
    two = limit_runs.compute_limit(rig, s, workers=2)
    one = limit_runs.compute_limit(rig, s, workers=1)
    np.testing.assert_array_equal(two.k, one.k)
    assert {n: v["objective"] for n, v in two.starts.items()} == \
        {n: v["objective"] for n, v in one.starts.items()}
