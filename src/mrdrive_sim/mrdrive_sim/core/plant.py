"""Coupled time-domain plant: torsional line + MR dampers + motor + tool.

Equations integrated (fixed-step classical RK4, all states together, the
electromechanical coupling evaluated at every stage, i.e. the paper's
"step-by-step" coupling with a small direct integration step):

    M q'' + C q' + K q = b_motor T_e - b_tool M_r + B_damper M_D      (eqs. 5 / 8)
    M_D,j = -k_j (B_damper[:, j] . q' - Omega_j) - T_y,j(k_j) sgn(.)  (eq. 6)
    J_j Omega_j' = -M_D,j                                             (eq. 7)
    k_j' = (k_cmd,j - k_j) / lag_j                                    (actuator)
    x_e' = f_motor(x_e, t, theta_m, omega_m),  T_e = eq. 11           (motor)
    M_r = eq. 12 (tool speed and phase angle)                         (load)

with theta_m = b_motor . q, omega_m = b_motor . q', and the same with
b_tool for the tool.  ``q`` are modal coordinates (hybrid model, eq. 8:
the damper terms B k B^T couple the modes) or nodal angles (FEM model,
eq. 5: the dampers enter as the control part of the damping matrix).  The
MR-damper contribution is kept outside ``LinearLine.C`` and evaluated
every stage, so k_j(t) may change at every step.

Two interchangeable kernels integrate the same equations: ``"numba"``
(compiled, banded matrix algebra, see ``_kernels.py``) and ``"numpy"``
(plain dense numpy, the reference the tests compare against).

"Off" (``k_command=None``) means k = 0 exactly, as in the paper's
uncontrolled rig: the rings are decoupled whatever the device's k_min.

Units: SI throughout (rad, rad/s, N m, N m s/rad, kg m^2, s, A, J).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Optional

import numpy as np

from . import _kernels
from .dampers import DamperBank
from .linear import LinearLine

#: default upper limit of the integration step [s] (accuracy of the
#: 50/60 Hz electrical and the <= 300 Hz mechanical content)
DT_MAX_DEFAULT = 1e-4
#: RK4 stability: |lambda| dt kept below this (stability boundary ~2.8)
RK4_STABILITY = 2.0


# ---------------------------------------------------------------------------
# Physics plugs (default: the project's motor.py / load.py)
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class MotorModel:
    """The electrical part of the plant.

    Attributes
    ----------
    rhs : numba function ``(x, t, theta_mech, omega_mech, p, dx) -> T_e``.
    rhs_py : the plain-Python reference with the same signature.
    params : (n_p,) parameter array passed as ``p``.
    n_states : number of electrical states.
    current_map : (2, n_states) stator currents [i_alpha, i_beta] = map @ x [A].
    x0 : (n_states,) initial electrical state (switch-on: zeros).
    power : numba function ``(x, t, theta, omega, p, out) -> None`` writing
        electrical input power [W], stored (magnetic) energy [J] and loss
        power [W] into out[0:3]; None: not available (zeros).
    power_py : its plain-Python reference.
    """

    rhs: Callable
    rhs_py: Callable
    params: np.ndarray
    n_states: int
    current_map: np.ndarray
    x0: np.ndarray
    power: Optional[Callable] = None
    power_py: Optional[Callable] = None


@dataclass(frozen=True)
class LoadModel:
    """The working tool: ``torque(omega_r, theta_r, p) -> M_r`` [N m]."""

    torque: Callable
    torque_py: Callable
    params: np.ndarray


def default_motor(rig) -> MotorModel:
    """MotorModel from ``core.motor`` with the rig's parameter overrides."""
    from . import motor as mm

    mp = mm.MotorParams.from_dict(dict(getattr(rig, "motor", {}) or {}))
    p = np.ascontiguousarray(mp.as_array(), dtype=float)
    ns = int(mm.N_STATES)
    imap = _motor_current_map(mm, mp, ns)
    return MotorModel(rhs=mm.motor_rhs, rhs_py=mm.motor_rhs_py, params=p,
                      n_states=ns, current_map=imap, x0=np.zeros(ns),
                      power=getattr(mm, "motor_power", None),
                      power_py=getattr(mm, "motor_power_py", None))


def _motor_current_map(mm, mp, ns) -> np.ndarray:
    """Linear map from the motor state to the stator (alpha, beta) currents."""
    if hasattr(mm, "stator_current_map"):
        return np.ascontiguousarray(mm.stator_current_map(mp), dtype=float).reshape(2, ns)
    imap = np.zeros((2, ns))
    imap[0, 0] = 1.0  # assumed: states are currents, stator alpha, beta first
    imap[1, 1] = 1.0
    return imap


