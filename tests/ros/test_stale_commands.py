"""No stale commands (issue 14, item 5): the plant ignores, and counts, a
command answering a state older than ``max_command_age_periods`` control
periods, so a controller resumed after a pause cannot replay its backlog."""
from __future__ import annotations

from tests.ros.conftest import wait_for

K_GOOD, K_BACKLOG = [1.0, 1.5], [2.0, 2.5]


def _answer(spectrum, k):
    from mrdrive_msgs.msg import DamperCommand

    c = DamperCommand()
    c.state_stamp = spectrum.header.stamp
    c.damper_names = ["damper_1", "damper_2"]
    c.k = [float(v) for v in k]
    c.mode = "semi-active"
    return c


def _t(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def test_a_resumed_controller_cannot_replay_its_backlog(graph):
    """A controller (the probe) answers, pauses 0.4 s while spectra keep
    coming, then answers the whole backlog at once: every answer older than
    the limit is ignored and counted, the k in effect stays the last fresh one."""
    from rclpy.parameter import Parameter

    from mrdrive_common import contract
    from mrdrive_controller.estimator_node import EstimatorNode
    from mrdrive_msgs.msg import DamperCommand, ExcitationSpectrum
    from mrdrive_sim.plant_node import PlantNode

    # one spectrum per state at any speed (no graceful lowering of the rate)
    graph.add(EstimatorNode, rig="nominal", max_decimation=1)
    probe = graph.probe()
    pub = probe.create_publisher(DamperCommand, contract.DAMPER_COMMAND, contract.COMMAND_QOS)
    ctl = {"paused": False, "backlog": []}

    def on_spectrum(msg):
        if ctl["paused"]:
            ctl["backlog"].append(msg)
        else:
            pub.publish(_answer(msg, K_GOOD))

    probe.create_subscription(ExcitationSpectrum, contract.EXCITATION_SPECTRUM, on_spectrum,
                              contract.SPECTRUM_QOS)
    period, max_age = 5e-3, 4.0
    # the probe's own answers are never too old while it answers (on a loaded
    # machine this process answers tens of ms late, and all of them were
    # stale: 4121 of 4121 at load 19); the limit applies to the backlog
    no_limit = [Parameter("max_command_age_periods", value=1e5)]
    plant = graph.add(PlantNode, rig="nominal", time_mode="realtime", control_period_s=period,
                      min_subscribers=1, discovery_s=0.5, command_timeout_s=60.0,
                      max_command_age_periods=1e5)
    graph.start()
    wait_for(lambda: plant.counts["valid"] >= 20, 90, "fresh commands")
    ctl["paused"] = True
    # paused until 20 spectra are over 0.1 s (20 periods) of plant time old:
    # counted, not timed (a realtime plant too slow for real time skips states,
    # and 0.4 s of plant time gave 19 at load 15)
    wait_for(lambda: sum(_t(m.header.stamp) < plant.plant.t - 0.1
                         for m in list(ctl["backlog"])) >= 20, 60,
             "20 spectra in the backlog older than 0.1 s of plant time")
    t_resume = plant.plant.t
    # the backlog that is certainly older than the limit when it arrives
    old = [m for m in ctl["backlog"] if _t(m.header.stamp) < t_resume - 0.1]
    assert len(old) >= 20
    # the limit, fixed (no widening for a slow loop): the backlog is over 20
    # periods old, five times the limit
    assert all(r.successful for r in plant.set_parameters([
        Parameter("max_command_age_periods", value=max_age),
        Parameter("widen_age_to_periods", value=max_age)]))
    valid_before, stale_before = plant.counts["valid"], plant.counts["stale"]
    # one by one (the command QoS keeps the last 10: a burst would lose some
    # on the way, which is not what is tested here)
    for i, m in enumerate(old):
        pub.publish(_answer(m, K_BACKLOG))
        wait_for(lambda: plant.counts["stale"] + plant.counts["valid"]
                 - stale_before - valid_before > i, 30, "the backlog answer to be handled")
    assert plant.counts["stale"] - stale_before == len(old)
    assert plant.counts["valid"] == valid_before
    assert plant.k_cmd.tolist() == K_GOOD  # the replayed answers never took effect
    # resumed for real: fresh answers are taken again
    ctl["paused"] = False
    assert all(r.successful for r in plant.set_parameters(no_limit))
    wait_for(lambda: plant.counts["valid"] > valid_before + 5, 30, "fresh commands again")
