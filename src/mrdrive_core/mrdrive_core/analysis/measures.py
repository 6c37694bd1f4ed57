"""Measures on recorded histories: the paper's measure, quasi-static,
dynamic and resonant torque, RMS, peaks, spectral shares, run-up time.

Everything here works on an ``io.channels.Trace`` (a simulation or a
recording from the simulated or the real rig) and plain arrays.

**The paper's measure** (``paper_parts`` / ``paper_summary``; the headline of
``mrdrive compare``, ``mrdrive run`` and the report; docs/identification.md
gives the reading of the paper behind it):

    W        = [0, t_end], t = 0 the switch-on, t_end = WINDOW_S = 1.0 s
               (the start-up, ca. 0.51 s, and "the beginning of nominal
               operation" of the paper's Figs. 4, 5, 9)
    T_qs,s   = zero-phase 2nd-order Butterworth low-pass of the segment
               torque T_s at f_c = f1/4, computed on the window only (the
               record is cut at t_end *before* filtering: odd extension at
               t = 0, mirror extension at t_end)
    D_s      = T_s - T_qs,s                        (the dynamic torque)
    R        = sqrt(mean over t in W and the three segments of D_s^2)
               (one RMS of the three dynamic torques together, "pooled")
    reduction = 100 R(controlled) / R(uncontrolled)   [%]

Because the window is cut before filtering, a record longer than t_end
gives the same number: a 1 s and a 2 s run agree.  Beside it: the total
RMS (nothing subtracted) and the resonant RMS (the line's static response
to the instantaneous loads subtracted, ``static_response``) over the same
window.

Older whole-record helpers: ``quasi_static`` (the same low-pass over a whole
trace, used by figures and ``experiments.ring_authority``), ``segment_stats``.

Units: torques N m, frequencies Hz, times s, speeds rad/s.
"""
from __future__ import annotations

import numpy as np

#: end of the start-up window used for the start-up / steady split [s]
#: (the paper's run-up takes ca. 0.51 s)
STARTUP_S = 0.5
#: end of the paper's window [s]: switch-on (t = 0) to the start-up (ca.
#: 0.51 s) plus an equal stretch of nominal operation
WINDOW_S = 1.0
#: quasi-static cut-off as a fraction of the first elastic natural frequency
QS_FRACTION_OF_F1 = 0.25
#: the rate the measure's RMS figures are read at [Hz]: a run recorded at an
#: integer multiple of it is read every that-many rows for them
#: (``measure_parts``), so they do not move with the recording rate
MEASURE_RATE_HZ = 2000.0
#: the rate ``compare`` records its runs at by default [Hz]: every step of
#: the plant's integrator (dt = 0.1 ms), where the peaks are read; at 2 kHz
#: they under-read the brake input's by up to 5.2 % (docs/results.md)
PEAK_RATE_HZ = 10000.0


def rms(x: np.ndarray, axis=None) -> float | np.ndarray:
    """Root mean square."""
    return np.sqrt(np.mean(np.square(x), axis=axis))


def percent_of(x: np.ndarray, ref: np.ndarray):
    """100 RMS(x)/RMS(ref), None for an empty window."""
    x, ref = np.asarray(x), np.asarray(ref)
    return 100 * rms(x) / rms(ref) if x.size and ref.size else None


