"""`ros2 run mrdrive_sim plant`: the simulated rig.

The generic rig driver (:class:`mrdrive_driver.driver_node.DriverNode`)
with the ``sim`` backend (:class:`mrdrive_sim.backend.SimBackend`, the
ROS-free plant core behind the device protocol): publishes ``drive_state``
(mrdrive_msgs/DriveState), ``joint_states`` (sensor_msgs/JointState
mirror), ``/clock`` (the plant is the clock) and ``/diagnostics``;
subscribes ``damper_command`` (mrdrive_msgs/DamperCommand), each command
checked by the driver's command gate (docs/topic-contract.md).

Time modes
----------
lockstep : the plant advances one control period only when the command
    answering the last published state has arrived (or after
    ``lockstep_timeout_s`` of wall time, which it reports and counts).
    Deterministic: the same inputs give bit-identical commands.
realtime : the plant is paced to the wall clock, as the rig is.
"""
from __future__ import annotations

from mrdrive_common import contract
from mrdrive_common.joint_states import joint_state_mirror  # noqa: F401 (public here too)
from mrdrive_common.node_main import exit_process, run_node
from mrdrive_common.params import Param
from mrdrive_driver.driver_node import COMMON_PARAMS, DriverNode, time_mode_param

#: the simulator's own parameters (the SimBackend's), then the driver's
SIM_PARAMS = [
    Param("rig", "nominal", "rig file: name of an installed rig (nominal, reverse) or a path",
          read_only=True),
    Param("model", "hybrid", "structural model: hybrid (the paper's hybrid model in modal "
          "coordinates, eq. 8) or fem (the rod finite-element model, eq. 5)",
          choices=("hybrid", "fem"), read_only=True),
    Param("n_modes", 0, "number of modes incl. the rigid-body mode (0 = the model's default) [1]",
          lo=0, hi=64, read_only=True),
    Param("n_elements", 74, "FEM element count [1]", lo=2, hi=2000, read_only=True),
    time_mode_param("lockstep", ("lockstep", "realtime")),
    Param("control_period_s", contract.DEFAULT_CONTROL_PERIOD_S,
          "control period = state publishing period [s] (default 1e-3 = 1 kHz)",
          lo=1e-4, hi=0.1, read_only=True),
]
PARAMS = SIM_PARAMS + COMMON_PARAMS


class PlantNode(DriverNode):
    """The driver with the sim backend, as /plant (module doc)."""

    NAME = "plant"
    PARAMS = PARAMS
    SIM_TIME_WHY = ("the plant publishes /clock, it is the clock; with sim time its timers "
                    "would wait for itself (leave use_sim_time false)")

    def backend_spec(self) -> tuple[str, dict]:
        p = self.cfg
        return "sim", {name: p[name] for name in ("rig", "model", "n_modes", "n_elements",
                                                 "control_period_s")}

    @property
    def plant(self):
        """The plant core (None until configured)."""
        return None if self.backend is None else self.backend.plant


def main(args=None):
    exit_process(run_node(PlantNode, args))
