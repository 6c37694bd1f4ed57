"""Three-phase double-cage induction motor in a two-axis (alpha-beta) model.

Why a double cage
-----------------
A rotor whose resistance and leakage depend on the rotor frequency (skin
effect) decouples the locked-rotor end of the torque-speed curve from its
running end.  A deep bar is the physical form; its exact model is a
distributed bar (a ladder of rotor loops) whose standard two-loop truncation
*is* the double-cage circuit, so the double cage is the lowest-order
deep-bar model with closed forms, and it adds only two states.  A single
cage is the special case of two identical cages (:func:`single_cage`).

For the paper's figures the skin effect turns out to act the wrong way:
with the rated slip and breakdown torque given, any cage rotor starts with
at least Kloss's torque (:func:`kloss_start_bound`, 4.14 Mn > 3.9 Mn), and
a skin effect only raises it.  The default parameters are therefore the
best single-cage equivalent, expressed as two identical cages
(docs/motor.md, "What the five figures allow").

Formulation
-----------
The voltage equations of the three windings (stator, outer and inner
cage; the paper's "six voltage equations" are those of a single cage) are
reduced to the two equivalent axes alpha, beta fixed to the stator
(amplitude-invariant Clarke transform, so the torque carries the factor 3/2
of eq. 11).  Rotor quantities are referred to the stator winding and
expressed in the stator frame (rotated by p*theta from the rotor axes).
The electrical state is the vector of flux linkages [Wb]

    x = [psi_s_a, psi_s_b, psi_1_a, psi_1_b, psi_2_a, psi_2_b]   (N_STATES = 6)

(1 = outer/starting cage, 2 = inner/running cage).  Per axis the flux
linkages follow from the currents through the symmetric inductance matrix

        | L_ls + L_m   L_m                  L_m                  |
    L = | L_m          L_m + L_lr12 + L_lr1  L_m + L_lr12         |
        | L_m          L_m + L_lr12          L_m + L_lr12 + L_lr2 |

(L_m the magnetising inductance, "M" of eq. 11; L_lr12 the leakage common
to both cages, the end-ring and slot-bridge flux; L_lr1, L_lr2 each cage's
own leakage), i = Gamma psi with Gamma = L^-1, and the voltage equations
(direct on line, the supply switched on at t = 0 with zero flux) are

    d psi_s/dt = v_s - R_s i_s,
        v_s_a = V_pk cos(omega_s t + phi),  v_s_b = V_pk sin(omega_s t + phi),
        phi = supply_phase_rad (the switch-on instant; 0 by default),
        V_pk = sqrt(2/3) V_ll (phase peak voltage), omega_s = 2 pi f_supply,
    d psi_k/dt = -R_rk i_k + p omega_mech J psi_k,  k = 1, 2,  J = [[0, -1], [1, 0]].

Torque (eq. 11)
---------------
    T_e = 3/2 p (psi_s_a i_s_b - psi_s_b i_s_a)
        = 3/2 p L_m (i_s_b i'_r_a - i_s_a i'_r_b),   i'_r = i_1 + i_2,

the second form because psi_s = (L_ls + L_m) i_s + L_m (i_1 + i_2).  Both
cages link the stator only through the same mutual inductance M = L_m, so
eq. 11 holds with the total referred rotor current i'_r = i_1 + i_2 (the
paper's single "rotor" winding pair): writing i'_r = R(p theta) i_r^rot in
terms of the currents in the rotor's own axes gives eq. 11 term by term
(:func:`torque_eq11`, test).  In the stator frame the rotor angle drops
out; only the speed omega_mech enters (``theta_mech`` is kept for the common
plant interface).  The plant distributes T_e uniformly over the rotor
element.

Energy: W_mag = 3/4 psi . i (all three windings; L is constant and
symmetric), P_in = 3/2 v_s . i_s, P_loss = 3/2 sum R |i|^2, and
P_in = P_loss + dW_mag/dt + T_e omega_mech exactly (the motion terms of
the two cages sum to -T_e omega because sum_windings psi x i = 0).

Steady state: the per-phase equivalent circuit R_s + jX_ls in series with
jX_m parallel to [jX_lr12 + (R_r1/s + jX_lr1) || (R_r2/s + jX_lr2)]
(:func:`steady_state_torque`).  The eigenvalues of the electrical part are
bounded by ~(R_s + R_r1)/L_sigma'' + omega_s + p omega (~10^3 1/s, L_sigma''
the sub-transient leakage), so fixed-step RK4 at 2e-5 ... 1e-4 s is stable.

Parameters
----------
The defaults of :class:`MotorParams` (declared in ``model/sections.py``,
``MOTOR``) are the result of :func:`fit_params`
against the paper's motor figures (:data:`TARGETS`, :data:`FIT_WEIGHTS`,
docs/motor.md): V_ll = 400 V, L_m = 0.2 H and L_lr12 = 0 fixed as stated
assumptions; R_s, L_ls = L_lr and the single-cage equivalent R_r fitted
inside :data:`FIT_BOUNDS`.  SI units throughout: V, Hz, Ohm, H, rad,
rad/s, N m, kg m^2.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numba
import numpy as np
from numba.extending import register_jitable

from ..model.sections import MOTOR
from . import load as _load

#: number of electrical states (stator, outer and inner cage flux; alpha/beta)
N_STATES = 6

# indices into the packed parameter array (MotorParams.as_array)
(I_VPK, I_WS, I_P, I_RS, I_RR1, I_RR2, I_GSS, I_GS1, I_GS2, I_G11, I_G12, I_G22,
 I_LM, I_VLL, I_F, I_LLS, I_LLR1, I_LLR2, I_LLR12, I_PHASE) = range(20)
N_PARAMS = 20


@dataclass(frozen=True)
class MotorParams(MOTOR.fields("MotorFields")):
    """Double-cage induction-motor parameters (per phase, referred to the stator).

    The fields are the keys of a rig file's ``motor:`` section, declared once
    (type, range, unit, default) in :data:`mrdrive_core.model.sections.MOTOR`:

    V_ll : supply line-to-line RMS voltage [V].
    f_supply : supply frequency [Hz] (60; the rig's nameplate ``supply_hz``).
    p : number of pole pairs [-] (2: 1800 rpm synchronous at 60 Hz; the
        rig's nameplate ``pole_pairs``).
    R_s : stator resistance [Ohm].
    L_ls : stator leakage inductance [H].
    L_m : magnetising (mutual, "M" of eq. 11) inductance [H].
    R_r1, L_lr1 : outer (starting) cage resistance [Ohm] and own leakage [H].
    R_r2, L_lr2 : inner (running) cage resistance [Ohm] and own leakage [H].
    L_lr12 : rotor leakage common to both cages [H] (>= 0).
    supply_phase_rad : phase of the supply at switch-on [rad] (0: v_a =
        V_pk cos(omega_s t); another value is another switch-on instant of
        the same supply, for tuning a controller on other runs).

    All values are finite; all but L_lr12 are > 0.  The defaults are the
    fitted set (:func:`fit_params`, docs/motor.md).  Raises ValueError naming
    a field out of its range.
    """

    def __post_init__(self):
        MOTOR.check_object(self, "motor parameter")

    @classmethod
    def from_dict(cls, d: dict | None) -> "MotorParams":
        """Defaults overridden by a rig file's ``motor:`` dict.

        Raises
        ------
        ValueError
            for a key that is not a field of MotorParams or a value out of
            its range (the key is named).
        """
        return MOTOR.from_mapping(cls, d, "motor")

    @classmethod
    def from_rig(cls, rig) -> "MotorParams":
        """The rig's motor: its nameplate supply frequency and pole pairs
        (``rig.supply_hz``, ``rig.pole_pairs``) and its ``motor:`` overrides."""
        d = dict(getattr(rig, "motor", None) or {})
        d["f_supply"] = float(rig.supply_hz)
        d["p"] = int(rig.pole_pairs)
        return cls.from_dict(d)

    def to_dict(self) -> dict:
        """The fields as a plain dict (the inverse of :meth:`from_dict`)."""
        return asdict(self)

    # derived quantities -------------------------------------------------
    @property
    def omega_s(self) -> float:
        """Supply circular frequency [rad/s]."""
        return 2.0 * math.pi * self.f_supply

    @property
    def omega_sync(self) -> float:
        """Synchronous mechanical speed [rad/s]."""
        return self.omega_s / self.p

    def inductance_matrix(self) -> np.ndarray:
        """(3, 3) per-axis inductance matrix [H], order (stator, cage 1, cage 2)."""
        lm, lc = self.L_m, self.L_m + self.L_lr12
        return np.array([[self.L_ls + lm, lm, lm],
                         [lm, lc + self.L_lr1, lc],
                         [lm, lc, lc + self.L_lr2]])

    def as_array(self) -> np.ndarray:
        """Pack for the compiled kernels, float64 shape (N_PARAMS,).

        Layout (the ``I_*`` constants): [V_pk, omega_s, p, R_s, R_r1, R_r2,
        G_ss, G_s1, G_s2, G_11, G_12, G_22, L_m, V_ll, f_supply, L_ls, L_lr1,
        L_lr2, L_lr12, supply_phase_rad] with V_pk = sqrt(2/3) V_ll [V], omega_s [rad/s] and
        G = L^-1 [1/H] the inverse of :meth:`inductance_matrix` (symmetric,
        upper triangle stored).
        """
        g = np.linalg.inv(self.inductance_matrix())
        return np.array([math.sqrt(2.0 / 3.0) * self.V_ll, self.omega_s, float(self.p),
                         self.R_s, self.R_r1, self.R_r2,
                         g[0, 0], g[0, 1], g[0, 2], g[1, 1], g[1, 2], g[2, 2],
                         self.L_m, self.V_ll, self.f_supply, self.L_ls, self.L_lr1,
                         self.L_lr2, self.L_lr12, self.supply_phase_rad], dtype=np.float64)


# ---------------------------------------------------------------------------
# Time-domain model (numba-compatible pure functions)
# ---------------------------------------------------------------------------
@register_jitable
def _flux_to_currents(x, p_arr):
    """(i_s_a, i_s_b, i_1_a, i_1_b, i_2_a, i_2_b) [A] from the flux state x [Wb].

    i = Gamma psi per axis.  Plain Python when called from Python, inlined
    when called from numba.
    """
    gss = p_arr[6]
    gs1 = p_arr[7]
    gs2 = p_arr[8]
    g11 = p_arr[9]
    g12 = p_arr[10]
    g22 = p_arr[11]
    return (gss * x[0] + gs1 * x[2] + gs2 * x[4], gss * x[1] + gs1 * x[3] + gs2 * x[5],
            gs1 * x[0] + g11 * x[2] + g12 * x[4], gs1 * x[1] + g11 * x[3] + g12 * x[5],
            gs2 * x[0] + g12 * x[2] + g22 * x[4], gs2 * x[1] + g12 * x[3] + g22 * x[5])


def motor_rhs_py(x, t, theta_mech, omega_mech, p_arr, dx):
    """Electrical state derivatives and the electromagnetic torque.

    Parameters
    ----------
    x : (6,) ndarray
        Flux linkages [psi_s_a, psi_s_b, psi_1_a, psi_1_b, psi_2_a, psi_2_b]
        [Wb], stator frame (module docstring).
    t : float
        Time since switch-on [s] (supply phase).
    theta_mech : float
        Mechanical rotor angle [rad] (unused in the stator frame).
    omega_mech : float
        Mechanical rotor speed [rad/s].
    p_arr : (N_PARAMS,) ndarray
        :meth:`MotorParams.as_array`.
    dx : (6,) ndarray
        Output: d x / dt [V = Wb/s]; written in place, nothing allocated.

    Returns
    -------
    float
        T_e = 3/2 p (psi_s_a i_s_b - psi_s_b i_s_a) [N m] (eq. 11, see the
        module docstring).
    """
    isa, isb, i1a, i1b, i2a, i2b = _flux_to_currents(x, p_arr)
    wt = p_arr[1] * t + p_arr[19]
    we = p_arr[2] * omega_mech
    dx[0] = p_arr[0] * math.cos(wt) - p_arr[3] * isa
    dx[1] = p_arr[0] * math.sin(wt) - p_arr[3] * isb
    dx[2] = -p_arr[4] * i1a - we * x[3]
    dx[3] = -p_arr[4] * i1b + we * x[2]
    dx[4] = -p_arr[5] * i2a - we * x[5]
    dx[5] = -p_arr[5] * i2b + we * x[4]
    return 1.5 * p_arr[2] * (x[0] * isb - x[1] * isa)


def motor_power_py(x, t, theta_mech, omega_mech, p_arr, out):
    """Electrical input power, stored magnetic energy and copper losses.

    Writes into ``out[0:3]``: P_in = 3/2 v_s . i_s [W], W_mag = 3/4 (psi_s .
    i_s + psi_1 . i_1 + psi_2 . i_2) [J], P_loss = 3/2 (R_s |i_s|^2 +
    R_r1 |i_1|^2 + R_r2 |i_2|^2) [W] (amplitude-invariant alpha-beta
    quantities).  Power balance: P_in = P_loss + dW_mag/dt + T_e omega_mech.
    """
    isa, isb, i1a, i1b, i2a, i2b = _flux_to_currents(x, p_arr)
    wt = p_arr[1] * t + p_arr[19]
    out[0] = 1.5 * p_arr[0] * (math.cos(wt) * isa + math.sin(wt) * isb)
    out[1] = 0.75 * (x[0] * isa + x[1] * isb + x[2] * i1a + x[3] * i1b
                     + x[4] * i2a + x[5] * i2b)
    out[2] = 1.5 * (p_arr[3] * (isa * isa + isb * isb) + p_arr[4] * (i1a * i1a + i1b * i1b)
                    + p_arr[5] * (i2a * i2a + i2b * i2b))


#: numba-compiled :func:`motor_rhs_py` (same signature and results)
motor_rhs = numba.njit(cache=False)(motor_rhs_py)
#: numba-compiled :func:`motor_power_py`
motor_power = numba.njit(cache=False)(motor_power_py)


def stator_current_map(params: MotorParams) -> np.ndarray:
    """(2, N_STATES) map: [i_s_a, i_s_b] = map @ x  [A]."""
    g = np.linalg.inv(params.inductance_matrix())
    m = np.zeros((2, N_STATES))
    for ax in (0, 1):
        m[ax, ax::2] = g[0]
    return m


def cage_currents(x, params: MotorParams):
    """Stator and cage currents in stator axes [A].

    Returns ``(i_s, i_1, i_2)``, each shape (2, ...) for x of shape (6, ...).
    """
    g = np.linalg.inv(params.inductance_matrix())
    x = np.asarray(x, dtype=float)
    psi = (x[0:2], x[2:4], x[4:6])
    return tuple(g[k, 0] * psi[0] + g[k, 1] * psi[1] + g[k, 2] * psi[2] for k in range(3))


def currents(x, params: MotorParams):
    """Stator currents and the total referred rotor current in stator axes [A].

    Returns ``(i_s, i_r)`` with i_r = i_1 + i_2 (the rotor current of
    eq. 11), each shape (2, ...) for x of shape (6, ...).
    """
    i_s, i_1, i_2 = cage_currents(x, params)
    return i_s, i_1 + i_2


def rotor_currents_rotor_axes(i_r_stator, theta_mech, p: int):
    """Rotor currents in the rotor's own axes: R(-p theta) i'_r  [A]."""
    c, s = np.cos(p * theta_mech), np.sin(p * theta_mech)
    ia, ib = i_r_stator[0], i_r_stator[1]
    return np.array([c * ia + s * ib, -s * ia + c * ib])


def torque_eq11(i_s, i_r_rot, theta_mech, params: MotorParams) -> float:
    """Eq. 11 with rotor currents in rotor axes, M = L_m  [N m]."""
    p, m = params.p, params.L_m
    c, s = np.cos(p * theta_mech), np.sin(p * theta_mech)
    return 1.5 * p * m * ((i_s[1] * i_r_rot[0] - i_s[0] * i_r_rot[1]) * c
                          - (i_s[0] * i_r_rot[0] + i_s[1] * i_r_rot[1]) * s)


# ---------------------------------------------------------------------------
# Steady state: the per-phase equivalent circuit
# ---------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------
# Rigid-rotor time-domain run (reference for the figures and the tests)
# ---------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------
# The paper's motor figures
# ---------------------------------------------------------------------------
#: target, tolerance and tolerance kind ("abs" or "rel") of each figure
TARGETS = {
    # 2 % of the rated slip (1800 - 1680 rpm), not of the speed: 2 % of
    # 1680 rpm (34 rpm) would be 28 % of the slip
    "rated_speed_rpm": (1680.0, 0.02 * 120.0, "abs"),
    "starting_torque_ratio": (3.9, 0.02, "rel"),
    "breakdown_torque_ratio": (4.65, 0.02, "rel"),
    "transient_60hz_ratio": (5.8, 0.02, "rel"),
    "runup_time_s": (0.51, 0.02, "rel"),
}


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


def figures(params: MotorParams | None = None, inertia: float = 0.215, load=None,
            dt: float = 2e-5, t_end: float = 1.5, runup_band: float = 0.10) -> dict:
    """The paper's five motor figures computed from the model.

    - ``rated_speed_rpm``: steady speed under a constant M_n (equivalent
      circuit, stable branch) [rpm];
    - ``starting_torque_ratio``: T(s = 1)/M_n (equivalent circuit);
    - ``breakdown_torque_ratio``: T_b/M_n, the largest torque of the steady
      torque-speed curve on 0 < s <= 1;
    - ``transient_60hz_ratio``: A/M_n of :func:`transient_amplitude` in a
      direct-on-line start of the rigid line;
    - ``runup_time_s``: :func:`runup_time` (speed first within
      ``runup_band`` of its final mean) of the rigid ``inertia`` [kg m^2]
      under ``load`` (default: eq. 12 with z = 2, k = 2, mean reading).

    Also returned, for information: ``runup_time_5pct_s``,
    ``runup_time_2pct_s`` (tighter bands), ``final_speed_rpm`` (mean under
    the load), ``breakdown_slip``, ``rated_slip``, ``pullup_torque_ratio``
    (min of the steady curve between breakdown and standstill),
    ``kloss_start_bound_ratio`` (:func:`kloss_start_bound`: the smallest
    starting torque any cage rotor can have with this breakdown torque and
    rated slip), ``transient_envelope0_ratio``, ``transient_tau_s``,
    ``transient_freq_hz`` (see :func:`transient_amplitude`), and time-domain
    readings of the quasi-static torque from the same run:
    ``td_initial_centre_ratio`` and ``td_initial_amplitude_ratio`` (envelope
    mid-line and half-width at the first trough), ``td_mean_2_6_ratio``
    (mean of T_e over supply periods 2 to 6, i.e. 1/f ... 6/f) and
    ``td_max_quasistatic_ratio`` (largest one-period moving mean of T_e,
    :func:`period_mean`, from 2/f to the 2 % run-up time).
    """
    params = params or MotorParams()
    lp = load if load is not None else _load.LoadParams()
    mn = lp.Mn
    s_n = slip_at_torque(params, mn)
    run = simulate_rigid(params, inertia, lp, t_end=t_end, dt=dt)
    tr = transient_amplitude(run, params)
    t_up, wf = runup_time(run, runup_band)
    t_up2 = runup_time(run, 0.02)[0]
    tc, tmean = period_mean(run, params)
    period = 1.0 / params.f_supply
    sel = (tc >= 2.0 * period) & (tc <= t_up2)
    w26 = (run.t >= period) & (run.t < 6.0 * period)
    tb = breakdown_torque(params)
    return {
        "rated_speed_rpm": (1.0 - s_n) * params.omega_sync * 30.0 / math.pi,
        "starting_torque_ratio": float(steady_state_torque(params, 1.0)) / mn,
        "breakdown_torque_ratio": tb / mn,
        "transient_60hz_ratio": tr["amplitude"] / mn,
        "runup_time_s": t_up,
        "runup_band": runup_band,
        "runup_time_5pct_s": runup_time(run, 0.05)[0],
        "runup_time_2pct_s": t_up2,
        "final_speed_rpm": wf * 30.0 / math.pi,
        "breakdown_slip": breakdown_slip(params),
        "rated_slip": s_n,
        "pullup_torque_ratio": pullup_torque(params) / mn,
        "kloss_start_bound_ratio": kloss_start_bound(s_n, tb / mn) * tb / mn,
        "transient_envelope0_ratio": tr["envelope0"] / mn,
        "transient_tau_s": tr["tau"],
        "transient_freq_hz": tr["freq"],
        "td_initial_centre_ratio": tr["centre_env"] / mn,
        "td_initial_amplitude_ratio": tr["amplitude_env"] / mn,
        "td_mean_2_6_ratio": float(np.mean(run.T_e[w26])) / mn,
        "td_max_quasistatic_ratio": (float(np.max(tmean[sel])) / mn if sel.any()
                                     else math.nan),
    }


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


def compare(figs: dict, targets: dict | None = None) -> list[dict]:
    """Rows {name, target, obtained, tolerance (abs), error, pass} per target."""
    rows = []
    for name, (tgt, tol, kind) in (targets or TARGETS).items():
        atol = tol * abs(tgt) if kind == "rel" else tol
        got = float(figs[name])
        rows.append({"name": name, "target": tgt, "obtained": got, "tolerance": atol,
                     "error": got - tgt, "pass": bool(abs(got - tgt) <= atol)})
    return rows


#: parameters :func:`fit_params` may free, with the ranges it may search
#: (physically plausible for a ~4 kW, 4-pole, 400 V cage motor; see
#: docs/motor.md for the argument of each bound) [Ohm or H].  Besides the
#: fields of MotorParams three handles describe a single cage inside the
#: double-cage model (two identical cages, which behave exactly as one):
#: "R_r" sets R_r1 = R_r2 = 2 R_r, "L_lr" sets L_lr1 = L_lr2 = 2 L_lr
#: (L_lr12 = 0), and "L_l" ties L_ls = L_lr to one value.
FIT_BOUNDS = {
    "R_s": (0.3, 2.0),
    "L_ls": (1.5e-3, 12e-3),
    "L_m": (0.1, 0.4),
    "R_r1": (1.0, 15.0),
    "L_lr1": (0.3e-3, 8e-3),
    "R_r2": (0.3, 3.0),
    "L_lr2": (2e-3, 30e-3),
    "L_lr12": (0.1e-3, 6e-3),
    "R_r": (0.5, 5.0),
    "L_lr": (1.5e-3, 12e-3),
    "L_l": (1.5e-3, 12e-3),
}
FIT_NAMES = tuple(FIT_BOUNDS)
#: the free parameters of the default fit and their deterministic start
FIT_FREE = ("R_s", "L_l", "R_r")
FIT_START = (0.8, 5e-3, 2.0)
#: relative weights of the figures in the default fit (residual =
#: weight (obtained - target)/tolerance): the three figures that a cage
#: rotor can meet together (rated speed, 60 Hz amplitude, run-up) are
#: weighted 5x; the starting and breakdown torques cannot both be met with
#: the rated slip (:func:`kloss_start_bound`) and share the remainder.
FIT_WEIGHTS = {"rated_speed_rpm": 5.0, "transient_60hz_ratio": 5.0, "runup_time_s": 5.0,
               "starting_torque_ratio": 1.0, "breakdown_torque_ratio": 1.0}


def single_cage(base: MotorParams | None = None, R_r: float | None = None,
                L_lr: float | None = None) -> MotorParams:
    """A single cage (R_r [Ohm], L_lr [H]) expressed in the double-cage model.

    Two identical cages R_r1 = R_r2 = 2 R_r, L_lr1 = L_lr2 = 2 L_lr with
    L_lr12 = 0 carry equal currents at every instant (from zero initial
    flux) and act exactly as one cage (R_r, L_lr); ``None`` keeps the value
    of ``base`` (its cage-1/cage-2 parallel combination).
    """
    base = base or MotorParams()
    r = R_r if R_r is not None else base.R_r1 * base.R_r2 / (base.R_r1 + base.R_r2)
    lr = L_lr if L_lr is not None else base.L_lr1 * base.L_lr2 / (base.L_lr1 + base.L_lr2)
    return replace(base, R_r1=2.0 * r, R_r2=2.0 * r, L_lr1=2.0 * lr, L_lr2=2.0 * lr,
                   L_lr12=0.0)


def _with(base: MotorParams, names, values) -> MotorParams:
    """``base`` with the fit handles ``names`` set to ``values``."""
    kw, cage = {}, {}
    for n, v in zip(names, values):
        v = float(v)
        if n == "L_l":
            kw["L_ls"] = v
            cage["L_lr"] = v
        elif n in ("R_r", "L_lr"):
            cage[n] = v
        else:
            kw[n] = v
    mp = replace(base, **kw)
    return single_cage(mp, **cage) if cage else mp


def fit_params(targets: dict | None = None, base: MotorParams | None = None,
               free=FIT_FREE, start=FIT_START, bounds: dict | None = None,
               weights: dict | None = None, **fig_kwargs):
    """Weighted least-squares fit of motor parameters to the figure targets.

    Residuals are weight (obtained - target)/tolerance of each target
    (``weights`` default :data:`FIT_WEIGHTS`, 1 for a target not named);
    the ``free`` handles (:data:`FIT_BOUNDS`) are fitted in log space by
    ``scipy.optimize.least_squares`` (trust-region reflective, inside
    ``bounds``, default :data:`FIT_BOUNDS`) from the deterministic ``start``
    (same order as ``free``); the other fields stay at ``base`` (default:
    the :class:`MotorParams` defaults; V_ll = 400 V, L_m = 0.2 H, p = 2,
    60 Hz are fixed there).  ``fig_kwargs`` go to :func:`figures`
    (inertia, load, dt, ...).

    Returns
    -------
    (MotorParams, dict)
        the fitted parameters and {"figures", "rows", "residuals" (weighted),
        "nfev", "at_bound"} (free handles within 0.1 % of a bound).
    """
    from scipy.optimize import least_squares

    targets = targets or TARGETS
    base = base or MotorParams()
    bounds = dict(FIT_BOUNDS, **(bounds or {}))
    weights = dict(FIT_WEIGHTS if weights is None else weights)
    free = tuple(free)
    for n in free:
        if n not in bounds:
            raise ValueError(f"cannot fit {n!r}; choose from {tuple(bounds)}")
    lo = np.log([bounds[n][0] for n in free])
    hi = np.log([bounds[n][1] for n in free])
    w = np.array([weights.get(k, 1.0) for k in targets])

    def resid(lx):
        try:
            figs = figures(_with(base, free, np.exp(lx)), **fig_kwargs)
        except ValueError:  # e.g. breakdown torque below M_n
            return np.full(len(targets), 1e3)
        return w * np.array([(figs[k] - t) / (tol * abs(t) if kind == "rel" else tol)
                             for k, (t, tol, kind) in targets.items()])

    x0 = np.clip(np.log(np.asarray(start, dtype=float)), lo + 1e-9, hi - 1e-9)
    sol = least_squares(resid, x0, bounds=(lo, hi), diff_step=1e-2, jac="3-point", xtol=1e-10,
                        ftol=1e-12, gtol=1e-12, method="trf")
    mp = _with(base, free, np.exp(sol.x))
    figs = figures(mp, **fig_kwargs)
    at_bound = [n for n, v, a, b in zip(free, sol.x, lo, hi) if min(v - a, b - v) < 1e-3]
    return mp, {"figures": figs, "rows": compare(figs, targets),
                "residuals": resid(sol.x), "nfev": int(sol.nfev), "at_bound": at_bound}
