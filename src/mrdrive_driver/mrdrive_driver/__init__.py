"""The rig driver: :mod:`mrdrive_driver.device` (ROS-free: backend protocol,
command gate, pacers) and :mod:`mrdrive_driver.driver_node` (the generic
lifecycle node behind the topic contract).  docs/rig-driver.md."""
