"""`ros2 run mrdrive_sim plant`: the simulated rig.

Runs the ROS-free plant core (:class:`mrdrive_core.plant.plant.Plant`) and
translates it to the topic contract (docs/topic-contract.md): publishes
``drive_state`` (mrdrive_msgs/DriveState), ``joint_states``
(sensor_msgs/JointState mirror) and ``/clock`` (the plant is the clock);
subscribes ``damper_command`` (mrdrive_msgs/DamperCommand).

Time modes
----------
lockstep : the plant advances one control period only when the command
    answering the last published state has arrived (or after
    ``lockstep_timeout_s`` of wall time, which it reports and counts).
    Deterministic: the same inputs give bit-identical commands.
realtime : the plant is paced to the wall clock, as the rig is.
"""
from __future__ import annotations

import sys
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from mrdrive_common import contract
from mrdrive_common.diagnostics import OK, WARN, HealthReporter, log_statistics
from mrdrive_common.graph_checks import duplicate_clock_source
from mrdrive_common.joint_states import joint_state_mirror  # noqa: F401 (public here too)
from mrdrive_common.managed import AUTOSTART, SUCCESS, ManagedNode
from mrdrive_common.messages import state_message, time_ns
from mrdrive_common.params import Param, declare_all, load_rig_param, refuse_sim_time
from mrdrive_common.config_errors import ConfigError, reports_config_errors
from mrdrive_common.node_main import run_node
from mrdrive_msgs.msg import DamperCommand, DriveState
from rclpy.clock import Clock as RclClock, ClockType
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

PARAMS = [
    # read at configure (start-up) only: read-only, `ros2 param set` is refused
    Param("rig", "nominal", "rig file: name of an installed rig (nominal, reverse) or a path",
          read_only=True),
    Param("model", "hybrid", "structural model: hybrid (the paper's hybrid model in modal "
          "coordinates, eq. 8) or fem (the rod finite-element model, eq. 5)",
          choices=("hybrid", "fem"), read_only=True),
    Param("n_modes", 0, "number of modes incl. the rigid-body mode (0 = the model's default) [1]",
          lo=0, hi=64, read_only=True),
    Param("n_elements", 74, "FEM element count [1]", lo=2, hi=2000, read_only=True),
    Param("time_mode", "lockstep", "lockstep (deterministic) or realtime (wall-clock paced)",
          choices=("lockstep", "realtime"), read_only=True),
    Param("control_period_s", contract.DEFAULT_CONTROL_PERIOD_S,
          "control period = state publishing period [s] (default 1e-3 = 1 kHz)",
          lo=1e-4, hi=0.1, read_only=True),
    Param("duration_s", 0.0, "simulated time after which the plant stops and exits 0 [s] "
          "(0 = run until stopped)", lo=0.0, hi=1e6, read_only=True),
    Param("publish_joint_states", True, "also publish the sensor_msgs/JointState mirror",
          read_only=True),
    Param("joint_states_every", 1, "publish the JointState mirror with every N-th state only "
          "(1 = every state) [1]", lo=1, hi=100_000, read_only=True),
    Param("clock_every", 1, "publish /clock with every N-th state only (1 = every state; "
          "the nodes on sim time then see time advance in steps of N periods) [1]",
          lo=1, hi=100_000, read_only=True),
    Param("catch_up_states", 20, "realtime: after a stall the plant publishes each state "
          "that fell due meanwhile, up to this many (the newest; older ones are skipped and "
          "counted), as a rig's driver delivers the samples it buffered; 1: only the newest "
          "[1]", lo=1, hi=10000, read_only=True),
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
    Param("max_command_age_periods", 5.0, "a command answering a state older than this many "
          "control periods (plant time) is ignored and counted as stale, so that a resumed "
          "controller cannot replay a backlog [1]", lo=0.0, hi=1e6),
    Param("warn_skip_fraction", 1e-3, "warn when the fraction of skipped states (realtime) "
          "over a diagnostics period exceeds this [1]", lo=0.0, hi=1.0),
    Param("warn_latency_s", 5e-3, "warn when the loop latency p99 over a diagnostics period "
          "exceeds this [s]", lo=0.0, hi=60.0),
    Param("exit_when_done", True, "exit the process (code 0) once duration_s is reached; "
          "false: stay up, publishing nothing more"),
    Param("min_subscribers", 1, "the start-up (t = 0) waits until drive_state has this many "
          "subscribers and damper_command a publisher [1]", lo=0, hi=100),
    Param("start_timeout_s", 60.0, "wall time to wait for those peers before starting "
          "anyway [s]", lo=0.0, hi=3600.0),
    Param("discovery_s", 1.5, "the motor is not switched on before the node is this old, so "
          "that discovery has shown a second plant or clock on the domain (then: exit 2); "
          "covers discovery with the graph's Fast DDS profile (FASTDDS_DEFAULT_PROFILES_FILE, "
          "measured by bench/bench_discovery.py); raise it without that profile "
          "[s] (wall time)", lo=0.0, hi=600.0),
]

