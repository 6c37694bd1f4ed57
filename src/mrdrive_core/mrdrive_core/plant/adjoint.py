"""Discrete adjoint of the plant's RK4 integrator: the exact gradient of a
function of the recorded segment torques with respect to the commanded
damping coefficients of every step.

Forward: the plant's own compiled step (``_kernels``' ``advance``, one step
per call), so the states are those of ``Plant.advance`` / ``simulate`` bit
for bit.  Every state before a step is stored, y_s, s = 0..N.

Backward (reverse-mode differentiation of the discrete map, not of the
ODE): with lambda_s = dJ/dy_s, one classical RK4 step

    Y1 = y,  Yi = y + c_i h k_{i-1},  k_i = f(t_i, Yi),   c = (0, 1/2, 1/2, 1)
    y+ = y + h/6 (k1 + 2 k2 + 2 k3 + k4)

is reversed as  kbar_i = h b_i lambda_+ (b = 1/6, 2/6, 2/6, 1/6), then for
i = 4..1: Ybar_i = J_i^T kbar_i, lambda += Ybar_i, kbar_{i-1} += c_i h Ybar_i,
with J_i = df/dy at (t_i, Yi) applied as a vector-Jacobian product
(``rhs_vjp``), and the command's gradient kcmdbar_d = sum_i kbar_i[k_d] /
lag_d (the command enters f only through the actuator lag, dk/dt = (k_cmd -
k)/lag).  The segment torques T = S_k q + S_c q' of a recorded row are
linear in y, so a row's dJ/dT is injected as lambda_q += S_k^T dJ/dT,
lambda_q' += S_c^T dJ/dT.

The vector-Jacobian product of f is written out for the mechanical part
(M q'' = b_m T_e - b_t M_r - C q' - K q + B_d M_D; eqs. 5/8, 6, 7 and the
lag) and taken by central differences for the plugs: the motor's
(dx_e, T_e)(x_e, theta_m, omega_m) (exact for the default motor, whose
equations are quadratic in its inputs), and the tool's M_r(omega_r) at a
frozen angle.  Eq. 12's angle dependence is piecewise constant, so its
derivative with respect to the tool angle is zero inside a step; a step in
which the tool torque jumps is split by the plant at the jump, and the
split fraction frac = (theta* - theta_0) / (omega_0 dt) depends on the
state, which the adjoint includes (dy+/dh1 by central differences of the
two sub-steps, times dfrac/dy).  The energy quadratures (the last six
states) feed nothing back and carry no adjoint.

Units: as the plant (SI); gradients in [J units] / [N m s/rad].
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from . import _kernels

_CACHE: dict = {}


def _jit(fn, disk_key: str | None = None):
    """njit without NRT (as ``_kernels._jit``), on disk under ``disk_key``."""
    try:
        disp = njit(cache=False, _nrt=False)(fn)
    except (TypeError, KeyError, ValueError):  # pragma: no cover
        disp = njit(cache=False)(fn)
    if disk_key is not None:
        from . import cache as kernel_cache
        kernel_cache.enable(disp, disk_key)
    return disp


_jit_module = _jit


class AdjointKernels(NamedTuple):
    """forward(Y, kc, dt, P, w): states before every step (Y[0] given);
    backward(Y, kc, dt, P, gT, rec_every, w, lam, gk): gk[s] = dJ/dkcmd_s."""

    forward: object
    backward: object
    rhs_vjp: object


def build(motor_rhs, retarding_torque, motor_power, motor_vjp=None) -> AdjointKernels:
    """The adjoint kernels for the physics functions (as ``_kernels.build``);
    ``motor_vjp``: the motor's closed-form vector-Jacobian product
    (``MotorModel.rhs_vjp``), None: central differences of ``motor_rhs``."""
    key = (id(motor_rhs), id(retarding_torque), id(motor_power), id(motor_vjp))
    if key in _CACHE:
        return _CACHE[key]
    K = _kernels.build(motor_rhs, retarding_torque, motor_power)
    rhs, advance, load_switch = K.rhs, K.advance, K.load_switch
    from . import cache as kernel_cache
    dk = kernel_cache.disk_key(motor_rhs, retarding_torque, motor_power,
                               *(() if motor_vjp is None else (motor_vjp,)), kind="adjoint")

    def _jit(fn, _dk=dk):  # the module's _jit, with the triple's disk key
        return _jit_module(fn, _dk)

    def motor_central(t, x, th_m, om_m, xb, teb, pm, g, v):
        """g[0:ne + 2] = the motor's vector-Jacobian product by central
        differences (any motor plug; exact up to rounding for one whose
        equations are quadratic in its inputs); v[1:4] work."""
        ne = x.shape[0]
        xe = v[1]
        dp = v[2]
        dm = v[3]
        for i in range(ne):
            xe[i] = x[i]
        for c in range(ne + 2):
            if c < ne:
                h = 1e-5 * max(1.0, abs(xe[c]))
                x0 = xe[c]
                xe[c] = x0 + h
                tp = motor_rhs(xe[:ne], t, th_m, om_m, pm, dp)
                xe[c] = x0 - h
                tm = motor_rhs(xe[:ne], t, th_m, om_m, pm, dm)
                xe[c] = x0
            elif c == ne:
                h = 1e-5 * max(1.0, abs(th_m))
                tp = motor_rhs(xe[:ne], t, th_m + h, om_m, pm, dp)
                tm = motor_rhs(xe[:ne], t, th_m - h, om_m, pm, dm)
            else:
                h = 1e-5 * max(1.0, abs(om_m))
                tp = motor_rhs(xe[:ne], t, th_m, om_m + h, pm, dp)
                tm = motor_rhs(xe[:ne], t, th_m, om_m - h, pm, dm)
            gc = teb * (tp - tm)
            for j in range(ne):
                gc += xb[j] * (dp[j] - dm[j])
            g[c] = gc / (2.0 * h)

    def motor_closed(t, x, th_m, om_m, xb, teb, pm, g, v):
        """g[0:ne + 2] = the motor plug's own closed-form product (``rhs_vjp``)."""
        motor_vjp(x, t, th_m, om_m, pm, xb, teb, g)

    motor_part = _jit(motor_closed if motor_vjp is not None else motor_central)

    def rhs_vjp_body(t, y, ab, P, yb, freeze, thf, v):
        """yb[:n_dyn] += (df/dy)^T ab; returns nothing; v: (6, ny) work.

        ab : adjoint of dy (ny,); the command's part is ab[k_d] / lag_d
        (taken by the caller)."""
        n, nd, ne = P.n, P.nd, P.ne
        L, bwM, C, bwC, Kk, bwK = P.L, P.bwM, P.C, P.bwC, P.K, P.bwK
        bm, bt, Bd, sp = P.bm, P.bt, P.Bd, P.sp
        J, lag, Ty, kmax, eps = P.J, P.lag, P.Ty, P.kmax, P.eps
        iv = n
        ir = 2 * n
        ik = 2 * n + nd
        ie = 2 * n + 2 * nd
        fb = v[0]
        # --- fbar = M^-1 ab_v (M = L L^T, symmetric)
        for i in range(n):
            fb[i] = ab[iv + i]
        _kernels.cholesky_solve(L, bwM, n, fb)
        # --- dq/dt = q'
        for i in range(n):
            yb[iv + i] += ab[i]
        # --- f = -C q' - K q + ...
        for i in range(n):
            for j in range(max(0, i - bwC), min(n, i + bwC + 1)):
                yb[iv + j] -= C[i, j] * fb[i]
            for j in range(max(0, i - bwK), min(n, i + bwK + 1)):
                yb[j] -= Kk[i, j] * fb[i]
        # --- dampers: M_D = -(k rel + Ty k/kmax tanh(rel/eps)), rel = Bd^T q' - Omega
        for d in range(nd):
            w = 0.0
            mb = 0.0
            for i in range(sp[2 + d, 0], sp[2 + d, 1]):
                w += Bd[i, d] * y[iv + i]
                mb += Bd[i, d] * fb[i]
            mb -= ab[ir + d] / J[d]
            rel = w - y[ir + d]
            k = y[ik + d]
            dmdk = -rel
            dmdr = -k
            if Ty[d] > 0.0 and kmax[d] > 0.0:
                th = math.tanh(rel / eps)
                dmdk -= Ty[d] / kmax[d] * th
                dmdr -= Ty[d] * k / kmax[d] * (1.0 - th * th) / eps
            yb[ik + d] += mb * dmdk
            if lag[d] > 0.0:
                yb[ik + d] -= ab[ik + d] / lag[d]
            rb = mb * dmdr
            for i in range(sp[2 + d, 0], sp[2 + d, 1]):
                yb[iv + i] += Bd[i, d] * rb
            yb[ir + d] -= rb
        # --- motor: (dx_e, T_e)(x_e, theta_m, omega_m)
        if P.supply:
            teb = 0.0
            th_m = 0.0
            om_m = 0.0
            for i in range(sp[0, 0], sp[0, 1]):
                teb += bm[i] * fb[i]
                th_m += bm[i] * y[i]
                om_m += bm[i] * y[iv + i]
            g = v[4]
            motor_part(t, y[ie:ie + ne], th_m, om_m, ab[ie:ie + ne], teb, P.pm, g, v)
            for c in range(ne):
                yb[ie + c] += g[c]
            for i in range(sp[0, 0], sp[0, 1]):
                yb[i] += bm[i] * g[ne]
                yb[iv + i] += bm[i] * g[ne + 1]
        # --- tool: M_r(omega_r) at a frozen angle (eq. 12's steps: d/dtheta = 0)
        if P.loadon:
            mrb = 0.0
            th_r = 0.0
            om_r = 0.0
            for i in range(sp[1, 0], sp[1, 1]):
                mrb -= bt[i] * fb[i]
                th_r += bt[i] * y[i]
                om_r += bt[i] * y[iv + i]
            tha = thf if freeze else th_r
            h = 1e-6 * max(1.0, abs(om_r))
            g = (retarding_torque(om_r + h, tha, P.pl)
                 - retarding_torque(om_r - h, tha, P.pl)) / (2.0 * h) * mrb
            for i in range(sp[1, 0], sp[1, 1]):
                yb[iv + i] += bt[i] * g

    rhs_vjp = _jit(rhs_vjp_body)

    @_jit
    def forward(Y, kc, dt, P, w, dummy):
        """Y[s + 1] = the plant's step from Y[s] with the command kc[s]
        (``dummy``: a (1, n_columns) row the plant's advance never writes)."""
        for s in range(Y.shape[0] - 1):
            for i in range(Y.shape[1]):
                Y[s + 1, i] = Y[s, i]
            advance(Y[s + 1], 0.0, s, dt, 1, dummy, 0, 0, 0, kc[s], P, w)

    @_jit
    def rk4(y, t, h, kc, P, w, freeze, thf, st):
        """One RK4 step from y (not modified); stage states into st[0:4],
        stage slopes into st[4:8], the result into st[8]."""
        ny = y.shape[0]
        for stg in range(4):
            c = 0.0 if stg == 0 else (1.0 if stg == 3 else 0.5)
            ts = t + c * h
            for i in range(ny):
                st[stg, i] = y[i] + (c * h * st[3 + stg, i] if stg > 0 else 0.0)
            rhs(ts, st[stg], st[4 + stg], kc, P, w[5], w[6], w[7], freeze, thf)
        for i in range(ny):
            st[8, i] = y[i] + h / 6.0 * (st[4, i] + 2.0 * st[5, i] + 2.0 * st[6, i]
                                         + st[7, i])

    @_jit
    def rk4_vjp(y, t, h, kc, P, w, freeze, thf, st, lam, gk, v):
        """lam <- (dy+/dy)^T lam, gk += (dy+/dkc)^T lam (one RK4 step)."""
        ny = y.shape[0]
        nd = P.nd
        ik = 2 * P.n + nd
        rk4(y, t, h, kc, P, w, freeze, thf, st)
        kb = st[9]
        yb = st[10]
        bw = (1.0 / 6.0, 2.0 / 6.0, 2.0 / 6.0, 1.0 / 6.0)
        out = st[11]
        for i in range(ny):
            out[i] = lam[i]
        nxt = st[12]
        for i in range(ny):
            nxt[i] = 0.0
        for stg in range(3, -1, -1):
            for i in range(ny):
                kb[i] = h * bw[stg] * lam[i] + nxt[i]
                yb[i] = 0.0
            for d in range(nd):
                if P.lag[d] > 0.0:
                    gk[d] += kb[ik + d] / P.lag[d]
            c = 0.0 if stg == 0 else (1.0 if stg == 3 else 0.5)
            rhs_vjp(t + c * h, st[stg], kb, P, yb, freeze, thf, v)
            for i in range(ny):
                out[i] += yb[i]
                nxt[i] = c * h * yb[i]
        for i in range(ny):
            lam[i] = out[i]

    @_jit
    def split_map(y, t, dt, h1, kc, P, w, thA, thB, st, res):
        """The two sub-steps of a split step with the first of length h1."""
        ny = y.shape[0]
        for i in range(ny):
            res[i] = y[i]
        if h1 > 0.0:
            rk4(res, t, h1, kc, P, w, True, thA, st)
            for i in range(ny):
                res[i] = st[8, i]
        if dt - h1 > 0.0:
            rk4(res, t + h1, dt - h1, kc, P, w, True, thB, st)
            for i in range(ny):
                res[i] = st[8, i]

    @_jit
    def backward(Y, kc, dt, P, gT, rec_every, w, lam, gk, st, st2, v, vec):
        """Reverse sweep.  gT[r] = dJ/dT of output row r (row r at step r
        rec_every); lam (ny,) ends as dJ/dy_0; gk (N, nd) receives dJ/dkc.
        Work arrays (allocated by the caller): st, st2 (13, ny), v (6, ny),
        vec (3, ny)."""
        n = P.n
        ny = Y.shape[1]
        nst = Y.shape[0] - 1
        Sk, Sc = P.Sk, P.Sc
        ymid = vec[0]
        yp = vec[1]
        ym = vec[2]
        for i in range(ny):
            lam[i] = 0.0
        for s in range(nst - 1, -1, -1):
            if (s + 1) % rec_every == 0:
                r = (s + 1) // rec_every
                if r < gT.shape[0]:
                    for g in range(Sk.shape[0]):
                        a = gT[r, g]
                        if a != 0.0:
                            for i in range(n):
                                lam[i] += Sk[g, i] * a
                                lam[n + i] += Sc[g, i] * a
            t = s * dt
            y = Y[s]
            # the plant's split of a step at a load jump (none without the tool)
            frac, th0, ts, th1 = (load_switch(y, dt, P) if P.loadon
                                  else (-1.0, 0.0, 0.0, 0.0))
            if frac < 0.0:
                rk4_vjp(y, t, dt, kc[s], P, w, False, 0.0, st, lam, gk[s], v)
                continue
            h1 = frac * dt
            thA = 0.5 * (th0 + ts)
            thB = 0.5 * (ts + th1)
            # the state dependence of the split point: dJ/dh1
            eh = 1e-6 * dt
            split_map(y, t, dt, min(h1 + eh, dt), kc[s], P, w, thA, thB, st2, yp)
            split_map(y, t, dt, max(h1 - eh, 0.0), kc[s], P, w, thA, thB, st2, ym)
            hb = 0.0
            for i in range(ny):
                hb += lam[i] * (yp[i] - ym[i])
            hb /= (min(h1 + eh, dt) - max(h1 - eh, 0.0))
            # second sub-step, then the first
            for i in range(ny):
                ymid[i] = y[i]
            if h1 > 0.0:
                rk4(y, t, h1, kc[s], P, w, True, thA, st2)
                for i in range(ny):
                    ymid[i] = st2[8, i]
            if dt - h1 > 0.0:
                rk4_vjp(ymid, t + h1, dt - h1, kc[s], P, w, True, thB, st, lam, gk[s], v)
            if h1 > 0.0:
                rk4_vjp(y, t, h1, kc[s], P, w, True, thA, st, lam, gk[s], v)
            # frac = (theta* - theta_0) / (omega_0 dt): dh1/dq = -bt / omega_0,
            # dh1/dq' = -frac dt bt / omega_0
            om0 = (th1 - th0) / dt
            sp = P.sp
            for i in range(sp[1, 0], sp[1, 1]):
                lam[i] -= hb * P.bt[i] / om0
                lam[n + i] -= hb * frac * dt * P.bt[i] / om0

    _CACHE[key] = AdjointKernels(forward, backward, rhs_vjp)
    return _CACHE[key]


