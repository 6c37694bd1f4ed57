"""Compiled (numba) RK4 kernel of the coupled plant; see ``plant.py``.

The kernel is built by a factory around the motor and load functions
(numba dispatchers with the signatures of ``motor.motor_rhs`` and
``load.retarding_torque``), so that tests can plug in simple stand-ins with
closed-form answers.  The plain-numpy reference of the very same equations
is ``plant.rhs_numpy``; tests compare the two.

Every kernel receives the plant's constant data as one frozen bundle,
``KernelParams`` (a NamedTuple numba passes as one argument); the mutable
parts are the state ``y``, the held command ``kcmd`` and the work array.
The output row is laid out by the schema (``io.channels``): ``record``
writes channel ``c`` from column ``P.cols[c]`` on.

State vector layout (all float64), n = number of generalised coordinates,
nd = number of dampers, ne = number of motor electrical states:

    y[0:n]            q      generalised coordinates [rad]
    y[n:2n]           q'     their rates [rad/s]
    y[2n:2n+nd]       Omega  ring speeds [rad/s]                (eq. 7)
    y[2n+nd:2n+2nd]   k_eff  effective damping coefficients [N m s/rad]
                             (a bingham damper: its coil current I [A])
    y[2n+2nd:+ne]     x_e    motor electrical states
    y[-6:]            energy quadratures [J]: motor work int(T_e w_m),
                      load work int(M_r w_r), passive dissipation
                      int(q'.C q'), damper dissipation int(-sum M_D dOmega),
                      electrical input int(p_in), electrical losses int(p_loss)

The held command ``kcmd`` has 3 nd entries: the commanded k [N m s/rad]
(the viscous dampers' command, recorded as k_command), the bingham dampers'
current set-points i_cmd [A] and their engagement (1 on, 0 "off": no torque,
the rings decoupled as in the paper's uncontrolled rig).  A kernel that only
drives viscous dampers may be given the first nd entries alone.

Auxiliary output ``aux`` after each rhs call: aux[0] = T_e [N m],
aux[1] = M_r [N m], aux[2:2+nd] = damper torques on the shaft M_D [N m].
"""
from __future__ import annotations

import hashlib
import math
from typing import NamedTuple

import numba
import numpy as np
from numba import njit

from ..io.channels import INDEX as _CH

# columns of the output row, by channel (the order is the schema's)
_T = _CH["t"]
_SENS = _CH["sensor_speeds"]
_RING = _CH["ring_speeds"]
_SEG = _CH["segment_torques"]
_TE = _CH["motor_torque"]
_CUR = _CH["motor_currents"]
_MR = _CH["retarding_torque"]
_MD = _CH["damper_torques"]
_KEFF = _CH["k_effective"]
_KCMD = _CH["k_command"]


class KernelParams(NamedTuple):
    """The plant's constant data, as the compiled kernels take it (one argument).

    n, nd, ne : generalised coordinates, dampers, motor electrical states.
    M, Minv : (n, n) mass matrix and its inverse [kg m^2] (numpy reference).
    L, bwM : Cholesky factor of M (lower) and its half bandwidth.
    C, bwC, K, bwK : passive damping [N m s/rad] and stiffness [N m/rad]
        with their half bandwidths.
    bm, bt : (n,) motor and tool torque distribution (b_motor, b_tool).
    Bd : (n, nd) damper columns; sp : (2 + nd, 2) nonzero spans of bm, bt, Bd.
    J, lag, Ty, kmax : (nd,) ring inertia [kg m^2], actuator lag [s], Bingham
        yield torque at k_max [N m], k_max [N m s/rad]; eps : yield-sign
        regularisation speed [rad/s].
    act : (nd,) int64 actuator model per damper (0 viscous, eq. 6; 1 bingham,
        ``model.actuator``); mr : (nd, 9) the bingham dampers' parameter rows
        (``actuator.MR_COLUMNS``; zeros for viscous ones).
    pm, pl : motor and load parameter arrays; supply, loadon : switches.
    Cs, Sk, Sc : sensor (n_s, n), segment stiffness and Voigt rows (n_seg, n).
    Imap : (2, ne) stator currents from the electrical state.
    cols : (n_channels + 1,) int64 first column of each output channel.
    """

    n: int
    nd: int
    ne: int
    M: np.ndarray
    Minv: np.ndarray
    L: np.ndarray
    bwM: int
    C: np.ndarray
    bwC: int
    K: np.ndarray
    bwK: int
    bm: np.ndarray
    bt: np.ndarray
    Bd: np.ndarray
    sp: np.ndarray
    J: np.ndarray
    lag: np.ndarray
    Ty: np.ndarray
    kmax: np.ndarray
    eps: float
    act: np.ndarray
    mr: np.ndarray
    pm: np.ndarray
    pl: np.ndarray
    supply: bool
    loadon: bool
    Cs: np.ndarray
    Sk: np.ndarray
    Sc: np.ndarray
    Imap: np.ndarray
    cols: np.ndarray

