"""The offline limit over the scoreboard's load phases (``scoreboard.
limit_phase_spread``): each phase's own optimum, beside the laws' spread."""
from __future__ import annotations

import numpy as np
import pytest

from mrdrive_core.experiments import limit_runs, scoreboard
from mrdrive_core.experiments.phases import SCORE_PHASES, load_phase_rig
from mrdrive_core.model.rig import load_rig
from mrdrive_core.optimal import limit

#: a short problem: 0.1 s, 10 ms intervals, one start, 3 iterations
SHORT = dict(duration_s=0.1, window_s=0.1, interval_s=0.01, starts=("k_max",), max_iter=3)


@pytest.mark.slow
def test_each_phase_is_its_own_optimum_and_no_worse_than_its_start(tmp_path, monkeypatch):
    """Each phase's figure is the limit of the rig at that phase (the cached
    result of that phase's rig, not phase 0's), never above the constant
    k_max it starts from (run by ``evaluate_schedule`` at that phase), and
    the phases differ (the tool's steps move)."""
    monkeypatch.setenv("MRDRIVE_CACHE", str(tmp_path))
    rig = load_rig("reverse")
    phases = SCORE_PHASES[1:3]
    out = scoreboard.limit_phase_spread(rig, phases=phases, workers=1, **SHORT)
    assert len(out["percent"]) == 2
    assert out["min"] <= out["mean"] <= out["max"]
    assert abs(out["percent"][0] - out["percent"][1]) > 1e-3
    settings = limit.LimitSettings(**SHORT)
    for phase, got in zip(phases, out["percent"]):
        prig = load_phase_rig(rig, phase)
        cached = limit_runs.cached_limit(prig, **SHORT)
        assert cached is not None and cached.dynamic_percent_of_off == got
        times = np.asarray(cached.times)
        k_max = np.array([d.k_max for d in prig.dampers], dtype=float)
        start = limit.evaluate_schedule(prig, times, np.tile(k_max, (len(times), 1)),
                                        settings.duration_s, settings.window_s)
        assert got <= start["dynamic_percent_of_off"] + 0.01


def test_the_spread_adds_the_limit_only_when_asked(monkeypatch):
    """``load_phase_spread(limit=True)`` puts ``limit_phase_spread``'s result
    under mode "limit" at the same phases and says what it is."""
    seen = {}

    def fake(rig, *, phases, workers, scheduler, log):
        seen["phases"] = list(phases)
        return {"mean": 1.0, "min": 1.0, "max": 1.0, "percent": [1.0] * len(phases)}

    monkeypatch.setattr(scoreboard, "limit_phase_spread", fake)
    monkeypatch.setattr(scoreboard, "map_parallel",
                        lambda f, tasks, *a, **k: [{"off": 100.0} for _ in tasks])
    rig = load_rig("nominal")
    plain = scoreboard.load_phase_spread(rig, ("off",), phases=(0.5, 1.5))
    assert "limit" not in plain["modes"] and plain["limit_note"] == scoreboard.LIMIT_NOTE
    both = scoreboard.load_phase_spread(rig, ("off",), phases=(0.5, 1.5), limit=True)
    assert seen["phases"] == [0.5, 1.5]
    assert both["modes"]["limit"]["percent"] == [1.0, 1.0]
    assert both["limit_note"] == scoreboard.LIMIT_PHASES_NOTE
