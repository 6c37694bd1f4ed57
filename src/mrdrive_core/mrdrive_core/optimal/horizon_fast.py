"""A faster receding-horizon decision: reduced model, matrix-free measure,
real-time iteration (issue 22 item 3; docs/control.md section 9.8,
"Decision speed").

Same law as ``optimal.receding`` (the paper's measure on a sliding window,
L-BFGS-B in ln K, warm start from the previous plan shifted by one
interval), with three changes, each measured by ``bench/bench_receding.py``:

* **Matrix-free local measure** (``FastLocalMeasure``).  ``LocalMeasure``
  builds A_loc = I - F_loc as an (n, n) matrix for every new local length
  n (the first 0.25 s and the last H tau of a run: 90 of 200 decisions),
  0.16-0.31 s each for n = 650-902 on this loaded machine.  Here D = T - F T is the measure's own
  filter (``analysis.measures.butter_lowpass_filtfilt``) applied to the
  three columns, and dJ/dT = 2 c (D - F^T D) uses the exact transpose of
  that filter, written out step by step (extension, the two passes of
  ``sosfiltfilt`` with their initial states, the slice): O(n) per call,
  equal to the matrix form to round-off (tests/core/test_horizon_fast.py).
* **Reduced horizon model** (``ReducedHorizonModel``): the hybrid line in
  modal coordinates (eq. 8; M and K diagonal) truncated to the modes at or
  below ``f_max_hz`` (Galerkin truncation: the rows and columns of the kept
  modes of M, C, K and of every input / output map), the motor and the
  tool as in the plant, integrated with the largest stable RK4 step that
  divides the 2 kHz row period: 0.5 ms with the modes <= 400 Hz (5 of 11,
  26 states instead of 38), 0.25 ms with the modes <= 800 Hz (7 of 11),
  instead of 0.1 ms.  The motor's electrical eigenvalues allow a 1 ms step
  (``Plant.stable_dt``), so the motor does not bind the step; it is reduced
  in the adjoint only (``motor_adjoint=False``: its torque taken as given
  along the forward run, which halves the adjoint sweep).  The model starts
  from the full state with the high modes dropped.
* **Real-time iteration** (``RTILaw``): a fixed number of warm-started
  quasi-Newton steps per decision, each accepted only if a forward run
  confirms it lowers J; and a first plan optimised before the switch-on
  (``FastRecedingLaw.prepare``).  ``FastRecedingLaw`` alone keeps
  L-BFGS-B, with ``max_iter`` and ``max_fun``.

The named combinations are ``VARIANTS``; ``make_controller(rig, variant)``
is ``receding.make_controller`` with one of them (the load phase given or
measured), and mode receding's law takes one by name
(``receding_mode.Receding(decision=...)``, law parameter ``decision``).

Units: SI; k in N m s/rad, times in s, torques in N m; measures in %.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace
import numpy as np
from numba import njit

from ..plant import plant as _plant
from . import receding as _rh

#: modes kept by default: f <= 400 Hz (0, 42.6, 66.7, 296.4, 368.8 Hz on both rigs)
DEFAULT_F_MAX_HZ = 400.0


# ---------------------------------------------------------------------------
# The measure's filter as an operator, and its transpose
# ---------------------------------------------------------------------------
@njit(cache=False)
def _biquad(sos, x, z0, z1, out):
    """One 2nd-order section (``scipy.signal.sosfilt``'s transposed direct
    form II, a0 = 1) along axis 0 of x (N, c), from the states z0, z1 (c,)."""
    b0, b1, b2, a1, a2 = sos[0], sos[1], sos[2], sos[4], sos[5]
    for j in range(x.shape[1]):
        s0, s1 = z0[j], z1[j]
        for i in range(x.shape[0]):
            xi = x[i, j]
            y = b0 * xi + s0
            s0 = b1 * xi - a1 * y + s1
            s1 = b2 * xi - a2 * y
            out[i, j] = y


@njit(cache=False)
def _filtfilt(x, m, sos, zi, ext, out):
    """``_Filter.apply`` in one compiled pass: the extension (odd at the
    start, mirror at the end, m rows each) into ext (n + 2 m, c), the
    section forward from zi ext[0], then backward from zi of its last row
    (each as ``_biquad``, the same operations in the same order), the
    middle n rows into out (n, c)."""
    n = x.shape[0]
    ne = n + 2 * m
    b0, b1, b2, a1, a2 = sos[0], sos[1], sos[2], sos[4], sos[5]
    for j in range(x.shape[1]):
        for i in range(m):
            ext[i, j] = 2.0 * x[0, j] - x[m - i, j]
        for i in range(n):
            ext[m + i, j] = x[i, j]
        for i in range(m):
            ext[m + n + i, j] = x[n - 2 - i, j]
        s0, s1 = zi[0] * ext[0, j], zi[1] * ext[0, j]
        for i in range(ne):
            xi = ext[i, j]
            y = b0 * xi + s0
            s0 = b1 * xi - a1 * y + s1
            s1 = b2 * xi - a2 * y
            ext[i, j] = y
        s0, s1 = zi[0] * ext[ne - 1, j], zi[1] * ext[ne - 1, j]
        for i in range(ne - 1, -1, -1):
            xi = ext[i, j]
            y = b0 * xi + s0
            s0 = b1 * xi - a1 * y + s1
            s1 = b2 * xi - a2 * y
            ext[i, j] = y
        for i in range(n):
            out[i, j] = ext[m + i, j]


_SOS: dict = {}


def _sos(fs: float, fc: float):
    """The measure's 2nd-order Butterworth section and sosfilt_zi, per (fs, fc)."""
    key = (float(fs), float(fc))
    if key not in _SOS:
        from scipy.signal import butter, sosfilt_zi
        sos = butter(2, fc / (0.5 * fs), output="sos")
        _SOS[key] = (np.ascontiguousarray(sos[0], float), sosfilt_zi(sos)[0].copy())
    return _SOS[key]


