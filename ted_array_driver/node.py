"""The driver node: ROS 2 shell around the estimation and control core."""

from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ted_array_driver.config import DRIVER_PARAMS, DriverConfig
from ted_array_driver.ros_params import declare_from_specs


class DriverNode(Node):
    """Talks to the 12 boards, estimates and controls every segment."""

    def __init__(self) -> None:
        super().__init__('ted_array_driver')
        self.config = DriverConfig.from_parameters(
            declare_from_specs(self, DRIVER_PARAMS, 'driver.yaml'))
        self.get_logger().info(
            f'driver up: CAN {self.config.can.interface}:{self.config.can.channel}')


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ted_array_driver driver``."""
    rclpy.init(args=args)
    node = None
    try:
        node = DriverNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
