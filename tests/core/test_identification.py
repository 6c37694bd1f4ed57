"""Identification of the rig's unknowns (experiments.identification.unknowns):
synthetic uncontrolled runs with known values are recovered, the damping
map against the complex eigenvalues, closed forms, the bounds, and that it
never reads a controlled run."""
import math

import numpy as np
import pytest

from mrdrive_core.control import controllers
from mrdrive_core.experiments import closed_loop
from mrdrive_core.experiments.identification import unknowns as idf
from mrdrive_core.model import hybrid
from mrdrive_core.model.natural_frequencies import natural_frequencies_hz
from mrdrive_core.model.rig import load_rig, with_parameters
from mrdrive_core.plant import plant


@pytest.fixture(scope="module")
def rig():
    return load_rig("nominal")


@pytest.mark.slow
def test_with_f2_keeps_f1_f3_and_inertia(rig):
    r = idf.with_f2(rig, 80.0).rig
    np.testing.assert_allclose(natural_frequencies_hz(r, 3), [42.6, 80.0, 296.4],
                               rtol=1e-6)
    assert r.total_inertia_kgm2 == pytest.approx(0.215, rel=1e-6)


def test_damping_is_linear_in_the_unknowns_and_the_prior_has_its_loss_factor(rig):
    """zeta from the linear map equals the complex-eigenvalue zeta (2 %); the
    prior's dashpots have the loss factor eta at their modes' frequencies."""
    S = idf.damping_sensitivity(rig)
    cur = idf.line_damping(rig)
    z_lin = sum(S[k] * cur[k] for k in S)
    np.testing.assert_allclose(z_lin, idf.modal_damping(hybrid.modal_line(rig)), rtol=0.02)
    r = idf.with_prior_damping(rig, eta=0.01)
    f = natural_frequencies_hz(r, 3)
    for name, m in idf.COUPLING_MODES.values():
        assert idf.coupling_loss_factor(r, name, f[m - 1]) == pytest.approx(0.01, rel=1e-9)


def test_mr_drum_closed_forms():
    d = idf.mr_drum(60.0, radius_m=0.07, tau_y_pa=50e3)
    assert 2 * math.pi * d.radius_m ** 2 * d.active_length_m * 50e3 == pytest.approx(60.0)
    ri, ro = d.radius_m + d.gap_m, d.radius_m + d.gap_m + d.wall_m
    m_wall = 7850 * math.pi * d.drum_length_m * (ro ** 2 - ri ** 2)
    j_web = 7850 * math.pi * d.web_m * ro ** 4 / 2
    assert m_wall * ri ** 2 < d.ring_inertia_kgm2 - j_web < m_wall * ro ** 2
    assert d.k_off == pytest.approx(2 * math.pi * 0.07 ** 3 * d.active_length_m * 0.1 / 1e-3)
    # the lightest drum is not heavier than any drum of the same torque
    assert idf.lightest_drum(60.0, 50e3).ring_inertia_kgm2 <= d.ring_inertia_kgm2


@pytest.mark.parametrize("name", ["nominal", "reverse"])
def test_every_identified_value_of_the_rig_files_is_inside_its_bound(name):
    rows = idf.rig_bounds(load_rig(name))
    assert {n for n, _, _ in rows} >= {"f2", "zeta1", "zeta2", "zeta3", "tau"}
    for label, v, (lo, hi) in rows:
        assert lo <= v <= hi * (1 + 1e-9), (label, v, lo, hi)


@pytest.mark.slow
def test_identification_never_reads_a_controlled_run(monkeypatch, rig):
    """The whole identification (f2 scan, damping sensitivity, the table)
    runs only uncontrolled runs: every simulate call has no controller, and
    nothing builds a control law or calls the closed-loop runs; every value
    it returns is inside its declared bound."""
    assert idf.READS_CONTROLLED_RUNS is False
    with pytest.raises(ValueError):
        idf.uncontrolled_run(rig, 0.1, controller=lambda s: np.ones(2))
    seen = []
    real = plant.simulate

    def spy(*a, **kw):
        seen.append(kw.get("controller"))
        return real(*a, **kw)

    def forbidden(*a, **kw):
        raise AssertionError("the identification touched the control path")

    monkeypatch.setattr(plant, "simulate", spy)
    for mod, fn in ((controllers, "control_setup"), (controllers, "make_controller"),
                    (closed_loop, "compare"), (closed_loop, "run_mode"),
                    (closed_loop, "control_setup"), (closed_loop, "make_controller")):
        monkeypatch.setattr(mod, fn, forbidden)
    f2r = idf.identify_f2(rig, grid_hz=[66.0, 67.0], refine_hz=1.0, workers=1)
    out = idf.identify(rig, f2_result=f2r)
    assert len(seen) > 10 and all(c is None for c in seen)
    assert out["all_inside_bounds"]
    assert all(u.inside_bound for u in out["unknowns"])
    assert 66.0 <= out["f2"]["f2_hz"] <= 67.0


