"""Model updating: fit chosen rig parameters to measured natural frequencies.

The paper gives the natural frequencies f1 = 42.6 Hz, f3 = 296.4 Hz and the
total mass moment of inertia 0.215 kg m^2 (``model.natural_frequencies``)
but no geometry; the bundled rig files were tuned with ``fit``.  The same
function updates a rig file from natural frequencies measured on the real
rig (e.g. from run-down FFTs).

The fit is a bounded least-squares problem in the logarithms of the
parameters (all positive: stiffnesses, inertias, lengths, ...), with the
relative residuals

    r_m = (f_m(p) - f_m^target) / f_m^target     (hybrid model, eq. 3)
    r_I = (I_total(p) - I_target) / I_target     (if an inertia is given)

weighted by ``weights``.  Modes are matched by their number in ascending
order (1 = first elastic mode).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
from scipy.optimize import least_squares

from ...model.natural_frequencies import (PAPER_TARGETS_HZ, PAPER_TOTAL_INERTIA_KGM2,
                                          natural_frequencies_hz)
from ...model.rig import Rig, get_path, with_parameters


@dataclass(frozen=True)
class Parameter:
    """One fitted quantity.

    Attributes
    ----------
    paths : rig-file paths set to the same value (e.g. both inertial disks),
        see ``rig.with_parameters`` for the path syntax.
    lower, upper : bounds (> 0) in the unit of the field.
    name : label (default: the first path).
    """

    paths: tuple[str, ...]
    lower: float
    upper: float
    name: str = ""

    @property
    def label(self) -> str:
        return self.name or self.paths[0]


@dataclass(frozen=True)
class FitResult:
    """Outcome of ``fit``.

    Attributes
    ----------
    rig : the updated rig.
    values, initial : fitted and starting value of each parameter (by label).
    target_hz, achieved_hz : {mode number: frequency [Hz]}.
    target_inertia_kgm2, achieved_inertia_kgm2 : total inertia of the line
        (None when not fitted).
    residuals : relative residuals (frequencies, then inertia).
    success, message, nfev : from the optimiser.
    """

    rig: Rig
    values: dict
    initial: dict
    target_hz: dict
    achieved_hz: dict
    target_inertia_kgm2: float | None
    achieved_inertia_kgm2: float
    residuals: np.ndarray
    success: bool
    message: str
    nfev: int
    paths: dict = field(default_factory=dict)

    @property
    def max_relative_error(self) -> float:
        """Largest |relative residual| (unweighted)."""
        errs = [abs(self.achieved_hz[m] / f - 1.0) for m, f in self.target_hz.items()]
        if self.target_inertia_kgm2 is not None:
            errs.append(abs(self.achieved_inertia_kgm2 / self.target_inertia_kgm2 - 1))
        return max(errs) if errs else 0.0

    def path_values(self) -> dict:
        """{rig-file path: fitted value}, e.g. to write back into the file."""
        return {p: self.values[lab] for lab, ps in self.paths.items() for p in ps}


def _as_parameters(parameters, rig: Rig) -> list[Parameter]:
    out = []
    if isinstance(parameters, Mapping):
        parameters = [Parameter(tuple([p]) if isinstance(p, str) else tuple(p),
                                *bounds) for p, bounds in parameters.items()]
    for p in parameters:
        if isinstance(p, str):
            v = float(get_path(rig.data, p))
            p = Parameter((p,), v / 10.0, v * 10.0)
        if not (0 < p.lower < p.upper):
            raise ValueError(f"{p.label}: need 0 < lower < upper")
        out.append(p)
    return out


def fit(rig: Rig, parameters, targets: Mapping[int, float],
        total_inertia_kgm2: float | None = None,
        weights: Mapping | None = None, model: str = "hybrid",
        max_nfev: int = 200, xtol: float = 1e-12) -> FitResult:
    """Fit rig parameters to target natural frequencies (model updating).

    Parameters
    ----------
    rig : starting rig.
    parameters : sequence of ``Parameter`` or of rig-file paths (bounds then
        0.1x..10x the current value), or a mapping {path or tuple of paths:
        (lower, upper)}.
    targets : {mode number (1 = first elastic mode): frequency [Hz]}.
    total_inertia_kgm2 : target total inertia of the line [kg m^2] or None.
    weights : {mode number or "inertia": weight} (default 1).
    model : "hybrid" (default) or "fem" (74 elements).
    max_nfev, xtol : passed to ``scipy.optimize.least_squares``.

    Returns
    -------
    FitResult
    """
    params = _as_parameters(parameters, rig)
    if not targets and total_inertia_kgm2 is None:
        raise ValueError("nothing to fit: give targets and/or total_inertia_kgm2")
    modes = sorted(int(m) for m in targets)
    if modes and modes[0] < 1:
        raise ValueError("mode numbers start at 1 (first elastic mode)")
    weights = dict(weights or {})
    wvec = np.array([float(weights.get(m, 1.0)) for m in modes]
                    + ([float(weights.get("inertia", 1.0))]
                       if total_inertia_kgm2 is not None else []))
    f_target = np.array([float(targets[m]) for m in modes])
    n_modes = modes[-1] if modes else 0
    init = np.array([float(get_path(rig.data, p.paths[0])) for p in params])
    x0 = np.log(np.clip(init, [p.lower for p in params], [p.upper for p in params]))
    lo = np.log([p.lower for p in params])
    hi = np.log([p.upper for p in params])

    def updated(x):
        vals = {}
        for p, v in zip(params, np.exp(x)):
            for path in p.paths:
                vals[path] = v
        return with_parameters(rig, vals)

    def evaluate(r):
        f = natural_frequencies_hz(r, n_modes, model)
        res = [f[m - 1] / ft - 1.0 for m, ft in zip(modes, f_target)]
        if total_inertia_kgm2 is not None:
            res.append(r.total_inertia_kgm2 / total_inertia_kgm2 - 1.0)
        return np.nan_to_num(np.array(res), nan=10.0), f

    def residual(x):
        return wvec * evaluate(updated(x))[0]

    sol = least_squares(residual, x0, bounds=(lo, hi), x_scale=1.0,
                        xtol=xtol, ftol=1e-14, gtol=1e-14, max_nfev=max_nfev,
                        diff_step=1e-7)
    best = updated(sol.x)
    res, f = evaluate(best)
    return FitResult(
        rig=best,
        values={p.label: float(v) for p, v in zip(params, np.exp(sol.x))},
        initial={p.label: float(v) for p, v in zip(params, init)},
        target_hz={m: float(t) for m, t in zip(modes, f_target)},
        achieved_hz={m: float(f[m - 1]) for m in modes},
        target_inertia_kgm2=total_inertia_kgm2,
        achieved_inertia_kgm2=best.total_inertia_kgm2,
        residuals=res, success=bool(sol.success), message=str(sol.message),
        nfev=int(sol.nfev), paths={p.label: p.paths for p in params})


#: the calibration of the bundled rig files (docs/models.md): the
#: parameters fitted to the paper's f1, f3 and total inertia
PAPER_PARAMETERS = (
    Parameter(("elements[overload_coupling].stiffness_nm_rad",), 5.0e2, 5.0e4,
              "overload coupling stiffness [N m/rad]"),
    Parameter(("elements[coupling_2].stiffness_nm_rad",), 1.0e4, 2.0e6,
              "brake-side coupling stiffness [N m/rad]"),
    Parameter(("elements[inertial_disk_1].inertia_kgm2",
               "elements[inertial_disk_2].inertia_kgm2"), 0.01, 0.2,
              "inertial disks 1 and 2 [kg m^2]"),
)


def fit_paper(rig: Rig) -> FitResult:
    """Re-run the calibration of the bundled rigs: the paper's f1, f3 and
    total inertia by the overload-coupling and brake-side coupling
    stiffnesses and the (equal) inertias of the two heavy disks."""
    return fit(rig, PAPER_PARAMETERS, PAPER_TARGETS_HZ,
               total_inertia_kgm2=PAPER_TOTAL_INERTIA_KGM2)