def default_load(rig) -> LoadModel:
    """LoadModel from ``core.load`` (eq. 12) with the rig's overrides."""
    from . import load as lm

    lp = lm.LoadParams.from_dict(dict(getattr(rig, "load", {}) or {}))
    return LoadModel(torque=lm.retarding_torque, torque_py=lm.retarding_torque_py,
                     params=np.ascontiguousarray(lp.as_array(), dtype=float))


def lump_mass(line: LinearLine) -> LinearLine:
    """The line with its mass matrix row-sum lumped (diagonal) [kg m^2].

    Keeps the total inertia, the rigid-body mode and every input/output
    map; for the FEM line it lowers the highest element frequencies (3.0e5
    -> 2.1e5 rad/s for the nominal rig) while f1..f3 move by < 0.01 %.
    """
    return replace(line, M=np.diag(np.asarray(line.M, dtype=float).sum(axis=1)))


def build_line(rig, model: str = "modal", n_modes=None, n_elements: int = 74) -> LinearLine:
    """The rig's LinearLine in the hybrid-modal or the FEM form."""
    if model == "modal":
        from . import hybrid
        return hybrid.modal_line(rig, n_modes=n_modes)
    if model == "fem":
        from . import fem
        return fem.fem_line(rig, n_elements=n_elements)
    raise ValueError(f"model must be 'modal' or 'fem', not {model!r}")


# ---------------------------------------------------------------------------
# Samples and results
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class DriveSample:
    """Instantaneous outputs of the plant (what the rig's sensors would see).

    Speeds in rad/s, torques in N m, currents in A, k in N m s/rad.
    """

    t: float
    sensor_names: tuple
    sensor_speeds: np.ndarray
    ring_speeds: np.ndarray
    segment_names: tuple
    segment_torques: np.ndarray
    motor_torque: float
    motor_currents: np.ndarray
    retarding_torque: float
    damper_torques: np.ndarray
    k_effective: np.ndarray
    k_command: np.ndarray


def _butter_lowpass_filtfilt(x: np.ndarray, fs: float, fc: float) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth low-pass along axis 0.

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


@dataclass(frozen=True)
class SimResult:
    """Recorded time histories of one run (rows = samples at ``t`` [s]).

    Arrays are (n_samples,) or (n_samples, n_channels); the channel names
    are in ``sensor_names``, ``damper_names``, ``segment_names``.
    ``quasi_static_cutoff_hz`` is the cut-off of the zero-phase low-pass
    that defines the quasi-static torque (see ``quasi_static``).
    """

    t: np.ndarray
    sensor_names: tuple
    sensor_speeds: np.ndarray
    damper_names: tuple
    ring_speeds: np.ndarray
    segment_names: tuple
    segment_torques: np.ndarray
    motor_torque: np.ndarray
    motor_currents: np.ndarray
    retarding_torque: np.ndarray
    damper_torques: np.ndarray
    k_effective: np.ndarray
    k_command: np.ndarray
    quasi_static_cutoff_hz: float
    settings: dict = field(default_factory=dict)
    energy: dict = field(default_factory=dict)

    def quasi_static(self, x: np.ndarray) -> np.ndarray:
        """Quasi-static part of a recorded signal (N,) or (N, m).

        Definition: zero-phase (forward-backward) 2nd-order Butterworth
        low-pass with cut-off ``quasi_static_cutoff_hz`` (default f1/4, a
        quarter of the first elastic natural frequency), i.e. the slowly
        varying load that a rigid line would transmit; what is left is the
        dynamic (vibratory) part.  Ends: odd extension at the start (from
        rest), mirror extension at the end (steady operation).
        """
        fs = 1.0 / (self.t[1] - self.t[0])
        return _butter_lowpass_filtfilt(np.asarray(x, dtype=float), fs,
                                        self.quasi_static_cutoff_hz)

    def segment_stats(self, mn: float) -> dict:
        """Per named segment: peak |T|/Mn, RMS(T)/Mn and RMS(T - T_qs)/Mn.

        RMS values over the whole recorded run; ``mn`` the rated torque [N m].
        """
        T = self.segment_torques
        dyn = T - self.quasi_static(T)
        out = {}
        for i, name in enumerate(self.segment_names):
            out[name] = {
                "peak_over_mn": float(np.max(np.abs(T[:, i])) / mn),
                "rms_over_mn": float(np.sqrt(np.mean(T[:, i] ** 2)) / mn),
                "rms_dynamic_over_mn": float(np.sqrt(np.mean(dyn[:, i] ** 2)) / mn),
            }
        return out


