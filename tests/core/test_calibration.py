"""Calibration of the bundled rigs and the model-updating fit."""
import io
import json
from contextlib import redirect_stdout

import numpy as np
import pytest

from mrdrive_core.experiments.identification import calibrate
from mrdrive_core.model import hybrid, rig
from mrdrive_core.model.natural_frequencies import natural_frequencies_hz


@pytest.fixture(scope="module")
def nominal():
    r = rig.load_rig("nominal")
    return r, hybrid.build(r)


def test_paper_targets_met_by_the_rig_files():
    for name in ("nominal", "reverse"):
        r = rig.load_rig(name)
        f = natural_frequencies_hz(r, 3)
        assert abs(f[0] / 42.6 - 1) < 0.005
        assert abs(f[2] / 296.4 - 1) < 0.005
        assert 42.6 < f[1] < 296.4
        assert abs(r.total_inertia_kgm2 / 0.215 - 1) < 0.01
        # each ring within the identification's cap (docs/identification.md)
        assert all(0 < d.ring_inertia_kgm2 <= 0.02 for d in r.dampers)


def _max_slope_element(r, m, k):
    """Name of the shaft element holding the largest |Theta'_k| (dense)."""
    best, name = -1.0, None
    for e in r.shafts():
        x = np.linspace(e.x_start_m, e.x_end_m, 60)[1:-1]
        s = np.abs(m.slope(k, x)).max()
        if s > best:
            best, name = s, e.name
    return name


def _max_gradient_element(r, m, k):
    """Name of the element (shaft or coupling) with the largest angle
    gradient |dTheta_k/dx|: a shaft's largest slope, a coupling's angle jump
    over its installation length."""
    grad = {}
    for e in r.elements:
        if e.kind == "shaft":
            x = np.linspace(e.x_start_m, e.x_end_m, 60)[1:-1]
            grad[e.name] = np.abs(m.slope(k, x)).max()
        elif e.kind == "coupling" and e.length_m > 0:
            eps = 1e-9
            grad[e.name] = abs(m.eigenfunction(k, e.x_end_m + eps)[0]
                               - m.eigenfunction(k, e.x_start_m - eps)[0]) / e.length_m
    return max(grad, key=grad.get)


def test_mode_shapes_have_the_papers_features(nominal):
    r, m = nominal
    seg = {s.name: s.x_m for s in r.segments}
    at = lambda k, name: abs(m.eigenfunction(k, r.sensor(name).x_m)[0])
    torque = lambda k: {n: abs(m.torque_shape(k, x)[0]) for n, x in seg.items()}
    # mode 1: large at motor and tool, largest gradient at the overload
    # coupling.  On the identified line (f2 = 66.7 Hz by the thin shaft
    # between the dampers) the tool's amplitude is 0.55 (0.9 on the assumed
    # line): still the largest of the line's part right of the mode-1 node,
    # the end of the tool side
    assert at(1, "motor") > 0.8 and at(1, "tool") > 0.5
    oc = r.element("overload_coupling")
    right = np.linspace(oc.x_end_m, r.length_m, 200)
    assert at(1, "tool") >= 0.99 * np.abs(m.eigenfunction(1, right)).max()
    t1 = torque(1)
    assert max(t1, key=t1.get) == "overload_coupling"
    # "the greatest modal displacement gradient of the first eigenform occurs
    # in the vicinity of the overload coupling": across it (the thin shaft
    # between the dampers has the largest slope of the shafts alone)
    assert _max_gradient_element(r, m, 1) == "overload_coupling"
    # mode 2: largest gradient between the MR dampers, large at the motor
    t2 = torque(2)
    assert max(t2, key=t2.get) == "between_dampers"
    assert _max_slope_element(r, m, 2) == "shaft_between_dampers"
    assert at(2, "motor") > 0.8
    # mode 3: large at the tool, nearly still at the motor and both dampers
    assert at(3, "tool") > 0.8
    for name in ("motor", "damper_1", "damper_2"):
        assert at(3, name) < 0.1