class _Filter:
    """F of ``butter_lowpass_filtfilt`` (2nd-order Butterworth, odd extension
    at the start, mirror at the end, forward-backward with the initial states
    of ``scipy.signal.sosfiltfilt``) for one length n, with F^T; the section
    runs compiled (``_biquad``)."""

    def __init__(self, n: int, fs: float, fc: float):
        self.n = int(n)
        self.identity = fc >= 0.5 * fs or n < 3
        if self.identity:
            return
        self.sos, self.zi = _sos(fs, fc)
        self.m = min(self.n - 1, int(3 * fs / fc))
        self.ne = self.n + 2 * self.m
        # zero-input response from the initial state zi (per unit first sample)
        r = np.zeros((self.ne, 1))
        _biquad(self.sos, np.zeros((self.ne, 1)), self.zi[:1], self.zi[1:], r)
        self.r = r[:, 0]

    def _S(self, x):
        """One pass: the section from the state zi x[0] (linear in x)."""
        x = np.ascontiguousarray(x)
        out = np.empty_like(x)
        _biquad(self.sos, x, self.zi[0] * x[0], self.zi[1] * x[0], out)
        return out

    def _S_T(self, g):
        """Transpose of ``_S``: the anti-causal filter of g, plus r . g on row 0."""
        gr = np.ascontiguousarray(g[::-1])
        out = np.empty_like(gr)
        z = np.zeros(g.shape[1])
        _biquad(self.sos, gr, z, z, out)
        out = out[::-1].copy()
        out[0] += self.r @ g
        return out

    def apply(self, x):
        """F x, x (n, c)."""
        if self.identity:
            return x.copy()
        x = np.ascontiguousarray(x, dtype=float)
        out = np.empty_like(x)
        _filtfilt(x, self.m, self.sos, self.zi, np.empty((self.ne, x.shape[1])), out)
        return out

    def apply_T(self, g):
        """F^T g, g (n, c)."""
        if self.identity:
            return g.copy()
        n, m = self.n, self.m
        e = np.zeros((self.ne,) + g.shape[1:])
        e[m:m + n] = g
        e = self._S_T(self._S_T(e[::-1])[::-1])
        out = e[m:m + n].copy()
        out[0] += 2.0 * e[:m].sum(axis=0)
        out[1:m + 1] -= e[:m][::-1]
        out[n - m - 1:n - 1] += e[m + n:][::-1]
        return out