def butter_lowpass_filtfilt(x: np.ndarray, fs: float, fc: float) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth low-pass along axis 0.

    Parameters
    ----------
    x : (N,) or (N, m) samples at the rate ``fs`` [Hz]; fc : cut-off [Hz].

    Padding: odd (point-symmetric) extension at the start, where the run
    starts from rest, and even (mirror) extension at the end, where the run
    is in steady operation, so neither end gets a filter transient.
    """
    from scipy.signal import butter, sosfiltfilt

    x = np.asarray(x, dtype=float)
    if fc >= 0.5 * fs or x.shape[0] < 3:
        return x.copy()
    sos = butter(2, fc / (0.5 * fs), output="sos")
    m = min(x.shape[0] - 1, int(3 * fs / fc))
    head = 2.0 * x[:1] - x[m:0:-1]
    tail = x[-2:-m - 2:-1]
    y = sosfiltfilt(sos, np.concatenate([head, x, tail]), axis=0, padlen=0)
    return y[m:m + x.shape[0]]


def quasi_static(trace, x: np.ndarray, cutoff_hz: float | None = None) -> np.ndarray:
    """Quasi-static part of a signal (N,) or (N, m) recorded with ``trace``.

    Definition: zero-phase (forward-backward) 2nd-order Butterworth low-pass
    with cut-off ``cutoff_hz`` (default ``trace.quasi_static_cutoff_hz``,
    f1/4 for simulations: a quarter of the first elastic natural frequency),
    i.e. the slowly varying load that a rigid line would transmit; what is
    left is the dynamic (vibratory) part.  Ends: odd extension at the start
    (from rest), mirror extension at the end (steady operation).
    """
    fc = trace.quasi_static_cutoff_hz if cutoff_hz is None else float(cutoff_hz)
    if not np.isfinite(fc):
        raise ValueError("the trace has no quasi_static_cutoff_hz setting; pass cutoff_hz")
    t = trace.t
    fs = 1.0 / (t[1] - t[0])
    return butter_lowpass_filtfilt(np.asarray(x, dtype=float), fs, fc)


def dynamic_torques(trace) -> np.ndarray:
    """(N, n_segments) dynamic part T - T_qs of the segment torques [N m]."""
    T = trace.segment_torques
    return T - quasi_static(trace, T)


def segment_stats(trace, mn: float) -> dict:
    """Per named segment: peak |T|/Mn, RMS(T)/Mn and RMS(T - T_qs)/Mn.

    RMS values over the whole trace; ``mn`` the rated torque [N m].
    """
    T = trace.segment_torques
    dyn = T - quasi_static(trace, T)
    out = {}
    for i, name in enumerate(trace.segment_names):
        out[name] = {
            "peak_over_mn": float(np.max(np.abs(T[:, i])) / mn),
            "rms_over_mn": float(np.sqrt(np.mean(T[:, i] ** 2)) / mn),
            "rms_dynamic_over_mn": float(np.sqrt(np.mean(dyn[:, i] ** 2)) / mn),
        }
    return out


def static_response(line, trace) -> np.ndarray:
    """Quasi-static elastic torque of the segments: the static response of
    the elastic modes to the instantaneous external torques.

    T_qs(t) = S_k sum_{m: w_m > 0} Phi_m Phi_m^T f(t) / w_m^2, with
    f = b_motor T_e - b_tool M_r + B_damper M_D (the line's input form) and
    Phi_m the M-normalised modes of (K, M).  This is the torque a line
    without dynamic amplification (every mode quasi-static, the rigid-body
    acceleration taken by the inertia) would transmit under the recorded
    loads: what remains, T - T_qs, is the resonant part the paper's
    conclusion speaks of ("reduce ... to the quasi-static level ..., where
    dynamic amplifications ... have been almost completely suppressed").

    Parameters
    ----------
    line : LinearLine of the run (``trace.settings["model"]``).
    trace : Trace (motor_torque, retarding_torque [N m], damper_torques
        (N, n_d) [N m] on the shaft).

    Returns
    -------
    (N, n_segments) quasi-static elastic torque [N m].
    """
    from scipy.linalg import eigh
    w2, phi = eigh(line.K, line.M)                  # phi^T M phi = I
    elastic = w2 > 1e-9 * float(np.max(w2))
    p = phi[:, elastic]
    flex = (p / w2[elastic]) @ p.T                  # [rad/(N m)]
    f = (np.outer(trace.motor_torque, line.b_motor)
         - np.outer(trace.retarding_torque, line.b_tool))
    md = np.asarray(trace.damper_torques, dtype=float)
    if md.size:
        f = f + md @ line.B_damper.T
    return f @ (line.S_k @ flex).T


# ---------------------------------------------------------------------------
# The paper's measure: the dynamic torque over the window [0, t_end]
# ---------------------------------------------------------------------------
def window_mask(t: np.ndarray, t_end: float = WINDOW_S) -> np.ndarray:
    """Boolean mask of the window 0 <= t <= t_end (t [s] from switch-on)."""
    t = np.asarray(t, dtype=float)
    return (t >= -1e-12) & (t <= t_end + 1e-9)


def dynamic_in_window(t: np.ndarray, x: np.ndarray, cutoff_hz: float,
                      t_end: float = WINDOW_S) -> np.ndarray:
    """The dynamic part x - x_qs of the window [0, t_end] of a signal.

    Parameters
    ----------
    t : (N,) uniform sample times [s], t = 0 the switch-on.
    x : (N,) or (N, m) samples (e.g. segment torques [N m]).
    cutoff_hz : quasi-static cut-off f_c [Hz] (the paper's measure: f1/4).
    t_end : window end [s].

    Returns
    -------
    (N_w,) or (N_w, m): the window's samples minus their zero-phase low-pass,
    the low-pass computed on the window only (``butter_lowpass_filtfilt``:
    odd extension at t = 0, mirror extension at t_end), so what the record
    holds after t_end never enters.
    """
    sel = window_mask(t, t_end)
    xw = np.asarray(x, dtype=float)[sel]
    tw = np.asarray(t, dtype=float)[sel]
    if tw.size < 3:
        raise ValueError("fewer than 3 samples in the window")
    dt = np.diff(tw)
    h = float(np.median(dt))
    if not h > 0.0 or np.any(np.abs(dt - h) > 1e-6 * h + 1e-12):
        raise ValueError("the window's samples are not uniform in time "
                         "(use uniform_samples on the record first)")
    return xw - butter_lowpass_filtfilt(xw, 1.0 / (tw[1] - tw[0]), float(cutoff_hz))


def uniform_samples(t: np.ndarray, x: np.ndarray):
    """A record's samples on its uniform time grid.

    A recorded run may hold a state twice (a resend) or miss some (lost
    messages).  Repeated and out-of-order times are dropped (the first kept);
    missing samples are filled by linear interpolation on the grid of the
    median step.

    Parameters
    ----------
    t : (N,) sample times [s]; x : (N,) or (N, m) samples.

    Returns
    -------
    (t_u, x_u, n_dropped, n_filled): the uniform times [s], the samples on
    them, and how many samples were dropped and filled.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    before = np.maximum.accumulate(np.concatenate(([-np.inf], t[:-1])))
    keep = t > before
    tk, xk = t[keep], x[keep]
    n_dropped = int(t.size - tk.size)
    if tk.size < 3:
        return tk, xk, n_dropped, 0
    h = float(np.median(np.diff(tk)))
    n = int(round((tk[-1] - tk[0]) / h)) + 1
    if n == tk.size and np.allclose(np.diff(tk), h, rtol=1e-6, atol=1e-12):
        return tk, xk, n_dropped, 0
    tu = tk[0] + h * np.arange(n)
    xu = (np.interp(tu, tk, xk) if xk.ndim == 1 else
          np.column_stack([np.interp(tu, tk, xk[:, j]) for j in range(xk.shape[1])]))
    return tu, xu, n_dropped, int(n - tk.size)


def paper_parts(trace, t_end: float = WINDOW_S, line=None, every: int = 1) -> dict:
    """The window's segment torques of a trace and their parts [N m].

    ``every``: read every that-many rows of the uniform record (from t = 0).

    Returns {"t": (N_w,), "total": (N_w, n_seg) T, "dynamic": T - T_qs (the
    paper's dynamic torque, ``dynamic_in_window`` at the trace's
    ``quasi_static_cutoff_hz``, f1/4), "resonant": T - static response
    (None without ``line``), "t_end": the window end used [s] (the record's
    end if it is shorter)}.
    """
    T = np.asarray(trace.segment_torques, dtype=float)
    if line is not None:
        T = np.column_stack([T, T - static_response(line, trace)])
    t, T, n_dropped, n_filled = uniform_samples(trace.t, T)
    if every > 1:
        t, T = t[::every], T[::every]
    t_end = min(float(t_end), float(t[-1]))
    sel = window_mask(t, t_end)
    n_seg = np.asarray(trace.segment_torques).shape[1]
    T, R = T[:, :n_seg], (T[:, n_seg:] if line is not None else None)
    fc = trace.quasi_static_cutoff_hz
    return {"t": t[sel], "total": T[sel], "t_end": t_end,
            "dynamic": dynamic_in_window(t, T, fc, t_end),
            "resonant": None if R is None else R[sel],
            "dropped": n_dropped, "filled": n_filled}


def measure_every(trace) -> int:
    """How many rows of a trace make one row at MEASURE_RATE_HZ: its rate
    over MEASURE_RATE_HZ if that is an integer > 1 (to 1e-6), else 1."""
    t = np.asarray(trace.t, dtype=float)
    if t.size < 3:
        return 1
    m = 1.0 / (float(np.median(np.diff(t))) * MEASURE_RATE_HZ)
    return int(round(m)) if round(m) > 1 and abs(m - round(m)) < 1e-6 * m else 1


def measure_parts(trace, t_end: float = WINDOW_S, line=None) -> tuple[dict, dict | None]:
    """(parts for the RMS figures, parts for the peaks) of a trace
    (``paper_parts``): recorded at an integer multiple of MEASURE_RATE_HZ, the
    RMS parts are its rows at MEASURE_RATE_HZ and the peak parts every row
    (e.g. every integrator step at PEAK_RATE_HZ); else the same parts, and
    None for the peaks."""
    every = measure_every(trace)
    parts = paper_parts(trace, t_end, line, every)
    return parts, (paper_parts(trace, t_end, line) if every > 1 else None)


def peaks_over(x: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Per column max |x| / scale (e.g. peaks of segment torques over Mn)."""
    return np.max(np.abs(np.asarray(x, dtype=float)), axis=0) / float(scale)


def paper_summary(parts: dict, parts_off: dict, names, mn: float,
                  startup_s: float = STARTUP_S, peak_parts: dict | None = None) -> dict:
    """The paper's reduction of a run against the uncontrolled run.

    ``parts``, ``parts_off`` from ``paper_parts`` (same window and rate);
    ``names`` the segment names; ``mn`` the rated torque [N m].  Pooled RMS
    (the three segments together) as % of the uncontrolled run:
    ``dynamic_percent_of_off`` (the headline), ``total_percent_of_off``,
    ``resonant_percent_of_off`` (None without a line), the dynamic
    reduction of the start-up (t < startup_s) and of the rest of the window;
    per segment the same three percentages, the peaks of |T| and |D| over
    Mn and the dynamic RMS over Mn.  ``peak_parts``: the same run's parts
    at a finer rate (``measure_parts``) the peaks are read from instead.
    """
    pk = parts if peak_parts is None else peak_parts
    n = min(len(parts["t"]), len(parts_off["t"]))
    cut = {k: (v[:n] if isinstance(v, np.ndarray) else v) for k, v in parts.items()}
    off = {k: (v[:n] if isinstance(v, np.ndarray) else v) for k, v in parts_off.items()}
    early = off["t"] < startup_s

    def pct(kind, col=slice(None), rows=slice(None)):
        if cut[kind] is None or off[kind] is None:
            return None
        return percent_of(cut[kind][rows, col], off[kind][rows, col])

    segs = {}
    for i, name in enumerate(names):
        segs[name] = {
            "dynamic_percent_of_off": pct("dynamic", i),
            "total_percent_of_off": pct("total", i),
            "resonant_percent_of_off": pct("resonant", i),
            "peak_over_mn": float(peaks_over(pk["total"][:, i], mn)),
            "peak_dynamic_over_mn": float(peaks_over(pk["dynamic"][:, i], mn)),
            "rms_dynamic_over_mn": float(rms(cut["dynamic"][:, i]) / mn),
        }
    return {"dynamic_percent_of_off": pct("dynamic"),
            "total_percent_of_off": pct("total"),
            "resonant_percent_of_off": pct("resonant"),
            "dynamic_startup_percent_of_off": pct("dynamic", rows=early),
            "dynamic_steady_percent_of_off": pct("dynamic", rows=~early),
            "samples_dropped": int(parts.get("dropped", 0)),
            "samples_filled": int(parts.get("filled", 0)),
            "segments": segs}


# ---------------------------------------------------------------------------
# Spectral shares and the run-up time
# ---------------------------------------------------------------------------
def band_share(t: np.ndarray, x: np.ndarray, bands_hz, t_from: float = 0.0,
               t_to: float = np.inf) -> np.ndarray:
    """Share of the spectral energy (Hann window) of the columns of x in
    frequency bands, over t_from <= t < t_to [s].

    bands_hz : sequence of (lo, hi) [Hz], lo <= f < hi.
    Returns (n_bands, n_columns) fractions of each column's total energy.
    """
    t = np.asarray(t, dtype=float)
    sel = (t >= t_from) & (t < t_to)
    x = np.asarray(x, dtype=float)[sel]
    if x.ndim == 1:
        x = x[:, None]
    fs = 1.0 / (t[1] - t[0])
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x))[:, None], axis=0)) ** 2
    f = np.fft.rfftfreq(len(x), 1.0 / fs)
    tot = spec.sum(axis=0)
    return np.array([spec[(f >= lo) & (f < hi)].sum(axis=0) / tot for lo, hi in bands_hz])


#: smoothing of a shaft speed before the run-up crossing [Hz] (below f1)
RUNUP_SMOOTH_HZ = 10.0


def runup_time(t: np.ndarray, omega: np.ndarray, band: float = 0.10,
               final_window_s: float = 0.3,
               smooth_hz: float | None = RUNUP_SMOOTH_HZ) -> float:
    """Run-up time [s]: the first time the speed omega [rad/s] is within
    ``band`` of its mean over the last ``final_window_s`` of the record
    (linear interpolation between samples), after a zero-phase low-pass at
    ``smooth_hz`` (None: raw) so that the torsional vibration riding on a
    shaft speed does not cross the band early (the run-up is a rigid-body
    quantity)."""
    t = np.asarray(t, dtype=float)
    w = np.asarray(omega, dtype=float)
    if smooth_hz is not None:
        w = butter_lowpass_filtfilt(w, 1.0 / (t[1] - t[0]), smooth_hz)
    wf = float(np.mean(w[t >= t[-1] - final_window_s]))
    thr = (1.0 - band) * wf
    i = int(np.argmax(w >= thr))
    if i == 0:
        return 0.0
    w0, w1 = w[i - 1], w[i]
    fr = (thr - w0) / (w1 - w0) if w1 != w0 else 0.0
    return float(t[i - 1] + fr * (t[i] - t[i - 1]))
