"""Compiled (numba, cached on disk) eq. 9 from excitation lines to k.

The same algorithm as ``estimator.spread`` + ``laws.solve_eq9`` (the
reference path, kept for tests and the bench), fused into one call without
per-step allocation: the lines are spread on the grid into a work vector,
the cost is accumulated only over its non-zero rows of the table, the grid
minimum is refined by one parabola per axis.  The table is memory-bound
(3.3 MB, ~390 KB read per solve): a first pass over a float32 copy (half the
bytes) selects the few grid points that can be the minimum, which are then
evaluated exactly in float64 with their neighbours (from a transposed copy,
contiguous per point) — the same numbers as a full float64 pass.  Summation order and the
exponential differ from numpy/BLAS, so the result equals the reference to
round-off (tests/core/test_cache.py, tests/core/test_control_fast.py).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit


class Eq9Law(NamedTuple):
    """The read-only arrays of eq. 9 on the k grid, one argument of the
    kernels (built once per law: ``laws.SemiActiveLaw.kernel_law``).

    n_f frequencies, n_p grid points, n_d dampers, r low-rank terms.  The
    cost of grid point p for the spread lines w (2 n_f,) is
    c_p = sum_r w[r] A[r, p] with A the law's table (``SemiActiveLaw.At``);
    A = B C + R is its low-rank split (B: the r leading left singular
    vectors, C = S V^T), R the remainder.

    ===============  ======  ===================================================
    field            symbol  what
    ===============  ======  ===================================================
    table            A       (2 n_f, n_p) [FRF_e df | FRF_r df]^T [Hz]: rows
                             the frequencies of T_e, then of M_r; columns the
                             grid points
    table_f32        A32     ``table`` rounded to float32 (all NaN: no
                             float32 screening)
    table_by_point   A^T     (n_p, 2 n_f) its transpose, contiguous per point
    shape                    (n_d,) int64 grid shape
    axes                     the k axes concatenated [N m s/rad]
    axis_start               (n_d + 1,) int64 offset of each axis in ``axes``
    k_min, k_max             (n_d,) device range [N m s/rad]
    k_fallback               (n_d,) command when the cost is unusable
    lowrank_basis_t  B^T     (r, 2 n_f) (r = 0: no low-rank bound)
    lowrank_coef     C       (r, n_p)
    residual_bound   E       (n_blocks, n_p), E[b, p] >= ||R[rows of block b,
                             p]||_2
    block                    rows per block of ``residual_bound``
    ===============  ======  ===================================================
    """

    table: np.ndarray
    table_f32: np.ndarray
    table_by_point: np.ndarray
    shape: np.ndarray
    axes: np.ndarray
    axis_start: np.ndarray
    k_min: np.ndarray
    k_max: np.ndarray
    k_fallback: np.ndarray
    lowrank_basis_t: np.ndarray
    lowrank_coef: np.ndarray
    residual_bound: np.ndarray
    block: int


class Eq9Work(NamedTuple):
    """The work arrays of one caller of ``eq9_from_lines`` (never shared
    between threads; ``laws.SemiActiveLaw.kernel_work``).

    weights : (2 n_f,) the lines spread on the grid, w [N m/Hz];
    runs : (>= 2 n_lines,) int64 (start, end) pairs of the rows they write;
    cost : (n_p,) costs of the grid points evaluated [N m];
    lowrank : (r + n_blocks + n_p,) and lowrank_index (LOWRANK_MAX_CANDIDATES
    + 2 n_d,) int64: the low-rank screening's.
    """

    weights: np.ndarray
    runs: np.ndarray
    cost: np.ndarray
    lowrank: np.ndarray
    lowrank_index: np.ndarray


class EstimatorArrays(NamedTuple):
    """The estimator's part of ``semi_active_step`` (``controllers.Eq9Step``).

    constants : (14,) indexed by the C_* constants below; freq : (n_f,) the
    FRF grid [Hz]; width : the lines' spread [Hz]; lines_e (2, 2) and
    lines_r (MAX_LINES_R, 2): work arrays of the excitation lines
    (frequency [Hz], amplitude [N m]).
    """

    constants: np.ndarray
    freq: np.ndarray
    width: float
    lines_e: np.ndarray
    lines_r: np.ndarray


@njit(cache=True)
def _lower(f, x):
    """np.searchsorted(f, x, side="left") for finite x."""
    lo, hi = 0, f.shape[0]
    while lo < hi:
        m = (lo + hi) // 2
        if f[m] < x:
            lo = m + 1
        else:
            hi = m
    return lo


@njit(cache=True)
def _upper(f, x):
    """np.searchsorted(f, x, side="right") for finite x."""
    lo, hi = 0, f.shape[0]
    while lo < hi:
        m = (lo + hi) // 2
        if f[m] <= x:
            lo = m + 1
        else:
            hi = m
    return lo


@njit(cache=True)
def uniform_step(freq):
    """The grid's spacing [Hz] when it is exactly uniform, else 0."""
    n = freq.shape[0]
    if n < 2:
        return 0.0
    step = freq[1] - freq[0]
    for j in range(2, n):
        if freq[j] - freq[j - 1] != step:
            return 0.0
    return step if step > 0 else 0.0