class FastLocalMeasure(_rh.LocalMeasure):
    """``receding.LocalMeasure`` without the (n, n) operator: the same J and
    dJ/dT (``value_grad``) from the filter and its transpose (``_Filter``)."""

    def __init__(self, rate_hz: float, fc: float, r_off: float, window_s: float):
        super().__init__(rate_hz, fc, r_off, window_s)
        self._F = {}
        self.F(8)               # compiles the section now, not in a decision
        self.F(8).apply(np.zeros((8, 1)))

    def F(self, n: int) -> _Filter:
        if n not in self._F:
            self._F[n] = _Filter(n, self.rate_hz, self.fc)
        return self._F[n]

    def local(self, T, n_past: int, row_past0: int, grad: bool = True):
        """(J, dJ/dT_future or None) of the local rows T (n_past fixed rows,
        the decision instant's last, then the predicted ones, in one array:
        no stacking), as ``value_grad(T[:n_past], T[n_past:], row_past0)``."""
        n = min(len(T), max(n_past, self.n_window - row_past0))
        Tw = T[:n]
        F = self.F(n)
        D = Tw - F.apply(Tw)
        c = 1e4 / (self.r_off ** 2 * D.size)
        J = c * float(np.sum(D * D))
        if not grad:
            return J, None
        gf = np.zeros((len(T) - n_past, T.shape[1]))
        gf[:n - n_past] = (2.0 * c * (D - F.apply_T(D)))[n_past:]
        return J, gf

    def value(self, T_past, T_future, row_past0: int) -> float:
        """J alone (no gradient: one filter pass instead of two)."""
        n_f = max(0, min(len(T_future), self.n_window - row_past0 - len(T_past)))
        T = np.vstack([T_past, T_future[:n_f]])
        D = T - self.F(len(T)).apply(T)
        return 1e4 / (self.r_off ** 2 * D.size) * float(np.sum(D * D))

    def value_grad(self, T_past, T_future, row_past0: int):
        n_f = max(0, min(len(T_future), self.n_window - row_past0 - len(T_past)))
        T = np.vstack([T_past, T_future[:n_f]])
        F = self.F(len(T))
        D = T - F.apply(T)
        c = 1e4 / (self.r_off ** 2 * D.size)
        J = c * float(np.sum(D * D))
        g = 2.0 * c * (D - F.apply_T(D))
        gf = np.zeros_like(T_future)
        gf[:n_f] = g[len(T_past):]
        return J, gf


# ---------------------------------------------------------------------------
# The reduced horizon model
# ---------------------------------------------------------------------------
def truncated_line(line, f_max_hz: float = DEFAULT_F_MAX_HZ):
    """The hybrid (modal) ``line`` with only its modes at or below f_max_hz
    [Hz] (the rigid-body mode always kept): Galerkin truncation of eq. 8."""
    if line.kind != "hybrid":
        raise ValueError(f"line.kind: modal truncation needs the hybrid line, not {line.kind!r}")
    f = np.asarray(line.omega, float) / (2.0 * np.pi)
    m = max(1, int(np.count_nonzero(f <= float(f_max_hz) + 1e-9)))
    return replace(line, M=line.M[:m, :m], C=line.C[:m, :m], K=line.K[:m, :m],
                   b_motor=line.b_motor[:m], b_tool=line.b_tool[:m],
                   B_damper=line.B_damper[:m], C_sensor=line.C_sensor[:, :m],
                   S_k=line.S_k[:, :m], S_c=line.S_c[:, :m], omega=line.omega[:m])


class ReducedHorizonModel(_rh.HorizonModel):
    """``receding.HorizonModel`` on the truncated line (``truncated_line``),
    integrated with the largest RK4 step that is stable and divides the
    output row period (0.5 ms at 2 kHz rows for f_max = 400 Hz).

    ``torques(y0, t0, K)`` takes the FULL plant state y0 (the high modes'
    coordinates are dropped); rows as ``HorizonModel`` [N m].
    """

    def __init__(self, rig, horizon: int, tau: float, output_rate_hz: float = 2000.0,
                 line=None, f_max_hz: float = DEFAULT_F_MAX_HZ, motor_adjoint: bool = True):
        self.motor_adjoint = bool(motor_adjoint)
        full = line if line is not None else _plant.Plant(rig).line
        self.n_full = full.n
        red = truncated_line(full, f_max_hz)
        super().__init__(rig, horizon, tau, output_rate_hz,
                         plant=_plant.Plant(rig, line=red, dt_max=1.0 / float(output_rate_hz)))
        self.n = self.plant.n

    def reduce(self, y_full) -> np.ndarray:
        """The reduced state of a full plant state (modes above f_max dropped)."""
        y = np.asarray(y_full, float)
        N, n = self.n_full, self.n
        return np.concatenate([y[:n], y[N:N + n], y[2 * N:]])

    def torques(self, y0, t0: float, K) -> np.ndarray:
        return super().torques(self.reduce(y0), t0, K)

    def grad_K(self, gT) -> np.ndarray:
        """dJ/dK (H, nd); without ``motor_adjoint`` the motor is reduced in the
        adjoint: its torque is taken as given along the forward run (its
        sensitivity to the shaft's angle and speed, and the electrical
        states' adjoint, dropped; the backward sweep's stages are re-run
        without it).  The forward run is unchanged."""
        if self.motor_adjoint:
            return super().grad_K(gT)
        P = self.sens.P
        self.sens.P = P._replace(supply=False)
        try:
            return super().grad_K(gT)
        finally:
            self.sens.P = P


