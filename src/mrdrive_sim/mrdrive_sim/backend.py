"""The simulated rig as a driver backend: ``backend:=sim``.

Wraps the ROS-free plant core (:class:`mrdrive_core.plant.plant.Plant`) in
the device protocol of :mod:`mrdrive_driver.device.backend`: ``start``
loads the rig and builds (and compiles) the plant, ``read`` returns the
state at t = 0 first and then advances one control period per call with
the k last written, ``write`` holds k (all zeros: mode off, k = 0 exactly,
the paper's uncontrolled rig with the rings decoupled), ``fail_safe``
holds k_min.  A lockstep run through the driver is bit-identical to the
batch core (tests/ros/test_graph.py).  A rig whose dampers are current-driven
(``dampers.model: bingham``) gets its coil set-points from the driver's
shared map (``mrdrive_driver.device.actuator.CurrentMap``: the inverse model
at the slip of the last sample), as the ``udp`` backend does.  What it
publishes is the plant's state as the rig file's sensing reads it
(``mrdrive_core.plant.sensing.Sensors``, the batch core's too): ideal (the
plant's outputs, plus the coil currents of current-driven dampers) or the
rig's encoders and torque meters (``sensing: {model: rig}``, the fields a
rig does not measure empty).
"""
from __future__ import annotations

import math

import numpy as np

from mrdrive_common.params import load_rig_param
from mrdrive_driver.device.actuator import CurrentMap, slip_of
from mrdrive_driver.device.backend import DeviceInfo


class SimBackend:
    """The simulated plant behind the device protocol (module doc).

    rig : rig name or path; model : "hybrid" (eq. 8) or "fem" (eq. 5);
    n_modes : modes incl. the rigid-body one (0 = the model's default);
    n_elements : FEM elements; control_period_s : the period [s].
    """

    def __init__(self, *, rig: str = "nominal", model: str = "hybrid", n_modes: int = 0,
                 n_elements: int = 74, control_period_s: float = 1e-3):
        self.rig_param, self.model = rig, model
        self.n_modes, self.n_elements = int(n_modes), int(n_elements)
        self.period_s = float(control_period_s)
        self.plant = None
        self.rig = None
        self._k = None        # the held command (None: off, k = 0)
        self._first = True
        self.map = None       # the k -> coil current map (bingham dampers)
        self._last = None     # the last sample read (its slip feeds the map)

    def start(self) -> DeviceInfo:
        from mrdrive_core.plant import plant as plant_core
        from mrdrive_core.plant.sensing import Sensors

        self.rig = load_rig_param(self.rig_param)
        self.plant = plant_core.Plant(self.rig, model=self.model, n_modes=self.n_modes or None,
                                      n_elements=self.n_elements)
        # the largest step <= the plant's dividing the period, as the batch core's
        # ClosedLoop chooses it (a stiff drum's stable step need not divide 1 ms)
        self.plant.dt = self.period_s / math.ceil(self.period_s / self.plant.dt - 1e-9)
        self.plant.warm_up()   # compile the kernels now, not at the first real-time step
        self.sensors = Sensors.of(self.plant, self.period_s)
        dampers = self.rig.dampers
        self.k_min = np.array([d.k_min for d in dampers], dtype=float)
        self._k = self.k_min.copy()
        self._first = True
        self.map = CurrentMap.from_rig(self.rig)
        self._names = tuple(d.name for d in dampers)
        return DeviceInfo(rig_name=self.rig.name, schema=self.sensors.schema,
                          damper_names=tuple(d.name for d in dampers), k_min=self.k_min,
                          k_max=np.array([d.k_max for d in dampers], dtype=float),
                          period_s=self.period_s, simulated=True)

    def describe(self) -> str:
        return (f"simulated ({self.rig.source}), model {self.model} (n={self.plant.line.n})")

    def read(self):
        if self._first:   # the state at t = 0 (motor on)
            self._first = False
        elif self.map.bingham and self._k is not None:
            currents = self.map.currents_of(self._k, slip_of(self._last, self._names))
            self.plant.advance(self.period_s, self._k, currents=currents)
        else:
            self.plant.advance(self.period_s, self._k)
        self._last = self.sensors.measure(self.plant)
        return self._last

    def write(self, k: np.ndarray) -> None:
        self._k = None if not np.any(k) else k

    def fail_safe(self) -> None:
        self._k = self.k_min.copy()

    def stop(self) -> None:
        self.plant = None
