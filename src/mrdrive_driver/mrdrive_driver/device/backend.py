"""The protocol between the generic driver and a device (ROS-free).

A *backend* is the device-specific part of a rig driver: it opens the
device, returns one measured :class:`~mrdrive_core.io.channels.Sample` per
period and applies damping coefficients.  Everything else (checking the
commands, staleness, the fail-safe time-out, pacing, publishing, the
lifecycle, /diagnostics) is the driver's, the same for every rig.  How to
write one, what the driver guarantees, a worked example and the checklist
for a first powered run: docs/rig-driver.md.

Units SI: rad/s, N*m, N*m*s/rad, s, A.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np

from mrdrive_core.io.channels import Sample, Schema


class DeviceError(RuntimeError):
    """A device/link fault; str(e) is the one-line reason shown to the user."""


@dataclass(frozen=True)
class DeviceInfo:
    """What a started device is (returned by :meth:`RigBackend.start`).

    rig_name : the rig's name, ``DriveState.header.frame_id`` of every state.
    schema : the layout of every Sample ``read()`` returns (sensor, damper and
        segment names; a rig without segment transducers has no segments).
    damper_names : the dampers, in the order of ``k`` (= ``schema.damper_names``).
    k_min : (n_dampers,) off-state coefficient per damper [N*m*s/rad].
    k_max : (n_dampers,) largest coefficient per damper [N*m*s/rad].
    period_s : acquisition/control period [s].
    simulated : True only for the simulator: the driver then publishes
        ``/clock`` (the device is the clock) and may pace in lockstep.
    """

    rig_name: str
    schema: Schema
    damper_names: tuple[str, ...]
    k_min: np.ndarray
    k_max: np.ndarray
    period_s: float
    simulated: bool


@runtime_checkable
class RigBackend(Protocol):
    """A device behind the driver (see the module doc and docs/rig-driver.md)."""

    def start(self) -> DeviceInfo:
        """Open the device/link, zero its counters; raise DeviceError."""

    def read(self) -> Sample:
        """The next measured sample, one period after the previous one (a
        simulator advances one period; a device returns its newest
        acquisition, blocking at most ~one period); NaN for a channel the
        device does not measure; raise DeviceError on link loss."""

    def write(self, k: np.ndarray) -> None:
        """Apply the (already gated, finite, clipped) k per damper [N*m*s/rad]."""

    def fail_safe(self) -> None:
        """Actuators to their off state now (k_min; coil current 0 A)."""

    def stop(self) -> None:
        """Release the device; idempotent."""


#: the short names of the ``backend`` parameter
BACKENDS = {
    "sim": "mrdrive_sim.backend:SimBackend",
    "udp": "mrdrive_driver.device.udp:UdpBackend",
}


def backend_class(spec: str) -> type:
    """The backend class of ``spec``: ``sim``, ``udp`` or ``package.module:Class``.

    Raises ValueError with a one-line reason (an unknown spec, a module that
    is not installed, a missing class)."""
    target = BACKENDS.get(spec, spec)
    module_name, sep, class_name = target.partition(":")
    if not sep or not module_name or not class_name:
        raise ValueError(f"backend {spec!r}: expected sim, udp or package.module:Class")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        hint = (" (the simulator package mrdrive_sim is not installed: a real-rig install "
                "has no sim backend)" if spec == "sim" else "")
        raise ValueError(f"backend {spec!r}: cannot import {module_name}: {exc}{hint}") \
            from None
    cls = getattr(module, class_name, None)
    if cls is None:
        raise ValueError(f"backend {spec!r}: {module_name} has no {class_name}")
    return cls


def make_backend(spec: str, params: Mapping[str, Any]) -> RigBackend:
    """``Class(**params)`` of ``spec`` (see :func:`backend_class`); a
    TypeError of the constructor (an unknown or missing parameter) becomes a
    ValueError naming the backend."""
    cls = backend_class(spec)
    try:
        return cls(**dict(params))
    except TypeError as exc:
        raise ValueError(f"backend {spec!r}: {exc}") from None


def check_info(info: DeviceInfo) -> None:
    """Raise DeviceError when ``info`` is inconsistent (names, ranges, period)."""
    n = len(info.damper_names)
    if tuple(info.schema.damper_names) != tuple(info.damper_names):
        raise DeviceError(f"device: damper names {list(info.damper_names)} differ from the "
                          f"schema's {list(info.schema.damper_names)}")
    for name, arr in (("k_min", info.k_min), ("k_max", info.k_max)):
        if np.shape(arr) != (n,) or not np.all(np.isfinite(arr)):
            raise DeviceError(f"device: {name} must hold {n} finite values, not {arr!r}")
    if np.any(np.asarray(info.k_min) < 0) or np.any(np.asarray(info.k_min) > info.k_max):
        raise DeviceError(f"device: need 0 <= k_min <= k_max, got {info.k_min} and "
                          f"{info.k_max}")
    if not (np.isfinite(info.period_s) and info.period_s > 0):
        raise DeviceError(f"device: period_s must be > 0, not {info.period_s!r}")
    if not info.rig_name:
        raise DeviceError("device: rig_name is empty (it becomes every state's frame_id)")
