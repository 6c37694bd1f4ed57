"""The controller node's path for mode ``feedback``: DriveState -> k.

The law (:mod:`mrdrive_core.control.feedback`) needs the measured speeds of
every state, so in mode feedback the controller answers each ``drive_state``
itself (speeds only: ``sensor_names``, ``sensor_speeds``, ``ring_speeds``
and the stamp) through the same :class:`mrdrive_core.control.controllers.Controller`
the batch runs use; a lockstep run therefore gives bit-identical commands.
Like the estimator: a repeated stamp (a lockstep resend) is answered with
the previous command without stepping the observer, an older state is
dropped, and a jump back by more than 0.5 s is a new run (law reset).
"""
from __future__ import annotations

import numpy as np

from mrdrive_common.messages import time_ns, time_s
from mrdrive_core.control.controllers import Controller
from mrdrive_core.control.feedback import Measured, rig_design

#: a jump back in state time by more than this is a new run [s]
NEW_RUN_JUMP_S = 0.5


class StateFeedback:
    """``answer(msg) -> k or None`` for DriveState messages (None: an older
    state, dropped).  ``stale`` counts repeats and older states, ``resets``
    new runs."""

    def __init__(self, rig, setup=None):
        self.design = rig_design(rig)
        self.setup = setup
        self.ctrl = self._fresh()
        self.last_ns = None
        self.last_k = None
        self.stale = 0
        self.resets = 0

    def _fresh(self) -> Controller:
        """A new law (its observer at rest); law "spectral" also needs the
        node's ControlSetup for its eq. 9 base."""
        return Controller(self.setup, "feedback", log=False, design=self.design)

    def answer(self, msg):
        ns = time_ns(msg.header.stamp)
        if self.last_ns is not None and ns < self.last_ns - int(NEW_RUN_JUMP_S * 1e9):
            self.ctrl = self._fresh()
            self.last_ns = None
            self.resets += 1
        if self.last_ns is not None and ns <= self.last_ns:
            self.stale += 1
            return self.last_k if ns == self.last_ns else None
        self.last_ns = ns
        k = self.ctrl(Measured(time_s(msg.header.stamp), tuple(msg.sensor_names),
                               np.asarray(msg.sensor_speeds, dtype=float),
                               np.asarray(msg.ring_speeds, dtype=float)))
        self.last_k = k
        return k
