"""`ros2 run mrdrive_controller controller`: ExcitationSpectrum (or DriveState) -> DamperCommand.

Modes (parameter ``mode``, changeable while running; the registry
:mod:`mrdrive_core.control.registry`):
off         k = 0 (the paper's uncontrolled rig);
passive     the constant eq. 10 optimum;
semi-active eq. 9 solved for every spectrum;
feedback    state feedback of the measured speeds;
plugin      the law of parameter ``law`` (``package.module:Class``, its own
            parameters in ``law_params``; docs/control.md, "Bring your own law").
Every mode is a law of the protocol of :mod:`mrdrive_core.control.plugin`,
loaded by ``plugin.start_law`` and called through its ``LawRunner`` (the
guard: a plug-in that raises, returns NaN or the wrong length, or overruns
``law_budget_s`` is logged once per cause, counted on /diagnostics, and the
last valid command kept; passive after ``law_max_failures`` in a row), the
same code the batch core runs.  A law that wants spectra answers each
ExcitationSpectrum; one that wants states answers each ``drive_state``
(subscribed once such a mode is first used, :mod:`.state_feedback`).
A state law that takes the time between states from their stamps
(``answers_newest``: mode receding) is answered on the newest state only:
the states that queued up behind a slow answer are dropped and counted on
/diagnostics; its command carries the delay the law planned it for
(``planned_delay_s``, docs/topic-contract.md).
Each mode's needs (the cross-sections whose speeds it reads,
:mod:`mrdrive_controller.needs`) are checked against the first
``drive_state``: at start-up a mode whose needs are not met is refused with
the reason (logged, exit 2); at run time (``ros2 param set /controller mode
feedback``) the set is refused with the reason and the previous mode kept.
The FRF tables, the passive optimum and the eq. 9 law are prepared once at
start-up by the ROS-free core (:func:`mrdrive_core.control.controllers.control_setup`).
"""
from __future__ import annotations

import time

import numpy as np
from rclpy.node import Node

from mrdrive_common import contract
from mrdrive_common.drain import take_waiting
from mrdrive_common.scheduling import apply_scheduling
from mrdrive_common.diagnostics import MAX_ANSWER_AGE, AnswerHealth, log_statistics
from mrdrive_common.messages import command_message, lines_from_message, time_ns, time_s
from mrdrive_common.params import Param, as_choice, declare_all, load_rig_param
from mrdrive_common.config_errors import ConfigError, log_config_error, reports_config_errors
from mrdrive_common.node_main import exit_process, run_node
from mrdrive_core.control import plugin as _plugin
from mrdrive_core.control.controllers import control_setup, law_context
from mrdrive_core.control.timing import planned_delay
from mrdrive_core.control.registry import COMPILED, LAWS, MODES, PLUGIN, law_spec
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from mrdrive_msgs.msg import DamperCommand, DriveState, ExcitationSpectrum

from .needs import Needs, Offer, why_unmet
from .state_feedback import StateAnswers

PARAMS = [
    Param("rig", "nominal", "rig file (name or path): the model behind the FRFs and the "
          "dampers' range [k_min, k_max] in N*m*s/rad", read_only=True),
    Param("mode", "semi-active", "control mode: off (k = 0), passive (eq. 10) or "
          "semi-active (eq. 9) or feedback (state feedback of drive_state's speeds) or "
          "plugin (the law of parameter law); may be changed while running",
          choices=MODES),
    Param("law", "", "mode plugin: the law's class, package.module:Class on the node's "
          "Python path (docs/control.md, 'Bring your own law'); loaded and started at "
          "start-up when given", read_only=True),
    Param("law_params", "", "mode plugin (and mode receding, the built-in law without a "
          "compiled form): the law's own parameters, one JSON/YAML mapping passed as "
          "keyword arguments to its class (e.g. '{c: 2.0}'; receding: horizon, max_iter, "
          "past_s [s], delay_s [s], lead_s [s] or \"auto\" (the default: one actuator lag "
          "less one control period), estimate_lead, phase, decision)", read_only=True),
    Param("law_budget_s", 0.001, "mode plugin: wall-clock time one law call may take (the "
          "control period); a slower call is a failure, its answer dropped; 0 = not "
          "checked [s]", lo=0.0, hi=60.0, read_only=True),
    Param("law_max_failures", _plugin.DEFAULT_MAX_FAILURES, "mode plugin: failures in a row "
          "(raise, NaN, wrong length, over budget) after which the passive eq. 10 optimum "
          "is commanded until the law answers validly again [1]", lo=1, hi=1000000,
          read_only=True),
    MAX_ANSWER_AGE,
]


