"""`experiments.frfs` (what `mrdrive frf` prints and plots, Figs. 7-8): the
peak picker on curves of known maxima, and the curves against the FRF
library and eq. 10.  The FRF formulation itself: tests/core/test_frf.py."""
from __future__ import annotations

import numpy as np
import pytest

from mrdrive_core.control import frf
from mrdrive_core.experiments import frfs
from mrdrive_core.model.rig import load_rig


def test_peaks_are_the_largest_local_maxima_by_frequency():
    """Three resonance curves 1/|1 - (f/f_i)^2 + 2 i zeta f/f_i| of different
    heights and a smaller fourth: the three largest maxima, at the grid
    points of the resonances (within one bin), ordered by frequency."""
    f = np.arange(0.0, 400.0, 0.25)
    g = np.zeros_like(f)
    for fi, zeta in ((250.0, 0.01), (60.0, 0.02), (120.0, 0.005), (330.0, 0.1)):
        r = f / fi
        g += 1.0 / np.abs(1 - r ** 2 + 2j * zeta * r)
    got = frfs.peaks(f, g, 3)
    assert [p[0] for p in got] == pytest.approx([60.0, 120.0, 250.0], abs=0.25)
    assert [p[1] for p in got] == [float(g[np.argmin(np.abs(f - p[0]))]) for p in got]
    assert frfs.peaks(f, g, 1) == [max(got, key=lambda p: p[1])]   # 120 Hz, zeta 0.5 %
    assert frfs.peaks(f, np.ones_like(f)) == []                     # no maximum


@pytest.fixture(scope="module", params=["nominal", "reverse"])
def curves(request):
    return frfs.frf_curves(load_rig(request.param), f_max_hz=400.0, ks=[0.0, 0.3, 1e6])


@pytest.mark.slow
def test_curves_are_the_frf_library_on_the_band(curves):
    summary, c, f, setup = curves
    m = setup.model
    assert f[-1] <= 400.0 and np.array_equal(f, m.freq_hz[m.freq_hz <= 400.0])
    for label, k in (("0", 0.0), ("0.3", 0.3), ("1e+06", 1e6)):
        for s in ("e", "r"):
            np.testing.assert_array_equal(c[label][s], frf.frf(m, np.full(m.n_dampers, k), s))
        assert summary["curves"][label]["max_frf_r"] == float(c[label]["r"].max())
    assert summary["k_passive"] == setup.passive.k.tolist()
    assert summary["segments"] == list(m.segment_names)


def test_eq10_optimum_has_the_lowest_frf_r_peak(curves):
    """Eq. 10 minimises the peak of FRF_r over the device range: no curve
    (a free ring k = 0, a locked one k = 1e6, k = 0.3) peaks lower; where
    eq. 10 is flat (nominal) its tie-break keeps k within 1 % of the least
    peak (docs/control.md section 2)."""
    summary, _, _, setup = curves
    (k0_label,) = [n for n in summary["curves"] if n.startswith("k0 ")]
    k0_peak = summary["curves"][k0_label]["max_frf_r"]
    assert k0_peak == pytest.approx(summary["peak_frf_r_at_k_passive"], rel=1e-9)
    tol = 0.01 if setup.passive.tie_break else 1e-9
    assert setup.passive.tie_break == (summary["rig"] == "nominal")
    for name, cur in summary["curves"].items():
        assert k0_peak <= cur["max_frf_r"] * (1 + tol), name
