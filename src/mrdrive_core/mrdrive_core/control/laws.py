"""The paper's two control laws on tabulated FRFs.

* Semi-active, eq. 9:  k0(t) = argmin_k int [omega_e FRF_e + omega_r FRF_r] df
  over the device range, solved every control period.  With FRF_e, FRF_r
  tabulated on a (k1, k2) grid (``frf.frf_table``) the integral for every
  grid point is one matrix-vector product; the best grid point is then
  refined by a parabola through its neighbours along each axis.
* Passive, eq. 10:  k0 = argmin_k max_f FRF_r(f, k): global search over the
  whole tabulated grid, then a bounded local refinement (Nelder-Mead in
  log k) started from every discrete local minimum of the grid, keeping the
  best, so that the answer is the global and not the nearest local minimum.

Units: k in N m s/rad, spectra in N m/Hz, FRFs dimensionless.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from itertools import product

import numpy as np

from . import frf as _frf


#: rank and row block of eq. 9's low-rank screening bound (``lowrank_args``,
#: ``kernel_law``);
#: on the rigs' 1600 x 256 tables 16 / 16 leave ~3 candidates per solve
LOWRANK_RANK = 16
LOWRANK_BLOCK = 16


@dataclass(frozen=True)
class SemiActiveLaw:
    """Everything an eq. 9 solve needs, prepared once at start-up.

    Attributes
    ----------
    axes : per-damper k axes of the table [N m s/rad].
    At : (2 n_f, n_p) [FRF_e * df | FRF_r * df]^T [Hz] (row per frequency,
        so that the few frequencies where the spectra are non-zero are
        contiguous rows).
    k_min, k_max : (n_d,) device range [N m s/rad].
    k_fallback : (n_d,) command when the cost is not usable (e.g. the
        passive optimum) [N m s/rad].
    """

    axes: tuple[np.ndarray, ...]
    At: np.ndarray
    k_min: np.ndarray
    k_max: np.ndarray
    k_fallback: np.ndarray

    @property
    def shape(self) -> tuple[int, ...]:
        """Grid shape."""
        return tuple(len(a) for a in self.axes)

    @cached_property
    def kernel_args(self) -> tuple:
        """The read-only arrays of the compiled path (``solve_eq9_lines``):
        the table, its float32 copy (NaN: no screening) and its transpose,
        grid shape, axes concatenated and their offsets."""
        shape = np.array(self.shape, dtype=np.int64)
        start = np.concatenate([[0], np.cumsum(shape)]).astype(np.int64)
        axes = np.ascontiguousarray(np.concatenate(self.axes), dtype=float)
        At = np.ascontiguousarray(self.At, dtype=float)
        At32 = At.astype(np.float32)
        if not (np.all(At >= 0) and np.all(np.isfinite(At32))):
            At32 = np.full_like(At32, np.nan)   # screening bounds need At >= 0
        return At, At32, np.ascontiguousarray(At.T), shape, axes, start

    @cached_property
    def lowrank_args(self) -> tuple:
        """(B^T, C, E, block, work size) of the compiled path's low-rank
        bound: At = B C + R with B the basis of the ``LOWRANK_RANK`` leading
        left singular vectors (``leading_basis``), C = B^T At, E
        the 2-norms of R over blocks of ``LOWRANK_BLOCK`` rows, inflated
        for their rounding (``_eq9_kernel._lowrank_screened``).  B^T has no
        rows (no bound) when At is not finite or negative somewhere."""
        At = self.kernel_args[0]
        block = LOWRANK_BLOCK
        nb = -(-At.shape[0] // block)
        r = min(LOWRANK_RANK, *At.shape)
        if not (np.all(np.isfinite(At)) and np.all(At >= 0)) or r == 0:
            return (np.zeros((0, At.shape[0])), np.zeros((0, At.shape[1])),
                    np.zeros((nb, At.shape[1])), block, nb + At.shape[1])
        B = np.ascontiguousarray(leading_basis(At, r))
        C = np.ascontiguousarray(B.T @ At)
        R = np.zeros((nb * block, At.shape[1]))
        R[:At.shape[0]] = At - B @ C
        E = np.sqrt(np.einsum("bip,bip->bp", *(2 * [R.reshape(nb, block, -1)])))
        E = E * (1 + 1e-6) + 1e-12 * float(np.max(np.abs(At)))
        return (np.ascontiguousarray(B.T), C, np.ascontiguousarray(E), block,
                r + nb + At.shape[1])

    @cached_property
    def kernel_law(self):
        """``_eq9_kernel.Eq9Law``: the read-only arrays of the compiled path
        (``kernel_args`` and ``lowrank_args`` under their names)."""
        from ._eq9_kernel import Eq9Law

        table, table_f32, table_by_point, shape, axes, start = self.kernel_args
        basis_t, coef, bound, block, _ = self.lowrank_args
        return Eq9Law(table=table, table_f32=table_f32, table_by_point=table_by_point,
                      shape=shape, axes=axes, axis_start=start, k_min=self.k_min,
                      k_max=self.k_max, k_fallback=self.k_fallback,
                      lowrank_basis_t=basis_t, lowrank_coef=coef, residual_bound=bound,
                      block=int(block))

    def kernel_work(self, n_lines: int):
        """Fresh ``_eq9_kernel.Eq9Work`` arrays for solves of up to
        ``n_lines`` lines (one set per caller: safe from several threads)."""
        from ._eq9_kernel import LOWRANK_MAX_CANDIDATES, Eq9Work

        n_rows, n_pts = self.kernel_args[0].shape
        return Eq9Work(weights=np.empty(n_rows),
                       runs=np.empty(2 * int(n_lines), dtype=np.int64),
                       cost=np.empty(n_pts), lowrank=np.empty(self.lowrank_args[4]),
                       lowrank_index=np.empty(LOWRANK_MAX_CANDIDATES + 2 * len(self.axes),
                                              dtype=np.int64))


def leading_basis(At: np.ndarray, r: int) -> np.ndarray:
    """(n_rows, r) orthonormal basis of the span of At's ``r`` leading left
    singular vectors, from the eigenvectors of the small Gram matrix At^T At
    (n_p x n_p) instead of an SVD of At: one matrix product and a 256 x 256
    eigen-decomposition, ~5x less CPU single-threaded and far less with
    threaded BLAS on a loaded machine (docs/control.md section 6).  The
    columns are At V_r orthonormalised (QR), so B B^T At is At's best rank-r
    approximation up to rounding; ``lowrank_args`` computes its residual
    exactly, so the screening bound holds whatever the rounding."""
    _, V = np.linalg.eigh(At.T @ At)
    Q, _ = np.linalg.qr(At @ V[:, ::-1][:, :r])
    return Q


def semi_active_law(table: _frf.FrfTable, k_min, k_max,
                    k_fallback=None) -> SemiActiveLaw:
    """Prepare eq. 9 from a table (its axes should span [k_min, k_max])."""
    kmin = np.asarray(k_min, dtype=float).reshape(-1)
    kmax = np.asarray(k_max, dtype=float).reshape(-1)
    fb = (np.sqrt(np.maximum(kmin, 1e-12) * kmax) if k_fallback is None
          else np.asarray(k_fallback, dtype=float).reshape(-1))
    At = np.ascontiguousarray(np.hstack([table.e * table.df_hz,
                                         table.r * table.df_hz]).T)
    return SemiActiveLaw(axes=table.axes, At=At, k_min=kmin, k_max=kmax,
                         k_fallback=np.clip(fb, kmin, kmax))


def eq9_cost(law: SemiActiveLaw, w_e, w_r) -> np.ndarray:
    """int [omega_e FRF_e + omega_r FRF_r] df at every grid point [N m],
    shape = law.shape."""
    w = np.concatenate([np.asarray(w_e, float), np.asarray(w_r, float)])
    if w.shape[0] != law.At.shape[0]:
        raise ValueError("spectra do not match the table's frequency grid")
    nz = np.flatnonzero(w)
    with np.errstate(over="ignore", invalid="ignore"):
        return (w[nz] @ law.At[nz]).reshape(law.shape)


def _axis_value(axis: np.ndarray, u: float) -> float:
    """k at the fractional index u of an axis: geometric between positive
    neighbours, linear next to a zero [N m s/rad]."""
    i0 = int(min(max(np.floor(u), 0), len(axis) - 2)) if len(axis) > 1 else 0
    if len(axis) == 1:
        return float(axis[0])
    fr = min(max(u - i0, 0.0), 1.0)
    a, b = float(axis[i0]), float(axis[i0 + 1])
    if a > 0 and b > 0:
        return a * (b / a) ** fr
    return a + (b - a) * fr


def refine_on_grid(cost: np.ndarray, axes) -> np.ndarray:
    """Minimum of a gridded cost refined by one parabola per axis through
    the best point and its two neighbours; returns k (n_d,)."""
    idx = np.unravel_index(int(np.argmin(cost)), cost.shape)
    k = np.empty(len(axes))
    for a, axis in enumerate(axes):
        i = idx[a]
        u = float(i)
        if 0 < i < len(axis) - 1:
            lo = list(idx)
            hi = list(idx)
            lo[a] -= 1
            hi[a] += 1
            cm, c0, cp = cost[tuple(lo)], cost[idx], cost[tuple(hi)]
            den = cm - 2 * c0 + cp
            if den > 0 and np.isfinite(den):
                u = i + min(max(0.5 * (cm - cp) / den, -0.5), 0.5)
        k[a] = _axis_value(axis, u)
    return k


def solve_eq9(law: SemiActiveLaw, w_e, w_r) -> np.ndarray:
    """Eq. 9: optimal k(t) [N m s/rad] for the spectra w_e, w_r [N m/Hz].

    Never NaN, always inside [k_min, k_max]; the fallback command is
    returned when the spectra give no usable (finite, non-zero) cost.
    """
    try:
        cost = eq9_cost(law, w_e, w_r)
    except (ValueError, TypeError):
        return law.k_fallback.copy()
    if not np.all(np.isfinite(cost)) or np.ptp(cost) <= 0:
        return law.k_fallback.copy()
    k = refine_on_grid(cost, law.axes)
    k = np.where(np.isfinite(k), k, law.k_fallback)
    return np.clip(k, law.k_min, law.k_max)


def solve_eq9_lines(law: SemiActiveLaw, freq_hz: np.ndarray, width_hz: float,
                    lines_e, lines_r) -> np.ndarray:
    """Eq. 9 from the excitation lines (n, 2) of (frequency [Hz], amplitude
    [N m]) of T_e and M_r: ``solve_eq9`` of the lines spread on ``freq_hz``
    (``estimator.spread``, width ``width_hz`` [Hz]), compiled and fused
    (``_eq9_kernel``); equal to that reference path to round-off."""
    from ._eq9_kernel import eq9_from_lines

    freq = np.asarray(freq_hz, dtype=float)
    if law.At.shape[0] != 2 * freq.shape[0]:
        return law.k_fallback.copy()   # as solve_eq9 for mismatched spectra
    k = np.empty(len(law.axes))
    le, lr = _lines(lines_e), _lines(lines_r)
    # work arrays per call: safe from several threads
    eq9_from_lines(freq, float(width_hz), le, lr, law.kernel_law,
                   law.kernel_work(len(le) + len(lr)), k)
    return k


def warm_up(law: SemiActiveLaw, freq_hz: np.ndarray) -> None:
    """Load (or compile) the kernel of ``solve_eq9_lines`` now, so that the
    first solve is not slowed by it (a controller's first command)."""
    if law.At.shape[0] == 2 * np.asarray(freq_hz).shape[0]:
        f = float(np.asarray(freq_hz)[0])
        solve_eq9_lines(law, freq_hz, 1.0, [[f, 1.0]], [[f, 1.0]])


def _lines(x) -> np.ndarray:
    """(n, 2) contiguous float64 array of lines."""
    a = np.asarray(x, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2 or not a.flags.c_contiguous:
        a = np.ascontiguousarray(a.reshape(-1, 2))
    return a


@dataclass(frozen=True)
class PassiveResult:
    """Outcome of eq. 10.

    k : (n_d,) optimum [N m s/rad]; peak : max_f FRF_r at k [-];
    grid_peak : max_f FRF_r over the table grid (table shape) [-];
    local_minima : (m, n_d) refined k of the discrete local minima of the
    grid (stage 1); local_peaks : (m,) their peaks [-];
    f_peak_hz : frequency of the maximum at k [Hz];
    secondary_peak : max of FRF_r outside +-``tie_band`` of f_peak at k [-];
    tie_break : True if stage 2 moved k (eq. 10's maximum was flat, i.e.
    sat on a resonance the dampers cannot reach).
    """

    k: np.ndarray
    peak: float
    grid_peak: np.ndarray
    local_minima: np.ndarray
    local_peaks: np.ndarray
    f_peak_hz: float = float("nan")
    secondary_peak: float = float("nan")
    tie_break: bool = False


def grid_local_minima(cost: np.ndarray) -> list[tuple[int, ...]]:
    """Indices of the points not larger than any of their (3^d - 1)
    neighbours."""
    out = []
    shape = cost.shape
    offs = [o for o in product((-1, 0, 1), repeat=cost.ndim) if any(o)]
    for idx in np.ndindex(shape):
        c = cost[idx]
        ok = True
        for o in offs:
            j = tuple(i + d for i, d in zip(idx, o))
            if all(0 <= jj < s for jj, s in zip(j, shape)) and cost[j] < c:
                ok = False
                break
        if ok:
            out.append(idx)
    return out


def peak_frf_r(model: _frf.FrfModel, k) -> float:
    """max_f FRF_r(f, k) [-] for one k (n_d,)."""
    return float(np.max(_frf.frf(model, np.asarray(k, float), "r")))


def _global_min(grid_vals: np.ndarray, axes, func, kmin, kmax,
                refine: bool, max_starts: int):
    """Minimum of ``func(k)`` over the box: start from the ``max_starts``
    best discrete local minima of ``grid_vals`` (func on the grid), refine
    each by bounded Nelder-Mead in log k; returns (k, value, ks, values)."""
    minima = grid_local_minima(grid_vals)
    minima.sort(key=lambda i: grid_vals[i])
    minima = minima[:max(1, max_starts)]
    lo = np.log(np.maximum(kmin, 1e-3 * kmax))
    hi = np.log(kmax)
    cands, vals = [], []
    for idx in minima:
        k0 = np.array([axes[a][i] for a, i in enumerate(idx)])
        best_k, best_v = k0, float(grid_vals[idx])
        if refine:
            from scipy import optimize  # only here: a cached start-up skips it
            x0 = np.clip(np.log(np.maximum(k0, 1e-300)), lo, hi)
            res = optimize.minimize(lambda x: func(np.exp(np.clip(x, lo, hi))),
                                    x0, method="Nelder-Mead",
                                    bounds=list(zip(lo, hi)),
                                    options=dict(xatol=1e-3, fatol=1e-7,
                                                 maxiter=300))
            if res.fun < best_v:
                best_k, best_v = np.exp(np.clip(res.x, lo, hi)), float(res.fun)
        cands.append(np.clip(best_k, kmin, kmax))
        vals.append(best_v)
    i = int(np.argmin(vals))
    return cands[i], vals[i], np.array(cands), np.array(vals)


def passive_optimum(model: _frf.FrfModel, table: _frf.FrfTable, k_min,
                    k_max, refine: bool = True, max_starts: int = 6,
                    tie_tol: float = 0.01, tie_band: float = 0.1,
                    flat_tol: float = 0.05) -> PassiveResult:
    """Eq. 10, globally, in two stages.

    1. P* = min_k max_f FRF_r(f, k): grid search over the whole table, then
       refinement from the best local minima of the grid (so the global, not
       the nearest local minimum).
    2. Tie-break, only when eq. 10's objective is flat (max_f FRF_r varies
       by less than ``flat_tol`` relative over the whole grid): the maximum
       then sits on a resonance the dampers barely reach (e.g. a mode with a
       node at the dampers) and stage 1's argmin is arbitrary.  Among the k with
       max_f FRF_r <= (1 + tie_tol) P* (all equally optimal for eq. 10 to
       within tie_tol), take the one minimising the largest FRF_r outside
       f* (1 +- tie_band), f* the frequency of the maximum: a lexicographic
       (leximax) refinement of eq. 10.  tie_tol = 0 disables it.
    """
    kmin = np.asarray(k_min, dtype=float).reshape(-1)
    kmax = np.asarray(k_max, dtype=float).reshape(-1)
    f = model.freq_hz
    grid_peak = table.r.max(axis=1).reshape(table.shape)
    k1, p1, ks, ps = _global_min(grid_peak, table.axes,
                                 lambda k: peak_frf_r(model, k), kmin, kmax,
                                 refine, max_starts)
    r1 = _frf.frf(model, k1, "r")
    f_star = float(f[int(np.argmax(r1))])
    out = np.abs(f - f_star) > tie_band * f_star
    sec1 = float(r1[out].max()) if out.any() else 0.0
    k, peak, sec, tied = k1, p1, sec1, False
    flat = np.ptp(grid_peak) <= flat_tol * grid_peak.min()
    if tie_tol > 0 and out.any() and flat:
        cap = p1 * (1 + tie_tol)

        def j2_rows(r):
            pen = np.maximum(r.max(axis=-1) / cap - 1.0, 0.0)
            return r[..., out].max(axis=-1) + 1e3 * sec1 * pen

        grid2 = j2_rows(table.r).reshape(table.shape)
        k2, v2, _, _ = _global_min(grid2, table.axes,
                                   lambda kk: float(j2_rows(_frf.frf(model, kk, "r"))),
                                   kmin, kmax, refine, max_starts)
        r2 = _frf.frf(model, k2, "r")
        if r2.max() <= cap and r2[out].max() < sec1 * (1 - 1e-6):
            k, peak, sec, tied = k2, float(r2.max()), float(r2[out].max()), True
    return PassiveResult(k=k, peak=peak, grid_peak=grid_peak, local_minima=ks,
                         local_peaks=ps, f_peak_hz=f_star, secondary_peak=sec,
                         tie_break=tied)