# ---------------------------------------------------------------------------
# Plain numpy reference right-hand side
# ---------------------------------------------------------------------------
def _rhs_numpy(P, t, y, kcmd, freeze=False, thf=0.0):
    """dy/dt and (T_e, M_r, M_D) of the plant, dense numpy (reference).

    ``P`` is a Plant (its arrays are read), ``y`` the state vector laid out
    as in ``_kernels``; returns ``(dy, aux)`` with aux = [T_e, M_r, M_D...].
    ``freeze``: evaluate the tool-angle dependence of M_r at ``thf`` [rad]
    (inside a step split at a load jump).
    """
    n, nd, ne = P.n, P.nd, P.ne
    q = y[:n]
    v = y[n:2 * n]
    ring = y[2 * n:2 * n + nd]
    k = y[2 * n + nd:2 * n + 2 * nd]
    xe = y[2 * n + 2 * nd:2 * n + 2 * nd + ne]
    line = P.line
    th_m, om_m = line.b_motor @ q, line.b_motor @ v
    dxe = np.zeros(ne)
    pw = np.zeros(3)
    if P.supply:
        Te = float(P.motor.rhs_py(xe, t, th_m, om_m, P.motor.params, dxe))
        P._power_py(xe, t, th_m, om_m, P.motor.params, pw)
    else:
        Te = 0.0
    th_r, om_r = line.b_tool @ q, line.b_tool @ v
    Mr = float(P.load.torque_py(om_r, thf if freeze else th_r, P.load.params)) \
        if P.load_on else 0.0
    rel = line.B_damper.T @ v - ring                         # eq. 6, dOmega_j
    bank = P.bank
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(bank.k_max > 0, k / np.where(bank.k_max > 0, bank.k_max, 1.0), 0.0)
    md = -(k * rel + bank.yield_torque * scale * np.tanh(rel / bank.omega_eps))
    f = line.b_motor * Te - line.b_tool * Mr - line.C @ v - line.K @ q + line.B_damper @ md
    acc = P._Minv @ f
    dk = np.where(bank.lag_s > 0, (kcmd - k) / np.where(bank.lag_s > 0, bank.lag_s, 1.0), 0.0)
    dy = np.concatenate([v, acc, -md / bank.ring_inertia, dk, dxe,
                         [Te * om_m, Mr * om_r, v @ (line.C @ v), -(md @ rel),
                          pw[0], pw[2]]])
    return dy, np.concatenate([[Te, Mr], md])


