"""The device interface of the rig driver (placeholder of the vrig branch:
the driver helper owns this file; its version wins at merge).

ROS-free: nothing below ``mrdrive_driver.device`` imports rclpy.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from mrdrive_core.io.channels import Sample, Schema


class DeviceError(RuntimeError):
    """A device/link fault; str(e) is the one-line reason shown to the user."""


@dataclass(frozen=True)
class DeviceInfo:
    rig_name: str                      # DriveState.header.frame_id
    schema: Schema                     # the layout of every Sample read() returns
    damper_names: tuple[str, ...]
    k_min: np.ndarray                  # [N·m·s/rad] off-state coefficient per damper
    k_max: np.ndarray                  # [N·m·s/rad]
    period_s: float                    # acquisition/control period [s]
    simulated: bool                    # True only for the simulator


class RigBackend(Protocol):
    def start(self) -> DeviceInfo: ...
    def read(self) -> Sample: ...
    def write(self, k: np.ndarray) -> None: ...
    def fail_safe(self) -> None: ...
    def stop(self) -> None: ...