class ControllerNode(Node):
    """One node, one job: spectra (or states) in, damping coefficients out."""

    @reports_config_errors
    def __init__(self, **node_kwargs):
        super().__init__("controller", **node_kwargs)
        p = declare_all(self, PARAMS)
        self.p = p
        rig = load_rig_param(p["rig"])
        self.rig_name = rig.name
        self.rig = rig
        self.setup = control_setup(rig)
        self.law_ctx = law_context(rig, self.setup)
        self.names = list(self.setup.damper_names)
        self.mode = p["mode"]
        self.law = p["law"] or None
        self.k_last = self.setup.passive.k.copy()
        self.counts = {"malformed": 0, "backlog_dropped": 0, "backlog_answers": 0}
        self.exit_code = None      # set (2) when the mode is refused at start-up
        self.offer = None          # what the first drive_state offers (needs.Offer)
        self._runners = {}         # mode -> LawRunner, started when first needed
        self.answers = None        # StateAnswers of the state law in use
        self._mode_set_at_run_time = None
        if self.mode == PLUGIN and self.law is None:
            raise ConfigError("parameter 'law': mode plugin needs a law "
                              "(package.module:Class)")
        if self.law is not None:
            try:                   # a plug-in loads at start-up: its errors are the config's
                self.runner(PLUGIN)
            except ValueError as exc:     # "<field>: <reason>" (plugin.start_law)
                field, _, reason = str(exc).partition(": ")
                raise ConfigError(f"parameter '{field}': {reason}") from None
        self.add_on_set_parameters_callback(self._check_mode)
        self.add_post_set_parameters_callback(self._on_params)
        # /diagnostics (docs/nodes.md, "Health"); the input is drive_state for a state law
        self.cost = AnswerHealth(
            self, task="damper commands", max_age_s=lambda: p["max_answer_age_s"],
            input_topic=f"{contract.EXCITATION_SPECTRUM} (or {contract.DRIVE_STATE})",
            hardware_id=rig.name, problems=self.problems)
        self.pub = self.create_publisher(DamperCommand, contract.DAMPER_COMMAND,
                                         contract.COMMAND_QOS)
        self.create_subscription(ExcitationSpectrum, contract.EXCITATION_SPECTRUM,
                                 self.cost.wrap(self.on_spectrum), contract.SPECTRUM_QOS)
        # drive_state: the first one for the modes' needs, then every one for a state
        # law; subscribed last, once the law is built (feedback's observer: seconds),
        # since the plant starts when it sees the subscription
        self._sub_state = None
        if self.runner(self.mode).wants == "state":
            self._start_state_law(self.mode)
        # the plant starts once it sees this subscription, and its loop then
        # takes the CPU: a controller still SCHED_OTHER then finished its
        # start-up (executor, garbage collector) 10 s late on the loaded
        # machine, after a 10 s realtime run had ended; so it asks for its
        # realtime priority first (run_node asks again, a no-op)
        apply_scheduling(self)
        self._subscribe_states()
        self.get_logger().info(
            f"controller: rig '{rig.name}', mode {self.mode}"
            + (f" (law {self.law})" if self.law else "") + ", range "
            f"[{self.setup.k_min.tolist()}, {self.setup.k_max.tolist()}] N*m*s/rad, passive "
            f"eq. 10 optimum {self.setup.passive.k.tolist()} N*m*s/rad, one command per "
            f"{'state' if self.answers is not None else 'spectrum'}")

    # -- the laws ----------------------------------------------------------------
    def runner(self, mode: str) -> _plugin.LawRunner:
        """The LawRunner of ``mode`` (its law loaded and started the first
        time); ValueError naming the field when it cannot be."""
        r = self._runners.get(mode)
        if r is None:
            spec = law_spec(mode, self.law)
            law = _plugin.start_law(spec, self.law_ctx,
                                    self.p["law_params"]
                                    if mode == PLUGIN or mode not in COMPILED else None)
            r = _plugin.LawRunner(law, self.law_ctx, trusted=mode in LAWS,
                                  budget_s=self.p["law_budget_s"],
                                  max_failures=self.p["law_max_failures"],
                                  log=lambda text: self.get_logger().error(f"controller: {text}"),
                                  name=f"law {spec}")
            self._runners[mode] = r
            self._warm_up(r)
        return r

    def _warm_up(self, runner: _plugin.LawRunner) -> None:
        """The law's ``warm_up`` (optional, control.plugin), before its first
        state: its first-time costs are not paid on the rig's first state.
        A warm-up that raises is logged and the law runs on without it."""
        warm = getattr(runner.law, "warm_up", None)
        if not callable(warm):
            return
        t0 = time.perf_counter()
        try:
            warm()
        except Exception as exc:   # the law's own code: its failure is not the node's
            self.get_logger().warning(f"controller: {runner.name}: warm_up raised "
                                      f"{type(exc).__name__}: {exc}; running on without it")
            return
        self.get_logger().info(f"controller: {runner.name} warmed up in "
                               f"{(time.perf_counter() - t0) * 1e3:.0f} ms")

    def problems(self) -> dict:
        """The node's counters on /diagnostics (description -> total)."""
        out = {"malformed spectra": self.counts["malformed"],
               "states dropped behind a slow answer (the newest answered)":
                   self.counts["backlog_dropped"],
               "answers that dropped a backlog": self.counts["backlog_answers"]}
        r = self._runners.get(PLUGIN)
        if r is not None:
            out.update({f"law failures ({cause})": n for cause, n in r.counts.items()})
            out["law fall-backs to passive"] = r.fallbacks
        return out

    # -- the modes' needs -------------------------------------------------------
    def needs(self, mode: str) -> Needs:
        """What ``mode`` reads from drive_state (module doc of .needs)."""
        sensors, rings = _plugin.needs(self.runner(mode).law)
        return Needs(sensors, ring_speeds=rings)

    def why_refused(self, mode: str) -> str | None:
        """Why ``mode`` cannot run (None: it can, or no state has been seen
        yet and its law starts)."""
        try:
            self.runner(mode)
        except ValueError as exc:
            return f"mode {mode}: {exc}"
        if self.offer is None:
            return None
        return why_unmet(mode, self.needs(mode), self.offer, len(self.names))

    def _check_mode(self, changes) -> SetParametersResult:
        """Before a change: refuse a mode whose law does not start or whose
        needs the states do not meet."""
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
                if self.runner(value).wants == "state":
                    self._start_state_law(value)
                self.mode = value

    def _start_state_law(self, mode: str) -> None:
        """A state law: subscribe drive_state; the law starts anew (reset)."""
        runner = self.runner(mode)
        runner.reset()
        self.answers = StateAnswers(runner)
        self._subscribe_states()

    def _subscribe_states(self) -> None:
        if self._sub_state is None:
            self._sub_state = self.create_subscription(DriveState, contract.DRIVE_STATE,
                                                       self.on_state, contract.STATE_SUB_QOS)

    def _unsubscribe_states(self) -> None:
        """Drop drive_state (not needed without a state law), outside its callback."""
        timer = None

        def drop():
            timer.cancel()
            self.destroy_timer(timer)
            if self._sub_state is not None and self.answers is None:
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
        """The first state: the modes' needs; a state law: one command per
        state (a repeat gets the same answer)."""
        if self.exit_code is not None:   # refused at start-up: the process ends
            return
        if self.offer is None and not self._first_state(msg):
            return
        mode = self.mode  # read once: a concurrent mode change applies to the next one
        if self.runner(mode).wants != "state":
            if self._sub_state is not None and self.answers is None:
                self._unsubscribe_states()
            return
        with self.cost:
            law = self.runner(mode).law
            if getattr(law, "answers_newest", False):
                msg = self._newest(msg)
            self._answer_state(msg, mode)

    def _newest(self, msg: DriveState) -> DriveState:
        """The newest state waiting on drive_state behind ``msg`` (``msg`` if
        none): for a law that takes the time between states from their
        stamps (``answers_newest``, control.plugin), the states that queued
        up while it computed are dropped, counted on /diagnostics, and only
        the newest is answered, so that no answer is later than one answer's
        cost.  (The messages are taken from the subscription, as
        mrdrive_common.drain does: an event the executor still holds for one
        then finds nothing.)"""
        newest, dropped = msg, 0
        for taken in (take_waiting(self._sub_state) if self._sub_state is not None else ()):
            if time_ns(taken[0].header.stamp) != time_ns(newest.header.stamp):
                dropped += 1         # a resend of the same state is no loss
            newest = taken[0]        # one publisher: arrival order is time order
        if dropped:
            self.counts["backlog_dropped"] += dropped
            self.counts["backlog_answers"] += 1
        return newest

    def _answer_state(self, msg: DriveState, mode: str) -> None:
        k = self.answers.answer(msg)
        if k is None:
            return
        self._publish(msg.header.stamp, k, mode,
                      planned_delay_s=planned_delay(self.runner(mode).law))

    def _publish(self, state_stamp, k, mode: str, planned_delay_s: float = 0.0) -> None:
        """The one DamperCommand of an answer (k None: mode off, zeros);
        ``planned_delay_s`` [s]: the delay after the state that the law
        planned k for (control.plugin)."""
        k = np.zeros(len(self.names)) if k is None else k
        self.k_last = k
        self.pub.publish(command_message(self.get_clock().now().to_msg(), state_stamp,
                                         self.names, k, mode, frame_id=self.rig_name,
                                         planned_delay_s=planned_delay_s))
        self.cost.answered(state_stamp)

    def compute_k(self, msg: ExcitationSpectrum, mode: str):
        """k [N*m*s/rad] of a spectra law for a spectrum (None: mode off);
        always finite, within range (a malformed spectrum: the last k)."""
        runner = self.runner(mode)
        lines = lines_from_message(msg)
        if lines is None:
            self.counts["malformed"] += 1
            if self.counts["malformed"] == 1:
                self.get_logger().warning("malformed ExcitationSpectrum (array lengths "
                                          "differ): keeping the last k")
            return self.k_last
        return runner(_plugin.Lines(t=time_s(msg.header.stamp), lines_e=lines[0],
                                    lines_r=lines[1], slip=float(msg.slip)))

    def on_spectrum(self, msg: ExcitationSpectrum) -> None:
        mode = self.mode  # read once: a concurrent mode change applies to the next one
        if self.runner(mode).wants != "spectra":
            return  # answered from drive_state (on_state)
        self._publish(msg.header.stamp, self.compute_k(msg, mode), mode)

    def close(self) -> None:
        """On every stop (run_node): the laws' close, the per-message cost of the run."""
        decisions = {}   # mode -> what its decisions cost (a law with decision_cost: receding)
        for mode, r in getattr(self, "_runners", {}).items():
            cost = getattr(getattr(r, "law", None), "decision_cost", None)
            if callable(cost):   # read before the law's close
                try:
                    decisions[mode] = cost()
                except Exception as exc:   # a law's statistics must not hide the others
                    self.get_logger().error(f"controller: {mode}: decision_cost raised "
                                            f"{type(exc).__name__}: {exc}")
            try:
                r.close()
            except Exception as exc:   # a law's close must not hide the statistics
                self.get_logger().error(f"controller: {r.name}: close raised "
                                        f"{type(exc).__name__}: {exc}")
        counts = getattr(self, "counts", {})
        log_statistics(self, "controller (" + getattr(self, "stop_reason", "stopped") + ")",
                       {**self.cost.totals(),
                        "backlog_dropped": counts.get("backlog_dropped", 0),
                        "backlog_answers": counts.get("backlog_answers", 0),
                        **({"decision_cost": decisions} if decisions else {})})


def main(args=None):
    exit_process(run_node(ControllerNode, args))
