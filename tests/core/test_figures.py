"""experiments.figures on the Agg backend: each function tried here writes a
non-empty PNG where it says, a folder-writing one creating its ``out_dir``.
Cheap settings and synthetic data; the plotted numbers are the library's and
tested where they are computed."""
import math

import numpy as np
import pytest

from mrdrive_core.experiments import figures
from mrdrive_core.experiments.sweep import SweepResult
from mrdrive_core.plant.load import LoadParams
from mrdrive_core.plant.motor import MotorParams

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _is_png(path) -> bool:
    data = path.read_bytes()
    return len(data) > len(PNG_MAGIC) and data.startswith(PNG_MAGIC)


@pytest.mark.slow
def test_motor_startup_writes_a_png(tmp_path):
    """The Fig. 4-like motor plot: a rigid run-up (plant.motor_runup) and the
    steady torque-speed curve (plant.motor_steady), at a coarse 1e-4 s step."""
    path = tmp_path / "motor.png"
    got = figures.motor_startup(MotorParams(), LoadParams(), 0.215, path, dt=1e-4)
    assert got == path and _is_png(path)


@pytest.mark.slow
def test_sweep_map_creates_its_out_dir(tmp_path):
    k1, k2 = np.array([0.1, 1.0, 10.0]), np.array([0.2, 2.0])
    names = ("a", "b", "c")
    grid = np.add.outer(np.log(k1), np.log(k2)) ** 2 + 1.0           # (3, 2)
    res = SweepResult(k1=k1, k2=k2, rms_over_mn=np.stack([grid, 2 * grid, 3 * grid], -1),
                      rms_all_over_mn=grid, peak_over_mn=np.stack([grid] * 3, -1),
                      off_rms_over_mn=np.ones(3), segment_names=names, duration_s=1.0,
                      model="hybrid")

    class _Rig:
        name = "toy"

    out_dir = tmp_path / "not" / "yet"
    figures.sweep_map(out_dir, _Rig(), res)
    assert _is_png(out_dir / "sweep_toy.png")


def test_identification_f2_writes_a_png_into_a_new_folder(tmp_path):
    segs = ("between_dampers", "overload_coupling")

    def point(f):
        return {"f2_hz": f, "peaks_dynamic": {segs[0]: 0.2 * f, segs[1]: 0.15 * f},
                "mode2_share": 0.5 + 0.3 * math.sin(f / 20.0)}

    scan = [point(float(f)) for f in range(62, 151, 8)]
    f2 = {"f2_hz": 78.0, "peaks_only": {"f2_hz": 90.0}, "scan": scan, "fine": [point(78.5)]}
    path = tmp_path / "plots" / "identify_f2.png"
    assert figures.identification_f2(f2, segs, (15.0, 20.0), 0.5, path) == path
    assert _is_png(path)


def test_folder_writers_take_out_dir():
    """One name for the output folder across the module (issue 25, item 6)."""
    import inspect

    for name in ("simulate_figures", "compare_figures", "sweep_map", "fatigue_damage",
                 "report_torques", "report_drive_torques", "report_k", "report_frfs",
                 "frf_figures"):
        params = inspect.signature(getattr(figures, name)).parameters
        assert "out_dir" in params, name
        assert not {"d", "outdir"} & set(params), name
