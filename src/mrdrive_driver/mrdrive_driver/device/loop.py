"""The driver's state loop: backend, gate and pacer composed, without ROS.

The driver node (:mod:`mrdrive_driver.driver_node`) owns the lifecycle,
the publishers and the timers; every decision is taken here:

* ``motor_on`` reads the first state (t = 0 for the simulator) and publishes it;
* lockstep: ``on_command`` releases the pending state, ``advance`` reads and
  publishes until the next state that waits, ``watchdog`` resends or gives up;
* realtime: ``realtime_tick`` reads and publishes every state that fell due;
* before every read the gate's k in effect is written to the device;
* ``statistics`` and ``health`` give the run's figures (SI units).

Each read is ``write(k)`` then ``read()``: the device holds k over the
period that ends with the state read.  A DeviceError of the backend is not
caught here: the node puts the device in its fail-safe and reports it.

``step`` counts device periods since the motor start.  A simulated device
gives one per read.  A real device is the clock: ``step`` follows its stamps,
so lost acquisitions (a gap of n periods between two samples) are time
passed, not reads still owed; and a read that waited for the device (more
than half a period) lays the realtime grid anew from it, so a device slower
than the wall clock paces the driver instead of showing as skipped states.
A real device whose backend has ``pending()`` (the acquisitions ``read()``
returns without waiting, e.g. a DAQ's FIFO) is paced by it alone: each
realtime tick reads the next acquisition and every one pending, and
publishes the newest ``catch_up_states`` of them; there is no wall-clock
grid to drift against the device's clock.
"""
from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .backend import DeviceInfo, RigBackend
from .gate import CommandGate, OnceLog
from .pacer import CATCH_UP_STATES, LockstepPacer, RealtimePacer, Tick

#: the counts of a run (the gate adds valid, rejected, stale, failsafe_trips)
LOOP_COUNTS = ("lockstep_timeouts", "resends", "overruns", "late_states",
               "ignored_inactive", "published", "dropped_periods", "budget_ticks")


@dataclass
class PeriodFigures:
    """Where the current diagnostics period started (wall [s], device time
    [s], the counts) and its loop latencies [s]."""

    wall: float
    t: float
    counts: dict
    latencies: list = field(default_factory=list)


@dataclass
class Warnings:
    """Thresholds of the health report (changeable while running)."""

    skip_fraction: float = 1e-3   # [1]
    latency_s: float = 5e-3       # [s]


