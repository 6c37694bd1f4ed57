"""Launch-free smoke tests of the workspace (foundation issue, item 9)."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.ros.conftest import spin_until

NODES = [("mrdrive_sim", "plant"), ("mrdrive_common", "recorder"),
         ("mrdrive_common", "replayer"), ("mrdrive_controller", "estimator"),
         ("mrdrive_controller", "controller")]


@pytest.mark.parametrize("package,executable", NODES)
def test_executable_resolves_like_ros2_run(ros_env, package, executable):
    """`ros2 run` looks up <prefix>/lib/<pkg>/<exe> through ament_index_python."""
    from ament_index_python.packages import get_package_prefix, get_resource

    from mrdrive_launch.supervisor import executable_path

    prefix = get_package_prefix(package)
    assert prefix.endswith(os.path.join("ros2_ws", "install", package))
    get_resource("packages", package)  # registered in the ament index
    path = executable_path(package, executable)
    assert path == Path(prefix) / "lib" / package / executable
    assert os.access(path, os.X_OK)


def test_installed_executables_exchange_custom_messages(supervisor, rclpy_node):
    """plant -> estimator -> controller -> plant: the loop closes over DDS."""
    from rclpy.qos import qos_profile_sensor_data

    from mrdrive_msgs.msg import DamperCommand, DriveState

    states, commands = [], []
    rclpy_node.create_subscription(DriveState, "drive_state", states.append,
                                   qos_profile_sensor_data)
    rclpy_node.create_subscription(DamperCommand, "damper_command", commands.append, 10)
    procs = [supervisor.start(exe, pkg, exe) for pkg, exe in
             [("mrdrive_sim", "plant"), ("mrdrive_controller", "estimator"),
              ("mrdrive_controller", "controller")]]
    spin_until(rclpy_node, lambda: states, 180.0, "a DriveState from the plant executable")
    spin_until(rclpy_node, lambda: commands, 120.0, "a DamperCommand from the controller")
    spin_until(rclpy_node, lambda: any(len(s.k_effective) for s in states), 120.0,
               "the plant to apply a command (loop closed)")
    assert all(p.alive() for p in procs), [p.log_tail() for p in procs]
    codes = supervisor.stop_all()
    assert all(c == 0 for c in codes.values()), (codes, [p.log_tail() for p in procs])