@pytest.mark.slow
def test_synthetic_uncontrolled_run_recovers_f2_and_damping(rig):
    """A synthetic uncontrolled start-up with a known f2 knob (the shaft
    between the dampers) and known overload / brake-side dashpots: the
    output-error fit from a start 2.6 % / 2x off recovers them, f2 and
    zeta1, zeta3 within 2 % (noise-free)."""
    paths = [idf.F2_PATH, idf.DAMPING_PATHS["d_overload"], idf.DAMPING_PATHS["d_coupling_2"]]
    truth = [0.0190, 0.25, 1.6]
    rt = with_parameters(rig, dict(zip(paths, truth)))
    res = idf.uncontrolled_run(rt, 0.4)
    fit = idf.fit_uncontrolled_run(res.t, res.segment_torques, rig, paths, [0.0185, 0.5, 3.2],
                                   windows_s=(0.1, 0.2, 0.4), max_nfev=25)
    np.testing.assert_allclose([fit["values"][p] for p in paths], truth, rtol=0.02)
    rh = with_parameters(rig, fit["values"])
    assert natural_frequencies_hz(rh, 2)[1] == pytest.approx(
        natural_frequencies_hz(rt, 2)[1], rel=0.02)
    z_t = idf.modal_damping(hybrid.modal_line(rt))
    z_h = idf.modal_damping(hybrid.modal_line(rh))
    np.testing.assert_allclose(z_h[[0, 2]], z_t[[0, 2]], rtol=0.02)


@pytest.mark.slow
def test_ring_inertia_recovered_from_a_held_k_run_up(rig):
    """The rings add their inertia to the line's once engaged: from the motor
    speed of a synthetic run-up with the dampers held at k_max (no control
    law) the ring inertia is recovered within 2 %."""
    J_true = 0.015
    rt = idf.with_rings(rig, J_true)
    k = rt.dampers[0].k_max
    tr = idf.held_k_run(rt, k, 0.6, output_rate_hz=1000.0)
    assert np.all(tr.k_effective[tr.t > 0.03] > 0.99 * k)      # 5 ms lag
    fit = idf.fit_ring_inertia(tr.t, idf.motor_speed(tr), rig, k, bounds=(0.005, 0.03),
                               xtol=1e-5)
    assert fit["ring_inertia_kgm2"] == pytest.approx(J_true, rel=0.02)


def test_write_rig_values_keeps_the_file_and_reads_back(tmp_path, rig):
    src = load_rig("nominal").source
    p = tmp_path / "n.yaml"
    text = open(src, encoding="utf-8").read()
    p.write_text(text, encoding="utf-8")
    vals = {"elements[overload_coupling].damping_nms_rad": 0.5,
            "shaft_defaults.tau_s": 1.5e-7, "dampers[1].ring_inertia_kgm2": 0.015,
            idf.F2_PATH: 0.0181234567}
    idf.write_rig_values(p, vals)
    r = load_rig(str(p))
    got = idf.rig_values(r, vals)
    for k, v in vals.items():
        assert got[k] == pytest.approx(v, rel=1e-6)
    new = p.read_text(encoding="utf-8")
    # only the numbers changed: same lines, same comments
    assert len(new.splitlines()) == len(text.splitlines())
    assert [ln for ln in new.splitlines() if ln.lstrip().startswith("#")] == \
        [ln for ln in text.splitlines() if ln.lstrip().startswith("#")]
    with pytest.raises(KeyError):
        idf.write_rig_values(p, {"elements[no_such].damping_nms_rad": 1.0})