class DeviceLoop:
    """One run of a device behind the gate and a pacer (see the module doc).

    publish(sample, step) -> stamp_ns : the node's publishing of a state;
    resend() : the node publishes its last state once more;
    on_done() : the duration is reached (after the statistics were logged);
    log_info, log_warn : one-line log sinks; log_statistics(what, stats) :
    the statistics line; name : the node's name in the log lines.
    """

    def __init__(self, *, backend: RigBackend, info: DeviceInfo, gate: CommandGate,
                 lockstep: bool, command_every: int = 1, catch_up_states: int = CATCH_UP_STATES,
                 tick_budget_s: float = 0.1,
                 lockstep_timeout_s: float = 2.0, lockstep_resend_s: float = 1.0,
                 duration_s: float = 0.0, publish: Callable, resend: Callable[[], None],
                 on_done: Callable[[], None], log_info: Callable[[str], None],
                 log_warn: Callable[[str], None], log_statistics: Callable[[str, dict], None],
                 name: str = "plant", clock: Callable[[], float] = time.monotonic,
                 cpu: Callable[[], float] = time.process_time):
        self.backend, self.device, self.gate = backend, info, gate
        self.name = name
        self.dt = float(info.period_s)
        self.lockstep = bool(lockstep)
        self.time_mode = "lockstep" if lockstep else "realtime"
        self.command_every = int(command_every)
        gate.command_every = self.command_every   # the command interval the time-out is for
        self.counts = gate.counts
        for key in LOOP_COUNTS:
            self.counts.setdefault(key, 0)
        self.clock, self.cpu = clock, cpu
        self.pacer = LockstepPacer(command_every=command_every, timeout_s=lockstep_timeout_s,
                                   resend_s=lockstep_resend_s, clock=clock)
        self.grid = RealtimePacer(period_s=self.dt, catch_up_states=catch_up_states,
                                  clock=clock)
        # realtime: the wall time one tick may spend reading [s] (the catch-up cap)
        self.tick_budget_s = float(tick_budget_s)
        self._publish_state, self._resend, self._on_done = publish, resend, on_done
        self.info, self.warn = log_info, log_warn
        self._log_stats = log_statistics
        self.log_once = OnceLog(log_warn)
        self.n_steps = int(round(duration_s / self.dt)) if duration_s > 0 else None
        self.duration_s = duration_s
        self.step = 0
        self.t = 0.0
        self.done = False
        self.started = False
        self.stats_logged = False
        self._last_tenth = -1
        self._published: dict[int, float] = {}   # state stamp [ns] -> wall time published
        # state -> answering command [s], the most recent 100 000 (bounded memory)
        self.latencies: deque[float] = deque(maxlen=100_000)
        self.late_ticks: deque[tuple] = deque(maxlen=20)  # the last 20 stalls: (t, late) [s]
        self.warnings = Warnings()
        self._period = PeriodFigures(clock(), 0.0, dict(self.counts))
        self._warned_at = -1e9
        self._t_on = self._cpu_on = 0.0
        self._t_start = 0.0   # device time of the first state [s] (a rig's clock need not start at 0)
        self._wall_done = self._cpu_done = None
        self._device_paced = False   # a read of this tick waited for the device
        # a real device that says what it holds paces the driver (_device_tick)
        self._fifo = (not info.simulated
                      and callable(getattr(backend, "pending", None)))

    # -- reading ---------------------------------------------------------------
    def _read(self, k: np.ndarray | None):
        """Write ``k`` (None: the k written last holds) and read the next state."""
        if k is not None:
            self.backend.write(k)
        if self.device.simulated:
            sample = self.backend.read()
            self.step += 1
        else:
            before = self.clock()
            sample = self.backend.read()
            if self.clock() - before > 0.5 * self.dt:
                self._device_paced = True
            # device periods since the previous sample (> 1 after lost ones)
            self.step += max(1, int(round((float(sample.t) - self.t) / self.dt)))
        self.t = float(sample.t)
        return sample

    def _publish(self, sample) -> None:
        stamp_ns = self._publish_state(sample, self.step)
        self.counts["published"] += 1
        self.t = float(sample.t)
        # lockstep waits for the answer to every command_every-th state only
        self.pacer.published(self.step, stamp_ns)
        self._published[stamp_ns] = self.pacer.wait_since
        if len(self._published) > 1000:  # unanswered states are forgotten
            self._published.pop(next(iter(self._published)))
        self._progress()

    def _progress(self) -> None:
        n = self.n_steps
        if n is None:
            return
        tenth = max(1, n // 10)
        if 0 < self.step < n and self.step // tenth != self._last_tenth:
            self._last_tenth = self.step // tenth
            self.info(f"progress {100 * self.step // n} % (t = {self.t:.3f} s)")
        if self.step >= n:
            self.done = True
            self.pacer.release()
            self._wall_done, self._cpu_done = self.clock(), self.cpu()
            self.info(f"{self.name}: reached duration {self.duration_s} s after {self.step} steps")
            self.log_statistics("duration reached")
            self._on_done()

    def motor_on(self) -> None:
        """t = 0: the first state, read and published."""
        self.started = True
        self._t_on, self._cpu_on = self.clock(), self.cpu()
        sample = self.backend.read()
        self.t = self._t_start = float(sample.t)
        self._publish(sample)

    def resume(self) -> None:
        """Activated again: lockstep waits anew, realtime lays its grid from
        the held step."""
        self.pacer.resume()
        if not self.lockstep:
            self.grid.start(self.step)

    # -- commands ----------------------------------------------------------------
    def on_command(self, *, names, k, mode: str, state_ns: int, active: bool,
                   planned_delay_s: float = 0.0) -> None:
        """A DamperCommand answering the state of ``state_ns`` [ns], its k
        planned for ``planned_delay_s`` [s] after that state (the gate)."""
        if not active:
            self.counts["ignored_inactive"] += 1
            return
        verdict = self.gate.offer(names=names, k=k, mode=mode, state_t=state_ns * 1e-9,
                                  now_t=self.t, planned_delay_s=planned_delay_s)
        sent = self._published.pop(state_ns, None)
        if verdict.kind == "stale":
            return
        if sent is not None:
            lat = self.clock() - sent
            self.latencies.append(lat)
            self._period.latencies.append(lat)
        if self.lockstep and self.pacer.answers(state_ns):
            self.advance()

    # -- stepping ------------------------------------------------------------------
    def advance(self) -> None:
        """Lockstep: one period, then the next state; the states that need no
        answer (command_every > 1) follow at once, k held."""
        self.pacer.release()
        while not self.done:
            self._publish(self._read(self.gate.k_in_effect(self.t)))
            if self.pacer.pending_ns is not None:
                return

    def watchdog(self) -> None:
        """Lockstep: resend the unanswered state once, advance after the time-out."""
        if self.done:
            return
        resend, timeout, waited = self.pacer.watch()
        if resend:
            self.counts["resends"] += 1
            self.log_once("resend", f"lockstep: no answer after {waited:.2f} s at t = "
                          f"{self.t:.4f} s; state published again (counted)")
            self._resend()
        if timeout:
            self.counts["lockstep_timeouts"] += 1
            self.log_once("lockstep_timeout", f"lockstep: no answering command within "
                          f"{self.pacer.timeout_s} s at t = {self.t:.4f} s; "
                          "advancing anyway (counted, reported at exit)")
            self.advance()

    def realtime_tick(self) -> None:
        """Keep device time with the wall clock: read every period that is
        due (k held) and publish its state; after a stall the newest
        ``catch_up_states`` of them (late states), older ones skipped
        (overruns), never time.

        The catch-up is capped: a tick reads for at most ``tick_budget_s`` of
        wall time (and always publishes one state).  The periods still due
        when the budget is spent are dropped: not read (a simulated device's
        time falls behind the wall clock by them), counted as skipped
        (overruns) and as ``dropped_periods``, and the grid is laid anew from
        the step reached.  So a device slower than its period (a starved
        simulator) cannot spiral into ever longer ticks: a tick lasts at most
        the budget and two reads (the one that crossed it, the state always
        published), and the node's other callbacks (lifecycle, parameters,
        shutdown) wait at most one tick."""
        if self.done:
            return
        if self._fifo:
            self._device_tick()
            return
        tick: Tick | None = self.grid.tick(
            self.step, None if self.n_steps is None else self.n_steps - self.step)
        if tick is None:
            return
        if tick.late > self.dt:  # a stall: when (device time [s]), how late [s]
            self.late_ticks.append((round(self.t, 4), round(tick.late, 6)))
        k = self.gate.k_in_effect(self.t)
        step0 = self.step
        # read up to the step due now (a real device's read can cover more
        # than one period: lost acquisitions)
        target = self.step + tick.due
        publish_from = target - tick.publish
        spent = tick.at + self.tick_budget_s   # the wall time past which the tick stops
        self._device_paced = False
        while self.step < publish_from:   # too far behind: the oldest are not published
            if self.clock() > spent:
                break
            self._read(k)
            self.counts["overruns"] += 1
        published = 0
        while self.step < target and not self.done:
            if published and self.clock() > spent:
                break
            self._publish(self._read(k))
            published += 1
        self.counts["late_states"] += max(0, published - 1)
        dropped = max(0, target - self.step) if not self.done else 0
        if self.step > step0 + 1:
            # the controller could not answer states that were not published
            # yet: the device's own stall does not count towards command_timeout_s
            self.gate.excuse((self.step - step0 - 1) * self.dt)
        if dropped:     # the budget is spent: the rest of the due periods are dropped
            self.counts["overruns"] += dropped
            self.counts["dropped_periods"] += dropped
            self.counts["budget_ticks"] += 1
            self.log_once("budget", f"{self.name}: realtime: a tick's catch-up reached "
                          f"tick_budget_s = {self.tick_budget_s:g} s at t = {self.t:.4f} s; "
                          f"{dropped} due period(s) dropped (device time behind the wall "
                          "clock; counted as skipped and as dropped periods; logged once)")
            self.grid.start(self.step)
        elif self._device_paced:     # the device is behind the wall clock: it paces
            self.grid.start(self.step)
        self.grid.done(tick)

    def _device_tick(self) -> None:
        """Realtime next to a device with a FIFO: read the next acquisition
        (waiting for it at most the backend's link timeout) and all that are
        pending; publish the newest ``catch_up_states`` of them (all but the
        first published counted late), read and drop the older ones
        (overruns)."""
        k = self.gate.k_in_effect(self.t)
        t0, t_before = self.clock(), self.t
        first = self._read(k)
        total = 1 + self.backend.pending()
        skip = max(0, total - self.grid.catch_up)
        behind = (total - 1) * self.dt        # how far behind the device this tick was [s]
        self.grid.tick_late.append(behind)
        if total > 1 or first.t - t_before > 1.5 * self.dt:   # a stall: (device time, lag) [s]
            self.late_ticks.append((round(first.t, 4), round(max(behind, first.t - t_before), 6)))
        if total > 1:
            self.gate.excuse((total - 1) * self.dt)   # not the controller's delay
        for i in range(total):
            if self.done:
                break
            sample = first if i == 0 else self._read(None)   # k written once per tick
            if i < skip:
                self.counts["overruns"] += 1
                continue
            if i > skip:
                self.counts["late_states"] += 1
            self._publish(sample)
        self.grid.tick_cost.append(self.clock() - t0)

    # -- figures -------------------------------------------------------------------
    def statistics(self) -> dict:
        """The run's figures so far (SI units): counts, loop latency p50/p99
        [s] (state published -> answering command received), skipped
        fraction, real-time factor (device s per wall s since motor on)."""
        lat = np.asarray(self.latencies)
        wall = ((self._wall_done or self.clock()) - self._t_on) if self.started else 0.0
        cpu = ((self._cpu_done or self.cpu()) - self._cpu_on) if self.started else 0.0
        c = self.counts
        return {**c, "cpu_s": cpu, "cpu_per_state_s": cpu / max(1, c["published"]),
                "t_s": self.t, "steps": self.step, "wall_s": wall,
                "latency_p50_s": float(np.percentile(lat, 50)) if lat.size else None,
                "latency_p99_s": float(np.percentile(lat, 99)) if lat.size else None,
                "latency_n": int(lat.size),
                "skipped_fraction": c["overruns"] / max(1, c["overruns"] + c["published"]),
                "speed": ((self.t - self._t_start) / wall) if wall > 0 else None,
                **{f"tick_{name}_{q}_s": (float(np.percentile(v, int(q[1:]))) if len(v) else None)
                   for name, v in (("late", self.grid.tick_late), ("cost", self.grid.tick_cost))
                   for q in ("p50", "p99", "p100")},
                "late_ticks_last": list(self.late_ticks),
                "command_every": self.command_every, "time_mode": self.time_mode,
                "period_s": self.dt,
                # graceful degradation (CommandGate): the age limit now and the widest used
                "age_limit_periods": self.gate.age_limit,
                "age_limit_max_periods": self.gate.age_limit_max,
                "slow_holds": c["slow_holds"], "scaled_holds": c["scaled_holds"],
                "tick_budget_s": self.tick_budget_s,
                "degraded": bool(c["age_limit_widened"] or c["slow_holds"]
                                 or c["dropped_periods"] or c["scaled_holds"])}

    def log_statistics(self, why: str) -> None:
        self.stats_logged = True
        if self.counts["age_limit_widened"] or self.counts["slow_holds"]:
            self.warn(self.degraded_text())
        if self.counts["scaled_holds"]:
            self.warn(f"{self.name}: degraded: the command rate was lowered; the silence "
                      f"time-out was scaled with it and held the fail-safe off "
                      f"{self.counts['scaled_holds']} time(s) (at most slow_command_timeout_s "
                      f"= {self.gate.slow_command_timeout_s:g} s; scale_command_timeout)")
        if self.counts["dropped_periods"]:
            self.warn(f"{self.name}: degraded: the device could not keep up with the wall "
                      f"clock; {self.counts['dropped_periods']} due period(s) dropped in "
                      f"{self.counts['budget_ticks']} tick(s) that spent tick_budget_s = "
                      f"{self.tick_budget_s:g} s (device time {self.t:.3f} s)")
        self._log_stats(f"{self.name} ({why})", self.statistics())

    def degraded_text(self) -> str:
        """The run's degradation in one line (logged with the statistics)."""
        g = self.gate
        return (f"{self.name}: degraded: the loop was slower than max_command_age_periods = "
                f"{g.max_command_age_periods:g}; the command age limit was widened "
                f"{self.counts['age_limit_widened']} time(s), up to {g.age_limit_max:.1f} "
                f"periods ({g.age_limit_max * self.dt * 1e3:.1f} ms, bound widen_age_to_periods "
                f"= {g.widen_age_to_periods:g}); now {g.age_limit:.1f}"
                + (f"; the fail-safe was held {self.counts['slow_holds']} time(s) for a late, "
                   f"not silent, controller (slow_command_timeout_s = "
                   f"{g.slow_command_timeout_s:g} s)" if self.counts["slow_holds"] else ""))

    def health(self, active: bool) -> tuple[str, str, dict]:
        """("ok" | "warn" | "error", message, values) of the last diagnostics
        period: error while stuck in fail-safe (no valid command over the whole
        period), warn while inactive (deactivated) or when a threshold was
        crossed, else ok; warns (at most once per 10 s) when the skip rate or the latency
        crosses its threshold (``warnings``)."""
        now, t = self.clock(), self.t
        per, self._period = self._period, PeriodFigures(now, t, dict(self.counts))
        d = {k: self.counts[k] - per.counts.get(k, 0) for k in self.counts}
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
                  "dropped periods (catch-up budget) total": self.counts["dropped_periods"],
                  "loop latency p50 [s]": p50, "loop latency p99 [s]": p99,
                  "answered states": int(lat.size),
                  "fail-safe trips total": self.counts["failsafe_trips"],
                  "fail-safe active": bool(self.gate.failsafe and self.started),
                  "rejected commands (invalid) total": self.counts["rejected"],
                  "rejected commands (stale) total": self.counts["stale"],
                  "valid commands": d["valid"], "real-time factor [1]": rtf,
                  "lockstep timeouts total": self.counts["lockstep_timeouts"],
                  "command age limit [periods]": self.gate.age_limit,
                  "command age limit widened total": self.counts["age_limit_widened"],
                  "commands with a planned delay total": self.counts["planned_delay_commands"],
                  "planned delays capped (max_planned_delay_s) total":
                      self.counts["planned_delay_capped"],
                  "commands held for their planned time total": self.counts["timed_holds"],
                  "fail-safe held for a late controller total": self.counts["slow_holds"],
                  "command interval [periods]": self.gate.command_interval_periods,
                  "silence time-out in effect [s]": self.gate.silence_timeout_s,
                  "fail-safe held at a lowered command rate total": self.counts["scaled_holds"],
                  "degraded": bool(self.gate.degraded),
                  "time mode": self.time_mode, "active": active}
        problems = []
        if skipped > self.warnings.skip_fraction:
            problems.append(f"{100 * skipped:.2f} % of the states skipped")
        if d["dropped_periods"]:
            problems.append(f"degraded: {d['dropped_periods']} due period(s) dropped in "
                            f"{d['budget_ticks']} tick(s) (catch-up capped at tick_budget_s = "
                            f"{self.tick_budget_s:g} s; device time behind the wall clock)")
        if lat.size and p99 > self.warnings.latency_s:
            problems.append(f"loop latency p99 {p99 * 1e3:.2f} ms")
        if d["failsafe_trips"]:
            problems.append(f"fail-safe tripped {d['failsafe_trips']} time(s)")
        if self.gate.age_limit > self.gate.max_command_age_periods or d["age_limit_widened"]:
            problems.append(f"degraded: command age limit widened to "
                            f"{self.gate.age_limit:.1f} periods "
                            f"({self.gate.age_limit * self.dt * 1e3:.1f} ms; the loop is slower "
                            "than max_command_age_periods)")
        if self.gate.holding or d["slow_holds"]:
            problems.append(f"degraded: fail-safe held {d['slow_holds']} time(s) for a late "
                            "controller (only stale commands; slow_command_timeout_s)")
        if self.gate.silence_timeout_s > self.gate.command_timeout_s or d["scaled_holds"]:
            problems.append(f"degraded: one command per "
                            f"{self.gate.command_interval_periods:.1f} periods; silence "
                            f"time-out scaled to {self.gate.silence_timeout_s * 1e3:.0f} ms "
                            f"(held {d['scaled_holds']} time(s))")
        if problems and now - self._warned_at >= 10.0:
            self._warned_at = now
            self.warn(f"{self.name} health: " + "; ".join(problems) + " in the last "
                      f"{now - per.wall:.1f} s (thresholds warn_skip_fraction, warn_latency_s)")
        if not active:   # deactivated: nothing is read or published, the dampers off
            return "warn", (f"inactive: held at t = {t:.4f} s" if self.started
                            else "inactive: not started"), values
        if not self.started:
            return "ok", "waiting for the motor start", values
        if self.done:
            return "ok", f"duration reached at t = {t:.4f} s", values
        if self.gate.failsafe and d["valid"] == 0:   # stuck: no valid command all period
            problems.insert(0, f"in fail-safe: no valid command for "
                            f"{t - self.gate.last_valid_t:.3f} s")
            return "error", "; ".join(problems), values
        return ("warn" if problems else "ok"), ("; ".join(problems) or "running"), values
