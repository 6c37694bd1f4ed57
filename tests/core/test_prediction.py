"""`experiments.prediction` (what `mrdrive predict` computes): its pieces that
run no closed loop, against hand-made inputs.  The closed loop it summarises
(`closed_loop.compare`): tests/core/test_closed_loop.py; the identification
it varies (`identification.unknowns.with_*`): tests/core/test_identification.py."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from mrdrive_core.experiments import prediction
from mrdrive_core.model.rig import load_rig


def test_verdict_against_the_paper():
    v = prediction._verdict({"dynamic_percent_of_off": 60.0, "paper_percent_of_off": 51.4})
    assert v["points_above_paper"] == pytest.approx(8.6) and v["within_goal"] is False
    v = prediction._verdict({"dynamic_percent_of_off": 45.0, "paper_percent_of_off": 49.7})
    assert v["points_above_paper"] == pytest.approx(-4.7) and v["within_goal"] is True
    assert prediction._verdict({"dynamic_percent_of_off": 70.0, "paper_percent_of_off": None}) \
        == {"points_above_paper": None, "within_goal": None}


def test_damper_demand_is_the_largest_torque_and_slip():
    """Two dampers at sensors "d1" and "d2": max |M_D| per damper, and the
    largest |shaft speed at the damper - ring speed|."""
    t = np.linspace(0.0, 1.0, 5)
    shaft = np.column_stack([10 * t, 20 * t, 5 + 0 * t])      # sensors: motor, d1, d2
    rings = np.column_stack([8 * t, 5 + 0 * t])
    res = SimpleNamespace(damper_torques=np.column_stack([-3 * t, np.sin(7 * t)]),
                          sensor_names=("motor", "d1", "d2"), damper_names=("d1", "d2"),
                          sensor_speeds=shaft, ring_speeds=rings)
    out = prediction.damper_demand(res)
    assert out["torque_max_nm"] == pytest.approx([3.0, np.abs(np.sin(7 * t)).max()])
    assert out["slip_max_rad_s"] == pytest.approx([12.0, 0.0])


def test_constant_k_controller_returns_its_k_each_call():
    ctrl = prediction.ConstantK([0.5, 2.0])
    k = ctrl(None)
    k[0] = 99.0                                  # the caller may change what it got
    np.testing.assert_array_equal(ctrl(None), [0.5, 2.0])


def test_chart_k_max_follows_the_lanchester_optimum_above_the_rigs():
    assert prediction.chart_k_max(0.0107) == 10.0          # the rigs' k_max
    assert prediction.chart_k_max(0.05) == pytest.approx(25.0)
    assert all(prediction.chart_k_max(j) >= 500.0 * j for j in prediction.CHART_RINGS)


def test_tornado_cases_move_each_unknown_across_its_bound():
    cases = prediction.tornado_cases(66.7, 70.0)
    assert cases[0][2] == {"f2_hz": 70.0} and "66.7 -> peaks-only 70.0" in cases[0][0]
    keys = {k for _, lo, hi in cases for k in (*lo, *hi)}
    assert keys == {"f2_hz", "zeta", "tau", "ring", "k_max", "t_end", "load_reading"}
    assert len({label for label, *_ in cases}) == len(cases)


def test_variant_moves_the_rings_and_keeps_the_rest():
    nominal = load_rig("nominal")
    base = prediction.variant(nominal)
    r = prediction.variant(nominal, ring=0.03, k_max=15.0)
    assert [d.ring_inertia_kgm2 for d in r.dampers] == [0.03, 0.03]
    assert [d.k_max for d in r.dampers] == [15.0, 15.0]
    assert [e.name for e in r.elements] == [e.name for e in base.elements]
    assert prediction.variant(nominal, load_reading="literal").load["reading"] == "literal"



@pytest.mark.slow
def test_a_chart_point_builds_its_variants_line_once(monkeypatch):
    """The set-up (FRF tables), the runs' Plants and the summary all take
    the variant's line from the one built at the point's start (a variant
    no cache has seen, the set-up cache bypassed: as on a first chart run),
    and the row equals the one computed with the set-up and the summary
    building their own line."""
    import random

    from mrdrive_core.control import cache as control_cache
    from mrdrive_core.control import controllers
    from mrdrive_core.experiments import closed_loop
    from mrdrive_core.model import hybrid

    from mrdrive_core.io.diskcache import rig_fingerprint

    rig = load_rig("nominal")
    z1 = 0.004 * (1.0 + 1e-6 * random.random())        # a line in no cache yet
    mine = rig_fingerprint(prediction.variant(rig, ring=0.03, k_max=prediction.chart_k_max(0.03),
                                              zeta={1: z1}))
    built = []
    real = hybrid.modal_line

    def counting(r, *a, **k):
        if rig_fingerprint(r) == mine:
            built.append(r.name)
        return real(r, *a, **k)

    monkeypatch.setattr(control_cache, "cached_setup", lambda r, build: build(r))
    monkeypatch.setattr(hybrid, "modal_line", counting)
    row = prediction._chart_point((rig, 0.03, z1, 0.3))
    assert len(built) == 1
    monkeypatch.setattr(closed_loop, "line_of", lambda r, model="hybrid": counting(r))
    monkeypatch.setattr(prediction, "control_setup",
                        lambda r, rig_line=None: controllers.control_setup(r, cache=False))
    ref = prediction._chart_point((rig, 0.03, z1, 0.3))
    assert len(built) >= 3          # the set-up's, the point's and the summary's own
    assert row == ref
