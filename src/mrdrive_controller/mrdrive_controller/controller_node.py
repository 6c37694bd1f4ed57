"""Placeholder controller node: ExcitationSpectrum -> DamperCommand."""
import sys

from rclpy.node import Node

from mrdrive_msgs.msg import DamperCommand, ExcitationSpectrum
from mrdrive_sim.nodeutil import run_node


class ControllerNode(Node):
    def __init__(self):
        super().__init__("controller")
        self.pub = self.create_publisher(DamperCommand, "damper_command", 10)
        self.sub = self.create_subscription(ExcitationSpectrum, "excitation_spectrum",
                                            self.on_spectrum, 10)

    def on_spectrum(self, msg):
        out = DamperCommand()
        out.header.stamp = self.get_clock().now().to_msg()
        out.state_stamp = msg.header.stamp
        out.damper_names = ["damper_1", "damper_2"]
        out.k = [0.0, 0.0]
        out.mode = "off"
        self.pub.publish(out)


def main(args=None):
    sys.exit(run_node(ControllerNode, args))
