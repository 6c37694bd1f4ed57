"""Coupled time-domain plant: torsional line + MR dampers + motor + tool.

Equations integrated (fixed-step classical RK4, all states together, the
electromechanical coupling evaluated at every stage, i.e. the paper's
"step-by-step" coupling with a small direct integration step):

    M q'' + C q' + K q = b_motor T_e - b_tool M_r + B_damper M_D      (eqs. 5 / 8)
    M_D,j = -k_j (B_damper[:, j] . q' - Omega_j) - T_y,j(k_j) sgn(.)  (eq. 6)
    J_j Omega_j' = -M_D,j                                             (eq. 7)
    k_j' = (k_cmd,j - k_j) / lag_j                                    (actuator)

or, for a damper with ``model: bingham`` (``model.actuator``, issue 21), the
current-driven drum: M_D,j = -(k_off dOmega + T_y(I_j) tanh(dOmega/omega_s)),
L_c I_j' = V - R_c I_j with the amplifier's clipped V, its current set-point
from the commanded k and the measured slip by the ``drive`` map ("inverse":
``MRActuator.current_for``, "naive": the linear constant map), or given
directly (``advance(..., currents=)``, the virtual rig's coils).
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
(plain dense numpy, ``rhs_numpy``, the reference the tests compare against).
Both read the plant's constant data from one frozen bundle,
``_kernels.KernelParams`` (``Plant.params``).

The stepping API is public and the same for every user (``simulate``, the
plant node, the tests): ``reset()`` (standstill, t = 0), ``advance(duration,
k_command, record=None)`` (integrate with a held command, optionally writing
output rows into a ``Recording``), ``sample()`` (the outputs now, an
``io.channels.Sample`` laid out by the schema).  ``ClosedLoop`` is
``simulate``'s run, stepped one control period at a time by its caller
(``simulate`` itself, the Gymnasium environment of ``envs``).

"Off" (``k_command=None``) means k = 0 exactly, as in the paper's
uncontrolled rig: the rings are decoupled whatever the device's k_min.

Units: SI throughout (rad, rad/s, N m, N m s/rad, kg m^2, s, A, J).
"""
from __future__ import annotations

import inspect
import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from ..io.channels import Sample, Schema, Trace
from ..model.linear import LinearLine
from ..model.lines import build_line, first_elastic_hz, lump_mass
from ..model.rig import require_rig
from . import _kernels

_F64 = np.dtype(np.float64)
from .dampers import DamperBank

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
    rhs_vjp : numba function ``(x, t, theta, omega, p, xb, teb, g) -> None``
        writing the vector-Jacobian product of ``rhs`` into g[0:n_states + 2]
        (g[c] = teb dT_e/dz_c + xb . d(dx)/dz_c, z = (x, theta, omega)), used
        by the plant's adjoint (``plant.adjoint``); None: central differences.
    """

    rhs: Callable
    rhs_py: Callable
    params: np.ndarray
    n_states: int
    current_map: np.ndarray
    x0: np.ndarray
    power: Optional[Callable] = None
    power_py: Optional[Callable] = None
    rhs_vjp: Optional[Callable] = None


@dataclass(frozen=True)
class LoadModel:
    """The working tool: ``torque(omega_r, theta_r, p) -> M_r`` [N m]."""

    torque: Callable
    torque_py: Callable
    params: np.ndarray


def default_motor(rig) -> MotorModel:
    """MotorModel from ``plant.motor``: the rig's nameplate (supply, pole
    pairs) and its ``motor`` section's parameter overrides."""
    from . import motor as mm

    mp = mm.MotorParams.from_rig(rig)
    p = np.ascontiguousarray(mp.as_array(), dtype=float)
    ns = int(mm.N_STATES)
    imap = np.ascontiguousarray(mm.stator_current_map(mp), dtype=float).reshape(2, ns)
    return MotorModel(rhs=mm.motor_rhs, rhs_py=mm.motor_rhs_py, params=p,
                      n_states=ns, current_map=imap, x0=np.zeros(ns),
                      power=mm.motor_power, power_py=mm.motor_power_py,
                      rhs_vjp=mm.motor_rhs_vjp)


def default_load(rig) -> LoadModel:
    """LoadModel from ``plant.load`` (eq. 12): the rig's nameplate (Mn,
    Omega_n) and its ``load`` section."""
    from . import load as lm

    lp = lm.LoadParams.from_rig(rig)
    return LoadModel(torque=lm.retarding_torque, torque_py=lm.retarding_torque_py,
                     params=np.ascontiguousarray(lp.as_array(), dtype=float))


# ---------------------------------------------------------------------------
# Plain numpy reference right-hand side
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class PyPhysics:
    """The plain-Python physics functions the numpy reference path calls."""

    motor_rhs: Callable
    motor_power: Callable
    load_torque: Callable


