"""The rig driver: device backends (``device``, ROS-free) and the generic driver node."""
