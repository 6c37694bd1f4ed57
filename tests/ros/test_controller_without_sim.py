"""The controller side runs against a rig without the simulator installed.

A real-rig user installs mrdrive_msgs, mrdrive_common, mrdrive_core and
mrdrive_controller, not mrdrive_sim.  Here the installed estimator and
controller executables are started with every trace of mrdrive_sim removed
from their environment (AMENT_PREFIX_PATH, PYTHONPATH), and fed recorded
states one by one (lockstep): their commands must equal, bit for bit, those
of the batch core's controller on the same states.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np

from tests.ros.conftest import spin_until
from tests.timing import deadline as scaled

DURATION = 0.15  # s of the recorded start-up fed to the controller side


def _without_sim(env: dict) -> dict:
    out = dict(env)
    for key in ("AMENT_PREFIX_PATH", "PYTHONPATH", "CMAKE_PREFIX_PATH", "COLCON_PREFIX_PATH"):
        if key in out:
            out[key] = os.pathsep.join(p for p in out[key].split(os.pathsep)
                                       if "mrdrive_sim" not in p)
    return out


def test_controller_side_imports_without_the_simulator(ros_env):
    env = _without_sim(ros_env)
    code = ("import importlib.util, json, sys\n"
            "assert importlib.util.find_spec('mrdrive_sim') is None, 'mrdrive_sim importable'\n"
            "import mrdrive_controller.estimator_node, mrdrive_controller.controller_node\n"
            "import mrdrive_core.control.controllers, mrdrive_common.messages\n"
            # the rig driver too; its sim backend says that it is not installed
            "import mrdrive_driver.driver_node\n"
            "from mrdrive_driver.device.backend import backend_class\n"
            "try:\n"
            "    backend_class('sim'); sys.exit('the sim backend without mrdrive_sim')\n"
            "except ValueError as exc:\n"
            "    assert 'not installed' in str(exc), exc\n"
            "from ament_index_python.packages import get_packages_with_prefixes\n"
            "print(json.dumps(sorted(get_packages_with_prefixes())))\n")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=120, cwd="/")
    assert out.returncode == 0, out.stderr
    packages = json.loads(out.stdout.strip().splitlines()[-1])
    assert "mrdrive_controller" in packages and "mrdrive_sim" not in packages
    assert "mrdrive_driver" in packages


def test_estimator_and_controller_on_recorded_states(ros_env, supervisor, rclpy_node):
    from mrdrive_common import contract
    from mrdrive_common.messages import state_message, time_ns
    from mrdrive_core.control.controllers import control_setup
    from mrdrive_core.experiments import closed_loop
    from mrdrive_msgs.msg import DamperCommand, DriveState

    from mrdrive_core.model.rig import load_rig

    rig = load_rig("nominal")
    setup = control_setup(rig)
    trace, ctrl = closed_loop.run_mode(rig, "semi-active", duration_s=DURATION, setup=setup,
                                       output_rate_hz=1000.0)
    k_batch = np.array([k for _, k, _ in ctrl.log])

    supervisor.env = _without_sim(ros_env)
    procs = [supervisor.start("estimator", "mrdrive_controller", "estimator",
                              ros_args=["-p", "rig:=nominal"]),
             supervisor.start("controller", "mrdrive_controller", "controller",
                              ros_args=["-p", "rig:=nominal", "-p", "mode:=semi-active"])]
    node = rclpy_node
    pub = node.create_publisher(DriveState, contract.DRIVE_STATE, contract.STATE_QOS)
    answers = {}
    node.create_subscription(DamperCommand, contract.DAMPER_COMMAND,
                             lambda m: answers.setdefault(time_ns(m.state_stamp), list(m.k)),
                             contract.COMMAND_QOS)
    spin_until(node, lambda: pub.get_subscription_count() >= 1
               and node.count_publishers(contract.DAMPER_COMMAND) >= 1, 60.0,
               "the estimator and the controller (started without mrdrive_sim)")
    for i in range(len(k_batch)):
        msg = state_message(trace.sample(i), frame_id="nominal")
        key = time_ns(msg.header.stamp)
        deadline = time.monotonic() + scaled(20.0)
        while key not in answers:
            assert time.monotonic() < deadline, f"no command answered state {i}"
            pub.publish(msg)  # best effort: published again only if unanswered
            _spin_briefly(node, lambda: key in answers, 0.5)
    got = np.array([answers[time_ns(state_message(trace.sample(i)).header.stamp)]
                    for i in range(len(k_batch))])
    assert all(p.alive() for p in procs), [p.log_tail() for p in procs]
    assert np.array_equal(got, k_batch)
    codes = supervisor.stop_all()
    assert all(c == 0 for c in codes.values()), codes


def _spin_briefly(node, predicate, seconds: float) -> None:
    end = time.monotonic() + seconds
    while not predicate() and time.monotonic() < end:
        node.executor_for_test.spin_once(timeout_sec=0.01)
