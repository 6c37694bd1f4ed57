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
    from mrdrive_common import contract
    from mrdrive_controller.estimator_node import EstimatorNode
    from mrdrive_msgs.msg import DamperCommand, ExcitationSpectrum
    from mrdrive_sim.plant_node import PlantNode

    graph.add(EstimatorNode, rig="nominal")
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
    plant = graph.add(PlantNode, rig="nominal", time_mode="realtime", control_period_s=period,
                      min_subscribers=1, discovery_s=0.5, command_timeout_s=60.0,
                      max_command_age_periods=max_age)
    graph.start()
    wait_for(lambda: plant.counts["valid"] >= 20, 90, "fresh commands")
    # (on a loaded machine some of the probe's own answers already come too
    # late here and are counted stale: the backlog is judged by the counts'
    # increments below, which hold at any speed)
    ctl["paused"] = True
    t_pause = plant.plant.t
    wait_for(lambda: plant.plant.t > t_pause + 0.4, 30, "0.4 s of plant time in the pause")
    t_resume = plant.plant.t
    # the backlog that is certainly older than the limit when it arrives
    old = [m for m in ctl["backlog"] if _t(m.header.stamp) < t_resume - 0.1]
    assert len(old) >= 20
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
    wait_for(lambda: plant.counts["valid"] > valid_before + 5, 30, "fresh commands again")