def test_reverse_has_the_same_frequencies():
    a = hybrid.build(rig.load_rig("nominal")).natural_frequencies(1500.0)
    b = hybrid.build(rig.load_rig("reverse")).natural_frequencies(1500.0)
    np.testing.assert_allclose(a, b)


def test_fit_recovers_known_parameters(nominal):
    """Model updating on synthetic 'measurements' from a known rig."""
    true, _ = nominal
    f = natural_frequencies_hz(true, 3)
    targets = {1: f[0], 3: f[2]}
    params = calibrate.PAPER_PARAMETERS
    start = rig.with_parameters(true, {
        "elements[overload_coupling].stiffness_nm_rad": 7000.0,
        "elements[coupling_2].stiffness_nm_rad": 1.2e5,
        "elements[inertial_disk_1].inertia_kgm2": 0.05,
        "elements[inertial_disk_2].inertia_kgm2": 0.05})
    res = calibrate.fit(start, params, targets, total_inertia_kgm2=true.total_inertia_kgm2)
    assert res.success and res.max_relative_error < 1e-8
    pv = res.path_values()
    for path, v in pv.items():
        assert v == pytest.approx(rig.get_path(true.data, path), rel=1e-6)
    assert res.initial["overload coupling stiffness [N m/rad]"] == 7000.0


def test_fit_with_paths_and_fem_model(nominal):
    """Paths with default bounds (0.1x..10x), one frequency, the FEM model."""
    r, _ = nominal
    res = calibrate.fit(r, ["elements[overload_coupling].stiffness_nm_rad"],
                        {1: 40.0}, model="fem")
    assert res.success and abs(res.achieved_hz[1] / 40.0 - 1) < 1e-8
    assert res.values["elements[overload_coupling].stiffness_nm_rad"] < \
        r.element("overload_coupling").stiffness_nm_rad
    with pytest.raises(ValueError):
        calibrate.fit(r, {"elements[coupling_2].stiffness_nm_rad": (5.0, 1.0)}, {3: 300.0})
    with pytest.raises(ValueError):
        calibrate.fit(r, ["elements[coupling_2].stiffness_nm_rad"], {0: 300.0})


def test_fit_paper_from_the_rig_file(nominal):
    r, _ = nominal
    res = calibrate.fit_paper(r)
    assert res.success and res.max_relative_error < 1e-6
    # the rig file holds the fit rounded to 4 significant digits
    for path, v in res.path_values().items():
        assert rig.get_path(r.data, path) == pytest.approx(v, rel=1e-3)


def _cli(argv):
    from mrdrive_cli.__main__ import main
    buf = io.StringIO()
    with redirect_stdout(buf):
        rc = main(argv)
    return rc, buf.getvalue()


@pytest.mark.parametrize("name", ["nominal", "reverse"])
def test_eigen_json(name):
    rc, out = _cli(["eigen", "--rig", name, "--json"])
    assert rc == 0
    d = json.loads(out)
    assert d["fem_elements"] == 74
    assert abs(d["total_inertia_kgm2"] / 0.215 - 1) < 0.01
    h, f = np.array(d["hybrid_hz"]), np.array(d["fem_hz"])
    assert np.all(np.diff(h) > 0) and np.all(h > 0) and len(h) >= 6
    assert abs(h[0] / 42.6 - 1) < 0.005 and abs(h[2] / 296.4 - 1) < 0.005
    assert np.max(np.abs(f[:6] / h[:6] - 1)) < 0.01


@pytest.mark.slow
def test_eigen_table_and_plot(tmp_path):
    png = tmp_path / "eig.png"
    rc, out = _cli(["eigen", "--elements", "40", "--plot", str(png)])
    assert rc == 0 and "hybrid [Hz]" in out and "total inertia" in out
    assert png.stat().st_size > 10_000
    rc, _ = _cli(["eigen", "--rig", str(tmp_path / "missing.yaml")])
    assert rc == 2
