"""What one control cycle takes in and hands out: readings, state, counters, fault codes.

The types :class:`~ted_array_driver.core.cycle.ArrayDriver` produces and the node, the
messages and the experiments consume. Arrays have the array shape (axes, segments_per_axis);
per-axis arrays shape (axes,).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum, IntFlag

import numpy as np
import numpy.typing as npt
from can import Message

from ted_array_driver.core.arrays import BoolArray, CodeArray, CountArray, FloatArray


class BoardState(IntEnum):
    """Per-axis board status; the values are ArrayState's BOARD_* constants."""

    OK = 0
    STALE = 1
    FAULT = 2
    DISABLED = 3


class SegmentFault(IntFlag):
    """Per-segment fault bits; the values are ArrayState's SEGMENT_FAULT_* constants."""

    NONE = 0
    INVALID_SAMPLE = 1
    SATURATED = 2
    OPEN = 4
    OVER_CURRENT = 8
    IMPLAUSIBLE = 16
    OVER_TEMPERATURE = 32
    STALE = 64
    STUCK = 128



@dataclass
class Counters:
    """Bus and cycle counters for /diagnostics; per-board arrays have shape (axes,)."""

    frames: int = 0
    decode_errors: int = 0
    foreign_frames: int = 0
    last_decode_error: str = ''
    cycles: int = 0
    late_cycles: int = 0
    reports: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    stale_events: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))


@dataclass(frozen=True, eq=False)
class CycleState:
    """Everything one control cycle knows, for ArrayState, BoardReadings and the action.

    time_s: receive time of the cycle's readings. Per segment: temperature_c (dynamic
    estimate), static_temperature_c, setpoint_c, seebeck_v, current_a, duty (sent), applied
    duty (as the boards report it), joule_a2 (P), peltier_w (Q), valid (reading usable),
    phase, segment_fault, austenite_fraction and temperature_sigma_c (the thermal
    estimator's fraction and 1 sigma, degC; NaN with arx).
    Per axis: goal, hot_segments, board_status, reached, reachable. excitation_step: cycles
    of the calibration program played so far, -1 when none runs.
    """

    cycle: int
    time_s: float
    enabled: bool
    feedback: str
    rate_hz: float
    heat_exchanger_c: float
    temperature_c: FloatArray
    static_temperature_c: FloatArray
    setpoint_c: FloatArray
    seebeck_v: FloatArray
    current_a: FloatArray
    duty: FloatArray
    applied_duty: FloatArray
    joule_a2: FloatArray
    peltier_w: FloatArray
    valid: BoolArray
    phase: CodeArray
    segment_fault: CodeArray
    austenite_fraction: FloatArray
    temperature_sigma_c: FloatArray
    goal: CountArray
    hot_segments: CountArray
    board_status: CodeArray
    reached: BoolArray
    reachable: BoolArray
    excitation_step: int = -1


@dataclass(frozen=True, eq=False)
class Readings:
    """One estimation cycle's readings of every board, arrays (axes, segments).

    time_s: receive time. seebeck_v: V_S (NaN = invalid). joule_a2: P = i^2 |duty|, A^2.
    peltier_w: Q = i duty V_S, W. duty: applied signed duty. current_a: drive current
    (RMS over the driven time), A. valid: reading usable (its Seebeck voltage and its drive).
    seebeck_ok: V_S usable: valid, or only the reading's DRIVE frame was lost.
    """

    time_s: float
    seebeck_v: FloatArray
    joule_a2: FloatArray
    peltier_w: FloatArray
    duty: FloatArray
    current_a: FloatArray
    valid: BoolArray
    seebeck_ok: BoolArray


@dataclass(frozen=True, eq=False)
class CycleResult:
    """What the node does after a cycle: send ``commands``, publish ``state``."""

    commands: list[Message]
    state: CycleState

