"""mrdrive_common: the ROS 2 shell shared by every mrdrive node and a real-rig driver.

``contract`` (topic names, types, QoS, rates), ``params`` (declared, validated
parameters and the rig parameter), ``node_main`` (``run_node``, the runner:
init, spin, clean shutdown, exit codes) with what it applies (``executors``,
``drain``, ``qos_watch``, ``scheduling``, ``gc_freeze``) and
``config_errors``, ``messages`` (DriveState <-> the core's output schema),
and the ``recorder`` / ``replayer`` executables.
"""
__version__ = "0.2.0"
