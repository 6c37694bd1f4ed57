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

import numpy as np
from numba import njit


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
def spread_into(out, off, freq, lines, width, n_sigma):
    """Add the Gaussian-spread lines (n, 2) [Hz, N m] to out[off:off+n_f]
    [N m/Hz] (``estimator.spread``)."""
    sig = max(width, 1e-6)
    norm = 1.0 / (sig * math.sqrt(2 * math.pi))
    for i in range(lines.shape[0]):
        f0 = lines[i, 0]
        amp = lines[i, 1]
        if not math.isfinite(f0):
            continue  # numpy's searchsorted puts the window past the grid
        a = _lower(freq, f0 - n_sigma * sig)
        b = _upper(freq, f0 + n_sigma * sig)
        if b > a and amp != 0:
            an = amp * norm
            for j in range(a, b):
                d = (freq[j] - f0) / sig
                out[off + j] += an * math.exp(-0.5 * d * d)


#: relative margin of the float32 screening (table entries rounded to float32
#: are within 2**-24 = 6e-8 of the float64 ones; with non-negative terms the
#: screened cost is within that of the exact one, so the exact minimum lies
#: within 2 x 6e-8 of the screened minimum; 1e-6 leaves a wide margin)
SCREEN_RTOL = 1e-6


@njit(cache=True)
def _exact_cost(w, nzr, nnz, AtT, p):
    """sum_r w[r] AtT[p, r] over the non-zero rows nzr[:nnz] (ascending: the
    same products in the same order as the full pass)."""
    c = 0.0
    for j in range(nnz):
        r = nzr[j]
        c += w[r] * AtT[p, r]
    return c


@njit(cache=True)
def _refine(cost, imin, shape, axes, axis_start, k_min, k_max, k_fallback, k):
    """k from the grid minimum imin: one parabola per axis through
    cost[imin], cost[imin -+ stride] (only those entries are read), axis
    value geometric between positive neighbours, clipped."""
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
        ax = axes[axis_start[a]:axis_start[a + 1]]
        if n == 1:
            v = ax[0]
        else:
            i0 = int(min(max(math.floor(u), 0), n - 2))
            fr = min(max(u - i0, 0.0), 1.0)
            lo, hi = ax[i0], ax[i0 + 1]
            v = lo * (hi / lo) ** fr if (lo > 0 and hi > 0) else lo + (hi - lo) * fr
        if not math.isfinite(v):
            v = k_fallback[a]
        k[a] = min(max(v, k_min[a]), k_max[a])
        stride *= n


@njit(cache=True)
def _accumulate(w, nzr, nnz, T, cost):
    """cost[p] = sum_j w[r_j] T[r_j, p] over the non-zero rows r_j = nzr[j]
    (ascending), accumulated in float64 whatever T's precision."""
    for p in range(cost.shape[0]):
        cost[p] = 0.0
    for j in range(nnz):
        r = nzr[j]
        wr = w[r]
        for p in range(T.shape[1]):
            cost[p] += wr * T[r, p]


@njit(cache=True)
def _full(w, nzr, nnz, At, cost):
    """The exact cost at every grid point; returns the first minimum's index,
    or -1 when the cost is not usable (non-finite, or constant)."""
    npnt = At.shape[1]
    _accumulate(w, nzr, nnz, At, cost)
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
def _screened(w, nzr, nnz, At32, AtT, cost, shape):
    """The first minimum of the exact cost found through a float32 pass:
    exact costs (``_exact_cost``) of the points within SCREEN_RTOL of the
    screened minimum and of the minimum's axis neighbours are written into
    ``cost`` (the other entries are meaningless).  Returns the index, or -2
    when the screening cannot decide (negative or non-finite weights, a
    cost near overflow or flat): then the full pass must run."""
    npnt = At32.shape[1]
    for j in range(nnz):
        wr = w[nzr[j]]
        if wr < 0.0 or not math.isfinite(wr):
            return -2
    _accumulate(w, nzr, nnz, At32, cost)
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
            c = _exact_cost(w, nzr, nnz, AtT, p)
            if imin < 0 or c < best:
                best = c
                imin = p
    nd = shape.shape[0]
    stride = 1
    for a in range(nd - 1, -1, -1):  # the refinement's neighbours, exactly
        n = shape[a]
        i = (imin // stride) % n
        if 0 < i < n - 1:
            cost[imin - stride] = _exact_cost(w, nzr, nnz, AtT, imin - stride)
            cost[imin + stride] = _exact_cost(w, nzr, nnz, AtT, imin + stride)
        stride *= n
    cost[imin] = best
    return imin


@njit(cache=True)
def eq9_from_lines(freq, width, lines_e, lines_r, At, At32, AtT, shape, axes,
                   axis_start, k_min, k_max, k_fallback, w, nzr, cost, k):
    """k [N m s/rad] into ``k``; returns False when the fallback was used.

    At (2 n_f, n_p) the law's table, At32 the same rounded to float32, AtT
    its transpose (n_p, 2 n_f); w (2 n_f,), nzr (2 n_f,) int64 (the non-zero
    rows of w), cost (n_p,): work arrays; axes:
    the k axes concatenated, axis_start (n_d + 1,) their offsets; shape
    (n_d,) the grid shape.  The float32 pass only selects which grid points
    are evaluated exactly: the result is that of the full exact pass."""
    nf = freq.shape[0]
    for i in range(w.shape[0]):
        w[i] = 0.0
    spread_into(w, 0, freq, lines_e, width, 4.0)
    spread_into(w, nf, freq, lines_r, width, 4.0)
    nnz = 0
    for r in range(w.shape[0]):
        if w[r] != 0.0:      # NaN too, as numpy's flatnonzero
            nzr[nnz] = r
            nnz += 1
    imin = _screened(w, nzr, nnz, At32, AtT, cost, shape)
    if imin == -2:
        imin = _full(w, nzr, nnz, At, cost)
    if imin < 0:
        for d in range(shape.shape[0]):
            k[d] = k_fallback[d]
        return False
    _refine(cost, imin, shape, axes, axis_start, k_min, k_max, k_fallback, k)
    return True
