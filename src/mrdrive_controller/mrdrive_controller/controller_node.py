"""`ros2 run mrdrive_controller controller`: ExcitationSpectrum (or DriveState) -> DamperCommand.

Modes (parameter ``mode``, changeable while running):
off         k = 0 (the paper's uncontrolled rig);
passive     the constant eq. 10 optimum;
semi-active eq. 9 solved for every spectrum;
feedback    state feedback of the measured speeds: answers every DriveState
            (subscribed once the mode is first feedback) instead of the
            spectra (:mod:`mrdrive_controller.state_feedback`).
Each mode's needs (the cross-sections whose speeds it reads,
:mod:`mrdrive_controller.needs`) are checked against the first
``drive_state``: at start-up a mode whose needs are not met is refused with
the reason (logged, exit 2); at run time (``ros2 param set /controller mode
feedback``) the set is refused with the reason and the previous mode kept.
The FRF tables, the passive optimum and the eq. 9 law are prepared once at
start-up by the ROS-free core (:func:`mrdrive_core.control.controllers.control_setup`);
every command comes from :func:`mrdrive_core.control.controllers.command_k`,
the same function the batch runs use.
"""
from __future__ import annotations

import sys

import numpy as np
from rclpy.node import Node

from mrdrive_common import contract
from mrdrive_common.diagnostics import MAX_ANSWER_AGE, AnswerHealth, log_statistics
from mrdrive_common.messages import command_message, lines_from_message
from mrdrive_common.params import Param, as_choice, declare_all, load_rig_param
from mrdrive_common.config_errors import ConfigError, log_config_error, reports_config_errors
from mrdrive_common.node_main import run_node
from mrdrive_core.control.controllers import MODES, command_k, control_setup
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from mrdrive_msgs.msg import DamperCommand, DriveState, ExcitationSpectrum

from .needs import ESTIMATOR_SENSORS, Needs, Offer, why_unmet
from .state_feedback import StateFeedback

PARAMS = [
    Param("rig", "nominal", "rig file (name or path): the model behind the FRFs and the "
          "dampers' range [k_min, k_max] in N*m*s/rad", read_only=True),
    Param("mode", "semi-active", "control mode: off (k = 0), passive (eq. 10) or "
          "semi-active (eq. 9) or feedback (state feedback of drive_state's speeds); may be "
          "changed while running", choices=MODES),
    MAX_ANSWER_AGE,
]


