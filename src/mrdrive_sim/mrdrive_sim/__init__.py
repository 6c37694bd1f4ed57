"""mrdrive_sim: the emulated drive-train rig (ROS-free core in ``core``)."""
__version__ = "0.1.0"
