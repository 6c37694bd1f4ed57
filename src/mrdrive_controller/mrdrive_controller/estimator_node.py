"""Placeholder estimator node: DriveState -> ExcitationSpectrum."""
import sys

from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from mrdrive_msgs.msg import DriveState, ExcitationSpectrum
from mrdrive_sim.nodeutil import run_node


class EstimatorNode(Node):
    def __init__(self):
        super().__init__("estimator")
        self.pub = self.create_publisher(ExcitationSpectrum, "excitation_spectrum", 10)
        self.sub = self.create_subscription(DriveState, "drive_state", self.on_state,
                                            qos_profile_sensor_data)

    def on_state(self, msg):
        out = ExcitationSpectrum()
        out.header = msg.header
        self.pub.publish(out)


def main(args=None):
    sys.exit(run_node(EstimatorNode, args))
