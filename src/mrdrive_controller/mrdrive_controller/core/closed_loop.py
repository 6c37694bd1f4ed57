"""Controllers for the plant core and closed-loop batch runs (no ROS).

``make_controller(rig, mode)`` returns ``callable(DriveSample) -> k_command``
for ``mrdrive_sim.core.plant.simulate``:

* ``"off"``: returns None, i.e. k = 0 exactly (rings decoupled), the
  paper's uncontrolled rig;
* ``"passive"``: the constant eq. 10 optimum;
* ``"semi-active"``: every control period, the speed-only excitation
  estimate (``estimator``) and the eq. 9 solve (``control``).

The controllers read ``sample.t``, ``sample.sensor_names`` and
``sample.sensor_speeds`` only (what the rig's encoders measure).

``compare`` runs the three modes and reports, per named segment and for the
three together, the RMS of the elastic torque as a percentage of the
uncontrolled run, next to the paper's values.

Rig ``control`` keys read here and in ``frf`` / ``estimator``: ``f_max_hz``
(FRF band, default 400), ``df_hz`` (0.5), ``k_grid`` (log points per
damper axis, 16), ``supply_hz`` (60), ``pole_pairs`` (2), ``a_fs`` (5.8),
``a_slip`` (0.25), ``breakdown_ratio`` (4.65), ``line_width_hz`` (2.0),
``speed_filter_s`` (0.01), ``duration_s`` (compare's run length, 1.5).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import control as _control
from . import estimator as _est
from . import frf as _frf

MODES = ("off", "passive", "semi-active")

#: the paper's RMS results, % of the undamped (uncontrolled) system
PAPER_PERCENT = {
    "nominal": {"semi-active": 51.4, "passive": 49.7},
    "reverse": {"semi-active": 42.9, "passive": 41.7},
}


@dataclass(frozen=True)
class ControlSetup:
    """Start-up products shared by the controllers of one rig.

    model : FrfModel; table : FrfTable over the device range; passive :
    PassiveResult (eq. 10); law : SemiActiveLaw (eq. 9, fallback = the
    passive optimum); estimator : EstimatorConfig; k_min, k_max : (n_d,)
    device range [N m s/rad].
    """

    model: _frf.FrfModel
    table: _frf.FrfTable
    passive: _control.PassiveResult
    law: _control.SemiActiveLaw
    estimator: _est.EstimatorConfig
    k_min: np.ndarray
    k_max: np.ndarray


def _load(rig):
    if isinstance(rig, str):
        from mrdrive_sim.core.rig import load_rig
        return load_rig(rig)
    return rig


def control_setup(rig, line=None) -> ControlSetup:
    """Build FRF tables, the passive optimum and the eq. 9 law for a rig
    (its modal line unless ``line`` is given)."""
    rig = _load(rig)
    model = _frf.rig_frf_model(rig, line=line)
    table = _frf.frf_table(model, _frf.rig_axes(rig))
    kmin = np.array([d.k_min for d in rig.dampers], dtype=float)
    kmax = np.array([d.k_max for d in rig.dampers], dtype=float)
    passive = _control.passive_optimum(model, table, kmin, kmax)
    law = _control.semi_active_law(table, kmin, kmax, k_fallback=passive.k)
    ctl = dict(getattr(rig, "control", None) or {})
    motor = dict(getattr(rig, "motor", None) or {})
    over = {}
    # nameplate data: the rig's motor overrides (core.motor.MotorParams
    # names f_supply, p) unless rig.control says otherwise
    for key, mkey in (("supply_hz", "f_supply"), ("pole_pairs", "p")):
        if key not in ctl and mkey in motor:
            over[key] = type(getattr(_est.EstimatorConfig, key))(motor[mkey])
    cfg = _est.config_from_rig(rig, model.freq_hz, **over)
    return ControlSetup(model=model, table=table, passive=passive, law=law,
                        estimator=cfg, k_min=kmin, k_max=kmax)


class SemiActiveController:
    """Eq. 9 every call, from the measured speeds of a DriveSample.

    The only mutable part is the controller's own filter state and a log
    of (t [s], k [N m s/rad], slip [-]) for Fig. 6-like plots.
    """

    def __init__(self, setup: ControlSetup, log: bool = True):
        self.setup = setup
        self.cfg = setup.estimator
        self.state = _est.EstimatorState()
        self._resolved = False
        self.log = [] if log else None

    def _resolve(self, sample) -> None:
        """Rows of "motor" and "tool" in the sample's sensor list."""
        self.cfg = _est.with_sensor_rows(self.cfg, getattr(sample, "sensor_names", ()))
        self._resolved = True

    def __call__(self, sample) -> np.ndarray:
        if not self._resolved:
            self._resolve(sample)
        self.state, spec = _est.update(self.cfg, self.state,
                                       getattr(sample, "t", np.nan),
                                       getattr(sample, "sensor_speeds", None))
        k = _control.solve_eq9(self.setup.law, spec.e, spec.r)
        if self.log is not None:
            self.log.append((float(self.state.t), k.copy(), spec.slip))
        return k


