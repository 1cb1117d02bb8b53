"""The decoders of every frame kind, built from the frame-layout table.

Each decoder is a closure, built once per board and codec, with its shifts, masks, NaN raw
values and ranges bound as local constants: the driver's hot path decodes 3,600 frames a
second. :data:`DECODERS` maps a frame kind's name to ``make(axis, crc_seed) -> decode``;
:class:`~ted_array_driver.core.protocol.codec.Codec` dispatches on the arbitration id.
"""

from __future__ import annotations

import binascii
import math
from collections.abc import Callable
from typing import Union

from ted_array_driver.core.errors import ProtocolError
from ted_array_driver.core.protocol.spec import (
    BOARD_CONTROL,
    DRIVE_FRAMES,
    DUTY_CMD,
    DUTY_CMD_FD,
    DUTY_INVALID_RAW,
    EMBEDDED_OFFSETS,
    FD_BODY_BYTES,
    FLAG_SIGNAL_NAMES,
    FRAMES,
    HOST_HEARTBEAT,
    REPORT_FD,
    SEEBECK_FRAMES,
    STATUS,
    TEDS_PER_BOARD,
    BoardFlag,
    FrameLayout,
    Signal,
)
from ted_array_driver.core.protocol.values import (
    REPORT_PARTS_ALL,
    BoardControl,
    BoardReport,
    BoardStatus,
    DriveFrame,
    DutyCommand,
    Frame,
    HostHeartbeat,
    SeebeckFrame,
    new_value,
)

_Data = Union[bytes, bytearray]
Decoder = Callable[[_Data], Frame]
_M64 = (1 << 64) - 1
#: Expected summary bits (flags & 7) from (saturated, overcurrent, open) being non-zero.
SUMMARY_OF_MASKS = (0, 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07)


def _physical(signal: Signal) -> tuple[float, ...]:
    """Physical value of every unsigned raw field of ``signal``: one index decodes it.

    NaN for the NaN raw value and for raw values outside the signal's range (a decoder
    rejects those before it looks them up).
    """
    out = []
    for field in range(1 << signal.length):
        raw = field - (1 << signal.length) if signal.signed and field >> (
            signal.length - 1) else field
        valid = signal.low <= raw <= signal.high
        out.append(raw * signal.factor if valid else math.nan)
    return tuple(out)


DUTY_SIGNAL = DUTY_CMD.signals[0]
_DUTY_INVALID = DUTY_INVALID_RAW & DUTY_SIGNAL.mask
_DUTY = _physical(DUTY_SIGNAL)
_SEEBECK = _physical(SEEBECK_FRAMES[0][0].signal('Seebeck0'))
_CURRENT = _physical(DRIVE_FRAMES[0][0].signal('Current0'))
_FLAGS: tuple[BoardFlag, ...] = tuple(BoardFlag(i) for i in range(256))
# Duty commands carry one byte per TED, TED i in byte i: the decoders index the bytes.
assert [s.start for s in DUTY_CMD.signals] == [8 * i for i in range(TEDS_PER_BOARD)]
assert all(s.length == 8 and s.signed for s in DUTY_CMD.signals)


def _reserved_reason(layout: FrameLayout) -> str:
    text = layout.reserved_text()
    return f'reserved {text} {"is" if text.startswith("byte ") else "are"} not 0'


# -- decoding of the report payloads (shared by the classic frames and REPORT_FD) ------------


