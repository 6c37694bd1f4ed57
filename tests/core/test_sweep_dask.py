"""`sweep` over a Dask cluster gives the same map as the local process pool.

The cluster is an in-process LocalCluster bound to 127.0.0.1 (loopback only).
"""
from __future__ import annotations

import numpy as np


def test_sweep_on_a_loopback_dask_cluster_matches_local():
    from distributed import LocalCluster

    from mrdrive_core.experiments import sweep
    from mrdrive_core.model.rig import load_rig

    rig = load_rig("nominal")

    k1, k2 = [0.0, 1.0], [0.5]
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
                      host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        remote = sweep.sweep(rig, k1, k2, duration_s=0.05,
                             scheduler=cluster.scheduler_address)
    local = sweep.sweep(rig, k1, k2, duration_s=0.05, workers=1)
    np.testing.assert_array_equal(remote.rms_over_mn, local.rms_over_mn)
    np.testing.assert_array_equal(remote.off_rms_over_mn, local.off_rms_over_mn)
    assert remote.rms_over_mn.shape == (2, 1, len(local.segment_names))
