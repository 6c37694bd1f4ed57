"""Start-to-ready time of each node, cold and warm caches, one at a time.

A node is *ready* when it answers its first message: the estimator its first
DriveState with an ExcitationSpectrum, the controller (semi-active) its
first ExcitationSpectrum with a DamperCommand, the plant (lockstep, waiting
for one subscriber) publishes its first DriveState.  The time runs from
starting the installed executable (the supervisor, as ``mrdrive run`` does)
to receiving that answer in this probe process, which publishes the input
every 20 ms and is discovered by the node like any peer.

*cold*: ``MRDRIVE_CACHE`` an empty directory (numba compiles the plant
kernels and eq. 9, the FRF tables and the passive optimum are built);
*warm*: the same directory again (everything loaded from it).  The plant
also needs a DamperCommand publisher before it switches the motor on; the
probe provides one (it waits 0.3 s once its peers are seen, and
``discovery_s`` after its creation, both part of its start-up).

Usage: source scripts/env.sh && python bench/bench_startup.py [--repeat 2] [--json]
(DDS stays on loopback, on a ROS domain claimed for the bench).
Row ``plant_no_window`` is the plant with ``discovery_s:=0``: what the
duplicate-plant guard's wait costs (``bench/bench_discovery.py`` measures
how long that wait must be).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

NODES = {  # name: (package, executable, parameters, input topic, output topic)
    "estimator": ("mrdrive_controller", "estimator", ["rig:=nominal"],
                  "drive_state", "excitation_spectrum"),
    "controller": ("mrdrive_controller", "controller", ["rig:=nominal", "mode:=semi-active"],
                   "excitation_spectrum", "damper_command"),
    "plant": ("mrdrive_sim", "plant", ["rig:=nominal", "time_mode:=lockstep",
                                       "duration_s:=0.05", "min_subscribers:=1"],
              "damper_command", "drive_state"),   # (a command publisher, no messages)
    # the same without the duplicate-plant guard's discovery window (issue 15):
    # what the window costs in start-up
    "plant_no_window": ("mrdrive_sim", "plant", ["rig:=nominal", "time_mode:=lockstep",
                                                 "duration_s:=0.05", "min_subscribers:=1",
                                                 "discovery_s:=0.0"],
                        "damper_command", "drive_state"),
}


def _inputs():
    from mrdrive_msgs.msg import DriveState, ExcitationSpectrum

    st = DriveState()
    st.header.frame_id = "nominal"
    st.sensor_names = ["motor", "tool"]
    st.sensor_speeds = [150.0, 149.0]
    sp = ExcitationSpectrum()
    sp.header.frame_id = "nominal"
    sp.frequencies = [60.0, 2.4, 47.4]
    sp.electric_torque_spectrum = [10.0, 5.0, 0.0]
    sp.retarding_torque_spectrum = [0.0, 0.0, 8.0]
    sp.slip, sp.supply_frequency, sp.motor_speed, sp.tool_speed = 0.04, 60.0, 150.0, 149.0
    return {"drive_state": (DriveState, st), "excitation_spectrum": (ExcitationSpectrum, sp)}


def cpu_seconds(pid: int) -> float:
    """CPU time (user + system) a process has used so far [s] (Linux)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def time_to_ready(node, name: str, env: dict, log_dir: Path,
                  timeout: float = 90.0) -> tuple[float, float, float]:
    """Seconds from starting node ``name`` to its subscription to the input
    topic being seen here, to its first answer, and the CPU seconds the node
    used until then (less sensitive to a loaded machine than wall time)."""
    import rclpy
    from mrdrive_launch.supervisor import Supervisor
    from mrdrive_common import contract
    from mrdrive_msgs.msg import DamperCommand, DriveState, ExcitationSpectrum

    pkg, exe, params, topic_in, topic_out = NODES[name]
    types = {"drive_state": DriveState, "excitation_spectrum": ExcitationSpectrum,
             "damper_command": DamperCommand}
    got = []
    sub = node.create_subscription(types[topic_out], topic_out, lambda m: got.append(m),
                                   contract.qos_for(topic_out))
    inputs = _inputs()
    typ, msg = inputs.get(topic_in, (DamperCommand, None))
    pub = node.create_publisher(typ, topic_in, contract.qos_for(topic_in))
    sup = Supervisor(env=env, log_dir=log_dir)
    ros_args = [a for p in params for a in ("-p", p)]
    t0 = time.monotonic()
    m = sup.start(name, pkg, exe, ros_args=ros_args)
    i = 0
    t_sub = None
    try:
        while not got:
            if t_sub is None and node.count_subscribers(topic_in) >= 1:
                t_sub = time.monotonic() - t0
            if time.monotonic() - t0 > timeout or not m.alive():
                raise RuntimeError(f"{name} not ready after {time.monotonic() - t0:.1f} s:\n"
                                   f"{m.log_tail()}")
            if msg is not None:
                i += 1
                msg.header.stamp.sec, msg.header.stamp.nanosec = 1 + i // 1000, (i % 1000) * 10 ** 6
                pub.publish(msg)
            rclpy.spin_once(node, timeout_sec=0.02)
        t_ans = time.monotonic() - t0
        return (t_sub if t_sub is not None else t_ans), t_ans, cpu_seconds(m.proc.pid)
    finally:
        sup.stop_all()
        node.destroy_subscription(sub)
        node.destroy_publisher(pub)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2, help="warm starts per node")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from mrdrive_launch.domains import claim_domain
    from mrdrive_launch.supervisor import loopback_env

    claim = claim_domain(200, 230)
    os.environ["ROS_DOMAIN_ID"] = str(claim.domain_id)
    import rclpy

    rclpy.init()
    node = rclpy.create_node("startup_probe")
    cache = Path(tempfile.mkdtemp(prefix="mrdrive-cache-"))
    logs = Path(tempfile.mkdtemp(prefix="mrdrive-startup-"))
    env = loopback_env(claim.domain_id)
    env["MRDRIVE_CACHE"] = str(cache)
    out = {"domain_id": claim.domain_id, "cache": str(cache), "nodes": {}}
    try:
        for name in NODES:
            cold = time_to_ready(node, name, env, logs / f"{name}-cold")
            warm = [time_to_ready(node, name, env, logs / f"{name}-warm{i}")
                    for i in range(args.repeat)]
            out["nodes"][name] = {"cold_subscribed_s": cold[0], "cold_ready_s": cold[1],
                                  "cold_cpu_s": cold[2],
                                  "warm_subscribed_s": [w[0] for w in warm],
                                  "warm_ready_s": [w[1] for w in warm],
                                  "warm_cpu_s": [w[2] for w in warm]}
            print(f"{name}: cold {cold[0]:.2f} / {cold[1]:.2f} / {cold[2]:.2f} s, warm "
                  + ", ".join(f"{w[0]:.2f} / {w[1]:.2f} / {w[2]:.2f}" for w in warm)
                  + " s (subscribed / ready / CPU until ready)", file=sys.stderr)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        claim.close()
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{'node':<12}{'cold subscribed':>16}{'ready':>7}{'CPU':>6}"
          f"{'warm subscribed':>17}{'ready':>7}{'CPU':>6}   [s], warm: best of {args.repeat}")
    for name, r in out["nodes"].items():
        print(f"{name:<12}{r['cold_subscribed_s']:>16.2f}{r['cold_ready_s']:>7.2f}"
              f"{r['cold_cpu_s']:>6.2f}{min(r['warm_subscribed_s']):>17.2f}"
              f"{min(r['warm_ready_s']):>7.2f}{min(r['warm_cpu_s']):>6.2f}")
    print("subscribed = its subscription to the input is seen here; ready = it answered "
          f"its first input (plant: its first state); logs in {logs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
