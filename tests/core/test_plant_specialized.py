"""The plant's kernels specialised to its structure (``Plant(specialize=True)``,
``_kernels.structure``) against the generic kernels: the same operations in
the same order, so the same states and rows to the bit (the energy balance
of the specialised plant: ``test_plant.py``)."""
from __future__ import annotations

import numpy as np
import pytest

from mrdrive_core.model.rig import load_rig
from mrdrive_core.plant import _kernels
from mrdrive_core.plant.plant import ClosedLoop, Plant


def _episode(plant):
    """A 60 ms controlled run with changing commands and an "off" stretch:
    (the final state, the rows)."""
    run = ClosedLoop(plant, duration_s=0.06, control_period_s=1e-3, output_rate_hz=10000.0)
    i = 0
    while not run.done:
        k = None if 20 <= i < 25 else np.array([0.5 + 0.3 * (i % 7), 9.0 - 0.2 * (i % 11)])
        run.step(k, 1)
        i += 1
    return run.plant.state, run.recording.rows[:run.recording.n].copy()


@pytest.mark.parametrize("rig_name", ["nominal", "nominal_bingham"])
def test_specialised_kernels_are_the_generic_ones_to_the_bit(rig_name):
    rig = load_rig(rig_name)
    got = {s: _episode(Plant(rig, specialize=s)) for s in (False, True)}
    assert np.array_equal(got[True][0], got[False][0])
    assert np.array_equal(got[True][1], got[False][1])
    p = Plant(rig, specialize=True)
    assert p._shape == _kernels.structure(p.params)
    assert Plant(rig)._shape is None


def test_params_of_another_structure_fall_back_to_matching_kernels():
    # a specialised plant given params of another structure (the load
    # switched off) rebuilds its kernels for them: as a plant built so
    rig = load_rig("nominal")
    p = Plant(rig, specialize=True)
    p.advance(0.002, [1.0, 1.0])          # kernels resolved for the first params
    p.params = p.params._replace(loadon=False)
    p.advance(0.01, [1.0, 1.0])
    q = Plant(rig, load_on=False)
    q.params = q.params._replace(loadon=True)
    q.advance(0.002, [1.0, 1.0])
    q.params = q.params._replace(loadon=False)
    q.advance(0.01, [1.0, 1.0])
    assert p._shape == _kernels.structure(p.params)
    assert np.array_equal(p.state, q.state)
