"""A compiled forward run and adjoint sweep specialised to the receding
horizon's reduced model (issue 22 item 3; docs/control.md section 9.8,
"Decision speed").

The same discrete map as the plant's RK4 kernel (``plant._kernels``'
``advance``) and its adjoint (``plant.adjoint``), for the plant the
horizon model integrates: the (truncated) line in any coordinates with a
dense mass matrix, viscous MR dampers with their actuator lag (eqs. 6-7),
the default alpha-beta induction motor (eq. 11, ``plant.motor``) and eq.
12's tool (``plant.load``), including the split of a step at a load jump
and the state dependence of its split point.  What it leaves out, because
the horizon's torques and gradient do not depend on it:

* the six energy quadratures (their columns of ``Y`` keep the start
  state's values);
* the output rows other than the segment torques (written here directly,
  row r after step r * rec_every);
* the per-step command array: the command is held per interval (``Kint``
  (H, nd), ``spi`` steps each), and dJ/dK is summed per interval here.

The motor is the plant's own (``plant.motor``: ``motor_rhs_py`` and the
closed form of its vector-Jacobian product, ``motor_rhs_vjp_py``, compiled
in; the generic adjoint takes the product by central differences; the
motor's equations are quadratic in its inputs, so both agree to the
differences' round-off); the tool's
M_r(omega_r) derivative keeps the generic adjoint's central difference.
``supply_adj`` False is the reduced motor of ``ReducedHorizonModel``
(``motor_adjoint=False``): the backward sweep re-runs its stages and takes
its products with the supply off, as the generic adjoint does when given
``supply=False``.

Every array is allocated by the caller once (``horizon_fast.
CompiledHorizonModel``); a call allocates nothing.  Units: SI (the plant's).
"""
from __future__ import annotations

import math

from ..plant import _kernels
from ..plant import load as _load
from ..plant import motor as _motor

JUMP_RTOL = _kernels.JUMP_RTOL

#: eq. 12 compiled into the kernels below (the plant's own function, inlined)
_mr = _kernels._jit(_load.retarding_torque_py, None, "always")


def _inline(fn):
    return _kernels._jit(fn, None, "always")


#: eq. 11 and the voltage equations, and their closed-form vector-Jacobian
#: product: the plant's motor functions (``plant.motor``), inlined
_motor_rhs = _inline(_motor.motor_rhs_py)
_motor_vjp = _inline(_motor.motor_rhs_vjp_py)


def _kernel(fn):
    """A called (not inlined) kernel; on disk (``plant.cache``) under the
    code version of the stages it is made of, so that a process loads it
    instead of compiling it again (about 50 s of CPU on this loaded machine)."""
    from ..io import diskcache
    key = None
    root = diskcache.cache_root()
    if root is not None and not diskcache.unusable(root):
        key = diskcache.key_of(("plant", "io", "optimal"), "horizon-kernel", fn.__qualname__)
    return _kernels._jit(fn, key, "never")


@_inline
def phased(pm, t0, pmh):
    """pmh <- the motor's parameter array pm (``MotorParams.as_array``) with
    the supply's phase at the horizon's t = 0 (t0 [s] after switch-on), so
    that the motor's own functions run on the horizon's clock."""
    for i in range(pm.shape[0]):
        pmh[i] = pm[i]
    pmh[_motor.I_PHASE] = pm[_motor.I_PHASE] + pm[_motor.I_WS] * t0


@_inline
def tool_angle_speed(y, n, bt):
    """The tool's (theta_r [rad], omega_r [rad/s]) = (b_tool . q, b_tool . q')."""
    th = 0.0
    om = 0.0
    for i in range(n):
        th += bt[i] * y[i]
        om += bt[i] * y[n + i]
    return th, om


