"""Steady state of the induction motor: the per-phase equivalent circuit.

The double-cage circuit of ``plant.motor`` (the model the plant integrates)
at constant slip s = 1 - p omega/omega_s: R_s + jX_ls in series with jX_m
parallel to the rotor branch

    Z_r(s) = jX_lr12 + (R_r1/s + jX_lr1) || (R_r2/s + jX_lr2),

X = omega_s L.  From it: the steady torque-speed curve and currents, an
operating point, the breakdown and pull-up torques, the stable-branch slip
at a given torque and Kloss's lower bound on the starting torque of any cage
rotor.  Closed forms, no time stepping; the time-domain model converges to
them (tests/core/test_motor.py, locked and forced-speed runs).

All functions take a :class:`~mrdrive_core.plant.motor.MotorParams`.  SI
units: V, A, Ohm, H, rad/s, N m, W; slips and ratios dimensionless.
"""
from __future__ import annotations

import math

import numpy as np

from .motor import MotorParams


def _thevenin(params: MotorParams):
    """Thevenin source seen by the rotor branch: (|V_th| RMS [V], Z_th [Ohm])."""
    w = params.omega_s
    zs = params.R_s + 1j * w * params.L_ls
    zm = 1j * w * params.L_m
    vph = params.V_ll / math.sqrt(3.0)
    vth = vph * zm / (zs + zm)
    zth = zs * zm / (zs + zm)
    return abs(vth), zth


def _cage_admittances(params: MotorParams, s):
    """Admittances 1/(R_rk/s + j X_lrk) = s/(R_rk + j s X_lrk) [S] of the two
    cages (0 at s = 0), vectorised over s."""
    w = params.omega_s
    s = np.asarray(s, dtype=float)
    return (s / (params.R_r1 + 1j * s * w * params.L_lr1),
            s / (params.R_r2 + 1j * s * w * params.L_lr2))


def rotor_impedance(params: MotorParams, slip):
    """Referred rotor branch impedance Z_r(s) = j X_lr12 + Z_1 || Z_2 [Ohm],
    s != 0 (vectorised); Re Z_r = R_eq(s)/s."""
    y1, y2 = _cage_admittances(params, slip)
    return 1j * params.omega_s * params.L_lr12 + 1.0 / (y1 + y2)


def steady_state_torque(params: MotorParams, slip) -> np.ndarray:
    """Steady-state air-gap torque [N m] from the equivalent circuit.

    T = 3 |I_r|^2 Re Z_r(s) / omega_sync,  I_r = V_th/(Z_th + Z_r(s)),
    omega_sync = omega_s/p; vectorised over ``slip`` (s = 1 - p omega/omega_s),
    T(0) = 0, negative for s < 0 (generating).
    """
    s = np.asarray(slip, dtype=float)
    vth, zth = _thevenin(params)
    y1, y2 = _cage_admittances(params, s)
    ysum = y1 + y2
    with np.errstate(divide="ignore", invalid="ignore"):
        # Z_r = j X_12 + 1/ysum;  I_r = V_th ysum / ((Z_th + j X_12) ysum + 1)
        zc = zth + 1j * params.omega_s * params.L_lr12
        ir = vth * ysum / (zc * ysum + 1.0)
        zr_re = np.real(1.0 / np.where(ysum == 0, 1.0, ysum))
        t = np.where(s == 0.0, 0.0, 3.0 * np.abs(ir) ** 2 * zr_re / params.omega_sync)
    return t if t.ndim else float(t)


def steady_state_currents(params: MotorParams, slip):
    """Per-phase RMS phasors (I_s, I_r1, I_r2) [A] of the full circuit at ``slip``
    (scalar, s != 0); the phase voltage V_ll/sqrt(3) is the reference."""
    w = params.omega_s
    vph = params.V_ll / math.sqrt(3.0)
    z1 = params.R_r1 / slip + 1j * w * params.L_lr1
    z2 = params.R_r2 / slip + 1j * w * params.L_lr2
    zr = 1j * w * params.L_lr12 + z1 * z2 / (z1 + z2)
    zm = 1j * w * params.L_m
    i_s = vph / (params.R_s + 1j * w * params.L_ls + zm * zr / (zm + zr))
    i_r = i_s * zm / (zm + zr)
    return i_s, i_r * z2 / (z1 + z2), i_r * z1 / (z1 + z2)


