"""The protocol's values: what each frame decodes to, as NamedTuples, and their checks.

NamedTuples are the fastest immutable value type to build in the hot path; the physical
quantities they carry are floats in the units their field names say (``_v``, ``_a``,
``_c``), NaN for "invalid / not available". Duties are signed, -1..1 (pulse width / PWM
period, positive heats the SMA side). Per-TED tuples have 8 entries, TED 0..7.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple, Union

import numpy as np

from ted_array_driver.core.errors import ProtocolError
from ted_array_driver.core.protocol.spec import MASK_FLAGS, BoardFlag

__all__ = [
    'REPORT_PARTS_ALL', 'BoardControl', 'BoardReport', 'BoardStatus', 'DriveFrame', 'DutyCommand',
    'Frame', 'HostHeartbeat', 'ReportFrame', 'SeebeckFrame', 'split_report', 'summary_flags',
]


class HostHeartbeat(NamedTuple):
    """HOST_HEARTBEAT: host alive, and the global output enable."""

    counter: int             #: 0..255, wraps
    outputs_enabled: bool    #: False = every board zeroes its outputs at once


class DutyCommand(NamedTuple):
    """DUTY_CMD: the signed duty of each of a board's 8 TEDs, each in -1..1.

    ``duty`` has 8 entries (TED 0..7), pulse width / PWM period, sign = H-bridge direction
    (positive heats the SMA side). ``counter`` (0..255) exists only in the FD profile; it is
    None in a classic frame.
    """

    axis: int
    duty: tuple[float, ...]
    counter: int | None = None


class BoardControl(NamedTuple):
    """BOARD_CONTROL: enable, fault clearing, report divider (0 = keep, 1..20)."""

    axis: int
    enable: bool
    clear_faults: bool
    report_divider: int


class BoardStatus(NamedTuple):
    """STATUS: flags, per-TED fault masks (bit i = TED i), heat-exchanger temperature.

    ``heat_exchanger_c`` is T_C in degC (seed eq. 5), NaN when not available (every board
    but the one wired to the thermocouple). ``report_divider`` (1..20) is the number of
    200 Hz samples averaged into the report. The flags ADC_SATURATED, OVER_CURRENT and
    OPEN_TED are set exactly when their mask is non-zero (see :func:`summary_flags`), and
    THERMOCOUPLE_FAULT implies a NaN temperature; frames that break this are invalid.
    """

    axis: int
    counter: int
    flags: BoardFlag
    saturated_mask: int
    open_mask: int
    overcurrent_mask: int
    heat_exchanger_c: float
    report_divider: int


class SeebeckFrame(NamedTuple):
    """SEEBECK_A/B: Seebeck voltages of TEDs first_ted..first_ted+3, V (NaN = invalid)."""

    axis: int
    counter: int
    first_ted: int
    seebeck_v: tuple[float, ...]


class DriveFrame(NamedTuple):
    """DRIVE_A/B/C: RMS drive current (A, NaN = n/a) and applied signed duty from first_ted.

    3 TEDs (A: 0-2, B: 3-5) or 2 (C: 6-7). ``current_a`` is the RMS over the driven time and
    ``duty`` the window mean, so P = i^2 * |duty| (seed eq. 4-6) holds for the window.
    """

    axis: int
    counter: int
    first_ted: int
    current_a: tuple[float, ...]
    duty: tuple[float, ...]


#: ``BoardReport.parts`` of a whole report: all six classic frames (bit k = ReportPart k).
REPORT_PARTS_ALL = 0b111111


class BoardReport(NamedTuple):
    """One report of a board: what REPORT_FD decodes to, and what the assembler builds.

    ``seebeck_v`` (V, NaN = invalid), ``current_a`` (A, NaN = n/a) and ``duty`` (-1..1) have
    8 entries, TED 0..7. ``status.axis`` and ``status.counter`` equal ``axis`` and ``counter``.

    ``parts``: the classic frames it was built from, bit k = :class:`ReportPart` k;
    :data:`REPORT_PARTS_ALL` (the default) for a whole report. A *partial* report
    (:meth:`ReportAssembler.flush`) has NaN in ``seebeck_v``, ``current_a`` and ``duty``
    where its SEEBECK or DRIVE frame is missing; without its STATUS frame (bit 0 clear) its
    ``status`` is the board's previous one (see :meth:`ReportAssembler.flush`).
    """

    axis: int
    counter: int
    status: BoardStatus
    seebeck_v: tuple[float, ...]
    current_a: tuple[float, ...]
    duty: tuple[float, ...]
    parts: int = REPORT_PARTS_ALL

    @property
    def complete(self) -> bool:
        """Whether every frame of the report arrived (always True for REPORT_FD)."""
        return self.parts == REPORT_PARTS_ALL



#: Everything :meth:`Codec.decode` returns.
Frame = Union[HostHeartbeat, DutyCommand, BoardControl, BoardStatus, SeebeckFrame,
              DriveFrame, BoardReport]
#: The frames a board sends (input of :meth:`ReportAssembler.feed`).
ReportFrame = Union[BoardStatus, SeebeckFrame, DriveFrame, BoardReport]

#: Builds a NamedTuple without the Python-level __new__ call (the decoders' hot path).
new_value = tuple.__new__



def summary_flags(flags: int, saturated_mask: int, open_mask: int,
                  overcurrent_mask: int) -> BoardFlag:
    """Return ``flags`` with ADC_SATURATED, OPEN_TED, OVER_CURRENT set from the masks."""
    out = BoardFlag(flags) & ~MASK_FLAGS
    if saturated_mask:
        out |= BoardFlag.ADC_SATURATED
    if open_mask:
        out |= BoardFlag.OPEN_TED
    if overcurrent_mask:
        out |= BoardFlag.OVER_CURRENT
    return out


def split_report(report: BoardReport) -> tuple[BoardStatus, SeebeckFrame, SeebeckFrame,
                                               DriveFrame, DriveFrame, DriveFrame]:
    """Return the six classic frame values of a report (STATUS, SEEBECK_A/B, DRIVE_A/B/C)."""
    a, c = report.axis, report.counter
    s, i, d = report.seebeck_v, report.current_a, report.duty
    return (report.status,
            SeebeckFrame(a, c, 0, tuple(s[0:4])), SeebeckFrame(a, c, 4, tuple(s[4:8])),
            DriveFrame(a, c, 0, tuple(i[0:3]), tuple(d[0:3])),
            DriveFrame(a, c, 3, tuple(i[3:6]), tuple(d[3:6])),
            DriveFrame(a, c, 6, tuple(i[6:8]), tuple(d[6:8])))


def check_int(name: str, value: int, low: int, high: int) -> int:
    """Return ``value`` as an int, or raise ProtocolError unless an integer in low..high."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ProtocolError(f'{name} must be an integer, got {value!r}')
    if not low <= value <= high:
        raise ProtocolError(f'{name} {value} is not in {low}..{high}')
    return int(value)


def check_count(name: str, values: Sequence[float], count: int) -> Sequence[float]:
    """Return ``values``, or raise ProtocolError unless it has ``count`` entries."""
    if len(values) != count:
        raise ProtocolError(f'{name} must have {count} entries, got {len(values)}')
    return values


def check_status_of(report: BoardReport) -> None:
    """Raise ProtocolError unless ``report.status`` belongs to ``report`` (axis, counter)."""
    status = report.status
    if status.axis != report.axis or status.counter != report.counter:
        raise ProtocolError(f'status of axis {status.axis} counter {status.counter} in the '
                            f'report of axis {report.axis} counter {report.counter}')