# ---------------------------------------------------------------------------
# The stepping plant
# ---------------------------------------------------------------------------
class Plant:
    """Stateful fixed-step integrator of the coupled drive, from standstill.

    Parameters
    ----------
    rig : ``rig.Rig`` or a name/path for ``rig.load_rig``.
    model : "modal" (hybrid model, eq. 8) or "fem" (eq. 5).
    n_modes, n_elements : size of the modal / FEM line.
    dt : integration step [s]; None: chosen from the largest eigenvalue of
        the linearised plant (RK4 stability with k = k_max) and capped at
        ``dt_max``.
    kernel : "numba" (compiled) or "numpy" (reference).
    line : a LinearLine to use instead of building one from the rig.
    motor, load : physics plugs (default: ``core.motor`` / ``core.load``).
    supply, load_on : False switches the supply (T_e = 0, electrical states
        frozen) or the tool torque (M_r = 0) off.
    dt_max : cap of the automatic step [s].
    fem_mass : "consistent" (the FEM line as built) or "lumped" (row-sum
        lumped, diagonal mass matrix: the same total and nodal inertias, a
        2.8x larger stable step and no mass solve; see ``lump_mass``).

    The motor is switched on direct on line at t = 0; all mechanical states,
    ring speeds and k_eff start at 0.
    """

    def __init__(self, rig=None, model: str = "modal", n_modes=None,
                 n_elements: int = 74, dt: Optional[float] = None,
                 kernel: str = "numba", line: Optional[LinearLine] = None,
                 motor: Optional[MotorModel] = None,
                 load: Optional[LoadModel] = None, supply: bool = True,
                 load_on: bool = True, dampers: Optional[DamperBank] = None,
                 dt_max: float = DT_MAX_DEFAULT, fem_mass: str = "consistent"):
        if isinstance(rig, (str, bytes)) or hasattr(rig, "__fspath__"):
            from . import rig as rigmod
            rig = rigmod.load_rig(rig)
        if kernel not in ("numba", "numpy"):
            raise ValueError("kernel must be 'numba' or 'numpy'")
        self.rig = rig
        self.model = model if line is None else line.kind
        self.line = line if line is not None else build_line(rig, model, n_modes, n_elements)
        if fem_mass not in ("consistent", "lumped"):
            raise ValueError("fem_mass must be 'consistent' or 'lumped'")
        self.fem_mass = fem_mass if self.line.kind == "fem" else None
        if self.fem_mass == "lumped":
            self.line = lump_mass(self.line)
        self.bank = dampers if dampers is not None else DamperBank.from_rig(rig)
        self.motor = motor if motor is not None else default_motor(rig)
        self.load = load if load is not None else default_load(rig)
        self.supply = bool(supply)
        self.load_on = bool(load_on)
        self.kernel = kernel
        ln = self.line
        self.n, self.nd, self.ne = ln.n, self.bank.n, int(self.motor.n_states)
        if ln.B_damper.shape != (self.n, self.nd):
            raise ValueError(f"B_damper shape {ln.B_damper.shape} does not match "
                             f"{self.nd} dampers")
        self.ny = 2 * self.n + 2 * self.nd + self.ne + 6
        self._prepare_arrays()
        self.dt_stable = self.stable_dt()
        self._dt = float(dt) if dt is not None else min(float(dt_max), self.dt_stable)
        self.reset()

    # -- set-up ----------------------------------------------------------
    def _prepare_arrays(self):
        from scipy.linalg import cholesky

        ln = self.line
        c = np.ascontiguousarray
        self._M = c(ln.M, dtype=float)
        self._C = c(ln.C, dtype=float)
        self._K = c(ln.K, dtype=float)
        self._L = c(cholesky(self._M, lower=True))
        self._bwM = _kernels.bandwidth(self._M)
        self._bwC = _kernels.bandwidth(self._C)
        self._bwK = _kernels.bandwidth(self._K)
        self._Minv = np.linalg.inv(self._M)
        self._bm = c(ln.b_motor, dtype=float)
        self._bt = c(ln.b_tool, dtype=float)
        self._Bd = c(ln.B_damper, dtype=float).reshape(self.n, self.nd)
        self._sp = _kernels.spans(self._bm, self._bt, self._Bd)
        self._Cs = c(ln.C_sensor, dtype=float).reshape(-1, self.n)
        self._Sk = c(ln.S_k, dtype=float).reshape(-1, self.n)
        self._Sc = c(ln.S_c, dtype=float).reshape(-1, self.n)
        J, lag, Ty, kmax = self.bank.as_arrays()
        self._J, self._lag, self._Ty, self._kmax = J, lag, Ty, kmax
        self._Imap = c(self.motor.current_map, dtype=float).reshape(2, self.ne)
        self._pm = c(self.motor.params, dtype=float)
        self._pl = c(self.load.params, dtype=float)
        self._power_nb = self.motor.power or _kernels.no_power
        self._power_py = self.motor.power_py or _kernels.no_power_py
        self._ncol = 1 + self._Cs.shape[0] + self.nd + self._Sk.shape[0] + 4 + 3 * self.nd
        width = max(self.ny, 2 + self.nd)
        self._work = np.zeros((8, width))
        self._y = np.zeros(self.ny)
        self._kcmd = np.zeros(self.nd)
        if self.kernel == "numba":
            self._rhs_nb, self._rec_nb, self._adv_nb, _ = _kernels.build(
                self.motor.rhs, self.load.torque, self._power_nb)

    def stable_dt(self) -> float:
        """Largest RK4 step [s] that is stable for the linearised plant.

        Uses the eigenvalues of the first-order mechanical + ring system with
        every damper at k_max (+ the yield torque's regularised slope), the
        actuator lags and a finite-difference Jacobian of the motor's
        electrical equations at standstill and at 1.2x rated speed.
        """
        n, nd = self.n, self.nd
        kd = self._kmax + self._Ty / self.bank.omega_eps
        Bd = self._Bd
        Minv = self._Minv
        A = np.zeros((2 * n + nd, 2 * n + nd))
        A[:n, n:2 * n] = np.eye(n)
        A[n:2 * n, :n] = -Minv @ self._K
        A[n:2 * n, n:2 * n] = -Minv @ (self._C + Bd @ np.diag(kd) @ Bd.T)
        A[n:2 * n, 2 * n:] = Minv @ Bd @ np.diag(kd)
        A[2 * n:, n:2 * n] = np.diag(kd / self._J) @ Bd.T
        A[2 * n:, 2 * n:] = -np.diag(kd / self._J)
        lam = [np.max(np.abs(np.linalg.eigvals(A)))]
        if np.any(self._lag > 0):
            lam.append(np.max(1.0 / self._lag[self._lag > 0]))
        if self.supply and self.ne > 0:
            w_rated = float(getattr(self.rig, "rated_speed_rad_s", 176.0) or 176.0)
            for om in (0.0, 1.2 * w_rated):
                lam.append(np.max(np.abs(np.linalg.eigvals(self._motor_jacobian(om)))))
        return RK4_STABILITY / max(max(lam), 1e-12)

    def _motor_jacobian(self, omega: float) -> np.ndarray:
        ne = self.ne
        x0 = np.array(self.motor.x0, dtype=float) + 1.0
        base = np.zeros(ne)
        self.motor.rhs_py(x0, 0.0, 0.0, omega, self._pm, base)
        Jm = np.zeros((ne, ne))
        for i in range(ne):
            x = x0.copy()
            h = 1e-6 * max(1.0, abs(x[i]))
            x[i] += h
            d = np.zeros(ne)
            self.motor.rhs_py(x, 0.0, 0.0, omega, self._pm, d)
            Jm[:, i] = (d - base) / h
        return Jm

    def reset(self) -> None:
        """Back to standstill at t = 0 (motor about to be switched on)."""
        self._y[:] = 0.0
        ie = 2 * self.n + 2 * self.nd
        self._y[ie:ie + self.ne] = self.motor.x0
        self._kcmd[:] = 0.0
        self._steps = 0
        self._t_base = 0.0

    def set_state(self, q=None, qdot=None, ring_speeds=None, k_effective=None) -> None:
        """Overwrite parts of the state (e.g. initial conditions of a test)."""
        n, nd = self.n, self.nd
        if q is not None:
            self._y[:n] = q
        if qdot is not None:
            self._y[n:2 * n] = qdot
        if ring_speeds is not None:
            self._y[2 * n:2 * n + nd] = ring_speeds
        if k_effective is not None:
            self._y[2 * n + nd:2 * n + 2 * nd] = k_effective

    # -- properties --------------------------------------------------------
    @property
    def t(self) -> float:
        """Current time [s]."""
        return self._t_base + self._steps * self._dt

    @property
    def dt(self) -> float:
        """Integration step [s] (may be changed between advances)."""
        return self._dt

    @dt.setter
    def dt(self, value: float) -> None:
        self._t_base = self.t
        self._steps = 0
        self._dt = float(value)

    @property
    def state(self) -> np.ndarray:
        """Copy of the full state vector (layout in ``_kernels``)."""
        return self._y.copy()

    @property
    def q(self) -> np.ndarray:
        return self._y[:self.n].copy()

    @property
    def qdot(self) -> np.ndarray:
        return self._y[self.n:2 * self.n].copy()

    @property
    def n_columns(self) -> int:
        return self._ncol

    # -- stepping ------------------------------------------------------------
    def _set_command(self, k_command) -> None:
        if k_command is None:
            self._kcmd[:] = 0.0                     # "off": k = 0 exactly
        else:
            self._kcmd[:] = self.bank.clip(k_command)
        no_lag = self._lag <= 0
        if np.any(no_lag):
            ik = 2 * self.n + self.nd
            self._y[ik:ik + self.nd][no_lag] = self._kcmd[no_lag]

    def advance(self, duration_s: float, k_command=None) -> None:
        """Integrate ``duration_s`` [s] with ``k_command`` held.

        ``k_command`` (n_dampers,) [N m s/rad] is clipped to [k_min, k_max];
        None means "off", k = 0.  The effective k follows through the lag.
        The number of steps is round(duration_s / dt).
        """
        nsteps = int(round(duration_s / self.dt))
        self._set_command(k_command)
        self._run(nsteps, None, 0, 0)

    def _run(self, nsteps: int, rec, rec_every: int, rec_start: int) -> int:
        if nsteps <= 0:
            return 0
        t0 = self.t
        if self.kernel == "numba":
            if rec is None:
                rec = np.zeros((1, self._ncol))
                rec_every = 0
            nr = self._adv_nb(self._y, t0, self.dt, nsteps, rec, rec_every, rec_start,
                              self.n, self.nd, self.ne, self._L, self._bwM, self._C,
                              self._bwC, self._K, self._bwK, self._bm, self._bt,
                              self._Bd, self._sp, self._J, self._lag, self._Ty, self._kmax,
                              float(self.bank.omega_eps), self._kcmd, self._pm,
                              self._pl, self.supply, self.load_on, self._Cs,
                              self._Sk, self._Sc, self._Imap, self._work)
        else:
            nr = self._run_numpy(t0, nsteps, rec, rec_every, rec_start)
        self._steps += nsteps
        return nr

    def _load_switch_py(self, y, dt):
        """Plain version of ``_kernels``' load_switch (same algorithm)."""
        n = self.n
        th0 = float(self._bt @ y[:n])
        om0 = float(self._bt @ y[n:2 * n])
        th1 = th0 + om0 * dt
        if om0 <= 0.0:
            return -1.0, th0, th0, th1
        rt, pl = self.load.torque_py, self._pl
        m0, m1 = rt(om0, th0, pl), rt(om0, th1, pl)
        if abs(m1 - m0) <= _kernels.JUMP_RTOL * max(abs(m0), abs(m1)):
            return -1.0, th0, th0, th1
        a, b = th0, th1
        for _ in range(60):
            c = 0.5 * (a + b)
            if c == a or c == b:
                break
            mc = rt(om0, c, pl)
            if abs(mc - m0) < abs(mc - m1):
                a = c
            else:
                b = c
        ts = 0.5 * (a + b)
        return (ts - th0) / (th1 - th0), th0, ts, th1

    def _step_numpy(self, y, t, h, freeze=False, thf=0.0):
        kc = self._kcmd
        k1, _ = _rhs_numpy(self, t, y, kc, freeze, thf)
        k2, _ = _rhs_numpy(self, t + h / 2, y + h / 2 * k1, kc, freeze, thf)
        k3, _ = _rhs_numpy(self, t + h / 2, y + h / 2 * k2, kc, freeze, thf)
        k4, _ = _rhs_numpy(self, t + h, y + h * k3, kc, freeze, thf)
        y += h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    def _run_numpy(self, t0, nsteps, rec, rec_every, rec_start) -> int:
        y = self._y
        h = self.dt
        nr = 0
        for s in range(nsteps):
            t = t0 + s * h
            frac = -1.0
            if self.load_on:
                frac, th0, ts, th1 = self._load_switch_py(y, h)
            if frac < 0.0:
                self._step_numpy(y, t, h)
            else:
                h1 = frac * h
                if h1 > 0.0:
                    self._step_numpy(y, t, h1, True, 0.5 * (th0 + ts))
                if h - h1 > 0.0:
                    self._step_numpy(y, t + h1, h - h1, True, 0.5 * (ts + th1))
            if rec is not None and rec_every > 0 and (s + 1) % rec_every == 0:
                rec[rec_start + nr] = self._row(t0 + (s + 1) * h)
                nr += 1
        return nr

    def _aux(self) -> np.ndarray:
        """[T_e, M_r, M_D...] at the current state."""
        if self.kernel == "numba":
            dy = np.zeros(self.ny)
            w = np.zeros_like(self._work)
            self._rhs_nb(self.t, self._y, dy, self.n, self.nd, self.ne, self._L,
                         self._bwM, self._C, self._bwC, self._K, self._bwK,
                         self._bm, self._bt, self._Bd, self._sp, self._J, self._lag,
                         self._Ty, self._kmax, float(self.bank.omega_eps),
                         self._kcmd, self._pm, self._pl, self.supply,
                         self.load_on, w[5], w[6], w[7], False, 0.0)
            return w[7][:2 + self.nd].copy()
        return _rhs_numpy(self, self.t, self._y, self._kcmd)[1]

    def _row(self, t: float) -> np.ndarray:
        """One output row (layout of ``_kernels.record``) at the current state."""
        n, nd = self.n, self.nd
        y = self._y
        aux = _rhs_numpy(self, t, y, self._kcmd)[1] if self.kernel == "numpy" else self._aux()
        ie = 2 * n + 2 * nd
        return np.concatenate([
            [t], self._Cs @ y[n:2 * n], y[2 * n:2 * n + nd],
            self._Sk @ y[:n] + self._Sc @ y[n:2 * n], [aux[0]],
            self._Imap @ y[ie:ie + self.ne], [aux[1]], aux[2:2 + nd],
            y[2 * n + nd:2 * n + 2 * nd], self._kcmd])

    def sample(self) -> DriveSample:
        """The plant's outputs at the current time."""
        return self._sample_from_row(self._row(self.t))

    def _split(self, rows: np.ndarray) -> dict:
        ns, nd, nseg = self._Cs.shape[0], self.nd, self._Sk.shape[0]
        c = 0
        out = {"t": rows[..., c]}
        c += 1
        for key, w in (("sensor_speeds", ns), ("ring_speeds", nd),
                       ("segment_torques", nseg), ("motor_torque", 1),
                       ("motor_currents", 2), ("retarding_torque", 1),
                       ("damper_torques", nd), ("k_effective", nd),
                       ("k_command", nd)):
            out[key] = rows[..., c:c + w]
            if w == 1 and key in ("motor_torque", "retarding_torque"):
                out[key] = rows[..., c]
            c += w
        return out

    def _sample_from_row(self, row: np.ndarray) -> DriveSample:
        d = self._split(row)
        ln = self.line
        return DriveSample(
            t=float(d["t"]), sensor_names=tuple(ln.sensor_names),
            sensor_speeds=d["sensor_speeds"].copy(), ring_speeds=d["ring_speeds"].copy(),
            segment_names=tuple(ln.segment_names),
            segment_torques=d["segment_torques"].copy(),
            motor_torque=float(d["motor_torque"]), motor_currents=d["motor_currents"].copy(),
            retarding_torque=float(d["retarding_torque"]),
            damper_torques=d["damper_torques"].copy(), k_effective=d["k_effective"].copy(),
            k_command=d["k_command"].copy())

    # -- energy --------------------------------------------------------------
    def energy(self) -> dict:
        """Mechanical energy bookkeeping at the current time [J].

        ``stored`` = kinetic (q'.M q'/2 + sum J Omega^2/2) + potential
        (q.K q/2); ``motor_work`` = int T_e w_m dt; ``load_work`` =
        int M_r w_r dt; ``passive_dissipated`` = int q'.C q' dt;
        ``damper_dissipated`` = int -sum M_D (w_j - Omega_j) dt.  Balance:
        motor_work - load_work = stored - stored(0) + dissipated.
        Electrical side (if the motor model provides its power terms):
        ``electrical_input`` = int p_in dt, ``electrical_losses`` = int
        p_loss dt, ``electrical_stored`` magnetic energy; balance:
        electrical_input = electrical_stored + electrical_losses + motor_work.
        """
        n, nd = self.n, self.nd
        y = self._y
        q, v, ring = y[:n], y[n:2 * n], y[2 * n:2 * n + nd]
        kin = 0.5 * v @ self._M @ v + 0.5 * float(self._J @ ring ** 2)
        pot = 0.5 * q @ self._K @ q
        w = y[-6:]
        ie = 2 * n + 2 * nd
        pw = np.zeros(3)
        self._power_py(y[ie:ie + self.ne].copy(), self.t, float(self._bm @ q),
                       float(self._bm @ v), self._pm, pw)
        return {"kinetic": float(kin), "potential": float(pot),
                "stored": float(kin + pot), "motor_work": float(w[0]),
                "load_work": float(w[1]), "passive_dissipated": float(w[2]),
                "damper_dissipated": float(w[3]),
                "electrical_input": float(w[4]), "electrical_losses": float(w[5]),
                "electrical_stored": float(pw[1])}

    def rhs(self, t: float, y: np.ndarray, k_command=None) -> np.ndarray:
        """dy/dt of the full state (numpy reference; for solve_ivp, tests)."""
        kc = np.zeros(self.nd) if k_command is None else self.bank.clip(k_command)
        return _rhs_numpy(self, t, np.asarray(y, dtype=float), kc)[0]