_CACHE: dict = {}


def _jit(fn, disk_key: str | None = None, inline: str = "never"):
    """njit without numba's reference-counting runtime (NRT).

    The kernels allocate nothing; with NRT on, every call of the rhs
    increfs/decrefs its ~20 array arguments (atomic operations), which was
    measured to cost ~2 us per RK4 step, 7x the arithmetic of the modal
    line.  ``_nrt`` is a numba compiler flag (numba 0.68 pinned); if a
    numba version rejects it the kernels fall back to the default.
    ``disk_key``: keep the compiled code in numba's on-disk cache under
    this key (``kernel_cache.enable``); None compiles in memory only.
    ``inline="always"``: numba inlines its body into every njit caller (the
    rhs into the RK4 step, the step into ``advance``: no call passing the
    ~30 arrays of ``KernelParams`` per stage; measured 13 % of the kernel).
    """
    try:
        disp = njit(cache=False, _nrt=False, inline=inline)(fn)
    except (TypeError, KeyError, ValueError):  # pragma: no cover
        disp = njit(cache=False, inline=inline)(fn)
    if disk_key is not None:
        from . import cache as kernel_cache
        kernel_cache.enable(disp, disk_key)
    return disp

_jit_module = _jit


def _inlined(fn):
    """A numba dispatcher recompiled with ``inline="always"`` (its other
    options kept), so the kernels compile its body into theirs instead of
    calling it: measured 5 % of the kernel (motor, power and tool torque
    inlined into the rhs, bit-identical: the same operations in the same
    order, no fast-math).  ``fn`` itself if it is not a numba dispatcher."""
    py = getattr(fn, "py_func", None)
    opts = getattr(fn, "targetoptions", None)
    if py is None or opts is None:
        return fn
    opts = dict(opts, inline="always")
    opts.pop("nopython", None)           # implied by njit (which warns on it)
    opts.setdefault("_nrt", False)
    try:
        return njit(**opts)(py)
    except (TypeError, KeyError, ValueError):  # pragma: no cover - another numba
        return fn

def entry_point(dispatcher, args):
    """The compiled code of ``dispatcher`` for the types of ``args``, as a
    plain callable (numba's ``overloads[signature].entry_point``), compiling
    it first if need be; ``dispatcher`` itself if numba does not offer it.

    A dispatcher call resolves the types of its arguments every time: for
    the ~30 arrays of ``KernelParams`` that was measured at ~8 us per call
    (bench/bench_gym.py), 1 us through the entry point.  The entry point
    converts its arguments by the signature it was compiled for, unchecked:
    a caller must pass the same types every time (the plant's own arrays,
    C-contiguous float64 rows, Python ints and floats)."""
    try:
        sig = tuple(numba.typeof(a) for a in args)
        cres = dispatcher.overloads.get(sig)
        if cres is None:
            dispatcher.compile(sig)
            cres = dispatcher.overloads[sig]
        return cres.entry_point
    except Exception:  # pragma: no cover - another numba: the dispatcher
        return dispatcher


#: a change of M_r with the tool angle alone (frozen speed) larger than this
#: fraction of |M_r| within one step is treated as a jump (eq. 12's sgn)
JUMP_RTOL = 0.1


