"""Compiled (numba) RK4 kernel of the coupled plant; see ``plant.py``.

The kernel is built by a factory around the motor and load functions
(numba dispatchers with the signatures of ``motor.motor_rhs`` and
``load.retarding_torque``), so that tests can plug in simple stand-ins with
closed-form answers.  The plain-numpy reference of the very same equations
is ``plant._rhs_numpy``; tests compare the two.

State vector layout (all float64), n = number of generalised coordinates,
nd = number of dampers, ne = number of motor electrical states:

    y[0:n]            q      generalised coordinates [rad]
    y[n:2n]           q'     their rates [rad/s]
    y[2n:2n+nd]       Omega  ring speeds [rad/s]                (eq. 7)
    y[2n+nd:2n+2nd]   k_eff  effective damping coefficients [N m s/rad]
    y[2n+2nd:+ne]     x_e    motor electrical states
    y[-6:]            energy quadratures [J]: motor work int(T_e w_m),
                      load work int(M_r w_r), passive dissipation
                      int(q'.C q'), damper dissipation int(-sum M_D dOmega),
                      electrical input int(p_in), electrical losses int(p_loss)

Auxiliary output ``aux`` after each rhs call: aux[0] = T_e [N m],
aux[1] = M_r [N m], aux[2:2+nd] = damper torques on the shaft M_D [N m].
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

_CACHE: dict = {}


@njit(cache=True)
def no_power(x, t, theta, omega, p, out):
    """Placeholder electrical power function: writes zeros."""
    out[0] = 0.0
    out[1] = 0.0
    out[2] = 0.0


def no_power_py(x, t, theta, omega, p, out):
    out[0] = 0.0
    out[1] = 0.0
    out[2] = 0.0


def build(motor_rhs, retarding_torque, motor_power):
    """Return ``(rhs, record, advance)`` numba kernels for the physics functions.

    ``motor_power(x, t, theta, omega, p, out)`` writes the electrical input
    power [W], stored energy [J] and loss power [W] into out[0:3].
    Compiled once per function triple and cached.
    """
    key = (id(motor_rhs), id(retarding_torque), id(motor_power))
    if key in _CACHE:
        return _CACHE[key]

    @njit(cache=False)
    def rhs(t, y, dy, n, nd, ne, L, bwM, C, bwC, K, bwK, bm, bt, Bd, J,
            lag, Ty, kmax, eps, kcmd, pm, pl, supply, loadon, f, dxe, aux):
        iv = n
        ir = 2 * n
        ik = 2 * n + nd
        ie = 2 * n + 2 * nd
        iw = ie + ne
        # --- motor (eq. 11 and its voltage equations), torque on b_motor
        th_m = 0.0
        om_m = 0.0
        for i in range(n):
            th_m += bm[i] * y[i]
            om_m += bm[i] * y[iv + i]
        if supply:
            Te = motor_rhs(y[ie:ie + ne], t, th_m, om_m, pm, dxe)
            for i in range(ne):
                dy[ie + i] = dxe[i]
            motor_power(y[ie:ie + ne], t, th_m, om_m, pm, dxe)
            dy[iw + 4] = dxe[0]
            dy[iw + 5] = dxe[2]
        else:
            dy[iw + 4] = 0.0
            dy[iw + 5] = 0.0
            Te = 0.0
            for i in range(ne):
                dy[ie + i] = 0.0
        # --- retarding torque of the tool (eq. 12)
        th_r = 0.0
        om_r = 0.0
        for i in range(n):
            th_r += bt[i] * y[i]
            om_r += bt[i] * y[iv + i]
        if loadon:
            Mr = retarding_torque(om_r, th_r, pl)
        else:
            Mr = 0.0
        aux[0] = Te
        aux[1] = Mr
        # --- generalised forces, passive part: f = b_m T_e - b_t M_r - C q' - K q
        pc = 0.0
        for i in range(n):
            s = bm[i] * Te - bt[i] * Mr
            cv = 0.0
            j0 = max(0, i - bwC)
            j1 = min(n, i + bwC + 1)
            for j in range(j0, j1):
                cv += C[i, j] * y[iv + j]
            j0 = max(0, i - bwK)
            j1 = min(n, i + bwK + 1)
            for j in range(j0, j1):
                s -= K[i, j] * y[j]
            f[i] = s - cv
            pc += y[iv + i] * cv
        # --- MR dampers (eqs. 6-7) and the actuator lag
        pd = 0.0
        for d in range(nd):
            w = 0.0
            for i in range(n):
                w += Bd[i, d] * y[iv + i]
            rel = w - y[ir + d]
            k = y[ik + d]
            ty = 0.0
            if Ty[d] > 0.0 and kmax[d] > 0.0:
                ty = Ty[d] * k / kmax[d] * math.tanh(rel / eps)
            md = -(k * rel + ty)
            aux[2 + d] = md
            dy[ir + d] = -md / J[d]
            if lag[d] > 0.0:
                dy[ik + d] = (kcmd[d] - k) / lag[d]
            else:
                dy[ik + d] = 0.0
            pd -= md * rel
            for i in range(n):
                f[i] += Bd[i, d] * md
        # --- M q'' = f, banded Cholesky M = L L^T (forward, back)
        for i in range(n):
            s = f[i]
            for j in range(max(0, i - bwM), i):
                s -= L[i, j] * f[j]
            f[i] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = f[i]
            for j in range(i + 1, min(n, i + bwM + 1)):
                s -= L[j, i] * f[j]
            f[i] = s / L[i, i]
        for i in range(n):
            dy[i] = y[iv + i]
            dy[iv + i] = f[i]
        dy[iw] = Te * om_m
        dy[iw + 1] = Mr * om_r
        dy[iw + 2] = pc
        dy[iw + 3] = pd

    @njit(cache=False)
    def record(t, y, row, n, nd, ne, Cs, Sk, Sc, Imap, aux, kcmd):
        # row layout: t, sensors, rings, segments, T_e, i_a, i_b, M_r, M_D, k_eff, k_cmd
        iv = n
        c = 0
        row[c] = t
        c += 1
        for s in range(Cs.shape[0]):
            acc = 0.0
            for i in range(n):
                acc += Cs[s, i] * y[iv + i]
            row[c] = acc
            c += 1
        for d in range(nd):
            row[c] = y[2 * n + d]
            c += 1
        for s in range(Sk.shape[0]):
            acc = 0.0
            for i in range(n):
                acc += Sk[s, i] * y[i] + Sc[s, i] * y[iv + i]
            row[c] = acc
            c += 1
        row[c] = aux[0]
        c += 1
        ie = 2 * n + 2 * nd
        for a in range(2):
            acc = 0.0
            for i in range(ne):
                acc += Imap[a, i] * y[ie + i]
            row[c] = acc
            c += 1
        row[c] = aux[1]
        c += 1
        for d in range(nd):
            row[c] = aux[2 + d]
            c += 1
        for d in range(nd):
            row[c] = y[2 * n + nd + d]
            c += 1
        for d in range(nd):
            row[c] = kcmd[d]
            c += 1

    @njit(cache=False)
    def advance(y, t0, dt, nsteps, rec, rec_every, rec_start, n, nd, ne, L,
                bwM, C, bwC, K, bwK, bm, bt, Bd, J, lag, Ty, kmax, eps, kcmd,
                pm, pl, supply, loadon, Cs, Sk, Sc, Imap, w):
        """RK4 over nsteps; records every rec_every steps (after the step)
        into rec[rec_start + m] if rec_every > 0.  ``w`` is a (8, ny) work
        array: k1..k4, ytmp, f, dxe, aux.  Returns the number of rows written."""
        ny = y.shape[0]
        k1 = w[0]
        k2 = w[1]
        k3 = w[2]
        k4 = w[3]
        yt = w[4]
        f = w[5]
        dxe = w[6]
        aux = w[7]
        h2 = 0.5 * dt
        nrec = 0
        t = t0
        for s in range(nsteps):
            t = t0 + s * dt
            rhs(t, y, k1, n, nd, ne, L, bwM, C, bwC, K, bwK, bm, bt, Bd, J,
                lag, Ty, kmax, eps, kcmd, pm, pl, supply, loadon, f, dxe, aux)
            for i in range(ny):
                yt[i] = y[i] + h2 * k1[i]
            rhs(t + h2, yt, k2, n, nd, ne, L, bwM, C, bwC, K, bwK, bm, bt, Bd,
                J, lag, Ty, kmax, eps, kcmd, pm, pl, supply, loadon, f, dxe, aux)
            for i in range(ny):
                yt[i] = y[i] + h2 * k2[i]
            rhs(t + h2, yt, k3, n, nd, ne, L, bwM, C, bwC, K, bwK, bm, bt, Bd,
                J, lag, Ty, kmax, eps, kcmd, pm, pl, supply, loadon, f, dxe, aux)
            for i in range(ny):
                yt[i] = y[i] + dt * k3[i]
            rhs(t + dt, yt, k4, n, nd, ne, L, bwM, C, bwC, K, bwK, bm, bt, Bd,
                J, lag, Ty, kmax, eps, kcmd, pm, pl, supply, loadon, f, dxe, aux)
            for i in range(ny):
                y[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            if rec_every > 0 and (s + 1) % rec_every == 0:
                tn = t0 + (s + 1) * dt
                rhs(tn, y, k1, n, nd, ne, L, bwM, C, bwC, K, bwK, bm, bt, Bd,
                    J, lag, Ty, kmax, eps, kcmd, pm, pl, supply, loadon, f,
                    dxe, aux)
                record(tn, y, rec[rec_start + nrec], n, nd, ne, Cs, Sk, Sc,
                       Imap, aux, kcmd)
                nrec += 1
        return nrec

    _CACHE[key] = (rhs, record, advance)
    return _CACHE[key]


def bandwidth(A: np.ndarray, rtol: float = 0.0) -> int:
    """Half bandwidth of a square matrix: max |i - j| over nonzero entries."""
    A = np.asarray(A)
    if A.size == 0:
        return 0
    thr = rtol * np.max(np.abs(A)) if rtol > 0 else 0.0
    i, j = np.nonzero(np.abs(A) > thr)
    return int(np.max(np.abs(i - j))) if i.size else 0
