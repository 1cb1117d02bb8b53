"""Health transitions: each change reported once, a lasting condition never again."""

from __future__ import annotations

import numpy as np

from ted_array_driver.core.cycle_state import BoardState, SegmentFault
from ted_array_driver.core.health import (
    BUS_SILENT_S,
    CHANNEL_CLEAR_S,
    START_GRACE_S,
    HealthKind,
    HealthMonitor,
)

AXES, SEGS = 3, 8
DT = 0.02


class Feed:
    """Runs a monitor at 50 Hz with the board states and faults set on it."""

    def __init__(self) -> None:
        self.monitor = HealthMonitor(AXES, SEGS, 0.1, 0.0)
        self.status = np.full(AXES, BoardState.OK)
        self.fault = np.zeros((AXES, SEGS), np.uint8)
        self.frames = 0
        self.t = 0.0
        self.talking = True

    def run(self, duration_s: float) -> list[HealthKind]:
        kinds = []
        for _ in range(int(round(duration_s / DT))):
            self.t += DT
            self.frames += 12 if self.talking else 0
            kinds += [e.kind for e in self.monitor.update(self.t, self.status, self.fault,
                                                          self.frames)]
        return kinds


def test_a_board_going_stale_and_back_is_one_event_each() -> None:
    feed = Feed()
    assert feed.run(2.0) == []
    feed.status[1] = BoardState.STALE
    assert feed.run(2.0) == [HealthKind.BOARD_STALE]
    feed.status[1] = BoardState.OK
    assert feed.run(2.0) == [HealthKind.BOARD_BACK]


def test_no_board_at_start_is_no_event_and_a_board_answering_later_is_one() -> None:
    feed = Feed()
    feed.status[:] = BoardState.STALE
    feed.talking = False
    events = []
    for _ in range(int(3 * START_GRACE_S / DT)):
        feed.t += DT
        events += feed.monitor.update(feed.t, feed.status, feed.fault, 0)
    assert events == []      # the node's start warning says it, once; never "stale"
    feed.status[2] = BoardState.OK
    feed.talking = True
    assert feed.run(1.0) == [HealthKind.BOARD_FIRST]


def test_a_watchdog_trip_and_re_arm_are_one_event_each_and_stale_hides_nothing() -> None:
    feed = Feed()
    feed.run(1.5)
    feed.status[0] = BoardState.FAULT
    assert feed.run(1.0) == [HealthKind.WATCHDOG_TRIPPED]
    feed.status[0] = BoardState.STALE          # silent while tripped: nothing known
    assert feed.run(1.0) == [HealthKind.BOARD_STALE]
    feed.status[0] = BoardState.DISABLED       # back, re-armed meanwhile
    assert feed.run(1.0) == [HealthKind.BOARD_BACK, HealthKind.WATCHDOG_REARMED]


def test_a_flickering_saturation_is_latched_once_and_cleared_once_after_it_stops() -> None:
    feed = Feed()
    feed.run(1.5)
    kinds = []
    for k in range(100):                 # saturated every other report, 2 s
        feed.fault[2, 3] = SegmentFault.SATURATED if k % 2 else 0
        kinds += feed.run(DT)
    assert kinds == [HealthKind.CHANNEL_FAULT]
    feed.fault[2, 3] = 0
    assert feed.run(CHANNEL_CLEAR_S + 0.1) == [HealthKind.CHANNEL_CLEARED]
    events = feed.monitor.update(feed.t + DT, feed.status, feed.fault, feed.frames + 1)
    assert events == []


def test_a_channel_fault_names_its_axis_and_segment() -> None:
    feed = Feed()
    feed.run(1.5)
    feed.fault[1, 6] = SegmentFault.OPEN
    feed.t += DT
    (event,) = feed.monitor.update(feed.t, feed.status, feed.fault, feed.frames)
    assert (event.axis, event.segment) == (1, 6) and 'open TED' in event.message


def test_a_silent_bus_and_its_return_are_one_event_each() -> None:
    feed = Feed()
    feed.run(1.5)
    feed.talking = False
    assert feed.run(3 * BUS_SILENT_S) == [HealthKind.BUS_SILENT]
    assert feed.monitor.frame_age_s(feed.t) > 2 * BUS_SILENT_S
    feed.talking = True
    assert feed.run(1.0) == [HealthKind.BUS_BACK]
    assert feed.monitor.frame_age_s(feed.t) < 0.1
