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
at least Kloss's torque (``motor_steady.kloss_start_bound``, 4.14 Mn >
3.9 Mn), and a skin effect only raises it.  The default parameters are therefore the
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
(``plant.motor_steady``).  The eigenvalues of the electrical part are
bounded by ~(R_s + R_r1)/L_sigma'' + omega_s + p omega (~10^3 1/s, L_sigma''
the sub-transient leakage), so fixed-step RK4 at 2e-5 ... 1e-4 s is stable.

Parameters
----------
The defaults of :class:`MotorParams` (declared in ``model/sections.py``,
``MOTOR``) are the result of ``experiments.identification.motor.fit_params``
against the paper's motor figures (its ``TARGETS`` and ``FIT_WEIGHTS``,
docs/motor.md): V_ll = 400 V, L_m = 0.2 H and L_lr12 = 0 fixed as stated
assumptions; R_s, L_ls = L_lr and the single-cage equivalent R_r fitted
inside its ``FIT_BOUNDS``.  SI units throughout: V, Hz, Ohm, H, rad,
rad/s, N m, kg m^2.

This module is the model the plant integrates (eq. 11 and the voltage
equations).  What is computed from it lives beside it: the steady state
(``plant.motor_steady``) and the rigid-rotor run-up with the readings the
paper's figures take off it (``plant.motor_runup``); the paper's targets
and the fit, with the rest of the parameter identification, in
``experiments.identification.motor``.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numba
import numpy as np
from numba.extending import register_jitable

from ..model.sections import MOTOR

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
        the same supply, which rotates the stator frame and leaves the
        torque unchanged: tests/core/test_supply_phase.py).

    All values are finite; all but L_lr12 are > 0.  The defaults are the
    fitted set (``experiments.identification.motor.fit_params``,
    docs/motor.md).  Raises ValueError naming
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


def motor_rhs_vjp_py(x, t, theta_mech, omega_mech, p_arr, xb, teb, g):
    """The vector-Jacobian product of :func:`motor_rhs_py`, in closed form.

    With z = (x_0..x_5, theta_mech, omega_mech) and the adjoints xb (6,) of
    d x / dt and teb of T_e, writes g[c] = teb dT_e/dz_c + sum_j xb_j
    d(dx_j/dt)/dz_c into g[0:8] (nothing allocated; the plant's adjoint,
    ``plant.adjoint``).  From the voltage equations (module docstring), per
    axis a = alpha (x_0, x_2, x_4), beta (x_1, x_3, x_5), i = Gamma psi:

        d(dx_a)/d psi_a = -diag(R_s, R_r1, R_r2) Gamma     (Gamma symmetric)
        d(dx_2)/dx_3 = -p omega, d(dx_3)/dx_2 = p omega (cage 1; cage 2 alike)
        d(dx)/d omega = p (0, 0, -x_3, x_2, -x_5, x_4),   d(dx)/d theta = 0,

    and from eq. 11, T_e = 3/2 p (x_0 i_s_b - x_1 i_s_a):

        dT_e/di_s = 3/2 p (-x_1, x_0),  dT_e/d(x_0, x_1) = 3/2 p (i_s_b, -i_s_a)
        directly, and d i/d psi = Gamma per axis.

    Also compiled into the receding horizon's kernel
    (``optimal._horizon_kernel``), which calls it: an edit here changes
    both, in the same operations.

    Units: g[0:6] in [adjoint units] / Wb, g[6] / rad, g[7] / (rad/s).
    """
    pp = p_arr[2]
    we = pp * omega_mech
    c = 1.5 * pp * teb
    isa, isb, _, _, _, _ = _flux_to_currents(x, p_arr)
    # the adjoints of the currents (-R xb, and eq. 11's through i_s), then
    # Gamma^T = Gamma of them, plus the terms direct in x: T_e's and the
    # cages' motion terms
    ga = _flux_to_currents(
        (-p_arr[3] * xb[0] - c * x[1], -p_arr[3] * xb[1] + c * x[0],
         -p_arr[4] * xb[2], -p_arr[4] * xb[3], -p_arr[5] * xb[4], -p_arr[5] * xb[5]), p_arr)
    g[0] = ga[0] + c * isb
    g[1] = ga[1] - c * isa
    g[2] = ga[2] + we * xb[3]
    g[3] = ga[3] - we * xb[2]
    g[4] = ga[4] + we * xb[5]
    g[5] = ga[5] - we * xb[4]
    g[6] = 0.0
    g[7] = pp * (-x[3] * xb[2] + x[2] * xb[3] - x[5] * xb[4] + x[4] * xb[5])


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
#: numba-compiled :func:`motor_rhs_vjp_py`
motor_rhs_vjp = numba.njit(cache=False)(motor_rhs_vjp_py)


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
