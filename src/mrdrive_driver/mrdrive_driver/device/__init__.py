"""ROS-free device side of the driver: the backend interface and the UDP link (no rclpy below here)."""