def _status_parser() -> Callable[[int, int], BoardStatus]:
    """Return ``parse(axis, v)``: a STATUS payload given as a little-endian integer."""
    reserved, reserved_reason = STATUS.reserved_mask, _reserved_reason(STATUS)
    counter_mask = STATUS.signal('Counter').mask
    flags_at = STATUS.signal(FLAG_SIGNAL_NAMES[0]).start
    saturated_at = STATUS.signal('SaturatedMask').start
    open_at = STATUS.signal('OpenMask').start
    overcurrent_at = STATUS.signal('OverCurrentMask').start
    temp = STATUS.signal('HeatExchangerTemp')
    temp_at, temp_mask, temp_sign = temp.start, temp.mask, 1 << (temp.length - 1)
    temp_nan, temp_factor = (temp.nan_raw or 0) & temp.mask, temp.factor
    divider = STATUS.signal('ReportDivider')
    divider_at, divider_low, divider_high = divider.start, divider.low, divider.high
    thermocouple = int(BoardFlag.THERMOCOUPLE_FAULT)
    flags_t, summary, new = _FLAGS, SUMMARY_OF_MASKS, new_value

    def parse(axis: int, v: int) -> BoardStatus:
        if v & reserved:
            raise ProtocolError(reserved_reason)
        flags = (v >> flags_at) & 0xFF
        saturated = (v >> saturated_at) & 0xFF
        open_mask = (v >> open_at) & 0xFF
        overcurrent = (v >> overcurrent_at) & 0xFF
        raw_temp = (v >> temp_at) & temp_mask
        report_divider = (v >> divider_at) & 0xFF
        if not divider_low <= report_divider <= divider_high:
            raise ProtocolError(f'ReportDivider {report_divider} is not in '
                                f'{divider_low}..{divider_high}')
        if flags & 7 != summary[(saturated != 0) | (overcurrent != 0) << 1
                                | (open_mask != 0) << 2]:
            raise ProtocolError(f'flags 0x{flags:02x} disagree with the fault masks '
                                f'(saturated 0x{saturated:02x}, open 0x{open_mask:02x}, '
                                f'over-current 0x{overcurrent:02x})')
        if raw_temp == temp_nan:
            temp_c = math.nan
        elif flags & thermocouple:
            raise ProtocolError('THERMOCOUPLE_FAULT with a heat-exchanger temperature')
        else:
            temp_c = (raw_temp - 2 * temp_sign if raw_temp & temp_sign else raw_temp) \
                * temp_factor
        return new(BoardStatus, (axis, v & counter_mask, flags_t[flags], saturated, open_mask,
                                 overcurrent, temp_c, report_divider))
    return parse


def _seebeck_parser(layout: FrameLayout) -> Callable[[int], tuple[float, ...]]:
    """Return ``parse(v)``: the four Seebeck voltages of a SEEBECK payload, V."""
    t = _SEEBECK
    s0, s1, s2, s3 = (s.start for s in layout.signals[1:])
    m = layout.signals[1].mask

    def parse(v: int) -> tuple[float, ...]:
        return (t[(v >> s0) & m], t[(v >> s1) & m], t[(v >> s2) & m], t[(v >> s3) & m])
    return parse


