"""ROS-free physics and numerics of the mrdrive test rig.

Nothing in this package (or in ``mrdrive_controller.core``) imports rclpy;
``tests/core/test_ros_free.py`` enforces that.
"""
