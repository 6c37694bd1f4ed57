"""Timed commands: when a device applies a command its law planned for later (ROS-free).

A state law that plans for its own latency (mode receding's ``lead_s`` and
``delay_s``) declares, with each command, the delay after the answered
state that its k is planned for (DamperCommand ``planned_delay_s`` [s],
docs/topic-contract.md).  A command that arrives before that time is held
and takes effect at ``state_t + planned_delay_s``; one that arrives later
takes effect at once.  So a transport delay up to the planned one no
longer moves the instant a command acts: the law's plan is what the device
does, however the delay varies from command to command.

The rule, shared by the device's command gate (``mrdrive_driver.device.
gate``) and the batch core (``control.plugin.LawController``, and the
studies' delayed plants) so that a lockstep graph equals the batch run:

* a command answering a newer state supersedes every held command planned
  for its own effect time or later (a newer plan for those times);
* a held command takes effect at the first device time ``now_t`` with
  ``t_effect <= now_t + TIME_EPS_S``, i.e. over the period that starts
  there (the device holds k over each period);
* the value held is opaque here (k [N m s/rad], or None for mode off).

Times in s (device time: the state stamps).
"""
from __future__ import annotations

from collections import deque

import numpy as np

from ..io.channels import stamp_ns, stamp_time

#: the tolerance of a time comparison [s]: the stamps are whole ns
TIME_EPS_S = 1e-9

_NOTHING = object()


class TimedCommands:
    """Held commands and the one in effect (see the module doc).

    ``offer(value, t_effect, now_t)`` takes a command planned for
    ``t_effect`` [s] at device time ``now_t`` [s]; ``advance(now_t)``
    promotes the held ones that fell due and returns whether one did;
    ``value`` is the command in effect (``has_value`` False before the
    first); ``held`` counts the commands that waited for their time.
    """

    def __init__(self):
        self.pending: deque[tuple[float, object]] = deque()
        self.value = None
        self.has_value = False
        self.held = 0

    def reset(self) -> None:
        """A new run: nothing held, nothing in effect (``held`` kept)."""
        self.pending.clear()
        self.value = None
        self.has_value = False

    def offer(self, value, t_effect: float, now_t: float) -> bool:
        """A command planned for device time ``t_effect`` [s], arriving at
        ``now_t`` [s]: True when it takes effect at once (its time has come),
        False when it is held until then."""
        t_effect = float(t_effect)
        while self.pending and self.pending[-1][0] >= t_effect - TIME_EPS_S:
            self.pending.pop()          # superseded by the newer plan
        if t_effect <= float(now_t) + TIME_EPS_S:
            self.value, self.has_value = value, True
            return True
        self.pending.append((t_effect, value))
        self.held += 1
        return False

    def advance(self, now_t: float) -> bool:
        """Promote the held commands due at device time ``now_t`` [s] (the
        last of them takes effect); True when one did."""
        due = _NOTHING
        while self.pending and self.pending[0][0] <= float(now_t) + TIME_EPS_S:
            due = self.pending.popleft()[1]
        if due is _NOTHING:
            return False
        self.value, self.has_value = due, True
        return True


def planned_delay(law) -> float:
    """A law's ``planned_delay_s`` [s] after its last command (0 when it
    declares none, or something that is not a finite delay >= 0)."""
    try:
        d = float(getattr(law, "planned_delay_s", 0.0))
    except (TypeError, ValueError):
        return 0.0
    return d if np.isfinite(d) and d >= 0.0 else 0.0


#: the device's default bound on a declared delay [s] (the driver's and the
#: plant's ``max_planned_delay_s``): a longer declaration counts as this long
MAX_PLANNED_DELAY_S = 0.01


class TimedApply:
    """The batch core's device side of the rule: commands offered as they
    arrive, the k in effect read before each period.

    k0 : (n_d,) [N m s/rad] the k before the first command takes effect
    (the device's fail-safe k_min); max_planned_delay_s [s]: a longer
    declaration counts as this long (the device's bound)."""

    def __init__(self, k0, max_planned_delay_s: float = MAX_PLANNED_DELAY_S):
        self.k0 = np.asarray(k0, dtype=float).copy()
        self.cap = max(0.0, float(max_planned_delay_s))
        self.timing = TimedCommands()

    def offer(self, state_t: float, k, planned_delay_s: float, now_t: float) -> None:
        """A command answering the state of ``state_t`` [s], its k planned
        for ``planned_delay_s`` [s] after it, arriving at ``now_t`` [s]."""
        d = min(float(planned_delay_s), self.cap)
        self.timing.offer(None if k is None else np.array(k, dtype=float), state_t + d, now_t)

    def in_effect(self, now_t: float):
        """The k [N m s/rad] over the period from ``now_t`` [s] (None: mode
        off, k = 0)."""
        self.timing.advance(now_t)
        if not self.timing.has_value:
            return self.k0.copy()
        v = self.timing.value
        return None if v is None else v.copy()


class TimedDevice:
    """``callable(Sample) -> k`` for ``plant.simulate``: a controller's
    commands through a transport delay of ``delay_periods`` samples (the
    command answering sample i arrives at sample i + delay_periods) and then
    the timed rule, as the device applies them (a command planned for later
    than it arrives waits; one arriving late acts at once).

    ctrl : ``callable(Sample) -> k`` (untimed: ``plugin.LawController`` with
    ``timed=False``); law : the object whose ``planned_delay_s`` [s]
    declares each command's delay (None: none); k0 : the k before the
    first command acts [N m s/rad].  ``delay_periods``: the transport
    delay [periods]; ``queue``: the commands in transit."""

    def __init__(self, ctrl, law, k0, delay_periods: int = 0,
                 max_planned_delay_s: float = MAX_PLANNED_DELAY_S):
        self.ctrl, self.law = ctrl, law
        self.n = self.delay_periods = int(delay_periods)
        if self.n < 0:
            raise ValueError(f"delay_periods must be >= 0, not {delay_periods!r}")
        self.device = TimedApply(k0, max_planned_delay_s)
        self.queue: deque = deque()

    def __call__(self, sample):
        t = float(sample.t)
        k = self.ctrl(sample)
        d = planned_delay(self.law) if self.law is not None else 0.0
        self.queue.append((stamp_time(stamp_ns(t)), k, d))   # the stamp's time, as a node's
        while len(self.queue) > self.n:
            self.device.offer(*self.queue.popleft(), t)
        return self.device.in_effect(t)
