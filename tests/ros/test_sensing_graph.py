"""Real sensing through the graph (issue 21, item 4): a rig file with
``sensing: {model: rig}`` makes the plant publish what the rig's instruments
read (docs/topic-contract.md, "Real sensing"): encoder speeds and angles,
the two torque meters, the coil currents of current-driven dampers, the
other fields empty; a lockstep run equals the batch core's bit for bit."""
from __future__ import annotations

import numpy as np
import pytest

from tests.ros.conftest import assert_recording_equals_batch

DURATION = 0.3  # s of simulated start-up
RIG = "nominal_bingham_sensed"


@pytest.fixture(scope="module")
def recorded_sensed(tmp_path_factory):
    """A lockstep feedback run of the bingham rig with real sensing (own domain)."""
    from mrdrive_launch.graph import run_graph

    from tests.ros.conftest import claim_test_domain

    with claim_test_domain() as claim:
        return run_graph(RIG, "feedback", DURATION, tmp_path_factory.mktemp("sensed"),
                         domain_id=claim.domain_id, timeout_s=900.0)  # a loaded machine


def test_sensed_plant_publishes_the_contract(recorded_sensed):
    """The recorded drive_state: sensor_names are the encoders, segment_names
    the torque meters, sensor_angles and coil_currents carried; damper
    torques, k_effective and stator currents empty, the drive torques NaN."""
    from mrdrive_core.io.channels import absent
    from mrdrive_core.io.runlog import read_run
    from mrdrive_core.model.rig import load_rig

    rig = load_rig(RIG)
    log = read_run(recorded_sensed.mcap)
    assert log.sensor_names == rig.sensing.encoders
    assert log.segment_names == rig.sensing.torque_meters
    assert log.schema.optional == ("coil_currents", "sensor_angles")
    for ch in ("damper_torques", "k_effective", "motor_currents", "motor_torque",
               "retarding_torque"):
        assert absent(log, ch), ch
    assert np.isfinite(log.sensor_angles).all() and np.isfinite(log.coil_currents).all()
    step = 2 * np.pi / rig.sensing.counts_per_rev
    n = log.sensor_angles / step
    assert np.allclose(n, np.round(n), rtol=0, atol=1e-6)   # whole counts
    assert log.coil_currents.max() > 0


def test_sensed_lockstep_graph_equals_the_batch_run(recorded_sensed):
    """Lockstep through DDS = the batch core's run of the same law with the
    same sensors (noise seed, counts, inverse model at the measured slip)."""
    from mrdrive_core.experiments import closed_loop
    from mrdrive_core.io.runlog import read_run
    from mrdrive_core.model.rig import load_rig

    log = read_run(recorded_sensed.mcap)
    batch, ctrl = closed_loop.run_mode(load_rig(RIG), "feedback", duration_s=DURATION,
                                       output_rate_hz=1000.0, measured=True)
    assert set(log.command_modes) == {"feedback"}
    assert_recording_equals_batch(log, batch, ctrl)
