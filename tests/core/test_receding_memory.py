"""A receding law's memory stays bounded over a long run: the past torque
rows it holds (``receding.PastRows``) and its per-decision statistics
(``receding.STATS_KEPT``).  Before, every decision's predicted torques were
held for the whole run (about 10 kB per decision, 7 GB per hour of a
realtime graph)."""
from __future__ import annotations

import numpy as np
import pytest

from mrdrive_core.model.rig import load_rig
from mrdrive_core.optimal import receding
from mrdrive_core.plant import plant as P


class _Reference:
    """Every row, as the law held them before."""

    def __init__(self):
        self.rows = []

    def window(self, n):
        i0 = max(0, len(self.rows) - n)
        return np.asarray(self.rows[i0:]), i0


def test_the_window_of_the_kept_rows_is_the_window_of_every_row():
    """Random appends, replacements, extensions and drops: the same length,
    window and row index as a list of every row."""
    rng = np.random.default_rng(7)
    keep = 13
    rows, ref = receding.PastRows(keep), _Reference()
    for _ in range(600):
        op = rng.integers(4)
        if op == 0 or not ref.rows:
            r = rng.normal(size=3)
            rows.append(r)
            ref.rows.append(r.copy())
        elif op == 1:
            r = rng.normal(size=3)
            rows[-1] = r
            ref.rows[-1] = r.copy()
        elif op == 2:
            block = rng.normal(size=(int(rng.integers(0, 8)), 3))
            rows.extend(block)
            ref.rows.extend(block.copy())
        else:   # as a late decision does: the last interval's rows re-written
            n = int(rng.integers(0, min(5, len(ref.rows)) + 1))
            rows.drop_last(n)
            del ref.rows[len(ref.rows) - n:]
            block = rng.normal(size=(n + int(rng.integers(0, 4)), 3))
            rows.extend(block)
            ref.rows.extend(block.copy())
        assert len(rows) == len(ref.rows)
        n = int(rng.integers(1, keep - 4))
        got, i0 = rows.window(n)
        want, j0 = ref.window(n)
        assert i0 == j0
        np.testing.assert_array_equal(got, want)
        assert len(rows._rows) <= 2 * keep


def test_a_kept_row_is_a_copy_and_a_too_long_window_is_refused():
    rows = receding.PastRows(4)
    T = np.arange(12.0).reshape(4, 3)
    rows.extend(T)
    T[:] = -1.0                       # the caller's array changes afterwards
    got, i0 = rows.window(4)
    np.testing.assert_array_equal(got, np.arange(12.0).reshape(4, 3))
    assert i0 == 0
    with pytest.raises(ValueError, match="only 4 are kept"):
        rows.window(5)
    with pytest.raises(IndexError, match="cannot drop 5"):
        rows.drop_last(5)
    rows.extend(np.ones((6, 3)))      # 10 rows: trimmed to the newest 4
    assert len(rows) == 10 and rows.window(4)[1] == 6
    rows.drop_last(3)
    with pytest.raises(ValueError, match="only 1 are held"):
        rows.window(2)
    with pytest.raises(ValueError, match="keep must be >= 1"):
        receding.PastRows(0)


def test_a_long_run_keeps_a_bounded_past_and_bounded_statistics(monkeypatch):
    """A causal law over 100 decisions holds no more rows than its local
    window and a late decision need (twice that, before a trim), and the
    newest STATS_KEPT statistics; its decision cost counts every decision."""
    monkeypatch.setattr(receding, "STATS_KEPT", 7)
    rig = load_rig("nominal")
    s = receding.RecedingSettings(horizon=2, max_iter=1, past_s=0.01)
    law = receding.CausalLaw(rig, s, 1.0, observer="model")
    P.simulate(rig, duration_s=0.5, controller=law, control_period_s=1e-3)
    inner = law.law
    assert inner.i >= 100
    keep = inner.n_past + 2 * inner.model.rows_per_interval + 1
    assert inner.rows.keep == keep
    assert len(inner.rows._rows) <= 2 * keep
    assert len(inner.rows) >= inner.i * inner.model.rows_per_interval   # counted from t = 0
    assert all(len(v) == 7 for v in inner.stats.values())
    cost = receding.decision_cost(inner.stats, inner.i)
    assert cost["decisions"] == inner.i
    assert 0.0 < cost["cpu_p50_s"] <= cost["cpu_p99_s"] <= cost["cpu_max_s"]
    assert 0.0 < cost["wall_p50_s"] <= cost["wall_p99_s"] <= cost["wall_max_s"]
    assert receding.decision_cost({}, 0) == {"decisions": 0}
