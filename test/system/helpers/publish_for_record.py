"""Publish a known number of BoardReadings and SegmentTemperatures, for the record tests.

    publish_for_record.py READINGS_TOPIC TEMPERATURE_TOPIC COUNT [RATE_HZ]

Waits until both topics have a subscriber (the recorder), so that nothing is published
before it listens; publishes COUNT messages on each topic at RATE_HZ (default 50, the
driver's rate; 0 = as fast as possible) with the default QoS (reliable, volatile, depth 10,
as the driver); waits until every subscriber has acknowledged every message; prints
``published <readings> <temperatures>`` and exits. Message ``i`` carries ``cycle = i``
(BoardReadings) and ``header.stamp.sec = i`` (both), so a reader can check it got each one.
"""

from __future__ import annotations

import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from ted_array_msgs.msg import BoardReadings, SegmentTemperatures

AXES, SEGMENTS = 12, 8


def readings(i: int) -> BoardReadings:
    n = AXES * SEGMENTS
    msg = BoardReadings()
    msg.header.stamp.sec = i
    msg.header.frame_id = 'ted_array'
    msg.axes, msg.segments_per_axis = AXES, SEGMENTS
    msg.rate_hz = 50.0
    msg.cycle = i
    msg.heat_exchanger_c = 25.0
    msg.seebeck_v = [0.001 * k for k in range(n)]
    msg.current_a = [0.5] * n
    msg.duty = [0.25] * n
    msg.joule_a2 = [0.0625] * n
    msg.peltier_w = [0.01] * n
    msg.valid = [1] * n
    return msg


def temperatures(i: int) -> SegmentTemperatures:
    msg = SegmentTemperatures()
    msg.header.stamp.sec = i
    msg.header.frame_id = 'ted_array'
    msg.axes, msg.segments_per_axis = AXES, SEGMENTS
    msg.temperature_c = [20.0 + i + 0.5 * k for k in range(AXES * SEGMENTS)]
    return msg


def main() -> int:
    readings_topic, temperature_topic, count = sys.argv[1], sys.argv[2], int(sys.argv[3])
    rate_hz = float(sys.argv[4]) if len(sys.argv) > 4 else 50.0
    rclpy.init()
    node = Node('record_test_publisher')
    pub_r = node.create_publisher(BoardReadings, readings_topic, 10)
    pub_t = node.create_publisher(SegmentTemperatures, temperature_topic, 10)
    try:
        while pub_r.get_subscription_count() < 1 or pub_t.get_subscription_count() < 1:
            time.sleep(0.02)
        period_s = 1.0 / rate_hz if rate_hz > 0 else 0.0
        start = time.monotonic()
        for i in range(count):
            pub_r.publish(readings(i))
            pub_t.publish(temperatures(i))
            if period_s:
                delay = start + (i + 1) * period_s - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
        elapsed_s = time.monotonic() - start
        acked = (pub_r.wait_for_all_acked(Duration(seconds=30))
                 and pub_t.wait_for_all_acked(Duration(seconds=30)))
        print(f'published {count} {count} in {elapsed_s:.3f} s acked={acked}', flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
