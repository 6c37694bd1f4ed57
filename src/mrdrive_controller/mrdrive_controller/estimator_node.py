"""`ros2 run mrdrive_controller estimator`: DriveState -> ExcitationSpectrum.

Runs the ROS-free speed-only estimator (:mod:`mrdrive_core.control.estimator`)
on each measured state: only ``sensor_speeds`` of ``motor`` and ``tool`` and
the stamp are used, never plant internals, so the rig's driver can replace
the simulated plant.  Publishes the line spectra (frequency [Hz], amplitude
[N*m]) of the electric and the retarding torque, see docs/topic-contract.md.
Its configuration is the rig's nameplate and load law only (no FRF tables).
"""
from __future__ import annotations

import time
from typing import NamedTuple

from builtin_interfaces.msg import Time as TimeMsg
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from mrdrive_common import contract
from mrdrive_common.diagnostics import MAX_ANSWER_AGE, AnswerHealth, log_statistics
from mrdrive_common.messages import spectrum_message, time_s
from mrdrive_common.params import Param, declare_all, load_rig_param
from mrdrive_common.config_errors import reports_config_errors
from mrdrive_common.node_main import exit_process, run_node
from mrdrive_common.rate_governor import RateGovernor
from mrdrive_common.state_wire import StateHead
from mrdrive_core.control import estimator as est
from mrdrive_core.control.controllers import estimator_config
from mrdrive_msgs.msg import DriveState, ExcitationSpectrum

PARAMS = [
    Param("rig", "nominal", "rig file (name or path): nameplate data (Mn [N*m], rated speed "
          "[rad/s], supply [Hz], pole pairs) and the tool's load law (z, k)", read_only=True),
    Param("decimation", 1, "publish one spectrum every N states (the filter sees all) [1]",
          lo=1, hi=1000, read_only=True),
    Param("max_decimation", 10, "graceful degradation: when more than 10 % of a window of 100 "
          "states arrive older than max_answer_age_s (the graph cannot keep up; sim time "
          "only), one spectrum per twice as many states, up to this many; back by halves "
          "after 10 windows without a late state; reported on /diagnostics (WARN, "
          "'degraded') and at the end of the run; only with decimation 1 (a decimation "
          "above 1 is the plant's command_every, which lockstep waits on: fixed); "
          "<= decimation: fixed [1]",
          lo=1, hi=1000, read_only=True),
    MAX_ANSWER_AGE,
    Param("realtime_scheduling", True, "take the loop's default SCHED_FIFO priority "
          "(mrdrive_common.scheduling, MRDRIVE_SCHED_FIFO unset); false: run SCHED_OTHER, "
          "for a graph whose controller does not read the spectra in time (mode receding "
          "reads the states only: mrdrive run and mrdrive_launch.graph set it false then, "
          "so that the estimator does not hold a core the controller's decisions need; "
          "docs/performance.md)", read_only=True),
]

class _Header(NamedTuple):
    """A DriveState's header as ``on_state`` reads it."""
    stamp: TimeMsg
    frame_id: str


class _Head(NamedTuple):
    """The fields of a DriveState ``on_state`` reads (``StateHead``)."""
    header: _Header
    sensor_names: tuple
    sensor_speeds: tuple


#: a jump back in state time is logged at most once per this wall time [s];
#: the ones in between are counted and summarised in the next line
JUMP_LOG_PERIOD_S = 5.0


