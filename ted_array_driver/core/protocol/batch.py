"""Many reports at once: the simulator's hot path, with numpy, byte for byte the codec's.

:class:`ReportBatch` holds the reports of ``n`` boards as arrays; :func:`encode_payloads`
validates them as :meth:`Codec.encode_report` validates one report (the same raw values,
the same errors) and packs them. One row per report, one column per raw field
(:data:`COLUMNS`, derived from the frame-layout table). The bit packing is one integer
matrix product: a frame's payload is the sum of its raw fields, each shifted to its bit
offset (the fields do not overlap), i.e. fields @ (2 ** offset) with a (field, frame)
table of offsets taken from :data:`~ted_array_driver.core.protocol.spec.CLASSIC_REPORT`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.errors import ProtocolError
from ted_array_driver.core.protocol.spec import (
    CLASSIC_REPORT,
    DRIVE_FRAMES,
    FLAG_SIGNAL_NAMES,
    MAX_BOARDS,
    SEEBECK_FRAMES,
    STATUS,
    TEDS_PER_BOARD,
    BoardFlag,
    Signal,
)
from ted_array_driver.core.protocol.values import (
    REPORT_PARTS_ALL,
    BoardReport,
    BoardStatus,
    check_count,
    check_int,
    check_status_of,
    new_value,
)

__all__ = [
    'ReportBatch',
]


class ReportBatch(NamedTuple):
    """The reports of ``n`` boards as arrays, one row per report, in the order they are sent.

    The input of :meth:`Codec.encode_reports` (the simulator's board emulation produces
    it): field for field a :class:`BoardReport` with its :class:`BoardStatus` flattened in,
    each field an array with one entry per report. ``axis``, ``counter`` (0..15), ``flags``,
    ``saturated_mask``, ``open_mask``, ``overcurrent_mask`` (0..255) and ``report_divider``
    (1..20) are integer arrays of shape (n,); ``heat_exchanger_c`` is (n,) degC, NaN = not
    available; ``seebeck_v`` (V, NaN = invalid), ``current_a`` (A, NaN = n/a) and ``duty``
    (-1..1) are (n, 8), TED 0..7. Nothing is checked here: the encoder validates.
    """

    axis: npt.NDArray[np.integer[Any]]
    counter: npt.NDArray[np.integer[Any]]
    flags: npt.NDArray[np.integer[Any]]
    saturated_mask: npt.NDArray[np.integer[Any]]
    open_mask: npt.NDArray[np.integer[Any]]
    overcurrent_mask: npt.NDArray[np.integer[Any]]
    heat_exchanger_c: npt.NDArray[np.float64]
    report_divider: npt.NDArray[np.integer[Any]]
    seebeck_v: npt.NDArray[np.float64]
    current_a: npt.NDArray[np.float64]
    duty: npt.NDArray[np.float64]

    @property
    def size(self) -> int:
        """Number of reports (``len()`` of a NamedTuple is its number of fields)."""
        return len(self.axis)

    @classmethod
    def from_reports(cls, reports: Sequence[BoardReport]) -> ReportBatch:
        """Return the batch of ``reports``; raise ProtocolError where encode_report would.

        The integer fields are checked for their type as :meth:`Codec.encode_report` checks
        them (an integer, not a bool), and each status must belong to its report.
        """
        def ints(name: str, values: Iterable[int]) -> npt.NDArray[np.int64]:
            # The type check of encode_report; its ranges are the encoder's to check.
            return np.array([check_int(name, v, -(1 << 63), (1 << 63) - 1) for v in values],
                            dtype=np.int64)

        def floats(name: str, rows: list[Sequence[float]], count: int
                   ) -> npt.NDArray[np.float64]:
            for row in rows:
                check_count(name, row, count)
            try:
                return np.array(rows, dtype=np.float64).reshape(len(rows), count)
            except (TypeError, ValueError) as exc:
                raise ProtocolError(f'{name} must be numbers: {exc}') from exc

        for report in reports:
            check_status_of(report)
        statuses = [r.status for r in reports]
        return cls(
            ints('axis', (r.axis for r in reports)),
            ints('counter', (r.counter for r in reports)),
            ints('flags', (s.flags for s in statuses)),
            ints('saturated_mask', (s.saturated_mask for s in statuses)),
            ints('open_mask', (s.open_mask for s in statuses)),
            ints('overcurrent_mask', (s.overcurrent_mask for s in statuses)),
            floats('heat_exchanger_c', [[s.heat_exchanger_c] for s in statuses], 1)[:, 0],
            ints('report_divider', (s.report_divider for s in statuses)),
            floats('seebeck_v', [r.seebeck_v for r in reports], TEDS_PER_BOARD),
            floats('current_a', [r.current_a for r in reports], TEDS_PER_BOARD),
            floats('duty', [r.duty for r in reports], TEDS_PER_BOARD))

    def to_reports(self) -> list[BoardReport]:
        """Return the reports as :class:`BoardReport` values (Python ints and floats)."""
        out = []
        for (a, c, flags, saturated, open_mask, overcurrent, temp_c, divider, seebeck_v,
             current_a, duty) in zip(*(np.asarray(f).tolist() for f in self), strict=True):
            status = new_value(BoardStatus, (a, c, BoardFlag(flags), saturated, open_mask,
                                        overcurrent, temp_c, divider))
            out.append(new_value(BoardReport, (a, c, status, tuple(seebeck_v), tuple(current_a),
                                          tuple(duty), REPORT_PARTS_ALL)))
        return out


class Column(NamedTuple):
    """One raw field of a report: its ReportBatch field, the signal that carries it."""

    name: str                #: the name errors give (encode_report's)
    signal: Signal | None    #: the signal of the table (None: the axis, in no payload)
    low: int                 #: range of the raw value
    high: int
    per_raw: float           #: raw step (1 for the integer fields)
    nan_raw: int | None      #: raw value of NaN where NaN is allowed (None: an error)
    bits: int                #: width of the field (two's complement for the signed ones)


def _column(name: str, signal: Signal, high: int | None = None, bits: int | None = None
            ) -> Column:
    return Column(name, signal, signal.low, signal.high if high is None else high,
                  signal.factor, signal.nan_raw, signal.length if bits is None else bits)


#: The integer fields of a ReportBatch, the first columns, in this order.
INT_FIELDS = ('axis', 'counter', 'flags', 'saturated_mask', 'open_mask', 'overcurrent_mask',
              'report_divider')
_STATUS_SIGNALS = ('Counter', FLAG_SIGNAL_NAMES[0], 'SaturatedMask', 'OpenMask',
                   'OverCurrentMask', 'ReportDivider')
_TED_SIGNALS = {s.name: s for layout, _first, _n in SEEBECK_FRAMES + DRIVE_FRAMES
                for s in layout.signals[1:]}
#: Every raw field of a report, in the order of the (n, columns) matrices below.
COLUMNS = (
    [Column('axis', None, 0, MAX_BOARDS - 1, 1.0, None, 0)]      # the codec's axes
    + [_column(name, STATUS.signal(signal), *((255, 8) if name == 'flags' else ()))
       for name, signal in zip(INT_FIELDS[1:], _STATUS_SIGNALS, strict=True)]
    + [_column('heat_exchanger_c', STATUS.signal('HeatExchangerTemp'))]
    + [_column(f'{kind}{i}', _TED_SIGNALS[f'{kind}{i}'])
       for kind in ('Seebeck', 'Current', 'AppliedDuty') for i in range(TEDS_PER_BOARD)])
_COL_TEMP = len(INT_FIELDS)
_COL_SEEBECK = _COL_TEMP + 1
_COL_CURRENT = _COL_SEEBECK + TEDS_PER_BOARD
_COL_DUTY = _COL_CURRENT + TEDS_PER_BOARD
_PER_RAW = np.array([c.per_raw for c in COLUMNS])
_LOW = np.array([c.low for c in COLUMNS], dtype=np.float64)
_HIGH = np.array([c.high for c in COLUMNS], dtype=np.float64)
_NAN_OK = np.array([c.nan_raw is not None for c in COLUMNS])
_NAN_RAW = np.array([c.nan_raw or 0 for c in COLUMNS], dtype=np.float64)
_FIELD_MASK = np.array([(1 << c.bits) - 1 for c in COLUMNS], dtype=np.int64)
#: Summary bits of the flags (summary_flags): saturated 1, open 4, over-current 2.
_SUMMARY_BITS = np.array([BoardFlag.ADC_SATURATED, BoardFlag.OPEN_TED, BoardFlag.OVER_CURRENT])
_TEMP_NAN_RAW = COLUMNS[_COL_TEMP].nan_raw


def _payload_layout() -> npt.NDArray[np.uint64]:
    """Return the (columns, 6) table of 2 ** (bit offset) of each raw field in each frame.

    Frames (columns): CLASSIC_REPORT, i.e. STATUS, SEEBECK_A, SEEBECK_B, DRIVE_A, DRIVE_B,
    DRIVE_C; the offsets are the table's (spec.py).
    """
    column_of = {c.signal.name: i for i, c in enumerate(COLUMNS) if c.signal is not None}
    layout = np.zeros((len(COLUMNS), len(CLASSIC_REPORT)), dtype=np.uint64)
    for frame, spec in enumerate(CLASSIC_REPORT):
        for signal in spec.signals:
            column = column_of.get(signal.name)
            if column is not None:          # the other flag bits ride in the flags column
                layout[column, frame] = 1 << signal.start
    return layout


_PAYLOAD_LAYOUT = _payload_layout()


def _batch_matrix(batch: ReportBatch) -> npt.NDArray[np.float64]:
    """Return the values of ``batch`` as one (n, columns) float matrix (COLUMNS' order).

    Checks shapes and types: integer arrays for the integer fields (float64 holds their
    values exactly, and whatever it cannot hold is out of range).
    """
    n = len(batch.axis) if np.ndim(batch.axis) == 1 else -1
    x = np.empty((max(n, 0), len(COLUMNS)))
    for column, name in enumerate(INT_FIELDS):
        values = np.asarray(getattr(batch, name))
        if values.shape != (n,) or values.dtype.kind not in 'iu':
            raise ProtocolError(f'{name} must be integers of shape (n,), got {values.dtype} of '
                                f'shape {values.shape} (n = {n})')
        x[:, column] = values
    for name, first, shape in (('heat_exchanger_c', _COL_TEMP, (n,)),
                               ('seebeck_v', _COL_SEEBECK, (n, TEDS_PER_BOARD)),
                               ('current_a', _COL_CURRENT, (n, TEDS_PER_BOARD)),
                               ('duty', _COL_DUTY, (n, TEDS_PER_BOARD))):
        try:
            values = np.asarray(getattr(batch, name), dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ProtocolError(f'{name} must be numbers of shape {shape}: {exc}') from exc
        if values.shape != shape:
            raise ProtocolError(f'{name} must have shape {shape}, got {values.shape}')
        width = shape[1] if len(shape) == 2 else 1
        x[:, first:first + width] = values.reshape(n, width)
    return x


def raw_fields(batch: ReportBatch, axes: int) -> npt.NDArray[np.int64]:
    """Validate ``batch`` as encode_report does; return its raw fields, (n, columns).

    ``axes``: the boards of the codec (the axis must be below it).
    """
    high = _HIGH.copy()
    high[0] = axes - 1
    x = _batch_matrix(batch)
    with np.errstate(over='ignore'):            # a huge value: inf, out of range below
        raw = np.rint(x / _PER_RAW)             # half to even, as round() in the codec
    nan = np.isnan(raw) & _NAN_OK
    ok = (raw >= _LOW) & (raw <= high)          # False for NaN and +-inf
    ok |= nan
    if not ok.all():
        i, column = np.unravel_index(int(np.argmax(~ok)), ok.shape)
        spec = COLUMNS[column]
        value = float(x[i, column])
        if column < len(INT_FIELDS):
            reason = (f'{getattr(batch, spec.name)[i]} is not in '
                      f'{spec.low}..{int(high[column])}')
        elif not math.isfinite(value):
            reason = f'must be finite, got {value}'
        else:
            reason = (f'{value:g} is outside {round(spec.low * spec.per_raw, 12):g}..'
                      f'{round(spec.high * spec.per_raw, 12):g}')
        raise ProtocolError(f'report {i}: {spec.name} {reason}')
    np.copyto(raw, _NAN_RAW, where=nan)
    fields: npt.NDArray[np.int64] = raw.astype(np.int64)
    flags = fields[:, 2]
    disagree = (flags & 7) != (fields[:, 3:6] != 0) @ _SUMMARY_BITS
    if disagree.any():
        row = int(np.argmax(disagree))
        raise ProtocolError(f'report {row}: flags {BoardFlag(int(flags[row]))!r} disagree '
                            'with the fault masks: use summary_flags()')
    thermocouple = flags & BoardFlag.THERMOCOUPLE_FAULT.value
    if thermocouple.any():
        faulty = (thermocouple != 0) & (fields[:, _COL_TEMP] != _TEMP_NAN_RAW)
        if faulty.any():
            raise ProtocolError(f'report {int(np.argmax(faulty))}: THERMOCOUPLE_FAULT requires '
                                'heat_exchanger_c = NaN')
    return fields


def payloads(fields: npt.NDArray[np.int64]) -> npt.NDArray[np.uint64]:
    """Return the (n, 6) classic payloads of raw ``fields``, little-endian uint64 each.

    Columns: STATUS, SEEBECK_A, SEEBECK_B, DRIVE_A, DRIVE_B, DRIVE_C, each the frame's bytes
    as an integer (what the codec's scalar encoders return for one report).
    """
    unsigned = (fields & _FIELD_MASK).astype(np.uint64)
    out: npt.NDArray[np.uint64] = np.matmul(unsigned, _PAYLOAD_LAYOUT)
    return out.astype('<u8', copy=False)


def encode_payloads(batch: ReportBatch, axes: int) -> tuple[npt.NDArray[np.int64], bytes]:
    """Validate and pack ``batch``: (its axes, (n,), the 6 payloads of each row as bytes).

    Row r's payloads are bytes 48 r .. 48 r + 47, each 8 bytes (DRIVE_C's last 2 unused).
    """
    fields = raw_fields(batch, axes)
    return fields[:, 0], payloads(fields).tobytes()