class CompiledHorizonModel(ReducedHorizonModel):
    """``ReducedHorizonModel`` run by the kernels specialised to it
    (``optimal._horizon_kernel``): the same constructor, ``torques``,
    ``grad_K``, ``reduce`` and load array (``_P0.pl``, read at every call),
    equal to the generic kernels' to round-off (tests/core/
    test_horizon_fast.py), with every work array allocated here once.

    Differences that nothing downstream reads: ``sens.Y``'s six energy
    columns keep the start state's values, and ``sens`` itself is only the
    step, the row spacing and the parameters (its own ``torques`` /
    ``gradient`` are the generic kernels').  Needs the default motor
    (``plant.motor``), eq. 12's tool (``plant.load``) and viscous dampers:
    ``ValueError`` naming the part otherwise.
    """

    def __init__(self, rig, horizon: int, tau: float, output_rate_hz: float = 2000.0,
                 line=None, f_max_hz: float = DEFAULT_F_MAX_HZ, motor_adjoint: bool = True):
        super().__init__(rig, horizon, tau, output_rate_hz, line, f_max_hz, motor_adjoint)
        from ..plant import load as _load
        from ..plant import motor as _motor
        from . import _horizon_kernel as hk

        pl, P = self.plant, self._P0
        if pl.motor.rhs is not _motor.motor_rhs or pl.ne != _motor.N_STATES:
            raise ValueError("motor: the compiled horizon needs the default induction motor")
        if pl.load.torque is not _load.retarding_torque:
            raise ValueError("load: the compiled horizon needs eq. 12's retarding torque")
        if np.any(np.asarray(P.act) != 0):
            raise ValueError("dampers: the compiled horizon needs viscous dampers (eq. 6)")
        self._hk = hk
        c = np.ascontiguousarray
        self._mech = (c(P.Minv, dtype=float), c(P.C, dtype=float), c(P.K, dtype=float),
                      c(P.bm, dtype=float), c(P.bt, dtype=float), c(P.Bd, dtype=float),
                      c(P.Sk, dtype=float), c(P.Sc, dtype=float),
                      c(np.vstack([P.J, P.lag, P.Ty, P.kmax]), dtype=float), float(P.eps))
        s, ny = self.sens, pl.ny
        self._Kint = np.zeros((self.H, self.nd))
        self._T = np.zeros((s.n_rows, P.Sk.shape[0]))
        self._gK = np.zeros((self.H, self.nd))
        self._lam = np.zeros(ny)
        self._st, self._st2 = np.zeros((13, ny)), np.zeros((13, ny))
        self._vec, self._f = np.zeros((3, ny)), np.zeros(pl.n)
        self._pmh = np.zeros(_motor.N_PARAMS)
        self._t0 = 0.0
        # compile now, not in a decision
        self.torques(self._standstill(), 0.0,
                     np.tile(self.k_min, (self.H, 1)))
        self.grad_K(np.zeros_like(self._T))

    def _standstill(self):
        """A full-length standstill state (the reduced one padded)."""
        y = self.plant.state
        N, n = self.n_full, self.n
        out = np.zeros(len(y) + 2 * (N - n))
        out[:n], out[N:N + n], out[2 * N:] = y[:n], y[n:2 * n], y[2 * n:]
        return out

    def _args(self):
        P = self._P0
        s = self.sens
        return (self._Kint, self.spi, s.rec_every, s.dt, self._t0, self.plant.n, self.nd,
                *self._mech, P.pm, P.pl)

    def torques(self, y0, t0: float, K) -> np.ndarray:
        """As ``ReducedHorizonModel.torques`` [N m] (a new array per call)."""
        s, P = self.sens, self._P0
        self._t0 = float(t0)
        self._Kint[:] = K
        s.Y[0] = self.reduce(y0)
        self._hk.forward(s.Y, self._T, *self._args(), bool(P.supply), bool(P.loadon),
                         self._st, self._f, self._pmh)
        return self._T.copy()

    def grad_K(self, gT) -> np.ndarray:
        """As ``ReducedHorizonModel.grad_K`` (the reduced motor without
        ``motor_adjoint``) for the last ``torques`` run."""
        P = self._P0
        gT = np.ascontiguousarray(gT, dtype=float)
        self._hk.backward(self.sens.Y, gT, *self._args(),
                          bool(P.supply) and self.motor_adjoint, bool(P.loadon), self._gK,
                          self._lam, self._st, self._st2, self._vec, self._f, self._pmh)
        return self._gK.copy()


