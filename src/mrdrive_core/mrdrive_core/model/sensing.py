"""Real sensing: what the rig's instruments read from the plant (issue 21, item 4).

A rig file chooses its sensing with a ``sensing`` section (``SensingSpec``,
validated by ``parse_sensing`` when the rig is loaded):

* ``model: ideal`` (the default): the plant's outputs as they are, every
  cross-section speed exact at the control rate and every segment torque
  known (the paper's simulation; every figure of an ideal rig is unchanged);
* ``model: rig``: the instruments of the laboratory rig (paper section 2):
  incremental encoders and the two torque meters built into the multi-disk
  elastic couplings.

The measurement model of ``model: rig`` (the pieces here; ``plant.sensing.
Sensors`` applies them to a plant's state), ROS-free and the one
place both the batch core (``plant.ClosedLoop``, ``closed_loop.compare``) and
the simulated plant node (``mrdrive_sim.backend``) take their states from,
so a lockstep graph equals the batch run to the bit; the virtual rig
(``mrdrive_sim.virtual_rig``) uses its pieces (``encoder_count``,
``TorqueMeters``, ``model.rig.probe_rig``):

* **encoders** at the cross-sections ``encoders`` (names of the rig's
  sensors) and on each damper's free ring: ``lines`` per revolution, x4
  quadrature decoding (``QUADRATURE``), count c = floor(theta 4 lines / 2 pi)
  of the absolute angle theta [rad] since the standstill at t = 0 (shaft
  angles exact: theta = C_sensor q; ring angles: the trapezoidal integral of
  the ring speed over each period, the ring's angle is not a plant state).
  Speed = 2 pi (c_k - c_{k-1}) / (4 lines T), the count difference over the
  control period T: the mean speed over the last period (delay T/2) with a
  quantisation step 2 pi / (4 lines T) (0.767 rad/s for 2048 lines and 1
  ms); the first state (t = 0, at rest) reads 0.  Angle = 2 pi c / (4 lines),
  unwrapped.
* **torque meters** in the couplings ``torque_meters``: the coupling's torque
  k_c (theta_b - theta_a) + d_c (omega_b - omega_a) between its two hubs
  (``model.rig.probe_rig``: two angle probes PROBE_OFFSET_M into the adjacent shafts),
  through a first-order low-pass of ``torque_bandwidth_hz`` (exact for a
  torque held over the period) plus white Gaussian noise of
  ``torque_noise_nm`` (1 sigma) from a generator seeded with ``seed`` (the
  same seed, the same readings); they are the state's ``segment_torques``,
  labelled by the coupling names.
* **coil currents** of current-driven dampers (``dampers.model: bingham``):
  the amplifier's read-back, exact.
* **not measured**, NaN in the Sample and empty in the message: the other
  cross-sections' speeds (not in ``sensor_names``), the named shaft
  segments' torques (not in ``segment_names``), ``damper_torques``,
  ``k_effective``, ``motor_currents``, and the scalars ``motor_torque`` and
  ``retarding_torque`` (NaN: a float64 field cannot be empty).

Units: SI (s, rad, rad/s, N m, A).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

#: counts per encoder line (x4 quadrature decoding)
QUADRATURE = 4
#: distance of a torque meter's two angle probes from the coupling's hubs,
#: inside the adjacent shafts [m] (the twist over it is ~1e-6 of the coupling's)
PROBE_OFFSET_M = 1e-6
#: the sensing models of a rig file
MODELS = ("ideal", "rig")
#: the keys of the ``sensing`` section
KEYS = ("model", "encoder_lines", "encoders", "torque_meters", "torque_noise_nm",
        "torque_bandwidth_hz", "seed", "tool_index", "tool_index_error_rad")


@dataclass(frozen=True)
class SensingSpec:
    """The ``sensing`` section of a rig file (module doc; SI units).

    model : "ideal" | "rig".  encoder_lines : lines per revolution of every
    encoder (shaft and ring) [-].  encoders : names of the rig's sensors
    (cross-sections) that carry an encoder; every damper's ring carries one.
    torque_meters : names of the coupling elements with a built-in torque
    meter.  torque_noise_nm : white noise of a meter [N m, 1 sigma].
    torque_bandwidth_hz : first-order bandwidth of a meter [Hz].  seed : the
    noise generator's seed.
    tool_index : the tool's encoder has an index pulse, its mark set at the
        zero of eq. 12's steps (where k theta_r + phase = 0 mod 2 pi): the
        tool's ``sensor_angles`` entry is then the angle from that mark (NaN
        until the mark is first passed), in ideal sensing too
        (``tool_index_angle``).  tool_index_error_rad : where the mark really
        is, minus where it is assumed [rad of tool angle] (a misaligned
        index; what the controller cannot know).
    """

    model: str = "ideal"
    encoder_lines: int = 2048
    encoders: tuple[str, ...] = ()
    torque_meters: tuple[str, ...] = ("coupling_1", "coupling_2")
    torque_noise_nm: float = 0.05
    torque_bandwidth_hz: float = 1000.0
    seed: int = 0
    tool_index: bool = False
    tool_index_error_rad: float = 0.0

    @property
    def real(self) -> bool:
        """True for ``model: rig``."""
        return self.model == "rig"

    @property
    def counts_per_rev(self) -> int:
        """Counts per revolution, 4 x lines."""
        return QUADRATURE * int(self.encoder_lines)

    def speed_step(self, period_s: float) -> float:
        """Quantisation step of an encoder speed [rad/s] over ``period_s``."""
        return 2.0 * math.pi / (self.counts_per_rev * float(period_s))


def parse_sensing(raw, sensor_names, couplings, automatic=()) -> tuple[SensingSpec, list]:
    """The SensingSpec of a rig file's ``sensing`` section and its errors,
    ``[(field_path, reason)]``.  ``sensor_names`` : the rig's measured
    cross-sections (automatic and ``sensors``); ``couplings`` : the names of
    its coupling elements; ``automatic`` : the automatic cross-sections
    (motor, dampers, tool), the encoders of ``model: rig`` when the section
    names none.  A missing section is ``model: ideal``."""
    errors: list = []
    if raw is None:
        return SensingSpec(), errors
    if not isinstance(raw, Mapping):
        return SensingSpec(), [("sensing", "must be a mapping")]
    for k in raw:
        if k not in KEYS:
            errors.append((f"sensing.{k}", f"unknown field (allowed: {', '.join(KEYS)})"))
    out = {}
    model = raw.get("model", "ideal")
    if model not in MODELS:
        errors.append(("sensing.model", f"must be one of {', '.join(MODELS)}, got {model!r}"))
        model = "ideal"
    out["model"] = model
    if "encoder_lines" in raw:
        v = raw["encoder_lines"]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            errors.append(("sensing.encoder_lines", f"must be a whole number >= 1, got {v!r}"))
        else:
            out["encoder_lines"] = int(v)
    for key, lo, strict in (("torque_noise_nm", 0.0, False),
                            ("torque_bandwidth_hz", 0.0, True)):
        if key in raw:
            v = raw[key]
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            if not ok or (v <= lo if strict else v < lo):
                errors.append((f"sensing.{key}", f"must be a number {'>' if strict else '>='} "
                               f"{lo:g}, got {v!r}"))
            else:
                out[key] = float(v)
    if "tool_index" in raw:
        v = raw["tool_index"]
        if not isinstance(v, bool):
            errors.append(("sensing.tool_index", f"must be true or false, got {v!r}"))
        else:
            out["tool_index"] = v
    if "tool_index_error_rad" in raw:
        v = raw["tool_index_error_rad"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or abs(v) > math.pi:
            errors.append(("sensing.tool_index_error_rad",
                           f"must be a number in [-pi, pi], got {v!r}"))
        else:
            out["tool_index_error_rad"] = float(v)
    if "seed" in raw:
        v = raw["seed"]
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            errors.append(("sensing.seed", f"must be a whole number >= 0, got {v!r}"))
        else:
            out["seed"] = int(v)
    names = tuple(sensor_names)
    for key, allowed, what in (("encoders", names, "sensor (cross-section)"),
                               ("torque_meters", tuple(couplings), "coupling element")):
        if key not in raw:
            continue
        v = raw[key]
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            errors.append((f"sensing.{key}", "must be a list of names"))
            continue
        for i, x in enumerate(v):
            if x not in allowed:
                errors.append((f"sensing.{key}[{i}]", f"no {what} named {x!r} "
                               f"(have: {', '.join(allowed) or 'none'})"))
            elif x in v[:i]:
                errors.append((f"sensing.{key}[{i}]", f"duplicate name {x!r}"))
        out[key] = tuple(v)
    if model == "rig" and "encoders" not in out:
        out["encoders"] = tuple(automatic)
    if model == "rig" and not out.get("encoders"):
        errors.append(("sensing.encoders", "model rig needs at least one encoder"))
    if out.get("tool_index") and "tool" not in (out.get("encoders") if model == "rig"
                                                 else names):
        errors.append(("sensing.tool_index", "needs an encoder on the tool (sensor 'tool')"))
    return SensingSpec(**out), errors


def tool_index_angle(load_params, error_rad: float = 0.0) -> float:
    """The tool angle from the standstill [rad] at which the index mark is
    first passed (turning forwards): the mark sits at the zero of eq. 12's
    steps, sgn(sin(k theta_r + phase)), i.e. at theta_r + phase / k = 0 mod
    2 pi, displaced by ``error_rad``; first passage in (0, 2 pi].
    ``load_params``: ``plant.load.LoadParams`` (k, phase_rad)."""
    off = (float(load_params.phase_rad) / float(load_params.k) - float(error_rad)) \
        % (2.0 * math.pi)
    return 2.0 * math.pi - off


# ---------------------------------------------------------------------------
# the hardware models (pure, small; the virtual rig uses them too)
# ---------------------------------------------------------------------------
def encoder_count(theta_rad, lines):
    """Quadrature count(s) of an encoder of ``lines`` lines at angle ``theta``
    [rad]: floor(theta 4 lines / 2 pi) as int64, unbounded (a wire carries it
    mod 2**32)."""
    return np.floor(np.asarray(theta_rad, dtype=float) * QUADRATURE
                    * np.asarray(lines) / (2.0 * math.pi)).astype(np.int64)


def count_speed(counts, counts_before, lines, period_s):
    """Speed [rad/s] of a count difference over ``period_s`` [s]:
    2 pi (c - c_before) / (4 lines T)."""
    dc = np.asarray(counts, dtype=np.int64) - np.asarray(counts_before, dtype=np.int64)
    return 2.0 * math.pi * dc / (QUADRATURE * np.asarray(lines, dtype=float) * float(period_s))


def coupling_torque(k_c, d_c, theta_a, theta_b, omega_a, omega_b):
    """Torque [N m] a meter built into a coupling reads (before its filter and
    noise): k_c (theta_b - theta_a) + d_c (omega_b - omega_a), the coupling's
    spring k_c [N m/rad] and dashpot d_c [N m s/rad] across its two hubs'
    angles theta [rad] and speeds omega [rad/s] (a: the motor-side hub, b:
    the far hub; the sign of the segment torques, G J dtheta/dx).  Used by
    ``plant.sensing.Sensors``, the virtual rig and the fit of ``identify
    --from`` alike."""
    return (np.asarray(k_c) * (np.asarray(theta_b) - np.asarray(theta_a))
            + np.asarray(d_c) * (np.asarray(omega_b) - np.asarray(omega_a)))


def count_angle(counts, lines):
    """The quantised angle [rad] of a count: 2 pi c / (4 lines)."""
    return 2.0 * math.pi * np.asarray(counts, dtype=float) / (QUADRATURE
                                                              * np.asarray(lines, dtype=float))


class TorqueMeters:
    """First-order low-pass (bandwidth ``bandwidth_hz``, exact for a torque
    held over the period ``dt_s``) plus white Gaussian noise (``noise_nm``,
    1 sigma, ``numpy.random.default_rng(seed)``), one channel per meter;
    ``update(torque)`` returns the readings [N m]."""

    BLOCK = 1024

    def __init__(self, n: int, bandwidth_hz: float, noise_nm: float, seed: int,
                 dt_s: float):
        self.n = int(n)
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * float(bandwidth_hz) * float(dt_s))
        self.noise_nm = float(noise_nm)
        self._rng = np.random.default_rng(seed)
        self._y = np.zeros(self.n)
        self._noise = np.empty((0, self.n))
        self._i = 0

    def update(self, torque_nm) -> np.ndarray:
        self._y += self.alpha * (np.asarray(torque_nm, dtype=float) - self._y)
        if self._i >= len(self._noise):
            self._noise = self.noise_nm * self._rng.standard_normal((self.BLOCK, self.n))
            self._i = 0
        self._i += 1
        return self._y + self._noise[self._i - 1]