@_inline
def rhs(t, y, dy, kc, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps, pm, pl,
        supply, loadon, freeze, thf, f):
    """dy/dt of the dynamic states (q, q', Omega, k, x_e) at (t, y); f (n,)
    work.  dp (4, nd): J, lag, Ty, kmax.  pm: the motor's parameters with
    the supply's phase at the horizon's t = 0 (``phased``).  Returns nothing."""
    iv = n
    ir = 2 * n
    ik = 2 * n + nd
    ie = 2 * n + 2 * nd
    om_m = 0.0
    for i in range(n):
        om_m += bm[i] * y[iv + i]
    Te = 0.0
    if supply:
        # eq. 11 and the voltage equations: the plant's motor itself, on
        # the horizon's clock (pm's supply phase is the horizon's, ``phased``)
        Te = _motor_rhs(y[ie:ie + 6], t, 0.0, om_m, pm, dy[ie:ie + 6])
    else:
        for i in range(6):
            dy[ie + i] = 0.0
    Mr = 0.0
    if loadon:
        th_r, om_r = tool_angle_speed(y, n, bt)
        Mr = _mr(om_r, thf if freeze else th_r, pl)
    for i in range(n):
        a = 0.0
        for j in range(n):
            a -= Kq[i, j] * y[j]
        c = 0.0
        for j in range(n):
            c += C[i, j] * y[iv + j]
        f[i] = a - c + bm[i] * Te - bt[i] * Mr
    for d in range(nd):
        w = 0.0
        for i in range(n):
            w += Bd[i, d] * y[iv + i]
        rel = w - y[ir + d]
        k = y[ik + d]
        ty = 0.0
        if dp[2, d] > 0.0 and dp[3, d] > 0.0:
            ty = dp[2, d] * k / dp[3, d] * math.tanh(rel / eps)
        md = -(k * rel + ty)
        lag = dp[1, d]
        dy[ik + d] = (kc[d] - k) / lag if lag > 0.0 else 0.0
        dy[ir + d] = -md / dp[0, d]
        for i in range(n):
            f[i] += Bd[i, d] * md
    for i in range(n):
        dy[i] = y[iv + i]
        a = 0.0
        for j in range(n):
            a += Minv[i, j] * f[j]
        dy[iv + i] = a


@_kernel
def rk4(y, t, h, kc, nyd, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps, pm, pl,
        supply, loadon, freeze, thf, st, f):
    """One RK4 step from y (not modified): stage states st[0:4], slopes
    st[4:8], the result st[8] (the dynamic states, nyd of them)."""
    for stg in range(4):
        c = 0.0 if stg == 0 else (h if stg == 3 else 0.5 * h)
        ts = t if stg == 0 else (t + h if stg == 3 else t + 0.5 * h)
        if stg == 0:
            for i in range(nyd):
                st[0, i] = y[i]
        else:
            for i in range(nyd):
                st[stg, i] = y[i] + c * st[3 + stg, i]
        rhs(ts, st[stg], st[4 + stg], kc, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps, pm, pl,
            supply, loadon, freeze, thf, f)
    for i in range(nyd):
        st[8, i] = y[i] + h / 6.0 * (st[4, i] + 2.0 * st[5, i] + 2.0 * st[6, i] + st[7, i])


@_inline
def load_switch(y, dt, n, bt, pl):
    """``plant._kernels``' load_switch: (frac, th0, th_star, th1) of the
    coming step, frac < 0 without a jump of M_r."""
    th0, om0 = tool_angle_speed(y, n, bt)
    th1 = th0 + om0 * dt
    if om0 <= 0.0:
        return -1.0, th0, th0, th1
    m0 = _mr(om0, th0, pl)
    m1 = _mr(om0, th1, pl)
    if abs(m1 - m0) <= JUMP_RTOL * max(abs(m0), abs(m1)):
        return -1.0, th0, th0, th1
    a = th0
    b = th1
    for it in range(60):
        c = 0.5 * (a + b)
        if c == a or c == b:
            break
        mc = _mr(om0, c, pl)
        if abs(mc - m0) < abs(mc - m1):
            a = c
        else:
            b = c
    ts = 0.5 * (a + b)
    return (ts - th0) / (th1 - th0), th0, ts, th1


