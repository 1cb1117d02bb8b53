"""The codec: every frame of the protocol to its typed value and back, strictly.

Used unchanged by the driver (encodes commands, decodes reports) and by the simulator's
board emulation (decodes commands, encodes reports), so the two cannot drift apart. Every
bit position, width, factor, NaN raw value, range and DLC comes from the frame-layout table
(:mod:`ted_array_driver.core.protocol.spec`); the decoders are closures built once per
codec from it, with their shifts and masks bound as local constants (the driver's hot path).

Decoding is strict: :meth:`Codec.decode` raises :class:`ProtocolError` (and nothing else)
for any frame that is not exactly a valid frame of the configured profile, and every frame
it accepts re-encodes to the same bytes, so a corrupted frame is never taken for a reading.
"""

from __future__ import annotations

import binascii
import math
from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt
from can import Message

from ted_array_driver.core.errors import ProtocolError
from ted_array_driver.core.geometry import AXES
from ted_array_driver.core.protocol import values
from ted_array_driver.core.protocol.batch import ReportBatch, encode_payloads
from ted_array_driver.core.protocol.decoders import (
    DECODERS,
    DUTY_SIGNAL,
    SUMMARY_OF_MASKS,
    Decoder,
)
from ted_array_driver.core.protocol.spec import (
    BOARD_CONTROL,
    BOARD_CONTROL_ID,
    CLASSIC_REPORT,
    CRC_INIT,
    DRIVE_FRAMES,
    DUTY_CMD,
    DUTY_CMD_FD,
    DUTY_CMD_ID,
    EMBEDDED_OFFSETS,
    FD_BODY_BYTES,
    FLAG_SIGNAL_NAMES,
    FRAMES,
    HOST_HEARTBEAT,
    MAX_BOARDS,
    REPORT_FD,
    REPORT_ID,
    REPORT_ID_STRIDE,
    SEEBECK_FRAMES,
    STATUS,
    TEDS_PER_BOARD,
    BoardFlag,
    Profile,
    ReportPart,
    Signal,
    report_frame_id,
)
from ted_array_driver.core.protocol.values import (
    BoardReport,
    BoardStatus,
    Frame,
    check_count,
    check_int,
    check_status_of,
)

__all__ = [
    'Codec',
]

# -- encoding helpers ------------------------------------------------------------------------


def _to_raw(name: str, value: float, signal: Signal) -> int:
    """Round ``value`` to the nearest raw step of ``signal``; NaN to its NaN raw, if any."""
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ProtocolError(f'{name} must be a number, got {value!r}') from exc
    if math.isnan(x) and signal.nan_raw is not None:
        return signal.nan_raw
    if not math.isfinite(x):
        raise ProtocolError(f'{name} must be finite, got {x}')
    scaled = x / signal.factor
    raw = round(scaled) if math.isfinite(scaled) else signal.high + 1     # huge: out of range
    if not signal.low <= raw <= signal.high:
        raise ProtocolError(f'{name} {x:g} is outside {signal.minimum:g}..{signal.maximum:g}')
    return raw


def _seebeck_int(counter: int, seebeck_v: Sequence[float], index: int) -> int:
    layout, first_ted, count = SEEBECK_FRAMES[index]
    v = counter
    for i, value in enumerate(check_count('seebeck_v', seebeck_v, count)):
        signal = layout.signals[1 + i]
        v |= (_to_raw(signal.name, value, signal) & signal.mask) << signal.start
    return v


def _drive_int(counter: int, current_a: Sequence[float], duty: Sequence[float],
               index: int) -> int:
    layout, first_ted, count = DRIVE_FRAMES[index]
    v = counter
    currents = check_count('current_a', current_a, count)
    duties = check_count('duty', duty, count)
    for i in range(count):
        current, applied = layout.signals[1 + 2 * i], layout.signals[2 + 2 * i]
        v |= (_to_raw(current.name, currents[i], current) & current.mask) << current.start
        v |= (_to_raw(applied.name, duties[i], applied) & applied.mask) << applied.start
    return v


