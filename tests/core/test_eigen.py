"""`analysis.eigen` (what `mrdrive eigen` prints and the report's frequency
table): chains of rigid disks on massless couplings against their closed-form
natural frequencies, in both models, and the calibration checks it reports."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mrdrive_core.analysis import eigen
from mrdrive_core.model import rig
from mrdrive_core.model.natural_frequencies import PAPER_TARGETS_HZ, PAPER_TOTAL_INERTIA_KGM2


def chain(inertias, stiffnesses, dampers=()):
    """Rig of disks J_i [kg m^2] joined by couplings k_i [N m/rad], 0.1 m each."""
    els = []
    for i, J in enumerate(inertias):
        els.append({"type": "disk", "name": f"disk{i}", "inertia_kgm2": J})
        if i < len(stiffnesses):
            els.append({"type": "coupling", "name": f"coupling{i}", "length_m": 0.1,
                        "stiffness_nm_rad": stiffnesses[i]})
    length = 0.1 * len(stiffnesses)
    return rig.rig_from_dict({
        "name": "chain", "elements": els, "shaft_defaults": {"G_pa": 80e9, "density_kg_m3": 7850},
        "segments": [], "dampers": list(dampers),
        "motor_segment": {"x_start_m": 0.0, "x_end_m": 0.0},
        "tool_segment": {"x_start_m": length, "x_end_m": length}})


def test_two_disks_on_a_spring():
    """2 DOF: one elastic mode, omega^2 = k (1/J1 + 1/J2), in both models."""
    J1, J2, k = 0.02, 0.05, 3.0e4
    out = eigen.analyse(chain([J1, J2], [k]), n_elements=10)
    f = math.sqrt(k * (1 / J1 + 1 / J2)) / (2 * math.pi)
    assert out["hybrid_hz"] == pytest.approx([f], rel=1e-12)
    assert out["fem_hz"] == pytest.approx([f], rel=1e-9)
    assert out["max_relative_difference_first6"] < 1e-9


def test_three_equal_disks_on_two_equal_springs():
    """J - k - J - k - J: omega^2 = k/J and 3 k/J (eigenvalues of the chain's
    stiffness matrix over J: 0, 1, 3)."""
    J, k = 0.04, 2.0e4
    out = eigen.analyse(chain([J, J, J], [k, k]), n_elements=10)
    ref = np.sqrt(np.array([1.0, 3.0]) * k / J) / (2 * math.pi)
    np.testing.assert_allclose(out["hybrid_hz"], ref, rtol=1e-12)
    np.testing.assert_allclose(out["fem_hz"], ref, rtol=1e-9)
    np.testing.assert_allclose(out["relative_difference"], 0.0, atol=1e-9)


def test_modes_above_f_max_are_left_out():
    J, k = 0.04, 2.0e4
    f1 = math.sqrt(k / J) / (2 * math.pi)           # 112.5 Hz; f2 = sqrt(3) f1
    out = eigen.analyse(chain([J, J, J], [k, k]), n_elements=10, f_max_hz=1.2 * f1)
    assert out["hybrid_hz"] == pytest.approx([f1], rel=1e-12)
    assert len(out["fem_hz"]) == 1


def test_the_calibration_checks_it_reports():
    """Targets against the paper (f1, f3 and the total inertia), inertias."""
    J1, J2, k = 0.1, 0.115, 1.0e4
    r = chain([J1, J2], [k])
    out = eigen.analyse(r, n_elements=10)
    f1 = out["hybrid_hz"][0]
    t = out["targets"]
    assert set(t) == {"f1_hz", "total_inertia_kgm2"}   # f3: the chain has one mode
    assert t["f1_hz"]["target"] == PAPER_TARGETS_HZ[1]
    assert t["f1_hz"]["relative_error"] == pytest.approx(f1 / PAPER_TARGETS_HZ[1] - 1)
    assert out["total_inertia_kgm2"] == pytest.approx(J1 + J2, rel=1e-12)
    ti = PAPER_TOTAL_INERTIA_KGM2
    assert t["total_inertia_kgm2"]["relative_error"] == pytest.approx((J1 + J2) / ti - 1)
    assert out["ring_inertia_kgm2"] == 0.0 and out["ring_to_line_inertia"] == 0.0
    assert out["length_m"] == pytest.approx(0.1) and out["fem_elements"] == 10
    # f1 alone (the report's filter cut-off comes from it): the same closed form
    assert eigen.first_elastic_hz(r) == pytest.approx(
        math.sqrt(k * (1 / J1 + 1 / J2)) / (2 * math.pi), rel=1e-12)
