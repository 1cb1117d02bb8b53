"""The driver node: ROS 2 shell around the estimation and control core."""

from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ted_array_driver.config import ParamSpec, check_parameters
from ted_array_driver.ros_params import declare_from_specs

DRIVER_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('can_interface', 'str', 'python-can interface (socketcan, virtual, udp_multicast)',
              read_only=True),
    ParamSpec('can_channel', 'str', 'python-can channel (can0 on the robot)', read_only=True),
    ParamSpec('can_bitrate', 'int', 'nominal CAN bitrate, bit/s', minimum=10_000,
              maximum=1_000_000, read_only=True),
    ParamSpec('can_fd', 'bool', 'use the CAN FD profile', read_only=True),
)


class DriverNode(Node):
    """Talks to the 12 boards, estimates and controls every segment."""

    def __init__(self) -> None:
        super().__init__('ted_array_driver')
        self.params = check_parameters(DRIVER_PARAMS, declare_from_specs(
            self, DRIVER_PARAMS, 'driver.yaml'))
        self.get_logger().info(
            f'driver up: CAN {self.params["can_interface"]}:{self.params["can_channel"]}')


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