# ---------------------------------------------------------------------------
# The law
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class FastSettings:
    """What the fast decision changes against ``RecedingSettings``.

    reduced : use ``ReducedHorizonModel`` (False: the full plant model);
    f_max_hz : the reduced model's highest mode [Hz];
    motor_adjoint : the reduced model's adjoint includes the motor (False:
        ``ReducedHorizonModel.grad_K``'s reduced motor);
    max_fun : at most this many objective-and-gradient evaluations per
        decision (L-BFGS-B's ``maxfun``; with ``RecedingSettings.max_iter``);
    matrix_free : ``FastLocalMeasure`` (False: ``LocalMeasure``);
    rti_steps, first_du, max_du, memory : ``RTILaw``'s quasi-Newton steps per
        decision, its first and its largest step in ln K [-], and its number
        of (s, y) pairs;
    prepare_iter : L-BFGS-B iterations of the first plan before the switch-on
        (``FastRecedingLaw.prepare``; 0: none, the first decision starts
        from the geometric mean of the device range);
    compiled : the reduced model run by the kernels specialised to it
        (``CompiledHorizonModel``; the same torques and gradient to
        round-off, faster).
    """

    reduced: bool = True
    f_max_hz: float = DEFAULT_F_MAX_HZ
    motor_adjoint: bool = True
    max_fun: int = 2
    matrix_free: bool = True
    rti_steps: int = 1
    first_du: float = 0.5
    max_du: float = 2.0
    memory: int = 10
    prepare_iter: int = 0
    compiled: bool = False


class FastRecedingLaw(_rh.RecedingLaw):
    """``receding.RecedingLaw`` with ``FastSettings``' model, measure and
    iteration budget; its ``__call__`` (bookkeeping of the applied rows, the
    warm start, the commands in flight) is the parent's."""

    def __init__(self, rig, settings: _rh.RecedingSettings, state_source, r_off: float,
                 fast: FastSettings = FastSettings(), fc: float | None = None, line=None):
        super().__init__(rig, settings, state_source, r_off, fc, line)
        self.fast = fast
        tau = self.model.tau
        fc = self.measure.fc
        if fast.reduced:
            cls = CompiledHorizonModel if fast.compiled else ReducedHorizonModel
            self.model = cls(rig, settings.horizon, tau,
                                             settings.output_rate_hz, line, fast.f_max_hz,
                                             fast.motor_adjoint)
        if fast.matrix_free:
            self.measure = FastLocalMeasure(settings.output_rate_hz, fc, r_off,
                                            settings.window_s)
        self.n_seg = int(self.model.plant.params.Sk.shape[0])

    def prepare(self, y0, iters: int) -> None:
        """The first plan, before the switch-on: ``iters`` L-BFGS-B
        iterations of the first horizon from the standstill state y0 (known
        before the motor is switched on), kept as the warm start of the
        first decision.  The decisions' cost does not include it."""
        c0 = time.process_time()
        s, f = self.s, self.fast
        self.s, self.fast = replace(s, max_iter=int(iters)), replace(f, max_fun=15000)
        try:
            self.K, *_ = FastRecedingLaw.decide(self, np.asarray(y0, float), 0.0)
        finally:
            self.s, self.fast = s, f
        self.stats["prepare_cpu_s"] = time.process_time() - c0

    def _problem(self, y, t0):
        """This decision's pieces: (full, run, grad, value, u0, lo, hi) with
        full(u) the plan K (H, nd) of the free intervals' u = ln K (the
        commands in flight first), run(u) = (K, T) its model run, grad(K, T)
        = (J, dJ/du) of that run (the measure and one adjoint sweep),
        value(T) = J alone, and u0 the warm start in [lo, hi]."""
        m, H, nd, nf = self.model, self.model.H, self.model.nd, self.n_fixed
        if self.K is None:
            self.K = np.tile(np.sqrt(m.k_min * m.k_max), (H, 1))
        past, r0 = self._past()
        fixed = np.asarray(self.sent, float).reshape(nf, nd)
        lo, hi = np.tile(self.lo, H - nf), np.tile(self.hi, H - nf)
        # the local rows in one buffer: the fixed past, then each run's rows
        # (row 0, the decision instant's, from the state the model starts from)
        n_p = 1 if past is None else len(past)
        n_rows = H * m.rows_per_interval + 1
        buf = np.empty((n_p - 1 + n_rows, self.n_seg))
        if past is not None:
            buf[:n_p - 1] = past[:-1]

        def full(u):
            return np.vstack([fixed, np.exp(np.reshape(u, (H - nf, nd)))])

        def run(u):
            K = full(u)
            return K, m.torques(y, t0, K)

        def local(T, grad):
            buf[n_p - 1:] = T
            return self.measure.local(buf, n_p, r0, grad)

        def grad(K, T):
            J, gf = local(T, True)
            gT = np.zeros_like(T)
            gT[1:] = gf
            return J, (m.grad_K(gT) * K)[nf:].ravel()

        def value(T):
            return local(T, False)[0]

        u0 = np.clip(np.log(self.K[nf:]).ravel(), lo, hi)
        return full, run, grad, value, u0, lo, hi

    def decide(self, y, t0):
        from scipy.optimize import minimize

        m = self.model
        full, run, grad, _, u0, lo, hi = self._problem(y, t0)
        seen = {}

        def fg(u):
            K, T = run(u)
            seen[u.tobytes()] = T
            return grad(K, T)

        res = minimize(fg, u0, jac=True, method="L-BFGS-B", bounds=list(zip(lo, hi)),
                       options=dict(maxiter=int(self.s.max_iter), maxfun=int(self.fast.max_fun),
                                    maxcor=20))
        K = np.clip(full(res.x), m.k_min, m.k_max)
        T = seen.get(np.asarray(res.x, float).tobytes())
        if T is None or not np.array_equal(K, full(res.x)):
            T = m.torques(y, t0, K)
        return K, T, float(res.fun), int(res.nfev)


