"""The tool's load phases: the ones laws are tuned on, the ones they are scored on.

A run is the start-up from standstill with the tool's load steps (eq. 12)
at an initial phase ``load.phase_rad`` (docs/models.md); 0 is the paper's
run, the row comparable with its figures.  The reverse rig's result
depends strongly on it (passive ranges over tens of points across phases),
so ``compare`` reports every law at phase 0 and as the mean, min and max
over ``SCORE_PHASES``.  Gains and settings are tuned on ``TUNING_PHASES``
only (``feedback_study``, ``receding_study``), and the two sets are
disjoint and without 0, so no scored run is a tuning run.

The supply's switch-on phase (``motor.supply_phase_rad``) is not a phase
to tune or score on: the balanced alpha-beta motor is invariant to it (a
rotation of the stator frame), a run switched on at another phase of the
supply is the same run to round-off (tests/core/test_supply_phase.py).

Units: rad.
"""
from __future__ import annotations

import math

#: the load phases of the tuning runs [rad]
TUNING_PHASES = (math.pi / 2.0, 3.0 * math.pi / 2.0)

#: the 8 load phases of the scoreboard [rad]: (2 j + 1) pi / 8, j = 0..7 (equally
#: spaced over a period of the steps, none of them 0 or a tuning phase)
SCORE_PHASES = tuple((2 * j + 1) * math.pi / 8.0 for j in range(8))


def load_phase_rig(rig, load_phase_rad: float):
    """``rig`` with the tool's steps at the initial phase ``load_phase_rad``
    [rad] (load key ``phase_rad``); nothing else changed."""
    from ..model.rig import with_parameters

    return with_parameters(rig, {"load.phase_rad": float(load_phase_rad)})