def rhs_numpy(P: _kernels.KernelParams, fns: PyPhysics, t: float, y: np.ndarray,
              kcmd: np.ndarray, freeze: bool = False, thf: float = 0.0):
    """dy/dt and (T_e, M_r, M_D) of the plant, dense numpy (the reference).

    ``P`` is the plant's ``KernelParams`` bundle, ``y`` the state vector laid
    out as in ``_kernels``, ``kcmd`` (3 nd,) the held command (k [N m s/rad] |
    i_cmd [A] | on, see ``_kernels``; nd entries suffice without bingham dampers);
    returns ``(dy, aux)`` with aux = [T_e, M_r, M_D...] [N m].  ``freeze``:
    evaluate the tool-angle dependence of M_r at ``thf`` [rad] (inside a
    step split at a load jump).
    """
    n, nd, ne = P.n, P.nd, P.ne
    q = y[:n]
    v = y[n:2 * n]
    ring = y[2 * n:2 * n + nd]
    k = y[2 * n + nd:2 * n + 2 * nd]
    xe = y[2 * n + 2 * nd:2 * n + 2 * nd + ne]
    th_m, om_m = P.bm @ q, P.bm @ v
    dxe = np.zeros(ne)
    pw = np.zeros(3)
    if P.supply:
        Te = float(fns.motor_rhs(xe, t, th_m, om_m, P.pm, dxe))
        fns.motor_power(xe, t, th_m, om_m, P.pm, pw)
    else:
        Te = 0.0
    th_r, om_r = P.bt @ q, P.bt @ v
    Mr = float(fns.load_torque(om_r, thf if freeze else th_r, P.pl)) if P.loadon else 0.0
    rel = P.Bd.T @ v - ring                                  # eq. 6, dOmega_j
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(P.kmax > 0, k / np.where(P.kmax > 0, P.kmax, 1.0), 0.0)
    md = -(k * rel + P.Ty * scale * np.tanh(rel / P.eps))
    dk = np.where(P.lag > 0, (kcmd[:nd] - k) / np.where(P.lag > 0, P.lag, 1.0), 0.0)
    for d in np.nonzero(P.act == 1)[0]:      # current-driven drums (model.actuator)
        m, cur = P.mr[d], k[d]
        ty = m[1] * np.tanh(m[2] * abs(cur))
        md[d] = -kcmd[2 * nd + d] * (m[0] * rel[d] + ty * np.tanh(rel[d] / m[8]))
        ic = kcmd[nd + d]
        vo = min(max(m[4] * ic + m[6] * (ic - cur), -m[7]), m[7])
        dk[d] = (vo - m[4] * cur) / m[5]
    f = P.bm * Te - P.bt * Mr - P.C @ v - P.K @ q + P.Bd @ md
    acc = P.Minv @ f
    dy = np.concatenate([v, acc, -md / P.J, dk, dxe,
                         [Te * om_m, Mr * om_r, v @ (P.C @ v), -(md @ rel),
                          pw[0], pw[2]]])
    return dy, np.concatenate([[Te, Mr], md])


# ---------------------------------------------------------------------------
# Output rows
# ---------------------------------------------------------------------------
class Recording:
    """Preallocated output rows that ``Plant.advance`` fills as it integrates.

    Parameters
    ----------
    schema : the plant's ``Schema``.
    n_rows : capacity.
    every_steps : a row is written after every ``every_steps`` integration
        steps, counted over all advances since the Recording was made.
    """

    def __init__(self, schema: Schema, n_rows: int, every_steps: int):
        if every_steps < 1:
            raise ValueError("every_steps must be >= 1")
        self.schema = schema
        self.rows = np.zeros((int(n_rows), schema.n_columns))
        self.every_steps = int(every_steps)
        self.n = 0
        self.phase = 0          # steps integrated since the last row, mod every_steps

    def append(self, sample: Sample) -> None:
        """Add one row (e.g. the initial state)."""
        self.rows[self.n] = sample.data
        self.n += 1

    def last(self) -> Sample:
        """The newest row as a Sample (a copy)."""
        return Sample(self.schema, self.rows[self.n - 1].copy())

    def trace(self, settings: dict | None = None, energy: dict | None = None) -> Trace:
        """The rows written so far as a Trace (a copy)."""
        return Trace(self.schema, self.rows[:self.n].copy(), settings, energy)