class ControllerNode(Node):
    """One node, one job: spectra in, damping coefficients out."""

    @reports_config_errors
    def __init__(self, **node_kwargs):
        super().__init__("controller", **node_kwargs)
        p = declare_all(self, PARAMS)
        rig = load_rig_param(p["rig"])
        self.rig_name = rig.name
        self.rig = rig
        self.feedback = None
        self.setup = control_setup(rig)
        self.names = list(self.setup.damper_names)
        self.mode = p["mode"]
        self.k_last = self.setup.passive.k.copy()
        self.counts = {"malformed": 0}
        self.exit_code = None      # set (2) when the mode is refused at start-up
        self.offer = None          # what the first drive_state offers (needs.Offer)
        self._feedback_sensors = None
        self._mode_set_at_run_time = None
        self.add_on_set_parameters_callback(self._check_mode)
        self.add_post_set_parameters_callback(self._on_params)
        # /diagnostics (docs/nodes.md, "Health"); the input is drive_state in mode feedback
        self.cost = AnswerHealth(
            self, task="damper commands", max_age_s=lambda: p["max_answer_age_s"],
            input_topic=f"{contract.EXCITATION_SPECTRUM} (or {contract.DRIVE_STATE})",
            hardware_id=rig.name,
            problems=lambda: {"malformed spectra": self.counts["malformed"]})
        self.pub = self.create_publisher(DamperCommand, contract.DAMPER_COMMAND,
                                         contract.COMMAND_QOS)
        self.create_subscription(ExcitationSpectrum, contract.EXCITATION_SPECTRUM,
                                 self.cost.wrap(self.on_spectrum), contract.SPECTRUM_QOS)
        # drive_state: the first one for the modes' needs, then every one in mode
        # feedback; subscribed last, once the observer is built (seconds), since
        # the plant starts when it sees the subscription
        self._sub_state = None
        if self.mode == DamperCommand.MODE_FEEDBACK:
            self._start_feedback()
        self._subscribe_states()
        self.get_logger().info(
            f"controller: rig '{rig.name}', mode {self.mode}, range "
            f"[{self.setup.k_min.tolist()}, {self.setup.k_max.tolist()}] N*m*s/rad, passive "
            f"eq. 10 optimum {self.setup.passive.k.tolist()} N*m*s/rad, one command per "
            f"spectrum")

    # -- the modes' needs -------------------------------------------------------
    def needs(self, mode: str) -> Needs:
        """What ``mode`` reads from drive_state (module doc of .needs)."""
        if mode != DamperCommand.MODE_FEEDBACK:
            return Needs(ESTIMATOR_SENSORS)
        if self._feedback_sensors is None:
            from mrdrive_core.control.feedback import rig_design

            design = self.feedback.design if self.feedback is not None else rig_design(self.rig)
            self._feedback_sensors = tuple(design.sensor_names)
        return Needs(self._feedback_sensors, ring_speeds=True)

    def why_refused(self, mode: str) -> str | None:
        """Why ``mode`` cannot run on this drive_state (None: it can, or no
        state has been seen yet)."""
        if self.offer is None:
            return None
        return why_unmet(mode, self.needs(mode), self.offer, len(self.names))

    def _check_mode(self, changes) -> SetParametersResult:
        """Before a change: refuse a mode whose needs the states do not meet."""
        for c in changes:
            if c.name != "mode":
                continue
            value = as_choice(c.value)
            why = self.why_refused(value) if value in MODES else None
            if why is not None:
                self.get_logger().error(f"controller: {why}; keeping mode {self.mode}")
                return SetParametersResult(successful=False,
                                           reason=f"{why}; keeping mode {self.mode}")
        return SetParametersResult(successful=True)

    def _on_params(self, changes) -> None:
        """After an accepted change (declare_all validated it): apply the mode."""
        for c in changes:
            value = as_choice(c.value) if c.name == "mode" else None
            if value in MODES and value != self.mode:
                self.get_logger().info(f"controller: mode {self.mode} -> {value}")
                if self.offer is None:      # checked at the first state
                    self._mode_set_at_run_time = self.mode
                if value == DamperCommand.MODE_FEEDBACK:
                    self._start_feedback()
                self.mode = value

    def _start_feedback(self) -> None:
        """Mode feedback: subscribe drive_state (the observer starts anew)."""
        self.feedback = StateFeedback(self.rig, self.setup)
        self._subscribe_states()

    def _subscribe_states(self) -> None:
        if self._sub_state is None:
            self._sub_state = self.create_subscription(DriveState, contract.DRIVE_STATE,
                                                       self.on_state, contract.STATE_SUB_QOS)

    def _unsubscribe_states(self) -> None:
        """Drop drive_state (not needed outside mode feedback), outside its callback."""
        timer = None

        def drop():
            timer.cancel()
            self.destroy_timer(timer)
            if self._sub_state is not None and self.mode != DamperCommand.MODE_FEEDBACK:
                self.destroy_subscription(self._sub_state)
                self._sub_state = None
        timer = self.create_timer(0.0, drop)

    def _first_state(self, msg: DriveState) -> bool:
        """Check the mode against the first state; False when it is refused."""
        self.offer = Offer.of_state(msg)
        why = self.why_refused(self.mode)
        if why is None:
            return True
        previous, self._mode_set_at_run_time = self._mode_set_at_run_time, None
        if previous is not None and self.why_refused(previous) is None:
            # set at run time before any state came: refused, the previous mode kept
            self.get_logger().error(f"controller: {why}; back to mode {previous}")
            self.mode = previous
            self.set_parameters([Parameter("mode", value=previous)])
            return True
        exc = ConfigError(f"parameter 'mode': {why}")
        log_config_error(self, exc)  # at start-up: an invalid configuration, exit 2
        self.exit_code = 2
        return False

    def on_state(self, msg: DriveState) -> None:
        """The first state: the modes' needs; mode feedback: one command per
        state (a repeat gets the same answer)."""
        if self.exit_code is not None:   # refused at start-up: the process ends
            return
        if self.offer is None and not self._first_state(msg):
            return
        if self.mode != DamperCommand.MODE_FEEDBACK:
            if self._sub_state is not None and self.feedback is None:
                self._unsubscribe_states()
            return
        with self.cost:
            self._answer_state(msg)

    def _answer_state(self, msg: DriveState) -> None:
        k = self.feedback.answer(msg)
        if k is None:
            return
        self.k_last = k
        self.pub.publish(command_message(self.get_clock().now().to_msg(), msg.header.stamp,
                                         self.names, k, DamperCommand.MODE_FEEDBACK,
                                         frame_id=self.rig_name))
        self.cost.answered(msg.header.stamp)

    def compute_k(self, msg: ExcitationSpectrum, mode: str) -> np.ndarray:
        """k [N*m*s/rad] for ``mode`` (zeros for off); always finite, within range."""
        if mode == DamperCommand.MODE_SEMI_ACTIVE:
            lines = lines_from_message(msg)
            if lines is None:
                self.counts["malformed"] += 1
                if self.counts["malformed"] == 1:
                    self.get_logger().warning("malformed ExcitationSpectrum (array lengths "
                                              "differ): keeping the last k")
                return self.k_last
            return command_k(self.setup, mode, *lines)
        k = command_k(self.setup, mode)
        return np.zeros(len(self.names)) if k is None else k

    def on_spectrum(self, msg: ExcitationSpectrum) -> None:
        mode = self.mode  # read once: a concurrent mode change applies to the next one
        if mode == DamperCommand.MODE_FEEDBACK:
            return  # answered from drive_state (on_state)
        k = self.compute_k(msg, mode)
        self.k_last = k
        self.pub.publish(command_message(self.get_clock().now().to_msg(), msg.header.stamp,
                                         self.names, k, mode, frame_id=self.rig_name))
        self.cost.answered(msg.header.stamp)

    def close(self) -> None:
        """On every stop (run_node): the per-message cost of the run."""
        log_statistics(self, "controller (" + getattr(self, "stop_reason", "stopped") + ")",
                       self.cost.totals())


def main(args=None):
    sys.exit(run_node(ControllerNode, args))
