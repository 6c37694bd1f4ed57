"""Placeholder plant node (replaced by the real plant in the node-graph work)."""
import sys

from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from mrdrive_msgs.msg import DamperCommand, DriveState
from mrdrive_sim.nodeutil import run_node


class PlantNode(Node):
    def __init__(self):
        super().__init__("plant")
        self.pub = self.create_publisher(DriveState, "drive_state", qos_profile_sensor_data)
        self.sub = self.create_subscription(DamperCommand, "damper_command", self.on_cmd, 10)
        self.k = []
        self.timer = self.create_timer(0.01, self.tick)

    def on_cmd(self, msg):
        self.k = list(msg.k)

    def tick(self):
        msg = DriveState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.sensor_names = ["motor", "tool"]
        msg.sensor_speeds = [0.0, 0.0]
        msg.k_effective = self.k
        self.pub.publish(msg)


def main(args=None):
    sys.exit(run_node(PlantNode, args))