# ---------------------------------------------------------------------------
# The stepping plant
# ---------------------------------------------------------------------------
class Plant:
    """Stateful fixed-step integrator of the coupled drive, from standstill.

    Parameters
    ----------
    rig : ``model.rig.Rig`` (None: ``line``, ``dampers``, ``motor`` and
        ``load`` given).  Everything else is keyword-only (``PLANT_OPTIONS``).
    model : "hybrid" (hybrid model in modal coordinates, eq. 8) or "fem" (eq. 5).
    n_modes, n_elements : size of the hybrid (modal) / FEM line.
    dt : integration step [s]; None: chosen from the largest eigenvalue of
        the linearised plant (RK4 stability with k = k_max) and capped at
        ``dt_max``.
    kernel : "numba" (compiled) or "numpy" (reference).
    line : a LinearLine to use instead of building one from the rig.
    motor, load : physics plugs (default: ``plant.motor`` / ``plant.load``
        with the rig's nameplate).
    supply, load_on : False switches the supply (T_e = 0, electrical states
        frozen) or the tool torque (M_r = 0) off.
    dampers : a DamperBank instead of the rig's.
    dt_max : cap of the automatic step [s].
    fem_mass : "consistent" (the FEM line as built) or "lumped" (row-sum
        lumped, diagonal mass matrix: the same total and nodal inertias, a
        2.8x larger stable step and no mass solve; see ``lines.lump_mass``).
    specialize : True: the compiled kernels are specialised to this plant's
        structure (sizes, bandwidths, spans, actuator models, switches;
        ``_kernels.structure``), about 2x faster per RK4 step on the hybrid
        line, the same results to the bit; one compilation (cached on disk)
        per structure.  The Gymnasium env uses it; False: the generic kernels.

    The motor is switched on direct on line at t = 0; all mechanical states,
    ring speeds and k_eff start at 0.  Public state: ``t``, ``dt``, ``state``
    (copy of y), ``q``, ``qdot``, ``k_command`` (held, None = off), ``schema``,
    ``params`` (the kernels' bundle).
    """

    def __init__(self, rig, *, model: str = "hybrid", n_modes=None,
                 n_elements: int = 74, dt: Optional[float] = None,
                 kernel: str = "numba", line: Optional[LinearLine] = None,
                 motor: Optional[MotorModel] = None,
                 load: Optional[LoadModel] = None, supply: bool = True,
                 load_on: bool = True, dampers: Optional[DamperBank] = None,
                 dt_max: float = DT_MAX_DEFAULT, fem_mass: str = "consistent",
                 drive: str = "inverse", specialize: bool = False):
        require_rig(rig, "Plant")
        if drive not in ("inverse", "naive"):
            raise ValueError("drive must be 'inverse' or 'naive'")
        self.drive = drive
        if kernel not in ("numba", "numpy"):
            raise ValueError("kernel must be 'numba' or 'numpy'")
        if fem_mass not in ("consistent", "lumped"):
            raise ValueError("fem_mass must be 'consistent' or 'lumped'")
        self.rig = rig
        if line is None:
            from .cache import cached_line   # the same object build_line returns
            line = cached_line(rig, model, n_modes, n_elements)
        self.line = line
        self.n_elements = int(n_elements)   # of a FEM line (the sensors' probe line)
        self.model = self.line.kind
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
        self.schema = Schema.of_line(ln, self.bank.names)
        self.params = self._kernel_params()
        self._py = PyPhysics(self.motor.rhs_py, self.motor.power_py or _kernels.no_power_py,
                             self.load.torque_py)
        self._work = np.zeros((8, max(self.ny, 2 + self.nd)))
        self._sample_work = np.zeros_like(self._work)   # sample()'s scratch
        self._fast_sample = (None, None, None)   # (params, kernels, sample_row's entry point)
        self._row = np.zeros(self.schema.n_columns)
        self._row2 = self._row.reshape(1, -1)    # the same row as rows (a view)
        self._y = np.zeros(self.ny)
        self._kcmd = np.zeros(3 * self.nd)   # k_cmd | i_cmd [A] | on (kernel docs)
        self._kcmd_k = self._kcmd[:self.nd]   # its k_cmd part (a view)
        self._nd_shape = (self.nd,)
        # the device range as floats (``_clip_fast``; the bank's arrays broadcast)
        self._kmin_list = np.broadcast_to(np.asarray(self.bank.k_min, dtype=float),
                                          (self.nd,)).tolist()
        self._kmax_list = np.broadcast_to(np.asarray(self.bank.k_max, dtype=float),
                                          (self.nd,)).tolist()
        self._bingham = self.bank.bingham
        self._any_bingham = bool(np.any(self._bingham))   # constant: decided once
        self._acts = self.bank.actuators or (None,) * self.nd
        self._off = True
        self._no_lag = None
        # (params, rows, the compiled advance's entry point for their types)
        self._fast_advance = (None, None, None)
        self.specialize = bool(specialize)
        self._shape = None
        if self.kernel == "numba":
            self._build_kernels()
        self.dt_stable = self.stable_dt()
        self._dt = float(dt) if dt is not None else min(float(dt_max), self.dt_stable)
        self.reset()

    # -- set-up ----------------------------------------------------------
    def _build_kernels(self) -> None:
        """The compiled kernels: specialised to ``params``' structure
        (``_kernels.structure``) with ``specialize``, else the generic ones."""
        self._shape = _kernels.structure(self.params) if self.specialize else None
        self._kern = _kernels.build(self.motor.rhs, self.load.torque,
                                    self.motor.power or _kernels.no_power, self._shape)

    def _kernel_params(self) -> _kernels.KernelParams:
        from .cache import cached_cholesky   # scipy.linalg.cholesky, kept on disk

        ln, n, c = self.line, self.n, np.ascontiguousarray
        M, C, K = (c(a, dtype=float) for a in (ln.M, ln.C, ln.K))
        bm, bt = c(ln.b_motor, dtype=float), c(ln.b_tool, dtype=float)
        Bd = c(ln.B_damper, dtype=float).reshape(n, self.nd)
        J, lag, Ty, kmax = self.bank.as_arrays()
        act, mr = self.bank.kernel_mr()
        return _kernels.KernelParams(
            n=n, nd=self.nd, ne=self.ne, M=M, Minv=np.linalg.inv(M),
            L=c(cached_cholesky(M)), bwM=_kernels.bandwidth(M),
            C=C, bwC=_kernels.bandwidth(C), K=K, bwK=_kernels.bandwidth(K),
            bm=bm, bt=bt, Bd=Bd, sp=_kernels.spans(bm, bt, Bd),
            J=J, lag=lag, Ty=Ty, kmax=kmax, eps=float(self.bank.omega_eps),
            act=act, mr=c(mr),
            pm=c(self.motor.params, dtype=float), pl=c(self.load.params, dtype=float),
            supply=self.supply, loadon=self.load_on,
            Cs=c(ln.C_sensor, dtype=float).reshape(-1, n),
            Sk=c(ln.S_k, dtype=float).reshape(-1, n),
            Sc=c(ln.S_c, dtype=float).reshape(-1, n),
            Imap=c(self.motor.current_map, dtype=float).reshape(2, self.ne),
            cols=self.schema.starts())

    def stable_dt(self) -> float:
        """Largest RK4 step [s] that is stable for the linearised plant.

        Uses the eigenvalues of the first-order mechanical + ring system with
        every damper at k_max (+ the yield torque's regularised slope), the
        actuator lags and a finite-difference Jacobian of the motor's
        electrical equations at standstill and at 1.2x the rig's rated
        speed (standstill only for a plant built without a rig).
        """
        P, n, nd = self.params, self.n, self.nd
        kd = self.bank.slope_max()
        Bd, Minv = P.Bd, P.Minv
        A = np.zeros((2 * n + nd, 2 * n + nd))
        A[:n, n:2 * n] = np.eye(n)
        A[n:2 * n, :n] = -Minv @ P.K
        A[n:2 * n, n:2 * n] = -Minv @ (P.C + Bd @ np.diag(kd) @ Bd.T)
        A[n:2 * n, 2 * n:] = Minv @ Bd @ np.diag(kd)
        A[2 * n:, n:2 * n] = np.diag(kd / P.J) @ Bd.T
        A[2 * n:, 2 * n:] = -np.diag(kd / P.J)
        lam = [np.max(np.abs(np.linalg.eigvals(A)))]
        if np.any(P.lag > 0):
            lam.append(np.max(1.0 / P.lag[P.lag > 0]))
        if self.supply and self.ne > 0:
            speeds = [0.0]
            if self.rig is not None:
                speeds.append(1.2 * float(self.rig.rated_speed_rad_s))
            for om in speeds:
                lam.append(np.max(np.abs(np.linalg.eigvals(self._motor_jacobian(om)))))
        return RK4_STABILITY / max(max(lam), 1e-12)

    def _motor_jacobian(self, omega: float) -> np.ndarray:
        ne, pm = self.ne, self.params.pm
        x0 = np.array(self.motor.x0, dtype=float) + 1.0
        base = np.zeros(ne)
        self.motor.rhs_py(x0, 0.0, 0.0, omega, pm, base)
        Jm = np.zeros((ne, ne))
        for i in range(ne):
            x = x0.copy()
            h = 1e-6 * max(1.0, abs(x[i]))
            x[i] += h
            d = np.zeros(ne)
            self.motor.rhs_py(x, 0.0, 0.0, omega, pm, d)
            Jm[:, i] = (d - base) / h
        return Jm

    def warm_up(self) -> None:
        """Compile the kernels now (one short advance from a copy of the
        state), so the first real step does not pay for the JIT."""
        y, kcmd, off, steps, t_base = (self._y.copy(), self._kcmd.copy(), self._off,
                                       self._steps, self._t_base)
        self.advance(self._dt, None)
        self.sample()
        self._y[:], self._kcmd[:], self._off = y, kcmd, off
        self._steps, self._t_base = steps, t_base

    # -- state -------------------------------------------------------------
    def reset(self) -> None:
        """Back to standstill at t = 0 (motor about to be switched on), off."""
        self._y[:] = 0.0
        ie = 2 * self.n + 2 * self.nd
        self._y[ie:ie + self.ne] = self.motor.x0
        self._kcmd[:] = 0.0
        self._off = True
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
    def k_command(self) -> np.ndarray | None:
        """The held command [N m s/rad] (clipped), None while "off" (k = 0)."""
        return None if self._off else self._kcmd[:self.nd].copy()

    @property
    def coil_currents(self) -> np.ndarray:
        """(n_dampers,) coil current [A] of each bingham damper (0 for viscous)."""
        ik = 2 * self.n + self.nd
        return np.where(self._bingham, self._y[ik:ik + self.nd], 0.0)

    @property
    def current_setpoints(self) -> np.ndarray:
        """(n_dampers,) held coil-current set-points [A] (0 for viscous)."""
        return self._kcmd[self.nd:2 * self.nd].copy()

    def slip(self) -> np.ndarray:
        """(n_dampers,) shaft minus ring speed at each damper now [rad/s]."""
        n, nd = self.n, self.nd
        return self.params.Bd.T @ self._y[n:2 * n] - self._y[2 * n:2 * n + nd]

    # -- stepping ------------------------------------------------------------
    def command(self, k_command, currents=None) -> None:
        """Hold ``k_command`` (n_dampers,) [N m s/rad], clipped to [k_min,
        k_max]; None means "off", k = 0 exactly.  The effective k follows
        through the lag (at once for dampers without lag).  A bingham damper
        gets the coil-current set-point of ``currents`` (n_dampers,) [A] if
        given, else the ``drive`` map's current of its k at the slip now,
        held until the next command; "off" disengages it (no torque)."""
        nd = self.nd
        if k_command is None:
            self._kcmd[:] = 0.0
            self._off = True
        else:
            if not self._clip_fast(k_command):
                self.bank.clip(k_command, out=self._kcmd_k)
            self._off = False
            if self._any_bingham:
                self._command_currents(currents)
        no_lag = self._no_lag
        if no_lag is None:   # the dampers' lags are constant: decided once
            no_lag = self._no_lag = (self.params.lag <= 0) & ~self._bingham
            self._any_no_lag = bool(np.any(no_lag))
        if self._any_no_lag:
            ik = 2 * self.n + self.nd
            self._y[ik:ik + self.nd][no_lag] = self._kcmd[:nd][no_lag]

    def _clip_fast(self, k_command) -> bool:
        """``bank.clip(k_command, out=...)`` in plain floats for a (nd,)
        float64 array whose entries all lie strictly inside or strictly
        outside the device range (there max/min are unambiguous, so the
        held command is numpy's to the bit); False (nothing written) for
        anything else: another type or shape, NaN, a value equal to a bound
        (numpy's handling of signed zeros stays numpy's).  The per-call
        cost of the two ufuncs was ~3 us of a ~100 us env step."""
        # ``dtype is``: numpy's native float64 dtype is one object; any other
        # float64 (byte-swapped) takes numpy's path (``!= np.float64`` was 1 us)
        if type(k_command) is not np.ndarray or k_command.dtype is not _F64 \
                or k_command.shape != self._nd_shape:
            return False
        out = []
        for v, lo, hi in zip(k_command.tolist(), self._kmin_list, self._kmax_list):
            if lo < v < hi:
                out.append(v)
            elif v < lo:
                out.append(lo)
            elif v > hi:
                out.append(hi)
            else:                 # NaN or on a bound
                return False
        if len(out) == 2:         # the rigs' two dampers: item by item, 3x faster
            kc = self._kcmd       # than a slice assigned from a list
            kc[0], kc[1] = out
        else:
            self._kcmd_k[:] = out
        return True

    def _command_currents(self, currents) -> None:
        nd = self.nd
        slip = None if currents is not None else self.slip()
        for d, a in enumerate(self._acts):
            if a is None:
                continue
            if currents is not None:
                i = min(max(float(currents[d]), 0.0), a.i_max)
            elif self.drive == "inverse":
                i = float(a.current_for(self._kcmd[d], slip[d]))
            else:
                i = float(a.naive_current(self._kcmd[d]))
            self._kcmd[nd + d] = i
            self._kcmd[2 * nd + d] = 1.0

    def advance(self, duration_s: float, k_command=None,
                record: Optional[Recording] = None, currents=None) -> None:
        """Integrate ``duration_s`` [s] (round(duration_s / dt) steps) with
        ``k_command`` held (see ``command``; None = off; ``currents``: the
        bingham dampers' coil set-points [A] instead of the drive map's).

        record : a Recording receiving a row after every
            ``record.every_steps`` steps of this advance.
        """
        nsteps = int(round(duration_s / self._dt))
        self.command(k_command, currents)
        self._integrate(nsteps, record)

    def _integrate(self, nsteps: int, record: Optional[Recording]) -> None:
        if nsteps <= 0:
            return
        if record is None:
            rows, every, phase, start = self._row2, 0, 0, 0
        else:
            rows, every, phase, start = (record.rows, record.every_steps, record.phase,
                                         record.n)
            if start + (phase + nsteps) // every > rows.shape[0]:
                raise ValueError("the Recording is full")
        if self.kernel == "numba":
            args = (self._y, float(self._t_base), int(self._steps), float(self._dt),
                    int(nsteps), rows, int(every), int(phase), int(start), self._kcmd,
                    self.params, self._work)
            # the compiled advance called through its entry point (no type
            # resolution per call, _kernels.entry_point): for this plant's
            # params and C-contiguous float64 rows, the types it compiled for
            held, held_rows, run = self._fast_advance
            if held is not self.params or held_rows is not rows:
                if held is not self.params and self._shape is not None \
                        and _kernels.structure(self.params) != self._shape:
                    self._build_kernels()     # params of another structure
                    args = args[:10] + (self.params, self._work)
                run = _kernels.entry_point(self._kern.advance, args)
                ok = rows.dtype == np.float64 and rows.flags.c_contiguous and rows.ndim == 2
                self._fast_advance = (self.params, rows, run) if ok else (None, None, None)
            nr = run(*args)
        else:
            nr = self._advance_numpy(nsteps, rows, every, phase, start)
        self._steps += nsteps
        if record is not None:
            record.n += nr
            record.phase = (phase + nsteps) % every

    def sample(self) -> Sample:
        """The plant's outputs now, laid out by ``self.schema``."""
        row = np.empty(self.schema.n_columns)
        if self.kernel == "numba":
            # a zeroed scratch of the work's shape, kept (no allocation per sample),
            # and the compiled code called through its entry point, as ``advance``
            w = self._sample_work
            w.fill(0.0)
            args = (float(self.t), self._y, row, self._kcmd, self.params, w)
            held, kern, run = self._fast_sample
            if held is not self.params or kern is not self._kern:
                run = _kernels.entry_point(self._kern.sample_row, args)
                self._fast_sample = (self.params, self._kern, run)
            run(*args)
        else:
            self._row_numpy(self.t, row)
        return Sample(self.schema, row)

    # -- the numpy reference path --------------------------------------------
    def _load_switch_numpy(self, y, dt):
        """Plain version of ``_kernels``' load_switch (same algorithm)."""
        P = self.params
        n = self.n
        th0 = float(P.bt @ y[:n])
        om0 = float(P.bt @ y[n:2 * n])
        th1 = th0 + om0 * dt
        if om0 <= 0.0:
            return -1.0, th0, th0, th1
        rt, pl = self._py.load_torque, P.pl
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
        P, f, kc = self.params, self._py, self._kcmd
        k1, _ = rhs_numpy(P, f, t, y, kc, freeze, thf)
        k2, _ = rhs_numpy(P, f, t + h / 2, y + h / 2 * k1, kc, freeze, thf)
        k3, _ = rhs_numpy(P, f, t + h / 2, y + h / 2 * k2, kc, freeze, thf)
        k4, _ = rhs_numpy(P, f, t + h, y + h * k3, kc, freeze, thf)
        y += h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    def _advance_numpy(self, nsteps, rows, every, phase, start) -> int:
        y = self._y
        h = self._dt
        tb, s0 = self._t_base, self._steps
        nr = 0
        for s in range(nsteps):
            t = tb + (s0 + s) * h
            frac = -1.0
            if self.load_on:
                frac, th0, ts, th1 = self._load_switch_numpy(y, h)
            if frac < 0.0:
                self._step_numpy(y, t, h)
            else:
                h1 = frac * h
                if h1 > 0.0:
                    self._step_numpy(y, t, h1, True, 0.5 * (th0 + ts))
                if h - h1 > 0.0:
                    self._step_numpy(y, t + h1, h - h1, True, 0.5 * (ts + th1))
            if every > 0 and (phase + s + 1) % every == 0:
                self._row_numpy(tb + (s0 + s + 1) * h, rows[start + nr])
                nr += 1
        return nr

    def _row_numpy(self, t: float, row: np.ndarray) -> None:
        """One output row (the schema's layout) at the current state, numpy."""
        P, n, nd, sc = self.params, self.n, self.nd, self.schema
        y = self._y
        aux = rhs_numpy(P, self._py, t, y, self._kcmd)[1]
        ie = 2 * n + 2 * nd
        row[sc.columns("t")] = t
        row[sc.columns("sensor_speeds")] = P.Cs @ y[n:2 * n]
        row[sc.columns("ring_speeds")] = y[2 * n:2 * n + nd]
        row[sc.columns("segment_torques")] = P.Sk @ y[:n] + P.Sc @ y[n:2 * n]
        row[sc.columns("motor_torque")] = aux[0]
        row[sc.columns("motor_currents")] = P.Imap @ y[ie:ie + self.ne]
        row[sc.columns("retarding_torque")] = aux[1]
        row[sc.columns("damper_torques")] = aux[2:2 + nd]
        keff = y[2 * n + nd:2 * n + 2 * nd].copy()
        if self._bingham.any():
            slip = P.Bd.T @ y[n:2 * n] - y[2 * n:2 * n + nd]
            for d, a in enumerate(self._acts):
                if a is not None:
                    keff[d] = self._kcmd[2 * nd + d] * float(a.k_equivalent(keff[d], slip[d]))
        row[sc.columns("k_effective")] = keff
        row[sc.columns("k_command")] = self._kcmd[:nd]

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
        P, n, nd = self.params, self.n, self.nd
        y = self._y
        q, v, ring = y[:n], y[n:2 * n], y[2 * n:2 * n + nd]
        kin = 0.5 * v @ P.M @ v + 0.5 * float(P.J @ ring ** 2)
        pot = 0.5 * q @ P.K @ q
        w = y[-6:]
        ie = 2 * n + 2 * nd
        pw = np.zeros(3)
        self._py.motor_power(y[ie:ie + self.ne].copy(), self.t, float(P.bm @ q),
                             float(P.bm @ v), P.pm, pw)
        return {"kinetic": float(kin), "potential": float(pot),
                "stored": float(kin + pot), "motor_work": float(w[0]),
                "load_work": float(w[1]), "passive_dissipated": float(w[2]),
                "damper_dissipated": float(w[3]),
                "electrical_input": float(w[4]), "electrical_losses": float(w[5]),
                "electrical_stored": float(pw[1])}

    def rhs(self, t: float, y: np.ndarray, k_command=None) -> np.ndarray:
        """dy/dt of the full state (numpy reference; for solve_ivp, tests)."""
        kc = np.zeros(3 * self.nd)
        if k_command is not None:
            kc[:self.nd] = self.bank.clip(k_command)
        return rhs_numpy(self.params, self._py, t, np.asarray(y, dtype=float), kc)[0]


