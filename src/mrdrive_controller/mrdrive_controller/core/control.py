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
from itertools import product

import numpy as np
from scipy import optimize

from . import frf as _frf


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


@dataclass(frozen=True)
class PassiveResult:
    """Outcome of eq. 10.

    k : (n_d,) optimum [N m s/rad]; peak : max_f FRF_r at k [-];
    grid_peak : max_f FRF_r over the table grid (table shape) [-];
    local_minima : (m, n_d) k of every discrete local minimum of the grid;
    local_peaks : (m,) their refined peaks [-].
    """

    k: np.ndarray
    peak: float
    grid_peak: np.ndarray
    local_minima: np.ndarray
    local_peaks: np.ndarray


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


def passive_optimum(model: _frf.FrfModel, table: _frf.FrfTable, k_min,
                    k_max, refine: bool = True,
                    max_starts: int = 6) -> PassiveResult:
    """Eq. 10, globally: grid search, then refinement from the
    ``max_starts`` best local minima of the grid; the best refined value
    wins."""
    kmin = np.asarray(k_min, dtype=float).reshape(-1)
    kmax = np.asarray(k_max, dtype=float).reshape(-1)
    grid_peak = table.r.max(axis=1).reshape(table.shape)
    minima = grid_local_minima(grid_peak)
    minima.sort(key=lambda i: grid_peak[i])
    minima = minima[:max(1, max_starts)]
    lo = np.log(np.maximum(kmin, 1e-3 * kmax))
    hi = np.log(kmax)
    cands, peaks = [], []
    for idx in minima:
        k0 = np.array([table.axes[a][i] for a, i in enumerate(idx)])
        best_k, best_p = k0, float(grid_peak[idx])
        if refine:
            x0 = np.clip(np.log(np.maximum(k0, 1e-300)), lo, hi)

            def obj(x):
                return peak_frf_r(model, np.exp(np.clip(x, lo, hi)))

            res = optimize.minimize(obj, x0, method="Nelder-Mead",
                                    bounds=list(zip(lo, hi)),
                                    options=dict(xatol=1e-3, fatol=1e-6,
                                                 maxiter=200))
            if res.fun < best_p:
                best_k, best_p = np.exp(np.clip(res.x, lo, hi)), float(res.fun)
        cands.append(np.clip(best_k, kmin, kmax))
        peaks.append(best_p)
    i = int(np.argmin(peaks))
    return PassiveResult(k=cands[i], peak=peaks[i], grid_peak=grid_peak,
                         local_minima=np.array(cands),
                         local_peaks=np.array(peaks))