def _drive_parser(layout: FrameLayout
                  ) -> Callable[[int], tuple[tuple[float, ...], tuple[float, ...]]]:
    """Return ``parse(v)``: (currents A, applied duties) of a DRIVE payload."""
    c, d = _CURRENT, _DUTY
    currents = [s for s in layout.signals if s.name.startswith('Current')]
    duties = [s for s in layout.signals if s.name.startswith('AppliedDuty')]
    cm, dm = currents[0].mask, duties[0].mask
    invalid = _DUTY_INVALID
    reserved, reserved_reason = layout.reserved_mask, _reserved_reason(layout)
    duty_reason = 'an AppliedDuty raw value is -128 (invalid)'
    if len(currents) == 3:
        c0, c1, c2 = (s.start for s in currents)
        d0, d1, d2 = (s.start for s in duties)

        def parse3(v: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
            r0, r1, r2 = (v >> d0) & dm, (v >> d1) & dm, (v >> d2) & dm
            if r0 == invalid or r1 == invalid or r2 == invalid:
                raise ProtocolError(duty_reason)
            return ((c[(v >> c0) & cm], c[(v >> c1) & cm], c[(v >> c2) & cm]),
                    (d[r0], d[r1], d[r2]))
        assert not reserved
        return parse3
    assert len(currents) == 2
    c0, c1 = (s.start for s in currents)
    d0, d1 = (s.start for s in duties)

    def parse2(v: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
        if v & reserved:
            raise ProtocolError(reserved_reason)
        r0, r1 = (v >> d0) & dm, (v >> d1) & dm
        if r0 == invalid or r1 == invalid:
            raise ProtocolError(duty_reason)
        return (c[(v >> c0) & cm], c[(v >> c1) & cm]), (d[r0], d[r1])
    return parse2


_parse_status = _status_parser()
_SEEBECK_PARSERS = tuple(_seebeck_parser(layout) for layout, _first, _n in SEEBECK_FRAMES)
_DRIVE_PARSERS = tuple(_drive_parser(layout) for layout, _first, _n in DRIVE_FRAMES)


# -- per-id decoders, built once per Codec (closures: no per-call lookups) -------------------


def _heartbeat_decoder(_axis: int, _crc_seed: int) -> Decoder:
    layout = HOST_HEARTBEAT
    reserved, reason = layout.reserved_mask, _reserved_reason(layout)
    counter = layout.signal('Counter')
    counter_at, counter_mask = counter.start, counter.mask
    enabled_at = layout.signal('OutputsEnabled').start

    def decode(data: _Data) -> Frame:
        v = int.from_bytes(data, 'little')
        if v & reserved:
            raise ProtocolError(reason)
        return new_value(HostHeartbeat, ((v >> counter_at) & counter_mask,
                                          (v >> enabled_at) & 1 == 1))
    return decode


def _duty_decoder(axis: int, _crc_seed: int) -> Decoder:
    t = _DUTY
    invalid = _DUTY_INVALID

    def decode(data: _Data) -> Frame:
        if invalid in data:
            raise ProtocolError(f'Duty{data.index(invalid)} raw -128 is invalid')
        b0, b1, b2, b3, b4, b5, b6, b7 = data
        return new_value(DutyCommand, (axis, (t[b0], t[b1], t[b2], t[b3], t[b4], t[b5],
                                              t[b6], t[b7]), None))
    return decode


def _duty_fd_decoder(axis: int, crc_seed: int) -> Decoder:
    t = _DUTY
    invalid = _DUTY_INVALID
    layout = DUTY_CMD_FD
    body = layout.signal('Crc').start // 8
    counter_byte = layout.signal('Counter').start // 8
    reserved, reason = layout.reserved_mask, _reserved_reason(layout)

    def decode(data: _Data) -> Frame:
        if binascii.crc_hqx(data[:body], crc_seed) != data[body] | data[body + 1] << 8:
            raise ProtocolError('CRC mismatch')
        if int.from_bytes(data, 'little') & reserved:
            raise ProtocolError(reason)
        duties = data[:TEDS_PER_BOARD]
        if invalid in duties:
            raise ProtocolError(f'Duty{duties.index(invalid)} raw -128 is invalid')
        b0, b1, b2, b3, b4, b5, b6, b7 = duties
        return new_value(DutyCommand, (axis, (t[b0], t[b1], t[b2], t[b3], t[b4], t[b5],
                                              t[b6], t[b7]), data[counter_byte]))
    return decode


def _control_decoder(axis: int, _crc_seed: int) -> Decoder:
    layout = BOARD_CONTROL
    reserved, reason = layout.reserved_mask, _reserved_reason(layout)
    enable_at = layout.signal('Enable').start
    clear_at = layout.signal('ClearFaults').start
    divider = layout.signal('ReportDivider')
    divider_at, divider_mask, divider_high = divider.start, divider.mask, divider.high

    def decode(data: _Data) -> Frame:
        v = int.from_bytes(data, 'little')
        if v & reserved:
            raise ProtocolError(reason)
        report_divider = (v >> divider_at) & divider_mask
        if report_divider > divider_high:
            raise ProtocolError(f'ReportDivider {report_divider} is not in '
                                f'0..{divider_high}')
        return new_value(BoardControl, (axis, bool((v >> enable_at) & 1),
                                        bool((v >> clear_at) & 1), report_divider))
    return decode


def _status_decoder(axis: int, _crc_seed: int) -> Decoder:
    parse = _parse_status

    def decode(data: _Data) -> Frame:
        return parse(axis, int.from_bytes(data, 'little'))
    return decode


def _seebeck_decoder(index: int) -> Callable[[int, int], Decoder]:
    layout, first_ted, _count = SEEBECK_FRAMES[index]
    t = _SEEBECK
    s0, s1, s2, s3 = (s.start for s in layout.signals[1:])
    m = layout.signals[1].mask
    counter_mask = layout.signal('Counter').mask

    def make(axis: int, _crc_seed: int) -> Decoder:
        # The parse inlined: SEEBECK frames are a third of the driver's frames.
        def decode(data: _Data) -> Frame:
            v = int.from_bytes(data, 'little')
            return new_value(SeebeckFrame, (axis, v & counter_mask, first_ted, (
                t[(v >> s0) & m], t[(v >> s1) & m], t[(v >> s2) & m], t[(v >> s3) & m])))
        return decode
    return make


def _drive_decoder(index: int) -> Callable[[int, int], Decoder]:
    _layout, first_ted, _count = DRIVE_FRAMES[index]
    parse = _DRIVE_PARSERS[index]
    counter_mask = STATUS.signal('Counter').mask

    def make(axis: int, _crc_seed: int) -> Decoder:
        def decode(data: _Data) -> Frame:
            v = int.from_bytes(data, 'little')
            current_a, duty = parse(v)
            return new_value(DriveFrame, (axis, v & counter_mask, first_ted, current_a, duty))
        return decode
    return make


def _report_fd_decoder(axis: int, crc_seed: int) -> Decoder:
    body = FD_BODY_BYTES
    counter_mask = STATUS.signal('Counter').mask
    _o0, o1, o2, o3, o4, o5 = EMBEDDED_OFFSETS
    parse_status = _parse_status
    seebeck_a, seebeck_b = _SEEBECK_PARSERS
    drive_a, drive_b, drive_c = _DRIVE_PARSERS
    m64 = _M64

    def decode(data: _Data) -> Frame:
        payload = data[:body]
        if binascii.crc_hqx(payload, crc_seed) != data[body] | data[body + 1] << 8:
            raise ProtocolError('CRC mismatch')
        v = int.from_bytes(payload, 'little')
        counter = v & counter_mask
        if ((v >> o1) & counter_mask, (v >> o2) & counter_mask, (v >> o3) & counter_mask,
                (v >> o4) & counter_mask, (v >> o5) & counter_mask) != (counter,) * 5:
            raise ProtocolError('the embedded frames do not share one counter')
        status = parse_status(axis, v & m64)
        current_a, duty_a = drive_a((v >> o3) & m64)
        current_b, duty_b = drive_b((v >> o4) & m64)
        current_c, duty_c = drive_c(v >> o5)
        return new_value(BoardReport, (
            axis, counter, status, seebeck_a((v >> o1) & m64) + seebeck_b((v >> o2) & m64),
            current_a + current_b + current_c, duty_a + duty_b + duty_c, REPORT_PARTS_ALL))
    return decode


#: The decoder factory of each frame kind: ``make(axis, crc_seed) -> decode(data)``.
DECODERS: dict[str, Callable[[int, int], Decoder]] = {
    HOST_HEARTBEAT.name: _heartbeat_decoder, DUTY_CMD.name: _duty_decoder,
    DUTY_CMD_FD.name: _duty_fd_decoder, BOARD_CONTROL.name: _control_decoder,
    STATUS.name: _status_decoder, REPORT_FD.name: _report_fd_decoder,
    **{layout.name: _seebeck_decoder(i) for i, (layout, _f, _n) in enumerate(SEEBECK_FRAMES)},
    **{layout.name: _drive_decoder(i) for i, (layout, _f, _n) in enumerate(DRIVE_FRAMES)}}
assert set(DECODERS) == {layout.name for layout in FRAMES}
