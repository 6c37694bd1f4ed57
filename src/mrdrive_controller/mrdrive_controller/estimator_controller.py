"""`ros2 run mrdrive_controller estimator_controller`: both nodes, one process.

The estimator and the controller node exactly as their own executables run
them (same parameters, same topics: the spectrum still travels over
``excitation_spectrum``, so the recorder sees it), built one after the
other and spun by one executor.  One process fewer in the loop: one
wake-up and context switch less per state on a machine with few cores
(measured in docs/performance.md).  ``--ros-args -p`` parameters apply to
both nodes (each declares its own: ``rig`` both, ``decimation`` the
estimator, ``mode`` the controller).
"""
from __future__ import annotations

from mrdrive_common.node_main import exit_process, run_node
from mrdrive_controller.controller_node import ControllerNode
from mrdrive_controller.estimator_node import EstimatorNode


def main(args=None):
    exit_process(run_node(EstimatorNode, args, ControllerNode))
