"""Compiled (numba, cached on disk) eq. 9 from excitation lines to k.

The same algorithm as ``estimator.spread`` + ``laws.solve_eq9`` (the
reference path, kept for tests and the bench), fused into one call without
per-step allocation: the lines are spread on the grid into a work vector,
the cost is accumulated only over its non-zero rows of the table, the grid
minimum is refined by one parabola per axis.  Summation order and the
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


@njit(cache=True)
def eq9_from_lines(freq, width, lines_e, lines_r, At, shape, axes, axis_start,
                   k_min, k_max, k_fallback, w, cost, k):
    """k [N m s/rad] into ``k``; returns False when the fallback was used.

    w (2 n_f,), cost (n_p,): work arrays; axes: the k axes concatenated,
    axis_start (n_d + 1,) their offsets; shape (n_d,) the grid shape."""
    nf = freq.shape[0]
    nd = shape.shape[0]
    npnt = At.shape[1]
    for i in range(w.shape[0]):
        w[i] = 0.0
    spread_into(w, 0, freq, lines_e, width, 4.0)
    spread_into(w, nf, freq, lines_r, width, 4.0)
    for p in range(npnt):
        cost[p] = 0.0
    for r in range(w.shape[0]):
        wr = w[r]
        if wr != 0.0:
            for p in range(npnt):
                cost[p] += wr * At[r, p]
    ok = True
    cmin = cost[0]
    cmax = cost[0]
    imin = 0
    for p in range(npnt):
        c = cost[p]
        if not math.isfinite(c):
            ok = False
            break
        if c < cmin:
            cmin = c
            imin = p
        if c > cmax:
            cmax = c
    if not ok or cmax - cmin <= 0:
        for d in range(nd):
            k[d] = k_fallback[d]
        return False
    # C-order unravel of the best point, then one parabola per axis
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
    return True
