"""The compiled estimator step + eq. 9 (``controllers.Eq9Step``) against
the nodes' path (``estimator.update`` then ``controllers.command_k``):
the same operations, so the same numbers to the last bit."""
from __future__ import annotations

import numpy as np
import pytest

from mrdrive_core.control import _eq9_kernel as kern
from mrdrive_core.control import controllers
from mrdrive_core.control import estimator as est
from mrdrive_core.io.channels import Sample
from mrdrive_core.model.rig import load_rig
from mrdrive_core.plant import plant as pl


@pytest.fixture(scope="module")
def setup():
    return controllers.control_setup(load_rig("nominal"))



def test_lines_bit_identical_to_the_estimators(setup):
    cfg = setup.estimator
    c = controllers.Eq9Step(setup, cfg).c
    sync = cfg.sync_speed_rad_s
    rng = np.random.default_rng(11)
    speeds = np.concatenate([rng.uniform(-0.1 * sync, 1.1 * sync, (300, 2)),
                             [[0.0, 0.0], [sync, 1e-7], [0.3 * sync, 1e-3],
                              [-sync, -5.0], [2 * sync, 2 * sync]]])
    le, lr = np.empty((2, 2)), np.empty((kern.MAX_LINES_R, 2))
    many = 0
    for m, r in speeds:
        s_ref, le_ref, lr_ref = est.excitation_lines(cfg, m, r)
        s, n_r = kern.excitation_lines_into(c, m, r, le, lr)
        assert s == s_ref and np.array_equal(le, le_ref)
        assert n_r == len(lr_ref) and np.array_equal(lr[:n_r], lr_ref)
        many = max(many, n_r)
    assert many > 1000          # a nearly standing tool: thousands of harmonics


def _measurements(rig, n=600):
    """(t, sensor speeds) of a start-up at 1 kHz, then faults a driver can send."""
    trace = pl.simulate(rig, duration_s=n * 1e-3, output_rate_hz=1000.0)
    rows = [(float(t), v.copy()) for t, v in zip(trace.t, trace.sensor_speeds)]
    last = rows[-1][0]
    v = rows[-1][1]
    bad = v.copy()
    bad[0] = np.nan
    inf = v.copy()
    inf[-1] = np.inf
    rows += [(last, v), (last - 0.01, v), (np.nan, v), (last + 1e-3, bad),
             (last + 2e-3, inf), (last + 3e-3, v[:1]), (last + 4e-3, None),
             (last + 5e-3, "x"), (last + 2.0, 10 * v), (last + 2.001, list(v))]
    return rows


def test_eq9_step_equals_update_then_command_k(setup):
    rig = load_rig("nominal")
    cfg = est.with_sensor_rows(setup.estimator, [s.name for s in rig.sensors])
    step = controllers.Eq9Step(setup, cfg)
    state = est.EstimatorState()
    for t, speeds in _measurements(rig):
        state, spec = est.update(cfg, state, t, speeds)
        k_ref = controllers.command_k(setup, "semi-active", spec.lines_e, spec.lines_r)
        slip = step(t, speeds)
        assert slip == spec.slip
        assert np.array_equal(step.state[1:], state.speeds)
        assert step.state[0] == state.t or (np.isnan(step.state[0]) and np.isnan(state.t))
        assert np.array_equal(step.k, k_ref), (t, step.k, k_ref)


def test_controller_commands_equal_the_nodes_path(setup):
    """The batch Controller (Eq9Step) against the estimator + controller
    nodes' calls on the same samples, every k."""
    rig = load_rig("nominal")
    trace = pl.simulate(rig, duration_s=0.3, output_rate_hz=1000.0,
                        controller=controllers.Controller(setup, "semi-active", log=False))
    ctl = controllers.Controller(setup, "semi-active", log=True)
    cfg = est.with_sensor_rows(setup.estimator, trace.sensor_names)
    state = est.EstimatorState()
    for i in range(len(trace.t)):
        row = trace.data[i]
        k = ctl(Sample(trace.schema, row))
        state, spec = est.update(cfg, state, controllers._message_time(trace.t[i]),
                                 trace.sensor_speeds[i])
        assert np.array_equal(k, controllers.command_k(setup, "semi-active",
                                                       spec.lines_e, spec.lines_r))
    assert ctl.state.t == state.t and np.array_equal(ctl.state.speeds, state.speeds)