class RTILaw(FastRecedingLaw):
    """Real-time iteration: ``fast.rti_steps`` quasi-Newton steps in u = ln K
    per decision from the previous plan shifted by one interval, each one
    adjoint sweep plus one or two forward runs, no line search.

    The direction is L-BFGS's two-loop recursion on the projected gradient
    (the components pushing past a bound set to 0), its memory (the last
    ``fast.memory`` pairs s = du, y = dg) carried from decision to decision
    and shifted by one interval with the plan (steepest descent while the
    memory is empty), scaled so that no ln K moves by more than the trust
    ``du`` (starts at ``fast.first_du``, doubled after a full step that
    lowers J, at most ``fast.max_du``).  The step is kept only if the
    forward run at it lowers this decision's J; else a quarter of it is
    tried (the trust and the memory are cut), else the plan stays.  So the
    cost per decision is bounded: ``rti_steps`` adjoint sweeps and at most
    1 + 2 ``rti_steps`` forward runs; the accepted run's torques are the
    rows the next decisions keep as their past."""

    def __init__(self, rig, settings, state_source, r_off, fast=None, fc=None, line=None):
        fast = fast if fast is not None else FastSettings()
        super().__init__(rig, settings, state_source, r_off, fast, fc, line)
        self._prev = None       # (u, g) of the last step, (nfree * nd,)
        self._mem = np.empty((0, 2, 0))   # (pairs, s | y, nfree * nd), oldest first
        self.du = float(fast.first_du)   # the largest step in ln K now [-]
        if not fast.matrix_free:
            raise ValueError("fast.matrix_free: RTILaw needs FastLocalMeasure's value()")

    def _shift(self, a):
        """The plan's vectors (..., nfree * nd) moved on by one interval (the
        last interval repeated)."""
        nd = self.model.nd
        out = np.empty_like(a)
        out[..., :-nd] = a[..., nd:]
        out[..., -nd:] = a[..., -nd:]
        return out

    @staticmethod
    def _curved(sv, yv) -> np.ndarray:
        """Which (s, y) pairs (..., n) have the curvature L-BFGS needs:
        s . y > 1e-12 |s| |y| (so s . y > 0 and y != 0)."""
        sy = np.einsum("...i,...i->...", sv, yv)
        return sy > 1e-12 * np.sqrt(np.einsum("...i,...i->...", sv, sv)
                                    * np.einsum("...i,...i->...", yv, yv))

    def _direction(self, u, g, shifted: bool):
        f = self.fast
        if self._prev is not None:
            up, gp = self._prev
            if shifted:
                up, gp = self._shift(up), self._shift(gp)
                if len(self._mem):
                    # a shifted pair loses its first interval: its s . y may
                    # drop to 0 or below (the projected gradient is 0 off
                    # the active intervals), which would divide by 0 in rho
                    self._mem = self._shift(self._mem)
                    self._mem = self._mem[self._curved(self._mem[:, 0], self._mem[:, 1])]
            sv, yv = u - up, g - gp
            if self._curved(sv, yv):
                pair = np.stack([sv, yv])[None]
                self._mem = (pair if not len(self._mem) else
                             np.concatenate([self._mem, pair])[-int(f.memory):])
        gmax = float(np.max(np.abs(g)))
        if gmax == 0.0:
            return np.zeros_like(g)
        if not len(self._mem):
            return -self.du / gmax * g
        S, Y = self._mem[:, 0], self._mem[:, 1]
        rho = 1.0 / np.einsum("ij,ij->i", Y, S)
        q = g.copy()
        al = np.empty(len(S))
        for i in range(len(S) - 1, -1, -1):
            al[i] = rho[i] * float(S[i] @ q)
            q -= al[i] * Y[i]
        q *= float(S[-1] @ Y[-1]) / float(Y[-1] @ Y[-1])
        for i in range(len(S)):
            q += (al[i] - rho[i] * float(Y[i] @ q)) * S[i]
        d = -q
        if float(d @ g) >= 0.0:          # not a descent direction: steepest descent
            self._mem = np.empty((0, 2, g.size))
            d = -self.du / gmax * g
        dmax = float(np.max(np.abs(d)))
        return d if dmax <= self.du else d * (self.du / dmax)

    def decide(self, y, t0):
        m = self.model
        full, run, grad, value, u, lo, hi = self._problem(y, t0)
        K, T = run(u)
        nfev = 0
        J = float("nan") if self.fast.rti_steps else value(T)
        for step in range(int(self.fast.rti_steps)):
            J, g = grad(K, T)
            nfev += 1
            # the projected gradient (the components pushing past a bound are 0)
            g = np.where(((u <= lo) & (g > 0)) | ((u >= hi) & (g < 0)), 0.0, g)
            d = self._direction(u, g, shifted=step == 0)
            self._prev = (u.copy(), g.copy())
            # the step is kept only if it lowers J (forward runs only); else
            # a quarter of it, else none; the trust in ln K follows
            for frac in (1.0, 0.25):
                u1 = np.clip(u + frac * d, lo, hi)
                K1, T1 = run(u1)
                J1 = value(T1)
                if J1 < J:
                    u, K, T, J = u1, K1, T1, J1
                    self.du = min(self.fast.max_du, 2.0 * self.du) if frac == 1.0 else self.du
                    break
                self.du *= 0.25
                self._mem = np.empty((0, 2, u.size))
        K = np.clip(full(u), m.k_min, m.k_max)
        return K, T, J, nfev