# ---------------------------------------------------------------------------
# Batch run
# ---------------------------------------------------------------------------
def _first_elastic_hz(line: LinearLine) -> float:
    om = np.asarray(line.omega, dtype=float)
    el = om[om > 1e-6]
    return float(el[0] / (2 * math.pi)) if el.size else float("nan")


def simulate(rig, duration_s: float = 2.0, controller=None,
             control_period_s: float = 1e-3, output_rate_hz: float = 2000.0,
             model: str = "modal", n_modes=None, n_elements: int = 74,
             dt: Optional[float] = None, kernel: str = "numba",
             quasi_static_cutoff_hz: Optional[float] = None,
             plant: Optional[Plant] = None, **plant_kw) -> SimResult:
    """Start-up from standstill plus steady operation; returns the histories.

    Parameters
    ----------
    rig : Rig or name/path.
    duration_s : simulated time [s].
    controller : None ("off": k = 0 exactly, rings decoupled, as the paper's
        uncontrolled rig) or ``callable(DriveSample) -> k_command``
        (n_dampers,) [N m s/rad], called every ``control_period_s`` starting
        at t = 0; its command is held (clipped to the device range) until
        the next call.  Returning None means "off".
    output_rate_hz : recording rate [Hz]; rows at t = i / output_rate_hz,
        i = 0 .. duration * rate.
    model, n_modes, n_elements, dt, kernel : see ``Plant``.
    quasi_static_cutoff_hz : low-pass cut-off defining the quasi-static
        torque [Hz]; None: a quarter of the first elastic natural frequency.
    plant : an already built (fresh) Plant to use instead of building one.
    """
    out_period = 1.0 / float(output_rate_hz)
    if plant is None:
        plant = Plant(rig, model=model, n_modes=n_modes, n_elements=n_elements,
                      dt=None, kernel=kernel, **plant_kw)
    base = out_period
    if controller is not None:
        base = math.gcd(int(round(out_period * 1e9)), int(round(control_period_s * 1e9))) * 1e-9
        if base < 1e-6:
            raise ValueError("output and control periods must be commensurate "
                             "(common multiple of at least 1 us)")
    if dt is None:
        dt = base / math.ceil(base / plant.dt - 1e-9)
    plant.dt = float(dt)
    rec_every = int(round(out_period / plant.dt))
    if abs(rec_every * plant.dt - out_period) > 1e-9 * out_period + 1e-15:
        raise ValueError("dt must divide the output period")
    n_out = int(round(duration_s / out_period))
    total_steps = n_out * rec_every
    rec = np.zeros((n_out + 1, plant.n_columns))
    if controller is None:
        plant._set_command(None)
        rec[0] = plant._row(plant.t)
        plant._run(total_steps, rec, rec_every, 1)
    else:
        ctrl_every = int(round(control_period_s / plant.dt))
        if ctrl_every < 1 or abs(ctrl_every * plant.dt - control_period_s) > 1e-9:
            raise ValueError("dt must divide the control period")
        chunk = int(round(base / plant.dt))
        plant._set_command(None)
        rec[0] = plant._row(plant.t)
        written = 1
        step = 0
        if ctrl_every % rec_every == 0:
            # control instants are output instants: one kernel call per
            # control period, the controller sees the row just recorded
            while step < total_steps:
                row = rec[written - 1].copy()
                row[-plant.nd:] = plant._kcmd
                plant._set_command(controller(plant._sample_from_row(row)))
                nst = min(ctrl_every, total_steps - step)
                written += plant._run(nst, rec, rec_every, written)
                step += nst
        else:
            while step < total_steps:
                if step % ctrl_every == 0:
                    plant._set_command(controller(plant.sample()))
                plant._run(chunk, None, 0, 0)
                step += chunk
                if step % rec_every == 0:
                    rec[written] = plant._row(plant.t)
                    written += 1
    d = plant._split(rec)
    fc = quasi_static_cutoff_hz
    if fc is None:
        fc = 0.25 * _first_elastic_hz(plant.line)
    ln = plant.line
    settings = {"model": plant.model, "kernel": plant.kernel, "n": plant.n,
                "fem_mass": plant.fem_mass,
                "dt_s": plant.dt, "dt_stable_s": plant.dt_stable,
                "duration_s": float(duration_s), "output_rate_hz": float(output_rate_hz),
                "control_period_s": float(control_period_s) if controller else None,
                "mode": "off" if controller is None else "controlled",
                "quasi_static_cutoff_hz": float(fc)}
    return SimResult(
        t=d["t"].copy(), sensor_names=tuple(ln.sensor_names),
        sensor_speeds=d["sensor_speeds"].copy(), damper_names=tuple(plant.bank.names),
        ring_speeds=d["ring_speeds"].copy(), segment_names=tuple(ln.segment_names),
        segment_torques=d["segment_torques"].copy(), motor_torque=d["motor_torque"].copy(),
        motor_currents=d["motor_currents"].copy(),
        retarding_torque=d["retarding_torque"].copy(),
        damper_torques=d["damper_torques"].copy(), k_effective=d["k_effective"].copy(),
        k_command=d["k_command"].copy(), quasi_static_cutoff_hz=float(fc),
        settings=settings, energy=plant.energy())
