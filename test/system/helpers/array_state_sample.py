"""A fully populated ArrayState, identical in every process that builds it."""

from __future__ import annotations

import math

from ted_array_msgs.msg import ArrayState

AXES, SEGMENTS = 12, 8


def sample_array_state(cycle: int) -> ArrayState:
    n = AXES * SEGMENTS
    msg = ArrayState()
    msg.header.frame_id = 'ted_array'
    msg.header.stamp.sec = 1000 + cycle
    msg.axes = AXES
    msg.segments_per_axis = SEGMENTS
    msg.cycle = cycle
    msg.enabled = True
    msg.feedback = 'dynamic'
    msg.heat_exchanger_c = 25.5
    msg.temperature_c = [40.0 + 0.5 * i for i in range(n)]
    msg.static_temperature_c = [41.0 + 0.25 * i for i in range(n)]
    msg.setpoint_c = [66.0 if i % 2 else 54.0 for i in range(n)]
    msg.seebeck_v = [0.001 * i for i in range(n)]
    msg.current_a = [math.sin(i) for i in range(n)]
    msg.duty = [((i % 21) - 10) / 10.0 for i in range(n)]
    msg.phase = [i % 5 for i in range(n)]
    msg.segment_fault = [(1 << (i % 7)) if i % 3 == 0 else 0 for i in range(n)]
    msg.goal_hot_segments = [a % 9 for a in range(AXES)]
    msg.hot_segments = [(a + 1) % 9 for a in range(AXES)]
    msg.board_status = [a % 4 for a in range(AXES)]
    return msg