#: the fast variants the bench measures, by name: (law class, RecedingSettings
#: changes, FastSettings).  "lbfgs1": L-BFGS-B with one iteration (its line
#: search decides the evaluations); "rti": ``RTILaw``; "-motor": the reduced
#: motor in the adjoint; "-H20": a 20-interval (100 ms) horizon.
VARIANTS = {
    "matrix-free": ("lbfgs", dict(), FastSettings(reduced=False, max_fun=15000)),
    "reduced": ("lbfgs", dict(), FastSettings(reduced=True, max_fun=15000)),
    "reduced-lbfgs1": ("lbfgs", dict(max_iter=1), FastSettings(reduced=True, max_fun=2)),
    "rti-full": ("rti", dict(), FastSettings(reduced=False)),
    "reduced-rti": ("rti", dict(), FastSettings(reduced=True)),
    "reduced-rti-motor": ("rti", dict(), FastSettings(reduced=True, motor_adjoint=False)),
    "reduced-rti-motor-H20": ("rti", dict(horizon=20),
                              FastSettings(reduced=True, motor_adjoint=False)),
    "reduced-rti2-motor-H20": ("rti", dict(horizon=20),
                               FastSettings(reduced=True, motor_adjoint=False, rti_steps=2)),
    "reduced800": ("lbfgs", dict(), FastSettings(reduced=True, f_max_hz=800.0, max_fun=15000)),
    "reduced800-rti2-motor-H20": ("rti", dict(horizon=20),
                                  FastSettings(reduced=True, f_max_hz=800.0, motor_adjoint=False,
                                               rti_steps=2)),
    "reduced-rti-motor-prep": ("rti", dict(),
                               FastSettings(reduced=True, motor_adjoint=False, prepare_iter=100)),
    "reduced-rti-motor-H20-prep": ("rti", dict(horizon=20),
                                   FastSettings(reduced=True, motor_adjoint=False,
                                                prepare_iter=100)),
    "reduced-rti-motor-H30-prep": ("rti", dict(horizon=30),
                                   FastSettings(reduced=True, motor_adjoint=False,
                                                prepare_iter=100)),
    "reduced-rti2-motor-H20-prep": ("rti", dict(horizon=20),
                                    FastSettings(reduced=True, motor_adjoint=False, rti_steps=2,
                                                 prepare_iter=100)),
    "reduced-rti-prep": ("rti", dict(), FastSettings(reduced=True, prepare_iter=100)),
    # the same decisions as their "reduced-..." namesakes, on the compiled
    # kernels of ``CompiledHorizonModel``
    "compiled-rti-motor-prep": ("rti", dict(),
                                FastSettings(reduced=True, motor_adjoint=False, prepare_iter=100,
                                             compiled=True)),
    "compiled-rti-prep": ("rti", dict(),
                          FastSettings(reduced=True, prepare_iter=100, compiled=True)),
    # two and three real-time iterations per decision, the rest the default's
    # (docs/control.md section 9.8, "The goal in the phase-averaged measure")
    "compiled-rti2-prep": ("rti", dict(),
                           FastSettings(reduced=True, prepare_iter=100, compiled=True,
                                        rti_steps=2)),
    "compiled-rti3-prep": ("rti", dict(),
                           FastSettings(reduced=True, prepare_iter=100, compiled=True,
                                        rti_steps=3)),
    "compiled-rti-motor-H30-prep": ("rti", dict(horizon=30),
                                    FastSettings(reduced=True, motor_adjoint=False,
                                                 prepare_iter=100, compiled=True)),
    "compiled-rti-motor-H20-prep": ("rti", dict(horizon=20),
                                    FastSettings(reduced=True, motor_adjoint=False,
                                                 prepare_iter=100, compiled=True)),
}


