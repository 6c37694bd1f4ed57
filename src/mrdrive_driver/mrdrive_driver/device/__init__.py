"""The device side of a rig driver, ROS-free (no rclpy below this package).

``backend``  the protocol a device (simulator, UDP link, a lab's DAQ) implements;
``gate``     the command gate: validation, staleness, timeout, fail-safe, counts;
``pacer``    lockstep and realtime pacing of the state loop;
``loop``     the three composed: what the driver node runs, minus ROS;
``protocol`` the UDP rig link, v1 (frames, CRC, sequence numbers; docs/rig-protocol.md);
``udp``      the ``udp`` backend: a rig's DAQ (or the virtual rig) over that link.

How to write a backend: docs/rig-driver.md.
"""