@njit(cache=False, inline="always")
def cholesky_solve(L, bw, n, f):
    """f[:n] <- (L L^T)^-1 f[:n] in place, L lower with half bandwidth bw."""
    for i in range(n):
        s = f[i]
        for j in range(max(0, i - bw), i):
            s -= L[i, j] * f[j]
        f[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = f[i]
        for j in range(i + 1, min(n, i + bw + 1)):
            s -= L[j, i] * f[j]
        f[i] = s / L[i, i]


@njit(cache=True)
def no_power(x, t, theta, omega, p, out):
    """Placeholder electrical power function: writes zeros."""
    out[0] = 0.0
    out[1] = 0.0
    out[2] = 0.0


@njit(cache=False, inline="always")
def bingham_k_equivalent(y, d, kcmd, P):
    """The viscous coefficient with a bingham damper's torque, -M_D / slip
    [N m s/rad] (k_off + T_y / omega_s at zero slip); 0 while "off"."""
    n, nd, mr = P.n, P.nd, P.mr
    w = 0.0
    for i in range(P.sp[2 + d, 0], P.sp[2 + d, 1]):
        w += P.Bd[i, d] * y[n + i]
    rel = w - y[2 * n + d]
    ty = mr[d, 1] * math.tanh(mr[d, 2] * abs(y[2 * n + nd + d]))
    x = rel / mr[d, 8]
    if abs(x) > 1e-4:
        th = math.tanh(x) / rel
    else:
        th = (1.0 - x * x / 3.0) / mr[d, 8]
    return kcmd[2 * nd + d] * (mr[d, 0] + ty * th)


def no_power_py(x, t, theta, omega, p, out):
    out[0] = 0.0
    out[1] = 0.0
    out[2] = 0.0


def structure(P: KernelParams) -> tuple:
    """The integer and boolean structure of a plant's ``KernelParams``, the
    ``shape`` of a specialised ``build``: (n, nd, ne, bwM, bwC, bwK, the
    spans ``sp`` as a tuple of (first, last + 1), the actuator model per
    damper, supply, loadon).  Hashable; two plants with equal structures
    can share one specialised kernel (their arrays stay arguments)."""
    return (int(P.n), int(P.nd), int(P.ne), int(P.bwM), int(P.bwC), int(P.bwK),
            tuple((int(a), int(b)) for a, b in np.asarray(P.sp)),
            tuple(int(a) for a in np.asarray(P.act)), bool(P.supply), bool(P.loadon))


def build(motor_rhs, retarding_torque, motor_power, shape: tuple | None = None):
    """Return the ``Kernels`` (numba) for the physics functions.

    ``motor_power(x, t, theta, omega, p, out)`` writes the electrical input
    power [W], stored energy [J] and loss power [W] into out[0:3].
    Compiled once per function triple (and ``shape``) and cached.

    ``shape``: None, the generic kernels, which read the sizes, bandwidths,
    spans, actuator models and switches from ``P`` at run time; or a
    plant's ``structure(P)``, compiled into the derivative and the RK4 step
    as constants (numba freezes a closure's ints and tuples): the loops
    over the 11 modes, the bands and the 38 states then have fixed trip
    counts that LLVM unrolls, and the dead branches (bingham or viscous,
    supply, load) are dropped.  The same operations in the same order, no
    fast-math: the results are the generic kernels' to the bit (tested),
    2x faster per RK4 step on the hybrid line.  Such kernels must only be
    called with a ``P`` of that structure (``Plant`` checks).
    """
    key = (id(motor_rhs), id(retarding_torque), id(motor_power), shape)
    SPEC = shape is not None
    if SPEC:
        N, ND, NE, BWM, BWC, BWK, SP, ACT, SUP, LON = shape
    else:   # placeholders of the same types, in branches compiled away
        N, ND, NE, BWM, BWC, BWK, SP, ACT, SUP, LON = (
            -1, -1, -1, -1, -1, -1, ((0, 0),), (0,), False, False)
    if key in _CACHE:
        return _CACHE[key]
    # the physics compiled into the rhs (inlined), not called (the disk key
    # below names the functions given)
    motor_rhs_in, retarding_torque_in, motor_power_in = (
        _inlined(f) for f in (motor_rhs, retarding_torque, motor_power))
    from . import cache as kernel_cache
    dk = kernel_cache.disk_key(motor_rhs, retarding_torque, motor_power)
    if dk is not None and SPEC:   # a key (and folder) of its own per structure
        dk = hashlib.sha256((dk + repr(shape)).encode()).hexdigest()

    def _jit(fn, _dk=dk, inline="never"):  # the module's _jit, with the triple's disk key
        return _jit_module(fn, _dk, inline)

    def _jit_inline(fn):
        return _jit(fn, inline="always")

    def _rhs_of(full):
        # full=False (a compile-time constant): only aux (T_e, M_r, M_D), the
        # row's inputs, with the same expressions in the same order as the
        # full rhs; dy and f are scratch.  The rows' rhs was ~5 % of advance.
        def rhs_body(t, y, dy, kcmd, P, f, dxe, aux, freeze, thf):
            if SPEC:
                n, nd, ne = N, ND, NE
                bwM, bwC, bwK = BWM, BWC, BWK
                supply, loadon = SUP, LON
                s0a, s0b, s1a, s1b = SP[0][0], SP[0][1], SP[1][0], SP[1][1]
            else:
                n, nd, ne = P.n, P.nd, P.ne
                bwM, bwC, bwK = P.bwM, P.bwC, P.bwK
                supply, loadon = P.supply, P.loadon
                s0a, s0b, s1a, s1b = P.sp[0, 0], P.sp[0, 1], P.sp[1, 0], P.sp[1, 1]
            L, C, K = P.L, P.C, P.K
            bm, bt, Bd, sp = P.bm, P.bt, P.Bd, P.sp
            J, lag, Ty, kmax, eps = P.J, P.lag, P.Ty, P.kmax, P.eps
            pm, pl = P.pm, P.pl
            iv = n
            ir = 2 * n
            ik = 2 * n + nd
            ie = 2 * n + 2 * nd
            iw = ie + ne
            # --- motor (eq. 11 and its voltage equations), torque on b_motor
            th_m = 0.0
            om_m = 0.0
            for i in range(s0a, s0b):
                th_m += bm[i] * y[i]
                om_m += bm[i] * y[iv + i]
            if supply:
                Te = motor_rhs_in(y[ie:ie + ne], t, th_m, om_m, pm, dxe)
                for i in range(ne):
                    dy[ie + i] = dxe[i]
                if full:
                    motor_power_in(y[ie:ie + ne], t, th_m, om_m, pm, dxe)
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
            for i in range(s1a, s1b):
                th_r += bt[i] * y[i]
                om_r += bt[i] * y[iv + i]
            if loadon:
                # freeze: a step split at a load discontinuity evaluates the
                # tool-angle dependence at one angle per sub-step (see advance)
                Mr = retarding_torque_in(om_r, thf if freeze else th_r, pl)
            else:
                Mr = 0.0
            aux[0] = Te
            aux[1] = Mr
            # --- generalised forces, passive part: f = b_m T_e - b_t M_r - C q' - K q
            # Column-wise (j outer): every row's sum still runs over its band in
            # ascending j from 0.0, so each f[i] and (C q')_i is the row-wise
            # loop's to the bit, but the n rows' sums are independent chains
            # (the row-wise loop waited on one add per product).  (C q')_i is
            # held in dy[iv + i] until the accelerations overwrite it.
            pc = 0.0
            if full:
                for i in range(n):
                    f[i] = 0.0
                    dy[iv + i] = 0.0
                for j in range(n):
                    vj = y[iv + j]
                    for i in range(max(0, j - bwC), min(n, j + bwC + 1)):
                        dy[iv + i] += C[i, j] * vj
                for j in range(n):
                    qj = y[j]
                    for i in range(max(0, j - bwK), min(n, j + bwK + 1)):
                        f[i] -= K[i, j] * qj
                for i in range(n):
                    cv = dy[iv + i]
                    f[i] = f[i] - cv
                    pc += y[iv + i] * cv
                for i in range(s0a, s0b):
                    f[i] += bm[i] * Te
                for i in range(s1a, s1b):
                    f[i] -= bt[i] * Mr
            # --- MR dampers (eqs. 6-7) and the actuator lag
            pd = 0.0
            for d in range(nd):
                if SPEC:
                    da, db, ad = SP[2 + d][0], SP[2 + d][1], ACT[d]
                else:
                    da, db, ad = sp[2 + d, 0], sp[2 + d, 1], P.act[d]
                w = 0.0
                for i in range(da, db):
                    w += Bd[i, d] * y[iv + i]
                rel = w - y[ir + d]
                if ad == 1:
                    # current-driven drum (model.actuator): Bingham torque of the
                    # coil current, the coil's L/R with the amplifier's limit
                    mr = P.mr
                    cur = y[ik + d]
                    on = kcmd[2 * nd + d]
                    ty = mr[d, 1] * math.tanh(mr[d, 2] * abs(cur))
                    md = -on * (mr[d, 0] * rel + ty * math.tanh(rel / mr[d, 8]))
                    ic = kcmd[nd + d]
                    vo = mr[d, 4] * ic + mr[d, 6] * (ic - cur)
                    if vo > mr[d, 7]:
                        vo = mr[d, 7]
                    elif vo < -mr[d, 7]:
                        vo = -mr[d, 7]
                    dy[ik + d] = (vo - mr[d, 4] * cur) / mr[d, 5]
                else:
                    k = y[ik + d]
                    ty = 0.0
                    if Ty[d] > 0.0 and kmax[d] > 0.0:
                        ty = Ty[d] * k / kmax[d] * math.tanh(rel / eps)
                    md = -(k * rel + ty)
                    if lag[d] > 0.0:
                        dy[ik + d] = (kcmd[d] - k) / lag[d]
                    else:
                        dy[ik + d] = 0.0
                aux[2 + d] = md
                dy[ir + d] = -md / J[d]
                pd -= md * rel
                if full:
                    for i in range(da, db):
                        f[i] += Bd[i, d] * md
            # --- M q'' = f, banded Cholesky M = L L^T (forward, back)
            if full:
                cholesky_solve(L, bwM, n, f)
                for i in range(n):
                    dy[i] = y[iv + i]
                    dy[iv + i] = f[i]
            dy[iw] = Te * om_m
            dy[iw + 1] = Mr * om_r
            dy[iw + 2] = pc
            dy[iw + 3] = pd

        return rhs_body

    rhs = _jit(_rhs_of(True), inline="always")
    # in memory only: its code object is the full rhs's (the cache's index
    # key names the code, not the closure's cells); only ever inlined
    rhs_aux = _jit_module(_rhs_of(False), None, "always")

    @_jit
    def record(t, y, row, kcmd, P, aux):
        """One output row at the state y (columns from the schema, P.cols)."""
        n, nd, ne = P.n, P.nd, P.ne
        Cs, Sk, Sc, Imap, cols = P.Cs, P.Sk, P.Sc, P.Imap, P.cols
        iv = n
        row[cols[_T]] = t
        c = cols[_SENS]
        for s in range(Cs.shape[0]):
            acc = 0.0
            for i in range(n):
                acc += Cs[s, i] * y[iv + i]
            row[c + s] = acc
        c = cols[_RING]
        for d in range(nd):
            row[c + d] = y[2 * n + d]
        c = cols[_SEG]
        for s in range(Sk.shape[0]):
            acc = 0.0
            for i in range(n):
                acc += Sk[s, i] * y[i] + Sc[s, i] * y[iv + i]
            row[c + s] = acc
        row[cols[_TE]] = aux[0]
        ie = 2 * n + 2 * nd
        c = cols[_CUR]
        for a in range(2):
            acc = 0.0
            for i in range(ne):
                acc += Imap[a, i] * y[ie + i]
            row[c + a] = acc
        row[cols[_MR]] = aux[1]
        for d in range(nd):
            row[cols[_MD] + d] = aux[2 + d]
            if P.act[d] == 1:
                row[cols[_KEFF] + d] = bingham_k_equivalent(y, d, kcmd, P)
            else:
                row[cols[_KEFF] + d] = y[2 * n + nd + d]
            row[cols[_KCMD] + d] = kcmd[d]

    @_jit
    def sample_row(t, y, row, kcmd, P, w):
        """The output row at the current state (the rhs for T_e, M_r, M_D)."""
        rhs_aux(t, y, w[0], kcmd, P, w[5], w[6], w[7], False, 0.0)
        record(t, y, row, kcmd, P, w[7])

    @_jit_inline
    def step(y, t, h, kcmd, P, w, freeze, thf):
        """One classical RK4 step of length h from (t, y), in place.

        w[0:4] hold the stage derivatives k1..k4, w[4] the stage state."""
        ny = 2 * N + 2 * ND + NE + 6 if SPEC else y.shape[0]
        yt = w[4]
        for i in range(ny):
            yt[i] = y[i]
        for st in range(4):
            ts = t if st == 0 else (t + h if st == 3 else t + 0.5 * h)
            if st > 0:
                c = h if st == 3 else 0.5 * h
                kp = w[st - 1]
                for i in range(ny):
                    yt[i] = y[i] + c * kp[i]
            rhs(ts, yt, w[st], kcmd, P, w[5], w[6], w[7], freeze, thf)
        k1 = w[0]
        k2 = w[1]
        k3 = w[2]
        k4 = w[3]
        for i in range(ny):
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])

    @_jit
    def load_switch(y, dt, P):
        """Fraction of the coming step at which the tool torque jumps.

        Returns (frac, th0, th_star, th1); frac < 0: no jump in this step.
        The tool angle is extrapolated linearly over the step and the jump
        (a change of M_r with the angle alone, at frozen speed) is located
        by bisection.
        """
        n, bt, sp, pl = P.n, P.bt, P.sp, P.pl
        th0 = 0.0
        om0 = 0.0
        for i in range(sp[1, 0], sp[1, 1]):
            th0 += bt[i] * y[i]
            om0 += bt[i] * y[n + i]
        th1 = th0 + om0 * dt
        if om0 <= 0.0:
            return -1.0, th0, th0, th1
        m0 = retarding_torque_in(om0, th0, pl)
        m1 = retarding_torque_in(om0, th1, pl)
        if abs(m1 - m0) <= JUMP_RTOL * max(abs(m0), abs(m1)):
            return -1.0, th0, th0, th1
        a = th0
        b = th1
        for it in range(60):
            c = 0.5 * (a + b)
            if c == a or c == b:
                break
            mc = retarding_torque_in(om0, c, pl)
            if abs(mc - m0) < abs(mc - m1):
                a = c
            else:
                b = c
        ts = 0.5 * (a + b)
        return (ts - th0) / (th1 - th0), th0, ts, th1

    @_jit
    def advance(y, t_base, step0, dt, nsteps, rec, rec_every, rec_phase, rec_start,
                kcmd, P, w):
        """RK4 over nsteps from t = t_base + step0 dt; records every rec_every
        steps (after the step) into rec[rec_start + m] if rec_every > 0.
        Times are t_base + (step) dt, the plant's own clock, so a row recorded
        here and ``Plant.sample()`` afterwards are bit-identical.  ``w`` is a (8, ny) work
        array: k1..k4, ytmp, f, dxe, aux.  A step in which the tool torque
        jumps (eq. 12's sgn) is split at the jump into two RK4 sub-steps,
        each with the angle dependence of M_r frozen on its own side, so the
        discontinuity does not degrade RK4 to first order.
        Returns the number of rows written."""
        nrec = 0
        for s in range(nsteps):
            t = t_base + (step0 + s) * dt
            frac = -1.0
            th0 = 0.0
            ts = 0.0
            th1 = 0.0
            if (LON if SPEC else P.loadon):
                frac, th0, ts, th1 = load_switch(y, dt, P)
            # sub-steps: the whole step, or the two parts around a load jump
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
                    step(y, ta, ha, kcmd, P, w, fz, thz)
            if rec_every > 0 and (rec_phase + s + 1) % rec_every == 0:
                tn = t_base + (step0 + s + 1) * dt
                sample_row(tn, y, rec[rec_start + nrec], kcmd, P, w)
                nrec += 1
        return nrec

    _CACHE[key] = Kernels(rhs, sample_row, advance, load_switch)
    return _CACHE[key]


