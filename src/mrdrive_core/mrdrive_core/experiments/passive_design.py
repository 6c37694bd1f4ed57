"""Eq. 10 examined: which constant k is the best passive design?

Eq. 10 picks k minimising the largest FRF_r over frequency (a minimax /
H-infinity criterion on the tool-torque FRF).  The start-up the paper
scores is a transient: the excitation sweeps through the resonances once,
so the relevant quantity is the energy of the response, not its worst
harmonic amplitude.  Three criteria are compared here with the time-domain
truth (the plant's dynamic RMS, ``optimal.limit.best_constant``):

* ``eq10`` : min_k max_f FRF_r(f, k) (``control.laws.passive_optimum``);
* ``h2``   : min_k int FRF_r(f, k)^2 df over the FRF band (an H2 norm of
  the tool-torque path, unweighted);
* ``startup`` : the linear prediction of the paper's measure itself.  With
  constant k the line and its dampers are linear and time-invariant, so the
  segment torques of a start-up are T_s(f) = Y_e,s(f, k) T_e(f) + Y_r,s(f,
  k) M_r(f) (``control.frf.segment_response``: exact per-frequency
  responses, rings included), with T_e, M_r the excitation of the start-up
  estimated once (here: the uncontrolled run's motor and tool torques over
  the window, zero-padded so the circular convolution is the causal one);
  back in time, the measure's filter A = I - F gives D and its RMS.  The
  only approximation is that the excitation is held at the uncontrolled
  run's (the motor's reaction to the damping is neglected).

Units: k in N m s/rad, frequencies in Hz, torques in N m; measures in %.
"""
from __future__ import annotations

import numpy as np
from scipy import optimize

from ..analysis.measures import WINDOW_S
from ..control import frf as _frf
from ..model.lines import build_line, first_elastic_hz
from ..plant import plant as _plant
from ..optimal.limit import LimitProblem, LimitSettings, best_constant, filter_operator

#: zero padding of the start-up excitation [s] (the line's slowest decay,
#: 1/(zeta1 omega1) ~ 0.8 s at zeta1 = 0.5 %, fits many times)
PAD_S = 8.0


class StartupPredictor:
    """Linear prediction of the dynamic RMS of a constant-k start-up.

    Parameters
    ----------
    rig : Rig.
    excitation : (fs [Hz], T_e (N,) [N m], M_r (N,) [N m]) over the window
        from switch-on; None: the uncontrolled run's.
    window_s : the measure's window [s]; pad_s : padded length [s].
    """

    def __init__(self, rig, excitation=None, window_s: float = WINDOW_S,
                 pad_s: float = PAD_S):
        self.rig = rig
        line = build_line(self.rig, "hybrid")
        if excitation is None:
            tr = _plant.simulate(self.rig, duration_s=window_s)
            fs = 1.0 / float(tr.t[1] - tr.t[0])
            excitation = (fs, np.asarray(tr.motor_torque), np.asarray(tr.retarding_torque))
        fs, te, mr = excitation
        self.fs = float(fs)
        self.n_w = int(round(window_s * self.fs)) + 1
        self.n_pad = int(round(pad_s * self.fs))
        f = np.fft.rfftfreq(self.n_pad, 1.0 / self.fs)
        J = np.array([d.ring_inertia_kgm2 for d in self.rig.dampers], dtype=float)
        self.model = _frf.frf_model(line, J, f[1:])
        u = np.zeros((2, self.n_pad))
        u[0, :self.n_w] = np.asarray(te, dtype=float)[:self.n_w]
        u[1, :self.n_w] = np.asarray(mr, dtype=float)[:self.n_w]
        self.U = np.fft.rfft(u, axis=1)
        self.A = filter_operator(self.n_w, self.fs, 0.25 * first_elastic_hz(line))
        self.r_off = self.dynamic_rms(np.zeros(J.size), off=True)

    def torques(self, k, off: bool = False) -> np.ndarray:
        """Predicted segment torques over the window (n_w, n_seg) [N m]."""
        k = np.zeros(self.model.n_dampers) if off else np.asarray(k, dtype=float)
        Ye = _frf.segment_response(self.model, k, "e")
        Yr = _frf.segment_response(self.model, k, "r")
        Tf = Ye * self.U[0, 1:, None] + Yr * self.U[1, 1:, None]
        # f = 0: the rigid-body mode; its low-frequency limit (removed by A)
        Tf = np.vstack([Ye[:1] * self.U[0, 0] + Yr[:1] * self.U[1, 0], Tf])
        return np.fft.irfft(Tf, n=self.n_pad, axis=0)[:self.n_w]

    def dynamic_rms(self, k, off: bool = False) -> float:
        """Predicted pooled dynamic RMS [N m]."""
        D = self.A @ self.torques(k, off)
        return float(np.sqrt(np.mean(D ** 2)))

    def percent(self, k) -> float:
        """Predicted dynamic RMS, % of the uncontrolled run."""
        return 100.0 * self.dynamic_rms(k) / self.r_off