class PassiveController:
    """Constant eq. 10 optimum."""

    def __init__(self, k):
        self.k = np.array(k, dtype=float)

    def __call__(self, sample) -> np.ndarray:
        return self.k.copy()


def _off(sample):
    """k = 0 exactly (None tells the plant: rings decoupled)."""
    return None


def make_controller(rig, mode: str, line=None, setup: ControlSetup | None = None):
    """``callable(DriveSample) -> k_command`` for ``plant.simulate``.

    Parameters
    ----------
    rig : Rig or bundled name / path.
    mode : "off" | "passive" | "semi-active".
    line : LinearLine used for the controller's FRFs (default: the rig's
        modal line).
    setup : a prebuilt ControlSetup (skips the start-up computation).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, not {mode!r}")
    if mode == "off":
        return _off
    setup = setup or control_setup(rig, line=line)
    if mode == "passive":
        return PassiveController(setup.passive.k)
    return SemiActiveController(setup)


def run_mode(rig, mode: str, duration_s: float = 1.5, model: str = "modal",
             setup: ControlSetup | None = None, **sim_kw):
    """One closed-loop start-up run; returns (SimResult, controller)."""
    from mrdrive_sim.core import plant
    rig = _load(rig)
    ctrl = make_controller(rig, mode, setup=setup)
    res = plant.simulate(rig, duration_s=duration_s,
                         controller=None if mode == "off" else ctrl,
                         model=model, **sim_kw)
    return res, ctrl


def rms(x: np.ndarray, axis=None) -> float | np.ndarray:
    """Root mean square."""
    return np.sqrt(np.mean(np.square(x), axis=axis))


#: end of the start-up window used for the start-up / steady split [s]
#: (the paper's run-up takes ca. 0.51 s)
STARTUP_S = 0.5


def static_response(line, res) -> np.ndarray:
    """Quasi-static elastic torque of the segments: the static response of
    the elastic modes to the instantaneous external torques.

    T_qs(t) = S_k sum_{m: w_m > 0} Phi_m Phi_m^T f(t) / w_m^2, with
    f = b_motor T_e - b_tool M_r + B_damper M_D (the line's input form) and
    Phi_m the M-normalised modes of (K, M).  This is the torque a line
    without dynamic amplification (every mode quasi-static, the rigid-body
    acceleration taken by the inertia) would transmit under the recorded
    loads: what remains, T - T_qs, is the resonant part the paper's
    conclusion speaks of ("reduce ... to the quasi-static level ..., where
    dynamic amplifications ... have been almost completely suppressed").

    Parameters
    ----------
    line : LinearLine of the run (``res.settings["model"]``).
    res : SimResult (motor_torque, retarding_torque [N m], damper_torques
        (N, n_d) [N m] on the shaft).

    Returns
    -------
    (N, n_segments) quasi-static elastic torque [N m].
    """
    from scipy.linalg import eigh
    w2, phi = eigh(line.K, line.M)                  # phi^T M phi = I
    elastic = w2 > 1e-9 * float(np.max(w2))
    p = phi[:, elastic]
    flex = (p / w2[elastic]) @ p.T                  # [rad/(N m)]
    f = (np.outer(res.motor_torque, line.b_motor)
         - np.outer(res.retarding_torque, line.b_tool))
    md = np.asarray(res.damper_torques, dtype=float)
    if md.size:
        f = f + md @ line.B_damper.T
    return f @ (line.S_k @ flex).T


def _pct(x: np.ndarray, ref: np.ndarray):
    """100 RMS(x)/RMS(ref), None for an empty window."""
    return 100 * rms(x) / rms(ref) if x.size and ref.size else None


def summarise(rig, results: dict, setup: ControlSetup | None = None) -> dict:
    """JSON-ready comparison of runs ``{mode: SimResult}`` (needs "off").

    RMS over the whole run of the elastic torque T (and of its dynamic part
    T - T_qs, ``SimResult.quasi_static``) per segment and over the three
    segments together, as % of the "off" run; peaks |T|/Mn.
    """
    from mrdrive_sim.core import plant as _plant
    mn = float(rig.rated_torque_nm)
    off = results["off"]
    lines = {}

    def _resonant(res):
        model = res.settings.get("model", "modal")
        if model not in lines:
            lines[model] = _plant.build_line(rig, model)
        return res.segment_torques - static_response(lines[model], res)

    T0 = off.segment_torques
    D0 = T0 - off.quasi_static(T0)
    R0 = _resonant(off)
    early = off.t < STARTUP_S
    paper = PAPER_PERCENT.get(getattr(rig, "layout", rig.name), {})
    out = {"rig": rig.name, "layout": getattr(rig, "layout", ""),
           "rated_torque_nm": mn,
           "duration_s": float(off.t[-1] - off.t[0]),
           "measure": "RMS over the run of the elastic torque of each named "
                      "segment; 'all' = RMS over the three segments together; "
                      "dynamic = minus the f1/4 low-pass; resonant = minus the "
                      "static response to the instantaneous loads; start-up / "
                      "steady = t < / >= startup_s",
           "startup_s": STARTUP_S,
           "paper_percent_of_off": paper, "modes": {}}
    if setup is not None:
        out["k_passive"] = setup.passive.k.tolist()
        out["k_min"] = setup.k_min.tolist()
        out["k_max"] = setup.k_max.tolist()
    for mode, res in results.items():
        T = res.segment_torques
        D = T - res.quasi_static(T)
        Rz = _resonant(res)
        segs = {}
        for i, name in enumerate(res.segment_names):
            segs[name] = {
                "rms_percent_of_off": 100 * rms(T[:, i]) / rms(T0[:, i]),
                "rms_dynamic_percent_of_off": 100 * rms(D[:, i]) / rms(D0[:, i]),
                "rms_resonant_percent_of_off": 100 * rms(Rz[:, i]) / rms(R0[:, i]),
                "rms_over_mn": rms(T[:, i]) / mn,
                "peak_over_mn": float(np.max(np.abs(T[:, i]))) / mn,
            }
        ke = np.asarray(res.k_effective)
        out["modes"][mode] = {
            "rms_percent_of_off": 100 * rms(T) / rms(T0),
            "rms_dynamic_percent_of_off": 100 * rms(D) / rms(D0),
            "rms_resonant_percent_of_off": 100 * rms(Rz) / rms(R0),
            "rms_startup_percent_of_off": _pct(T[early], T0[early]),
            "rms_steady_percent_of_off": _pct(T[~early], T0[~early]),
            "paper_percent_of_off": paper.get(mode, 100.0 if mode == "off" else None),
            "segments": segs,
            "k_mean": ke.mean(axis=0).tolist() if ke.size else [],
        }
    return out


def compare(rig, duration_s: float | None = None, model: str = "modal",
            modes=MODES, setup: ControlSetup | None = None, **sim_kw):
    """Run ``modes`` (must include "off") for one rig.

    Returns (summary dict, {mode: SimResult}, {mode: controller}, setup).
    """
    rig = _load(rig)
    if duration_s is None:
        duration_s = float(dict(rig.control or {}).get("duration_s", 1.5))
    setup = setup or control_setup(rig)
    results, ctrls = {}, {}
    for mode in modes:
        results[mode], ctrls[mode] = run_mode(rig, mode, duration_s, model,
                                              setup=setup, **sim_kw)
    return summarise(rig, results, setup), results, ctrls, setup