class Kernels(NamedTuple):
    """The compiled functions of one (motor, load, power) triple.

    rhs(t, y, dy, kcmd, P, f, dxe, aux, freeze, thf): dy/dt and aux;
    sample_row(t, y, row, kcmd, P, w): the output row at y;
    advance(y, t_base, step0, dt, nsteps, rec, rec_every, rec_phase, rec_start, kcmd, P, w)
        -> rows;
    load_switch(y, dt, P) -> (frac, th0, th_star, th1).
    """

    rhs: object
    sample_row: object
    advance: object
    load_switch: object


def spans(bm, bt, Bd) -> np.ndarray:
    """(2 + n_dampers, 2) int64 [first, last + 1) nonzero index of b_motor,
    b_tool and each B_damper column (the loops skip the zeros outside)."""
    rows = [bm, bt] + [Bd[:, j] for j in range(Bd.shape[1])]
    out = np.zeros((len(rows), 2), dtype=np.int64)
    for r, v in enumerate(rows):
        nz = np.nonzero(np.asarray(v) != 0.0)[0]
        if nz.size:
            out[r] = nz[0], nz[-1] + 1
    return out


def bandwidth(A: np.ndarray, rtol: float = 0.0) -> int:
    """Half bandwidth of a square matrix: max |i - j| over nonzero entries."""
    A = np.asarray(A)
    if A.size == 0:
        return 0
    thr = rtol * np.max(np.abs(A)) if rtol > 0 else 0.0
    i, j = np.nonzero(np.abs(A) > thr)
    return int(np.max(np.abs(i - j))) if i.size else 0
