"""Deadlines of the suite, scaled to the machine (issue 24: a suite that
passes on a busy machine).

A test waits on an event (a message, a process exit, a file) and fails only
at a deadline; no test asserts how fast something happened (timing goes in
bench/).  A deadline is the time the wait takes on a quiet 2-core machine
with a wide margin, times :func:`slowdown`:

* ``MRDRIVE_TEST_SLOWDOWN`` (a number >= 1), when set: e.g. 3 for the loaded
  pass of ``.ci/run``;
* times the measured load: 1 + the 1-minute load average per core, read at
  each call (a machine at load 13 on 2 cores waits 7.5 times longer).

A longer deadline never makes a test pass that should fail: it only waits
longer before failing.
"""
from __future__ import annotations

import os

ENV = "MRDRIVE_TEST_SLOWDOWN"


def configured_slowdown() -> float:
    """``MRDRIVE_TEST_SLOWDOWN`` as a number >= 1 (1 when unset)."""
    text = os.environ.get(ENV, "").strip()
    if not text:
        return 1.0
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{ENV}={text!r}: not a number") from None
    if not value >= 1.0 or value == float("inf"):
        raise ValueError(f"{ENV}={text!r}: must be a finite number >= 1")
    return value


def load_slowdown() -> float:
    """1 + the 1-minute load average per core (1 where it cannot be read)."""
    try:
        load = os.getloadavg()[0]
    except OSError:
        return 1.0
    return 1.0 + max(0.0, load) / (os.cpu_count() or 1)


def slowdown() -> float:
    """The factor every deadline of the suite is multiplied by [1]."""
    return configured_slowdown() * load_slowdown()


def deadline(seconds: float) -> float:
    """``seconds`` (a wait on a quiet machine, with margin) scaled to this one [s]."""
    return seconds * slowdown()
