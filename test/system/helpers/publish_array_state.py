"""Publish sample ArrayStates on a topic at 20 Hz until SIGINT (a separate test process)."""

from __future__ import annotations

import sys

import rclpy
from array_state_sample import sample_array_state
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from ted_array_msgs.msg import ArrayState


def main() -> None:
    topic = sys.argv[1]
    rclpy.init()
    node = Node('array_state_publisher')
    publisher = node.create_publisher(ArrayState, topic, 10)
    cycle = [0]

    def tick() -> None:
        publisher.publish(sample_array_state(cycle[0]))
        cycle[0] += 1

    node.create_timer(0.05, tick)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
