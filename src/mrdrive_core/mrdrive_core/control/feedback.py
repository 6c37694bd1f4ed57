"""State feedback of the MR dampers from measured speeds (the ``feedback`` mode).

What a real rig measures, and nothing else: the absolute speeds of the
measured cross-sections (``sensor_speeds``) and of the free rings
(``ring_speeds``) of a ``drive_state``, every control period T.

Observer
--------
A steady-state Kalman filter on the low modes of the hybrid line in modal
coordinates (eq. 8, ``model.hybrid.modal_line``), discretised exactly at T
(zero-order hold, Van Loan for the noise).  State

    z = [xi_1 .. xi_m, xi'_0 .. xi'_m, T_e, M_r]

(modes 1..m elastic, mode 0 the rigid body whose angle nothing depends on;
the two unknown loads as first-order Gauss-Markov processes, a disturbance
observer), model

    M xi'' + C xi' + K xi = b_motor T_e - b_tool M_r + B_damper u,
    u_j = -k_eff,j (omega_j - Omega_j)                               (eq. 6)

with the damper torques u known from the measured shaft and ring speeds at
the dampers and the observer's copy of the actuator lag
k_eff <- k_cmd + (k_eff - k_cmd) exp(-T/lag).  Measurement y = C_sensor xi'.

Laws (``FeedbackGains.law``), each a desired damper torque M*_j turned into
what a damper can give, M_D = -k (omega - Omega) with k in [k_min, k_max]
(the torque always opposes the relative slip s_j = omega_j - Omega_j):

* ``"skyhook"``: modal skyhook on modes 1-2, M*_j = -sum_m c_m Theta_m(x_j)
  xi'_m; k_j = clip(-M*_j / s_j).
* ``"energy"``: Lyapunov rate switching: damper j removes vibration energy
  at the rate k_j s_j v_j (v_j = vibratory speed at x_j, modes >= 1), so
  k_j = k_max while s_j v_j > +h, k_min once s_j v_j < -h (hysteresis h).
* ``"lqr"``: clipped optimal: M* = -F z (LQR on the observer's model, cost
  the dynamic segment torques S_k xi + S_c xi' plus r |u|^2), clipped like
  skyhook.
* ``"phased"``: the structure of the offline optimum from measured
  quantities: the energy law while the motor slip is above ``slip_on``
  (the start-up resonance passage), then k_max (rings locked to the shaft;
  modes detuned by 1/sqrt(1 + mu)).
* ``"tuned"`` (the default): a Lanchester damper tuned to the vibration it
  sees and switched by the energy rate: the optimum viscous coupling of a
  free ring of inertia J to a mode of frequency omega is k ~ J omega, so
  k_j = kappa J_j omega_j (1 + beta) while s_j v_j > 0 and
  kappa J_j omega_j (1 - beta) otherwise, with omega_j the mean of the
  modes' frequencies weighted by their envelope at x_j,
  e_mj = Theta_m(x_j)^2 (xi'_m^2 + omega_m^2 xi_m^2) (an amplitude without
  averaging, so without delay); k_max while the motor slip is at most
  ``slip_on`` (None: never).
* ``"spectral"``: the same energy-rate switching around the eq. 9 command
  k9 (its excitation spectra estimated from the same measured speeds,
  ``control.estimator``): k_j = k9_j (1 +- beta).  Needs ``k_base`` = k9 in
  :func:`step` (the batch/node ``Controller`` supplies it).

Device limits (``FeedbackDesign``): every command in [k_min, k_max] and
slew-limited to the device's own fastest change, (k_max - k_min) T / lag
per period (a first-order lag cannot move faster than that), so nothing is
commanded faster than the device can follow.

Units: SI (rad/s, N m, N m s/rad, s).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy import linalg

#: the candidate laws
LAWS = ("skyhook", "energy", "lqr", "phased", "tuned", "spectral")


@dataclass(frozen=True)
class FeedbackGains:
    """Tunable parameters of the feedback law (tuned on other runs).

    law : one of LAWS.
    c : (2,) skyhook modal gains of modes 1 and 2 [N m s/rad].
    hysteresis : energy-law threshold h on s_j v_j [(rad/s)^2].
    lqr_r : LQR input weight [1/(N m)^2 relative to the torques' (N m)^-2].
    kappa : "tuned": k_j = kappa J_j omega_j [-].
    beta : "tuned": modulation depth: k_j (1 + beta) while the damper
        removes vibration energy (s_j v_j > 0), k_j (1 - beta) otherwise [-].
    slip_on : motor slip at or below which "phased" and "tuned" lock the
        rings (k_max) [-]; None: never (the energy law / "tuned" throughout).
    n_modes : elastic modes in the observer (1..n_modes).
    meas_sigma : speed measurement noise of the observer [rad/s] (default:
        the quantisation of a 2048-count encoder differenced over 1 ms,
        2 pi / (2048 T sqrt(12)) = 0.886 rad/s: the rig's sensor).
    load_sigma : intensity of the noise driving T_e and M_r [N m/sqrt(s)].
    load_tau : correlation time of T_e and M_r (first-order Gauss-Markov;
        a random walk would make their common static part, which twists the
        line without any speed, undetectable) [s].
    accel_sigma : unmodelled modal force intensity [N m/sqrt(s)].
    slew : fraction of the device's fastest change allowed per period [-].
    """

    law: str = "tuned"
    c: tuple = (2.0, 2.0)
    hysteresis: float = 0.0
    lqr_r: float = 1e-4
    kappa: float = 0.35
    beta: float = 1.0
    slip_on: float | None = None
    n_modes: int = 4
    meas_sigma: float = 0.886
    load_sigma: float = 2000.0
    load_tau: float = 0.02
    accel_sigma: float = 50.0
    slew: float = 1.0

    def __post_init__(self):
        if self.law not in LAWS:
            raise ValueError(f"law must be one of {LAWS}, not {self.law!r}")
        if self.n_modes < 1 or self.slew <= 0 or self.meas_sigma <= 0:
            raise ValueError("need n_modes >= 1, slew > 0, meas_sigma > 0")


@dataclass(frozen=True)
class FeedbackDesign:
    """The observer and law of one rig, prepared once (``design``).

    Ad, Bd : discrete state transition (nz, nz) and damper-torque input
        (nz, n_d) over one period; H : (n_s, nz) speeds from z; L : (nz, n_s)
        steady-state Kalman gain; F : (n_d, nz) LQR gain (law "lqr", else
        zeros); B_vib : (n_m, n_d) Theta_m(x_j) of the elastic modes;
        sensor_names, damper rows of the measured speeds at the dampers
        (``damper_rows``), motor row; k_min, k_max, lag_s : (n_d,) device;
        period_s; omega_sync : synchronous mechanical speed [rad/s];
        omega_vib : (n_m,) natural frequencies of the elastic modes [rad/s];
        ring_inertia : (n_d,) [kg m^2]; gains : FeedbackGains.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    H: np.ndarray
    L: np.ndarray
    F: np.ndarray
    B_vib: np.ndarray
    sensor_names: tuple
    damper_rows: tuple
    motor_row: int
    k_min: np.ndarray
    k_max: np.ndarray
    lag_s: np.ndarray
    period_s: float
    omega_sync: float
    omega_vib: np.ndarray
    ring_inertia: np.ndarray
    gains: FeedbackGains = field(default_factory=FeedbackGains)

    @property
    def n_modes(self) -> int:
        return self.B_vib.shape[0]

    def _periods_per_lag(self) -> np.ndarray:
        """T / lag per damper (inf without lag)."""
        lag = np.asarray(self.lag_s, float)
        return np.where(lag > 0, self.period_s / np.where(lag > 0, lag, 1.0), np.inf)

    @cached_property
    def decay(self) -> np.ndarray:
        """exp(-T/lag) per damper (0 without lag): the lag over one period."""
        return np.exp(-self._periods_per_lag())

    @cached_property
    def max_step(self) -> np.ndarray:
        """Largest command change per period [N m s/rad] (the slew limit):
        slew (k_max - k_min) T / lag, at most the full range."""
        full = self.k_max - self.k_min
        return np.minimum(full, self.gains.slew * full * self._periods_per_lag())

    @cached_property
    def damper_index(self) -> np.ndarray:
        """``damper_rows`` as an index array (the slips' rows of the speeds)."""
        return np.asarray(self.damper_rows, dtype=np.intp)


def _continuous(line, nm: int, load_tau: float):
    """(A, Bu, G, S) of the observer model on modes 0..nm (module docstring):
    A (nz, nz), Bu (nz, n_d) damper torques, G (nz, 2 + nm + 1) noise inputs
    (the two load random walks, then a modal force per mode), S (n_seg, nz)
    elastic segment torques."""
    n1 = nm + 1
    M = np.diag(line.M)[:n1]
    C = line.C[:n1, :n1]
    K = np.diag(line.K)[:n1]
    nz = nm + n1 + 2
    iq, iv, id_ = slice(0, nm), slice(nm, nm + n1), slice(nm + n1, nz)
    A = np.zeros((nz, nz))
    A[iq, nm + 1:nm + n1] = np.eye(nm)              # xi_m' for m >= 1
    A[iv, iv] = -C / M[:, None]
    A[iv, iq] = -np.diag(K / M)[:, 1:]
    A[iv, id_] = np.column_stack([line.b_motor[:n1], -line.b_tool[:n1]]) / M[:, None]
    A[id_, id_] = -np.eye(2) / load_tau
    Bu = np.zeros((nz, line.B_damper.shape[1]))
    Bu[iv] = line.B_damper[:n1] / M[:, None]
    G = np.zeros((nz, 2 + n1))
    G[id_, :2] = np.eye(2)
    G[iv, 2:] = np.diag(1.0 / M)
    S = np.zeros((line.S_k.shape[0], nz))
    S[:, iq] = line.S_k[:, 1:n1]
    S[:, iv] = line.S_c[:, :n1]
    return A, Bu, G, S


def _discretise(A, Bu, G, W, T):
    """Exact ZOH (Ad, Bd) and the Van Loan process covariance Qd over T."""
    nz, nu = Bu.shape
    E = np.zeros((nz + nu, nz + nu))
    E[:nz, :nz], E[:nz, nz:] = A, Bu
    Ed = linalg.expm(E * T)
    Ad, Bd = Ed[:nz, :nz], Ed[:nz, nz:]
    V = np.zeros((2 * nz, 2 * nz))
    V[:nz, :nz], V[:nz, nz:], V[nz:, nz:] = -A, G @ W @ G.T, A.T
    Vd = linalg.expm(V * T)
    Qd = Ad @ Vd[:nz, nz:]
    return Ad, Bd, 0.5 * (Qd + Qd.T)


def _sensor_rows(names, wanted) -> tuple:
    names = tuple(names)
    missing = [w for w in wanted if w not in names]
    if missing:
        raise ValueError(f"feedback needs the speeds of {missing}; drive_state has {names}")
    return tuple(names.index(w) for w in wanted)


def design(line, dampers, gains: FeedbackGains | None = None, period_s: float = 1e-3,
           omega_sync: float = 1800.0 * np.pi / 30.0) -> FeedbackDesign:
    """Observer and law for a modal ``line`` (LinearLine, kind "hybrid") and
    the rig's ``dampers`` (sequence with name, k_min, k_max, lag_s).

    ``omega_sync`` : synchronous mechanical speed [rad/s] (for the slip).
    Raises ValueError when the line has fewer modes than ``gains.n_modes``
    + 1 or lacks a speed sensor at the motor or a damper.
    """
    g = gains or FeedbackGains()
    nm = int(g.n_modes)
    if line.n < nm + 1:
        raise ValueError(f"the line has {line.n} modes; the observer needs {nm + 1}")
    A, Bu, G, S = _continuous(line, nm, g.load_tau)
    W = np.diag([g.load_sigma ** 2] * 2 + [g.accel_sigma ** 2] * (nm + 1))
    Ad, Bd, Qd = _discretise(A, Bu, G, W, period_s)
    nz = A.shape[0]
    H = np.zeros((len(line.sensor_names), nz))
    H[:, nm:2 * nm + 1] = line.C_sensor[:, :nm + 1]
    R = np.eye(H.shape[0]) * g.meas_sigma ** 2
    L = kalman_gain(Ad, H, Qd, R)
    names = tuple(d.name for d in dampers)
    F = np.zeros((len(names), nz))
    if g.law == "lqr":
        F = _lqr(Ad, Bd, S, g.lqr_r, nm)
    return FeedbackDesign(
        Ad=Ad, Bd=Bd, H=H, L=L, F=F, B_vib=np.ascontiguousarray(line.B_damper[1:nm + 1]),
        sensor_names=tuple(line.sensor_names),
        damper_rows=_sensor_rows(line.sensor_names, names),
        motor_row=_sensor_rows(line.sensor_names, ("motor",))[0],
        k_min=np.array([float(d.k_min) for d in dampers]),
        k_max=np.array([float(d.k_max) for d in dampers]),
        lag_s=np.array([float(d.lag_s) for d in dampers]),
        period_s=float(period_s), omega_sync=float(omega_sync),
        omega_vib=np.asarray(line.omega[1:nm + 1], float),
        ring_inertia=np.array([float(d.ring_inertia_kgm2) for d in dampers]), gains=g)


def kalman_gain(Ad, H, Qd, R, tol: float = 1e-12, max_iter: int = 200000):
    """Steady-state Kalman (filter-form) gain L = P H^T (H P H^T + R)^-1 of
    the prediction covariance P = Ad (P - L H P) Ad^T + Qd, by the Riccati
    recursion from P = Qd until the relative change is below ``tol``
    (robust for the badly scaled modal model where the direct DARE solver
    fails).  Raises RuntimeError when it does not converge."""
    P = Qd.copy()
    for _ in range(max_iter):
        S = H @ P @ H.T + R
        L = np.linalg.solve(S.T, H @ P.T).T
        Pn = Ad @ (P - L @ H @ P) @ Ad.T + Qd
        Pn = 0.5 * (Pn + Pn.T)
        if np.max(np.abs(Pn - P)) <= tol * np.max(np.abs(Pn)):
            return L
        P = Pn
    raise RuntimeError("the observer's Riccati recursion did not converge")


def _lqr(Ad, Bd, S, r, nm):
    """Discrete LQR gain on the elastic part (xi_1..m, xi'_1..m): cost
    |S z|^2 + r |u|^2 per period; the rigid speed and the loads are not fed
    back (zeros in F)."""
    keep = np.r_[0:nm, nm + 1:2 * nm + 1]
    a, b, s = Ad[np.ix_(keep, keep)], Bd[keep], S[:, keep]
    Q = s.T @ s + 1e-9 * np.eye(len(keep))
    Rm = r * np.eye(b.shape[1])
    P = linalg.solve_discrete_are(a, b, Q, Rm)
    Fk = np.linalg.solve(Rm + b.T @ P @ b, b.T @ P @ a)
    F = np.zeros((b.shape[1], Ad.shape[0]))
    F[:, keep] = Fk
    return F


def gains_from_rig(rig) -> FeedbackGains:
    """The rig's ``control`` keys feedback_law, feedback_kappa, feedback_beta
    over the FeedbackGains defaults."""
    from ..model.sections import CONTROL

    return FeedbackGains(law=CONTROL.get(rig.control, "feedback_law"),
                         kappa=float(CONTROL.get(rig.control, "feedback_kappa")),
                         beta=float(CONTROL.get(rig.control, "feedback_beta")))


def rig_design(rig, gains: FeedbackGains | None = None, line=None,
               period_s: float = 1e-3) -> FeedbackDesign:
    """``design`` for a Rig on its hybrid modal line (or ``line``); gains
    default to the rig's (``gains_from_rig``).  With real sensing (the rig
    file's ``sensing: {model: rig}``) the observer reads the encoder
    cross-sections only (``sensing.encoders``; the others are not measured)."""
    gains = gains or gains_from_rig(rig)
    if line is None:
        from ..model.hybrid import modal_line
        line = modal_line(rig)
    spec = getattr(rig, "sensing", None)
    if spec is not None and spec.real:
        line = measured_line(line, spec.encoders)
    w_sync = 2.0 * np.pi * float(rig.supply_hz) / float(rig.pole_pairs)
    return design(line, rig.dampers, gains, period_s, w_sync)


def measured_line(line, sensor_names):
    """The line with only the cross-sections ``sensor_names`` as its sensors
    (C_sensor rows and names; ValueError naming one it does not have)."""
    from dataclasses import replace

    names = tuple(line.sensor_names)
    missing = [n for n in sensor_names if n not in names]
    if missing:
        raise ValueError(f"the line has no sensor {missing[0]!r} (has {names})")
    rows = [names.index(n) for n in sensor_names]
    return replace(line, C_sensor=np.ascontiguousarray(line.C_sensor[rows]),
                   sensor_names=tuple(sensor_names))


@dataclass
class FeedbackState:
    """The running part of the law: the observer's prediction z [SI], the
    observer's copy of k_eff and the last command [N m s/rad], the energy
    law's switch state."""

    z: np.ndarray
    k_eff: np.ndarray
    k_cmd: np.ndarray
    on: np.ndarray

    @classmethod
    def initial(cls, d: FeedbackDesign) -> "FeedbackState":
        """At standstill, dampers off (k_eff = 0), nothing commanded yet."""
        nd = len(d.k_min)
        return cls(z=np.zeros(d.Ad.shape[0]), k_eff=np.zeros(nd),
                   k_cmd=d.k_min.copy(), on=np.zeros(nd, dtype=bool))


def realise(m_star, slip, k_min, k_max):
    """k that gives the desired torque M* with M_D = -k s, clipped:
    k = -M* s / s^2 within [k_min, k_max] (k_max when s = 0 and M* != 0
    cannot be realised anyway; k_min then)."""
    s2 = slip * slip
    k = np.where(s2 > 0, -m_star * slip / np.where(s2 > 0, s2, 1.0), 0.0)
    return np.clip(k, k_min, k_max)


def _target(d: FeedbackDesign, st: FeedbackState, zf, slip, motor_slip, k_base=None):
    """The law's unlimited k for the filtered state zf."""
    g, nm = d.gains, d.n_modes
    vel = zf[nm + 1:2 * nm + 1]                    # xi'_1..m
    if g.law == "spectral":
        if k_base is None:
            raise ValueError('law "spectral" needs k_base (the eq. 9 command)')
        removing = slip * (d.B_vib.T @ vel) > 0
        k = np.asarray(k_base, float) * np.where(removing, 1.0 + g.beta, 1.0 - g.beta)
        return np.clip(k, d.k_min, d.k_max)
    if g.law == "skyhook":
        c = np.zeros(nm)
        c[:min(2, nm)] = np.asarray(g.c, float)[:min(2, nm)]
        m_star = -(d.B_vib * (c * vel)[:, None]).sum(axis=0)
        return realise(m_star, slip, d.k_min, d.k_max)
    if g.law == "lqr":
        return realise(-d.F @ zf, slip, d.k_min, d.k_max)
    v = d.B_vib.T @ vel                            # vibratory speed at the dampers
    if g.law == "tuned":
        return _tuned(d, zf[:nm], vel, slip * v > 0, motor_slip)
    p = slip * v
    st.on = np.where(p > g.hysteresis, True, np.where(p < -g.hysteresis, False, st.on))
    k = np.where(st.on, d.k_max, d.k_min)
    if g.law == "phased" and g.slip_on is not None and motor_slip <= g.slip_on:
        k = d.k_max.copy()
    return k


def envelope_frequency(d: FeedbackDesign, xi, vel) -> np.ndarray:
    """omega_j [rad/s] per damper: the elastic modes' frequencies weighted by
    their envelope at x_j, e_mj = Theta_m(x_j)^2 (xi'_m^2 + omega_m^2 xi_m^2)
    (mode 1's frequency when nothing vibrates)."""
    e = d.B_vib ** 2 * (vel ** 2 + (d.omega_vib * xi) ** 2)[:, None]
    tot = e.sum(axis=0)
    num = (d.omega_vib[:, None] * e).sum(axis=0)
    return np.where(tot > 0, num / np.where(tot > 0, tot, 1.0), d.omega_vib[0])


def _tuned(d: FeedbackDesign, xi, vel, removing, motor_slip):
    """Law "tuned": kappa J_j omega_j (1 +- beta), + while the damper removes
    vibration energy; k_max while the motor slip is at most slip_on."""
    g = d.gains
    if g.slip_on is not None and motor_slip <= g.slip_on:
        return d.k_max.copy()
    k = g.kappa * d.ring_inertia * envelope_frequency(d, xi, vel)
    k = k * np.where(removing, 1.0 + g.beta, 1.0 - g.beta)
    return np.clip(k, d.k_min, d.k_max)


def step(d: FeedbackDesign, st: FeedbackState, speeds, ring_speeds,
         k_base=None) -> np.ndarray:
    """One control period: measure, filter, command; returns k_cmd (n_d,)
    [N m s/rad] within [k_min, k_max] and slew-limited; updates ``st``.

    speeds : (n_s,) measured cross-section speeds in ``d.sensor_names``
    order [rad/s]; ring_speeds : (n_d,) [rad/s]; k_base : (n_d,) the eq. 9
    command of this state (law "spectral" only) [N m s/rad].
    """
    y = np.asarray(speeds, float)
    rings = np.asarray(ring_speeds, float)
    zf = st.z + d.L @ (y - d.H @ st.z)
    slip = y[d.damper_index] - rings
    motor_slip = 1.0 - y[d.motor_row] / d.omega_sync
    k = _target(d, st, zf, slip, motor_slip, k_base)
    lim = d.max_step
    k = np.clip(np.clip(k, st.k_cmd - lim, st.k_cmd + lim), d.k_min, d.k_max)
    u = -st.k_eff * slip
    st.z = d.Ad @ zf + d.Bd @ u
    st.k_eff = k + (st.k_eff - k) * d.decay
    st.k_cmd = k
    return k.copy()


@dataclass
class Measured:
    """What a drive_state carries for this law (the attributes of a
    ``Sample`` it reads): t [s], sensor_names, sensor_speeds [rad/s],
    ring_speeds [rad/s] (in the dampers' order), sensor_angles [rad] (one
    per sensor name, NaN where not measured, or empty: the message's
    ``sensor_angles``; the tool's entry with an index pulse, docs/sensing.md)."""

    t: float
    sensor_names: tuple
    sensor_speeds: np.ndarray
    ring_speeds: np.ndarray
    sensor_angles: np.ndarray = field(default_factory=lambda: np.zeros(0))


class FeedbackLaw:
    """``law(sensor_names, sensor_speeds, ring_speeds) -> k`` (n_d,) [N m s/rad]:
    the design and its running state; the speeds are reordered to the
    design's sensors by name (any order and extra sensors allowed)."""

    def __init__(self, design: FeedbackDesign):
        self.design = design
        self.state = FeedbackState.initial(design)
        self._names = None
        self._rows = None

    @property
    def needs_eq9(self) -> bool:
        """True for law "spectral" (the caller passes the eq. 9 command)."""
        return self.design.gains.law == "spectral"

    def __call__(self, sensor_names, sensor_speeds, ring_speeds, k_base=None) -> np.ndarray:
        names = tuple(sensor_names)
        if names != self._names:
            self._rows = list(_sensor_rows(names, self.design.sensor_names))
            self._names = names
        y = np.asarray(sensor_speeds, float)[self._rows]
        return step(self.design, self.state, y, ring_speeds, k_base)


def estimate(d: FeedbackDesign, st: FeedbackState, speeds) -> np.ndarray:
    """The filtered state z_n|n for the measured speeds (without stepping)."""
    y = np.asarray(speeds, float)
    return st.z + d.L @ (y - d.H @ st.z)