def _box_minimum(func, k_min, k_max, n_grid: int = 9, polish: int = 2):
    """min of func(k) over the box: log grid, then bounded Nelder-Mead in
    ln k from the best ``polish`` points; returns (k, value)."""
    lo = np.log(np.maximum(k_min, 1e-3 * k_max))
    hi = np.log(k_max)
    axes = [np.linspace(a, b, n_grid) for a, b in zip(lo, hi)]
    mesh = np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(lo), -1).T
    vals = np.array([func(np.exp(x)) for x in mesh])
    best_x, best_v = mesh[int(np.argmin(vals))], float(np.min(vals))
    for i in np.argsort(vals)[:polish]:
        r = optimize.minimize(lambda x: func(np.exp(np.clip(x, lo, hi))), mesh[i],
                              method="Nelder-Mead", bounds=list(zip(lo, hi)),
                              options=dict(xatol=1e-3, fatol=1e-6, maxiter=200))
        if r.fun < best_v:
            best_x, best_v = np.clip(r.x, lo, hi), float(r.fun)
    return np.exp(best_x), best_v


def h2_optimum(setup) -> tuple[np.ndarray, float]:
    """min_k int FRF_r(f, k)^2 df over the controller's FRF band; (k, value [Hz])."""
    w = _frf.trapezoid_weights(setup.model.freq_hz)

    def h2(k):
        return float(np.sum(w * _frf.frf(setup.model, k, "r") ** 2))

    return _box_minimum(h2, setup.k_min, setup.k_max)


def startup_optimum(predictor: StartupPredictor, k_min, k_max) -> tuple[np.ndarray, float]:
    """min_k of the predicted start-up dynamic RMS; (k, predicted %)."""
    return _box_minimum(predictor.percent, np.asarray(k_min), np.asarray(k_max))


def coupling_damping_variant(rig, scale: float):
    """The rig with every coupling's dashpot [N m s/rad] times ``scale``
    (a lightly damped line for scale < 1)."""
    from ..model.rig import with_parameters

    vals = {f"elements[{e.name}].damping_nms_rad": float(e.damping_nms_rad) * scale
            for e in rig.elements if getattr(e, "damping_nms_rad", None) is not None}
    return with_parameters(rig, vals)


def examine_eq10(rig, problem: LimitProblem | None = None, setup=None) -> dict:
    """Eq. 10's k against the time-domain best constant and the two other
    criteria, each k scored through the plant on the paper's measure.

    Returns {"rig", "rows": [{criterion, k, dynamic_percent_of_off,
    criterion_value}], "best_constant": ...}."""
    from ..control.controllers import control_setup

    problem = problem or LimitProblem(rig, LimitSettings())
    setup = setup or control_setup(rig)
    pred = StartupPredictor(rig)

    def plant_percent(k):
        return float(problem.value(problem.to_u(np.asarray(k, dtype=float))))

    bc = best_constant(problem)
    k_h2, v_h2 = h2_optimum(setup)
    k_su, v_su = startup_optimum(pred, setup.k_min, setup.k_max)
    rows = [
        {"criterion": "eq10 (min max_f FRF_r)", "k": setup.passive.k.tolist(),
         "criterion_value": float(setup.passive.peak)},
        {"criterion": "h2 (min int FRF_r^2 df)", "k": k_h2.tolist(),
         "criterion_value": v_h2},
        {"criterion": "startup (predicted dynamic RMS)", "k": k_su.tolist(),
         "criterion_value": v_su},
        {"criterion": "time-domain best constant", "k": list(bc["k"]),
         "criterion_value": bc["objective"]},
    ]
    for r in rows:
        r["dynamic_percent_of_off"] = plant_percent(r["k"])
        r["predicted_percent_of_off"] = pred.percent(r["k"])
    return {"rig": rig.name, "rows": rows, "best_constant": bc["k"]}
