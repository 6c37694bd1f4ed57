"""The paper's measure (analysis.measures) against closed forms."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from mrdrive_core.analysis import measures as ms

FS = 2000.0
F1 = 42.6


def _t(duration):
    return np.arange(int(round(duration * FS)) + 1) / FS


def _trace(t, T):
    return SimpleNamespace(t=t, segment_torques=np.atleast_2d(T.T).T,
                           quasi_static_cutoff_hz=0.25 * F1)


def test_dynamic_part_of_a_slow_ramp_plus_a_sine_is_the_sine():
    """T = slow ramp (quasi-static) + A sin(2 pi 60 t): the dynamic torque
    is the sine, its RMS A / sqrt(2) (cut-off f1/4 = 10.65 Hz; the ramp and
    its ends are removed by the odd / mirror extension)."""
    t = _t(1.0)
    A = 3.0
    sine = A * np.sin(2 * np.pi * 60 * t)
    D = ms.dynamic_in_window(t, 50.0 * t + sine, 0.25 * F1, 1.0)
    assert ms.rms(D) == pytest.approx(A / math.sqrt(2), rel=0.01)
    inner = (t > 0.1) & (t < 0.9)
    assert ms.rms(D[inner] - sine[inner]) < 0.01 * A


def test_the_window_is_cut_before_filtering():
    """A record of 2 s gives the same figure as its first second: what
    happens after t_end (here a large disturbance from 1.2 s) never enters;
    and the measure is linear (half the torque: 50 %)."""
    t1, t2 = _t(1.0), _t(2.0)

    def sig(t):
        x = np.column_stack([np.exp(-t) * np.sin(2 * np.pi * 70 * t) + 20 * t,
                             np.sin(2 * np.pi * 43 * t)])
        return x + 50.0 * (t >= 1.2)[:, None] * np.sin(2 * np.pi * 5 * t)[:, None]

    names = ["a", "b"]
    a = ms.paper_summary(ms.paper_parts(_trace(t1, 0.5 * sig(t1))),
                         ms.paper_parts(_trace(t1, sig(t1))), names, 1.0)
    b = ms.paper_summary(ms.paper_parts(_trace(t2, 0.5 * sig(t2))),
                         ms.paper_parts(_trace(t2, sig(t2))), names, 1.0)
    assert a["dynamic_percent_of_off"] == pytest.approx(50.0, rel=1e-9)
    assert b["dynamic_percent_of_off"] == pytest.approx(a["dynamic_percent_of_off"], rel=1e-12)
    pa = ms.paper_parts(_trace(t2, sig(t2)))
    pb = ms.paper_parts(_trace(t1, sig(t1)))
    np.testing.assert_array_equal(pa["dynamic"], pb["dynamic"])
    assert pa["t_end"] == pytest.approx(1.0)


def test_pooled_rms_is_the_energy_ratio():
    """Two segments with tones of amplitude (1, 3) uncontrolled and (1, 0)
    controlled: the pooled reduction is sqrt((1 + 0) / (1 + 9)), not the
    mean of the segments' 100 % and 0 %."""
    t = _t(1.0)
    s = np.sin(2 * np.pi * 80 * t)
    off = ms.paper_parts(_trace(t, np.column_stack([s, 3 * s])))
    on = ms.paper_parts(_trace(t, np.column_stack([s, 0 * s])))
    m = ms.paper_summary(on, off, ["a", "b"], 1.0)
    assert m["dynamic_percent_of_off"] == pytest.approx(100 * math.sqrt(0.1), rel=2e-3)
    assert m["segments"]["a"]["dynamic_percent_of_off"] == pytest.approx(100.0, rel=1e-12)
    assert m["segments"]["b"]["dynamic_percent_of_off"] == pytest.approx(0.0, abs=1e-9)
    # peaks over the window: the tone's amplitude
    assert m["segments"]["a"]["peak_over_mn"] == pytest.approx(1.0, rel=1e-2)


def test_total_subtracts_nothing():
    t = _t(0.5)
    T = 1.0 + 0 * t
    m = ms.paper_summary(ms.paper_parts(_trace(t, 2 * T)), ms.paper_parts(_trace(t, T)),
                         ["a"], 1.0)
    assert m["total_percent_of_off"] == pytest.approx(200.0)