class EstimatorNode(Node):
    """One node, one job: measured speeds in, excitation line spectra out."""

    @property
    def wants_realtime_scheduling(self) -> bool:
        """Whether the default SCHED_FIFO priority applies
        (mrdrive_common.scheduling): parameter ``realtime_scheduling``."""
        return getattr(self, "_realtime_scheduling", True)

    @reports_config_errors
    def __init__(self, **node_kwargs):
        super().__init__("estimator", **node_kwargs)
        p = declare_all(self, PARAMS)
        rig = load_rig_param(p["rig"])
        self.rig_name = rig.name
        self.cfg = estimator_config(rig)
        self.state = est.EstimatorState()
        self.decimation = int(p["decimation"])
        self._realtime_scheduling = bool(p["realtime_scheduling"])
        # only from decimation 1: a decimation above 1 is the plant's command_every, whose
        # states a lockstep plant waits on (and in a lockstep burst of command_every states
        # the newest /clock runs ahead of the states: they would look late)
        self.governor = RateGovernor(base=self.decimation, top=(
            int(p["max_decimation"]) if self.decimation == 1 else self.decimation))
        self._max_age_ns = lambda: int(p["max_answer_age_s"] * 1e9)
        self.n = 0
        self._owed = 0                # states since an answer fell due and was deferred
        self.deferred = 0             # answers deferred to a newer state (counted)
        self._names = None
        self._last_stamp = None
        self._last_out = None
        self.stale = 0
        self.resets = 0               # jumps back in state time (a new run, or two sources)
        self._jumps_unlogged = 0
        self._jump_logged_at = None   # wall time [s] of the last line about a jump
        self._frame_warned = False
        # /diagnostics (docs/nodes.md, "Health")
        self.cost = AnswerHealth(self, task="excitation spectra", input_topic=contract.DRIVE_STATE,
                                 max_age_s=lambda: p["max_answer_age_s"], hardware_id=rig.name,
                                 problems=lambda: {
                                     "repeated or older states": self.stale,
                                     "jumps back in state time": self.resets},
                                 degraded=self._degraded)
        self.pub = self.create_publisher(ExcitationSpectrum, contract.EXCITATION_SPECTRUM,
                                         contract.SPECTRUM_QOS)
        # the serialised states (raw): only their head is read (StateHead), not the
        # whole message deserialised (docs/performance.md, issue 24)
        self._head = StateHead()
        self.create_subscription(DriveState, contract.DRIVE_STATE,
                                 self.cost.wrap(self.on_state_bytes), contract.STATE_SUB_QOS,
                                 raw=True)
        self.get_logger().info(
            f"estimator: rig '{rig.name}', supply {self.cfg.supply_hz} Hz, p = "
            f"{self.cfg.pole_pairs}, Mn = {self.cfg.rated_torque_nm} N*m, one spectrum per "
            f"{self.decimation} state(s), use_sim_time = "
            f"{self.get_parameter('use_sim_time').value}")

    def on_state_bytes(self, data: bytes) -> None:
        """A serialised DriveState: its head read directly, or (a message the
        reader cannot walk) the whole message deserialised; then ``on_state``."""
        head = self._head.read(data)
        if head is None:
            self.on_state(deserialize_message(data, DriveState))
            return
        sec, nsec, frame_id, names, speeds = head
        self.on_state(_Head(header=_Header(stamp=TimeMsg(sec=sec, nanosec=nsec),
                                           frame_id=frame_id),
                            sensor_names=names, sensor_speeds=speeds))

    def on_state(self, msg: DriveState) -> None:
        stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        if self._last_stamp is not None and \
                stamp[0] + 1e-9 * stamp[1] < self._last_stamp[0] + 1e-9 * self._last_stamp[1] - 0.5:
            self._on_jump_back()
            self.state = est.EstimatorState()
            self._last_stamp = None
        if self._last_stamp is not None and stamp <= self._last_stamp:
            self.stale += 1
            if self.stale == 1:
                self.get_logger().warning("a state not newer than the last one: a repeat is "
                                          "answered with the same spectrum, an older one "
                                          "dropped (counted)")
            if stamp == self._last_stamp and self._last_out is not None:
                self.pub.publish(self._last_out)  # lockstep resend: the answer was lost
                self.cost.answered(msg.header.stamp)
            return
        self._last_stamp = stamp
        if msg.header.frame_id and msg.header.frame_id != self.rig_name and \
                not self._frame_warned:
            self._frame_warned = True
            self.get_logger().warning(f"states of rig '{msg.header.frame_id}', but the "
                                      f"estimator is configured for rig '{self.rig_name}'")
        names = tuple(msg.sensor_names)
        if names != self._names:  # rows of "motor" and "tool" in this stream
            self.cfg = est.with_sensor_rows(self.cfg, names)
            self._names = names
        self.state, spec = est.update(self.cfg, self.state, time_s(msg.header.stamp),
                                      list(msg.sensor_speeds))
        self.n += 1
        g = self.governor
        late = False
        if g.top > g.base and self.cost.measured:   # graceful degradation (sim time only)
            st = msg.header.stamp
            age_ns = self.get_clock().now().nanoseconds - (st.sec * 1_000_000_000 + st.nanosec)
            late = age_ns > self._max_age_ns()
            if g.observe(late) is not None:
                self._rate_changed()
        if (self.n - 1) % g.value == 0 or self._owed:
            # a late state (older than max_answer_age_s: the /clock, hence newer states,
            # are ahead of it) gets no answer of its own, which the plant would reject as
            # stale: the answer goes to the next state, at most max_decimation later
            if late and self._owed < g.top:
                self._owed += 1
                self.deferred += 1
                return
            self._owed = 0
            self._last_out = spectrum_message(msg.header, spec, self.cfg.supply_hz,
                                              self.state.speeds, frame_id=self.rig_name)
            self.pub.publish(self._last_out)
            self.cost.answered(msg.header.stamp)

    def _rate_changed(self) -> None:
        g = self.governor
        if g.degraded:
            self.get_logger().warning(
                f"estimator: degraded: states arrive older than max_answer_age_s (the graph "
                f"cannot keep up): one spectrum per {g.value} states (decimation "
                f"{g.base}, at most max_decimation = {g.top})")
        else:
            self.get_logger().info(f"estimator: states fresh again: one spectrum per "
                                   f"{g.value} state(s)")

    def _degraded(self) -> tuple[str | None, dict]:
        """For /diagnostics: the degradation text (None: not degraded) and its values."""
        g = self.governor
        text = (f"degraded: one spectrum per {g.value} states (decimation {g.base}; states "
                "arrive late)") if g.degraded else None
        return text, {"decimation in effect": g.value, "decimation raised total": g.raised,
                      "answers deferred to a newer state total": self.deferred,
                      "degraded": g.degraded}

    def _on_jump_back(self) -> None:
        """Log a jump back in state time: the first one at once, then at most
        one line per JUMP_LOG_PERIOD_S counting the others (two plants on one
        domain make time jump back and forth ~100 times a second)."""
        self.resets += 1
        now = time.monotonic()
        if self._jump_logged_at is None:
            self._jump_logged_at = now
            self.get_logger().info("state time jumped back (a new run): estimator reset")
            return
        self._jumps_unlogged += 1
        if now - self._jump_logged_at >= JUMP_LOG_PERIOD_S:
            n_pub = self.count_publishers(contract.DRIVE_STATE)
            self.get_logger().warning(
                f"state time jumped back {self._jumps_unlogged} more times in the last "
                f"{now - self._jump_logged_at:.0f} s (estimator reset each time); "
                f"{n_pub} publisher(s) of {contract.DRIVE_STATE}: more than one plant on "
                "this domain?")
            self._jump_logged_at = now
            self._jumps_unlogged = 0

    def close(self) -> None:
        """On every stop (run_node): the per-message cost of the run."""
        g = self.governor
        if g.raised:
            self.get_logger().warning(
                f"estimator: degraded: the command rate was lowered {g.raised} time(s), to "
                f"one spectrum per {g.max_used} states at most (decimation {g.base}); now "
                f"{g.value}")
        log_statistics(self, "estimator (" + getattr(self, "stop_reason", "stopped") + ")",
                       {**self.cost.totals(), "decimation": g.base,
                        "answers_deferred": self.deferred,
                        "decimation_in_effect": g.value, "decimation_max_used": g.max_used,
                        "decimation_raised": g.raised, "degraded": bool(g.raised)})


def main(args=None):
    exit_process(run_node(EstimatorNode, args))