_STATUS_FIELDS = (('counter', 'Counter'), ('flags', FLAG_SIGNAL_NAMES[0]),
                  ('saturated_mask', 'SaturatedMask'), ('open_mask', 'OpenMask'),
                  ('overcurrent_mask', 'OverCurrentMask'), ('report_divider', 'ReportDivider'))


def _status_int(status: BoardStatus) -> int:
    v = 0
    raw = {}
    for field, signal_name in _STATUS_FIELDS:
        signal = STATUS.signal(signal_name)
        high = 255 if field == 'flags' else signal.high
        raw[field] = check_int(field, getattr(status, field), signal.low, high)
        v |= raw[field] << signal.start
    flags = raw['flags']
    summary = SUMMARY_OF_MASKS[(raw['saturated_mask'] != 0) | (raw['overcurrent_mask'] != 0) << 1
                               | (raw['open_mask'] != 0) << 2]
    if flags & 7 != summary:
        raise ProtocolError(f'flags {BoardFlag(flags)!r} disagree with the fault masks: '
                            'use summary_flags()')
    temp = STATUS.signal('HeatExchangerTemp')
    raw_temp = _to_raw('heat_exchanger_c', status.heat_exchanger_c, temp)
    if flags & BoardFlag.THERMOCOUPLE_FAULT and raw_temp != temp.nan_raw:
        raise ProtocolError('THERMOCOUPLE_FAULT requires heat_exchanger_c = NaN')
    return v | (raw_temp & temp.mask) << temp.start


def _crc_seed(arbitration_id: int) -> int:
    """CRC-16/CCITT-FALSE state after the 2-byte big-endian id that starts every E2E CRC."""
    return binascii.crc_hqx(arbitration_id.to_bytes(2, 'big'), CRC_INIT)


def _message(arbitration_id: int, data: bytes, fd: bool = False) -> Message:
    return Message(arbitration_id=arbitration_id, is_extended_id=False, data=data,
                   dlc=len(data), is_fd=fd, bitrate_switch=fd, check=False)


_FIRST_TED_SEEBECK = {first: index for index, (_l, first, _n) in enumerate(SEEBECK_FRAMES)}
_FIRST_TED_DRIVE = {first: index for index, (_l, first, _n) in enumerate(DRIVE_FRAMES)}
_CLASSIC_LENGTHS = tuple(layout.length for layout in CLASSIC_REPORT)
_FD_PART = int(ReportPart.REPORT_FD)
_CLASSIC_PARTS = np.array([layout.base_id - REPORT_ID for layout in CLASSIC_REPORT],
                          dtype=np.int64)


