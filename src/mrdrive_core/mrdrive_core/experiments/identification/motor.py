"""The paper's motor figures: computed from the model, compared with the
paper's targets, and the motor parameters fitted to them.

The paper prints five figures of its motor (rated speed, starting and
breakdown torque, the initial 60 Hz torque amplitude of the direct-on-line
start and the run-up time) and no circuit parameters.  :func:`figures`
computes the five from a :class:`~mrdrive_core.plant.motor.MotorParams`
(the steady ones from the equivalent circuit, ``plant.motor_steady``; the
transient and the run-up from a rigid-rotor start, ``plant.motor_runup``),
:func:`compare` checks them against :data:`TARGETS`, and :func:`fit_params`
fits the free handles (:data:`FIT_BOUNDS`) by weighted least squares
(:data:`FIT_WEIGHTS`).  The defaults of ``MotorParams`` are that fit
(docs/motor.md); ``mrdrive motor`` prints the comparison, ``--fit`` refits.

SI units: rpm for speeds as the paper gives them, s, N m (ratios to the
rated torque M_n), Ohm, H, kg m^2.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ...plant import motor
from ...plant import motor_runup as runup
from ...plant import motor_steady as steady
from ...plant.load import LoadParams
from ...plant.motor import MotorParams

#: target, tolerance and tolerance kind ("abs" or "rel") of each figure
TARGETS = {
    # 2 % of the rated slip (1800 - 1680 rpm), not of the speed: 2 % of
    # 1680 rpm (34 rpm) would be 28 % of the slip
    "rated_speed_rpm": (1680.0, 0.02 * 120.0, "abs"),
    "starting_torque_ratio": (3.9, 0.02, "rel"),
    "breakdown_torque_ratio": (4.65, 0.02, "rel"),
    "transient_60hz_ratio": (5.8, 0.02, "rel"),
    "runup_time_s": (0.51, 0.02, "rel"),
}


def figures(params: MotorParams | None = None, inertia: float = 0.215, load=None,
            dt: float = 2e-5, t_end: float = 1.5, runup_band: float = 0.10) -> dict:
    """The paper's five motor figures computed from the model.

    - ``rated_speed_rpm``: steady speed under a constant M_n (equivalent
      circuit, stable branch) [rpm];
    - ``starting_torque_ratio``: T(s = 1)/M_n (equivalent circuit);
    - ``breakdown_torque_ratio``: T_b/M_n, the largest torque of the steady
      torque-speed curve on 0 < s <= 1;
    - ``transient_60hz_ratio``: A/M_n of ``motor_runup.transient_amplitude``
      in a direct-on-line start of the rigid line;
    - ``runup_time_s``: ``motor_runup.runup_time`` (speed first within
      ``runup_band`` of its final mean) of the rigid ``inertia`` [kg m^2]
      under ``load`` (default: eq. 12 with z = 2, k = 2, mean reading).

    Also returned, for information: ``runup_time_5pct_s``,
    ``runup_time_2pct_s`` (tighter bands), ``final_speed_rpm`` (mean under
    the load), ``breakdown_slip``, ``rated_slip``, ``pullup_torque_ratio``
    (min of the steady curve between breakdown and standstill),
    ``kloss_start_bound_ratio`` (``motor_steady.kloss_start_bound``: the smallest
    starting torque any cage rotor can have with this breakdown torque and
    rated slip), ``transient_envelope0_ratio``, ``transient_tau_s``,
    ``transient_freq_hz`` (see ``motor_runup.transient_amplitude``), and time-domain
    readings of the quasi-static torque from the same run:
    ``td_initial_centre_ratio`` and ``td_initial_amplitude_ratio`` (envelope
    mid-line and half-width at the first trough), ``td_mean_2_6_ratio``
    (mean of T_e over supply periods 2 to 6, i.e. 1/f ... 6/f) and
    ``td_max_quasistatic_ratio`` (largest one-period moving mean of T_e,
    ``motor_runup.period_mean``, from 2/f to the 2 % run-up time).
    """
    params = params or MotorParams()
    lp = load if load is not None else LoadParams()
    mn = lp.Mn
    s_n = steady.slip_at_torque(params, mn)
    run = runup.simulate_rigid(params, inertia, lp, t_end=t_end, dt=dt)
    tr = runup.transient_amplitude(run, params)
    t_up, wf = runup.runup_time(run, runup_band)
    t_up2 = runup.runup_time(run, 0.02)[0]
    tc, tmean = runup.period_mean(run, params)
    period = 1.0 / params.f_supply
    sel = (tc >= 2.0 * period) & (tc <= t_up2)
    w26 = (run.t >= period) & (run.t < 6.0 * period)
    tb = steady.breakdown_torque(params)
    return {
        "rated_speed_rpm": (1.0 - s_n) * params.omega_sync * 30.0 / math.pi,
        "starting_torque_ratio": float(steady.steady_state_torque(params, 1.0)) / mn,
        "breakdown_torque_ratio": tb / mn,
        "transient_60hz_ratio": tr["amplitude"] / mn,
        "runup_time_s": t_up,
        "runup_band": runup_band,
        "runup_time_5pct_s": runup.runup_time(run, 0.05)[0],
        "runup_time_2pct_s": t_up2,
        "final_speed_rpm": wf * 30.0 / math.pi,
        "breakdown_slip": steady.breakdown_slip(params),
        "rated_slip": s_n,
        "pullup_torque_ratio": steady.pullup_torque(params) / mn,
        "kloss_start_bound_ratio": steady.kloss_start_bound(s_n, tb / mn) * tb / mn,
        "transient_envelope0_ratio": tr["envelope0"] / mn,
        "transient_tau_s": tr["tau"],
        "transient_freq_hz": tr["freq"],
        "td_initial_centre_ratio": tr["centre_env"] / mn,
        "td_initial_amplitude_ratio": tr["amplitude_env"] / mn,
        "td_mean_2_6_ratio": float(np.mean(run.T_e[w26])) / mn,
        "td_max_quasistatic_ratio": (float(np.max(tmean[sel])) / mn if sel.any()
                                     else math.nan),
    }


def compare(figs: dict, targets: dict | None = None) -> list[dict]:
    """Rows {name, target, obtained, tolerance (abs), error, pass} per target."""
    rows = []
    for name, (tgt, tol, kind) in (targets or TARGETS).items():
        atol = tol * abs(tgt) if kind == "rel" else tol
        got = float(figs[name])
        rows.append({"name": name, "target": tgt, "obtained": got, "tolerance": atol,
                     "error": got - tgt, "pass": bool(abs(got - tgt) <= atol)})
    return rows


#: parameters :func:`fit_params` may free, with the ranges it may search
#: (physically plausible for a ~4 kW, 4-pole, 400 V cage motor; see
#: docs/motor.md for the argument of each bound) [Ohm or H].  Besides the
#: fields of MotorParams three handles describe a single cage inside the
#: double-cage model (two identical cages, which behave exactly as one):
#: "R_r" sets R_r1 = R_r2 = 2 R_r, "L_lr" sets L_lr1 = L_lr2 = 2 L_lr
#: (L_lr12 = 0), and "L_l" ties L_ls = L_lr to one value.
FIT_BOUNDS = {
    "R_s": (0.3, 2.0),
    "L_ls": (1.5e-3, 12e-3),
    "L_m": (0.1, 0.4),
    "R_r1": (1.0, 15.0),
    "L_lr1": (0.3e-3, 8e-3),
    "R_r2": (0.3, 3.0),
    "L_lr2": (2e-3, 30e-3),
    "L_lr12": (0.1e-3, 6e-3),
    "R_r": (0.5, 5.0),
    "L_lr": (1.5e-3, 12e-3),
    "L_l": (1.5e-3, 12e-3),
}
FIT_NAMES = tuple(FIT_BOUNDS)
#: the free parameters of the default fit and their deterministic start
FIT_FREE = ("R_s", "L_l", "R_r")
FIT_START = (0.8, 5e-3, 2.0)
#: relative weights of the figures in the default fit (residual =
#: weight (obtained - target)/tolerance): the three figures that a cage
#: rotor can meet together (rated speed, 60 Hz amplitude, run-up) are
#: weighted 5x; the starting and breakdown torques cannot both be met with
#: the rated slip (``motor_steady.kloss_start_bound``) and share the remainder.
FIT_WEIGHTS = {"rated_speed_rpm": 5.0, "transient_60hz_ratio": 5.0, "runup_time_s": 5.0,
               "starting_torque_ratio": 1.0, "breakdown_torque_ratio": 1.0}


def _with(base: MotorParams, names, values) -> MotorParams:
    """``base`` with the fit handles ``names`` set to ``values``."""
    kw, cage = {}, {}
    for n, v in zip(names, values):
        v = float(v)
        if n == "L_l":
            kw["L_ls"] = v
            cage["L_lr"] = v
        elif n in ("R_r", "L_lr"):
            cage[n] = v
        else:
            kw[n] = v
    mp = replace(base, **kw)
    return motor.single_cage(mp, **cage) if cage else mp


def fit_params(targets: dict | None = None, base: MotorParams | None = None,
               free=FIT_FREE, start=FIT_START, bounds: dict | None = None,
               weights: dict | None = None, **fig_kwargs):
    """Weighted least-squares fit of motor parameters to the figure targets.

    Residuals are weight (obtained - target)/tolerance of each target
    (``weights`` default :data:`FIT_WEIGHTS`, 1 for a target not named);
    the ``free`` handles (:data:`FIT_BOUNDS`) are fitted in log space by
    ``scipy.optimize.least_squares`` (trust-region reflective, inside
    ``bounds``, default :data:`FIT_BOUNDS`) from the deterministic ``start``
    (same order as ``free``); the other fields stay at ``base`` (default:
    the :class:`MotorParams` defaults; V_ll = 400 V, L_m = 0.2 H, p = 2,
    60 Hz are fixed there).  ``fig_kwargs`` go to :func:`figures`
    (inertia, load, dt, ...).

    Returns
    -------
    (MotorParams, dict)
        the fitted parameters and {"figures", "rows", "residuals" (weighted),
        "nfev", "at_bound"} (free handles within 0.1 % of a bound).
    """
    from scipy.optimize import least_squares

    targets = targets or TARGETS
    base = base or MotorParams()
    bounds = dict(FIT_BOUNDS, **(bounds or {}))
    weights = dict(FIT_WEIGHTS if weights is None else weights)
    free = tuple(free)
    for n in free:
        if n not in bounds:
            raise ValueError(f"cannot fit {n!r}; choose from {tuple(bounds)}")
    lo = np.log([bounds[n][0] for n in free])
    hi = np.log([bounds[n][1] for n in free])
    w = np.array([weights.get(k, 1.0) for k in targets])

    def resid(lx):
        try:
            figs = figures(_with(base, free, np.exp(lx)), **fig_kwargs)
        except ValueError:  # e.g. breakdown torque below M_n
            return np.full(len(targets), 1e3)
        return w * np.array([(figs[k] - t) / (tol * abs(t) if kind == "rel" else tol)
                             for k, (t, tol, kind) in targets.items()])

    x0 = np.clip(np.log(np.asarray(start, dtype=float)), lo + 1e-9, hi - 1e-9)
    sol = least_squares(resid, x0, bounds=(lo, hi), diff_step=1e-2, jac="3-point", xtol=1e-10,
                        ftol=1e-12, gtol=1e-12, method="trf")
    mp = _with(base, free, np.exp(sol.x))
    figs = figures(mp, **fig_kwargs)
    at_bound = [n for n, v, a, b in zip(free, sol.x, lo, hi) if min(v - a, b - v) < 1e-3]
    return mp, {"figures": figs, "rows": compare(figs, targets),
                "residuals": resid(sol.x), "nfev": int(sol.nfev), "at_bound": at_bound}
