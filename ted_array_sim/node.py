"""The simulator node: ROS 2 shell around the plant and the board emulation."""

from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ted_array_driver.config import ParamSpec, check_parameters
from ted_array_driver.ros_params import declare_from_specs

SIM_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('can_interface', 'str', 'python-can interface', read_only=True),
    ParamSpec('can_channel', 'str', 'python-can channel', read_only=True),
    ParamSpec('can_fd', 'bool', 'use the CAN FD profile', read_only=True),
    ParamSpec('seed', 'int', 'random seed of spread and noise', minimum=0, read_only=True),
    ParamSpec('rate_factor', 'float', 'simulated seconds per wall-clock second',
              minimum=0.01, maximum=1000.0, read_only=True),
)


class SimNode(Node):
    """Replaces the 12 boards and the physics of the array."""

    def __init__(self) -> None:
        super().__init__('ted_array_sim')
        self.params = check_parameters(SIM_PARAMS, declare_from_specs(
            self, SIM_PARAMS, 'sim.yaml'))
        self.get_logger().info(f'sim up: seed {self.params["seed"]}')


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ted_array_driver sim``."""
    rclpy.init(args=args)
    node = None
    try:
        node = SimNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
