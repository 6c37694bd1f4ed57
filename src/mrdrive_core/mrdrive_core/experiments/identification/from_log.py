"""Model updating from a rig's own recording (issue 21, item 5).

A recorded uncontrolled (mode "off", k = 0) or passive (every damper held at
one constant k) start-up is fitted by re-simulating the batch core and
matching the recorded signals (output error).  Only what a rig records is
read (``RigRecord``):

* the encoder speeds ``sensor_speeds`` [rad/s] of the cross-sections the log
  carries (an encoder's speed is its count difference over the control
  period: the mean speed over the period, modelled by the trapezoid of the
  simulated speeds at the period's two ends);
* the torque meters: the ``segment_torques`` [N m] of the meters, each a
  named shaft segment (its elastic torque) or a coupling with a built-in
  meter (a ``sensing: model: rig`` log and the virtual rig's: the coupling's
  torque across its hubs through the meter's bandwidth, ``model.sensing``);
* the damper commands the rig sent (``DamperCommand.k``), for the held k;
* the damper coil currents ``coil_currents`` [A], when the log carries them
  (reported; the viscous dampers of the fit do not need them).

Never read: ``damper_torques``, ``ring_speeds``, ``k_effective``,
``motor_torque``, ``retarding_torque``, ``motor_currents`` and any segment
that is not a meter (model-only fields).

The fit (``fit_record``): bounded least squares in the logarithms of scale
factors on the model rig's values (``GROUPS``): the shaft material's shear
modulus (every shaft's stiffness), the stiffness of each coupling, the
dashpot of each coupling, the ring inertia (both rings alike; only with the
rings engaged, k > 0) and two motor-circuit scales (the rotor cage
resistances, the leakage inductances).  Residuals: each meter's torque
divided by its RMS, each encoder's speed divided by its RMS (weight
``SPEED_WEIGHT``), and a weak prior pull of the stiffnesses towards the
model rig's values (``PRIOR_WEIGHT``), continued over growing windows [0, w] (``STAGES``:
the stiffnesses alone on short windows first, so that the frequency-like
parameters start in the basin of the true minimum, as
``unknowns.fit_uncontrolled_run``; then the damping, then the run-up's
ring and motor).  The line of the fit keeps ``FIT_MODES`` modes
(``FIT_MODES_COUPLING`` with a coupling's meter).  A record may start up to
``MAX_START_S`` after the switch-on (the rig's stamps count from it); a
passive record's k applies from the state its first command answers
(``RigRecord.k_from_s``).

Bounds: every scale is searched within ``GROUPS``' box; each fitted value
and each derived quantity (f1-f3, zeta1-3, the ring inertia) is reported
with a 2-sigma bound from the linearised covariance s^2 (J^T J)^-1 at the
optimum, s^2 = 2 cost / (N - p).  The samples are treated as independent;
quantisation error and the encoders' smoothing are correlated in time, so
the bound is a lower bound of the true uncertainty (docs/identification.md
gives the recovered-against-hidden errors, which are the real check).

What the log cannot identify: the stator resistance and the magnetising
inductance act on the stator current and the supply power, which a rig log
of shaft speeds and torques does not carry; at the air gap they move the
torque much less than the rotor resistances and the leakages
(``not_identified``).  In an uncontrolled run (k = 0) the rings are
decoupled, so the ring inertia is not identifiable from it.

Units: SI (s, rad/s, N m, N m/rad, N m s/rad, kg m^2, Ohm, H, Pa, Hz).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np
import yaml

from ...model import hybrid
from ...model.lines import build_line
from ...model.natural_frequencies import natural_frequencies_hz
from ...model.rig import Rig, get_path, probe_rig, rig_from_dict
from ...plant import motor as _motor
from . import unknowns

#: model-only DriveState fields a rig cannot measure; never read here
MODEL_ONLY_FIELDS = ("damper_torques", "ring_speeds", "k_effective", "motor_torque",
                     "retarding_torque", "motor_currents")


@dataclass(frozen=True)
class Group:
    """One fitted scale factor s (the model rig's values times s).

    name : label; paths : rig-file paths scaled together (``motor.X``: the
    motor's circuit parameter X); bound : (lo, hi) search box of s [-];
    unit : unit of the first path's value; what : description.
    """

    name: str
    paths: tuple
    bound: tuple
    unit: str
    what: str


#: the fitted scale factors and their search boxes: stiffness +-50 %,
#: damping x0.1-10, ring 0.1-2.5x of the model's (0.002-0.05 kg m^2 on the
#: bundled rigs), motor circuit +-50 %
GROUPS = (
    Group("k_shafts", ("shaft_defaults.G_pa",), (0.5, 1.5), "Pa",
          "shear modulus of the shafts (every shaft's torsional stiffness)"),
    Group("k_overload", ("elements[overload_coupling].stiffness_nm_rad",), (0.5, 1.5),
          "N m/rad", "stiffness of the overload coupling"),
    Group("k_couplings", ("elements[coupling_2].stiffness_nm_rad",
                          "elements[coupling_1].stiffness_nm_rad"), (0.5, 1.5), "N m/rad",
          "stiffness of the two multi-disk couplings (coupling 2, coupling 1 alike)"),
    Group("d_overload", ("elements[overload_coupling].damping_nms_rad",), (0.1, 10.0),
          "N m s/rad", "dashpot of the overload coupling (mainly mode 1)"),
    Group("d_couplings", ("elements[coupling_2].damping_nms_rad",
                          "elements[coupling_1].damping_nms_rad"), (0.1, 10.0), "N m s/rad",
          "dashpots of the two multi-disk couplings alike (modes 2 and 3)"),
    Group("ring_inertia", ("dampers[*].ring_inertia_kgm2",), (0.1, 2.5), "kg m^2",
          "inertia of each damper's free ring (equal rings)"),
    Group("motor_R_r", ("motor.R_r1", "motor.R_r2"), (0.5, 1.5), "Ohm",
          "rotor cage resistances (outer and inner cage together)"),
    Group("motor_L_leak", ("motor.L_ls", "motor.L_lr1", "motor.L_lr2", "motor.L_lr12"),
          (0.5, 1.5), "H", "leakage inductances (stator, both cages, common)"),
)
#: the motor-circuit parameters the log does not identify, and why
NOT_IDENTIFIED = {
    "motor.R_s": "stator resistance: acts on the stator current and the supply power, "
                 "which a log of shaft speeds and torques does not carry",
    "motor.L_m": "magnetising inductance: sets the magnetising current, not the air-gap "
                 "torque-speed behaviour the shaft signals see",
    "motor cage split": "the two cages are scaled together: the run-up torque fixes "
                        "their combined behaviour, not each cage's resistance",
}
#: the continuation.  A stage is (window end [s], the groups freed (names;
#: "*" every group), the optimiser's function evaluations, low-pass [Hz] of
#: the residual's signals or None) or ("scan", group, window end [s]).
#: First every scale but the couplings' stiffness on the signals low-passed
#: below mode 3 (modes 1 and 2 slip slowly, so the windows can grow to the
#: whole start-up; measured: fitted on the full band from the start, the
#: dashpots grow to damp out a mode 3 whose phase is still wrong, or the
#: couplings' stiffness runs to its bound, and the fit ends at a residual
#: 20x the noise's).  Then the couplings' stiffness, which sets f3 (d ln f3 /
#: d ln s = 0.14, the shafts' 0.35, model rig), is scanned on the full band
#: (along it the residual has a minimum every few per cent: mode 3 slips a
#: cycle in a few tenths of a second), and last every scale is refined on
#: the full band.  The last window is cut at the record's end.
_LOW = ("k_shafts", "k_overload", "d_overload", "d_couplings", "ring_inertia",
        "motor_R_r", "motor_L_leak")
STAGES = ((0.1, _LOW, 5, 150.0), (0.3, _LOW, 5, 150.0), (0.6, _LOW, 5, 150.0),
          (1.0, _LOW, 5, 150.0), ("scan", "k_couplings", 1.0), (1.0, ("*",), 10, None))
#: the grid of a scan stage: the group's scale times these [-], the others
#: held, the best point kept
SCAN_GRID = tuple(np.exp(np.linspace(math.log(0.8), math.log(1.25), 23)))
#: weight of the prior on the stiffness scales (the model rig's values): a
#: residual PRIOR_WEIGHT sqrt(N) ln(s) per stiffness scale, N the data
#: residuals of the window, so a 10 % departure costs a quarter of what a
#: noise floor of 1 % RMS does.  Without it a stiffness the window does not
#: yet see (the couplings' before mode 3 shows, at 0.1-0.2 s) wanders to its
#: search bound (measured: 1.37 at 0.1 s, 1.50 at 0.2 s against 1.06
#: hidden) and the longer windows start outside the true minimum's basin.
#: Not on the dashpots: the same pull held a x2.5 dashpot at x1.9.
PRIOR_WEIGHT = 0.05
#: modal coordinates of the fit's line, the rigid-body mode included (6: up to
#: 679 Hz on the bundled rigs, above the 500 Hz Nyquist frequency of a 1 kHz
#: log; each further mode costs model-building time and adds nothing a
#: 1 kHz log resolves)
FIT_MODES = 6
#: modal coordinates of the fit's line when a meter is built into a coupling
#: (None: every mode to 1500 Hz, 11 on the bundled rigs).  The twist across
#: a stiff coupling holds the quasi-static share of the modes above the log's
#: Nyquist frequency: measured on a noise-free virtual-rig recording of the
#: sensed model rig (tests/core/test_identify_virtual_rig.py), coupling 1's
#: modelled meter missed the recorded one by 2.1 % of its RMS with 6 modes,
#: 0.58 % with 8 and 0.011 % with every mode, at about the same simulation
#: time (the step is set by the motor and the dampers, not the line)
FIT_MODES_COUPLING = None
#: weight of an encoder's residual against a meter's [-]
SPEED_WEIGHT = 1.0
#: the held k of a passive run may vary by this much [relative]
HELD_K_RTOL = 1e-9
#: a record may start this long after the switch-on [s] (its stamps are the
#: rig's time since the switch-on; the driver's first state comes a few
#: periods after it: the reference frame and the first speed window)
MAX_START_S = 0.02


@dataclass(frozen=True)
class RigRecord:
    """The signals of a recorded start-up that a rig measures (SI units).

    t : (n,) [s], t[0] the switch-on; period_s : the control period [s];
    sensor_names, speeds : encoders and their speeds (n, n_s) [rad/s];
    meter_names, torques : torque meters and their torques (n, n_m) [N m];
    k_held : (n_d,) held damper coefficient [N m s/rad] (0: mode off);
    mode : "off" or "passive"; coil_currents : (n, n_d) [A] or None;
    source : the file; k_from_s : the time from which the held k applies [s]
    (the state the first command answers: before it the rig's coils carry
    no set-point, 0 A, k = k_min; 0: from the switch-on).
    """

    t: np.ndarray
    period_s: float
    sensor_names: tuple
    speeds: np.ndarray
    meter_names: tuple
    torques: np.ndarray
    k_held: np.ndarray
    mode: str
    coil_currents: np.ndarray | None = None
    source: str = ""
    k_from_s: float = 0.0


class RecordError(ValueError):
    """A recording that cannot be fitted (one line, names the field)."""


def record_from_log(log, rig: Rig, meters=None, sensors=None) -> RigRecord:
    """The measured signals of a ``io.runlog.RunLog`` (``read_run``).

    meters : segment names that are torque meters (default: the rig's
    ``sensing`` torque meters if its file has that section, else every
    segment the log carries); sensors : encoder cross-sections (default:
    every sensor the log carries).  Raises RecordError.
    """
    src = getattr(log, "path", "recording")
    t = np.asarray(log.t, dtype=float)
    if len(t) < 50:
        raise RecordError(f"{src}: drive_state: {len(t)} states; a start-up needs >= 50")
    dt = np.diff(t)
    period = float(np.median(dt))
    if period <= 0 or np.max(np.abs(dt - period)) > 0.01 * period:
        raise RecordError(f"{src}: drive_state.header.stamp: not evenly spaced "
                          "(states lost or resent); refit a complete recording")
    if t[0] > MAX_START_S + 0.01 * period:
        raise RecordError(f"{src}: drive_state.header.stamp: the record starts at "
                          f"{t[0]:.4g} s; the fit needs the start-up from the switch-on "
                          f"(t = 0, at most {MAX_START_S:g} s later)")
    if np.max(np.abs(t / period - np.round(t / period))) > 0.01:
        raise RecordError(f"{src}: drive_state.header.stamp: the states are not on the "
                          "control period's grid from the switch-on (t = 0)")
    seg_names = tuple(log.segment_names)
    if meters is None:
        sensing = rig.data.get("sensing") or {}
        meters = sensing.get("torque_meters") or seg_names
        if meters and isinstance(meters[0], dict):
            meters = [m.get("segment", m.get("name")) for m in meters]
    meters = tuple(meters)
    for m in meters:
        if m not in seg_names:
            raise RecordError(f"{src}: segment_torques: no torque meter {m!r} in the log "
                              f"(it has {list(seg_names)})")
        if meter_kind(rig, m) is None:
            raise RecordError(f"{src}: segment_names: meter {m!r} is neither a segment nor "
                              f"a coupling element of rig {rig.name} (give --rig the rig "
                              "the recording was made on, or --meters)")
    sen_names = tuple(log.sensor_names)
    sensors = tuple(sensors) if sensors is not None else sen_names
    rig_sensors = {s.name for s in rig.sensors}
    for s in sensors:
        if s not in sen_names or s not in rig_sensors:
            raise RecordError(f"{src}: sensor_speeds: encoder {s!r} is not in both the log "
                              f"({list(sen_names)}) and rig {rig.name}")
    if not meters:
        raise RecordError(f"{src}: segment_torques: the log carries no torque meter")
    T = np.asarray(log.segment_torques, dtype=float)[:, [seg_names.index(m) for m in meters]]
    W = np.asarray(log.sensor_speeds, dtype=float)[:, [sen_names.index(s) for s in sensors]]
    for name, arr in (("segment_torques", T), ("sensor_speeds", W)):
        if not np.all(np.isfinite(arr)):
            raise RecordError(f"{src}: {name}: not finite")
    mode = str(getattr(log, "mode", "") or "")
    nd = len(rig.dampers)
    ck = np.asarray(getattr(log, "command_k", np.zeros((0, nd))), dtype=float)
    if mode not in ("off", "passive", "recorded", "held-k"):
        raise RecordError(f"{src}: metadata mode: {mode!r}; identify fits an uncontrolled "
                          "(off) or passive start-up only")
    if mode == "off" or len(ck) == 0:
        k = np.zeros(nd)
        mode = "off" if mode in ("off", "recorded") else mode
    else:
        if ck.shape[1] != nd:
            raise RecordError(f"{src}: DamperCommand.k: {ck.shape[1]} dampers, rig "
                              f"{rig.name} has {nd}")
        k = np.median(ck, axis=0)
        if np.max(np.abs(ck - k)) > HELD_K_RTOL * max(1.0, float(np.max(np.abs(k)))):
            raise RecordError(f"{src}: DamperCommand.k: the commands vary; identify fits "
                              "a start-up with k held constant (off or passive)")
        mode = "passive"
    k_from = 0.0
    if mode == "passive":
        ct = np.asarray(getattr(log, "command_state_t", ()), dtype=float)
        ct = ct[np.isfinite(ct)]
        k_from = float(ct.min()) if ct.size else float(t[0])
        k_from = period * round(k_from / period) if k_from > 0.5 * period else 0.0
    coil = None
    try:
        c = np.asarray(log.coil_currents, dtype=float)
        if c.size and np.all(np.isfinite(c)) and np.any(c != 0):
            coil = c
    except (AttributeError, KeyError, ValueError, IndexError):
        coil = None        # the log carries no coil currents
    return RigRecord(t=t, period_s=period, sensor_names=sensors, speeds=W,
                     meter_names=meters, torques=T, k_held=k, mode=mode,
                     coil_currents=coil, source=str(src), k_from_s=k_from)


# ---------------------------------------------------------------------------
# the model: a rig with scale factors applied, and its simulated record
# ---------------------------------------------------------------------------
def _base_values(rig: Rig, paths) -> list[float]:
    mp = _motor.MotorParams.from_rig(rig)
    out = []
    for p in paths:
        if p.startswith("motor."):
            out.append(float(getattr(mp, p.split(".", 1)[1])))
        elif "[*]" in p:
            out.append(float(get_path(rig.data, p.replace("[*]", "[0]"))))
        else:
            out.append(float(get_path(rig.data, p)))
    return out


def scaled_values(rig: Rig, groups, scales) -> dict:
    """{rig path: value} of the model rig's values times the scales
    (``dampers[*]`` expanded to every damper)."""
    out = {}
    for g, s in zip(groups, scales):
        for p, v in zip(g.paths, _base_values(rig, g.paths)):
            if "[*]" in p:
                for i in range(len(rig.dampers)):
                    out[p.replace("[*]", f"[{i}]")] = v * float(s)
            else:
                out[p] = v * float(s)
    return out


def apply_values(rig: Rig, values: dict) -> Rig:
    """The rig with ``values`` {path: value} set (``motor.X`` creates the
    motor override), validated by the loader."""
    from ...model.rig import set_path
    data = copy.deepcopy(rig.data)
    if not isinstance(data.get("motor"), dict):
        data["motor"] = {}
    for p, v in values.items():
        set_path(data, p, float(v))
    return rig_from_dict(data, source=rig.source + " (identified)")


def meter_kind(rig: Rig, name: str) -> str | None:
    """What a torque meter ``name`` of a log is on ``rig``: "segment" (a
    named shaft segment: its elastic torque G J dtheta/dx), "coupling" (a
    meter built into that coupling element, ``model.sensing``: k_c dtheta +
    d_c domega across it) or None."""
    if name in {s.name for s in rig.segments}:
        return "segment"
    try:
        return "coupling" if rig.element(name).kind == "coupling" else None
    except KeyError:
        return None


def fit_rig(rig: Rig, meter_names) -> Rig:
    """The rig the fit simulates: ``rig`` with the angle probes of its
    coupling meters among ``meter_names`` (``model.rig.probe_rig``), or
    ``rig`` itself if none is a coupling's."""
    couplings = [m for m in meter_names if meter_kind(rig, m) == "coupling"]
    return probe_rig(rig, couplings)[0] if couplings else rig


def fit_line(rig: Rig, meter_names, n_modes: int | None | str = "auto"):
    """The line ``simulate_record`` integrates: ``fit_rig``'s hybrid line of
    ``n_modes`` modal coordinates (None: every mode to 1500 Hz; "auto":
    ``FIT_MODES_COUPLING`` if a meter is a coupling's, else ``FIT_MODES``)."""
    if n_modes == "auto":
        n_modes = (FIT_MODES_COUPLING if any(meter_kind(rig, m) == "coupling"
                                             for m in meter_names) else FIT_MODES)
    return build_line(fit_rig(rig, meter_names), "hybrid", n_modes=n_modes)


def simulate_record(rig: Rig, rec: RigRecord, t_end: float | None = None,
                    n_modes: int | None | str = "auto", line=None) -> tuple:
    """The model's meter torques (n, n_m) [N m] and encoder speeds (n, n_s)
    [rad/s] at ``rec``'s states up to ``t_end`` (default the record's end),
    the plant started at t = 0 with the dampers held at ``rec.k_held`` from
    ``rec.k_from_s`` on (k = 0 commanded before it, the rig's k_min) and
    read once per control period as the rig's instruments read it
    (``model.sensing``):

    * an encoder's speed is its count difference over the period, i.e. the
      angle difference C_s (q_k - q_{k-1}) / T without the count's
      quantisation (0 at t = 0);
    * a segment meter reads the segment's elastic torque G J dtheta/dx;
    * a coupling's meter reads ``model.sensing.coupling_torque`` of the
      coupling's k_c and d_c across its two probes (``model.rig.probe_rig``)
      through the meter's first-order low-pass (``TorqueMeters`` without
      noise) when the rig's ``sensing`` is ``model: rig``.

    ``n_modes``: modal coordinates of the line (``fit_line``); ``line``:
    ``fit_line(rig, rec.meter_names, n_modes)`` if already built."""
    from ...model.sensing import TorqueMeters, coupling_torque
    from ...plant.plant import Plant

    t_end = float(rec.t[-1] if t_end is None else t_end)
    T = float(rec.period_s)
    kinds = [meter_kind(rig, m) for m in rec.meter_names]
    cpl = [m for m, k in zip(rec.meter_names, kinds) if k == "coupling"]
    # the probes are sensors of the line only: the plant of the rig itself on
    # the probed rig's line (the same elements, dampers, motor and load)
    p = Plant(rig, line=line if line is not None
              else fit_line(rig, rec.meter_names, n_modes))
    p.dt = T / math.ceil(T / p.dt - 1e-9)
    kk = np.broadcast_to(np.asarray(rec.k_held, dtype=float), (p.nd,)).copy()
    sn = list(p.schema.sensor_names)
    segs = list(p.schema.segment_names)
    Cs = np.asarray(p.params.Cs)
    C_enc = Cs[[sn.index(s) for s in rec.sensor_names]]
    C_a = Cs[[sn.index(f"{m}@a") for m in cpl]]
    C_b = Cs[[sn.index(f"{m}@b") for m in cpl]]
    kc = np.array([rig.element(m).stiffness_nm_rad for m in cpl], dtype=float)
    dc = np.array([rig.element(m).damping_nms_rad for m in cpl], dtype=float)
    seg_cols = [segs.index(m) for m, k in zip(rec.meter_names, kinds) if k == "segment"]
    seg_out = [i for i, k in enumerate(kinds) if k == "segment"]
    cpl_out = [i for i, k in enumerate(kinds) if k == "coupling"]
    spec = getattr(rig, "sensing", None)
    filt = (TorqueMeters(len(cpl), spec.torque_bandwidth_hz, 0.0, 0, T)
            if cpl and spec is not None and spec.real else None)
    n_per = int(round(t_end / T))
    n = p.n
    Tm = np.zeros((n_per + 1, len(kinds)))
    W = np.zeros((n_per + 1, len(rec.sensor_names)))
    k_before = np.zeros_like(kk)          # 0 A before the first set-point: k_min
    n_on = int(round(float(rec.k_from_s) / T))
    p.command(kk if n_on == 0 else k_before)
    theta_before = None
    for k in range(n_per + 1):
        if k:
            p.advance(T, kk if k - 1 >= n_on else k_before)
        y = p.state
        q, v = y[:n], y[n:2 * n]
        theta = C_enc @ q
        if theta_before is not None:
            W[k] = (theta - theta_before) / T
        theta_before = theta
        if cpl:
            tq = coupling_torque(kc, dc, C_a @ q, C_b @ q, C_a @ v, C_b @ v)
            Tm[k, cpl_out] = filt.update(tq) if filt is not None else tq
        if seg_cols:
            Tm[k, seg_out] = np.asarray(p.sample().segment_torques)[seg_cols]
    idx = np.round(rec.t[rec.t <= t_end + 1e-9 * T] / T).astype(int)
    return Tm[idx], W[idx]


# ---------------------------------------------------------------------------
# derived quantities
# ---------------------------------------------------------------------------
def modal_figures(rig: Rig) -> dict:
    """f1-f3 [Hz] (``natural_frequencies_hz``) and zeta1-3 [-] (complex
    eigenvalues of the modal line, ``unknowns.modal_damping``) of a rig."""
    f = natural_frequencies_hz(rig, 3)
    z = unknowns.modal_damping(hybrid.modal_line(rig, n_modes=FIT_MODES))
    return {"f1_hz": float(f[0]), "f2_hz": float(f[1]), "f3_hz": float(f[2]),
            "zeta1": float(z[0]), "zeta2": float(z[1]), "zeta3": float(z[2])}


def ring_inertia(rig: Rig) -> float:
    """Mean ring inertia of the dampers [kg m^2] (0 without dampers)."""
    return float(np.mean([d.ring_inertia_kgm2 for d in rig.dampers])) if rig.dampers else 0.0


@dataclass(frozen=True)
class Fitted:
    """One reported value: name, value, unit, bound (2-sigma (lo, hi)), the
    search box (lo, hi) or None, and its model-rig value (``prior``)."""

    name: str
    value: float
    unit: str
    bound: tuple
    search: tuple | None
    prior: float
    what: str = ""

    def as_dict(self) -> dict:
        return {"name": self.name, "value": self.value, "unit": self.unit,
                "bound_2sigma": list(self.bound),
                "search_box": list(self.search) if self.search else None,
                "model_value": self.prior, "what": self.what}


@dataclass(frozen=True)
class LogFit:
    """Outcome of ``fit_record``.

    rig : the updated rig; values : {path: fitted value}; scales : {group:
    fitted scale}; fitted : the reported rows (``Fitted``: the groups'
    values, f1-f3, zeta1-3, the ring inertia); residual : {"rms_relative":
    RMS of the scaled residual [-], "meters_rms_nm": {meter: RMS of
    recorded - model [N m]}, "encoders_rms_rad_s": {...}}; initial_residual :
    the same for the model rig; not_identified : {quantity: why}; nfev;
    mode; groups : the fitted group names.
    """

    rig: Rig
    values: dict
    scales: dict
    fitted: tuple
    residual: dict
    initial_residual: dict
    not_identified: dict
    nfev: int
    mode: str
    groups: tuple = field(default_factory=tuple)

    def as_dict(self) -> dict:
        return {"mode": self.mode, "fitted": [f.as_dict() for f in self.fitted],
                "scales": self.scales, "values": self.values, "residual": self.residual,
                "initial_residual": self.initial_residual,
                "not_identified": self.not_identified, "nfev": self.nfev}


def _residual_report(rec: RigRecord, T, W) -> dict:
    n = min(len(T), len(rec.torques))
    dT = rec.torques[:n] - T[:n]
    dW = rec.speeds[:n] - W[:n]
    sT = np.sqrt(np.mean(rec.torques[:n] ** 2, axis=0))
    sW = np.sqrt(np.mean(rec.speeds[:n] ** 2, axis=0))
    rel = np.concatenate([(dT / sT).ravel(), SPEED_WEIGHT * (dW / sW).ravel()])
    return {"rms_relative": float(np.sqrt(np.mean(rel ** 2))),
            "meters_rms_nm": {m: float(np.sqrt(np.mean(dT[:, i] ** 2)))
                              for i, m in enumerate(rec.meter_names)},
            "meters_rms_percent_of_signal": {
                m: float(100 * np.sqrt(np.mean(dT[:, i] ** 2)) / sT[i])
                for i, m in enumerate(rec.meter_names)},
            "encoders_rms_rad_s": {s: float(np.sqrt(np.mean(dW[:, i] ** 2)))
                                   for i, s in enumerate(rec.sensor_names)}}


def fit_record(rig: Rig, rec, groups=None, stages=STAGES,
               progress=None) -> LogFit:
    """Fit the scale factors ``groups`` of ``rig`` to recorded start-ups
    ``rec`` (one RigRecord or several of the same rig, fitted together: the
    residuals of all are stacked), continued over ``stages`` (``STAGES``;
    see the module docstring).  Default groups: ``GROUPS`` without the ring
    inertia unless a record is passive, and without the motor's unless one
    is uncontrolled (off).  ``progress``: called with a one-line status per
    stage.  Returns a LogFit."""
    from scipy.optimize import least_squares

    recs = (rec,) if isinstance(rec, RigRecord) else tuple(rec)
    if not recs:
        raise ValueError("fit_record: no record")
    passive = any(r.mode == "passive" for r in recs) and bool(rig.dampers)
    has_off = any(r.mode != "passive" for r in recs)
    if groups is None:
        groups = tuple(g for g in GROUPS
                       if not (g.name == "ring_inertia" and not passive)
                       and not (g.name.startswith("motor_") and not has_off))
    groups = tuple(groups)
    names = [g.name for g in groups]
    not_identified = dict(NOT_IDENTIFIED)
    if "ring_inertia" not in names and rig.dampers:
        not_identified["ring_inertia"] = ("an uncontrolled run (k = 0) decouples the rings: "
                                          "record a passive start-up (k held > 0)")
    for g in GROUPS:
        if g.name.startswith("motor_") and g.name not in names:
            not_identified[g.name] = (
                "a passive start-up's run-up reads the ring inertia and the motor's torque "
                "together (measured: fitted together from the hidden rig's passive start-up, "
                "the rotor resistance and the ring inertia drifted to 1.13 and 1.46 of the "
                "model's against 1.00 and 0.75 hidden); fit it from an off start-up (rings "
                "decoupled) given together with it; kept at the model rig's value")
    t_end = max(float(r.t[-1]) for r in recs)
    sT = [np.sqrt(np.mean(r.torques ** 2, axis=0)) for r in recs]
    sW = [np.sqrt(np.mean(r.speeds ** 2, axis=0)) for r in recs]
    lo_all = np.log([g.bound[0] for g in groups])
    hi_all = np.log([g.bound[1] for g in groups])
    x = np.zeros(len(groups))
    nfev = 0
    sol = None
    lines: dict = {}
    line_paths = [i for i, g in enumerate(groups)
                  if g.name.startswith(("k_", "d_"))]   # the line depends on these only
    prior = np.array([1.0 if g.name.startswith("k_") else 0.0 for g in groups])

    def model(xx):
        return apply_values(rig, scaled_values(rig, groups, np.exp(xx)))

    def line_of(xx, r, meter_names):
        key = (tuple(np.round(xx[line_paths], 12)), tuple(meter_names))
        if key not in lines:
            if len(lines) > 64:
                lines.clear()
            lines[key] = fit_line(r, meter_names)
        return lines[key]

    from scipy.signal import butter, sosfiltfilt

    def data_resid(xx, w, lowpass_hz=None):
        r = model(xx)
        out = []
        for j, rc in enumerate(recs):
            n = int(np.sum(rc.t <= min(w, float(rc.t[-1])) + 1e-12))
            T, W = simulate_record(r, rc, float(rc.t[n - 1]),
                                   line=line_of(xx, r, rc.meter_names))
            m = min(n, len(T))
            dT = (T[:m] - rc.torques[:m]) / sT[j]
            dW = SPEED_WEIGHT * (W[:m] - rc.speeds[:m]) / sW[j]
            if lowpass_hz is not None and m > 30:
                sos = butter(4, lowpass_hz * 2 * rc.period_s, output="sos")
                dT = sosfiltfilt(sos, dT, axis=0)
                dW = sosfiltfilt(sos, dW, axis=0)
            out += [dT.ravel(), dW.ravel()]
        return np.concatenate(out)

    for stage in tuple(stages):
        if stage[0] == "scan":
            _, gname, w = stage
            if gname not in names:
                continue
            w = min(float(w), t_end)
            i = names.index(gname)
            best_c, best_x = None, x[i]
            x_here = x[i]
            for g in SCAN_GRID:
                xx = x.copy()
                xx[i] = min(max(x_here + math.log(g), lo_all[i]), hi_all[i])
                d = data_resid(xx, w)
                c = (0.5 * float(d @ d)
                     + 0.5 * PRIOR_WEIGHT ** 2 * d.size * float((prior * xx) @ (prior * xx)))
                if best_c is None or c < best_c:
                    best_c, best_x = c, xx[i]
            x[i] = best_x
            if progress is not None:
                progress(f"window 0-{w:.3g} s, scan of {gname}: {math.exp(x[i]):.4g} "
                         f"(cost {best_c:.4g})")
            continue
        w, chosen, nf, lowpass_hz = stage
        w = min(float(w), t_end)
        free = np.array([i for i, g in enumerate(groups) if "*" in chosen or g.name in chosen])
        if free.size == 0:
            continue

        def resid(xf, w=w, free=free, lowpass_hz=lowpass_hz):
            xx = x.copy()
            xx[free] = xf
            data = data_resid(xx, w, lowpass_hz)
            return np.concatenate([data, PRIOR_WEIGHT * math.sqrt(data.size) * prior * xx])

        sol = least_squares(resid, x[free], bounds=(lo_all[free], hi_all[free]),
                            diff_step=1e-4, xtol=1e-10, ftol=1e-10, gtol=1e-10,
                            max_nfev=int(nf), x_scale=1.0)
        x[free] = sol.x
        nfev += int(sol.nfev)
        if progress is not None:
            progress(f"window 0-{w:.3g} s"
                     + (f" below {lowpass_hz:g} Hz" if lowpass_hz else "")
                     + f", {free.size} scales: cost {sol.cost:.4g}, "
                     + ", ".join(f"{groups[i].name} {math.exp(x[i]):.4g}" for i in free))
    if sol is None or len(sol.x) != len(groups):
        raise ValueError("fit_record: the last stage must free every group")
    best = model(x)
    # covariance of x (log scales) from the last window's Jacobian
    J = np.asarray(sol.jac)
    dof = max(J.shape[0] - J.shape[1], 1)
    s2 = 2.0 * float(sol.cost) / dof
    cov = s2 * np.linalg.pinv(J.T @ J)
    sig = np.sqrt(np.clip(np.diag(cov), 0, None))

    values = scaled_values(rig, groups, np.exp(x))
    rows = []
    for i, g in enumerate(groups):
        v0 = _base_values(rig, g.paths)[0]
        v = v0 * math.exp(x[i])
        rows.append(Fitted(g.name, v, g.unit,
                           (v0 * math.exp(x[i] - 2 * sig[i]), v0 * math.exp(x[i] + 2 * sig[i])),
                           (v0 * g.bound[0], v0 * g.bound[1]), v0, g.what))
    # derived: f1-f3, zeta1-3 (and the ring inertia) by the delta method
    base_fig = modal_figures(best)
    grads = {k: np.zeros(len(groups)) for k in base_fig}
    for i, g in enumerate(groups):
        if g.name.startswith("motor") or g.name == "ring_inertia":
            continue           # the line's modes do not depend on them
        h = 1e-4
        xp = x.copy()
        xp[i] += h
        fp = modal_figures(model(xp))
        for k in base_fig:
            grads[k][i] = (fp[k] - base_fig[k]) / h
    prior_fig = modal_figures(rig)
    units = {"f": "Hz", "z": "-"}
    for k, v in base_fig.items():
        sd = float(np.sqrt(max(grads[k] @ cov @ grads[k], 0.0)))
        rows.append(Fitted(k, v, units[k[0]], (v - 2 * sd, v + 2 * sd), None, prior_fig[k],
                           "natural frequency of mode " + k[1] if k[0] == "f"
                           else "modal damping ratio of mode " + k[-1]))
    def report(r):
        reps = []
        for rc in recs:
            T, W = simulate_record(r, rc)
            reps.append({"source": rc.source, "mode": rc.mode, **_residual_report(rc, T, W)})
        tot = math.sqrt(np.mean([q["rms_relative"] ** 2 for q in reps]))
        return {"rms_relative": tot, "records": reps}

    return LogFit(rig=best, values=values,
                  scales={g.name: float(math.exp(xi)) for g, xi in zip(groups, x)},
                  fitted=tuple(rows), residual=report(best),
                  initial_residual=report(rig),
                  not_identified=not_identified, nfev=nfev,
                  mode="+".join(r.mode for r in recs),
                  groups=tuple(g.name for g in groups))


# ---------------------------------------------------------------------------
# the updated rig file
# ---------------------------------------------------------------------------
def rig_file_text(fit: LogFit, source: str, model_name: str) -> str:
    """The updated rig as a complete rig file (the merged mapping of the
    model rig with the fitted values) headed by a comment on the values'
    provenance."""
    lines = [f"# Rig {model_name} updated from the recording {source}",
             f"# (`mrdrive identify --from`, {fit.mode} start-up, "
             "mrdrive_core.experiments.identification.from_log).",
             "# Fitted [identified from the log] (value, 2-sigma bound, search box):"]
    for f in fit.fitted:
        box = f" search {f.search[0]:.6g} .. {f.search[1]:.6g}" if f.search else ""
        lines.append(f"#   {f.name} = {f.value:.7g} {f.unit} (bound {f.bound[0]:.6g} .. "
                     f"{f.bound[1]:.6g}{box}; model {f.prior:.6g})")
    lines.append(f"# Residual: {fit.residual['rms_relative']:.4g} (RMS of the scaled "
                 f"residual; the model rig's {fit.initial_residual['rms_relative']:.4g}).")
    lines.append("# Not identified from the log (kept at the model's values):")
    for k, why in fit.not_identified.items():
        lines.append(f"#   {k}: {why}")
    lines.append("# Every other value is the model rig's.")
    data = copy.deepcopy(fit.rig.data)
    return "\n".join(lines) + "\n" + yaml.safe_dump(data, sort_keys=False)
