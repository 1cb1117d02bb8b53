"""Assembling a board's six classic report frames into one report, whole or partial.

Pure: no clock of its own; times are receive times of frames (any monotonic clock, s).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.errors import ProtocolError
from ted_array_driver.core.geometry import AXES, SAMPLE_RATE_HZ
from ted_array_driver.core.protocol.spec import (
    DRIVE_FRAMES,
    MAX_BOARDS,
    REPORT_ID,
    SEEBECK_FRAMES,
)
from ted_array_driver.core.protocol.values import (
    REPORT_PARTS_ALL,
    BoardReport,
    BoardStatus,
    DriveFrame,
    ReportFrame,
    SeebeckFrame,
    new_value,
)

__all__ = [
    'AssemblerCounts', 'ReportAssembler',
]

#: Report part (bit of ``BoardReport.parts``) of a SEEBECK / DRIVE frame by its first TED.
_SEEBECK_PART = {first: layout.base_id - REPORT_ID for layout, first, _n in SEEBECK_FRAMES}
_DRIVE_PART = {first: layout.base_id - REPORT_ID for layout, first, _n in DRIVE_FRAMES}

_PARTS_COMPLETE = REPORT_PARTS_ALL
# Slot layout: [received parts bit mask, the 6 part values, first frame time, last frame time].
_SLOT_FIRST_S = 7
_SLOT_LAST_S = 8
_NAN2, _NAN3, _NAN4 = (math.nan,) * 2, (math.nan,) * 3, (math.nan,) * 4


class AssemblerCounts(NamedTuple):
    """Per-board counters of a :class:`ReportAssembler`, each int64 of shape (axes,)."""

    completed: npt.NDArray[np.int64]   #: whole reports returned
    abandoned: npt.NDArray[np.int64]   #: reports started but never completed (partial or not)
    gaps: npt.NDArray[np.int64]        #: reports of which no frame arrived (by counter, mod 16)
    duplicates: npt.NDArray[np.int64]  #: frames received twice (dropped)
    stale: npt.NDArray[np.int64]       #: frames older than the report being assembled, or
    #: late frames of a report already handed over partial (dropped)
    partial: npt.NDArray[np.int64]     #: of the abandoned, those handed over by flush()


class _Board:
    """Assembly state of one board: at most two reports in progress (newest and newest-1)."""

    __slots__ = ('newest', 'done', 'flushed', 'status', 'last_time_s', 'slots', 'completed',
                 'abandoned', 'gaps', 'duplicates', 'stale', 'partial')

    def __init__(self) -> None:
        self.newest = -1            # counter of the newest report started, -1 = none yet
        self.done = -1              # counter of the last report completed, -1 = none
        self.flushed = -1           # counter of the last report handed over partial, -1 = none
        self.status: BoardStatus | None = None   # the newest STATUS received (partials)
        self.last_time_s = -math.inf
        # counter -> slot (see _SLOT_FIRST_S)
        self.slots: dict[int, list[object]] = {}
        self.completed = self.abandoned = self.gaps = self.duplicates = self.stale = 0
        self.partial = 0


class ReportAssembler:
    """Assemble the 6 classic report frames of each board into :class:`BoardReport` values.

    Feed every decoded report frame with its receive time; :meth:`feed` returns the report
    when all 6 frames of one board share a counter. Two reports per board can be in progress
    at once, so a frame delayed by up to one report (arriving after frames of the next
    report) still completes its report. Reports are returned in counter order: when a
    report completes, older incomplete ones are abandoned, and later frames of them are
    counted as stale. A frame with a counter older than the reports in progress is stale;
    one that was already received is a duplicate; both are dropped. Counter differences are
    taken mod 16 (1..7 ahead = newer), so after a silence of more than 8 report periods a
    board's history is forgotten (a wrapped counter would be ambiguous).

    A report that lost frames is not wasted: :meth:`flush` hands over, as a *partial*
    report (``complete`` False), every report still in progress whose first frame is old
    enough, so that its surviving frames reach the cycle they belong to. Call it at the
    deadline of that cycle, or with a ``min_age_s`` longer than the spread of one board's
    frames on the bus (the driver does both). Reports are returned in counter order per
    board by :meth:`feed` and :meth:`flush` together.

    An FD :class:`BoardReport` may be fed too: it is returned as it is, unless it is a
    duplicate or stale, and it is counted in the same way.

    Pure: no clock of its own; ``time_s`` is the receive time of the frame (any monotonic
    clock, s).
    """

    def __init__(self, axes: int = AXES,
                 report_period_s: float = 4.0 / SAMPLE_RATE_HZ) -> None:
        if isinstance(axes, bool) or not isinstance(axes, int) or not 1 <= axes <= MAX_BOARDS:
            raise ProtocolError(f'axes must be an integer in 1..{MAX_BOARDS}, got {axes!r}')
        if not report_period_s > 0.0 or not math.isfinite(report_period_s):
            raise ProtocolError(f'report_period_s must be positive, got {report_period_s!r}')
        self.axes = axes
        self.report_period_s = float(report_period_s)
        self._forget_after_s = 8.0 * self.report_period_s
        self._boards = [_Board() for _ in range(axes)]
        # No report in progress started before this (a lower bound): flush's fast exit.
        self._oldest_s = math.inf

    def reset(self) -> None:
        """Forget every report in progress and every counter (e.g. after reopening the bus)."""
        self._boards = [_Board() for _ in range(self.axes)]
        self._oldest_s = math.inf

    @property
    def oldest_start_s(self) -> float:
        """A time no report in progress started before (inf: none): flush's fast exit."""
        return self._oldest_s

    def counts(self) -> AssemblerCounts:
        """Return the per-board counters since construction or :meth:`reset`."""
        b = self._boards
        return AssemblerCounts(*(np.array([getattr(x, name) for x in b], dtype=np.int64)
                                 for name in AssemblerCounts._fields))

    def feed(self, frame: ReportFrame, time_s: float) -> BoardReport | None:
        """Add one decoded report frame received at ``time_s``; return a completed report."""
        if isinstance(frame, BoardStatus):
            part = 0
        elif isinstance(frame, SeebeckFrame):
            part = _SEEBECK_PART.get(frame.first_ted, 0)
            if not part:
                raise ProtocolError(f'SeebeckFrame with first_ted {frame.first_ted}')
        elif isinstance(frame, DriveFrame):
            part = _DRIVE_PART.get(frame.first_ted, 0)
            if not part:
                raise ProtocolError(f'DriveFrame with first_ted {frame.first_ted}')
        elif isinstance(frame, BoardReport):
            return self._feed_whole(frame, time_s)
        else:
            raise TypeError(f'not a report frame: {type(frame).__name__}')
        axis = frame.axis
        board = self._board(axis, time_s, 'frame')
        counter = frame.counter
        slots = board.slots
        slot = slots.get(counter)
        if slot is None:
            ahead = (counter - board.newest) & 15
            if board.newest < 0 or 1 <= ahead <= 7:
                if board.newest >= 0:
                    board.gaps += ahead - 1
                for old in [c for c in slots if c != (counter - 1) & 15]:
                    del slots[old]
                    board.abandoned += 1
                board.newest = counter
                time_s = float(time_s)
                slot = slots[counter] = [0, None, None, None, None, None, None, time_s,
                                         time_s]
                if time_s < self._oldest_s:
                    self._oldest_s = time_s
            elif counter == board.flushed:
                board.stale += 1    # too late: its report was handed over without it
                return None
            elif counter == board.done or counter == board.newest:
                board.duplicates += 1
                return None
            else:
                board.stale += 1
                return None
        bit = 1 << part
        mask = slot[0]
        assert isinstance(mask, int)
        if mask & bit:
            board.duplicates += 1
            return None
        mask |= bit
        slot[0] = mask
        slot[part + 1] = frame
        slot[_SLOT_LAST_S] = float(time_s)
        if not part:
            assert isinstance(frame, BoardStatus)
            previous = board.status
            if previous is None or 1 <= (counter - previous.counter) & 15 <= 7:
                board.status = frame
        if mask != _PARTS_COMPLETE:
            return None
        # Complete: return it, and give up the older report if it is still in progress (the
        # newer one, if started, stays: it may complete next).
        del slots[counter]
        if slots.pop((counter - 1) & 15, None) is not None:
            board.abandoned += 1
        board.done = counter
        board.completed += 1
        return _build_report(axis, counter, slot)

    def flush(self, now_s: float, min_age_s: float = 0.0,
              boards: Sequence[bool] | npt.NDArray[np.bool_] | None = None
              ) -> list[tuple[BoardReport, float]]:
        """Hand over the reports in progress whose first frame is ``min_age_s`` old at ``now_s``.

        Only of the boards where ``boards`` (one flag per board) is set, if given.

        Returns ``(report, time_s)`` pairs, ``time_s`` the receive time of the report's last
        frame, in counter order per board. Each report is partial (``complete`` False): NaN
        in ``seebeck_v`` for a missing SEEBECK frame and in ``current_a`` and ``duty`` for a
        missing DRIVE frame, ``parts`` the frames that arrived. Without its STATUS frame a
        report gets the board's newest STATUS in its place, with this report's counter and
        ``heat_exchanger_c`` NaN: its flags and masks are those of an earlier window (the
        open and over-current masks are latched, so they still hold unless faults were
        cleared meanwhile; the saturated mask is per window: a saturation in the lost
        window goes unnoticed, but its Seebeck value is still the mean of its valid samples).
        A report with neither is not handed over. Every report flushed counts as
        abandoned, those handed over also as partial; frames of it that arrive later are
        counted as stale. Cheap when nothing is due: call it often.
        """
        if now_s - self._oldest_s < min_age_s:
            return []
        out: list[tuple[BoardReport, float]] = []
        oldest = math.inf
        for axis, board in enumerate(self._boards):
            slots = board.slots
            if not slots:
                continue
            chosen = boards is None or bool(boards[axis])
            # Oldest first; newest-1 started before newest, so the two are due in that order.
            for counter in ((board.newest - 1) & 15, board.newest):
                slot = slots.get(counter)
                if slot is None:
                    continue
                first_s = slot[_SLOT_FIRST_S]
                assert isinstance(first_s, float)
                if not chosen or now_s - first_s < min_age_s:
                    oldest = min(oldest, first_s)
                    break
                del slots[counter]
                board.flushed = counter
                board.abandoned += 1
                report = _build_partial(axis, counter, slot, board.status)
                if report is None:
                    continue
                board.partial += 1
                last_s = slot[_SLOT_LAST_S]
                assert isinstance(last_s, float)
                out.append((report, last_s))
        self._oldest_s = oldest
        return out

    def _board(self, axis: int, time_s: float, what: str) -> _Board:
        """Return the state of board ``axis``; after a long silence its history is forgotten."""
        if not 0 <= axis < self.axes:
            raise ProtocolError(f'{what} of board {axis}, which is not configured '
                                f'(axes={self.axes})')
        board = self._boards[axis]
        if time_s - board.last_time_s > self._forget_after_s and board.newest >= 0:
            board.abandoned += len(board.slots)
            board.slots.clear()
            board.newest = board.done = board.flushed = -1
            board.status = None
        if time_s > board.last_time_s:
            board.last_time_s = time_s
        return board

    def _feed_whole(self, report: BoardReport, time_s: float) -> BoardReport | None:
        axis = report.axis
        board = self._board(axis, time_s, 'report')
        counter = report.counter
        ahead = (counter - board.newest) & 15
        if board.newest >= 0 and ahead == 0:
            board.duplicates += 1
            return None
        if board.newest >= 0 and ahead > 7:
            board.stale += 1
            return None
        if board.newest >= 0:
            board.gaps += ahead - 1
        board.newest = board.done = counter
        board.completed += 1
        return report