# ---------------------------------------------------------------------------
# Batch run
# ---------------------------------------------------------------------------
def simulate(rig, *, duration_s: float = 2.0, controller=None,
             control_period_s: float = 1e-3, output_rate_hz: float = 2000.0,
             model: str = "hybrid", n_modes=None, n_elements: int = 74,
             dt: Optional[float] = None, kernel: str = "numba",
             quasi_static_cutoff_hz: Optional[float] = None,
             plant: Optional[Plant] = None, measured: bool = False, **plant_kw) -> Trace:
    """Start-up from standstill plus steady operation; returns the histories.

    Parameters
    ----------
    rig : Rig (None: ``plant`` given, or the ``Plant`` keywords that replace it).
    duration_s : simulated time [s].
    controller : None ("off": k = 0 exactly, rings decoupled, as the paper's
        uncontrolled rig) or ``callable(Sample) -> k_command``
        (n_dampers,) [N m s/rad], called every ``control_period_s`` starting
        at t = 0 with the plant's outputs at that instant; its command is
        held (clipped to the device range) until the next call.  Returning
        None means "off".
    output_rate_hz : recording rate [Hz]; rows at t = i / output_rate_hz,
        i = 0 .. duration * rate.
    model, n_modes, n_elements, dt, kernel : see ``Plant``.
    quasi_static_cutoff_hz : low-pass cut-off defining the quasi-static
        torque [Hz], stored in the trace's settings; None: a quarter of the
        first elastic natural frequency.
    plant : an already built (fresh) Plant to use instead of building one.
    measured : return the states the controller saw, one per control
        instant and the final one, as the rig's instruments read them
        (``ClosedLoop.measured_trace``; a rig with real sensing only; with
        ``controller`` None the uncontrolled run read every control
        period): what the graph records.
    plant_kw : further ``Plant`` keywords (``PLANT_OPTIONS``; checked by
        ``check_options``: an unknown one raises TypeError naming it; with
        ``plant`` given none is allowed, as they would be ignored).

    Returns
    -------
    Trace with ``settings`` (model, step, rates, mode, quasi-static cut-off)
    and ``energy`` (the plant's bookkeeping at the end).  With a rig of real
    sensing (``rig.sensing``, ``plant.sensing``) the controller sees the
    measured states and the Trace is still the plant's exact outputs (the
    paper's measure is taken from them).
    """
    check_options(plant_kw, set() if plant is not None else PLANT_ONLY_OPTIONS,
                  "simulate" if plant is None else "simulate with a built plant")
    if plant is None:
        plant = Plant(rig, model=model, n_modes=n_modes, n_elements=n_elements,
                      dt=None, kernel=kernel, **plant_kw)
    run = ClosedLoop(plant, duration_s=duration_s, control_period_s=control_period_s,
                     output_rate_hz=output_rate_hz, dt=dt,
                     controlled=controller is not None or measured)
    if controller is None and not measured:
        run.run_off()
    else:               # off with ``measured``: k = 0 held period by period, read
        while not run.done:
            seen = run.observe()
            run.step(None if controller is None else controller(seen))
    if measured:
        if run.sensors is not None:
            run.observe()     # the final state, which the graph publishes too
        return run.measured_trace(quasi_static_cutoff_hz)
    return run.trace(quasi_static_cutoff_hz)


