"""The one k <-> coil-current map of the driver (ROS-free), for every backend.

The controller commands a damping coefficient k [N m s/rad] per damper; a
rig's coil takes a current [A].  ``CurrentMap`` converts between them, the
same way for the ``sim`` backend, the ``udp`` backend and the virtual rig:

* a viscous damper (``dampers.model: viscous``, or a rig known only by its
  INFO calibration): linear, I = i_max (k - k0) / (k1 - k0) with k0 the k
  at 0 A and k1 the k at i_max (the virtual rig's coils and the paper's
  eq. 6 with a linear coil);
* a bingham damper (``model.actuator.MRActuator``): the inverse model, the
  current whose Bingham torque equals -k s at the measured slip s (shaft
  speed at the damper minus ring speed, from the last measurement), so the
  estimator and the controller stay unchanged.  Its error (docs/actuator.md):
  zero in the static map wherever the drum can deliver k s (T_y needed <=
  T_y(I_max)); above, the achieved torque is T_y(I_max) + k_off s; the
  dynamic error is the current loop (lag_s, slowed by the voltage limit)
  and the slip held over one control period.  Without a measured slip
  (NaN: no encoder at the damper or its ring) it falls back to the naive map.
  ``naive=True`` uses the naive map always (the linear map above with k0 =
  k_off, k1 = k_max: the "constant current map" of issue 21).

Clipping (the one decision, for every backend): a set-point is clipped to
[0, i_max] (the amplifier gives no more, and a negative current would only
build a yield stress again); a k below k0 asks 0 A.  A read-back is a
measurement and is not clipped: a current below 0 A reads as a k below k0.

Units: k [N m s/rad], current [A], slip [rad/s].
"""
from __future__ import annotations

import numpy as np


class CurrentMap:
    """k <-> current per damper (module doc).

    k0, k1 : (n,) k at 0 A and at i_max [N m s/rad]; i_max : (n,) [A];
    actuators : per damper None (linear) or an ``MRActuator`` (bingham);
    naive : use the linear map for the bingham dampers too.
    """

    def __init__(self, k0, k1, i_max, actuators=None, naive: bool = False):
        self.k0 = np.asarray(k0, dtype=float).reshape(-1)
        self.k1 = np.asarray(k1, dtype=float).reshape(-1)
        self.i_max = np.broadcast_to(np.asarray(i_max, dtype=float), self.k0.shape).copy()
        self.actuators = tuple(actuators) if actuators else (None,) * self.k0.size
        self.naive = bool(naive)
        if len(self.actuators) != self.k0.size:
            raise ValueError("one actuator (or None) per damper")
        for d, a in enumerate(self.actuators):   # the drum sets its own scale
            if a is not None:
                self.k0[d], self.i_max[d] = a.k_off, a.i_max

    @classmethod
    def from_rig(cls, rig, i_max_a: float = 2.0, naive: bool = False) -> "CurrentMap":
        """The map of a Rig's dampers (bingham ones from its mr_actuator
        section; viscous ones linear over [k_min, k_max] at 0 .. i_max_a)."""
        from mrdrive_core.model.actuator import actuators_of
        return cls([d.k_min for d in rig.dampers], [d.k_max for d in rig.dampers],
                   i_max_a, actuators_of(rig), naive=naive)

    @property
    def bingham(self) -> bool:
        """Whether any damper is current-driven (its map needs the slip)."""
        return any(a is not None for a in self.actuators)

    def currents_of(self, k, slip=None) -> np.ndarray:
        """Set-points [A] of the commanded k [N m s/rad] at the measured slip
        [rad/s] (needed by bingham dampers only), clipped to [0, i_max]."""
        from mrdrive_core.model.actuator import set_points
        return set_points(k, slip, self.k0, self.k1, self.i_max, self.actuators, self.naive)

    def linear_current(self, k) -> np.ndarray:
        """The linear map's current [A] of k, not clipped (a read-back: a k
        below k0, e.g. a plant's k_eff at standstill, reads below 0 A)."""
        return self.i_max * (np.asarray(k, dtype=float) - self.k0) / (self.k1 - self.k0)

    def k_of(self, currents, slip=None) -> np.ndarray:
        """The k [N m s/rad] of coil currents [A] (read-back, not clipped):
        linear, or a bingham damper's equivalent coefficient -M_D / s at the
        slip (NaN without one)."""
        i = np.asarray(currents, dtype=float).reshape(-1)
        k = self.k0 + (self.k1 - self.k0) * i / self.i_max
        if not self.bingham:
            return k
        s = (np.full(i.shape, np.nan) if slip is None
             else np.asarray(slip, dtype=float).reshape(-1))
        for d, a in enumerate(self.actuators):
            if a is not None:
                k[d] = float(a.k_equivalent(i[d], s[d])) if np.isfinite(s[d]) else np.nan
        return k


def slip_of(sample, damper_names) -> np.ndarray:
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
