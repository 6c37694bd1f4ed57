"""`ros2 run mrdrive_driver driver`: any rig behind the topic contract.

``--ros-args -p backend:=sim|udp|package.module:Class``, the backend's own
parameters prefixed ``backend.`` (``-p backend.port:=47800``; passed to
``Class(**params)`` without the prefix).  The node composes the ROS-free
device side (:mod:`mrdrive_driver.device`: the backend, the command gate,
the pacers) with the lifecycle, the publishing and ``/diagnostics``:

publishes ``drive_state`` (mrdrive_msgs/DriveState), ``joint_states``
(sensor_msgs/JointState mirror), ``/diagnostics`` and, for a simulated
device only, ``/clock``; subscribes ``damper_command``.

A managed (lifecycle) node: configure = build and start the backend, create
the publishers and the command subscription; activate = wait for the peers,
then read and publish (resumes where it was held); deactivate = hold (no
reading, nothing published, commands ignored; the actuators to their off
state); cleanup = release the device.  With ``autostart`` (default) it is
configured and activated at once.  A DeviceError while running puts the
actuators in their off state, logs one line and ends the run (exit 1 with
autostart; managed: back to inactive).  docs/rig-driver.md,
docs/topic-contract.md.
"""
from __future__ import annotations

import time

import numpy as np

from mrdrive_common import contract
from mrdrive_common.diagnostics import ERROR, OK, WARN, HealthReporter, log_statistics
from mrdrive_common.graph_checks import duplicate_clock_source, subscribing_nodes
from mrdrive_common.joint_states import JointAngles, joint_state_mirror, ring_speeds_of
from mrdrive_common.managed import AUTOSTART, ManagedNode
from mrdrive_common.messages import stamp_msg, time_ns
from mrdrive_common.params import Param, declare_all, refuse_after_start, refuse_sim_time
from mrdrive_common.state_wire import StateWire
from mrdrive_common.config_errors import ConfigError, reports_config_errors
from mrdrive_common.node_main import exit_process, run_node
from mrdrive_core.control.timing import MAX_PLANNED_DELAY_S
from mrdrive_msgs.msg import DamperCommand, DriveState
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock as RclClock, ClockType
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from .device.backend import DeviceError, check_info, make_backend
from .device.gate import CommandGate
from .device.loop import DeviceLoop
from .device.pacer import CATCH_UP_STATES

#: the task of the driver's DiagnosticStatus (``<node>: rig``, e.g. ``plant: rig``)
HEALTH_TASK = "rig"

#: prefix of the backend's own parameters
BACKEND_PREFIX = "backend."


def time_mode_param(default: str, choices: tuple[str, ...]) -> Param:
    return Param("time_mode", default, "lockstep (deterministic, simulated devices only), "
                 "realtime (wall-clock paced)" + (" or auto (lockstep for a simulated device, "
                                                  "else realtime)" if "auto" in choices else ""),
                 choices=choices, read_only=True)


