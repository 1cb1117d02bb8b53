"""Conversion between the core's values and the package's messages, at the node's edge.

Array fields are filled from numpy arrays as ``array.array`` (what rclpy stores them as),
without a Python loop over the 96 segments.
"""

from __future__ import annotations

import array
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Duration, Time
from sensor_msgs.msg import Temperature
from ted_array_msgs.msg import ArrayState, BoardReadings, SegmentTemperatures, TendonGoals

from ted_array_driver.core.cycle_state import CycleState
from ted_array_driver.core.geometry import ArrayShape

#: Variance of the heat-exchanger thermocouple, degC^2 (0.05 degC standard deviation).
THERMOCOUPLE_VARIANCE_C2 = 0.0025


def f32(values: npt.ArrayLike) -> array.array[float]:
    return array.array('f', np.asarray(values, dtype=np.float32).tobytes())


def u8(values: npt.ArrayLike) -> array.array[int]:
    return array.array('B', np.asarray(values, dtype=np.uint8).tobytes())


def stamp_of(time_ns: int) -> Time:
    return Time(sec=time_ns // 1_000_000_000, nanosec=time_ns % 1_000_000_000)


def duration_of(seconds: float) -> Duration:
    return Duration(sec=int(seconds), nanosec=int((seconds % 1) * 1e9))


#: ArrayState's arrays that carry the CycleState array of the same name, as float32 and as
#: uint8 (goal_hot_segments, from CycleState.goal, is set by name).
_STATE_FLOAT32 = ('temperature_c', 'static_temperature_c', 'setpoint_c', 'seebeck_v',
                  'current_a', 'duty', 'austenite_fraction', 'temperature_sigma_c')
_STATE_UINT8 = ('phase', 'segment_fault', 'hot_segments', 'board_status')


class CycleMessages(NamedTuple):
    """The messages one control cycle publishes."""

    state: ArrayState
    temperature: SegmentTemperatures
    readings: BoardReadings
    heat_exchanger: Temperature


def cycle_messages(s: CycleState, shape: ArrayShape, stamp: Time,
                   frame_id: str) -> CycleMessages:
    """Build the messages of cycle ``s``, every header stamped ``stamp``."""
    msg = ArrayState()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.axes, msg.segments_per_axis = shape.axes, shape.segments_per_axis
    msg.cycle = s.cycle
    msg.enabled = s.enabled
    msg.feedback = s.feedback
    msg.heat_exchanger_c = float(s.heat_exchanger_c)
    for name in _STATE_FLOAT32:
        setattr(msg, name, f32(getattr(s, name)))
    for name in _STATE_UINT8:
        setattr(msg, name, u8(getattr(s, name)))
    msg.goal_hot_segments = u8(s.goal)
    msg.contraction = f32(s.austenite_fraction.mean(axis=1))

    temperature = SegmentTemperatures()
    temperature.header = msg.header
    temperature.axes, temperature.segments_per_axis = msg.axes, msg.segments_per_axis
    temperature.temperature_c = msg.temperature_c

    readings = BoardReadings()
    readings.header = msg.header
    readings.axes, readings.segments_per_axis = msg.axes, msg.segments_per_axis
    readings.rate_hz = float(s.rate_hz)
    readings.cycle = s.cycle
    readings.heat_exchanger_c = msg.heat_exchanger_c
    readings.seebeck_v = msg.seebeck_v
    readings.current_a = msg.current_a
    readings.duty = f32(s.applied_duty)
    readings.joule_a2 = f32(s.joule_a2)
    readings.peltier_w = f32(s.peltier_w)
    readings.valid = u8(s.valid)

    hx = Temperature()
    hx.header = msg.header
    hx.temperature = msg.heat_exchanger_c
    hx.variance = THERMOCOUPLE_VARIANCE_C2
    return CycleMessages(msg, temperature, readings, hx)


def goals_of(msg: TendonGoals) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Return (axes, hot segment counts) of a TendonGoals message (checked by the core)."""
    return (np.frombuffer(bytes(msg.axis), np.uint8).astype(np.int64),
            np.frombuffer(bytes(msg.hot_segments), np.uint8).astype(np.int64))


def segment_values(msg: SegmentTemperatures, shape: ArrayShape) -> npt.NDArray[np.float64]:
    """Return the per-segment values of ``msg``, or raise ValueError if its shape is wrong."""
    if (msg.axes, msg.segments_per_axis) != shape.shape or len(msg.temperature_c) != shape.size:
        raise ValueError(f'expected {shape.axes} x {shape.segments_per_axis} = {shape.size} '
                         f'values, got {msg.axes} x {msg.segments_per_axis} with '
                         f'{len(msg.temperature_c)}')
    return np.asarray(msg.temperature_c, dtype=np.float64).reshape(shape.shape)
