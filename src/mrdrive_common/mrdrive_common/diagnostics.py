"""Health of a running node on ``/diagnostics`` (ROS shell code, no physics).

Every mrdrive node of the loop publishes one ``diagnostic_msgs/DiagnosticArray``
per reporting period (wall time, default 1 s) on the standard absolute topic
``/diagnostics``: one ``DiagnosticStatus`` named ``<node>: <task>`` (the
form of diagnostic_updater, e.g. ``plant: rig``, ``controller: commands``), its
``hardware_id`` the rig name, its ``values`` the figures of that period
(keys with their unit in brackets).  What the figures are is the node's
business (``values()`` callback); :class:`MessageCost` is the shared part of
the estimator's and the controller's: the wall time and the process CPU
time per handled message.  The keys are listed in docs/topic-contract.md.
"""
from __future__ import annotations

import time
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType

from mrdrive_common.contract import DIAGNOSTICS, DIAGNOSTICS_QOS
from mrdrive_common.profiling import CostMeter
OK, WARN, ERROR = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR)


def _text(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def status_name(node_name: str, task: str) -> str:
    """The DiagnosticStatus name of ``task`` of node ``node_name``: ``node: task``."""
    return f"{node_name}: {task}"


class HealthReporter:
    """Publishes ``values()`` -> (level, message, {key: value}) on /diagnostics
    every ``period_s`` of wall (steady) time, also under ``use_sim_time``."""

    def __init__(self, node, values: Callable[[], tuple[int, str, dict]],
                 hardware_id: str = "", period_s: float = 1.0, task: str = "health") -> None:
        self.node = node
        self.name = status_name(node.get_name(), task)
        self.values = values
        self.hardware_id = hardware_id
        self.pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.timer = node.create_timer(period_s, self.report,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.published = 0

    def report(self) -> None:
        level, message, vals = self.values()
        st = DiagnosticStatus(level=level, name=self.name,
                              message=message, hardware_id=self.hardware_id,
                              values=[KeyValue(key=k, value=_text(v)) for k, v in vals.items()])
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(arr)
        self.published += 1

    def destroy(self) -> None:
        self.node.destroy_timer(self.timer)
        self.node.destroy_publisher(self.pub)


class MessageCost:
    """Cost of handling one message: wall time of the callback and the
    process's CPU time per message, per reporting period and in total.

    ``with cost:`` around the callback body."""

    def __init__(self) -> None:
        self.meter = CostMeter()
        self._cpu0 = time.process_time()
        self._wall0 = time.monotonic()
        self.cpu_first = None     # process CPU time [s] at the first message
        self.cpu_last = None      # ... at the end of the last one

    def __enter__(self):
        if self.cpu_first is None:
            self.cpu_first = time.process_time()
        self.meter.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        self.meter.__exit__(*exc)
        self.cpu_last = time.process_time()

    def period_values(self) -> dict:
        """The figures of the period since the last call (and the totals)."""
        cpu, wall = time.process_time(), time.monotonic()
        m = self.meter.take()
        d_cpu, d_wall = cpu - self._cpu0, wall - self._wall0
        self._cpu0, self._wall0 = cpu, wall
        return {"messages": m["n"], "messages total": self.meter.total,
                "callback mean [s]": m["mean_s"], "callback p99 [s]": m["p99_s"],
                "callback max [s]": m["max_s"],
                "process cpu per message [s]": d_cpu / m["n"] if m["n"] else 0.0,
                "process cpu load [1]": d_cpu / d_wall if d_wall > 0 else 0.0}

    def totals(self) -> dict:
        """Messages handled and the process CPU time [s] from the first to
        the last of them (start-up excluded), for the statistics at stop."""
        cpu = (self.cpu_last - self.cpu_first) if self.cpu_first is not None else 0.0
        n = self.meter.total
        return {"messages": n, "cpu_s": cpu, "cpu_per_message_s": cpu / n if n else 0.0}

    def wrap(self, callback):
        """``callback`` measured: what the node subscribes instead of it."""
        def measured(msg):
            with self:
                return callback(msg)
        return measured


def message_health(node, hardware_id: str = "", task: str = "messages") -> MessageCost:
    """A MessageCost whose figures ``node`` reports on /diagnostics every
    second (level OK; the estimator's and the controller's health)."""
    cost = MessageCost()
    cost.reporter = HealthReporter(node, lambda: (OK, "running", cost.period_values()),
                                   hardware_id=hardware_id, task=task)
    return cost


def log_statistics(node, what: str, stats: dict) -> None:
    """One INFO line ``<what> statistics: {json}`` (read back by bench/)."""
    import json

    node.get_logger().info(f"{what} statistics: {json.dumps(stats, sort_keys=True)}")