def test_runup_time_of_a_first_order_approach():
    """omega = W (1 - exp(-t / tau)) reaches 90 % of W at tau ln 10; a
    60 Hz ripple on the speed does not move the smoothed crossing."""
    t = _t(3.0)
    tau, W = 0.2, 170.0
    w = W * (1 - np.exp(-t / tau))
    assert ms.runup_time(t, w, smooth_hz=None) == pytest.approx(tau * math.log(10), rel=2e-3)
    w2 = w + 8.0 * np.sin(2 * np.pi * 60 * t) * (t > 0.05)
    assert ms.runup_time(t, w2) == pytest.approx(tau * math.log(10), rel=1e-2)


def test_band_share_of_two_tones():
    t = _t(1.0)
    x = np.sin(2 * np.pi * 60 * t) + 2 * np.sin(2 * np.pi * 120 * t)
    sh = ms.band_share(t, x, [(50, 70), (110, 130)])[:, 0]
    assert sh == pytest.approx([0.2, 0.8], abs=0.01)


def test_uniform_samples_drops_repeats_and_fills_gaps():
    """A resent first state and lost states give the same dynamic part as
    the clean record (linear data: the interpolation is exact)."""
    h = 1e-3
    t = h * np.arange(1001)
    x = np.column_stack([3.0 * t + 1.0, -2.0 * t])
    messy_t = np.concatenate(([t[0]], t[:500], t[520:]))   # t=0 twice, 20 lost
    messy_x = np.concatenate((x[:1], x[:500], x[520:]))
    tu, xu, dropped, filled = ms.uniform_samples(messy_t, messy_x)
    assert (dropped, filled) == (1, 20)
    np.testing.assert_allclose(tu, t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(xu, x, rtol=0, atol=1e-12)


def test_dynamic_in_window_refuses_non_uniform_times():
    t = np.array([0.0, 1e-3, 1e-3, 2e-3, 3e-3])
    with pytest.raises(ValueError, match="not uniform"):
        ms.dynamic_in_window(t, np.ones(5), 10.0, 1.0)


def test_measure_every_reads_integer_multiples_of_the_measure_rate():
    def tr(rate):
        return SimpleNamespace(t=np.arange(50) / rate)

    assert ms.measure_every(tr(ms.PEAK_RATE_HZ)) == 5
    assert ms.measure_every(tr(ms.MEASURE_RATE_HZ)) == 1
    assert ms.measure_every(tr(3000.0)) == 1          # not a multiple: every row
    assert ms.measure_every(tr(20000.0)) == 10


@pytest.mark.slow
def test_peaks_from_every_integrator_step_rms_from_the_2_khz_rows():
    """A run recorded at 10 kHz (every step of the 0.1 ms integrator) and the
    same run at 2 kHz: the RMS figures are those of its rows at 2 kHz, bit
    for bit; the peaks are the maxima over every row, so never below the
    2 kHz reading and equal to max |T| over the 10 kHz window."""
    from mrdrive_core.experiments import closed_loop
    from mrdrive_core.model.rig import load_rig
    from mrdrive_core.plant import plant

    rig = load_rig("nominal")
    runs = {}
    for rate in (ms.MEASURE_RATE_HZ, ms.PEAK_RATE_HZ):
        runs[rate] = {"off": plant.simulate(rig, duration_s=0.3, output_rate_hz=rate),
                      "k": plant.simulate(rig, duration_s=0.3, output_rate_hz=rate,
                                          controller=lambda s: np.array([2.0, 2.0]))}
    fine, coarse = runs[ms.PEAK_RATE_HZ], runs[ms.MEASURE_RATE_HZ]
    np.testing.assert_array_equal(fine["k"].segment_torques[::5], coarse["k"].segment_torques)
    a = closed_loop.summarise(rig, fine, t_end=0.3).modes["k"]
    b = closed_loop.summarise(rig, coarse, t_end=0.3).modes["k"]
    assert a.dynamic_percent_of_off == b.dynamic_percent_of_off
    assert a.total_percent_of_off == b.total_percent_of_off
    T = np.abs(np.asarray(fine["k"].segment_torques))[np.asarray(fine["k"].t) <= 0.3 + 1e-9]
    mn = float(rig.rated_torque_nm)
    for i, (name, s) in enumerate(a.segments.items()):
        assert s.dynamic_percent_of_off == b.segments[name].dynamic_percent_of_off
        assert s.peak_over_mn == pytest.approx(T[:, i].max() / mn, rel=1e-12)
        assert s.peak_over_mn >= b.segments[name].peak_over_mn
    assert any(s.peak_over_mn > b.segments[n].peak_over_mn for n, s in a.segments.items())