def _build_report(axis: int, counter: int, slot: list[object]) -> BoardReport:
    status, sa, sb, da, db, dc = slot[1:_SLOT_FIRST_S]
    assert isinstance(status, BoardStatus)
    assert isinstance(sa, SeebeckFrame) and isinstance(sb, SeebeckFrame)
    assert isinstance(da, DriveFrame) and isinstance(db, DriveFrame)
    assert isinstance(dc, DriveFrame)
    return new_value(BoardReport, (axis, counter, status, sa.seebeck_v + sb.seebeck_v,
                              da.current_a + db.current_a + dc.current_a,
                              da.duty + db.duty + dc.duty, _PARTS_COMPLETE))


def _build_partial(axis: int, counter: int, slot: list[object],
                   previous: BoardStatus | None) -> BoardReport | None:
    """Return the partial report of an incomplete slot (None: no status to go with it)."""
    status, sa, sb, da, db, dc = slot[1:_SLOT_FIRST_S]
    mask = slot[0]
    assert isinstance(mask, int)
    if not isinstance(status, BoardStatus):
        if previous is None:
            return None
        status = previous._replace(counter=counter, heat_exchanger_c=math.nan)
    seebeck = ((sa.seebeck_v if isinstance(sa, SeebeckFrame) else _NAN4)
               + (sb.seebeck_v if isinstance(sb, SeebeckFrame) else _NAN4))
    drives = [(d.current_a, d.duty) if isinstance(d, DriveFrame) else (nan, nan)
              for d, nan in ((da, _NAN3), (db, _NAN3), (dc, _NAN2))]
    return BoardReport(axis, counter, status, seebeck,
                       drives[0][0] + drives[1][0] + drives[2][0],
                       drives[0][1] + drives[1][1] + drives[2][1], mask)