@njit(cache=True)
def spread_into(out, off, freq, lines, width, n_sigma, step, runs, n_runs):
    """Add the Gaussian-spread lines (n, 2) [Hz, N m] to out[off:off+n_f]
    [N m/Hz] (``estimator.spread``); the rows each line writes are appended
    to the runs runs[:2 n_runs] (start, end pairs; a window overlapping or
    touching the last run extends it); returns the new number of runs.

    On a uniform grid (``step`` > 0 [Hz], see ``uniform_step``) the
    Gaussian is stepped along the bins by the exact recurrence
    g_{j+1} = g_j r_j, r_{j+1} = r_j e^{-delta^2} (delta = step / width):
    two exponentials per line instead of one per bin (a line at a low tool
    speed has thousands of harmonics); the values agree with the direct
    exponential to round-off (a few ulp per bin)."""
    sig = max(width, 1e-6)
    norm = 1.0 / (sig * math.sqrt(2 * math.pi))
    delta = step / sig
    q = math.exp(-delta * delta)
    for i in range(lines.shape[0]):
        f0 = lines[i, 0]
        amp = lines[i, 1]
        if not math.isfinite(f0):
            continue  # numpy's searchsorted puts the window past the grid
        a = _lower(freq, f0 - n_sigma * sig)
        b = _upper(freq, f0 + n_sigma * sig)
        if b > a and amp != 0:
            s0 = off + a
            e0 = off + b
            last = 2 * (n_runs - 1)
            if n_runs > 0 and runs[last] <= s0 <= runs[last + 1]:
                runs[last + 1] = max(runs[last + 1], e0)
            else:
                runs[2 * n_runs] = s0
                runs[2 * n_runs + 1] = e0
                n_runs += 1
            an = amp * norm
            if step > 0.0:
                d = (freq[a] - f0) / sig
                g = math.exp(-0.5 * d * d)
                r = math.exp(-d * delta - 0.5 * delta * delta)
                for j in range(a, b):
                    out[off + j] += an * g
                    g *= r
                    r *= q
            else:
                for j in range(a, b):
                    d = (freq[j] - f0) / sig
                    out[off + j] += an * math.exp(-0.5 * d * d)
    return n_runs


#: relative margin of the float32 screening (table entries rounded to float32
#: are within 2**-24 = 6e-8 of the float64 ones; with non-negative terms the
#: screened cost is within that of the exact one, so the exact minimum lies
#: within 2 x 6e-8 of the screened minimum; 1e-6 leaves a wide margin)
SCREEN_RTOL = 1e-6


@njit(cache=True)
def merge_runs(runs, n_runs):
    """Sort the runs (start, end pairs) by start and merge those that
    overlap or touch, in place; returns the number of runs left (they cover
    every row written by ``spread_into``, each once)."""
    for i in range(1, n_runs):        # insertion sort: the runs come nearly sorted
        a0, b0 = runs[2 * i], runs[2 * i + 1]
        j = i - 1
        while j >= 0 and runs[2 * j] > a0:
            runs[2 * j + 2] = runs[2 * j]
            runs[2 * j + 3] = runs[2 * j + 1]
            j -= 1
        runs[2 * j + 2] = a0
        runs[2 * j + 3] = b0
    n = 0
    for i in range(n_runs):
        a0, b0 = runs[2 * i], runs[2 * i + 1]
        if n > 0 and a0 <= runs[2 * n - 1]:
            runs[2 * n - 1] = max(runs[2 * n - 1], b0)
        else:
            runs[2 * n] = a0
            runs[2 * n + 1] = b0
            n += 1
    return n