#: the parameters of every driver (the plant has these too), after its own
COMMON_PARAMS = [
    # read at configure (start-up) only: read-only, `ros2 param set` is refused
    Param("duration_s", 0.0, "device time after which the driver stops and exits 0 [s] "
          "(0 = run until stopped)", lo=0.0, hi=1e6, read_only=True),
    Param("publish_joint_states", True, "also publish the sensor_msgs/JointState mirror",
          read_only=True),
    Param("joint_states_every", 10, "publish the JointState mirror with every N-th state only "
          "(1 = every state; 10 = 100 Hz at 1 ms, more than a display shows) [1]",
          lo=1, hi=100_000, read_only=True),
    Param("clock_every", 10, "publish /clock with every N-th state only (1 = every state; "
          "the nodes on sim time then see time advance in steps of N periods: their "
          "command stamps and the estimator's age of a state lag by up to N - 1 "
          "periods) [1]", lo=1, hi=100_000, read_only=True),
    Param("catch_up_states", CATCH_UP_STATES, "realtime: after a stall the plant publishes each state "
          "that fell due meanwhile, up to this many (the newest; older ones are skipped and "
          "counted), as a rig's driver delivers the samples it buffered; 1: only the newest; "
          "the default covers the 35-112 ms stalls measured on a 2-core VM at 1 ms "
          "(docs/performance.md) [1]", lo=1, hi=10000, read_only=True),
    Param("command_every", 1, "one command per N states: lockstep waits only for the answer "
          "to every N-th state (t = 0, N*period, ...), the states between are published "
          "without waiting and the last k is held; the estimator's decimation must be N "
          "too [1]", lo=1, hi=1000, read_only=True),
    Param("diagnostics_period_s", 1.0, "wall time between two reports on /diagnostics [s]",
          lo=0.05, hi=3600.0, read_only=True),
    AUTOSTART,
    # changeable while running
    Param("lockstep_timeout_s", 2.0, "lockstep: wall time to wait for the answering command "
          "before advancing anyway (reported) [s]", lo=1e-3, hi=600.0),
    Param("lockstep_resend_s", 1.0, "lockstep: wall time after which the unanswered state is "
          "published once more (a lost best-effort message) [s]", lo=1e-3, hi=600.0),
    Param("command_timeout_s", 0.05, "simulated time without a valid command after which the "
          "dampers go to their fail-safe off-state k_min (realtime: a stall of the plant "
          "itself does not count) [s]", lo=1e-3, hi=1e6),
    Param("slow_command_timeout_s", 0.5, "graceful degradation: while stale commands keep "
          "arriving (each within command_timeout_s of the last one heard: the controller is "
          "alive but later than the age limit), the fail-safe waits this long without a valid "
          "command instead, holding the last valid k; counted (slow_holds), reported on "
          "/diagnostics (WARN, 'degraded') and at the end of the run; a silent (killed) "
          "controller still trips after command_timeout_s; <= command_timeout_s: off [s]",
          lo=0.0, hi=1e6),
    Param("scale_command_timeout", True, "graceful degradation: command_timeout_s is for one "
          "command per command_every periods; when the loop sends fewer (the estimator's "
          "max_decimation), the time-out for silence (no command at all) scales with the "
          "command interval in effect (the median gap between the states the last 16 commands "
          "answered), never past slow_command_timeout_s; a silence held this way is counted "
          "(scaled_holds), reported on /diagnostics (WARN, 'degraded') and at the end of the "
          "run; false: command_timeout_s whatever the rate"),
    Param("max_command_age_periods", 5.0, "a command answering a state older than this many "
          "control periods (plant time) is ignored and counted as stale, so that a resumed "
          "controller cannot replay a backlog [1]", lo=0.0, hi=1e6),
    Param("widen_age_to_periods", 20.0, "graceful degradation: a command older than "
          "max_command_age_periods but at most this many periods is a slow loop, not a "
          "backlog; the age limit widens to cover it (at least doubling, never past this "
          "bound), is reported on /diagnostics (WARN, 'degraded') and at the end of the run, and "
          "narrows back once the commands are fresh again (1.5x the oldest command of each "
          "second of plant time); <= max_command_age_periods: the limit stays fixed [1]",
          lo=0.0, hi=1e6),
    Param("max_planned_delay_s", MAX_PLANNED_DELAY_S, "a command whose law planned its k for a time after "
          "the state it answers (DamperCommand planned_delay_s, docs/topic-contract.md) has "
          "its age counted from that time: its age limit is widened by the declared delay, "
          "counted up to this bound (a larger declaration is capped here, counted "
          "planned_delay_capped, logged once); a command older than the limit plus the "
          "counted delay is stale as before; 0: declarations ignored [s]", lo=0.0, hi=10.0),
    Param("timed_commands", True, "a command whose law planned its k for a time after the "
          "state it answers (DamperCommand planned_delay_s, counted up to "
          "max_planned_delay_s) and that arrives before that time is held and takes effect "
          "then (the period starting at state_stamp + planned_delay_s); one arriving later "
          "takes effect at once; a command answering a newer state supersedes the held ones "
          "planned for its time or later; counted (timed_holds); so a law's plan is what "
          "the device does whatever the transport delay up to the planned one "
          "(docs/topic-contract.md); false: every valid command takes effect on arrival"),
    Param("tick_budget_s", 0.1, "realtime: the wall time one tick may spend catching up "
          "(reading and publishing the periods that fell due); the periods still due when "
          "it is spent are dropped: not read (a simulated device's time falls behind the "
          "wall clock), counted as skipped and as dropped_periods, reported on /diagnostics "
          "(WARN, 'degraded'); it bounds how long the node's other callbacks (lifecycle, "
          "parameters, shutdown) wait behind a tick of a plant that cannot keep up; one "
          "state is published per tick whatever the budget [s]", lo=1e-4, hi=60.0),
    Param("warn_skip_fraction", 1e-3, "warn when the fraction of skipped states (realtime) "
          "over a diagnostics period exceeds this [1]", lo=0.0, hi=1.0),
    Param("warn_latency_s", 5e-3, "warn when the loop latency p99 over a diagnostics period "
          "exceeds this [s]", lo=0.0, hi=60.0),
    Param("exit_when_done", True, "exit the process (code 0) once duration_s is reached; "
          "false: stay up, publishing nothing more"),
    # changeable until the motor start (t = 0), refused after it
    Param("min_subscribers", 1, "the start-up (t = 0) waits until this many nodes subscribe "
          "to drive_state (nodes, not subscriptions: a node with two subscriptions, or one "
          "that re-subscribed while discovery still lists the old one, counts once; one not "
          "identified by discovery yet does not count) and damper_command has a publisher "
          "[1]", lo=0, hi=100),
    Param("start_timeout_s", 60.0, "wall time to wait for those peers before starting "
          "anyway [s]", lo=0.0, hi=3600.0),
    Param("discovery_s", 1.5, "the motor is not switched on before the node is this old, so "
          "that discovery has shown a second plant or clock on the domain (then: exit 2); "
          "covers discovery with the graph's Fast DDS profile (FASTDDS_DEFAULT_PROFILES_FILE, "
          "measured by bench/bench_discovery.py); raise it without that profile "
          "[s] (wall time)", lo=0.0, hi=600.0),
]