def make_controller(rig, variant: str = "reduced-rti",
                    settings: _rh.RecedingSettings = _rh.DEFAULT_SETTINGS,
                    observer: str = "model", period_s: float = 1e-3, line=None,
                    r_off: float | None = None, phase: str = "given",
                    changes: bool = True) -> _rh.CausalLaw:
    """``receding.make_controller`` with the decision of ``VARIANTS[variant]``
    (the observer, its period and the bookkeeping unchanged).

    phase : the load-step phase, "given" or "measured" (``CausalState``): with
        "measured" the fast decision's horizon model (reduced or not) is
        linked to the observer's load (``CausalState.link``), so it plans on
        eq. 12's mean load until the tool's index mark is seen and on the
        measured phase after it; the first plan (``prepare_iter``) is made on
        the mean load, what is known before the switch-on.
    changes : apply the variant's ``RecedingSettings`` changes (e.g. its
        horizon) to ``settings`` (False: ``settings`` as given, the caller
        has applied them)."""
    if variant not in VARIANTS:
        raise ValueError(f"variant: must be one of {sorted(VARIANTS)}, not {variant!r}")
    kind, change, fast = VARIANTS[variant]
    s = replace(settings, **change) if changes else settings
    ctrl = _rh.make_controller(rig, s, observer, period_s, line, r_off, phase=phase)
    cls = RTILaw if kind == "rti" else FastRecedingLaw
    old = ctrl.law.model._P0.pl
    ctrl.law = cls(rig, s, ctrl.est, ctrl.law.measure.r_off, fast, line=line)
    # the horizon model's load follows the observer's (mean, then measured)
    ctrl.est.linked = [a for a in ctrl.est.linked if a is not old]
    ctrl.est.link(ctrl.law.model._P0.pl)
    if fast.prepare_iter > 0:
        ctrl.law.prepare(_plant.Plant(rig, line=line).state, fast.prepare_iter)
    if observer == "model":
        # the model observer's state is the propagated plant's, motor included:
        # CausalState's separate motor replica (pure Python, 1.0-1.5 ms of CPU
        # per 1 ms period here) feeds nothing it returns
        ctrl.est._motor = lambda t0, w0, w1: None
    return ctrl
