"""Identification of the rig parameters the paper does not print, each from
a paper datum that is *not* the controlled reduction (issue 12).

The unknowns, their bounds and data (docs/identification.md holds the
argument and the numbers):

* **f2** (second natural frequency, bound 60-250 Hz): the knob is the
  diameter of the shaft between the MR dampers (the paper: mode 2 has "the
  relatively great modal displacement gradient at this part"), refitted
  together with the three calibration parameters of
  ``calibrate.PAPER_PARAMETERS`` (this package) so that f1 = 42.6 Hz,
  f3 = 296.4 Hz and J = 0.215 kg m^2 stay exact (``with_f2``).  Data: the uncontrolled
  dynamic peaks "almost 15-20 times greater than the rated torque" of the
  two most affected segments of the nominal rig (Fig. 5a, 5b), fitted in
  log least squares, subject to the FFT remark (the start-up dynamic torque
  between the dampers is mode-2 dominated: ``mode2_share`` >= 0.5) as a hard
  constraint (``identify_f2``).
* **line damping**: the three coupling dashpots and the Voigt retardation
  time tau as separate unknowns, the modal damping ratios of modes 1-3
  bounded to 0.05-1 %.  The peaks do not identify them (the whole bound box
  moves the peaks less than 1 Hz of f2 does; ``damping_peak_sensitivity``);
  the default is the prior: one loss factor eta = 2 % for the elastic
  element of every coupling (``coupling_dashpots``) and the steel Voigt tau
  (material loss factor 5e-4 at f3).
* **ring inertia**: bounded by each ring <= 0.02 kg m^2 (the cap) and the
  paper's "slight run-up retardation" (at most +20 % at the passive
  optimum, a check on the prediction side: ``prediction.passive_retardation``);
  a drum MR damper that delivers the torque the laws ask weighs about the cap
  (``mr_drum``, ``lightest_drum``), so the default is the cap.  On a real
  rig J is identified from a run-up with the dampers held at a constant k
  (the rings engaged, no control law): ``held_k_run``, ``fit_ring_inertia``.

Only runs without a control law are simulated here: ``uncontrolled_run``
(k = 0) refuses a controller and ``held_k_run`` holds one constant command;
nothing here builds a controller, an FRF table or calls ``closed_loop``
(``READS_CONTROLLED_RUNS`` is False by construction; tests assert it).

Units: SI (Hz for frequencies, N m s/rad, s, kg m^2, N m, Pa).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...analysis import measures as ms
from ...model import hybrid
from ...model.lines import build_line, first_elastic_hz
from ...model.natural_frequencies import (PAPER_TARGETS_HZ, PAPER_TOTAL_INERTIA_KGM2,
                                          natural_frequencies_hz)
from ...model.rig import Rig, get_path, with_parameters
from ...plant import plant as _plant
from . import calibrate

#: the identification never simulates a controlled run (see module doc)
READS_CONTROLLED_RUNS = False

PAPER_F1_HZ = PAPER_TARGETS_HZ[1]
PAPER_F3_HZ = PAPER_TARGETS_HZ[3]
PAPER_J_KGM2 = PAPER_TOTAL_INERTIA_KGM2

# ---------------------------------------------------------------------------
# bounds and priors (each with its argument in docs/identification.md)
# ---------------------------------------------------------------------------
#: f2 bound [Hz] (issue 12: 60-250 Hz)
F2_BOUNDS_HZ = (60.0, 250.0)
#: modal damping ratios of modes 1-3 [-] (a steel line with low-loss couplings)
ZETA_BOUNDS = (5e-4, 1e-2)
#: Voigt retardation time of the steel shafts [s]: a material loss factor
#: eta = tau omega = 5e-4 (quenched and tempered steel, 1e-4 .. 1e-3) at f3,
#: where the Voigt term matters most; bound 0 .. 1e-6 s (eta <= 0.19 % at f3)
TAU_STEEL_S = 5e-4 / (2 * math.pi * PAPER_F3_HZ)
TAU_BOUNDS_S = (0.0, 1e-6)
#: prior loss factor of the couplings' elastic elements [-]: a metallic
#: (steel disc pack / laminae / spring) element; elastomers have 0.1-0.2
ETA_COUPLING_PRIOR = 0.02
#: each free ring at most this [kg m^2] (issue 12)
RING_CAP_KGM2 = 0.02
#: the passive-optimum run-up may be at most this much longer [-]
RETARDATION_MAX = 0.20

#: rig paths of the line-damping unknowns
DAMPING_PATHS = {
    "d_overload": "elements[overload_coupling].damping_nms_rad",
    "d_coupling_1": "elements[coupling_1].damping_nms_rad",
    "d_coupling_2": "elements[coupling_2].damping_nms_rad",
    "tau": "shaft_defaults.tau_s",
    "c_ext": "shaft_defaults.c_nms_rad_m",
}
#: couplings and the elastic mode that strains each most (nominal line)
COUPLING_MODES = {"d_overload": ("overload_coupling", 1),
                  "d_coupling_1": ("coupling_1", 2),
                  "d_coupling_2": ("coupling_2", 3)}
#: the f2 knob: the diameter of the shaft between the MR dampers [m]
F2_PATH = "elements[shaft_between_dampers].diameter_m"
F2_PARAMETERS = calibrate.PAPER_PARAMETERS + (
    calibrate.Parameter((F2_PATH,), 0.008, 0.06, "shaft between the dampers, diameter [m]"),)

#: the most heavily affected segments of the nominal rig (Fig. 5a, 5b) and
#: the paper's peak range [Mn]: the smaller of their uncontrolled dynamic
#: peaks is matched to 15, the larger to 20 ("almost 15-20 times greater
#: than the rated torque")
PEAK_SEGMENTS = ("between_dampers", "overload_coupling")
PEAK_RANGE_MN = (15.0, 20.0)
#: the FFT remark: mode-2 share of the start-up dynamic torque between the
#: dampers at least this [-]
MODE2_SHARE_MIN = 0.5
#: f2 scan (the range the knob reaches with f1, f3 and J held: 62-150 Hz)
F2_SCAN_HZ = tuple(np.arange(62.0, 80.5, 1.0)) + tuple(np.arange(85.0, 151.0, 5.0))


# ---------------------------------------------------------------------------
# geometry: f2 with f1, f3, J held
# ---------------------------------------------------------------------------
def with_f2(rig: Rig, f2_hz: float, xtol: float = 1e-10) -> calibrate.FitResult:
    """Refit the rig so that (f1, f2, f3, J) = (42.6, f2_hz, 296.4, 0.215).

    Free: overload-coupling and brake-side coupling stiffness, the (equal)
    heavy disks, the diameter of the shaft between the dampers; 4 equations,
    4 unknowns.  Raises ValueError if the fit misses by more than 1e-6
    (f2 outside the reachable 62-150 Hz).
    """
    res = calibrate.fit(rig, F2_PARAMETERS, {1: PAPER_F1_HZ, 2: float(f2_hz), 3: PAPER_F3_HZ},
                        total_inertia_kgm2=PAPER_J_KGM2, xtol=xtol)
    if res.max_relative_error > 1e-6:
        raise ValueError(f"f2 = {f2_hz} Hz not reachable with f1, f3, J held "
                         f"(max rel. error {res.max_relative_error:.2e})")
    return res


# ---------------------------------------------------------------------------
# line damping
# ---------------------------------------------------------------------------
def with_line_damping(rig: Rig, **values) -> Rig:
    """Rig copy with line-damping unknowns replaced (keys of DAMPING_PATHS:
    d_overload, d_coupling_1, d_coupling_2 [N m s/rad], tau [s], c_ext
    [N m s/rad per m])."""
    return with_parameters(rig, {DAMPING_PATHS[k]: float(v) for k, v in values.items()})


def line_damping(rig: Rig) -> dict:
    """Current values of the line-damping unknowns of a rig."""
    return {k: float(get_path(rig.data, p)) for k, p in DAMPING_PATHS.items()}


def modal_damping(line, n: int = 3) -> np.ndarray:
    """Damping ratios [-] of elastic modes 1..n from the complex eigenvalues
    of (M, C, K) of a LinearLine, matched to the undamped modes by
    frequency."""
    nq = line.M.shape[0]
    Minv = np.linalg.inv(line.M)
    A = np.block([[np.zeros((nq, nq)), np.eye(nq)], [-Minv @ line.K, -Minv @ line.C]])
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 1e-6]
    out = []
    for w in np.asarray(line.omega)[1:n + 1]:
        i = int(np.argmin(np.abs(np.abs(lam) - w)))
        out.append(-lam[i].real / abs(lam[i]))
    return np.array(out)


#: what ``_kept`` keeps: per process, by (kind, the rig's content); a chart
#: moves one rig's mode-1 damping to many values, all from the same
#: sensitivity and the same current damping
_KEPT: dict = {}


def _kept(kind, rig: Rig, build):
    """``build()`` of ``rig``, computed once per process for the rig's content
    (``io.diskcache.rig_fingerprint``); arrays are returned as copies."""
    from ...io.diskcache import rig_fingerprint

    key = (kind, rig_fingerprint(rig))
    if key not in _KEPT:
        if len(_KEPT) > 32:
            _KEPT.clear()
        _KEPT[key] = build()
    v = _KEPT[key]
    return {k: a.copy() for k, a in v.items()} if isinstance(v, dict) else v.copy()


def damping_sensitivity(rig: Rig, n: int = 3) -> dict:
    """d zeta_m / d p for each line-damping unknown p [1/unit of p]: zeta is
    linear in them; from the modal line's diagonal, zeta_m = C_mm / (2
    omega_m M_mm) (light damping).  {name: (n,) array} (``_kept``)."""
    return _kept(("sensitivity", int(n)), rig, lambda: _damping_sensitivity(rig, n))


def _damping_sensitivity(rig: Rig, n: int) -> dict:
    zero = {k: 0.0 for k in DAMPING_PATHS}
    out = {}
    for k in DAMPING_PATHS:
        unit = dict(zero)
        unit[k] = 1.0
        ln = hybrid.modal_line(with_line_damping(rig, **unit), n_modes=n + 1)
        out[k] = np.diag(ln.C)[1:n + 1] / (2 * ln.omega[1:n + 1] * np.diag(ln.M)[1:n + 1])
    return out


def coupling_loss_factor(rig: Rig, name: str, f_hz: float) -> float:
    """Loss factor eta = d omega / k [-] of a coupling at f_hz [Hz] (a
    viscous dashpot d in parallel with the stiffness k)."""
    e = rig.element(name)
    return e.damping_nms_rad * 2 * math.pi * f_hz / e.stiffness_nm_rad


def coupling_dashpots(rig: Rig, eta: float, f_hz=None) -> dict:
    """Dashpots d = eta k / omega_m [N m s/rad] of the three couplings for a
    loss factor ``eta`` [-] at the natural frequency of the mode that strains
    each coupling most (``COUPLING_MODES``); ``f_hz``: f1..f3 [Hz] (default:
    the rig's)."""
    if f_hz is None:
        f_hz = natural_frequencies_hz(rig, 3)
    return {key: eta * rig.element(name).stiffness_nm_rad / (2 * math.pi * f_hz[m - 1])
            for key, (name, m) in COUPLING_MODES.items()}


def with_prior_damping(rig: Rig, eta: float = ETA_COUPLING_PRIOR,
                       tau: float = TAU_STEEL_S) -> Rig:
    """The rig with the coupling dashpots of one loss factor ``eta`` [-] and
    the Voigt tau [s]."""
    return with_line_damping(rig, tau=tau, **coupling_dashpots(rig, eta))


def dashpots_for_zeta(rig: Rig, zeta, tau: float | None = None,
                      c_ext: float | None = None) -> np.ndarray:
    """Coupling dashpots (d_overload, d_coupling_1, d_coupling_2) [N m s/rad]
    that give the modal damping ratios ``zeta`` (modes 1-3) [-] with the
    Voigt tau [s] and external c fixed (the rig's when None): one 3 x 3
    solve of the linear map; a negative entry means not reachable."""
    S = damping_sensitivity(rig)
    cur = line_damping(rig)
    tau = cur["tau"] if tau is None else tau
    c_ext = cur["c_ext"] if c_ext is None else c_ext
    A = np.column_stack([S["d_overload"], S["d_coupling_1"], S["d_coupling_2"]])
    b = np.asarray(zeta, dtype=float) - tau * S["tau"] - c_ext * S["c_ext"]
    return np.linalg.solve(A, b)


def with_mode_damping(rig: Rig, mode: int, zeta: float) -> Rig:
    """The rig with the dashpot that mainly damps ``mode`` (1: overload
    coupling, 2: coupling_1, 3: coupling_2) set so that that mode's damping
    ratio is ``zeta`` [-] (the other dashpots kept; clipped at 0)."""
    key = next(k for k, (_, m) in COUPLING_MODES.items() if m == mode)
    S = damping_sensitivity(rig)[key][mode - 1]
    z_now = _kept("zeta", rig, lambda: np.asarray(modal_damping(hybrid.modal_line(rig)),
                                                dtype=float))[mode - 1]
    d = line_damping(rig)[key] + (zeta - z_now) / S
    return with_line_damping(rig, **{key: max(d, 0.0)})


# ---------------------------------------------------------------------------
# runs without a control law and what is read off them
# ---------------------------------------------------------------------------
def uncontrolled_run(rig: Rig, duration_s: float = ms.WINDOW_S, controller=None,
                     line=None, output_rate_hz: float = 2000.0):
    """The uncontrolled start-up (k = 0, rings decoupled), a Trace.  Refuses
    a controller: the identification never reads a controlled run."""
    if controller is not None:
        raise ValueError("the identification uses uncontrolled runs only")
    line = line if line is not None else build_line(rig, "hybrid")
    return _plant.simulate(rig, duration_s=duration_s, controller=None,
                           plant=_plant.Plant(rig, line=line), output_rate_hz=output_rate_hz)


def held_k_run(rig: Rig, k, duration_s: float, output_rate_hz: float = 2000.0, line=None):
    """A start-up with every damper held at the constant coefficient ``k``
    [N m s/rad] from switch-on (the coils at a constant current): the rings
    engaged, no control law, nothing fed back.  Returns a Trace."""
    p = _plant.Plant(rig, line=line if line is not None else build_line(rig, "hybrid"))
    period = 1.0 / float(output_rate_hz)
    p.dt = period / math.ceil(period / p.dt - 1e-9)
    every = int(round(period / p.dt))
    n = int(round(duration_s / period))
    kk = np.broadcast_to(np.asarray(k, dtype=float), (p.nd,)).copy()
    rec = _plant.Recording(p.schema, n + 1, every)
    p.command(kk)
    rec.append(p.sample())
    p.advance(n * every * p.dt, kk, record=rec)
    return rec.trace({"model": p.model, "dt_s": p.dt, "duration_s": float(duration_s),
                      "output_rate_hz": float(output_rate_hz), "mode": "held-k",
                      "quasi_static_cutoff_hz": 0.25 * first_elastic_hz(p.line)})


def mode2_band(f_hz) -> tuple[float, float]:
    """Mode-2 band [Hz]: where mode 2's modal receptance 1/|w2^2 - w^2|
    exceeds those of modes 1 and 3, [sqrt((f1^2+f2^2)/2), sqrt((f2^2+f3^2)/2)]."""
    f1, f2, f3 = f_hz[:3]
    return math.sqrt(0.5 * (f1 ** 2 + f2 ** 2)), math.sqrt(0.5 * (f2 ** 2 + f3 ** 2))


@dataclass(frozen=True)
class Features:
    """What the identification reads off an uncontrolled run.

    peaks_total, peaks_dynamic : {segment: max |T| / Mn, max |T - T_qs| / Mn}
        over the measure's window [-].
    mode2_share : share of the start-up (t < STARTUP_S) dynamic torque
        between the dampers in the mode-2 band (Hann) [-].
    band_hz : the mode-2 band [Hz]; f_hz : f1..f3 [Hz]; zeta : zeta1..3 [-].
    """

    peaks_total: dict
    peaks_dynamic: dict
    mode2_share: float
    band_hz: tuple
    f_hz: tuple
    zeta: tuple
    extra: dict = field(default_factory=dict)


def features(rig: Rig, line=None, t_end: float = ms.WINDOW_S, res=None) -> Features:
    """Run the uncontrolled start-up (unless ``res`` is given) and read the
    identification data off it."""
    line = line if line is not None else build_line(rig, "hybrid")
    if res is None:
        res = uncontrolled_run(rig, t_end, line=line)
    mn = float(rig.rated_torque_nm)
    f = np.asarray(line.omega[1:4]) / (2 * math.pi)
    parts = ms.paper_parts(res, t_end)
    names = list(res.segment_names)
    band = mode2_band(f)
    share = ms.band_share(parts["t"], parts["dynamic"][:, names.index("between_dampers")],
                          [band], 0.0, ms.STARTUP_S)[0, 0]
    pt = ms.peaks_over(parts["total"], mn)
    pd = ms.peaks_over(parts["dynamic"], mn)
    return Features(peaks_total=dict(zip(names, map(float, pt))),
                    peaks_dynamic=dict(zip(names, map(float, pd))),
                    mode2_share=float(share), band_hz=band, f_hz=tuple(map(float, f)),
                    zeta=tuple(map(float, modal_damping(line))))


def peak_residual(feat: Features, target=PEAK_RANGE_MN, segments=PEAK_SEGMENTS) -> np.ndarray:
    """Log residuals [-] of the sorted uncontrolled dynamic peaks of
    ``segments`` against the sorted ``target`` [Mn]."""
    got = np.sort([feat.peaks_dynamic[s] for s in segments])
    return np.log(got / np.sort(np.asarray(target, dtype=float)))


# ---------------------------------------------------------------------------
# f2 from the paper's data: the peaks "almost 15-20" Mn and the FFT remark
# ---------------------------------------------------------------------------
def build(base: Rig, f2_hz: float, eta: float = ETA_COUPLING_PRIOR,
          tau: float = TAU_STEEL_S, geometry: dict | None = None) -> Rig:
    """The rig with f2 (f1, f3, J held; ``geometry`` = the fit's path values
    if known) and the prior line damping."""
    geo = geometry if geometry is not None else with_f2(base, f2_hz).path_values()
    return with_prior_damping(with_parameters(base, geo), eta, tau)


def f2_point(base: Rig, f2_hz: float, eta: float = ETA_COUPLING_PRIOR,
             tau: float = TAU_STEEL_S) -> dict:
    """Peak residual and mode-2 share of the uncontrolled nominal start-up at
    f2 [Hz] (one uncontrolled run); None when f2 is not reachable."""
    try:
        geo = with_f2(base, f2_hz).path_values()
    except ValueError:
        return None
    f = features(build(base, f2_hz, eta, tau, geo))
    res = peak_residual(f)
    return {"f2_hz": float(f2_hz), "residual": res.tolist(), "cost": float(res @ res),
            "mode2_share": f.mode2_share, "band_hz": list(f.band_hz),
            "peaks_dynamic": f.peaks_dynamic, "peaks_total": f.peaks_total,
            "zeta": list(f.zeta), "feasible": f.mode2_share >= MODE2_SHARE_MIN,
            "geometry": geo}


def _f2_point_star(args):
    return f2_point(*args)


def _scan(base, grid, eta, tau, workers, scheduler=None):
    from ..sweep import map_parallel
    pts = map_parallel(_f2_point_star, [(base, float(f), eta, tau) for f in grid], workers,
                       label="f2 scan runs", scheduler=scheduler)
    return [p for p in pts if p is not None]


def _refined(base, scan, key, eta, tau, step, workers, scheduler=None):
    """Best point of ``scan`` by ``key`` refined on a ``step`` grid between
    its neighbours."""
    cand = [s for s in scan if key(s) is not None]
    best = min(cand, key=key)
    fs = [s["f2_hz"] for s in scan]
    i = fs.index(best["f2_hz"])
    lo, hi = fs[max(i - 1, 0)], fs[min(i + 1, len(fs) - 1)]
    fine = _scan(base, np.round(np.arange(lo, hi + 1e-9, step), 9), eta, tau, workers,
                 scheduler)
    cand = [s for s in fine if key(s) is not None] or [best]
    return min(cand, key=key), fine


def identify_f2(base: Rig, grid_hz=F2_SCAN_HZ, eta: float = ETA_COUPLING_PRIOR,
                tau: float = TAU_STEEL_S, refine_hz: float = 0.1,
                workers: int = 2, scheduler: str | None = None) -> dict:
    """f2 [Hz]: log least squares of the nominal uncontrolled dynamic peaks
    of ``PEAK_SEGMENTS`` against the paper's 15-20 Mn, among the f2 whose
    start-up torque between the dampers is mode-2 dominated (share >= 0.5,
    the hard constraint of the FFT remark).  Also the peaks-only optimum
    (the constraint dropped).  Scans ``grid_hz``, then refines each optimum
    on a ``refine_hz`` grid between its scan neighbours (the runs on
    ``workers`` processes or the Dask cluster of ``scheduler``).

    Returns {"f2_hz", "best", "peaks_only": {"f2_hz", "best"}, "scan",
    "fine"}; raises ValueError if no scanned f2 is feasible.
    """
    scan = _scan(base, grid_hz, eta, tau, workers, scheduler)
    if not any(s["feasible"] for s in scan):
        raise ValueError("no f2 on the grid gives a mode-2 dominated start-up")
    best, fine = _refined(base, scan, lambda s: s["cost"] if s["feasible"] else None,
                          eta, tau, refine_hz, workers, scheduler)
    free, fine2 = _refined(base, scan, lambda s: s["cost"], eta, tau, refine_hz, workers,
                           scheduler)
    return {"f2_hz": best["f2_hz"], "best": best,
            "peaks_only": {"f2_hz": free["f2_hz"], "best": free},
            "scan": scan, "fine": fine + fine2}


def damping_peak_sensitivity(rig: Rig) -> dict:
    """How much the uncontrolled dynamic peaks of ``PEAK_SEGMENTS`` move when
    each coupling's mode is moved to the ends of ZETA_BOUNDS (the others
    kept): {"base": peaks, "modes": {m: {"low": peaks, "high": peaks}},
    "max_relative_change"} [Mn] (uncontrolled runs only)."""
    def pk(r):
        f = features(r)
        return [f.peaks_dynamic[s] for s in PEAK_SEGMENTS]

    base = pk(rig)
    out = {"base": base, "modes": {}}
    worst = 0.0
    for m in (1, 2, 3):
        row = {}
        for end, z in zip(("low", "high"), ZETA_BOUNDS):
            row[end] = pk(with_mode_damping(rig, m, z))
            worst = max(worst, max(abs(a / b - 1) for a, b in zip(row[end], base)))
        out["modes"][m] = row
    out["max_relative_change"] = worst
    return out


# ---------------------------------------------------------------------------
# the ring inertia: a drum MR damper design, the held-k run-up
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class MrDrum:
    """A drum-type MR rotary damper whose free inertia ring is the outer
    steel drum (all SI).

    Layout: the inner rotor (on the shaft: the rig's damper housing) carries
    the coil; the field crosses the MR gap h radially at two poles, each L/2
    long, at radius R, and returns axially through the drum wall of
    thickness t; one end web of thickness t_web closes the drum.

    torque_nm : Bingham yield torque 2 pi R^2 L tau_y [N m].
    k_off : off-state viscous coefficient 2 pi R^3 L eta_0 / h [N m s/rad].
    ring_inertia_kgm2, mass_kg : drum wall + end web [kg m^2], [kg].
    """

    radius_m: float
    active_length_m: float
    gap_m: float
    wall_m: float
    web_m: float
    drum_length_m: float
    tau_y_pa: float
    torque_nm: float
    k_off: float
    ring_inertia_kgm2: float
    mass_kg: float


#: MR fluid and magnetic design data (assumptions: an MRF-132DG class fluid,
#: yield stress 40-50 kPa at 0.6-0.8 T in the gap, off-state viscosity
#: about 0.1 Pa s; a steel wall carrying at most 1.4 T)
MR_TAU_Y_PA = 50.0e3
MR_ETA0_PAS = 0.1
MR_B_GAP_T = 0.7
MR_B_WALL_T = 1.4
STEEL_RHO = 7850.0


def mr_drum(torque_nm: float, *, radius_m: float = 0.075, gap_m: float = 1.0e-3,
            tau_y_pa: float = MR_TAU_Y_PA, eta0_pas: float = MR_ETA0_PAS,
            b_gap_t: float = MR_B_GAP_T, b_wall_t: float = MR_B_WALL_T,
            web_m: float = 0.006, seal_m: float = 0.015, rho: float = STEEL_RHO) -> MrDrum:
    """Size the drum for a yield torque [N m] at the gap radius R [m]
    (everything but the torque keyword-only).

    L = T / (2 pi R^2 tau_y); wall t = B_gap (L/2) / B_wall (the flux of one
    pole, B_gap 2 pi R L/2, returns axially through 2 pi R t); drum length
    L + seal_m; the ring is the wall (R + h .. R + h + t) plus an end web of
    thickness web_m out to R + h + t.
    """
    L = torque_nm / (2 * math.pi * radius_m ** 2 * tau_y_pa)
    t = b_gap_t * 0.5 * L / b_wall_t
    ri, ro = radius_m + gap_m, radius_m + gap_m + t
    ld = L + seal_m
    j_wall = rho * math.pi * ld * (ro ** 4 - ri ** 4) / 2
    m_wall = rho * math.pi * ld * (ro ** 2 - ri ** 2)
    j_web = rho * math.pi * web_m * ro ** 4 / 2
    m_web = rho * math.pi * web_m * ro ** 2
    k_off = 2 * math.pi * radius_m ** 3 * L * eta0_pas / gap_m
    return MrDrum(radius_m, L, gap_m, t, web_m, ld, tau_y_pa, float(torque_nm), k_off,
                  j_wall + j_web, m_wall + m_web)


def lightest_drum(torque_nm: float, tau_y_pa: float = MR_TAU_Y_PA,
                  radii_m=np.arange(0.040, 0.1201, 0.0025), **kw) -> MrDrum:
    """The drum of least ring inertia that gives ``torque_nm`` [N m] over the
    gap radii ``radii_m`` [m] (2.5 mm steps)."""
    return min((mr_drum(torque_nm, radius_m=float(R), tau_y_pa=tau_y_pa, **kw)
                for R in radii_m),
               key=lambda d: d.ring_inertia_kgm2)


def with_rings(rig: Rig, ring_inertia_kgm2: float, k_max: float | None = None) -> Rig:
    """Rig copy with every damper's ring inertia [kg m^2] (and k_max
    [N m s/rad]) set through the rig data (so a later ``with_parameters``
    keeps them)."""
    vals = {}
    for i in range(len(rig.dampers)):
        vals[f"dampers[{i}].ring_inertia_kgm2"] = float(ring_inertia_kgm2)
        if k_max is not None:
            vals[f"dampers[{i}].k_max"] = float(k_max)
    return with_parameters(rig, vals)


def motor_speed(trace) -> np.ndarray:
    """The motor cross-section's speed [rad/s] of a Trace."""
    return np.asarray(trace.sensor_speeds)[:, list(trace.sensor_names).index("motor")]


def fit_ring_inertia(t, omega_motor, base: Rig, k_held, bounds=(0.002, 0.05),
                     xtol: float = 1e-6) -> dict:
    """Ring inertia [kg m^2] (equal rings) from a recorded run-up with the
    dampers held at ``k_held`` [N m s/rad] (``held_k_run``): least squares
    of the motor speed [rad/s] at the times t [s], smoothed by the run-up
    low-pass (``measures.RUNUP_SMOOTH_HZ``), against the model's held-k
    run-up, bounded scalar search in ``bounds``.  With the rings engaged they
    add their inertia to the line's, so the rigid-body run-up reads it.

    Returns {"ring_inertia_kgm2", "cost", "nfev"}.
    """
    from scipy.optimize import minimize_scalar
    t = np.asarray(t, dtype=float)
    fs = 1.0 / (t[1] - t[0])
    w_obs = ms.butter_lowpass_filtfilt(np.asarray(omega_motor, dtype=float), fs,
                                       ms.RUNUP_SMOOTH_HZ)
    line = build_line(base, "hybrid")
    dur = float(t[-1])

    def cost(J):
        r = with_rings(base, J)
        tr = held_k_run(r, k_held, dur, output_rate_hz=fs, line=line)
        w = ms.butter_lowpass_filtfilt(motor_speed(tr), fs, ms.RUNUP_SMOOTH_HZ)
        n = min(len(w), len(w_obs))
        return float(np.mean((w[:n] - w_obs[:n]) ** 2))

    sol = minimize_scalar(cost, bounds=bounds, method="bounded",
                          options={"xatol": xtol})
    return {"ring_inertia_kgm2": float(sol.x), "cost": float(sol.fun), "nfev": int(sol.nfev)}


# ---------------------------------------------------------------------------
# output-error fit of a recorded uncontrolled run (the method for the real
# rig, checked on synthetic data; the paper prints no time histories)
# ---------------------------------------------------------------------------
def fit_uncontrolled_run(t, T, base: Rig, paths, start, windows_s=(0.1, 0.2, 0.4, 0.7, 1.0),
                         bounds=None, max_nfev: int = 40) -> dict:
    """Fit rig parameters to a recorded uncontrolled start-up.

    Output error: the segment torques T (N, n_seg) [N m] at t [s] against
    the model's uncontrolled run, each segment scaled by its RMS, least
    squares in the logarithms of the parameters, continued over growing
    windows [0, w] (``windows_s``): a short window has few oscillation
    cycles, so the frequency-like parameters start in the basin of the true
    minimum before the long window (where the damping shows) is used.

    paths : rig-file paths of the unknowns; start : starting values;
    bounds : (lower, upper) sequences or None (start / 10 .. start * 10).
    Returns {"values": {path: value}, "cost", "nfev"}.
    """
    from scipy.optimize import least_squares
    t = np.asarray(t, dtype=float)
    T = np.asarray(T, dtype=float)
    x = np.log(np.asarray(start, dtype=float))
    lo, hi = ((x - math.log(10), x + math.log(10)) if bounds is None
              else (np.log(bounds[0]), np.log(bounds[1])))
    scale = np.sqrt(np.mean(T ** 2, axis=0))
    rate = 1.0 / (t[1] - t[0])
    nfev, sol = 0, None
    for w in windows_s:
        sel = t <= w + 1e-12
        n = int(sel.sum())

        def resid(xx):
            r = with_parameters(base, dict(zip(paths, np.exp(xx))))
            res = uncontrolled_run(r, float(t[sel][-1]), output_rate_hz=rate)
            return ((res.segment_torques[:n] - T[sel]) / scale).ravel()

        sol = least_squares(resid, x, bounds=(lo, hi), diff_step=1e-5, xtol=1e-12,
                            ftol=1e-12, gtol=1e-12, max_nfev=max_nfev)
        x = sol.x
        nfev += int(sol.nfev)
    return {"values": dict(zip(paths, np.exp(x).tolist())), "cost": float(sol.cost),
            "nfev": nfev}


# ---------------------------------------------------------------------------
# the identification of all unknowns, its table, the rig-file values
# ---------------------------------------------------------------------------
#: the drum the rig file's rings stand for (docs/identification.md): the
#: yield torque it is designed for [N m] (the most the laws ask of one damper
#: on the identified rigs at J = 0.02, ``mrdrive predict``) and the fluid's
#: yield stress at the gap field [Pa] (LORD: iron-particle MR fluids reach
#: 50-100 kPa at 150-250 kA/m)
DRUM_DESIGN_TORQUE_NM = 92.0
DRUM_DESIGN_TAU_Y_PA = 60.0e3


@dataclass(frozen=True)
class Unknown:
    """One row of the identification table.

    name, unit : label and SI unit; bound : (lo, hi) in that unit;
    bound_source : where the bound comes from; datum : the paper datum (or
    prior) the value is fitted to; value : the identified value; residual :
    how well the datum is met (text); paths : the rig-file paths the value
    goes to; kind : "identified", "derived", "prior" or "bound binds".
    """

    name: str
    unit: str
    bound: tuple
    bound_source: str
    datum: str
    value: float
    residual: str
    kind: str
    paths: tuple = ()

    @property
    def inside_bound(self) -> bool:
        lo, hi = self.bound
        tol = 1e-9 * max(abs(lo), abs(hi))
        return lo - tol <= self.value <= hi + tol

    def as_dict(self) -> dict:
        return {"name": self.name, "unit": self.unit, "bound": list(self.bound),
                "bound_source": self.bound_source, "datum": self.datum,
                "value": self.value, "residual": self.residual, "kind": self.kind,
                "paths": list(self.paths), "inside_bound": self.inside_bound}


def _damping_bound(S: dict, key: str, mode: int, rest: float) -> tuple:
    """The range of dashpot ``key`` [N m s/rad] that puts zeta of ``mode``
    into ZETA_BOUNDS with the other contributions ``rest`` [-] fixed."""
    s = S[key][mode - 1]
    lo, hi = ((z - rest) / s for z in ZETA_BOUNDS)
    return (max(lo, 0.0), hi)


def identify(base: Rig, workers: int = 2, f2_result: dict | None = None,
             scheduler: str | None = None) -> dict:
    """Identify every unknown of the rig from uncontrolled runs only.

    base : the rig whose line is refitted (the nominal rig: the paper's peak
        datum is of the nominal rig; the reverse rig shares the line).
    f2_result : a previous ``identify_f2`` result to reuse (else scanned,
        about 2 min on 2 workers; or on the Dask cluster of ``scheduler``).

    Returns {"unknowns": [Unknown...], "values": {rig path: value} (what
    goes into the rig file), "f2": the identify_f2 result, "features": of
    the identified rig, "zeta", "damping_peaks": damping_peak_sensitivity,
    "drum": the design drum (MrDrum fields), "geometry_fit": max relative
    error of f1, f3, J}.
    """
    f2r = f2_result if f2_result is not None else identify_f2(base, workers=workers,
                                                                   scheduler=scheduler)
    f2 = float(f2r["f2_hz"])
    fit = with_f2(base, f2)
    geo = fit.path_values()
    rig = build(base, f2, geometry=geo)
    line = build_line(rig, "hybrid")
    feat = features(rig, line=line)
    zeta = modal_damping(line)
    S = damping_sensitivity(rig)
    dl = line_damping(rig)
    sens = damping_peak_sensitivity(rig)
    drum = lightest_drum(DRUM_DESIGN_TORQUE_NM, DRUM_DESIGN_TAU_Y_PA)
    best, free = f2r["best"], f2r["peaks_only"]["best"]
    res = peak_residual(feat)
    pk = [feat.peaks_dynamic[s] for s in PEAK_SEGMENTS]
    err = fit.max_relative_error
    rows = [Unknown(
        "f2", "Hz", F2_BOUNDS_HZ, "issue 12 (60-250 Hz; the knob reaches 62-150 Hz "
        "with f1, f3, J held)",
        "uncontrolled dynamic peaks 'almost 15-20' Mn of Fig. 5a/5b (log least squares), "
        f"subject to the FFT remark (mode-2 share >= {MODE2_SHARE_MIN})",
        f2, f"peaks {pk[0]:.2f} / {pk[1]:.2f} Mn (log residual {res[0]:+.3f} / {res[1]:+.3f}), "
        f"mode-2 share {feat.mode2_share:.3f}; peaks only: f2 = {free['f2_hz']:.1f} Hz, "
        f"residual {free['residual'][0]:+.3f} / {free['residual'][1]:+.3f}, share "
        f"{free['mode2_share']:.3f}", "identified", ())]
    for p in F2_PARAMETERS:
        v = fit.values[p.label]
        rows.append(Unknown(
            p.label.split(" [")[0], p.label.split("[")[-1].rstrip("]"), (p.lower, p.upper),
            "calibration bounds (identification.calibrate)",
            f"f1 = {PAPER_F1_HZ}, f2, f3 = {PAPER_F3_HZ} Hz, J = {PAPER_J_KGM2} kg m^2 "
            "(4 equations, 4 unknowns)", v, f"max relative error {err:.1e}",
            "derived", p.paths))
    names = {"d_overload": "overload coupling dashpot", "d_coupling_1": "coupling 1 dashpot",
             "d_coupling_2": "coupling 2 dashpot"}
    for key, (cname, m) in COUPLING_MODES.items():
        rest = zeta[m - 1] - S[key][m - 1] * dl[key]
        rows.append(Unknown(
            names[key], "N m s/rad", _damping_bound(S, key, m, rest),
            f"zeta{m} within 0.05-1 % (issue 12: a steel line with low-loss couplings)",
            "the peaks do not identify it (the whole zeta bound moves them by at most "
            f"{100 * sens['max_relative_change']:.1f} %); prior: loss factor eta = "
            f"{ETA_COUPLING_PRIOR:g} of the coupling's elastic element at f{m}",
            dl[key], f"zeta{m} = {100 * zeta[m - 1]:.3f} %, eta = "
            f"{coupling_loss_factor(rig, cname, feat.f_hz[m - 1]):.4f}", "prior",
            (DAMPING_PATHS[key],)))
    rows.append(Unknown(
        "Voigt retardation time tau", "s", TAU_BOUNDS_S,
        "steel material loss factor eta = tau omega <= 1e-3 at f3 (QT steel 1e-4..1e-3)",
        "no datum (material); prior eta = 5e-4 at f3", float(dl["tau"]),
        f"adds {100 * dl['tau'] * S['tau'][0]:.3f} / {100 * dl['tau'] * S['tau'][1]:.3f} / "
        f"{100 * dl['tau'] * S['tau'][2]:.3f} % to zeta1..3", "prior",
        (DAMPING_PATHS["tau"],)))
    for m in (1, 2, 3):
        rows.append(Unknown(
            f"zeta{m} (mode {m} damping ratio)", "-", ZETA_BOUNDS, "issue 12",
            "from the dashpots, tau and c above (complex eigenvalues)", float(zeta[m - 1]),
            f"{100 * zeta[m - 1]:.3f} %", "derived", ()))
    rows.append(Unknown(
        "ring inertia (each)", "kg m^2", (0.0, RING_CAP_KGM2),
        "issue 12 cap (0.02); passive-optimum run-up <= +20 % ('slight run-up "
        "retardation', checked by `mrdrive predict`)",
        f"a drum MR damper delivering {DRUM_DESIGN_TORQUE_NM:g} N m (the most the laws ask) "
        f"with a {DRUM_DESIGN_TAU_Y_PA / 1e3:g} kPa fluid: R {1e3 * drum.radius_m:.0f} mm, "
        f"L {1e3 * drum.active_length_m:.0f} mm, wall {1e3 * drum.wall_m:.1f} mm, "
        f"ring {drum.ring_inertia_kgm2:.4f} kg m^2",
        RING_CAP_KGM2, f"the cap binds (the drum's own ring {drum.ring_inertia_kgm2:.4f})",
        "bound binds", tuple(f"dampers[{i}].ring_inertia_kgm2" for i in range(len(rig.dampers)))))
    values = dict(geo)
    values.update({DAMPING_PATHS[k]: dl[k] for k in ("d_overload", "d_coupling_1",
                                                     "d_coupling_2", "tau")})
    values.update({f"dampers[{i}].ring_inertia_kgm2": RING_CAP_KGM2
                   for i in range(len(rig.dampers))})
    return {"unknowns": rows, "values": values, "f2": f2r, "features": feat,
            "zeta": zeta.tolist(), "damping_peaks": sens,
            "drum": drum.__dict__, "geometry_fit": err,
            "all_inside_bounds": all(u.inside_bound for u in rows)}


def rig_bounds(rig) -> list[tuple[str, float, tuple]]:
    """(name, value, (lo, hi)) of every identified quantity of a rig, read
    off the rig itself: f2 [Hz], zeta1..3 [-], tau [s], each ring [kg m^2],
    and the refitted geometry within its calibration bounds.  The check
    behind ``Unknown.inside_bound`` for a rig file (tests, ``identify``)."""
    line = hybrid.modal_line(rig)
    f2 = float(line.omega[2] / (2 * math.pi))
    zeta = modal_damping(line)
    out = [("f2", f2, F2_BOUNDS_HZ)]
    out += [(f"zeta{m}", float(zeta[m - 1]), ZETA_BOUNDS) for m in (1, 2, 3)]
    out.append(("tau", float(get_path(rig.data, DAMPING_PATHS["tau"])), TAU_BOUNDS_S))
    out += [(f"ring {d.name}", d.ring_inertia_kgm2, (0.0, RING_CAP_KGM2)) for d in rig.dampers]
    for p in F2_PARAMETERS:
        for path in p.paths:
            out.append((path, float(get_path(rig.data, path)), (p.lower, p.upper)))
    return out


def rig_values(rig, paths) -> dict:
    """{path: value} of a rig for the given rig paths."""
    return {p: float(get_path(rig.data, p)) for p in paths}


# ---------------------------------------------------------------------------
# writing values into a rig file (comments kept)
# ---------------------------------------------------------------------------
def _number(v: float, digits: int) -> str:
    """A YAML 1.1 float literal (mantissa with a dot, signed exponent)."""
    s = f"{float(v):.{digits}g}"
    if "e" in s:
        mant, exp = s.split("e")
        if "." not in mant:
            mant += ".0"
        s = f"{mant}e{exp}"
    elif "." not in s:
        s += ".0"
    return s


def _item_spans(text: str, section: str):
    """(start, end) character spans of the flow-mapping items ``- {...}`` of
    the top-level list ``section`` in a rig file's text."""
    m = re.search(rf"(?m)^{re.escape(section)}:\s*$", text)
    if not m:
        raise KeyError(f"no top-level list {section!r}")
    nxt = re.search(r"(?m)^[A-Za-z_]", text[m.end():])
    stop = m.end() + (nxt.start() if nxt else len(text) - m.end())
    spans, i = [], m.end()
    while True:
        a = text.find("- {", i, stop)
        if a < 0:
            return spans
        b = text.find("}", a, stop)
        spans.append((a, b + 1))
        i = b + 1


def _replace_in(text: str, span, key: str, new: str, path: str) -> str:
    a, b = span
    seg = text[a:b]
    pat = re.compile(rf"(\b{re.escape(key)}:\s*)([-+0-9.eE]+)")
    if len(pat.findall(seg)) != 1:
        raise KeyError(f"{path}: {key} not found once in its item")
    return text[:a] + pat.sub(lambda mm: mm.group(1) + new, seg) + text[b:]


def write_rig_values(path, values: dict, digits: int = 7) -> dict:
    """Write ``{rig path: value}`` into the rig file ``path`` in place,
    keeping its comments and layout; only numbers already present are
    replaced.  Paths: ``elements[name].key``, ``dampers[i].key``,
    ``section.key`` (a top-level block mapping).  The file is read back and
    every value compared (relative 10^-(digits-1)); returns {path: written
    literal}.  Raises KeyError for a path the file does not hold."""
    import yaml

    path = Path(path)
    text = path.read_text(encoding="utf-8")
    written = {}
    for p, v in values.items():
        new = _number(v, digits)
        m = re.fullmatch(r"(elements|dampers)\[([^\]]+)\]\.(\w+)", p)
        if m:
            sec, ref, key = m.groups()
            spans = _item_spans(text, sec)
            if ref.isdigit():
                span = spans[int(ref)]
            else:
                hits = [s for s in spans if re.search(rf"\bname:\s*{re.escape(ref)}\b",
                                                      text[s[0]:s[1]])]
                if len(hits) != 1:
                    raise KeyError(f"{p}: item {ref!r} not found once")
                span = hits[0]
            text = _replace_in(text, span, key, new, p)
        else:
            sec, key = p.split(".")
            m2 = re.search(rf"(?m)^{re.escape(sec)}:\s*\n((?:[ \t]+.*\n|[ \t]*#.*\n|\s*\n)*)",
                           text)
            if not m2:
                raise KeyError(f"{p}: no block {sec!r}")
            text = _replace_in(text, (m2.start(1), m2.end(1)), key, new, p)
        written[p] = new
    data = yaml.safe_load(text)
    for p, v in values.items():
        got = float(get_path(data, p))
        if abs(got - float(v)) > 10.0 ** (1 - digits) * max(abs(float(v)), 1e-300):
            raise ValueError(f"{p}: wrote {written[p]}, read back {got}")
    path.write_text(text, encoding="utf-8")
    return written