PARAMS = [
    Param("backend", "sim", "the device: sim (mrdrive_sim's simulated plant), udp (the UDP "
          "link of a DAQ or the virtual rig) or package.module:Class; its own parameters "
          "as backend.<name>", read_only=True),
    time_mode_param("auto", ("auto", "lockstep", "realtime")),
    *COMMON_PARAMS,
]

#: read before the motor start only: refused once it is on (they would do nothing)
START_ONLY = ("min_subscribers", "start_timeout_s", "discovery_s")

#: parameters changeable while running -> where the loop keeps them
_LIVE = {"lockstep_timeout_s": ("pacer", "timeout_s"),
         "lockstep_resend_s": ("pacer", "resend_s"),
         "command_timeout_s": ("gate", "command_timeout_s"),
         "slow_command_timeout_s": ("gate", "slow_command_timeout_s"),
         "max_command_age_periods": ("gate", "max_command_age_periods"),
         "widen_age_to_periods": ("gate", "widen_age_to_periods"),
         "max_planned_delay_s": ("gate", "max_planned_delay_s"),
         "timed_commands": ("gate", "timed_commands"),
         "scale_command_timeout": ("gate", "scale_command_timeout"),
         "tick_budget_s": ("loop", "tick_budget_s"),
         "warn_skip_fraction": ("warnings", "skip_fraction"),
         "warn_latency_s": ("warnings", "latency_s")}


