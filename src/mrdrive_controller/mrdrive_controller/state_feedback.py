"""The controller node's path for state laws (mode feedback, state plug-ins): DriveState -> k.

A law that wants states (``wants = "state"``, :mod:`mrdrive_core.control.plugin`)
is answered by the controller from each ``drive_state`` itself: it gets a
``Measured`` of the state (``sensor_names``, ``sensor_speeds``,
``ring_speeds`` and the stamp), through the same ``LawRunner`` the batch
core's ``LawController`` uses, so a lockstep run gives bit-identical
commands.  Like the estimator: a repeated stamp (a lockstep resend) is
answered with the previous command without stepping the law, an older state
is dropped, and a jump back by more than 0.5 s is a new run (the law's
``reset``).
"""
from __future__ import annotations

import numpy as np

from mrdrive_common.messages import time_ns, time_s
from mrdrive_core.control.plugin import LawRunner, Measured

#: a jump back in state time by more than this is a new run [s]
NEW_RUN_JUMP_S = 0.5


class StateAnswers:
    """``answer(msg) -> k or None`` for DriveState messages (None: an older
    state, dropped), from a state law's ``LawRunner``.  ``stale`` counts
    repeats and older states, ``resets`` new runs."""

    def __init__(self, runner: LawRunner):
        self.runner = runner
        self.last_ns = None
        self.last_k = None
        self.stale = 0
        self.resets = 0

    def answer(self, msg):
        ns = time_ns(msg.header.stamp)
        if self.last_ns is not None and ns < self.last_ns - int(NEW_RUN_JUMP_S * 1e9):
            self.runner.reset()
            self.last_ns = None
            self.resets += 1
        if self.last_ns is not None and ns <= self.last_ns:
            self.stale += 1
            return self.last_k if ns == self.last_ns else None
        self.last_ns = ns
        k = self.runner(Measured(time_s(msg.header.stamp), tuple(msg.sensor_names),
                                 np.asarray(msg.sensor_speeds, dtype=float),
                                 np.asarray(msg.ring_speeds, dtype=float),
                                 np.asarray(msg.sensor_angles, dtype=float)))
        self.last_k = k
        return k