@_kernel
def forward(Y, T, Kint, spi, rec_every, dt, t0, n, nd, Minv, C, Kq, bm, bt, Bd, Sk, Sc,
            dp, eps, pm, pl, supply, loadon, st, f, pmh):
    """Y[s + 1] = the plant's RK4 step from Y[s] (Y[0] given), s < Y.shape[0]
    - 1, with the command Kint[s // spi] (N m s/rad); T[r] = the segment
    torques (S_k q + S_c q') [N m] of Y[r rec_every].  t0: the horizon's
    start time since switch-on [s] (the supply's phase); pmh (N_PARAMS,)
    work (``phased``)."""
    nyd = 2 * n + 2 * nd + 6
    ny = Y.shape[1]
    phased(pm, t0, pmh)
    for g in range(Sk.shape[0]):
        a = 0.0
        for i in range(n):
            a += Sk[g, i] * Y[0, i] + Sc[g, i] * Y[0, n + i]
        T[0, g] = a
    for s in range(Y.shape[0] - 1):
        y = Y[s + 1]
        for i in range(ny):
            y[i] = Y[s, i]
        kc = Kint[s // spi]
        t = s * dt
        frac = -1.0
        th0 = 0.0
        ts = 0.0
        th1 = 0.0
        if loadon:
            frac, th0, ts, th1 = load_switch(y, dt, n, bt, pl)
        nsub = 1
        h1 = dt
        if frac >= 0.0:
            nsub = 2
            h1 = frac * dt
        for sub in range(nsub):
            if nsub == 1:
                ta, ha, fz, thz = t, dt, False, 0.0
            elif sub == 0:
                ta, ha, fz, thz = t, h1, True, 0.5 * (th0 + ts)
            else:
                ta, ha, fz, thz = t + h1, dt - h1, True, 0.5 * (ts + th1)
            if ha > 0.0:
                rk4(y, ta, ha, kc, nyd, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps, pmh, pl,
                    supply, loadon, fz, thz, st, f)
                for i in range(nyd):
                    y[i] = st[8, i]
        if (s + 1) % rec_every == 0:
            r = (s + 1) // rec_every
            if r < T.shape[0]:
                for g in range(Sk.shape[0]):
                    a = 0.0
                    for i in range(n):
                        a += Sk[g, i] * y[i] + Sc[g, i] * y[n + i]
                    T[r, g] = a


@_inline
def rhs_vjp(t, y, ab, yb, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps, pm, pl,
            supply, loadon, freeze, thf, fb, gm):
    """yb += (df/dy)^T ab at (t, y) (the dynamic states); the command's part
    (ab[k_d] / lag_d) is the caller's.  Work: fb (n,), gm (8,)."""
    iv = n
    ir = 2 * n
    ik = 2 * n + nd
    ie = 2 * n + 2 * nd
    # fbar = M^-T ab_v
    for i in range(n):
        a = 0.0
        for j in range(n):
            a += Minv[j, i] * ab[iv + j]
        fb[i] = a
    for i in range(n):
        yb[iv + i] += ab[i]
    for i in range(n):
        for j in range(n):
            yb[iv + j] -= C[i, j] * fb[i]
            yb[j] -= Kq[i, j] * fb[i]
    for d in range(nd):
        w = 0.0
        mb = 0.0
        for i in range(n):
            w += Bd[i, d] * y[iv + i]
            mb += Bd[i, d] * fb[i]
        mb -= ab[ir + d] / dp[0, d]
        rel = w - y[ir + d]
        k = y[ik + d]
        dmdk = -rel
        dmdr = -k
        if dp[2, d] > 0.0 and dp[3, d] > 0.0:
            th = math.tanh(rel / eps)
            dmdk -= dp[2, d] / dp[3, d] * th
            dmdr -= dp[2, d] * k / dp[3, d] * (1.0 - th * th) / eps
        yb[ik + d] += mb * dmdk
        if dp[1, d] > 0.0:
            yb[ik + d] -= ab[ik + d] / dp[1, d]
        rb = mb * dmdr
        for i in range(n):
            yb[iv + i] += Bd[i, d] * rb
        yb[ir + d] -= rb
    if supply:
        # the motor's products: the plant's closed form (``motor.motor_rhs_vjp``)
        teb = 0.0
        om_m = 0.0
        for i in range(n):
            teb += bm[i] * fb[i]
            om_m += bm[i] * y[iv + i]
        _motor_vjp(y[ie:ie + 6], t, 0.0, om_m, pm, ab[ie:ie + 6], teb, gm)
        for i in range(6):
            yb[ie + i] += gm[i]
        for i in range(n):
            yb[iv + i] += bm[i] * gm[7]
    if loadon:
        mrb = 0.0
        for i in range(n):
            mrb -= bt[i] * fb[i]
        th_r, om_r = tool_angle_speed(y, n, bt)
        tha = thf if freeze else th_r
        h = 1e-6 * max(1.0, abs(om_r))
        g = (_mr(om_r + h, tha, pl) - _mr(om_r - h, tha, pl)) / (2.0 * h) * mrb
        for i in range(n):
            yb[iv + i] += bt[i] * g


@_kernel
def rk4_vjp(y, t, h, kc, nyd, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps, pm, pl,
            supply, loadon, freeze, thf, st, lam, gk, f):
    """lam <- (dy+/dy)^T lam, gk (nd,) += (dy+/dkc)^T lam (one RK4 step;
    st (13, ny) work: the re-run stages, then kb, yb, out, nxt)."""
    ik = 2 * n + nd
    rk4(y, t, h, kc, nyd, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps, pm, pl,
        supply, loadon, freeze, thf, st, f)
    kb = st[9]
    yb = st[10]
    out = st[11]
    nxt = st[12]
    for i in range(nyd):
        out[i] = lam[i]
        nxt[i] = 0.0
    for stg in range(3, -1, -1):
        bw = 1.0 / 6.0 if (stg == 0 or stg == 3) else 2.0 / 6.0
        for i in range(nyd):
            kb[i] = h * bw * lam[i] + nxt[i]
            yb[i] = 0.0
        for d in range(nd):
            if dp[1, d] > 0.0:
                gk[d] += kb[ik + d] / dp[1, d]
        c = 0.0 if stg == 0 else (1.0 if stg == 3 else 0.5)
        rhs_vjp(t + c * h, st[stg], kb, yb, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps, pm,
                pl, supply, loadon, freeze, thf, f, st[8])
        for i in range(nyd):
            out[i] += yb[i]
            nxt[i] = c * h * yb[i]
    for i in range(nyd):
        lam[i] = out[i]


@_kernel
def split_map(y, t, dt, h1, kc, nyd, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps, pm, pl,
              supply, loadon, thA, thB, st, f, res):
    """The two sub-steps of a split step, the first of length h1, into res."""
    for i in range(nyd):
        res[i] = y[i]
    if h1 > 0.0:
        rk4(res, t, h1, kc, nyd, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps, pm, pl,
            supply, loadon, True, thA, st, f)
        for i in range(nyd):
            res[i] = st[8, i]
    if dt - h1 > 0.0:
        rk4(res, t + h1, dt - h1, kc, nyd, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps, pm, pl,
            supply, loadon, True, thB, st, f)
        for i in range(nyd):
            res[i] = st[8, i]


@_kernel
def backward(Y, gT, Kint, spi, rec_every, dt, t0, n, nd, Minv, C, Kq, bm, bt, Bd, Sk, Sc,
             dp, eps, pm, pl, supply, loadon, gK, lam, st, st2, vec, f, pmh):
    """The reverse sweep of ``forward``'s run Y: gK (H, nd) = dJ/dKint for
    dJ/dT = gT (rows as ``forward``'s T); lam (ny,) ends as dJ/dY[0] (the
    dynamic states).  ``supply`` False: the reduced motor (module
    docstring).  Work: st, st2 (13, ny), vec (3, ny), f (n,), pmh (N_PARAMS,)."""
    nyd = 2 * n + 2 * nd + 6
    nst = Y.shape[0] - 1
    phased(pm, t0, pmh)
    ymid = vec[0]
    yp = vec[1]
    ym = vec[2]
    for i in range(lam.shape[0]):
        lam[i] = 0.0
    for i in range(gK.shape[0]):
        for d in range(nd):
            gK[i, d] = 0.0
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
        kc = Kint[s // spi]
        gk = gK[s // spi]
        frac = -1.0
        th0 = 0.0
        ts = 0.0
        th1 = 0.0
        if loadon:
            frac, th0, ts, th1 = load_switch(y, dt, n, bt, pl)
        if frac < 0.0:
            rk4_vjp(y, t, dt, kc, nyd, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps, pmh, pl,
                    supply, loadon, False, 0.0, st, lam, gk, f)
            continue
        h1 = frac * dt
        thA = 0.5 * (th0 + ts)
        thB = 0.5 * (ts + th1)
        eh = 1e-6 * dt
        split_map(y, t, dt, min(h1 + eh, dt), kc, nyd, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps,
                  pmh, pl, supply, loadon, thA, thB, st2, f, yp)
        split_map(y, t, dt, max(h1 - eh, 0.0), kc, nyd, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps,
                  pmh, pl, supply, loadon, thA, thB, st2, f, ym)
        hb = 0.0
        for i in range(nyd):
            hb += lam[i] * (yp[i] - ym[i])
        hb /= (min(h1 + eh, dt) - max(h1 - eh, 0.0))
        # the state after the first sub-step (split_map's first half)
        split_map(y, t, h1, h1, kc, nyd, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps, pmh, pl,
                  supply, loadon, thA, thB, st2, f, ymid)
        if dt - h1 > 0.0:
            rk4_vjp(ymid, t + h1, dt - h1, kc, nyd, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps, pmh,
                    pl, supply, loadon, True, thB, st, lam, gk, f)
        if h1 > 0.0:
            rk4_vjp(y, t, h1, kc, nyd, n, nd, Minv, C, Kq, bm, bt, Bd, dp, eps, pmh, pl,
                    supply, loadon, True, thA, st, lam, gk, f)
        om0 = (th1 - th0) / dt
        for i in range(n):
            lam[i] -= hb * bt[i] / om0
            lam[n + i] -= hb * frac * dt * bt[i] / om0
