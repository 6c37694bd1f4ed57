"""Pacers: when the driver reads the next state (ROS-free).

lockstep (simulation only)
    After publishing the state of stamp t the device advances one period
    only when the command answering t has arrived (``answers``), or after
    ``timeout_s`` of wall time (``watch`` says "timeout", counted by the
    driver); after ``resend_s`` without an answer the same state is
    published once more ("resend", a lost best-effort message).  With
    ``command_every`` = N only every N-th state (step 0, N, 2N, ...) waits;
    the states between follow at once with k held.  Deterministic: the same
    inputs give bit-identical states.
realtime
    Keeps the period against the wall clock (``time.monotonic``, the steady
    clock): ``tick`` says how many periods fell due since the last state.
    After a stall the newest ``catch_up_states`` of them are published one
    after the other (late states), older ones are skipped (overruns), never
    time: the device stays paced like the rig.

Times in s; ``clock`` is injectable for tests (default ``time.monotonic``).
"""
from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from typing import Callable

#: how many tick figures (lateness, cost) the realtime pacer keeps
TICK_HISTORY = 100_000


class LockstepPacer:
    """The lockstep handshake and its watchdog (see the module doc)."""

    def __init__(self, *, command_every: int = 1, timeout_s: float = 2.0,
                 resend_s: float = 1.0, clock: Callable[[], float] = time.monotonic):
        self.command_every = int(command_every)
        self.timeout_s = float(timeout_s)
        self.resend_s = float(resend_s)
        self.clock = clock
        self.pending_ns: int | None = None   # the stamp waiting for its answer
        self.wait_since = clock()
        self._resent: int | None = None

    def published(self, step: int, stamp_ns: int) -> None:
        """State number ``step`` of stamp ``stamp_ns`` [ns] went out: wait for
        its answer when it is an N-th state."""
        self.pending_ns = stamp_ns if step % self.command_every == 0 else None
        self.wait_since = self.clock()

    def answers(self, stamp_ns: int) -> bool:
        """A command answering ``stamp_ns`` arrived: True when it releases the
        pending state (the caller advances, after ``release``)."""
        return self.pending_ns is not None and stamp_ns == self.pending_ns

    def release(self) -> None:
        """Nothing pending any more (an advance, or the run's end)."""
        self.pending_ns = None

    def resume(self) -> None:
        """After a pause (lifecycle deactivate/activate): the wait starts
        anew, the held wall time is no time-out."""
        self.wait_since = self.clock()

    def watch(self) -> tuple[bool, bool, float]:
        """(resend, timeout, waited [s]) for the pending state: resend once
        after ``resend_s``, give up after ``timeout_s``."""
        if self.pending_ns is None:
            return False, False, 0.0
        waited = self.clock() - self.wait_since
        resend = waited > self.resend_s and self._resent != self.pending_ns
        if resend:
            self._resent = self.pending_ns
        return resend, waited > self.timeout_s, waited


@dataclass(frozen=True)
class Tick:
    """One realtime tick: ``due`` periods fell due; ``skip`` of them (the
    oldest) are not published, ``publish`` are (``publish - 1`` late);
    ``late`` [s] how long after its due time the first of them was read;
    ``at`` [s] the tick's wall time."""

    at: float
    due: int
    skip: int
    publish: int
    late: float


#: states published after a stall, the newest (the driver's catch_up_states):
#: covers the 35-112 ms stalls measured on a 2-core VM at 1 ms (docs/performance.md)
CATCH_UP_STATES = 100


class RealtimePacer:
    """The realtime grid and its stall figures (see the module doc)."""

    def __init__(self, *, period_s: float, catch_up_states: int = CATCH_UP_STATES,
                 clock: Callable[[], float] = time.monotonic):
        self.period_s = float(period_s)
        self.catch_up = int(catch_up_states)
        self.clock = clock
        self.wall0 = clock()
        # lateness of each tick and its own wall time [s], to tell a late
        # wake-up (scheduling) from a slow tick (work) when states skip
        self.tick_late: deque[float] = deque(maxlen=TICK_HISTORY)
        self.tick_cost: deque[float] = deque(maxlen=TICK_HISTORY)

    def start(self, step: int) -> None:
        """Lay the grid so that state ``step`` is due now (a start, or a
        resume from the held step: device time resumes, not the pause)."""
        self.wall0 = self.clock() - step * self.period_s

    def tick(self, step: int, steps_left: int | None = None) -> Tick | None:
        """The tick after state ``step``: None when no period is due yet;
        ``steps_left`` bounds the states still to go (a run's duration)."""
        now = self.clock()
        due = int((now - self.wall0) / self.period_s + 1e-9) - step
        if due <= 0:
            return None
        late = now - self.wall0 - (step + 1) * self.period_s
        self.tick_late.append(late)
        if steps_left is not None:
            due = min(due, steps_left)
        publish = min(due, self.catch_up)
        return Tick(at=now, due=due, skip=due - publish, publish=publish, late=late)

    def done(self, tick: Tick) -> None:
        """The tick's work is done: keep its cost."""
        self.tick_cost.append(self.clock() - tick.at)
