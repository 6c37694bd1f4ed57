"""The command gate: every DamperCommand passes it before it reaches a device (ROS-free).

What the gate guarantees (docs/rig-driver.md, docs/topic-contract.md):

* **valid only**: a command is applied only when it has one finite k_j per
  damper with 0 <= k_j <= k_max, its damper names are empty or equal the
  rig's, and its mode is one of the DamperCommand constants (``off``,
  ``passive``, ``semi-active``, ``feedback``, ``plugin``; ``turbo``, ``""``
  or ``OFF`` are invalid).  An invalid command is *rejected*: counted, logged once per
  cause, the last valid command kept.
* **fresh only**: a valid command answering a state more than
  ``max_command_age_periods`` periods older than the device's time now is
  *stale*: counted, logged once, ignored (a resumed controller cannot
  replay its backlog).
* **a late loop widens the age limit, bounded** (graceful degradation): a
  stale command that is at most ``widen_age_to_periods`` periods old is a
  loop that is slow, not a backlog.  The limit in effect (``age_limit``)
  then widens at once to cover it (at least doubling, never past that
  bound) and the command is applied; once per ``NARROW_WINDOW_S`` of device
  time it narrows back towards ``max_command_age_periods`` (1.5 times the
  oldest applied command of the window, never below the base).  Each
  widening is counted (``age_limit_widened``) and logged once; ``degraded``
  tells whether the limit in effect is above the base.  A command older
  than the bound is stale as before.  ``widen_age_to_periods`` <=
  ``max_command_age_periods`` (default 0 here; the driver's parameter
  defaults to 20) keeps the limit fixed.
* **a law that plans for its own delay** (DamperCommand ``planned_delay_s``,
  docs/topic-contract.md): a command whose law planned its k for the time
  ``state_stamp + planned_delay_s`` (a receding-horizon law that plans past
  its own decision time, ``delay_s``) is judged by its age from that time:
  the age limit for it is widened by the declared delay, counted at most up
  to ``max_planned_delay_s`` (commands that declare one are counted,
  ``planned_delay_commands``; a larger declaration is capped there, counted
  ``planned_delay_capped`` and logged once; so a law cannot switch the
  staleness check off by declaring a long delay).  A command older than the
  limit plus the counted delay is stale as before.  A declared delay that is
  negative or not finite makes the command invalid (rejected).
  ``max_planned_delay_s`` = 0 (the default here; the driver's parameter
  defaults to 0.01 s) ignores every declaration.
* **timed commands** (``timed_commands``; default False here, the
  driver's parameter defaults to true): a valid command that arrives
  before ``state_stamp + planned_delay_s`` (its declared delay as counted
  above) is held and takes effect then, over the period that starts at
  that device time; one arriving later takes effect at once.  A command
  answering a newer state supersedes the held ones planned for its time or
  later (``control.timing``, the rule the batch core applies too).  So
  the law's plan is what the device does whatever the transport delay, up
  to the planned one.  Each held command is counted (``timed_holds``); the
  fail-safe is released when the first one takes effect.
* **time-out**: with no valid command for ``command_timeout_s`` of device
  time the k in effect is the off-state k_min (*fail-safe*, counted as a
  trip); the next valid command releases it.  Until the first valid
  command the gate is in fail-safe.
* **a late controller is not a dead one** (graceful degradation): while
  stale commands keep arriving (each within ``command_timeout_s`` of the
  last command heard), the controller is alive but slower than the age
  limit; the time-out is then ``slow_command_timeout_s`` instead (when
  longer), the last valid k is held meanwhile, and each such hold is
  counted (``slow_holds``) and logged once.  A controller that falls silent
  (killed) trips after ``command_timeout_s`` as before; one that only ever
  answers too late trips after ``slow_command_timeout_s``.
  ``slow_command_timeout_s`` <= ``command_timeout_s`` (default 0 here; the
  driver's parameter defaults to 0.5 s) disables the hold.
* **a lowered command rate scales the silence time-out** (graceful
  degradation): ``command_timeout_s`` is meant for one command per
  ``command_every`` periods.  When the loop answers fewer states (the
  estimator's ``max_decimation``: one command per N periods), the same
  time holds fewer commands, and a short scheduling gap of the controller
  (five commands at N = 10) tripped the fail-safe although nothing was
  wrong.  With ``scale_command_timeout`` the silence time-out in effect is
  ``command_timeout_s`` times the ratio of the command interval in effect
  (the median gap, in periods, between the states answered by the last
  ``RATE_WINDOW`` commands heard) to ``command_every``, never below
  ``command_timeout_s`` and never past ``slow_command_timeout_s``.  A
  silence that passed ``command_timeout_s`` but not the scaled limit is
  counted (``scaled_holds``) and logged once; a silent (killed) controller
  trips after the scaled limit.  Off with ``slow_command_timeout_s`` <=
  ``command_timeout_s`` too.
* **in range**: the k handed to the device is finite and clipped to
  [k_min, k_max]; mode ``off`` gives k = 0 exactly (the paper's
  uncontrolled rig, for a simulator; a real device applies its off state).

Times are the device's (the state stamps) in s, k in N*m*s/rad.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from mrdrive_core.control.registry import MODES
from mrdrive_core.control.timing import TimedCommands

#: the DamperCommand mode constants (MODE_OFF, MODE_PASSIVE, MODE_SEMI_ACTIVE,
#: MODE_FEEDBACK, MODE_RECEDING, MODE_PLUGIN): the control registry's MODES;
#: tests/ros/test_interface.py checks they agree with the message
MODE_OFF = "off"
VALID_MODES = MODES

#: commands heard whose answered states give the command interval in effect
RATE_WINDOW = 16

#: slack of the staleness comparison [s] (stamps are integer nanoseconds)
_STALE_EPS_S = 1e-9

#: device time over which the widened age limit is judged before it narrows [s]
NARROW_WINDOW_S = 1.0


class OnceLog:
    """``warn(cause, text)`` passes ``text`` to ``sink`` the first time a
    ``cause`` is seen only (one line per cause, the counts tell the rest)."""

    def __init__(self, sink: Callable[[str], None]):
        self.sink = sink
        self.seen: set[str] = set()

    def __call__(self, cause: str, text: str) -> None:
        if cause not in self.seen:
            self.seen.add(cause)
            self.sink(text)


@dataclass(frozen=True)
class Verdict:
    """What the gate did with a command: ``kind`` valid, rejected or stale;
    ``reason`` why it was not applied (None when valid)."""

    kind: str
    reason: str | None = None


@dataclass
class CommandGate:
    """Validation, staleness, time-out fail-safe and counts (see the module doc).

    names : the rig's damper names; k_min, k_max : (n,) [N*m*s/rad];
    period_s : the device period [s]; command_timeout_s [s],
    slow_command_timeout_s [s], max_command_age_periods [1],
    widen_age_to_periods [1], max_planned_delay_s [s] and timed_commands may be changed at
    any time;
    counts : the dict the counts go to (valid, rejected, stale,
    failsafe_trips), shared with the driver's other counts;
    warn, info : one-line sinks for what the operator must know (a rejected
    or stale command, a trip: once per cause; a release: every time).
    """

    names: tuple[str, ...]
    k_min: np.ndarray
    k_max: np.ndarray
    period_s: float
    command_timeout_s: float = 0.05
    slow_command_timeout_s: float = 0.0
    max_command_age_periods: float = 5.0
    widen_age_to_periods: float = 0.0
    max_planned_delay_s: float = 0.0
    timed_commands: bool = False
    scale_command_timeout: bool = False
    command_every: int = 1
    counts: dict = field(default_factory=dict)
    warn: Callable[[str], None] = lambda text: None
    info: Callable[[str], None] = lambda text: None

    def __post_init__(self):
        self.names = tuple(self.names)
        self.k_min = np.asarray(self.k_min, dtype=float)
        self.k_max = np.asarray(self.k_max, dtype=float)
        for key in ("valid", "rejected", "stale", "failsafe_trips", "age_limit_widened",
                    "slow_holds", "scaled_holds", "planned_delay_commands",
                    "planned_delay_capped", "timed_holds"):
            self.counts.setdefault(key, 0)
        self.log_once = OnceLog(self.warn)
        self._timed = TimedCommands()
        self._taken = False   # a command has taken effect (in any run)
        self.reset()

    # -- the age limit -------------------------------------------------------
    @property
    def age_limit(self) -> float:
        """The age limit in effect [periods]: ``max_command_age_periods``, or
        the widened limit (never past ``widen_age_to_periods``)."""
        base = float(self.max_command_age_periods)
        if self._widened is None:
            return base
        return max(base, min(self._widened, float(self.widen_age_to_periods)))

    @property
    def degraded(self) -> bool:
        """The age limit in effect is above ``max_command_age_periods``, or
        the fail-safe is held off for a late (not silent) controller."""
        return (self.age_limit > float(self.max_command_age_periods) or self.holding
                or self.silence_timeout_s > float(self.command_timeout_s))

    # -- the silence time-out -------------------------------------------------
    @property
    def command_interval_periods(self) -> float:
        """The command interval in effect [periods]: the median gap between
        the states answered by the last ``RATE_WINDOW`` commands heard
        (``command_every`` until there are enough)."""
        t = self._answered
        gaps = sorted(b - a for a, b in zip(t, list(t)[1:]) if b > a)
        if len(gaps) < RATE_WINDOW // 2:
            return float(self.command_every)
        return gaps[len(gaps) // 2] / self.period_s

    @property
    def silence_timeout_s(self) -> float:
        """The time-out for silence (no command at all) in effect [s]:
        ``command_timeout_s``, scaled by a lowered command rate (module doc)."""
        base = float(self.command_timeout_s)
        if not (self.scale_command_timeout and self._slow_limit()):
            return base
        ratio = self.command_interval_periods / max(1, int(self.command_every))
        return min(max(base, base * ratio), float(self.slow_command_timeout_s))

    def _judge_age(self, age: float, now_t: float) -> bool:
        """True when a command ``age`` periods old is fresh enough, widening
        the limit when it is a late loop within ``widen_age_to_periods``;
        narrows the limit once per ``NARROW_WINDOW_S``."""
        if self._window_t0 is None or now_t < self._window_t0:
            self._window_t0, self._window_max = now_t, 0.0
        elif now_t - self._window_t0 >= NARROW_WINDOW_S:
            if self._widened is not None:
                base = float(self.max_command_age_periods)
                target = max(base, 1.5 * self._window_max)
                if target < self._widened:
                    self._widened = None if target <= base else target
            self._window_t0, self._window_max = now_t, 0.0
        limit = self.age_limit
        fresh = age <= limit + _STALE_EPS_S / self.period_s
        if not fresh and age <= float(self.widen_age_to_periods):
            self._widened = min(float(self.widen_age_to_periods), max(2.0 * limit, age))
            self.age_limit_max = max(self.age_limit_max, self._widened)
            self.counts["age_limit_widened"] += 1
            self.log_once("widened", f"commands arrive {age:.1f} periods old (above "
                          f"max_command_age_periods = {self.max_command_age_periods}): the "
                          f"loop is slow; command age limit widened to {self._widened:.1f} "
                          f"periods, at most widen_age_to_periods = "
                          f"{self.widen_age_to_periods} (counted, reported; logged once)")
            fresh = True
        if fresh:
            self._window_max = max(self._window_max, age)
        return fresh

    def reset(self) -> None:
        """A new run: fail-safe until the first valid command (counts kept)."""
        self.k_cmd: np.ndarray | None = None   # the last valid k (None: mode off)
        self.failsafe = True
        self.last_valid_t = 0.0
        self.last_stale_t = 0.0   # device time of the last stale command [s]
        self.holding = False      # past command_timeout_s, held for a late controller
        self._widened: float | None = None   # the widened limit [periods] (None: the base)
        self.age_limit_max = float(self.max_command_age_periods)  # widest used [periods]
        self._window_t0: float | None = None  # device time the narrowing window began [s]
        self._window_max = 0.0                # oldest applied command of the window [periods]
        self._answered: deque[float] = deque(maxlen=RATE_WINDOW)  # states answered [s]
        self.scaled = False       # past command_timeout_s, within the scaled silence time-out
        self._timed.reset()       # timed_commands: the commands held for their time

    # -- commands ------------------------------------------------------------
    def why_invalid(self, names: Sequence[str], k, mode: str,
                    planned_delay_s: float = 0.0) -> str | None:
        """Reason a command is invalid, or None.  Valid: a DamperCommand mode,
        one finite k_j per damper with 0 <= k_j <= k_max (k = 0 is the
        uncontrolled rig), names empty or the rig's, a finite planned delay
        >= 0 [s]."""
        if mode not in VALID_MODES:
            return f"mode {mode!r} is not one of {list(VALID_MODES)}"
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
        d = float(planned_delay_s)
        if not (np.isfinite(d) and d >= 0.0):
            return f"planned_delay_s {d!r} is not a finite delay >= 0 s"
        return None

    def counted_delay_s(self, planned_delay_s: float, now_t: float) -> float:
        """The part of a valid command's declared delay [s] that widens its
        age limit: the declaration, at most ``max_planned_delay_s`` (a larger
        one is capped: counted, logged once)."""
        d = float(planned_delay_s)
        cap = max(0.0, float(self.max_planned_delay_s))
        if d > 0.0:
            self.counts["planned_delay_commands"] += 1
        if d > cap:
            if cap > 0.0:
                self.counts["planned_delay_capped"] += 1
                self.log_once("delay_capped", f"a DamperCommand declares planned_delay_s = "
                              f"{d:g} s, more than max_planned_delay_s = {cap:g} s: its age "
                              f"limit is widened by {cap:g} s only (counted, logged once; "
                              f"t = {now_t:.4f} s)")
            return cap
        return d

    def is_stale(self, state_t: float, now_t: float, delay_s: float = 0.0) -> bool:
        """A command answering the state of time ``state_t`` [s] is stale at
        device time ``now_t`` [s]: more than ``age_limit`` periods old (the
        limit in effect, see the module doc; a late loop within
        ``widen_age_to_periods`` widens it instead), its age counted from
        ``state_t + delay_s`` (the counted part of a declared planned delay
        [s], ``counted_delay_s``)."""
        return not self._judge_age((now_t - state_t - delay_s) / self.period_s, now_t)

    def offer(self, *, names: Sequence[str], k, mode: str, state_t: float,
              now_t: float, planned_delay_s: float = 0.0) -> Verdict:
        """Take a command answering the state of ``state_t`` [s], arriving at
        device time ``now_t`` [s], its k planned for ``state_t +
        planned_delay_s`` (DamperCommand ``planned_delay_s`` [s], 0: none
        declared): apply it (valid), or count and log why not."""
        why = self.why_invalid(names, k, mode, planned_delay_s)
        if why is None and (not self._answered or state_t > self._answered[-1]):
            self._answered.append(state_t)
        delay = self.counted_delay_s(planned_delay_s, now_t) if why is None else 0.0
        if why is None and self.is_stale(state_t, now_t, delay):
            self.counts["stale"] += 1
            self.log_once("stale", f"ignored a stale DamperCommand answering t = "
                          f"{state_t:.4f} s at t = {now_t:.4f} s (older than the age limit "
                          f"{self.age_limit:g} periods, max_command_age_periods = "
                          f"{self.max_command_age_periods}, plus its planned delay "
                          f"{float(planned_delay_s):g} s counted up to max_planned_delay_s = "
                          f"{float(self.max_planned_delay_s):g} s; counted, logged once)")
            self.last_stale_t = now_t
            self.scaled = False    # heard: the silence is over
            return Verdict("stale", "stale")
        if why is not None:
            self.counts["rejected"] += 1
            self.log_once(why.split(" (")[0], f"rejected DamperCommand: {why}; keeping k = "
                          f"{self.k_text()} (rejected so far: {self.counts['rejected']})")
            return Verdict("rejected", why)
        # mode "off" is the paper's uncontrolled rig: k = 0, rings decoupled
        value = None if mode == MODE_OFF else np.asarray(k, dtype=float)
        self.last_valid_t = now_t
        self.counts["valid"] += 1
        self.holding = False
        self.scaled = False
        if self.timed_commands and not self._timed.offer(value, state_t + delay, now_t):
            self.counts["timed_holds"] += 1    # takes effect at its time (k_in_effect)
            return Verdict("valid")
        self._take(value)
        return Verdict("valid")

    def _take(self, value) -> None:
        """A valid command takes effect (k, or None: mode off)."""
        self.k_cmd = value
        if self.failsafe and self._taken:
            self.info("valid commands again: fail-safe released")
        self._taken = True
        self.failsafe = False
        self.holding = False
        self.scaled = False

    # -- the k in effect -----------------------------------------------------
    def k_in_effect(self, now_t: float) -> np.ndarray:
        """The k [N*m*s/rad] to apply over the period from device time
        ``now_t`` [s]: the off-state k_min in fail-safe (tripped here when no
        valid command came for ``command_timeout_s``), zeros for mode off,
        else the last valid command clipped to [k_min, k_max] (a held timed
        command takes effect first when its time has come)."""
        if self.timed_commands and self._timed.advance(now_t):
            self._take(self._timed.value)
        limit = None if self.failsafe else self._timed_out(now_t)
        if limit is not None:
            self.failsafe = True
            self.holding = False
            self.counts["failsafe_trips"] += 1
            self.warn(f"no valid DamperCommand for {now_t - self.last_valid_t:.3f} s "
                      f"(> {limit}): dampers to fail-safe k = {self.k_min.tolist()}")
        if self.failsafe:
            return self.k_min.copy()
        if self.k_cmd is None:
            return np.zeros_like(self.k_min)
        return np.minimum(np.maximum(self.k_cmd, self.k_min), self.k_max)

    def _slow_limit(self) -> bool:
        """A late controller gets ``slow_command_timeout_s`` (longer than
        ``command_timeout_s``)."""
        return float(self.slow_command_timeout_s) > float(self.command_timeout_s)

    def _timed_out(self, now_t: float) -> str | None:
        """The limit passed (its parameter's name), or None: no valid command
        for ``command_timeout_s`` and none heard at all (silence; stale ones
        count as heard) for that long, or, while stale commands keep
        arriving, none valid for ``slow_command_timeout_s``."""
        without_valid = now_t - self.last_valid_t
        if without_valid <= self.command_timeout_s:
            return None
        if not self._slow_limit():
            return "command_timeout_s"
        silence = now_t - max(self.last_valid_t, self.last_stale_t)
        limit = self.silence_timeout_s
        if silence > limit:
            return ("command_timeout_s (no command at all)" if limit <= self.command_timeout_s
                    else f"the scaled silence time-out {limit:.3f} s (no command at all)")
        if silence > self.command_timeout_s:   # silent, but within the scaled limit
            if not self.scaled:
                self.scaled = True
                self.counts["scaled_holds"] += 1
                self.log_once("scaled_hold", f"no DamperCommand for {silence:.3f} s at one "
                              f"command per {self.command_interval_periods:.1f} periods: "
                              f"the silence time-out is scaled to {limit:.3f} s (the lowered "
                              f"command rate; at most slow_command_timeout_s = "
                              f"{self.slow_command_timeout_s:g} s), k = {self.k_text()} held "
                              "(counted, reported; logged once)")
            return None
        if without_valid > self.slow_command_timeout_s:
            return "slow_command_timeout_s (only stale commands)"
        if not self.holding:   # alive, but later than the age limit: hold, count, say so
            self.holding = True
            self.counts["slow_holds"] += 1
            self.log_once("slow_hold", f"no valid DamperCommand for {without_valid:.3f} s, but "
                          f"stale ones keep arriving: the controller is late, not silent; "
                          f"k = {self.k_text()} held, fail-safe after slow_command_timeout_s = "
                          f"{self.slow_command_timeout_s:g} s (counted, reported; logged once)")
        return None

    def excuse(self, duration_s: float) -> None:
        """The device itself stalled for ``duration_s`` [s] (states that fell
        due together): the controller could not answer states that were not
        published yet, so that time does not count towards the time-out."""
        if not self.failsafe:
            self.last_valid_t += duration_s
            self.last_stale_t += duration_s

    def k_text(self) -> str:
        """The last valid command as text (for the log)."""
        return "off (0)" if self.k_cmd is None else str(self.k_cmd.tolist())