def integration_step(plant, output_period_s: float, control_period_s: float) -> float:
    """The integration step ``plant.simulate`` uses for these periods [s]."""
    base = math.gcd(int(round(output_period_s * 1e9)),
                    int(round(control_period_s * 1e9))) * 1e-9
    return base / math.ceil(base / plant.dt - 1e-9)


class Sensitivity:
    """Segment torques of a run with a per-step command, and their adjoint.

    Parameters
    ----------
    plant : a ``plant.Plant`` (numba kernel); it is reset and stepped here.
    duration_s : run length [s]; output_rate_hz : row rate [Hz] (as
        ``simulate``); control_period_s : the period the command may change
        at [s] (sets the step as ``simulate`` does).

    ``torques(kc)`` runs the plant from standstill with kc (n_steps, nd)
    [N m s/rad] held over each step (the plant clips nothing here: keep kc in
    the device range) and returns the rows' segment torques (n_rows, n_seg)
    [N m], row r at t = r / output_rate_hz (row 0 the standstill);
    ``gradient(gT)`` returns dJ/dkc (n_steps, nd) for dJ/dT = gT of the last
    ``torques`` run.  ``y0``: another initial state (tests).
    ``motor_jacobian``: "closed" (default) takes the motor's products from
    its plug's ``rhs_vjp`` where it has one (the default motor does:
    ``plant.motor.motor_rhs_vjp``), "central" always by central differences
    (the reference; its reverse sweep takes about 1.3x the CPU,
    ``bench/bench_adjoint.py``).
    """

    def __init__(self, plant, duration_s: float, output_rate_hz: float = 2000.0,
                 control_period_s: float = 1e-3, motor_jacobian: str = "closed"):
        if plant.kernel != "numba":
            raise ValueError("the adjoint needs the numba kernel")
        self.plant = plant
        out_period = 1.0 / float(output_rate_hz)
        self.dt = integration_step(plant, out_period, control_period_s)
        plant.dt = self.dt
        self.rec_every = int(round(out_period / self.dt))
        self.n_rows = int(round(duration_s * output_rate_hz)) + 1
        self.n_steps = (self.n_rows - 1) * self.rec_every
        self.steps_per_control = int(round(control_period_s / self.dt))
        P = plant.params
        m = plant.motor
        if motor_jacobian not in ("closed", "central"):
            raise ValueError(f"motor_jacobian must be 'closed' or 'central', not "
                             f"{motor_jacobian!r}")
        vjp = m.rhs_vjp if motor_jacobian == "closed" else None
        self.kern = build(m.rhs, plant.load.torque, m.power or _kernels.no_power, vjp)
        ny = plant.ny
        self.Y = np.zeros((self.n_steps + 1, ny))
        self._kc = np.zeros((self.n_steps, plant.nd))
        self._w = np.zeros((8, max(ny, 2 + plant.nd)))
        self._dummy = np.zeros((1, plant.schema.n_columns))
        self._work = (np.zeros((13, ny)), np.zeros((13, ny)), np.zeros((6, ny)),
                      np.zeros((3, ny)))
        self.P = P
        self.y0 = None

    def initial_state(self) -> np.ndarray:
        """``self.y0`` if set (a full state vector), else the plant's
        standstill state (motor about to be switched on)."""
        if self.y0 is not None:
            return np.array(self.y0, dtype=float)
        self.plant.reset()
        return self.plant.state

    def torques(self, kc: np.ndarray) -> np.ndarray:
        """Segment torques (n_rows, n_seg) [N m] of the run with kc."""
        kc = np.ascontiguousarray(kc, dtype=float).reshape(self.n_steps, self.plant.nd)
        self._kc[:] = kc
        self.Y[0] = self.initial_state()
        self.kern.forward(self.Y, self._kc, self.dt, self.P, self._w, self._dummy)
        n = self.plant.n
        Yr = self.Y[::self.rec_every]
        return Yr[:, :n] @ self.P.Sk.T + Yr[:, n:2 * n] @ self.P.Sc.T

    def gradient(self, gT: np.ndarray) -> np.ndarray:
        """dJ/dkc (n_steps, nd) [J / (N m s/rad)] for dJ/dT = gT (n_rows, n_seg)."""
        gT = np.ascontiguousarray(gT, dtype=float)
        gk = np.zeros((self.n_steps, self.plant.nd))
        lam = np.zeros(self.plant.ny)
        st, st2, v, vec = self._work
        self.kern.backward(self.Y, self._kc, self.dt, self.P, gT, self.rec_every,
                           self._w, lam, gk, st, st2, v, vec)
        return gk
