"""A minimal rig driver, written from docs/rig-driver.md as a lab would for its DAQ.

    ros2 run mrdrive_driver driver --ros-args \
        -p backend:=tests.ros.minimal_driver:MinimalRig -p backend.rig_name:=nominal

(with the repository on PYTHONPATH).  Built like a real rig's backend:
two encoders only (``motor`` and ``tool`` speeds), no torque transducers
(no segment torques; motor, retarding and damper torques NaN), no stator
currents, the ring speeds not measured (NaN), ``k_effective`` the dampers'
set-point read-back.  Stamps come from the rig's own clock: acquisition n
at n periods after the first read, buffered like a DAQ's FIFO (``read``
returns the next one, waiting for it at most one period).  It publishes
no /clock, and it is not simulated, so the driver paces it in real time.  The "measurement" is a drive spinning
up to its rated speed with a 2 % ripple at the slot frequency: enough for
the contract, the estimator and the controller to run on.
"""
from __future__ import annotations

import math
import time

import numpy as np

from mrdrive_core.io.channels import Sample, Schema
from mrdrive_driver.device.backend import DeviceError, DeviceInfo

DAMPERS = ("damper_1", "damper_2")


class MinimalRig:
    """The device protocol for an imaginary DAQ (see the module doc).

    rig_name : the rig's name (frame_id; the controller's rig must match);
    period_s : the acquisition period [s]; rated_speed : [rad/s];
    k_min, k_max : the dampers' range [N*m*s/rad]."""

    def __init__(self, *, rig_name: str = "nominal", period_s: float = 1e-3,
                 rated_speed: float = 150.0, k_min: float = 0.02, k_max: float = 10.0):
        self.rig_name, self.period_s = rig_name, float(period_s)
        self.rated_speed = float(rated_speed)
        self.k_min = np.full(len(DAMPERS), float(k_min))
        self.k_max = np.full(len(DAMPERS), float(k_max))
        self.schema = Schema(("motor", "tool"), DAMPERS, ())
        self.open = False

    def start(self) -> DeviceInfo:
        self.open, self.t0 = True, None
        self.k = self.k_min.copy()           # the coils off until the first command
        return DeviceInfo(rig_name=self.rig_name, schema=self.schema, damper_names=DAMPERS,
                          k_min=self.k_min, k_max=self.k_max, period_s=self.period_s,
                          simulated=False)

    def read(self) -> Sample:
        if not self.open:
            raise DeviceError("minimal rig: read before start (or after stop)")
        now = time.monotonic()
        if self.t0 is None:             # acquisition 0 now, then one per period
            self.t0, self.n = now, -1
        self.n += 1
        t = self.n * self.period_s      # on the rig's own clock
        if self.t0 + t > now:           # not acquired yet: wait for it (< one period)
            time.sleep(self.t0 + t - now)
        w = self.rated_speed * (1.0 - math.exp(-t / 0.2))
        ripple = 1.0 + 0.02 * math.sin(2.0 * math.pi * 50.0 * t)
        row = np.full(self.schema.n_columns, np.nan)   # NaN: not measured
        row[self.schema.columns("t")] = t
        row[self.schema.columns("sensor_speeds")] = (w * ripple, 0.98 * w)
        row[self.schema.columns("k_effective")] = self.k
        return Sample(self.schema, row)

    def write(self, k: np.ndarray) -> None:
        self.k = np.maximum(np.asarray(k, dtype=float), self.k_min)  # off = k_min on a rig

    def fail_safe(self) -> None:
        self.k = self.k_min.copy()

    def stop(self) -> None:
        self.open = False