class ClosedLoop:
    """The loop of ``simulate``, one control period per ``step``: a start-up
    run from standstill that a caller drives (``envs.rig``: a Gymnasium
    environment; ``simulate``: a controller callable).  ``simulate`` *is*
    this loop, so stepping it with a law's commands gives its Trace to the
    bit (``tests/core/test_gym_env.py``).

    Parameters
    ----------
    plant : a Plant at standstill (fresh or ``reset()``); its ``dt`` is set.
    duration_s : simulated time [s]; control_period_s : period of the
        commands [s] (only with ``controlled``); output_rate_hz : rate of the
        recorded rows [Hz]; dt : integration step [s] (None: the largest
        step <= ``plant.dt`` dividing the output and control periods).
    controlled : False: the uncontrolled run (``run_off``: k = 0 exactly).

    Real sensing (the rig file's ``sensing: {model: rig}``, ``plant.
    sensing``): ``observe()`` is the instruments' reading of the state
    (``sensors.measure``, one per control instant, kept for
    ``measured_trace``) and a current-driven damper's set-point comes from
    the k and the *measured* slip (``sensing.rig_set_points``: the driver's
    map; the plant's ``drive="naive"``: the constant map), as in the graph; ``trace()`` stays the plant's exact outputs.

    Use: ``observe()`` (the Sample the controller sees now, at a control
    instant), ``step(k_command)`` (hold it one control period, or what is
    left of the run; None = off), ``done``, ``trace()`` (the rows so far),
    ``recording`` (the rows as they are written).
    """

    def __init__(self, plant: "Plant", *, duration_s: float, control_period_s: float = 1e-3,
                 output_rate_hz: float = 2000.0, dt: Optional[float] = None,
                 controlled: bool = True):
        out_period = 1.0 / float(output_rate_hz)
        base = out_period
        if controlled:
            base = math.gcd(int(round(out_period * 1e9)),
                            int(round(control_period_s * 1e9))) * 1e-9
            if base < 1e-6:
                raise ValueError("output and control periods must be commensurate "
                                 "(common multiple of at least 1 us)")
        if dt is None:
            dt = base / math.ceil(base / plant.dt - 1e-9)
        plant.dt = float(dt)
        self.rec_every = int(round(out_period / plant.dt))
        if abs(self.rec_every * plant.dt - out_period) > 1e-9 * out_period + 1e-15:
            raise ValueError("dt must divide the output period")
        self.ctrl_every = 0
        if controlled:
            self.ctrl_every = int(round(control_period_s / plant.dt))
            if self.ctrl_every < 1 or abs(self.ctrl_every * plant.dt - control_period_s) > 1e-9:
                raise ValueError("dt must divide the control period")
        self.plant = plant
        self.duration_s = float(duration_s)
        self.output_rate_hz = float(output_rate_hz)
        self.control_period_s = float(control_period_s) if controlled else None
        n_out = int(round(duration_s / out_period))
        self.total_steps = n_out * self.rec_every
        self.steps = 0
        self.recording = Recording(plant.schema, n_out + 1, self.rec_every)
        self._kcol = plant.schema.columns("k_command")
        self.sensors = None
        self._measured: list = []
        self._seen = None
        spec = getattr(getattr(plant, "rig", None), "sensing", None)
        if controlled and spec is not None and (spec.real or spec.tool_index):
            from .sensing import Sensors
            self.sensors = Sensors.of(plant, control_period_s)
        plant.command(None)
        self.recording.append(plant.sample())

    @property
    def done(self) -> bool:
        """True when the run's ``duration_s`` is integrated."""
        return self.steps >= self.total_steps

    def observe(self) -> Sample:
        """The plant's outputs at this control instant, as ``simulate``'s
        controller gets them (the held command in ``k_command``)."""
        plant = self.plant
        if self.sensors is not None:
            s = self._seen = self.sensors.measure(plant)
            self._measured.append(s.data.copy())
            return s
        if self.ctrl_every % self.rec_every == 0:
            # control instants are output instants: the controller sees
            # the row just recorded (bit-identical to plant.sample())
            s = self.recording.last()
            held = plant.k_command
            s.data[self._kcol] = 0.0 if held is None else held
            return s
        return plant.sample()

    def step(self, k_command, periods: int = 1) -> None:
        """Hold ``k_command`` (n_dampers,) [N m s/rad] (clipped to the device
        range; None = off) for ``periods`` control periods (one advance), or
        the rest of the run."""
        if not self.ctrl_every:
            raise ValueError("an uncontrolled ClosedLoop has no steps: use run_off()")
        nst = min(periods * self.ctrl_every, self.total_steps - self.steps)
        if nst <= 0:
            raise ValueError("the run is done")
        currents = None
        if (self.sensors is not None and self.sensors.real and self.sensors.coils
                and k_command is not None
                and self._seen is not None):
            from .sensing import rig_set_points
            currents = rig_set_points(self.plant.rig, k_command, self._seen,
                                      naive=self.plant.drive == "naive")
        # = plant.advance(nst * dt, ...) (its round(nst dt / dt) is nst), without
        # the round trip through a duration
        self.plant.command(k_command, currents)
        self.plant._integrate(nst, self.recording)
        self.steps += nst

    def run_off(self) -> None:
        """The uncontrolled run (k = 0 exactly) to its end, in one advance."""
        self.plant.advance((self.total_steps - self.steps) * self.plant.dt, None,
                           record=self.recording)
        self.steps = self.total_steps

    def measured_trace(self, quasi_static_cutoff_hz: Optional[float] = None) -> Trace:
        """The states the controller saw (one per ``observe``), as the
        instruments read them, with ``trace``'s settings (``sensing`` added);
        ValueError without real sensing."""
        if self.sensors is None:
            raise ValueError("no measured states: the rig's sensing is ideal (or the run "
                             "is uncontrolled)")
        tr = self.trace(quasi_static_cutoff_hz)
        settings = dict(tr.settings, sensing="rig",
                        output_rate_hz=1.0 / self.control_period_s)
        rows = np.asarray(self._measured).reshape(-1, self.sensors.schema.n_columns)
        return Trace(self.sensors.schema, rows, settings, tr.energy)

    def trace(self, quasi_static_cutoff_hz: Optional[float] = None) -> Trace:
        """The rows recorded so far as a Trace with ``simulate``'s settings
        and the plant's energy bookkeeping; ``quasi_static_cutoff_hz``
        [Hz] None: a quarter of the line's first elastic natural frequency."""
        plant = self.plant
        fc = quasi_static_cutoff_hz
        if fc is None:
            fc = 0.25 * first_elastic_hz(plant.line)
        controlled = bool(self.ctrl_every)
        settings = {"model": plant.model, "kernel": plant.kernel, "n": plant.n,
                    "fem_mass": plant.fem_mass,
                    "dt_s": plant.dt, "dt_stable_s": plant.dt_stable,
                    "duration_s": self.duration_s, "output_rate_hz": self.output_rate_hz,
                    "control_period_s": self.control_period_s if controlled else None,
                    "mode": "controlled" if controlled else "off",
                    "quasi_static_cutoff_hz": float(fc)}
        return self.recording.trace(settings, plant.energy())


