"""TED array driver: sensorless temperature estimation and control of a TED/SMA array.

The pure core (geometry, protocol, estimation, identification, control, segments, safety,
config) is numpy only and never imports rclpy; `node` is the thin ROS 2 shell around it.
"""

__version__ = '0.1.0'
