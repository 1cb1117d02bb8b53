"""The driver's timing as the bus sees it, from a listener's record (helpers/bus_listener.py).

Times are the listener's kernel receive stamps (wall clock, s). Frames are told apart by
their ids (docs/protocol.md): host frames below REPORT_ID, a board's report frames from
REPORT_ID + 0x10 a, its duty commands at DUTY_CMD_ID + a (DUTY_CMD_FD_ID + a for CAN FD);
every report frame carries its report's counter in the low 4 bits of its first byte.

- host silence: the longest gap between consecutive host frames (heartbeat, duty commands,
  board control) within the windows where the driver runs; the boards' watchdog trips at
  80 ms;
- duty commands per report window: per board, the duty commands between two consecutive
  reports of that board (the STATUS frame, or REPORT_FD, starts a report);
- cycle latency: the sim's boards share their report windows (one counter for all), so a
  cycle's reports are the run of report frames with one counter; its latency is from the
  last of them to the first duty command after it. A cycle without a command before the
  next cycle's last report frame has none (skipped).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.protocol import (
    BOARD_CONTROL_ID,
    DUTY_CMD_FD_ID,
    DUTY_CMD_ID,
    REPORT_ID,
)

FloatArray = npt.NDArray[np.float64]
#: Report frames: k = 0 (STATUS) and 8 (REPORT_FD) start a report.
_STARTS = (0, 8)


@dataclass(frozen=True)
class BusRecord:
    """Every frame the listener received: time_s, ids, first data byte, FD flag."""

    time_s: FloatArray
    ids: npt.NDArray[np.int32]
    first: npt.NDArray[np.uint8]
    fd: npt.NDArray[np.bool_]

    @classmethod
    def load(cls, path: Path) -> BusRecord:
        with np.load(path) as data:
            order = np.argsort(data['time_s'], kind='stable')
            return cls(data['time_s'][order], data['ids'][order], data['first'][order],
                       data['fd'][order])

    def between(self, t0: float, t1: float) -> BusRecord:
        keep = (self.time_s >= t0) & (self.time_s <= t1)
        return BusRecord(self.time_s[keep], self.ids[keep], self.first[keep], self.fd[keep])

    @property
    def host(self) -> npt.NDArray[np.bool_]:
        return self.ids < REPORT_ID

    @property
    def reports(self) -> npt.NDArray[np.bool_]:
        return (self.ids >= REPORT_ID) & (self.ids < REPORT_ID + 0x200)

    def duty_commands(self, axis: int) -> FloatArray:
        ids = self.ids
        return self.time_s[(ids == DUTY_CMD_ID + axis) | (ids == DUTY_CMD_FD_ID + axis)]

    def report_starts(self, axis: int) -> FloatArray:
        base = REPORT_ID + 0x10 * axis
        return self.time_s[np.isin(self.ids, [base + k for k in _STARTS])]


def host_silence_max_s(record: BusRecord, windows: Sequence[tuple[float, float]]) -> float:
    """The longest gap between consecutive host frames inside any of ``windows``, s."""
    longest = 0.0
    host = record.time_s[record.host]
    for t0, t1 in windows:
        inside = host[(host >= t0) & (host <= t1)]
        if inside.size >= 2:
            longest = max(longest, float(np.max(np.diff(inside))))
    return longest


def duty_commands_per_window(record: BusRecord, axes: int) -> npt.NDArray[np.int64]:
    """Duty commands per report window, every board's windows together (a histogram's input)."""
    counts = []
    for a in range(axes):
        starts = record.report_starts(a)
        if starts.size >= 2:
            counts.append(np.histogram(record.duty_commands(a), bins=starts)[0])
    return np.concatenate(counts) if counts else np.zeros(0, np.int64)


def cycle_latencies_s(record: BusRecord) -> tuple[FloatArray, int]:
    """Latency of every cycle with a command (s), and the number of cycles without one."""
    reports = record.reports
    t = record.time_s[reports]
    counter = record.first[reports] & 0x0F
    if t.size < 2:
        return np.zeros(0), 0
    ends = np.flatnonzero(np.diff(counter.astype(np.int16)) != 0)   # last frame of each run
    end_s = t[ends]
    duty = record.time_s[(record.ids >= DUTY_CMD_ID) & (record.ids < BOARD_CONTROL_ID)]
    if duty.size == 0:
        return np.zeros(0), int(end_s.size)
    k = np.searchsorted(duty, end_s)
    inside = k < duty.size
    latency = np.full(end_s.size, np.inf)
    latency[inside] = duty[k[inside]] - end_s[inside]
    # A command counts for a cycle only if it came before the next cycle's end.
    limit = np.append(np.diff(end_s), np.inf)
    commanded = latency < limit
    return latency[commanded], int(np.count_nonzero(~commanded))