@njit(cache=True, fastmath={"reassoc", "contract"})
def _dot_runs(w, row, runs, n_runs):
    """sum_r w[r] row[r] over the runs: THE exact cost of a grid point
    (row = AtT[p]) on every path (low-rank, float32, full), so all paths
    give the same bits; the sum is vectorised (reassociated) within a run,
    deterministically."""
    c = 0.0
    for k in range(n_runs):
        a = runs[2 * k]
        b = runs[2 * k + 1]
        ws = w[a:b]        # views indexed from 0: no negative-index wrap, so
        rs = row[a:b]      # the loop vectorises
        acc = 0.0
        for i in range(b - a):
            acc += ws[i] * rs[i]
        c += acc
    return c


@njit(cache=True)
def _exact_cost(w, runs, n_runs, table_by_point, p):
    """The exact cost of grid point p (``_dot_runs``)."""
    return _dot_runs(w, table_by_point[p], runs, n_runs)


@njit(cache=True)
def _weights_usable(w, runs, n_runs):
    """True when every non-zero weight is finite and non-negative (what the
    screenings' bounds assume)."""
    for k in range(n_runs):
        for r in range(runs[2 * k], runs[2 * k + 1]):
            wr = w[r]
            if wr < 0.0 or not math.isfinite(wr):
                return False
    return True


