"""The sensors of a plant: its state as the rig's instruments read it.

``Sensors.of(plant, period_s)`` applies the measurement model of the
plant's rig file (``model.sensing``: the ``sensing`` section, ideal or the
rig's encoders and torque meters) to the plant's state once per control
period.  It is the one place the batch core (``plant.ClosedLoop`` with real
sensing, ``experiments.closed_loop``) and the simulated plant node
(``mrdrive_sim.backend``) take their published states from, so a lockstep
graph equals the batch run to the bit.

Units: SI (s, rad, rad/s, N m, A).
"""
from __future__ import annotations

import numpy as np

from ..io.channels import Sample, Schema
from ..model.rig import probe_rig
from ..model.sensing import SensingSpec, TorqueMeters, count_angle, count_speed, \
    coupling_torque, encoder_count, tool_index_angle


class Sensors:
    """What a plant's state reads as (module doc): ``measure(plant)`` once
    per control period, from t = 0 on, gives the published Sample laid out by
    ``schema``.

    ``Sensors.of(plant, period_s)`` builds it from the plant's rig
    (``rig.sensing``).  Ideal sensing: the plant's own sample (plus the coil
    currents of current-driven dampers, ``coil_currents``).  Rig sensing:
    encoder speeds and angles, torque-meter readings, coil currents, the rest
    NaN.  ``reset()`` forgets the history (counts, ring angles, the meters'
    filters and the noise generator): the next measure is a new run's t = 0.

    With ``tool_index`` (``model.sensing``) the tool's ``sensor_angles``
    entry is the angle from the index mark (ideal sensing: exact, the
    others NaN; rig sensing: whole counts from the mark's count), NaN until
    the mark is first passed (at the angle ``model.sensing.tool_index_angle``
    from the standstill).
    """

    def __init__(self, plant, spec: SensingSpec, period_s: float):
        self.spec = spec
        self.period_s = float(period_s)
        self.plant_schema = plant.schema
        self._bingham = np.asarray(plant.bank.bingham, dtype=bool)
        self.coils = bool(self._bingham.any())
        ps = plant.schema
        self._index = bool(spec.tool_index)
        if self._index:
            from .load import LoadParams

            rig = getattr(plant, "rig", None)
            lp = LoadParams.from_rig(rig) if rig is not None else LoadParams()
            self._theta_index = tool_index_angle(lp, spec.tool_index_error_rad)
            self._tool_row = ps.sensor_names.index("tool")
            self._Ct = np.ascontiguousarray(plant.params.Cs[self._tool_row])
        if not spec.real:
            opt = (("coil_currents",) if self.coils else ()) + \
                (("sensor_angles",) if self._index else ())
            self.schema = ps.with_optional(*opt) if opt else ps
            self._index_seen = False
            return
        missing = [n for n in spec.encoders if n not in ps.sensor_names]
        if missing:
            raise ValueError(f"sensing.encoders: no sensor named {missing[0]!r} in the plant")
        self._enc = np.array([ps.sensor_names.index(n) for n in spec.encoders], dtype=int)
        self.schema = Schema(tuple(spec.encoders), ps.damper_names, tuple(spec.torque_meters),
                             ("sensor_angles",) + (("coil_currents",) if self.coils else ()))
        self._probe_rows(plant)
        self.reset()

    @classmethod
    def of(cls, plant, period_s: float) -> "Sensors":
        """The sensors of ``plant``'s rig (ideal for a plant without a rig)."""
        spec = getattr(getattr(plant, "rig", None), "sensing", None) or SensingSpec()
        return cls(plant, spec, period_s)

    @property
    def real(self) -> bool:
        return self.spec.real

    def _probe_rows(self, plant) -> None:
        from .cache import cached_line   # build_line through the disk cache

        rig = plant.rig
        prig, probes = probe_rig(rig, self.spec.torque_meters)
        ln = plant.line
        line = cached_line(prig, ln.kind, ln.n if ln.kind == "hybrid" else None,
                           getattr(plant, "n_elements", 74))
        if line.C_sensor.shape[1] != ln.n or not np.allclose(
                line.C_sensor[:len(ln.sensor_names)], ln.C_sensor, rtol=1e-9, atol=1e-12):
            raise ValueError("torque-meter probes: the probed line's coordinates differ "
                             "from the plant's")
        names = line.sensor_names
        self._pa = np.ascontiguousarray(line.C_sensor[[names.index(a) for a, _ in probes]])
        self._pb = np.ascontiguousarray(line.C_sensor[[names.index(b) for _, b in probes]])
        cpl = [rig.element(n) for n in self.spec.torque_meters]
        self._kc = np.array([e.stiffness_nm_rad for e in cpl], dtype=float)
        self._dc = np.array([e.damping_nms_rad for e in cpl], dtype=float)
        self._Cs = np.ascontiguousarray(plant.params.Cs[self._enc])

    def reset(self) -> None:
        """A new run: no counts yet, ring angles 0, the meters' filter and noise anew."""
        self._index_seen = False
        if not self.spec.real:
            return
        s = self.spec
        nd = len(self.schema.damper_names)
        self._lines = np.full(len(self._enc) + nd, s.encoder_lines, dtype=np.int64)
        self._before = None
        self._ring_angle = np.zeros(nd)
        self._ring_speed = None
        self.meters = TorqueMeters(len(s.torque_meters), s.torque_bandwidth_hz,
                                   s.torque_noise_nm, s.seed, self.period_s)

    def measure(self, plant) -> Sample:
        """The published state of ``plant`` now (call once per period)."""
        if not self.spec.real:
            s = plant.sample()
            if not self.coils and not self._index:
                return s
            row = np.empty(self.schema.n_columns)
            row[:s.data.size] = s.data
            if self.coils:
                row[self.schema.columns("coil_currents")] = np.where(
                    self._bingham, plant.coil_currents, np.nan)
            if self._index:
                ang = np.full(len(self.schema.sensor_names), np.nan)
                theta = float(self._Ct @ plant.state[:plant.n])
                self._index_seen = self._index_seen or theta >= self._theta_index
                if self._index_seen:
                    ang[self._tool_row] = theta - self._theta_index
                row[self.schema.columns("sensor_angles")] = ang
            return Sample(self.schema, row)
        n, nd, T = plant.n, plant.nd, self.period_s
        y = plant.state
        q, v = y[:n], y[n:2 * n]
        ring = y[2 * n:2 * n + nd]
        if self._ring_speed is not None:
            self._ring_angle = self._ring_angle + 0.5 * (self._ring_speed + ring) * T
        self._ring_speed = ring.copy()
        theta = np.concatenate([self._Cs @ q, self._ring_angle])
        counts = encoder_count(theta, self._lines)
        before = counts if self._before is None else self._before
        self._before = counts
        speeds = count_speed(counts, before, self._lines, T)
        ne = len(self._enc)
        torque = coupling_torque(self._kc, self._dc, self._pa @ q, self._pb @ q,
                                 self._pa @ v, self._pb @ v)
        sc = self.schema
        row = np.full(sc.n_columns, np.nan)
        row[0] = plant.t
        row[sc.columns("sensor_speeds")] = speeds[:ne]
        row[sc.columns("ring_speeds")] = speeds[ne:]
        angles = count_angle(counts[:ne], self._lines[:ne])
        if self._index:
            j = list(self.spec.encoders).index("tool")
            c_mark = encoder_count(self._theta_index, self._lines[j])
            self._index_seen = self._index_seen or counts[j] >= c_mark
            angles[j] = (count_angle(counts[j] - c_mark, self._lines[j]) if self._index_seen
                         else np.nan)
        row[sc.columns("sensor_angles")] = angles
        row[sc.columns("segment_torques")] = self.meters.update(torque)
        held = plant.k_command
        row[sc.columns("k_command")] = 0.0 if held is None else held
        if self.coils:
            row[sc.columns("coil_currents")] = np.where(self._bingham, plant.coil_currents,
                                                        np.nan)
        return Sample(sc, row)


