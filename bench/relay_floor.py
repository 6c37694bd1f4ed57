"""The rclpy floor of a 3-process closed loop: relays that compute nothing.

Three processes relay the graph's three message types with the contract's
QoS: ``plant`` publishes a DriveState (and its /clock) -> ``estimator``
answers with an ExcitationSpectrum of the same stamp -> ``controller``
answers with a DamperCommand -> ``plant``, which publishes the next state
only when the loop has closed.  The messages have the sizes of the real
ones (built once, before the loop, from the nominal rig's plant and
estimator); each process spins a SingleThreadedExecutor (``--executor
events``: rclpy's EventsExecutor) and does nothing else.  The plant prints one JSON line: loops, loop latency p50/p99 [s],
loops per wall second, and every process its CPU time per loop [s].

Usage (bench/bench_graph.py starts it; by hand, one domain, three shells):
    python bench/relay_floor.py estimator|controller [--seconds 30]
    python bench/relay_floor.py plant --loops 2000
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def _messages(rig: str = "nominal"):
    """A DriveState, ExcitationSpectrum and DamperCommand of the real sizes."""
    from mrdrive_common.messages import command_message, spectrum_message, state_message
    from mrdrive_core.control import estimator as est
    from mrdrive_core.control.controllers import estimator_config
    from mrdrive_core.model.rig import load_rig
    from mrdrive_core.plant.plant import Plant

    r = load_rig(rig)
    plant = Plant(r, kernel="numpy")
    state = state_message(plant.sample(), frame_id=r.name)
    cfg = est.with_sensor_rows(estimator_config(r), tuple(state.sensor_names))
    st, spec = est.update(cfg, est.EstimatorState(), 0.0, list(state.sensor_speeds))
    spectrum = spectrum_message(state.header, spec, cfg.supply_hz, st.speeds, frame_id=r.name)
    names = [d.name for d in r.dampers]
    command = command_message(state.header.stamp, state.header.stamp, names,
                              [d.k_min for d in r.dampers], "semi-active", frame_id=r.name)
    return state, spectrum, command


def run(role: str, loops: int, seconds: float, executor: str = "single") -> int:
    import numpy as np
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from mrdrive_common import contract
    from mrdrive_common.diagnostics import MessageCost
    from mrdrive_msgs.msg import DamperCommand, DriveState, ExcitationSpectrum
    from rosgraph_msgs.msg import Clock

    state, spectrum, command = _messages()
    rclpy.init()
    node = rclpy.create_node(f"floor_{role}")
    if executor == "events":
        from rclpy.experimental import EventsExecutor

        ex = EventsExecutor()
    else:
        ex = SingleThreadedExecutor()
    ex.add_node(node)
    cost = MessageCost()  # CPU time from the first to the last message

    if role == "estimator":
        pub = node.create_publisher(ExcitationSpectrum, contract.EXCITATION_SPECTRUM,
                                    contract.SPECTRUM_QOS)

        def on_msg(msg):
            spectrum.header.stamp = msg.header.stamp
            pub.publish(spectrum)
        node.create_subscription(DriveState, contract.DRIVE_STATE, cost.wrap(on_msg),
                                 contract.STATE_SUB_QOS)
    elif role == "controller":
        pub = node.create_publisher(DamperCommand, contract.DAMPER_COMMAND, contract.COMMAND_QOS)

        def on_msg(msg):
            command.state_stamp = msg.header.stamp
            pub.publish(command)
        node.create_subscription(ExcitationSpectrum, contract.EXCITATION_SPECTRUM,
                                 cost.wrap(on_msg),
                                 contract.SPECTRUM_QOS)
    if role in ("estimator", "controller"):
        import signal

        stop = []
        signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
        end = time.monotonic() + seconds
        while time.monotonic() < end and not stop:
            ex.spin_once(timeout_sec=0.1)
        cpu = cost.cpu_last - cost.cpu_first if cost.cpu_first is not None else 0.0
        print(json.dumps({"role": role, "messages": cost.meter.total,
                          "cpu_per_message_s": cpu / max(1, cost.meter.total)}), flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
        return 0

    # the plant: publish, wait for the answer, repeat
    pub_s = node.create_publisher(DriveState, contract.DRIVE_STATE, contract.STATE_QOS)
    pub_c = node.create_publisher(Clock, contract.CLOCK, contract.CLOCK_QOS)
    answered = []
    node.create_subscription(DamperCommand, contract.DAMPER_COMMAND, answered.append,
                             contract.COMMAND_QOS)
    t0 = time.monotonic()
    while not (node.count_subscribers(contract.DRIVE_STATE) >= 1
               and node.count_publishers(contract.DAMPER_COMMAND) >= 1):
        ex.spin_once(timeout_sec=0.05)
        if time.monotonic() - t0 > 60:
            print(json.dumps({"error": "relays not discovered"}))
            return 1
    time.sleep(1.0)  # let the estimator -> controller match settle
    ex.spin_once(timeout_sec=0.0)
    lat, lost = [], 0
    wall0, cpu0 = time.monotonic(), time.process_time()
    for i in range(loops):
        answered.clear()
        state.header.stamp.sec, state.header.stamp.nanosec = i // 1000, (i % 1000) * 1_000_000
        t = time.monotonic()
        pub_c.publish(Clock(clock=state.header.stamp))
        pub_s.publish(state)
        while not answered:
            ex.spin_once(timeout_sec=0.5)
            if not answered and time.monotonic() - t > 0.5:
                lost += 1
                break
        lat.append(time.monotonic() - t)
    wall = time.monotonic() - wall0
    cpu = time.process_time() - cpu0
    a = np.asarray(lat)
    print(json.dumps({"loops": loops, "lost": lost, "latency_p50_s": float(np.percentile(a, 50)),
                      "latency_p99_s": float(np.percentile(a, 99)), "loops_per_s": loops / wall,
                      "plant_cpu_per_loop_s": cpu / loops}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("role", choices=("plant", "estimator", "controller"))
    ap.add_argument("--loops", type=int, default=2000)
    ap.add_argument("--seconds", type=float, default=60.0, help="relays: lifetime [s]")
    ap.add_argument("--executor", default="single", choices=("single", "events"),
                    help="single (the floor's definition) or rclpy's EventsExecutor")
    a = ap.parse_args()
    return run(a.role, a.loops, a.seconds, a.executor)


if __name__ == "__main__":
    sys.exit(main())
