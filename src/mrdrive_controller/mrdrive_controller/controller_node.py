"""`ros2 run mrdrive_controller controller`: ExcitationSpectrum -> DamperCommand.

Modes (parameter ``mode``, changeable while running):
off         k = 0 (the paper's uncontrolled rig);
passive     the constant eq. 10 optimum;
semi-active eq. 9 solved for every spectrum.
The FRF tables, the passive optimum and the eq. 9 law are prepared once at
start-up by the ROS-free core (:func:`mrdrive_controller.core.closed_loop.control_setup`).
"""
from __future__ import annotations

import sys

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from mrdrive_msgs.msg import DamperCommand, ExcitationSpectrum
from mrdrive_sim import contract
from mrdrive_sim.nodeutil import run_node
from mrdrive_sim.params import Param, as_choice, declare_all, load_rig_param

MODES = ("off", "passive", "semi-active")
PARAMS = [
    Param("rig", "nominal", "rig file (name or path): the model behind the FRFs and the "
          "dampers' range [k_min, k_max] in N*m*s/rad"),
    Param("mode", "semi-active", "control mode: off (k = 0), passive (eq. 10) or "
          "semi-active (eq. 9); may be changed while running", choices=MODES),
]


def lines_from_message(msg: ExcitationSpectrum):
    """(lines_e, lines_r) arrays (n, 2) of (frequency [Hz], amplitude [N*m]);
    None when the message is malformed. Non-finite amplitudes count as 0."""
    f = np.asarray(msg.frequencies, dtype=float)
    ae = np.asarray(msg.electric_torque_spectrum, dtype=float)
    ar = np.asarray(msg.retarding_torque_spectrum, dtype=float)
    if not (len(f) == len(ae) == len(ar)):
        return None
    ok = np.isfinite(f)
    f, ae, ar = f[ok], ae[ok], ar[ok]
    ae = np.where(np.isfinite(ae), np.abs(ae), 0.0)
    ar = np.where(np.isfinite(ar), np.abs(ar), 0.0)
    return np.column_stack([f, ae]), np.column_stack([f, ar])


class ControllerNode(Node):
    """One node, one job: spectra in, damping coefficients out."""

    def __init__(self, **node_kwargs):
        super().__init__("controller", **node_kwargs)
        p = declare_all(self, PARAMS)
        from mrdrive_controller.core import control, estimator
        from mrdrive_controller.core.closed_loop import control_setup

        rig = load_rig_param(p["rig"])
        self.control, self.estimator = control, estimator
        self.setup = control_setup(rig)
        self.names = [d.name for d in rig.dampers]
        self.mode = p["mode"]
        self.k_last = self.setup.passive.k.copy()
        self.counts = {"malformed": 0}
        self.add_on_set_parameters_callback(self._on_params)
        self.pub = self.create_publisher(DamperCommand, contract.DAMPER_COMMAND,
                                         contract.COMMAND_QOS)
        self.create_subscription(ExcitationSpectrum, contract.EXCITATION_SPECTRUM,
                                 self.on_spectrum, contract.SPECTRUM_QOS)
        self.get_logger().info(
            f"controller: rig '{rig.name}', mode {self.mode}, range "
            f"[{self.setup.k_min.tolist()}, {self.setup.k_max.tolist()}] N*m*s/rad, passive "
            f"eq. 10 optimum {self.setup.passive.k.tolist()} N*m*s/rad, one command per "
            f"spectrum")

    def _on_params(self, changes) -> SetParametersResult:
        for c in changes:
            value = as_choice(c.value) if c.name == "mode" else None
            if value in MODES and value != self.mode:
                self.get_logger().info(f"controller: mode {self.mode} -> {value}")
                self.mode = value
        return SetParametersResult(successful=True)

    def compute_k(self, msg: ExcitationSpectrum, mode: str) -> np.ndarray:
        """k [N*m*s/rad] for ``mode``; always finite, within range."""
        if mode == "off":
            return np.zeros(len(self.names))
        if mode == "passive":
            return self.setup.passive.k.copy()
        lines = lines_from_message(msg)
        if lines is None:
            self.counts["malformed"] += 1
            if self.counts["malformed"] == 1:
                self.get_logger().warning("malformed ExcitationSpectrum (array lengths "
                                          "differ): keeping the last k")
            return self.k_last
        cfg = self.setup.estimator
        w_e = self.estimator.spread(cfg.freq_hz, lines[0], cfg.line_width_hz)
        w_r = self.estimator.spread(cfg.freq_hz, lines[1], cfg.line_width_hz)
        k = self.control.solve_eq9(self.setup.law, w_e, w_r)
        if not np.all(np.isfinite(k)):
            k = self.setup.law.k_fallback
        return np.clip(k, self.setup.k_min, self.setup.k_max)

    def on_spectrum(self, msg: ExcitationSpectrum) -> None:
        mode = self.mode  # read once: a concurrent mode change applies to the next one
        k = self.compute_k(msg, mode)
        self.k_last = k
        out = DamperCommand()
        out.header.stamp = self.get_clock().now().to_msg()
        out.state_stamp = msg.header.stamp
        out.damper_names = list(self.names)
        out.k = [float(v) for v in k]
        out.mode = mode
        self.pub.publish(out)


def main(args=None):
    sys.exit(run_node(ControllerNode, args))
