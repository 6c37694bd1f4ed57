"""compare's "limit" row: read from the disk cache, run through the same plant."""
import json

import numpy as np
import pytest

from mrdrive_core.control.controllers import control_setup
from mrdrive_core.experiments import closed_loop, limit_runs
from mrdrive_core.optimal import limit
from mrdrive_core.model.rig import load_rig


@pytest.mark.slow
def test_compare_reads_a_cached_limit_and_runs_its_schedule(tmp_path, monkeypatch):
    """A cached schedule holding the passive optimum's k constant gives the
    passive run's figures (same plant, same k from t = 0), and without a
    cache entry compare(limit="cached") adds no row and computes nothing."""
    monkeypatch.setenv("MRDRIVE_CACHE", str(tmp_path))
    rig = load_rig("nominal")
    setup = control_setup(rig)
    cmp = closed_loop.compare(rig, duration_s=0.3, modes=("off",), setup=setup,
                              limit="cached")
    assert "limit" not in cmp.modes and cmp.limit is None
    assert "limit" not in cmp.to_json()

    settings = limit.LimitSettings()
    lag = float(rig.dampers[0].lag_s)
    times = np.arange(0.0, 1.0, lag)
    res = limit.LimitResult(
        rig=rig.name, times=times.tolist(),
        k=np.tile(setup.passive.k, (len(times), 1)).tolist(), interval_s=lag, lag_s=lag,
        ring_inertia_kgm2=[], dynamic_percent_of_off=float("nan"),
        total_percent_of_off=float("nan"), peaks_over_mn={}, objective=float("nan"),
        iterations=0, history=[], starts={}, best_start="passive",
        settings={"duration_s": 0.3})
    path = limit_runs._cache_path(rig, settings)
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(res.as_dict()))

    cmp = closed_loop.compare(rig, duration_s=0.3, modes=("off", "passive"), setup=setup,
                              limit="cached", output_rate_hz=1000.0)
    got = cmp.modes["limit"].dynamic_percent_of_off
    want = cmp.modes["passive"].dynamic_percent_of_off
    assert cmp.limit.best_start == "passive"
    assert cmp.to_json()["limit"]["best_start"] == "passive"
    assert abs(got - want) < 0.5, (got, want)
    assert got < 99.0          # the dampers act: not the uncontrolled run


@pytest.mark.slow
def test_feedback_grid_case_on_the_rig_as_it_is_equals_compare():
    """The design chart's causal column at the rig's own lag and rings is the
    feedback mode of compare on the rig itself (rig_variant is the identity)."""
    from mrdrive_core.experiments import design_chart

    rig = load_rig("nominal")
    lag = float(rig.dampers[0].lag_s)
    J = float(rig.dampers[0].ring_inertia_kgm2)
    row = design_chart._feedback_case((rig, lag, J))
    cmp = closed_loop.compare(rig, modes=("off", "feedback"))
    assert row["feedback_percent"] == cmp.modes["feedback"].dynamic_percent_of_off
    assert 0.0 < row["feedback_percent"] < 100.0


def test_summarise_refuses_runs_sampled_at_different_rates():
    rig = load_rig("nominal")
    off, _ = closed_loop.run_mode(rig, "off", duration_s=0.1, output_rate_hz=1000.0)
    fast, _ = closed_loop.run_mode(rig, "off", duration_s=0.1, output_rate_hz=2000.0)
    import pytest
    with pytest.raises(ValueError, match="sampled at different times"):
        closed_loop.summarise(rig, {"off": off, "other": fast})
