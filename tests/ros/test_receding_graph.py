"""Mode receding in the graph (issue 22, item 2): the receding-horizon law
from what a rig measures (the speeds, the tool's angle from its index mark,
the model run from the switch-on) in a lockstep run equals the batch core's
run bit for bit.  A short run and a short horizon (4 intervals, one
iteration per decision) keep it fast on a loaded machine; the tool's index
mark is put 0.3 rad ahead of the start (``sensing.tool_index_error_rad``)
so that the run passes it and the law measures the phase and replays its
observer inside the run.  Twice: with today's decision (the full model,
L-BFGS-B) and with a fast one (``horizon_fast``'s reduced model and
real-time iteration, law parameter ``decision``), whose reduced horizon
model switches to the measured phase too.  Both run the default lead of
4 ms ("auto"), and once more with a lead of 3 ms (law parameter
``lead_s``): the commands declare a planned delay that the plant's gate
waits for (``timed_commands``), as the batch core does
(``control.timing``), so the runs are still equal bit for bit."""
from __future__ import annotations

import numpy as np
import pytest

from tests.ros.conftest import assert_recording_equals_batch

DURATION = 0.3  # s of simulated start-up (as test_sensing_graph: its state count matches)
#: the decisions: today's (full) and a fast one, each on a 4-interval horizon
LAW_PARAMS = {"full": '{"decision": "full", "horizon": 4, "max_iter": 1}',
              "fast": '{"decision": "reduced-rti-motor-prep", "horizon": 4}',
              # a lead: each command declares planned_delay_s 3 ms, the plant's
              # gate holds it until then (timed_commands), the batch core too
              "lead": '{"decision": "reduced-rti-motor-prep", "horizon": 4, "lead_s": 0.003}'}
RIG_TEXT = """extends: nominal
name: nominal_index_test
sensing: {tool_index: true, tool_index_error_rad: 0.3}
"""


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("rig") / "nominal_index_test.yaml"
    path.write_text(RIG_TEXT)
    return path


@pytest.fixture(scope="module", params=sorted(LAW_PARAMS))
def recorded_receding(request, rig_file, tmp_path_factory):
    """A lockstep run of the installed graph in mode receding (own domain)."""
    from mrdrive_launch.graph import run_graph

    from tests.ros.conftest import claim_test_domain

    with claim_test_domain() as claim:
        run = run_graph(str(rig_file), "receding", DURATION,
                        tmp_path_factory.mktemp("receding"), domain_id=claim.domain_id,
                        controller_params={"law_params": LAW_PARAMS[request.param]},
                        # one recording per decision (the default name is the
                        # rig file's path, the same for both)
                        name=f"receding_{request.param}",
                        # a decision (the first one compiles the horizon's
                        # adjoint) may take longer than the default 2 s wait
                        # on a loaded machine: wait, do not step on or resend
                        plant_params={"lockstep_timeout_s": 600.0,
                                      "lockstep_resend_s": 300.0},
                        timeout_s=1800.0)  # a loaded machine
    return request.param, run


def _controller_statistics(log_dir) -> dict:
    """The controller's last statistics line of a run's logs."""
    from pathlib import Path

    from tests.ros.conftest import statistics_lines

    found = [st for f in sorted(Path(log_dir).glob("*.log"))
             for st in statistics_lines(f.read_text(errors="replace"), "controller")]
    assert found, f"no controller statistics line in {log_dir}"
    return found[-1]


def test_receding_lockstep_graph_equals_the_batch_run(rig_file, recorded_receding):
    """Lockstep through DDS = ``closed_loop.run_mode(rig, "receding")`` of the
    same law parameters, bit for bit (states, sensor angles, commands); the
    batch law saw the index and read the phase the misaligned mark gives
    (phi - k e, phi = 0, k = 2, e = 0.3 rad) to the accuracy of the
    integrated tool speed."""
    from mrdrive_core.experiments import closed_loop
    from mrdrive_core.io.runlog import read_run
    from mrdrive_core.model.rig import load_rig
    from mrdrive_core.optimal import horizon_fast

    decision, run = recorded_receding
    log = read_run(run.mcap)
    batch, ctrl = closed_loop.run_mode(load_rig(str(rig_file)), "receding",
                                       duration_s=DURATION, output_rate_hz=1000.0,
                                       measured=True, law_params=LAW_PARAMS[decision])
    assert isinstance(ctrl.law.law.law, horizon_fast.RTILaw) == (decision != "full")
    # the default lead ("auto": one 5 ms lag less one 1 ms period), or the given 3 ms
    assert ctrl.law.law.lead_periods == (3 if decision == "lead" else 4)
    assert set(log.command_modes) == {"receding"}
    assert_recording_equals_batch(log, batch, ctrl)
    # the controller's statistics line at stop: what its decisions cost, as many
    # decisions as the batch law made (lockstep: the same ones)
    cost = _controller_statistics(run.log_dir)["decision_cost"]["receding"]
    assert cost["decisions"] == ctrl.law.law.law.i > 0
    assert 0.0 < cost["cpu_p50_s"] <= cost["cpu_p99_s"] <= cost["cpu_max_s"]
    assert 0.0 < cost["wall_p50_s"] <= cost["wall_p99_s"] <= cost["wall_max_s"]
    est = ctrl.law.law.est
    assert est.index_t is not None and est.index_t < DURATION
    # the mark is 0.3 rad off the steps' zero: the law reads phi - k e = 0 - 2 * 0.3
    err = (est.phase_rad + 2 * 0.3 + np.pi) % (2 * np.pi) - np.pi
    assert abs(err) < 1e-3
    tool = list(log.sensor_names).index("tool")
    assert np.isfinite(log.sensor_angles[:, tool]).any()
    assert np.isnan(log.sensor_angles[0, tool])