@dataclass
class CommandCheck:
    """Validates DamperCommand values against the device (pure, no ROS)."""

    names: tuple[str, ...]
    k_max: np.ndarray
    rejected: dict = field(default_factory=dict)

    def why_invalid(self, names, k) -> str | None:
        """Reason a command is invalid, or None.  Valid: one finite k_j per
        damper with 0 <= k_j <= k_max (k = 0 is the uncontrolled rig)."""
        k = list(k)
        if len(k) != len(self.names):
            return f"wrong number of dampers ({len(k)} values, the rig has {len(self.names)})"
        if names and tuple(names) != self.names:
            return f"damper names {list(names)} do not match the rig's {list(self.names)}"
        arr = np.asarray(k, dtype=float)
        if not np.all(np.isfinite(arr)):
            return "non-finite k (NaN or inf)"
        if np.any(arr < 0.0):
            return "negative k"
        if np.any(arr > self.k_max):
            return f"k above the device maximum {self.k_max.tolist()} N*m*s/rad"
        return None


class PlantNode(ManagedNode):
    """One node, one job: the plant core behind the topic contract.

    A managed (lifecycle) node: configure = load the rig, build and compile
    the plant, create the publishers and the command subscription;
    activate = wait for the peers, then step and publish (resumes where it
    was held); deactivate = hold (no stepping, nothing published, commands
    ignored; plant time stands still); cleanup = release all of it.  With
    ``autostart`` (default) it is configured and activated at once.
    """

    @reports_config_errors
    def __init__(self, **node_kwargs):
        super().__init__("plant", **node_kwargs)
        self._created = time.monotonic()
        self.cfg = declare_all(self, PARAMS)
        refuse_sim_time(self, "the plant publishes /clock, it is the clock; with sim time "
                        "its timers would wait for itself (leave use_sim_time false)")
        self.plant = None
        # the plant's own timers (not rclpy's Node._timers, which lists every
        # timer of the node and from which destroy_timer removes)
        self._step_timers: list = []
        self._steady = RclClock(clock_type=ClockType.STEADY_TIME)
        self._entities: list = []
        self._active = False
        self._started = False
        if self.cfg["autostart"]:
            self.autostart()

    # -- lifecycle ---------------------------------------------------------
    def on_configure(self, state):
        return self.run_transition("configure", self._configure)

    def on_activate(self, state):
        why = self._conflict()
        if why is not None:
            return self.refuse("activate", why)
        result = self.run_transition("activate", self._activate)
        return super().on_activate(state) if result == SUCCESS else result

    def on_deactivate(self, state):
        self._hold()
        self.get_logger().info(f"plant: deactivated, held at t = {self._t_text()} s")
        return super().on_deactivate(state)

    def release(self) -> None:  # cleanup, shutdown, error
        self._release()
        self.get_logger().info("plant: released")

    def _configure(self) -> None:
        p = self.cfg
        from mrdrive_core.plant import plant as plant_core

        self.rig = load_rig_param(p["rig"])
        rig_path = self.rig.source
        self.plant = plant_core.Plant(self.rig, model=p["model"], n_modes=p["n_modes"] or None,
                                      n_elements=p["n_elements"])
        self.dt = float(p["control_period_s"])
        # compile the kernels now, not at the first real-time step
        self.plant.warm_up()
        self.lockstep = p["time_mode"] == "lockstep"
        names = tuple(d.name for d in self.rig.dampers)
        self.k_min = np.array([d.k_min for d in self.rig.dampers], dtype=float)
        self.check = CommandCheck(names, np.array([d.k_max for d in self.rig.dampers], float))
        self.k_cmd = self.k_min.copy()         # fail-safe until the first valid command
        self.last_valid_t = 0.0
        self.failsafe = True
        self.counts = {"valid": 0, "rejected": 0, "stale": 0, "lockstep_timeouts": 0,
                       "resends": 0, "overruns": 0, "late_states": 0,
                       "ignored_inactive": 0, "published": 0,
                       "failsafe_trips": 0}
        self.command_every = int(p["command_every"])
        self.catch_up = int(p["catch_up_states"])
        self.joint_every = int(p["joint_states_every"])
        self.clock_every = int(p["clock_every"])
        self._logged_causes: set[str] = set()
        self.step = 0
        self.n_steps = (int(round(p["duration_s"] / self.dt)) if p["duration_s"] > 0 else None)
        self.done = False
        self._started = False

        self.pub_state = self.create_lifecycle_publisher(DriveState, contract.DRIVE_STATE,
                                                         contract.STATE_QOS)
        self.pub_joint = (self.create_lifecycle_publisher(JointState, contract.JOINT_STATES,
                                                          contract.JOINT_STATE_QOS)
                          if p["publish_joint_states"] else None)
        self.pub_clock = self.create_lifecycle_publisher(Clock, contract.CLOCK,
                                                         contract.CLOCK_QOS)
        self._sub_cmd = self.create_subscription(DamperCommand, contract.DAMPER_COMMAND,
                                                 self.on_command, contract.COMMAND_QOS)
        self._entities = [p_ for p_ in (self.pub_state, self.pub_joint, self.pub_clock)
                          if p_ is not None]
        self.get_logger().info(
            f"plant: rig '{self.rig.name}' ({rig_path}), model {p['model']} "
            f"(n={self.plant.line.n}), {p['time_mode']}, state/control period "
            f"{self.dt * 1e3:g} ms ({1.0 / self.dt:g} Hz), duration "
            f"{p['duration_s'] or 'unbounded'} s, fail-safe k = {self.k_min.tolist()} N*m*s/rad")
        self._wait_since = time.monotonic()
        self._pending_ns = None
        self._resent = None
        self._published: dict[int, float] = {}   # state stamp [ns] -> wall time published
        # state -> answering command [s], the most recent 100 000 (bounded memory)
        self.latencies: deque[float] = deque(maxlen=100_000)
        # realtime: lateness of each tick and its own wall time [s], to tell
        # a late wake-up (scheduling) from a slow tick (work) when states skip
        self.tick_late: deque[float] = deque(maxlen=100_000)
        self.tick_cost: deque[float] = deque(maxlen=100_000)
        self.late_ticks: deque[tuple] = deque(maxlen=20)  # the last 20 skipping ticks
        self._peers_seen = None
        self._stats_logged = False
        self._period = _PeriodFigures(time.monotonic(), 0.0, dict(self.counts))
        self._warned_at = -1e9
        self.health = HealthReporter(self, self._health, hardware_id=self.rig.name,
                                     period_s=p["diagnostics_period_s"])

    def _activate(self) -> None:
        self._active = True
        if not self._started:
            self._wait_since = time.monotonic()
            self._peers_seen = None
            self._start_timer = self._timer(0.02, self._try_start)
            return
        # resume where deactivate held it
        self.get_logger().info(f"plant: activated again, resuming at t = {self._t_text()} s")
        self._start_stepping(resume=True)

    def _timer(self, period: float, callback):
        # the steady clock, the clock of the realtime grid (time.monotonic):
        # the node's default (system time) is slewed against it, and a timer
        # whose phase drifts across the grid's due times skips states
        t = self.create_timer(period, callback, clock=self._steady)
        self._step_timers.append(t)
        return t

    def _hold(self) -> None:
        self._active = False
        for t in self._step_timers:
            t.cancel()
            self.destroy_timer(t)
        self._step_timers = []

    def _release(self) -> None:
        self._hold()
        if getattr(self, "health", None) is not None:
            self.health.destroy()
            self.health = None
        for pub in self._entities:
            self.destroy_lifecycle_publisher(pub)
        self._entities = []
        if getattr(self, "_sub_cmd", None) is not None:
            self.destroy_subscription(self._sub_cmd)
            self._sub_cmd = None
        self.plant = None
        self._started = False

    def _t_text(self) -> str:
        return "-" if self.plant is None else f"{self.plant.t:.4f}"

    def _conflict(self) -> str | None:
        """Why this plant must not be the clock of its domain (another node of
        its name, another publisher of its /clock), or None.  A clock publisher
        whose node is not identified yet counts once the plant is
        ``discovery_s`` old."""
        return duplicate_clock_source(
            self, self.pub_clock.topic_name,
            unknown_too=time.monotonic() - self._created >= self.cfg["discovery_s"])

    def _refuse_to_run(self, why: str) -> None:
        """A second clock: stop stepping; exit 2 (autostart) or back to inactive."""
        self._hold()
        self.get_logger().error(f"plant: refusing to start: {why}")
        if self.cfg["autostart"]:  # ros2 run: exit code 2
            exc = ConfigError(f"refusing to start: {why}")
            exc.logged = True
            raise exc
        self.trigger_deactivate()  # managed: back to inactive

    def _try_start(self) -> None:
        """Switch the motor on (t = 0) once the loop's peers are discovered
        and no other clock (a second plant) is on the domain."""
        settled = time.monotonic() - self._created >= self.cfg["discovery_s"]
        why = self._conflict()
        if why is not None:
            self._refuse_to_run(why)
            return
        now = time.monotonic()
        ready = (self.count_subscribers(contract.DRIVE_STATE) >= self.cfg["min_subscribers"]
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
        self._started = True
        self._t_on = time.monotonic()
        self._cpu_on = time.process_time()
        self.get_logger().info("plant: motor on (t = 0)")
        self._start_stepping(resume=False)

    def _start_stepping(self, resume: bool) -> None:
        if self.done:
            return
        if self.lockstep:
            self._timer(0.01, self._lockstep_watchdog)
            if resume and self._pending_ns is not None:
                self._send_again()  # the answer may have come while held
            elif not resume:
                self._publish()
        else:
            if not resume:
                self._publish()
            # plant time resumes from the current step, not from the held
            # interval; the grid of due times is laid when the timer starts,
            # so that a tick fires just after its state is due and a late
            # wake-up of up to one period skips nothing (laid before the
            # first publish, the grid ran that publish's duration ahead of
            # the timer: ticks came ~1 ms late, and any jitter skipped)
            self._wall0 = time.monotonic() - self.step * self.dt
            self._timer(self.dt, self._realtime_tick)

    # -- commands ----------------------------------------------------------
    def _log_once(self, cause: str, text: str) -> None:
        if cause not in self._logged_causes:
            self._logged_causes.add(cause)
            self.get_logger().warning(text)

    def on_command(self, msg: DamperCommand) -> None:
        if not self._active:
            self.counts["ignored_inactive"] += 1
            return
        answered = time_ns(msg.state_stamp)
        why = self.check.why_invalid(msg.damper_names, msg.k)
        if why is None and self._is_stale(answered):
            self.counts["stale"] += 1
            self._published.pop(answered, None)
            self._log_once("stale", f"ignored a stale DamperCommand answering t = "
                           f"{answered * 1e-9:.4f} s at t = {self.plant.t:.4f} s (older than "
                           f"max_command_age_periods = {self.cfg['max_command_age_periods']}; "
                           "counted, logged once)")
            return
        if why is not None:
            self.counts["rejected"] += 1
            self._log_once(why.split(" (")[0], f"rejected DamperCommand: {why}; "
                           f"keeping k = {self._k_text()} (rejected so far: "
                           f"{self.counts['rejected']})")
        else:
            # mode "off" is the paper's uncontrolled rig: k = 0, rings decoupled
            self.k_cmd = (None if msg.mode == DamperCommand.MODE_OFF
                          else np.asarray(msg.k, dtype=float))
            self.last_valid_t = self.plant.t
            self.counts["valid"] += 1
            if self.failsafe and self.counts["valid"] > 1:
                self.get_logger().info("valid commands again: fail-safe released")
            self.failsafe = False
        sent = self._published.pop(answered, None)
        if sent is not None:
            lat = time.monotonic() - sent
            self.latencies.append(lat)
            self._period.latencies.append(lat)
        if self.lockstep and self._pending_ns is not None and answered == self._pending_ns:
            self._advance()

    def _is_stale(self, state_ns: int) -> bool:
        """A command answering the state of ``state_ns`` is stale: that state
        is more than ``max_command_age_periods`` control periods (plant
        time) older than the plant now."""
        age = self.plant.t - state_ns * 1e-9
        return age > self.cfg["max_command_age_periods"] * self.dt + 1e-9

    def _k_in_effect(self) -> np.ndarray | None:
        """The k to integrate with: the last valid command (None = off, k = 0),
        or the fail-safe off-state k_min."""
        if not self.failsafe and self.plant.t - self.last_valid_t > self.cfg["command_timeout_s"]:
            self.failsafe = True
            self.counts["failsafe_trips"] += 1
            self.get_logger().warning(
                f"no valid DamperCommand for {self.plant.t - self.last_valid_t:.3f} s "
                f"(> command_timeout_s): dampers to fail-safe k = {self.k_min.tolist()}")
        return self.k_min if self.failsafe else self.k_cmd

    def _k_text(self) -> str:
        return "off (0)" if self.k_cmd is None else str(self.k_cmd.tolist())

    # -- stepping ----------------------------------------------------------
    def _advance(self) -> None:
        """Lockstep: one control period, then the next state; the states that
        need no answer (command_every > 1) follow at once, k held."""
        self._pending_ns = None
        while not self.done:
            self.plant.advance(self.dt, self._k_in_effect())
            self.step += 1
            self._publish()
            if self._pending_ns is not None:
                return

    def _lockstep_watchdog(self) -> None:
        if self._pending_ns is None or self.done:
            return
        waited = time.monotonic() - self._wait_since
        if waited > self.cfg["lockstep_resend_s"] and self._resent != self._pending_ns:
            self._resent = self._pending_ns
            self.counts["resends"] += 1
            self._log_once("resend", f"lockstep: no answer after {waited:.2f} s at t = "
                           f"{self.plant.t:.4f} s; state published again (counted)")
            self._send_again()
        if waited > self.cfg["lockstep_timeout_s"]:
            self.counts["lockstep_timeouts"] += 1
            self._log_once("lockstep_timeout", f"lockstep: no answering command within "
                           f"{self.cfg['lockstep_timeout_s']} s at t = {self.plant.t:.4f} s; "
                           "advancing anyway (counted, reported at exit)")
            self._advance()

    def _send_again(self) -> None:
        """The pending state once more (consumers drop a stamp they have
        already seen; the estimator answers it with its previous spectrum)."""
        self.pub_clock.publish(Clock(clock=self._last_state.header.stamp))
        self.pub_state.publish(self._last_state)

    def _realtime_tick(self) -> None:
        """Keep plant time with the wall clock: integrate every control period
        that is due (k held) and publish its state.  After a stall (the
        process or the machine held up for more than a period) the states
        that fell due meanwhile are published one after the other, up to
        ``catch_up_states`` of the newest (counted as late states); older
        ones are skipped (counted as overruns), never time: the plant stays
        paced like the rig."""
        if self.done:
            return
        now = time.monotonic()
        due = int((now - self._wall0) / self.dt + 1e-9) - self.step
        if due <= 0:
            return
        # how late this tick runs after the state it publishes was due [s]
        late = now - self._wall0 - (self.step + 1) * self.dt
        self.tick_late.append(late)
        if late > self.dt:  # a stall: states fell due meanwhile; when (plant time [s]), how late [s]
            self.late_ticks.append((round(self.plant.t, 4), round(late, 6)))
        if self.n_steps is not None:
            due = min(due, self.n_steps - self.step)
        n_pub = min(due, self.catch_up)
        k = self._k_in_effect()
        if due > 1 and not self.failsafe:
            # the controller could not answer states that were not published
            # yet: the plant's own stall does not count towards command_timeout_s
            self.last_valid_t += (due - 1) * self.dt
        if due > n_pub:       # too far behind: the oldest states are not published
            self.counts["overruns"] += due - n_pub
            self.plant.advance((due - n_pub) * self.dt, k)
            self.step += due - n_pub
        self.counts["late_states"] += n_pub - 1
        for _ in range(n_pub):  # the same integration as one advance of n_pub periods
            self.plant.advance(self.dt, k)
            self.step += 1
            self._publish()
        self.tick_cost.append(time.monotonic() - now)

    def _publish(self) -> None:
        s = self.plant.sample()
        msg = state_message(s, frame_id=self.rig.name)
        stamp = msg.header.stamp
        if self.step % self.clock_every == 0:
            self.pub_clock.publish(Clock(clock=stamp))
        self.pub_state.publish(msg)
        self.counts["published"] += 1
        self._last_state = msg
        if self.pub_joint is not None and self.step % self.joint_every == 0:
            self.pub_joint.publish(joint_state_mirror(msg))
        stamp_ns = time_ns(stamp)
        # lockstep waits for the answer to every command_every-th state only
        self._pending_ns = stamp_ns if self.step % self.command_every == 0 else None
        self._wait_since = time.monotonic()
        self._published[stamp_ns] = self._wait_since
        if len(self._published) > 1000:  # unanswered states are forgotten
            self._published.pop(next(iter(self._published)))
        tenth = max(1, self.n_steps // 10) if self.n_steps else 0
        if self.n_steps is not None and 0 < self.step < self.n_steps and \
                self.step // tenth != getattr(self, "_last_tenth", -1):
            self._last_tenth = self.step // tenth
            self.get_logger().info(f"progress {100 * self.step // self.n_steps} % "
                                   f"(t = {s.t:.3f} s)")
        if self.n_steps is not None and self.step >= self.n_steps:
            self.done = True
            self._pending_ns = None
            self._wall_done = time.monotonic()
            self._cpu_done = time.process_time()
            self.get_logger().info(f"plant: reached duration {self.cfg['duration_s']} s after "
                                   f"{self.step} steps")
            self._log_statistics("duration reached")
            if self.cfg["exit_when_done"]:
                self._timer(0.2, self._finish)

    def _finish(self) -> None:
        self.exit_code = 0  # run_node ends the process with it

    # -- health --------------------------------------------------------------
    def statistics(self) -> dict:
        """The run's figures so far (SI units): counts, loop latency p50/p99
        [s] (state published -> answering command received), skipped
        fraction, real-time factor (plant s per wall s since motor on)."""
        lat = np.asarray(self.latencies)
        wall = ((getattr(self, "_wall_done", None) or time.monotonic()) - self._t_on
                if self._started else 0.0)
        c = self.counts
        cpu = ((getattr(self, "_cpu_done", None) or time.process_time()) - self._cpu_on
               if self._started else 0.0)
        return {**c, "cpu_s": cpu, "cpu_per_state_s": cpu / max(1, c["published"]), "t_s": self.plant.t if self.plant is not None else 0.0,
                "steps": self.step, "wall_s": wall,
                "latency_p50_s": float(np.percentile(lat, 50)) if lat.size else None,
                "latency_p99_s": float(np.percentile(lat, 99)) if lat.size else None,
                "latency_n": int(lat.size),
                "skipped_fraction": c["overruns"] / max(1, c["overruns"] + c["published"]),
                "speed": (self.plant.t / wall) if wall > 0 and self.plant is not None else None,
                **{f"tick_{name}_{q}_s": (float(np.percentile(v, int(q[1:]))) if len(v) else None)
                   for name, v in (("late", self.tick_late), ("cost", self.tick_cost))
                   for q in ("p50", "p99", "p100")},
                "late_ticks_last": list(self.late_ticks),
                "command_every": self.command_every, "time_mode": self.cfg["time_mode"],
                "period_s": self.dt}

    def _log_statistics(self, why: str) -> None:
        self._stats_logged = True
        log_statistics(self, f"plant ({why})", self.statistics())

    def close(self) -> None:
        """On every stop (run_node): the statistics, unless already logged
        when the duration was reached."""
        if self.plant is not None and not self._stats_logged:
            self._log_statistics(getattr(self, "stop_reason", "stopped"))

    def _health(self) -> tuple[int, str, dict]:
        """The /diagnostics figures of the last period; warns (at most once
        per 10 s) when the skip rate or the latency crosses its threshold."""
        if self.plant is None:
            return OK, "not configured", {}
        now, t = time.monotonic(), self.plant.t
        per, self._period = self._period, _PeriodFigures(now, t, dict(self.counts))
        d = {k: self.counts[k] - per.counts[k] for k in self.counts}
        lat = np.asarray(per.latencies)
        p50 = float(np.percentile(lat, 50)) if lat.size else float("nan")
        p99 = float(np.percentile(lat, 99)) if lat.size else float("nan")
        skipped = d["overruns"] / max(1, d["overruns"] + d["published"])
        rtf = (t - per.t) / (now - per.wall) if now > per.wall else float("nan")
        values = {"plant time [s]": t, "states published": d["published"],
                  "skipped states": d["overruns"], "skipped fraction [1]": skipped,
                  "skipped states total": self.counts["overruns"],
                  "late states (published after a stall)": d["late_states"],
                  "late states total": self.counts["late_states"],
                  "loop latency p50 [s]": p50, "loop latency p99 [s]": p99,
                  "answered states": int(lat.size),
                  "fail-safe trips total": self.counts["failsafe_trips"],
                  "fail-safe active": bool(self.failsafe and self._started),
                  "rejected commands (invalid) total": self.counts["rejected"],
                  "rejected commands (stale) total": self.counts["stale"],
                  "valid commands": d["valid"], "real-time factor [1]": rtf,
                  "lockstep timeouts total": self.counts["lockstep_timeouts"],
                  "time mode": self.cfg["time_mode"], "active": self._active}
        problems = []
        if skipped > self.cfg["warn_skip_fraction"]:
            problems.append(f"{100 * skipped:.2f} % of the states skipped")
        if lat.size and p99 > self.cfg["warn_latency_s"]:
            problems.append(f"loop latency p99 {p99 * 1e3:.2f} ms")
        if d["failsafe_trips"]:
            problems.append(f"fail-safe tripped {d['failsafe_trips']} time(s)")
        if problems and now - self._warned_at >= 10.0:
            self._warned_at = now
            self.get_logger().warning("plant health: " + "; ".join(problems) + " in the last "
                                      f"{now - per.wall:.1f} s (thresholds warn_skip_fraction,"
                                      " warn_latency_s)")
        if not self._started:
            return OK, "waiting for the motor start" if self._active else "inactive", values
        return (WARN if problems else OK), ("; ".join(problems) or "running"), values


@dataclass
class _PeriodFigures:
    """Where the current diagnostics period started (wall [s], plant time
    [s], the counts) and its loop latencies [s]."""

    wall: float
    t: float
    counts: dict
    latencies: list = field(default_factory=list)


def main(args=None):
    sys.exit(run_node(PlantNode, args))