def measured_slip(sample, damper_names) -> np.ndarray:
    """(n,) measured slip [rad/s] of each damper in a Sample: the shaft speed
    at the damper (the sensor named after it) minus its ring speed; NaN where
    either is not measured."""
    names = list(sample.sensor_names)
    speeds = np.asarray(sample.sensor_speeds, dtype=float)
    ring = np.asarray(sample.ring_speeds, dtype=float)
    out = np.full(len(damper_names), np.nan)
    for d, name in enumerate(damper_names):
        if name in names and d < ring.size:
            out[d] = speeds[names.index(name)] - ring[d]
    return out


def rig_set_points(rig, k, sample, naive: bool = False) -> np.ndarray:
    """The coil set-points [A] the driver's shared map (``mrdrive_driver.
    device.actuator.CurrentMap.from_rig``) gives the commanded k [N m s/rad]
    at the slip measured in ``sample``: ``model.actuator.set_points`` with
    k0 = k_off and i_max of each drum (k_min and 2 A for a viscous damper),
    k1 = k_max; ``naive``: the constant (linear) map, no slip."""
    from ..model.actuator import actuators_of, set_points

    acts = actuators_of(rig)
    k0 = np.array([a.k_off if a is not None else d.k_min for a, d in zip(acts, rig.dampers)])
    k1 = np.array([d.k_max for d in rig.dampers], dtype=float)
    i_max = np.array([a.i_max if a is not None else 2.0 for a in acts])
    return set_points(k, measured_slip(sample, [d.name for d in rig.dampers]), k0, k1,
                      i_max, acts, naive)