class DriverNode(ManagedNode):
    """One node, one job: a device behind the topic contract (module doc)."""

    NAME = "driver"
    PARAMS = PARAMS
    SIM_TIME_WHY = ("a driver stamps its states with the device's clock and, for a "
                    "simulated device, publishes /clock itself; with sim time its timers "
                    "would wait for it (leave use_sim_time false)")

    @reports_config_errors
    def __init__(self, **node_kwargs):
        super().__init__(self.NAME, **node_kwargs)
        self._created = time.monotonic()
        self.cfg = declare_all(self, self.PARAMS)
        self._backend_params = self._declare_backend_params()
        refuse_sim_time(self, self.SIM_TIME_WHY)
        refuse_after_start(self, START_ONLY, lambda: self.loop is not None and self.loop.started,
                           "the motor is on (t = 0 has passed)")
        self.backend = self.loop = self.device = self.health = None
        self.counts: dict = {}
        self._step_timers: list = []   # the loop's own timers (not rclpy's Node._timers)
        self._steady = RclClock(clock_type=ClockType.STEADY_TIME)
        self._entities: list = []
        self._sub_cmd = None
        self._active = False
        self.add_post_set_parameters_callback(self._on_params)
        if self.cfg["autostart"]:
            self.autostart()

    # -- the backend -----------------------------------------------------------
    def _declare_backend_params(self) -> dict:
        """The ``backend.*`` parameters given (read-only), without the prefix."""
        out = {}
        for name, p in sorted(self._parameter_overrides.items()):
            if name.startswith(BACKEND_PREFIX):
                value = self.declare_parameter(
                    name, p.value, ParameterDescriptor(description="a parameter of the "
                                                       "backend", read_only=True)).value
                out[name[len(BACKEND_PREFIX):]] = value
        return out

    def backend_spec(self) -> tuple[str, dict]:
        """(backend spec, its parameters)."""
        return self.cfg["backend"], self._backend_params

    @property
    def wants_realtime_scheduling(self) -> bool:
        """Whether the default SCHED_FIFO priority applies (mrdrive_common.scheduling):
        not in time mode lockstep, which has no deadline and runs flat out."""
        return self.loop is None or not self.loop.lockstep

    @property
    def k_cmd(self):
        return None if self.loop is None else self.loop.gate.k_cmd

    @property
    def failsafe(self) -> bool:
        return True if self.loop is None else self.loop.gate.failsafe

    @property
    def k_min(self):
        """The device's off-state k [N*m*s/rad] (the fail-safe; None until configured)."""
        return None if self.device is None else self.device.k_min

    @property
    def check(self):
        return None if self.loop is None else self.loop.gate

    @property
    def step(self) -> int:
        return 0 if self.loop is None else self.loop.step

    @property
    def done(self) -> bool:
        return self.loop is not None and self.loop.done

    # -- lifecycle -------------------------------------------------------------
    def activation_refused(self) -> str | None:
        return self._conflict()

    def do_deactivate(self) -> None:
        self._hold()
        self._device_off()
        self.get_logger().info(f"{self.get_name()}: deactivated, held at t = "
                               f"{self._t_text()} s")

    def release(self) -> None:  # cleanup, shutdown, error
        self._release()
        self.get_logger().info(f"{self.get_name()}: released")

    def do_configure(self) -> None:
        p = self.cfg
        spec, params = self.backend_spec()
        try:
            self.backend = make_backend(spec, params)
            info = self.backend.start()
            check_info(info)
        except (DeviceError, ValueError) as exc:
            self._stop_backend()
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(str(exc)) from None
        self.device = info
        mode = p["time_mode"]
        if mode == "auto":
            mode = "lockstep" if info.simulated else "realtime"
        if mode == "lockstep" and not info.simulated:
            self._stop_backend()
            raise ConfigError("parameter 'time_mode': lockstep needs a simulated device; "
                              f"backend {spec!r} is a real one (use realtime)")
        self.counts = {}
        gate = CommandGate(names=info.damper_names, k_min=info.k_min, k_max=info.k_max,
                           period_s=info.period_s, command_timeout_s=p["command_timeout_s"],
                           slow_command_timeout_s=p["slow_command_timeout_s"],
                           max_command_age_periods=p["max_command_age_periods"],
                           widen_age_to_periods=p["widen_age_to_periods"],
                           max_planned_delay_s=p["max_planned_delay_s"],
                           timed_commands=p["timed_commands"],
                           scale_command_timeout=p["scale_command_timeout"],
                           counts=self.counts, warn=self.get_logger().warning,
                           info=self.get_logger().info)
        self.loop = DeviceLoop(
            backend=self.backend, info=info, gate=gate, lockstep=mode == "lockstep",
            command_every=p["command_every"], catch_up_states=p["catch_up_states"],
            tick_budget_s=p["tick_budget_s"],
            lockstep_timeout_s=p["lockstep_timeout_s"], lockstep_resend_s=p["lockstep_resend_s"],
            duration_s=p["duration_s"], publish=self._publish, resend=self._send_again,
            on_done=self._on_done, log_info=self.get_logger().info,
            log_warn=self.get_logger().warning, name=self.get_name(),
            log_statistics=lambda what, st: log_statistics(self, what, st))
        self.loop.warnings.skip_fraction = p["warn_skip_fraction"]
        self.loop.warnings.latency_s = p["warn_latency_s"]
        self._last_state = None   # (serialised DriveState, stamp [ns]) published last
        self._wire = StateWire(frame_id=info.rig_name)
        self._angles = JointAngles()
        self.pub_state = self.create_lifecycle_publisher(DriveState, contract.DRIVE_STATE,
                                                         contract.STATE_QOS)
        self.pub_joint = (self.create_lifecycle_publisher(JointState, contract.JOINT_STATES,
                                                          contract.JOINT_STATE_QOS)
                          if p["publish_joint_states"] else None)
        self.pub_clock = (self.create_lifecycle_publisher(Clock, contract.CLOCK,
                                                          contract.CLOCK_QOS)
                          if info.simulated else None)
        self._sub_cmd = self.create_subscription(DamperCommand, contract.DAMPER_COMMAND,
                                                 self.on_command, contract.COMMAND_QOS)
        self._entities = [e for e in (self.pub_state, self.pub_joint, self.pub_clock)
                          if e is not None]
        describe = getattr(self.backend, "describe", None)
        what = describe() if callable(describe) else f"backend {spec!r}"
        self.get_logger().info(
            f"{self.get_name()}: rig '{info.rig_name}', {what}, {mode}, state/control period "
            f"{info.period_s * 1e3:g} ms ({1.0 / info.period_s:g} Hz), duration "
            f"{p['duration_s'] or 'unbounded'} s, fail-safe k = {info.k_min.tolist()} N*m*s/rad")
        self._wait_since = time.monotonic()
        self._peers_seen = None
        self.health = HealthReporter(self, self._health, hardware_id=info.rig_name,
                                     period_s=p["diagnostics_period_s"], task=HEALTH_TASK)

    def _on_params(self, changes) -> None:
        """After an accepted change: into the gate, the pacer, the thresholds."""
        if self.loop is None:
            return
        for c in changes:
            where = _LIVE.get(c.name)
            if where is not None:
                target = {"pacer": self.loop.pacer, "gate": self.loop.gate,
                          "warnings": self.loop.warnings, "loop": self.loop}[where[0]]
                setattr(target, where[1], c.value if isinstance(c.value, bool) else float(c.value))

    def do_activate(self) -> None:
        self._active = True
        if not self.loop.started:
            self._wait_since = time.monotonic()
            self._peers_seen = None
            self._start_timer = self._timer(0.02, self._try_start)
            return
        # resume where deactivate held it
        self.get_logger().info(f"{self.get_name()}: activated again, resuming at t = "
                               f"{self._t_text()} s")
        self._start_stepping(resume=True)

    def _timer(self, period: float, callback):
        # the steady clock, the clock of the realtime grid (time.monotonic):
        # the node's default (system time) is slewed against it, and a timer
        # whose phase drifts across the grid's due times skips states
        t = self.create_timer(period, self._guarded(callback), clock=self._steady)
        self._step_timers.append(t)
        return t

    def _guarded(self, callback):
        def run():
            try:
                callback()
            except DeviceError as exc:
                self._device_failed(exc)
        return run

    def _hold(self) -> None:
        self._active = False
        for t in self._step_timers:
            t.cancel()
            self.destroy_timer(t)
        self._step_timers = []

    def _device_off(self) -> None:
        """The actuators to their off state (a second fault is only logged)."""
        if self.backend is None:
            return
        try:
            self.backend.fail_safe()
        except Exception as exc:  # the link is gone: the device's watchdog acts
            self.get_logger().error(f"{self.get_name()}: fail-safe not confirmed: {exc}")

    def _stop_backend(self) -> None:
        if self.backend is not None:
            try:
                self.backend.stop()
            finally:
                self.backend = None

    def _device_failed(self, exc: DeviceError) -> None:
        """A device fault while running: off state, one line, end of the run."""
        self._hold()
        self._device_off()
        self.get_logger().error(f"{self.get_name()}: device error: {exc}; dampers to their "
                                "off state, run ended")
        if self.cfg["autostart"]:
            self.exit_code = 1  # run_node ends the process with it
        else:
            self.trigger_deactivate()

    def _release(self) -> None:
        self._hold()
        if self.health is not None:
            self.health.destroy()
            self.health = None
        for pub in self._entities:
            self.destroy_lifecycle_publisher(pub)
        self._entities = []
        if self._sub_cmd is not None:
            self.destroy_subscription(self._sub_cmd)
            self._sub_cmd = None
        self._device_off()
        self._stop_backend()
        self.loop = None

    def _t_text(self) -> str:
        return "-" if self.loop is None else f"{self.loop.t:.4f}"

    def _conflict(self) -> str | None:
        """Why this driver must not run on its domain (another node of its
        name, another publisher of /clock), or None.  A clock publisher whose
        node is not identified yet counts once the node is ``discovery_s`` old."""
        return duplicate_clock_source(
            self, contract.CLOCK if self.pub_clock is None else self.pub_clock.topic_name,
            unknown_too=time.monotonic() - self._created >= self.cfg["discovery_s"])

    def _refuse_to_run(self, why: str) -> None:
        """A second clock: stop stepping; exit 2 (autostart) or back to inactive."""
        self._hold()
        self.get_logger().error(f"{self.get_name()}: refusing to start: {why}")
        if self.cfg["autostart"]:  # ros2 run: exit code 2
            exc = ConfigError(f"refusing to start: {why}")
            exc.logged = True
            raise exc
        self.trigger_deactivate()  # managed: back to inactive

    def subscribing_nodes(self) -> int:
        """The nodes subscribing to drive_state (``min_subscribers`` counts these)."""
        return subscribing_nodes(self.get_subscriptions_info_by_topic(contract.DRIVE_STATE))

    def _try_start(self) -> None:
        """Switch the motor on (t = 0) once the loop's peers are discovered
        and no other clock (a second plant) is on the domain."""
        settled = time.monotonic() - self._created >= self.cfg["discovery_s"]
        why = self._conflict()
        if why is not None:
            self._refuse_to_run(why)
            return
        now = time.monotonic()
        ready = (self.subscribing_nodes() >= self.cfg["min_subscribers"]
                 and (self.cfg["min_subscribers"] == 0
                      or self.count_publishers(contract.DAMPER_COMMAND) >= 1))
        if ready and self._peers_seen is None:
            self._peers_seen = now   # their settling runs within the discovery window
        if not settled:
            return  # the graph is not known well enough yet to rule out a second clock
        waited = now - self._wait_since
        if not ((ready and now - self._peers_seen > 0.3) or waited > self.cfg["start_timeout_s"]):
            return
        if not ready:
            self.get_logger().warning(f"starting without peers after {waited:.1f} s")
        self._start_timer.cancel()
        self.get_logger().info(f"{self.get_name()}: motor on (t = 0)")
        self._start_stepping(resume=False)

    def _start_stepping(self, resume: bool) -> None:
        loop = self.loop
        if not resume:
            loop.motor_on()
        if loop.done:
            return
        loop.resume()
        if loop.lockstep:
            self._timer(0.01, loop.watchdog)
            if resume and loop.pacer.pending_ns is not None:
                self._send_again()  # the answer may have come while held
        else:
            # device time resumes from the current step, not from the held
            # interval; the grid of due times is laid when the timer starts
            # (loop.resume), so that a tick fires just after its state is due
            # and a late wake-up of up to one period skips nothing
            self._timer(self.device.period_s, self._realtime_tick)

    def _realtime_tick(self) -> None:
        """One realtime tick of the loop (looked up when the timer is made,
        so that a test can watch the ticks)."""
        self.loop.realtime_tick()

    # -- commands and states -------------------------------------------------------
    def on_command(self, msg: DamperCommand) -> None:
        if self.loop is None:
            return
        try:
            self.loop.on_command(names=msg.damper_names, k=msg.k, mode=msg.mode,
                                 state_ns=time_ns(msg.state_stamp), active=self._active,
                                 planned_delay_s=msg.planned_delay_s)
        except DeviceError as exc:
            self._device_failed(exc)

    def _publish(self, sample, step: int) -> int:
        """Publish one state (and its mirror, and /clock for a simulated
        device); return its stamp [ns].  The DriveState goes as the bytes of
        its serialised message (``StateWire``: the same message as
        ``state_message`` gives, without building it)."""
        data, ns = self._wire.pack(sample)
        if self.pub_clock is not None and step % self.cfg["clock_every"] == 0:
            self.pub_clock.publish(Clock(clock=stamp_msg(ns)))
        self.pub_state.publish(data)
        self._last_state = (data, ns)
        if self.pub_joint is not None:
            wire = self._wire   # the angles integrate every state
            angles = self._angles.update_speeds(
                ns, wire.values("sensor_speeds") + ring_speeds_of(
                    wire.values("ring_speeds"), len(wire.names("damper_names"))),
                len(wire.names("segment_names")))
            if step % self.cfg["joint_states_every"] == 0:
                self.pub_joint.publish(joint_state_mirror(wire.view(), angles))
        return ns

    def _send_again(self) -> None:
        """The pending state once more (consumers drop a stamp they have
        already seen; the estimator answers it with its previous spectrum)."""
        if self._last_state is None:
            return
        data, ns = self._last_state
        if self.pub_clock is not None:
            self.pub_clock.publish(Clock(clock=stamp_msg(ns)))
        self.pub_state.publish(data)

    def _on_done(self) -> None:
        if self.cfg["exit_when_done"]:
            self._timer(0.2, self._finish)

    def _finish(self) -> None:
        self.exit_code = 0  # run_node ends the process with it

    # -- health --------------------------------------------------------------------
    def statistics(self) -> dict:
        """The run's figures so far (SI units), see DeviceLoop.statistics."""
        return {} if self.loop is None else self.loop.statistics()

    def close(self) -> None:
        """On every stop (run_node): the statistics, unless already logged
        when the duration was reached."""
        if self.loop is not None and not self.loop.stats_logged:
            self.loop.log_statistics(getattr(self, "stop_reason", "stopped"))

    def _health(self) -> tuple[int, str, dict]:
        if self.loop is None:
            return OK, "not configured", {}
        level, message, values = self.loop.health(self._active)
        counts = getattr(self.backend, "counts", None)   # a backend's own counters
        if callable(counts):                             # (the udp link's frames)
            values.update({f"device {k}": v for k, v in counts().items()})
        return {"ok": OK, "warn": WARN, "error": ERROR}[level], message, values


def main(args=None):
    exit_process(run_node(DriverNode, args))