def operating_point(params: MotorParams, slip: float) -> dict:
    """Steady operating point at ``slip`` (0 < s): stator current RMS [A],
    power factor [-], electrical input [W], shaft (air-gap mechanical) power
    [W], copper-loss efficiency [-] (no iron, friction or stray losses are
    modelled), torque [N m] and speed [rpm]."""
    i_s, i1, i2 = steady_state_currents(params, slip)
    vph = params.V_ll / math.sqrt(3.0)
    s_in = 3.0 * vph * np.conj(i_s)
    t = float(steady_state_torque(params, slip))
    w = (1.0 - slip) * params.omega_sync
    return {"I_s_rms": float(abs(i_s)), "power_factor": float(s_in.real / abs(s_in)),
            "P_in_w": float(s_in.real), "P_mech_w": t * w,
            "efficiency": t * w / float(s_in.real), "torque_nm": t,
            "speed_rpm": w * 30.0 / math.pi, "I_r1_rms": float(abs(i1)),
            "I_r2_rms": float(abs(i2))}


def _argmax_on(params, lo, hi, n=801):
    """Slip of the largest steady torque on [lo, hi] (grid + bounded refine)."""
    from scipy.optimize import minimize_scalar

    grid = np.geomspace(lo, hi, n)
    tq = steady_state_torque(params, grid)
    i = int(np.argmax(tq))
    if i == n - 1:
        return hi
    a, b = grid[max(i - 1, 0)], grid[i + 1]
    r = minimize_scalar(lambda s: -steady_state_torque(params, s), bounds=(a, b),
                        method="bounded", options={"xatol": 1e-13 * max(1.0, b)})
    return float(r.x)


def breakdown_slip(params: MotorParams) -> float:
    """Slip of the largest motoring torque on 0 < s <= 1  [-].

    The maximum of the closed-form curve :func:`steady_state_torque` (a
    double cage has no Thevenin closed form for it; a dense log grid picks
    the global maximum, which a bounded scalar search refines to 1e-13).
    Returns 1.0 if the curve still rises at standstill.
    """
    return _argmax_on(params, 1e-5, 1.0)


def breakdown_torque(params: MotorParams) -> float:
    """Breakdown (largest quasi-static motoring) torque on 0 < s <= 1 [N m]."""
    return float(steady_state_torque(params, breakdown_slip(params)))


def pullup_torque(params: MotorParams) -> float:
    """Pull-up torque: the smallest steady torque between breakdown and
    standstill, min over s_b <= s <= 1 [N m] (the saddle of a double cage)."""
    sb = breakdown_slip(params)
    grid = np.linspace(sb, 1.0, 2001)
    return float(np.min(steady_state_torque(params, grid)))


def slip_at_torque(params: MotorParams, torque: float) -> float:
    """Stable-branch slip (0 < s < s_b) at which the motor gives ``torque``.

    The smallest root of T(s) = torque on (0, s_b].  Raises ValueError if
    ``torque`` is not in (0, breakdown torque).
    """
    from scipy.optimize import brentq

    sb = breakdown_slip(params)
    if not 0 < torque < float(steady_state_torque(params, sb)):
        raise ValueError(f"torque {torque} N m outside (0, breakdown torque)")
    grid = np.concatenate([[0.0], np.geomspace(1e-6 * sb, sb, 400)])
    f = steady_state_torque(params, grid) - torque
    i = int(np.argmax(f >= 0))
    return brentq(lambda s: steady_state_torque(params, s) - torque, grid[i - 1], grid[i],
                  xtol=1e-15)


def kloss_start_bound(rated_slip: float, breakdown_over_rated: float) -> float:
    """Smallest starting-to-breakdown torque ratio T(1)/T_b of a cage motor [-].

    For a single cage with R_s = 0 and L_m -> inf the torque-speed curve is
    Kloss's T/T_b = 2/(s/s_b + s_b/s).  Given the rated point (T_b/T_n =
    ``breakdown_over_rated`` at s_n = ``rated_slip``) it fixes
    s_b = s_n (k + sqrt(k^2 - 1)), k = T_b/T_n, and T(1)/T_b =
    2/(1/s_b + s_b) (1 if s_b >= 1).  Stator resistance, a finite
    magnetising inductance and any skin effect (double cage, deep bar:
    the rotor resistance can only grow with rotor frequency) raise T(1)/T_b
    above this value; tests check it on random double-cage circuits.
    """
    k = float(breakdown_over_rated)
    if not k > 1.0:
        raise ValueError("breakdown torque must exceed the rated torque")
    sb = rated_slip * (k + math.sqrt(k * k - 1.0))
    return 1.0 if sb >= 1.0 else 2.0 / (1.0 / sb + sb)