@njit(cache=True)
def _refine(law, cost, imin, k):
    """k from the grid minimum imin: one parabola per axis through
    cost[imin], cost[imin -+ stride] (only those entries are read), axis
    value geometric between positive neighbours, clipped."""
    shape = law.shape
    nd = shape.shape[0]
    stride = 1
    for a in range(nd - 1, -1, -1):
        n = shape[a]
        i = (imin // stride) % n
        u = float(i)
        if 0 < i < n - 1:
            cm = cost[imin - stride]
            c0 = cost[imin]
            cp = cost[imin + stride]
            den = cm - 2 * c0 + cp
            if den > 0 and math.isfinite(den):
                u = i + min(max(0.5 * (cm - cp) / den, -0.5), 0.5)
        ax = law.axes[law.axis_start[a]:law.axis_start[a + 1]]
        if n == 1:
            v = ax[0]
        else:
            i0 = int(min(max(math.floor(u), 0), n - 2))
            fr = min(max(u - i0, 0.0), 1.0)
            lo, hi = ax[i0], ax[i0 + 1]
            v = lo * (hi / lo) ** fr if (lo > 0 and hi > 0) else lo + (hi - lo) * fr
        if not math.isfinite(v):
            v = law.k_fallback[a]
        k[a] = min(max(v, law.k_min[a]), law.k_max[a])
        stride *= n


@njit(cache=True)
def _accumulate(w, runs, n_runs, T, cost):
    """cost[p] = sum_r w[r] T[r, p] over the runs' rows, in float64 whatever
    T's precision (the float32 screening pass)."""
    for p in range(cost.shape[0]):
        cost[p] = 0.0
    for k in range(n_runs):
        for r in range(runs[2 * k], runs[2 * k + 1]):
            wr = w[r]
            row = T[r]
            for p in range(cost.shape[0]):
                cost[p] += wr * row[p]


@njit(cache=True)
def _full(law, work, n_runs):
    """The exact cost at every grid point; returns the first minimum's index,
    or -1 when the cost is not usable (non-finite, or constant)."""
    w, runs, cost = work.weights, work.runs, work.cost
    AtT = law.table_by_point
    npnt = AtT.shape[0]
    for p in range(npnt):
        cost[p] = _exact_cost(w, runs, n_runs, AtT, p)
    cmin = cost[0]
    cmax = cost[0]
    imin = 0
    for p in range(npnt):
        c = cost[p]
        if not math.isfinite(c):
            return -1
        if c < cmin:
            cmin = c
            imin = p
        if c > cmax:
            cmax = c
    return imin if cmax - cmin > 0 else -1


@njit(cache=True)
def _screened(law, work, n_runs):
    """The first minimum of the exact cost found through a float32 pass:
    exact costs (``_exact_cost``) of the points within SCREEN_RTOL of the
    screened minimum and of the minimum's axis neighbours are written into
    ``work.cost`` (the other entries are meaningless).  Returns the index,
    or -2 when the screening cannot decide (negative or non-finite weights,
    a cost near overflow or flat): then the full pass must run."""
    w, runs, cost = work.weights, work.runs, work.cost
    npnt = law.table_f32.shape[1]
    if not _weights_usable(w, runs, n_runs):
        return -2
    _accumulate(w, runs, n_runs, law.table_f32, cost)
    smin = cost[0]
    smax = cost[0]
    for p in range(npnt):
        c = cost[p]
        if c < smin:
            smin = c
        if c > smax:
            smax = c
    if not (smax < 1e300) or not (smax > smin * (1.0 + 4 * SCREEN_RTOL)):
        return -2
    cap = smin * (1.0 + SCREEN_RTOL)
    imin = -1
    best = 0.0
    for p in range(npnt):           # ascending: ties go to the first, as argmin
        if cost[p] <= cap:
            c = _exact_cost(w, runs, n_runs, law.table_by_point, p)
            if imin < 0 or c < best:
                best = c
                imin = p
    _exact_neighbours(law, work, n_runs, imin, best)  # the refinement's
    return imin


#: candidates above which the low-rank screening gives way to the float32 pass
LOWRANK_MAX_CANDIDATES = 32


@njit(cache=True)
def _exact_neighbours(law, work, n_runs, imin, best):
    """Exact costs of the refinement's axis neighbours of imin into work.cost."""
    w, runs, cost = work.weights, work.runs, work.cost
    shape = law.shape
    nd = shape.shape[0]
    stride = 1
    for a in range(nd - 1, -1, -1):
        n = shape[a]
        i = (imin // stride) % n
        if 0 < i < n - 1:
            cost[imin - stride] = _exact_cost(w, runs, n_runs, law.table_by_point,
                                              imin - stride)
            cost[imin + stride] = _exact_cost(w, runs, n_runs, law.table_by_point,
                                              imin + stride)
        stride *= n
    cost[imin] = best


@njit(cache=True, fastmath={"reassoc", "contract"})
def _project(w, runs, n_runs, Bt, block, z, wb):
    """z = B^T w and wb[b] = ||w over block b||^2 over the runs (vectorised
    dot products; screening values only, so the order may change)."""
    z[:] = 0.0
    wb[:] = 0.0
    for k in range(n_runs):
        a = runs[2 * k]
        b = runs[2 * k + 1]
        ws = w[a:b]
        for q in range(Bt.shape[0]):
            bs = Bt[q, a:b]
            acc = 0.0
            for i in range(b - a):
                acc += ws[i] * bs[i]
            z[q] += acc
        lo = a
        while lo < b:              # the run's part in each block
            blk = lo // block
            hi = min(b, (blk + 1) * block)
            seg = w[lo:hi]
            acc = 0.0
            for i in range(hi - lo):
                acc += seg[i] * seg[i]
            wb[blk] += acc
            lo = hi


@njit(cache=True, fastmath={"reassoc", "contract"})
def _lowrank_values(z, wb, C, E, a, bnd):
    """a = z^T C and bnd = sqrt(wb)^T E (wb: squared block norms); only
    screening values, so the summation may be reordered (vectorised)."""
    for p in range(a.shape[0]):
        a[p] = 0.0
        bnd[p] = 0.0
    for q in range(C.shape[0]):
        zq = z[q]
        for p in range(a.shape[0]):
            a[p] += zq * C[q, p]
    for b in range(E.shape[0]):
        if wb[b] > 0.0:
            nw = math.sqrt(wb[b])
            for p in range(a.shape[0]):
                bnd[p] += nw * E[b, p]


@njit(cache=True)
def _lowrank_screened(law, work, n_runs):
    """The first minimum of the exact cost found through a low-rank bound.

    A = B C + R (``Eq9Law``: B^T = ``lowrank_basis_t``, C =
    ``lowrank_coef``, the leading singular triplets), E =
    ``residual_bound``, E[b, p] >= ||R[rows of block b, p]||_2.  For every
    grid point the cost w^T A[:, p] lies within bnd_p = sum_b ||w_b||_2
    E[b, p] of the low-rank value a_p = (w^T B) C[:, p] (Cauchy-Schwarz per
    block of ``block`` rows), so the exact minimum is among the points whose
    lower bound a_p - bnd_p is below min_q (a_q + bnd_q); only those are
    evaluated exactly, in the order and with the products of the full pass.
    Returns the index (exact costs of it and of its axis neighbours in
    ``work.cost``), or -2 when the bound cannot decide (no factors, negative
    or non-finite weights, overflow, more than LOWRANK_MAX_CANDIDATES
    candidates): then the float32 screening runs."""
    w, runs, cost, iwork = work.weights, work.runs, work.cost, work.lowrank_index
    Bt, C, E = law.lowrank_basis_t, law.lowrank_coef, law.residual_bound
    r = Bt.shape[0]
    npnt = C.shape[1]
    nb = E.shape[0]
    if r == 0:
        return -2
    z = work.lowrank[:r]
    wb = work.lowrank[r:r + nb]
    bnd = work.lowrank[r + nb:r + nb + npnt]
    if not _weights_usable(w, runs, n_runs):
        return -2
    _project(w, runs, n_runs, Bt, law.block, z, wb)
    _lowrank_values(z, wb, C, E, cost, bnd)
    up = math.inf
    mag = 0.0
    for p in range(npnt):
        up = min(up, cost[p] + bnd[p])
        mag = max(mag, abs(cost[p]) + bnd[p])
    if not (mag < 1e300):
        return -2
    cap = up + 1e-9 * mag      # rounding of the low-rank products: far below
    n_cand = 0
    for p in range(npnt):
        if cost[p] - bnd[p] <= cap:
            n_cand += 1
    if n_cand > LOWRANK_MAX_CANDIDATES:
        return -2
    n_cand = 0
    for p in range(npnt):           # ascending: ties go to the first, as argmin
        if cost[p] - bnd[p] <= cap:
            iwork[n_cand] = p
            n_cand += 1
    imin = -1
    best = 0.0
    for i in range(n_cand):
        c = _exact_cost(w, runs, n_runs, law.table_by_point, iwork[i])
        if imin < 0 or c < best:
            best = c
            imin = iwork[i]
    _exact_neighbours(law, work, n_runs, imin, best)
    return imin


@njit(cache=True)
def eq9_from_lines(freq, width, lines_e, lines_r, law, work, k):
    """k [N m s/rad] into ``k``; returns False when the fallback was used.

    freq (n_f,) the grid [Hz], width the lines' spread [Hz], lines_e,
    lines_r (n, 2) the lines (frequency [Hz], amplitude [N m]) of T_e and
    M_r; law : ``Eq9Law``; work : ``Eq9Work`` (runs: 2 entries per line).
    The low-rank bound, or else the float32 pass, only selects which grid
    points are evaluated exactly: the result is that of the full exact
    pass."""
    nf = freq.shape[0]
    w = work.weights
    runs = work.runs
    for i in range(w.shape[0]):
        w[i] = 0.0
    if runs.shape[0] < 2 * (lines_e.shape[0] + lines_r.shape[0]):
        raise ValueError("eq9_from_lines: runs needs 2 entries per line")
    step = uniform_step(freq)
    n_runs = spread_into(w, 0, freq, lines_e, width, 4.0, step, runs, 0)
    n_runs = spread_into(w, nf, freq, lines_r, width, 4.0, step, runs, n_runs)
    n_runs = merge_runs(runs, n_runs)
    imin = _lowrank_screened(law, work, n_runs)
    if imin == -2:
        imin = _screened(law, work, n_runs)
    if imin == -2:
        imin = _full(law, work, n_runs)
    if imin < 0:
        for d in range(law.shape.shape[0]):
            k[d] = law.k_fallback[d]
        return False
    _refine(law, work.cost, imin, k)
    return True


# ---------------------------------------------------------------------------
# The estimator's step and eq. 9 in one call (the batch Controller's path)
# ---------------------------------------------------------------------------
#: indices of ``semi_active_step``'s constants vector (built by ``controllers.Eq9Step``)
(C_SYNC, C_SN, C_SB, C_FMAX, C_SUPPLY, C_AFS, C_MN, C_ASLIP, C_BR, C_OMN, C_Z, C_K,
 C_TAU, C_LIM) = range(14)
#: most retarding-torque lines of ``estimator.excitation_lines``: the odd
#: harmonics 1, 3, ... below 2 * (1e4 // 2) + 2
MAX_LINES_R = 5001


@njit(cache=True)
def excitation_lines_into(c, motor_speed, tool_speed, lines_e, lines_r):
    """``estimator.excitation_lines`` (the same operations in the same
    order, so bit-identical) into lines_e (2, 2) and lines_r (MAX_LINES_R,
    2); returns (slip [-], number of retarding lines)."""
    s = 1.0 - motor_speed / c[C_SYNC]
    s = min(max(s, 0.0), 1.0)
    g = min(max((s - c[C_SN]) / max(1.0 - c[C_SN], 1e-9), 0.0), 1.0)
    mn = c[C_MN]
    sq = max(s, 1e-9)
    t_qs = 2 * c[C_BR] * mn / (sq / c[C_SB] + c[C_SB] / sq)
    lines_e[0, 0] = c[C_SUPPLY]
    lines_e[0, 1] = c[C_AFS] * mn * g
    lines_e[1, 0] = s * c[C_SUPPLY]
    lines_e[1, 1] = c[C_ASLIP] * t_qs
    om = abs(tool_speed)
    z = c[C_Z]
    a_sq = mn / c[C_OMN] * om * min(z, (1 + z) / 2)
    f1 = c[C_K] * om / (2 * np.pi)
    n_r = 0
    if f1 > 1e-9 and a_sq > 0:
        top = 2 * int(min(c[C_FMAX] / f1, 1e4) // 2) + 2
        for n in range(1, top, 2):
            nf = n * f1
            if nf <= c[C_FMAX]:
                lines_r[n_r, 0] = nf
                lines_r[n_r, 1] = 4 * a_sq / (n * np.pi)
                n_r += 1
    return s, n_r


@njit(cache=True)
def filter_speeds(c, state, t, speeds, mi, ti):
    """``estimator.update``'s sanitising and low-pass of the (motor, tool)
    speeds, in place on state = [t [s], motor, tool [rad/s]] (same
    operations as the scalar Python path).  mi, ti: rows of the motor and
    the tool in ``speeds`` (negative: from the end); rows out of range keep
    the filtered values, as the Python path's IndexError does."""
    m = state[1]
    r = state[2]
    n = speeds.shape[0]
    if -n <= mi < n and -n <= ti < n:
        raw_m = speeds[mi if mi >= 0 else n + mi]
        raw_r = speeds[ti if ti >= 0 else n + ti]
        lim = c[C_LIM]
        if math.isfinite(raw_m):
            m = min(max(raw_m, -lim), lim)
        if math.isfinite(raw_r):
            r = min(max(raw_r, -lim), lim)
    t_old = state[0]
    if not math.isfinite(t_old) or not math.isfinite(t):
        if math.isfinite(t_old):
            m, r = state[1], state[2]
        t_new = t if math.isfinite(t) else t_old
    else:
        dt = min(max(t - t_old, 0.0), 1.0)
        a = dt / (c[C_TAU] + dt) if c[C_TAU] > 0 else 1.0
        s0, s1 = state[1], state[2]
        m, r = s0 + a * (m - s0), s1 + a * (r - s1)
        t_new = max(t, t_old)
    state[0] = t_new
    state[1] = m
    state[2] = r


@njit(cache=True)
def semi_active_step(est, state, t, speeds, mi, ti, solve, law, work, clip_lo, clip_hi, k):
    """One estimator step and, when ``solve``, eq. 9 for its lines into k
    (``controllers.command_k``: non-finite -> fallback, then clipped to
    [clip_lo, clip_hi] [N m s/rad]); returns the slip [-].  est :
    ``EstimatorArrays``; state = [t [s], motor, tool speed [rad/s]]
    (updated); t [s], speeds [rad/s] the measurement, mi, ti the rows of
    motor and tool in it (``filter_speeds``); law, work : ``Eq9Law``,
    ``Eq9Work``."""
    c = est.constants
    filter_speeds(c, state, t, speeds, mi, ti)
    s, n_r = excitation_lines_into(c, state[1], state[2], est.lines_e, est.lines_r)
    if solve:
        eq9_from_lines(est.freq, est.width, est.lines_e, est.lines_r[:n_r], law, work, k)
        ok = True
        for d in range(k.shape[0]):
            if not math.isfinite(k[d]):
                ok = False
        for d in range(k.shape[0]):
            v = k[d] if ok else law.k_fallback[d]
            k[d] = min(max(v, clip_lo[d]), clip_hi[d])
    return s
