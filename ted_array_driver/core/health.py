"""Health transitions of the array, for the log: what changed since the last cycle, once.

:class:`HealthMonitor` is fed every published cycle's board states and segment faults, and
the bus's frame counter, and returns the transitions only: a board stale / back, a watchdog
tripped / re-armed, a channel fault latched / cleared, the bus silent / back, and a board
answering for the first time after START_GRACE_S (the node warns at start about those that
have not answered by then). A condition that lasts produces no further event, so the node
can log every event it gets (never per cycle).

Per-segment arrays have the array shape (axes, segments_per_axis); per-axis ones (axes,).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.cycle_state import BoardState, SegmentFault
from ted_array_driver.core.protocol import OVERCURRENT_TRIP_A, WATCHDOG_S

#: A board answering for the first time later than this after start is logged, s.
START_GRACE_S = 1.0
#: The bus counts as silent when no frame at all arrived for this long, s.
BUS_SILENT_S = 1.0
#: A channel fault counts as cleared once it has been absent this long, s: ADC saturation
#: is reported per window and may come and go with every report.
CHANNEL_CLEAR_S = 1.0

#: The channel faults reported as latched / cleared: bit, name, what it means.
CHANNEL_FAULTS: tuple[tuple[SegmentFault, str, str], ...] = (
    (SegmentFault.SATURATED, 'ADC saturated', 'a terminal at an ADC rail while undriven'),
    (SegmentFault.OPEN, 'open TED', 'driven without current, latched by the board'),
    (SegmentFault.OVER_CURRENT, 'over-current',
     f'tripped at {OVERCURRENT_TRIP_A:g} A, latched by the board'),
    (SegmentFault.STUCK, 'stuck ADC', 'the same Seebeck reading, report after report'),
)


class Severity(Enum):
    """How the node logs an event."""

    INFO = 'info'
    WARN = 'warn'
    ERROR = 'error'


class HealthKind(Enum):
    """What changed."""

    BOARD_FIRST = 'board answers'
    BOARD_STALE = 'board stale'
    BOARD_BACK = 'board back'
    WATCHDOG_TRIPPED = 'watchdog tripped'
    WATCHDOG_REARMED = 'watchdog re-armed'
    CHANNEL_FAULT = 'channel fault latched'
    CHANNEL_CLEARED = 'channel fault cleared'
    BUS_SILENT = 'bus silent'
    BUS_BACK = 'bus back'


@dataclass(frozen=True)
class HealthEvent:
    """One transition. axis / segment: -1 where the event concerns the bus or a board."""

    kind: HealthKind
    severity: Severity
    message: str
    axis: int = -1
    segment: int = -1


class HealthMonitor:
    """Turns per-cycle health into transitions.

    axes, segments: the array shape. board_timeout_s: the driver's stale timeout (for the
    reason in words). start_s: the core's clock at start, s.
    """

    def __init__(self, axes: int, segments: int, board_timeout_s: float,
                 start_s: float) -> None:
        self.board_timeout_s = board_timeout_s
        self._start_s = start_s
        self._start_checked = False
        self._seen = np.zeros(axes, dtype=bool)          # a board that has ever reported
        self._stale = np.zeros(axes, dtype=bool)          # stale after having reported
        self._tripped = np.zeros(axes, dtype=bool)
        kinds = len(CHANNEL_FAULTS)
        self._latched = np.zeros((kinds, axes, segments), dtype=bool)
        self._absent_s = np.zeros((kinds, axes, segments))
        self._frames = -1
        self._last_frame_s = -math.inf
        self._bus_silent = False
        self._last_s = start_s
        self._prev_status = np.full(axes, -1)
        self._prev_fault = np.zeros((axes, segments), dtype=np.int64)
        self._latched_any = False

    def update(self, time_s: float, board_status: npt.ArrayLike, segment_fault: npt.ArrayLike,
               frames: int) -> list[HealthEvent]:
        """Return the transitions at ``time_s`` (the core's clock, s).

        board_status: (axes,) BoardState values. segment_fault: (axes, segments) SegmentFault
        bits. frames: every frame received on the bus so far (the count only grows).
        """
        status = np.asarray(board_status)
        fault = np.asarray(segment_fault)
        dt_s = max(0.0, time_s - self._last_s)
        self._last_s = time_s
        events = self._bus(time_s, frames)
        # Nothing changed and no fault waiting to clear (almost every cycle): no transition.
        if (self._latched_any or not np.array_equal(status, self._prev_status)
                or not np.array_equal(fault, self._prev_fault)):
            self._prev_status, self._prev_fault = status.copy(), fault.copy()
            reporting = status != BoardState.STALE
            events += self._boards(reporting)
            events += self._watchdogs(reporting, status == BoardState.FAULT)
            events += self._channels(reporting, fault.astype(np.int64), dt_s)
            self._latched_any = bool(self._latched.any())
        if time_s - self._start_s >= START_GRACE_S:
            self._start_checked = True     # boards missing then: the node's start warning
        return events

    def frame_age_s(self, now_s: float) -> float:
        """Seconds since a frame last arrived (inf if none ever did)."""
        return now_s - self._last_frame_s

    # -- the parts ----------------------------------------------------------------------

    def _bus(self, time_s: float, frames: int) -> list[HealthEvent]:
        events: list[HealthEvent] = []
        if frames != self._frames:
            if self._bus_silent:
                events.append(HealthEvent(
                    HealthKind.BUS_BACK, Severity.INFO,
                    f'CAN bus back: frames arrive again after '
                    f'{time_s - self._last_frame_s:.1f} s of silence'))
                self._bus_silent = False
            if self._frames >= 0 or frames > 0:
                self._last_frame_s = time_s
            self._frames = frames
        elif (not self._bus_silent and math.isfinite(self._last_frame_s)
              and time_s - self._last_frame_s > BUS_SILENT_S):
            self._bus_silent = True
            events.append(HealthEvent(
                HealthKind.BUS_SILENT, Severity.ERROR,
                f'CAN bus silent: no frame for {BUS_SILENT_S:g} s (cable, power of the boards, '
                'or the bus itself)'))
        return events

    def _boards(self, reporting: npt.NDArray[np.bool_]) -> list[HealthEvent]:
        events: list[HealthEvent] = []
        first = reporting & ~self._seen
        if self._start_checked:
            events += [HealthEvent(HealthKind.BOARD_FIRST, Severity.INFO,
                                   f'board {a} answers (its first report)', axis=int(a))
                       for a in np.flatnonzero(first)]
        self._seen |= reporting
        went = ~reporting & self._seen & ~self._stale
        back = reporting & self._stale
        events += [HealthEvent(HealthKind.BOARD_STALE, Severity.WARN,
                               f'board {a} stale: no report for {self.board_timeout_s:g} s, '
                               'its outputs are zeroed', axis=int(a))
                   for a in np.flatnonzero(went)]
        events += [HealthEvent(HealthKind.BOARD_BACK, Severity.INFO,
                               f'board {a} back: reporting again', axis=int(a))
                   for a in np.flatnonzero(back)]
        self._stale = (self._stale | went) & ~back
        return events

    def _watchdogs(self, reporting: npt.NDArray[np.bool_], tripped: npt.NDArray[np.bool_]
                   ) -> list[HealthEvent]:
        # A stale board says nothing about its watchdog: keep what was known.
        now = np.where(reporting, tripped, self._tripped)
        events = [HealthEvent(HealthKind.WATCHDOG_TRIPPED, Severity.ERROR,
                              f'board {a} watchdog tripped: it heard no host frame for '
                              f'{1e3 * WATCHDOG_S:.0f} ms '
                              'and turned its outputs off', axis=int(a))
                  for a in np.flatnonzero(now & ~self._tripped)]
        events += [HealthEvent(HealthKind.WATCHDOG_REARMED, Severity.INFO,
                               f'board {a} watchdog re-armed: outputs may be driven again',
                               axis=int(a))
                   for a in np.flatnonzero(~now & self._tripped)]
        self._tripped = now
        return events

    def _channels(self, reporting: npt.NDArray[np.bool_], fault: npt.NDArray[np.int64],
                  dt_s: float) -> list[HealthEvent]:
        events: list[HealthEvent] = []
        for k, (bit, name, reason) in enumerate(CHANNEL_FAULTS):
            on = (fault & int(bit)) != 0
            known = np.broadcast_to(reporting[:, None], on.shape)
            latched = self._latched[k]
            # Absent only counts while the board reports: a stale board's faults are unknown.
            self._absent_s[k] = np.where(known & ~on, self._absent_s[k] + dt_s, 0.0)
            new = known & on & ~latched
            cleared = latched & (self._absent_s[k] >= CHANNEL_CLEAR_S)
            for a, s in zip(*np.nonzero(new), strict=True):
                events.append(HealthEvent(
                    HealthKind.CHANNEL_FAULT, Severity.WARN,
                    f'board {a} segment {s}: {name} ({reason}); the segment is off', int(a),
                    int(s)))
            for a, s in zip(*np.nonzero(cleared), strict=True):
                events.append(HealthEvent(
                    HealthKind.CHANNEL_CLEARED, Severity.INFO,
                    f'board {a} segment {s}: {name} cleared',
                    int(a), int(s)))
            latched |= new
            latched &= ~cleared
        return events
