"""The motor on a rigid rotor: a direct-on-line start and what is read off it.

The reference run behind the paper's motor figures (Fig. 4: start-up torque
and speed) and the motor tests: the electrical model of ``plant.motor``
(eq. 11 and its voltage equations) drives one rigid inertia J against the
eq. 12 load (``plant.load``),

    J d omega/dt = T_e - M_r(omega, theta),   d theta/dt = omega,

integrated with fixed-step RK4 (numba) from zero flux at rest.  Read off
the run: the initial amplitude of the supply-frequency torque
(:func:`transient_amplitude`), the run-up time (:func:`runup_time`) and the
one-period moving mean of the torque (:func:`period_mean`).  The figures
themselves and their targets are ``experiments.identification.motor``.

SI units: s, rad, rad/s, N m, kg m^2, Wb.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from . import load as _load
from .motor import N_STATES, MotorParams, motor_rhs


@numba.njit(cache=False)
def _rk4_rigid(pm, pl, inertia, dt, n_steps, omega0, forced, decim, out):
    """RK4 of the motor on a rigid rotor (the tool angle = the rotor angle).

    y = [x_e (N_STATES), theta, omega]; ``forced``: omega stays omega0.
    out[j] = [t, T_e, M_r, theta, omega] at step j*decim.
    """
    ne = N_STATES
    y = np.zeros(ne + 2)
    y[ne + 1] = omega0
    yt = np.zeros(ne + 2)
    k = np.zeros((4, ne + 2))
    dxe = np.zeros(ne)
    t = 0.0
    j = 0
    for i in range(n_steps + 1):
        for st in range(4):
            if st == 0:
                h = 0.0
            elif st == 3:
                h = dt
            else:
                h = 0.5 * dt
            for m in range(ne + 2):
                yt[m] = y[m] + (h * k[st - 1, m] if st > 0 else 0.0)
            te = motor_rhs(yt[0:ne], t + h, yt[ne], yt[ne + 1], pm, dxe)
            mr = _load.retarding_torque(yt[ne + 1], yt[ne], pl)
            for m in range(ne):
                k[st, m] = dxe[m]
            k[st, ne] = yt[ne + 1]
            k[st, ne + 1] = 0.0 if forced else (te - mr) / inertia
            if st == 0 and i % decim == 0:
                out[j, 0] = t
                out[j, 1] = te
                out[j, 2] = mr
                out[j, 3] = y[ne]
                out[j, 4] = y[ne + 1]
                j += 1
        if i == n_steps:
            break
        for m in range(ne + 2):
            y[m] += dt / 6.0 * (k[0, m] + 2.0 * k[1, m] + 2.0 * k[2, m] + k[3, m])
        t = (i + 1) * dt
    return y


@dataclass(frozen=True)
class RigidRun:
    """Samples of a rigid-rotor run (all shape (n,)): t [s], T_e, M_r [N m],
    theta [rad], omega [rad/s]; x_end (N_STATES,) final electrical state [Wb]."""

    t: np.ndarray
    T_e: np.ndarray
    M_r: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    x_end: np.ndarray


def simulate_rigid(params: MotorParams, inertia: float = 0.215, load=None,
                   t_end: float = 1.5, dt: float = 2e-5, omega0: float = 0.0,
                   forced_speed: bool = False, decim: int = 1) -> RigidRun:
    """Direct-on-line start of the motor on a rigid rotor.

    Parameters
    ----------
    params : MotorParams
    inertia : total mass moment of inertia of the rigid line [kg m^2].
    load : LoadParams or None (the default eq. 12 load, z = 2, k = 2).
    t_end, dt : duration and fixed RK4 step [s].
    omega0 : initial speed [rad/s].
    forced_speed : keep the speed at omega0 (locked rotor for omega0 = 0).
    decim : record every ``decim``-th step.

    The eq. 12 steps are not located within a step here (unlike the plant);
    at dt <= 5e-5 s that moves the run-up time by < 1e-4 s.
    """
    lp = load if load is not None else _load.LoadParams()
    n = int(round(t_end / dt))
    out = np.zeros((n // decim + 1, 5))
    y = _rk4_rigid(params.as_array(), lp.as_array(), float(inertia), float(dt), n,
                   float(omega0), bool(forced_speed), int(decim), out)
    return RigidRun(t=out[:, 0], T_e=out[:, 1], M_r=out[:, 2], theta=out[:, 3],
                    omega=out[:, 4], x_end=y[:N_STATES].copy())


def _swings(t, y):
    """Successive (max, following min) pairs of y: list of (t_mid, half swing)."""
    d = np.diff(y)
    imax = np.nonzero((d[:-1] > 0) & (d[1:] <= 0))[0] + 1
    imin = np.nonzero((d[:-1] < 0) & (d[1:] >= 0))[0] + 1
    out = []
    for i in imax:
        later = imin[imin > i]
        if later.size:
            k = later[0]
            out.append((0.5 * (t[i] + t[k]), 0.5 * (y[i] - y[k])))
    return out


def transient_amplitude(run: RigidRun, params: MotorParams, n_swings: int = 5) -> dict:
    """Initial amplitude of the decaying supply-frequency torque component.

    Definition (what one reads off a torque plot like the paper's Fig. 4):
    half the first swing of the start-up torque, (T_max,1 - T_min,1)/2, with
    T_max,1 the first local maximum of T_e(t) after switch-on and T_min,1
    the local minimum that follows it [N m].

    Also returned, for comparison [N m, s, Hz]:

    - ``envelope0``: the envelope of the first ``n_swings`` half swings
      (log-linear least squares a_j = A0 exp(-t_j/tau)) extrapolated to
      t = 0, its decay time ``tau`` and the mean frequency ``freq`` of
      those swings;
    - ``centre_env`` and ``amplitude_env``: the mid-line (U + L)/2 and
      half-width (U - L)/2 of the upper and lower envelopes at the first
      trough, the earliest instant where both are defined by samples
      (U interpolated linearly between the first two maxima, L = T_min,1).
    """
    ws = params.omega_s
    sel = run.t <= (n_swings + 2) * 2 * math.pi / ws
    t, y = run.t[sel], run.T_e[sel]
    sw = _swings(t, y)
    if not sw:
        raise ValueError("no torque oscillation found in the start-up")
    tm = np.array([a for a, _ in sw[:n_swings]])
    am = np.array([b for _, b in sw[:n_swings]])
    if len(sw) >= 2:
        slope, icpt = np.polyfit(tm, np.log(am), 1)
        env0, tau = float(math.exp(icpt)), (float(-1.0 / slope) if slope < 0 else math.inf)
        freq = float((len(tm) - 1) / (tm[-1] - tm[0]))
    else:
        env0, tau, freq = float(am[0]), math.nan, math.nan
    d = np.diff(y)
    imax = np.nonzero((d[:-1] > 0) & (d[1:] <= 0))[0] + 1
    imin = np.nonzero((d[:-1] < 0) & (d[1:] >= 0))[0] + 1
    centre = half = math.nan
    if imax.size >= 2:
        i1 = imax[0]
        later = imin[imin > i1]
        if later.size and imax[imax > later[0]].size:
            j1 = later[0]
            i2 = imax[imax > j1][0]
            u = y[i1] + (y[i2] - y[i1]) * (t[j1] - t[i1]) / (t[i2] - t[i1])
            centre, half = float(0.5 * (u + y[j1])), float(0.5 * (u - y[j1]))
    return {"amplitude": float(am[0]), "envelope0": env0, "tau": tau, "freq": freq,
            "centre_env": centre, "amplitude_env": half}


def runup_time(run: RigidRun, band: float = 0.10, final_window: float = 0.3) -> tuple[float, float]:
    """Run-up time [s]: speed first within ``band`` (fraction) of its final mean.

    The final mean is the mean speed over the last ``final_window`` s; the
    crossing is linearly interpolated between samples.  Returns
    ``(t_runup, omega_final)`` [s, rad/s].
    """
    wf = float(np.mean(run.omega[run.t >= run.t[-1] - final_window]))
    thr = (1.0 - band) * wf
    i = int(np.argmax(run.omega >= thr))
    if i == 0:
        return 0.0, wf
    w0, w1 = run.omega[i - 1], run.omega[i]
    frac = (thr - w0) / (w1 - w0) if w1 != w0 else 0.0
    return float(run.t[i - 1] + frac * (run.t[i] - run.t[i - 1])), wf


def period_mean(run: RigidRun, params: MotorParams) -> tuple[np.ndarray, np.ndarray]:
    """Moving mean of T_e over one supply period 1/f_supply (removes the
    60 Hz component and its harmonics exactly): ``(t_centre [s], T_mean [N m])``.
    Requires uniformly sampled ``run``."""
    dt = float(run.t[1] - run.t[0])
    n = max(1, int(round(1.0 / (params.f_supply * dt))))
    c = np.concatenate([[0.0], np.cumsum(run.T_e)])
    m = (c[n:] - c[:-n]) / n
    return run.t[: m.size] + 0.5 * n * dt, m