class Codec:
    """Encoder and strict decoder of every frame of the protocol, for one bus configuration.

    ``axes`` boards (axis 0..axes-1) are configured; frames of other boards are rejected.
    ``profile`` selects classic CAN (6 report frames, classic DUTY_CMD) or CAN FD
    (REPORT_FD, DUTY_CMD_FD with counter and CRC); HOST_HEARTBEAT and BOARD_CONTROL are
    classic frames in both profiles.
    """

    def __init__(self, axes: int = AXES, profile: Profile = Profile.CLASSIC) -> None:
        if isinstance(axes, bool) or not isinstance(axes, int) or not 1 <= axes <= MAX_BOARDS:
            raise ProtocolError(f'axes must be an integer in 1..{MAX_BOARDS}, got {axes!r}')
        if not isinstance(profile, Profile):
            raise ProtocolError(f'profile must be a Profile, got {profile!r}')
        self.axes = axes
        self.profile = profile
        # arbitration id -> (decoder, dlc, is_fd, name): the whole dispatch of decode().
        table: dict[int, tuple[Decoder, int, bool, str]] = {}
        for layout in FRAMES:
            if profile not in layout.profiles:
                continue
            for a in range(axes if layout.per_board else 1):
                frame_id = layout.frame_id(a)
                table[frame_id] = (DECODERS[layout.name](a, _crc_seed(frame_id)),
                                   layout.length, layout.fd, layout.dbc_name(a))
        self._table = table
        self._crc_seeds = {i: _crc_seed(i) for i in table}
        self._encoders: dict[type, Callable[[Frame], Message]] = {
            values.HostHeartbeat: self._encode_heartbeat_value,
            values.DutyCommand: self._encode_duty_value,
            values.BoardControl: self._encode_control_value,
            BoardStatus: self._encode_status_value,
            values.SeebeckFrame: self._encode_seebeck_value,
            values.DriveFrame: self._encode_drive_value,
            BoardReport: self._encode_report_value,
        }

    def __repr__(self) -> str:
        return f'Codec(axes={self.axes}, profile={self.profile})'

    # -- ids -------------------------------------------------------------------------------

    @property
    def board_frame_ids(self) -> frozenset[int]:
        """Arbitration ids the boards send in this configuration (for receive filters)."""
        return frozenset(i for i in self._table if i >= REPORT_ID)

    @property
    def host_frame_ids(self) -> frozenset[int]:
        """Arbitration ids the host sends in this configuration (for receive filters)."""
        return frozenset(i for i in self._table if i < REPORT_ID)

    def frame_name(self, arbitration_id: int) -> str:
        """Return the DBC message name of ``arbitration_id``, or raise ProtocolError."""
        entry = self._table.get(arbitration_id)
        if entry is None:
            raise ProtocolError(self._unknown_id_reason(arbitration_id))
        return entry[3]

    # -- decoding --------------------------------------------------------------------------

    def decode(self, msg: Message) -> Frame:
        """Decode one frame into its typed value; raise ProtocolError if it is not valid.

        Rejects extended ids, remote and error frames, unknown ids, boards not configured,
        a wrong DLC, an FD flag that does not match the profile, reserved bits not 0, raw
        values out of range, and bad CRCs (FD). Every accepted frame re-encodes (see
        :meth:`encode`) to exactly its data bytes.
        """
        entry = self._table.get(msg.arbitration_id)
        data = msg.data
        if (entry is None or msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame
                or msg.is_fd != entry[2] or msg.dlc != entry[1] or len(data) != entry[1]):
            raise ProtocolError(self._frame_reason(msg))
        try:
            return entry[0](data)
        except ProtocolError as exc:
            raise ProtocolError(f'0x{msg.arbitration_id:03x} {entry[3]}: {exc}') from None

    def _unknown_id_reason(self, arbitration_id: int) -> str:
        name = f'0x{arbitration_id:03x}'
        board = None
        if DUTY_CMD_ID <= arbitration_id < BOARD_CONTROL_ID + MAX_BOARDS:
            board = (arbitration_id - DUTY_CMD_ID) % 0x20
            kind = ('DUTY_CMD', 'DUTY_CMD_FD', 'BOARD_CONTROL')[
                min((arbitration_id - DUTY_CMD_ID) // 0x20, 2)]
            other = {'DUTY_CMD': Profile.CLASSIC, 'DUTY_CMD_FD': Profile.FD}.get(kind)
        elif REPORT_ID <= arbitration_id < REPORT_ID + REPORT_ID_STRIDE * MAX_BOARDS:
            board, k = divmod(arbitration_id - REPORT_ID, REPORT_ID_STRIDE)
            if k not in ReportPart._value2member_map_:
                return f'{name}: unknown id (board {board} has no report frame {k})'
            kind = ReportPart(k).name
            other = Profile.FD if k == ReportPart.REPORT_FD else Profile.CLASSIC
        else:
            return f'{name}: unknown id'
        if board >= self.axes:
            return (f'{name}: {kind} of board {board}, which is not configured '
                    f'(axes={self.axes})')
        if other is not None and other is not self.profile:
            return (f'{name}: {kind} belongs to the {other.value} profile, this codec is '
                    f'{self.profile.value}')
        return f'{name}: unknown id'

    def _frame_reason(self, msg: Message) -> str:
        """Say why ``msg`` failed the header checks of :meth:`decode` (the slow path)."""
        i = msg.arbitration_id
        if msg.is_error_frame:
            return f'0x{i:03x}: error frame'
        if msg.is_extended_id:
            return f'0x{i:03x}: extended (29-bit) id; the protocol uses 11-bit ids only'
        entry = self._table.get(i)
        if entry is None:
            return self._unknown_id_reason(i)
        _decoder, dlc, fd, name = entry
        where = f'0x{i:03x} {name}'
        if msg.is_remote_frame:
            return f'{where}: remote frame'
        if msg.is_fd != fd:
            return f'{where}: must be a {"CAN FD" if fd else "classic CAN"} frame'
        return f'{where}: DLC {msg.dlc} with {len(msg.data)} data bytes, expected {dlc}'

    # -- encoding: host -> boards ----------------------------------------------------------

    def _check_axis(self, axis: int) -> int:
        return check_int('axis', axis, 0, self.axes - 1)

    def encode_heartbeat(self, counter: int, outputs_enabled: bool) -> Message:
        """Encode HOST_HEARTBEAT; ``counter`` in 0..255 (the caller wraps it)."""
        layout = HOST_HEARTBEAT
        counter_signal = layout.signal('Counter')
        counter = check_int('counter', counter, counter_signal.low, counter_signal.high)
        v = (counter << counter_signal.start
             | (1 if outputs_enabled else 0) << layout.signal('OutputsEnabled').start)
        return _message(layout.base_id, v.to_bytes(layout.length, 'little'))

    def encode_duty_command(self, axis: int, duty: npt.ArrayLike, counter: int = 0) -> Message:
        """Encode DUTY_CMD (classic) or DUTY_CMD_FD for board ``axis``.

        ``duty`` has shape (8,), each in -1..1, rounded to the nearest 1/127. ``counter``
        (0..255) is sent in the FD profile only and ignored in the classic one.
        """
        axis = self._check_axis(axis)
        raw = _duty_raw(duty, (TEDS_PER_BOARD,))
        return self._duty_message(axis, raw.tobytes(), counter)

    def encode_duty_commands(self, duty: npt.ArrayLike, counter: int = 0) -> list[Message]:
        """Encode the duty commands of every configured board from one (axes, 8) array."""
        raw = _duty_raw(duty, (self.axes, TEDS_PER_BOARD))
        return [self._duty_message(a, raw[a].tobytes(), counter) for a in range(self.axes)]

    def _duty_message(self, axis: int, data: bytes, counter: int) -> Message:
        if self.profile is Profile.CLASSIC:
            return _message(DUTY_CMD.frame_id(axis), data)
        arbitration_id = DUTY_CMD_FD.frame_id(axis)
        body = data + bytes((check_int('counter', counter, 0, 255), 0))
        crc = binascii.crc_hqx(body, self._crc_seeds[arbitration_id])
        return _message(arbitration_id, body + crc.to_bytes(2, 'little'), fd=True)

    def encode_board_control(self, axis: int, enable: bool, clear_faults: bool = False,
                             report_divider: int = 0) -> Message:
        """Encode BOARD_CONTROL; ``report_divider`` 0 = keep the current one, else 1..20."""
        axis = self._check_axis(axis)
        layout = BOARD_CONTROL
        divider_signal = layout.signal('ReportDivider')
        divider = check_int('report_divider', report_divider, divider_signal.low,
                            divider_signal.high)
        v = ((1 if enable else 0) << layout.signal('Enable').start
             | (1 if clear_faults else 0) << layout.signal('ClearFaults').start
             | divider << divider_signal.start)
        return _message(layout.frame_id(axis), v.to_bytes(layout.length, 'little'))

    # -- encoding: boards -> host ----------------------------------------------------------

    def encode_report(self, report: BoardReport) -> list[Message]:
        """Encode a whole report: 6 classic frames, or 1 REPORT_FD frame in the FD profile."""
        axis, counter, status = self._check_report(report)
        seebeck = check_count('seebeck_v', report.seebeck_v, TEDS_PER_BOARD)
        current = check_count('current_a', report.current_a, TEDS_PER_BOARD)
        duty = check_count('duty', report.duty, TEDS_PER_BOARD)
        payloads = [_status_int(status)]
        payloads += [_seebeck_int(counter, seebeck[first:first + n], index)
                     for index, (_layout, first, n) in enumerate(SEEBECK_FRAMES)]
        payloads += [_drive_int(counter, current[first:first + n], duty[first:first + n],
                                index) for index, (_layout, first, n) in enumerate(DRIVE_FRAMES)]
        if self.profile is Profile.FD:
            v = 0
            for offset, payload in zip(EMBEDDED_OFFSETS, payloads, strict=True):
                v |= payload << offset
            rid = report_frame_id(axis, ReportPart.REPORT_FD)
            body = v.to_bytes(FD_BODY_BYTES, 'little')
            crc = binascii.crc_hqx(body, self._crc_seeds[rid])
            return [_message(rid, body + crc.to_bytes(2, 'little'), fd=True)]
        return [_message(layout.frame_id(axis), p.to_bytes(layout.length, 'little'))
                for layout, p in zip(CLASSIC_REPORT, payloads, strict=True)]

    def encode_reports(self, batch: ReportBatch) -> list[Message]:
        """Encode several whole reports at once: what :meth:`encode_report` returns for each.

        The frames of row 0 first, then those of row 1, ...: 6 classic frames per report
        (STATUS, SEEBECK_A/B, DRIVE_A/B/C), or 1 REPORT_FD frame in the FD profile; byte for
        byte the frames of :meth:`encode_report`, with the same validation (a ProtocolError
        naming the row and the signal). For the simulator, which sends the reports of all
        boards every report period: numpy does the raw values and the bit packing.
        """
        axes, data = encode_payloads(batch, self.axes)
        first_ids = REPORT_ID + REPORT_ID_STRIDE * axes
        if self.profile is Profile.FD:
            seeds = self._crc_seeds
            out = []
            for row, rid in enumerate((first_ids + _FD_PART).tolist()):
                body = data[48 * row:48 * row + FD_BODY_BYTES]
                crc = binascii.crc_hqx(body, seeds[rid]).to_bytes(2, 'little')
                out.append(Message(arbitration_id=rid, is_extended_id=False,
                                   data=bytearray(body + crc), dlc=REPORT_FD.length,
                                   is_fd=True, bitrate_switch=True))
            return out
        ids = (first_ids[:, None] + _CLASSIC_PARTS).ravel().tolist()
        buffer = bytearray(data)       # slices are bytearrays: Message keeps them uncopied
        return [Message(arbitration_id=i, is_extended_id=False, data=buffer[o:o + dlc],
                        dlc=dlc, is_fd=False, bitrate_switch=False)
                for i, o, dlc in zip(ids, range(0, 8 * len(ids), 8),
                                     _CLASSIC_LENGTHS * len(first_ids), strict=True)]

    def _check_report(self, report: BoardReport) -> tuple[int, int, BoardStatus]:
        axis = self._check_axis(report.axis)
        counter = check_int('counter', report.counter, 0, 15)
        check_status_of(report)
        return axis, counter, report.status

    def _classic_only(self, what: str) -> None:
        if self.profile is not Profile.CLASSIC:
            raise ProtocolError(f'{what} frames exist in the classic profile only')

    # -- encoding any decoded value --------------------------------------------------------

    def encode(self, value: Frame) -> Message:
        """Encode one value into its single frame (the inverse of :meth:`decode`).

        A :class:`BoardReport` is one frame in the FD profile only; in the classic profile use
        :meth:`encode_report`, which returns its 6 frames.
        """
        try:
            encoder = self._encoders[type(value)]
        except KeyError:
            raise ProtocolError(f'cannot encode {type(value).__name__}') from None
        return encoder(value)

    def _encode_heartbeat_value(self, value: Frame) -> Message:
        assert isinstance(value, values.HostHeartbeat)
        return self.encode_heartbeat(value.counter, value.outputs_enabled)

    def _encode_duty_value(self, value: Frame) -> Message:
        assert isinstance(value, values.DutyCommand)
        if self.profile is Profile.FD and value.counter is None:
            raise ProtocolError('a DutyCommand needs a counter in the FD profile')
        return self.encode_duty_command(value.axis, value.duty, value.counter or 0)

    def _encode_control_value(self, value: Frame) -> Message:
        assert isinstance(value, values.BoardControl)
        return self.encode_board_control(value.axis, value.enable, value.clear_faults,
                                         value.report_divider)

    def _encode_status_value(self, value: Frame) -> Message:
        assert isinstance(value, BoardStatus)
        self._classic_only('STATUS')
        axis = self._check_axis(value.axis)
        return _message(STATUS.frame_id(axis), _status_int(value).to_bytes(STATUS.length,
                                                                             'little'))

    def _encode_seebeck_value(self, value: Frame) -> Message:
        assert isinstance(value, values.SeebeckFrame)
        index, axis, counter = self._part_of(value, 'SEEBECK', _FIRST_TED_SEEBECK)
        layout = SEEBECK_FRAMES[index][0]
        payload = _seebeck_int(counter, value.seebeck_v, index)
        return _message(layout.frame_id(axis), payload.to_bytes(layout.length, 'little'))

    def _encode_drive_value(self, value: Frame) -> Message:
        assert isinstance(value, values.DriveFrame)
        index, axis, counter = self._part_of(value, 'DRIVE', _FIRST_TED_DRIVE)
        layout = DRIVE_FRAMES[index][0]
        payload = _drive_int(counter, value.current_a, value.duty, index)
        return _message(layout.frame_id(axis), payload.to_bytes(layout.length, 'little'))

    def _part_of(self, value: values.SeebeckFrame | values.DriveFrame, kind: str,
                 index_of_first: dict[int, int]) -> tuple[int, int, int]:
        """Check a SEEBECK or DRIVE value; return (its frame's index, axis, counter)."""
        self._classic_only(kind)
        axis = self._check_axis(value.axis)
        index = index_of_first.get(value.first_ted)
        if index is None:
            firsts = [str(f) for f in index_of_first]
            raise ProtocolError(f'first_ted of a {type(value).__name__} must be '
                                f'{", ".join(firsts[:-1])} or {firsts[-1]}, got '
                                f'{value.first_ted!r}')
        return index, axis, check_int('counter', value.counter, 0, 15)

    def _encode_report_value(self, value: Frame) -> Message:
        assert isinstance(value, BoardReport)
        if self.profile is not Profile.FD:
            raise ProtocolError('a BoardReport is 6 frames in the classic profile: use '
                                'encode_report()')
        return self.encode_report(value)[0]


def _duty_raw(duty: npt.ArrayLike, shape: tuple[int, ...]) -> npt.NDArray[np.int8]:
    """Validate a duty array of ``shape`` (each in -1..1) and round it to int8 raw steps."""
    try:
        values = np.asarray(duty, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ProtocolError(f'duty must be numbers of shape {shape}: {exc}') from exc
    if values.shape != shape:
        raise ProtocolError(f'duty must have shape {shape}, got {values.shape}')
    if not np.isfinite(values).all():
        raise ProtocolError('duty must be finite')
    raw = np.rint(values / DUTY_SIGNAL.factor)      # the same rounding as every other signal
    if (np.abs(raw) > DUTY_SIGNAL.high).any():
        worst = float(values.flat[int(np.argmax(np.abs(values)))])
        raise ProtocolError(f'duty {worst:g} is outside {DUTY_SIGNAL.minimum:g}..'
                            f'{DUTY_SIGNAL.maximum:g}')
    return raw.astype(np.int8)