# ---------------------------------------------------------------------------
# The keyword options, checked in one place
# ---------------------------------------------------------------------------
def _keyword_only(fn) -> frozenset:
    return frozenset(p.name for p in inspect.signature(fn).parameters.values()
                     if p.kind is inspect.Parameter.KEYWORD_ONLY)


#: the keyword options of ``Plant``
PLANT_OPTIONS = _keyword_only(Plant.__init__)
#: ``Plant`` options that ``simulate`` forwards through ``**plant_kw`` (the
#: others it takes itself)
PLANT_ONLY_OPTIONS = PLANT_OPTIONS - _keyword_only(simulate)
#: every keyword ``simulate`` accepts (its own and the forwarded ones)
SIMULATE_OPTIONS = _keyword_only(simulate) | PLANT_OPTIONS


def check_options(options, allowed, where: str) -> None:
    """The one check of the keyword options forwarded to ``simulate`` /
    ``Plant`` (through ``closed_loop.run_mode`` and ``compare``): an option
    not in ``allowed`` raises TypeError naming it and the valid ones, at the
    entry, before anything is built or run (python-control's
    ``NonlinearIOSystem`` style)."""
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise TypeError(f"{where}: unknown keyword option(s) {', '.join(map(repr, unknown))}; "
                        f"valid: {', '.join(sorted(allowed)) or 'none'}")
