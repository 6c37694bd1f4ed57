"""On-line estimate of the excitation spectra omega_e(f, t), omega_r(f, t).

Only measured rotational speeds feed the estimate (the motor's and the
tool's cross-sections, rad/s) plus nameplate data known to any controller:
supply frequency f_s [Hz], pole pairs p, rated torque Mn [N m], rated speed
Omega_n [rad/s], and the tool's load law parameters (z, k of eq. 12).  No
internal state of the plant (currents, modal coordinates, ring speeds,
torques) is used.

Amplitude model (stated assumption, the paper gives none):

* Slip s = 1 - p Omega_motor / (2 pi f_s), Omega_motor low-pass filtered
  (time constant ``tau_s``) and clipped so that s is in [0, 1].
* Electric torque, line 1, at the supply frequency f_s: the decaying
  start-up transient.  Amplitude A_fs = a_fs Mn g(s) with
  g(s) = clip((s - s_n) / (1 - s_n), 0, 1), s_n the rated slip: the full
  initial amplitude a_fs Mn at standstill (paper: 5.8 Mn), vanishing when the
  rotor has reached its rated speed.
* Electric torque, line 2, at the slip frequency s f_s (rotor currents'
  frequency, through which speed fluctuations couple back into the torque):
  amplitude A_sl = a_slip T_qs(s) with the Kloss curve
  T_qs(s) = 2 T_b / (s / s_b + s_b / s), T_b = b_ratio Mn (paper: maximal
  quasi-static torque 4.65 Mn) and s_b chosen so that T_qs(s_n) = Mn.
* Retarding torque (eq. 12): M_r = (Mn/Omega_n) Omega_r (1 + z sgn sin(k
  theta_r)), negative values clipped to 0.  Its fluctuating part is a square
  wave of half-range A_sq = (Mn/Omega_n) |Omega_r| min(z, (1 + z)/2) whose
  Fourier series has lines at the odd multiples n k Omega_r / (2 pi) with
  amplitudes 4 A_sq / (n pi).

Each line of amplitude A [N m] at f_i is spread over the frequency grid as a
Gaussian of standard deviation ``line_width_hz`` normalised to integral A,
so omega(f) is a density [N m/Hz] and int omega FRF df ~ sum_i A_i FRF(f_i).
Non-finite or absurd speeds never propagate: NaN/inf are replaced by the
last valid (filtered) value, speeds are clipped to +-2 synchronous speed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from ..model.sections import CONTROL, LOAD


@dataclass(frozen=True)
class EstimatorConfig:
    """Nameplate data and amplitude-model parameters.

    Attributes
    ----------
    freq_hz : (n_f,) grid on which spectra are returned [Hz].
    supply_hz : supply frequency f_s [Hz].
    pole_pairs : number of pole pairs p [-].
    rated_torque_nm : Mn [N m].
    rated_speed_rad_s : Omega_n [rad/s].
    load_z, load_k : eq. 12's fluctuation amplitude ratio z [-] and number
        of periods per revolution k [-].
    motor_index, tool_index : rows of ``sensor_speeds`` measuring the motor
        and the tool cross-sections.
    a_fs : initial supply-frequency amplitude / Mn [-].
    a_slip : slip-frequency amplitude / quasi-static torque [-].
    breakdown_ratio : Kloss breakdown torque / Mn [-].
    line_width_hz : Gaussian spread of each line [Hz].
    tau_s : low-pass time constant of the measured speeds [s].
    """

    freq_hz: np.ndarray
    supply_hz: float = 60.0
    pole_pairs: int = 2
    rated_torque_nm: float = 21.5
    rated_speed_rad_s: float = 1680.0 * 2 * np.pi / 60
    load_z: float = LOAD.default("z")
    load_k: float = LOAD.default("k")
    motor_index: int = 0
    tool_index: int = -1
    # the amplitude model's defaults are the rig's control keys' (one definition)
    a_fs: float = CONTROL.default("a_fs")
    a_slip: float = CONTROL.default("a_slip")
    breakdown_ratio: float = CONTROL.default("breakdown_ratio")
    line_width_hz: float = CONTROL.default("line_width_hz")
    tau_s: float = CONTROL.default("speed_filter_s")

    @property
    def sync_speed_rad_s(self) -> float:
        """Synchronous mechanical speed 2 pi f_s / p [rad/s]."""
        return 2 * np.pi * self.supply_hz / self.pole_pairs

    @property
    def rated_slip(self) -> float:
        """s_n = 1 - Omega_n / Omega_sync [-]."""
        return 1.0 - self.rated_speed_rad_s / self.sync_speed_rad_s


@dataclass(frozen=True)
class EstimatorState:
    """Controller-side filter state (never plant state).

    t : time of the last accepted sample [s] (NaN before the first).
    speeds : filtered (motor, tool) speeds [rad/s].
    """

    t: float = float("nan")
    speeds: np.ndarray = field(default_factory=lambda: np.zeros(2))


@dataclass(frozen=True)
class Spectra:
    """The estimated excitation: its lines, and their densities on a grid.

    slip : estimated slip [-]; lines_e, lines_r : (n, 2) arrays of
    (frequency [Hz], amplitude [N m]) of the electric and the retarding
    torque (what ``ExcitationSpectrum`` carries); freq_hz, width_hz : the
    grid [Hz] and the Gaussian spread of each line [Hz].
    e, r : (n_f,) omega_e, omega_r [N m/Hz] on the grid (``spread`` of the
    lines, computed when first asked for).
    """

    slip: float
    lines_e: np.ndarray
    lines_r: np.ndarray
    freq_hz: np.ndarray = field(repr=False)
    width_hz: float = 2.0

    @cached_property
    def e(self) -> np.ndarray:
        return spread(self.freq_hz, self.lines_e, self.width_hz)

    @cached_property
    def r(self) -> np.ndarray:
        return spread(self.freq_hz, self.lines_r, self.width_hz)


def kloss_breakdown_slip(rated_slip: float, breakdown_ratio: float) -> float:
    """s_b of the Kloss curve through (s_n, Mn) with peak b_ratio Mn [-]:
    s_n/s_b + s_b/s_n = 2 b  ->  s_b = s_n (b + sqrt(b^2 - 1))."""
    b = max(float(breakdown_ratio), 1.0 + 1e-9)
    return max(rated_slip, 1e-6) * (b + np.sqrt(b * b - 1.0))


def kloss_torque(s: float, cfg: EstimatorConfig) -> float:
    """Quasi-static motor torque T_qs(s) [N m] of the Kloss curve."""
    sb = kloss_breakdown_slip(cfg.rated_slip, cfg.breakdown_ratio)
    s = max(float(s), 1e-9)
    return 2 * cfg.breakdown_ratio * cfg.rated_torque_nm / (s / sb + sb / s)


def excitation_lines(cfg: EstimatorConfig, motor_speed: float,
                     tool_speed: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Lines (frequency [Hz], amplitude [N m]) of T_e and M_r for given
    (already sanitised, finite) speeds [rad/s]; returns (slip, lines_e,
    lines_r)."""
    sync, sn, sb, fmax = _constants(cfg)
    s = 1.0 - motor_speed / sync
    s = min(max(s, 0.0), 1.0)
    g = min(max((s - sn) / max(1.0 - sn, 1e-9), 0.0), 1.0)
    mn = cfg.rated_torque_nm
    sq = max(float(s), 1e-9)   # kloss_torque(s, cfg) with s_b precomputed
    t_qs = 2 * cfg.breakdown_ratio * cfg.rated_torque_nm / (sq / sb + sb / sq)
    lines_e = np.array([[cfg.supply_hz, cfg.a_fs * mn * g],
                        [s * cfg.supply_hz, cfg.a_slip * t_qs]])
    om = abs(tool_speed)
    a_sq = mn / cfg.rated_speed_rad_s * om * min(cfg.load_z,
                                                 (1 + cfg.load_z) / 2)
    f1 = cfg.load_k * om / (2 * np.pi)
    if f1 > 1e-9 and a_sq > 0:
        n = np.arange(1, 2 * int(min(fmax / f1, 1e4) // 2) + 2, 2)
        nf = n * f1
        keep = nf <= fmax
        if not keep.all():
            n, nf = n[keep], nf[keep]
        lines_r = np.empty((n.size, 2))
        lines_r[:, 0] = nf
        lines_r[:, 1] = 4 * a_sq / (n * np.pi)
    else:
        lines_r = np.zeros((0, 2))
    return s, lines_e, lines_r


def _constants(cfg: EstimatorConfig) -> tuple[float, float, float, float]:
    """(synchronous speed [rad/s], rated slip, Kloss s_b, top line frequency
    [Hz]) of a config, computed once per config object."""
    c = cfg.__dict__.get("_constants")
    if c is None:
        c = (cfg.sync_speed_rad_s, cfg.rated_slip,
             float(kloss_breakdown_slip(cfg.rated_slip, cfg.breakdown_ratio)),
             float(cfg.freq_hz[-1]) + 3 * cfg.line_width_hz)
        object.__setattr__(cfg, "_constants", c)
    return c


def spread(freq_hz: np.ndarray, lines: np.ndarray, width_hz: float,
           n_sigma: float = 4.0) -> np.ndarray:
    """Density [N m/Hz] of Gaussian-spread lines on the grid (integral of
    each line over the real axis equals its amplitude), truncated at
    +-n_sigma standard deviations."""
    out = np.zeros_like(freq_hz, dtype=float)
    sig = max(width_hz, 1e-6)
    norm = 1.0 / (sig * np.sqrt(2 * np.pi))
    lo = np.searchsorted(freq_hz, lines[:, 0] - n_sigma * sig)
    hi = np.searchsorted(freq_hz, lines[:, 0] + n_sigma * sig, side="right")
    for (f0, amp), a, b in zip(lines, lo, hi):
        if b > a and amp != 0:
            d = (freq_hz[a:b] - f0) / sig
            out[a:b] += amp * norm * np.exp(-0.5 * d * d)
    return out


def _sanitised(cfg: EstimatorConfig, state: EstimatorState,
               sensor_speeds) -> tuple[float, float]:
    """``sanitise_speeds`` as two floats (motor, tool) [rad/s]."""
    m, r = float(state.speeds[0]), float(state.speeds[1])
    try:
        v = np.asarray(sensor_speeds, dtype=float).reshape(-1)
        raw_m, raw_r = float(v[cfg.motor_index]), float(v[cfg.tool_index])
    except (TypeError, ValueError, IndexError):
        return m, r
    lim = 2 * cfg.sync_speed_rad_s
    if math.isfinite(raw_m):
        m = min(max(raw_m, -lim), lim)
    if math.isfinite(raw_r):
        r = min(max(raw_r, -lim), lim)
    return m, r


def sanitise_speeds(cfg: EstimatorConfig, state: EstimatorState,
                    sensor_speeds) -> np.ndarray:
    """(motor, tool) speeds [rad/s]: finite, clipped to +-2 sync speed;
    non-finite or missing entries fall back to the filtered value."""
    return np.array(_sanitised(cfg, state, sensor_speeds))


def update(cfg: EstimatorConfig, state: EstimatorState, t,
           sensor_speeds) -> tuple[EstimatorState, Spectra]:
    """One estimator step from a measurement (t [s], sensor speeds [rad/s]).

    Returns the new filter state and the spectra omega_e, omega_r [N m/Hz].
    Scalar arithmetic on floats (the same operations as elementwise numpy,
    so the same results, without the per-step small-array overhead).
    """
    m, r = _sanitised(cfg, state, sensor_speeds)
    try:
        t = float(t)
    except (TypeError, ValueError):
        t = float("nan")
    t_old = float(state.t)
    if not math.isfinite(t_old) or not math.isfinite(t):
        if math.isfinite(t_old):
            m, r = float(state.speeds[0]), float(state.speeds[1])
        t_new = t if math.isfinite(t) else t_old
    else:
        dt = min(max(t - t_old, 0.0), 1.0)
        a = dt / (cfg.tau_s + dt) if cfg.tau_s > 0 else 1.0
        s0, s1 = float(state.speeds[0]), float(state.speeds[1])
        m, r = s0 + a * (m - s0), s1 + a * (r - s1)
        t_new = max(t, t_old)
    new = EstimatorState(t=t_new, speeds=np.array((m, r)))
    s, le, lr = excitation_lines(cfg, m, r)
    return new, Spectra(slip=s, lines_e=le, lines_r=lr, freq_hz=cfg.freq_hz,
                        width_hz=cfg.line_width_hz)


def sensor_names_of(sensors) -> list[str]:
    """Names of a rig's sensors whether given as a mapping, as objects with
    a ``name`` or as plain strings."""
    if isinstance(sensors, dict):
        return [str(k) for k in sensors]
    return [str(getattr(s, "name", s)) for s in (sensors or ())]


def with_sensor_rows(cfg: EstimatorConfig, sensor_names) -> EstimatorConfig:
    """cfg with ``motor_index``/``tool_index`` set to the rows of "motor" and
    "tool" in a measurement's ``sensor_names`` (unchanged where absent)."""
    names = list(sensor_names or ())
    kw = {}
    if "motor" in names:
        kw["motor_index"] = names.index("motor")
    if "tool" in names:
        kw["tool_index"] = names.index("tool")
    return replace(cfg, **kw) if kw else cfg


def config_from_rig(rig, freq_hz, **overrides) -> EstimatorConfig:
    """EstimatorConfig from a Rig: its nameplate (Mn, Omega_n, supply
    frequency, pole pairs), the tool's load law (z, k), the sensor rows
    ("motor", "tool"), and the amplitude-model keys of ``rig.control`` when
    present: ``a_fs``, ``a_slip``, ``breakdown_ratio``, ``line_width_hz``,
    ``speed_filter_s``.  ``overrides`` replace any field."""
    ctl = dict(getattr(rig, "control", None) or {})
    load = dict(getattr(rig, "load", None) or {})
    names = sensor_names_of(getattr(rig, "sensors", ()))
    kw = dict(
        freq_hz=np.asarray(freq_hz, dtype=float),
        supply_hz=float(rig.supply_hz), pole_pairs=int(rig.pole_pairs),
        rated_torque_nm=float(rig.rated_torque_nm),
        rated_speed_rad_s=float(rig.rated_speed_rad_s),
        load_z=float(LOAD.get(load, "z")), load_k=float(LOAD.get(load, "k")),
        motor_index=names.index("motor") if "motor" in names else 0,
        tool_index=names.index("tool") if "tool" in names else -1,
    )
    for key, attr in (("a_fs", "a_fs"), ("a_slip", "a_slip"),
                      ("breakdown_ratio", "breakdown_ratio"),
                      ("line_width_hz", "line_width_hz"),
                      ("speed_filter_s", "tau_s")):
        if key in ctl:
            kw[attr] = type(getattr(EstimatorConfig, attr))(ctl[key])
    kw.update(overrides)
    return EstimatorConfig(**kw)
