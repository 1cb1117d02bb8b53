"""The board protocol's facts, written once: ids, limits, enums and the frame-layout table.

:data:`FRAMES` lists every frame kind with every signal: its name, start bit, width,
signedness, factor, NaN raw value, raw range, unit and comment. The codec's decoders and
encoders, the numpy batch encoder, the first-TED maps, the DLCs, the bus-load budget and
``config/ted_array.dbc`` (``scripts/gen_dbc.py``) are all derived from it; docs/protocol.md
is its prose. Id scheme (11-bit standard ids only; Intel bit order, signals packed from
bit 0):

    0x080        HOST_HEARTBEAT          host -> all boards, classic, 20 ms
    0x100 + a    DUTY_CMD_a              host -> board a, classic profile, each report period
    0x120 + a    DUTY_CMD_FD_a           host -> board a, CAN FD profile, each report period
    0x140 + a    BOARD_CONTROL_a         host -> board a, classic, on change and 1 Hz
    0x200 + 0x10*a + k                   board a -> host: k = 0 STATUS, 1 SEEBECK_A,
                                         2 SEEBECK_B, 3 DRIVE_A, 4 DRIVE_B, 5 DRIVE_C
                                         (classic), 8 REPORT_FD (CAN FD)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from enum import Enum, IntEnum, IntFlag

from ted_array_driver.core.geometry import SEGMENTS_PER_AXIS

__all__ = [
    'BOARD_CONTROL_ID', 'BOARD_MAX_DUTY', 'COMMAND_TIMEOUT_S', 'CURRENT_A_PER_RAW',
    'DUTY_CMD_FD_ID', 'DUTY_CMD_ID', 'DUTY_PER_RAW', 'FRAMES', 'HEARTBEAT_ID', 'MASK_FLAGS',
    'MAX_BOARDS', 'MAX_REPORT_DIVIDER', 'MIN_CURRENT_PULSE_S', 'OPEN_TED_CURRENT_A',
    'OPEN_TED_PERIODS', 'OVERCURRENT_TRIP_A', 'REPORT_ID', 'REPORT_ID_STRIDE', 'SEEBECK_CUTOFF_V',
    'SEEBECK_SAMPLE_TIME_S', 'SEEBECK_V_PER_RAW', 'TEDS_PER_BOARD', 'TEMP_C_PER_RAW',
    'WATCHDOG_S', 'BoardFlag', 'FrameLayout', 'Profile', 'ReportPart', 'Signal',
    'report_frame_id',
]

#: TED channels of one board; the protocol always carries all 8.
TEDS_PER_BOARD = 8
assert SEGMENTS_PER_AXIS == TEDS_PER_BOARD, 'the frame layout assumes 8 TEDs per board'
#: Highest number of boards the id scheme has room for (0x100 + a must stay below 0x120).
MAX_BOARDS = 32
#: Boards described by the DBC (the hand's 12 tendons).
DBC_BOARDS = 12

HEARTBEAT_ID = 0x080
DUTY_CMD_ID = 0x100
DUTY_CMD_FD_ID = 0x120
BOARD_CONTROL_ID = 0x140
REPORT_ID = 0x200
REPORT_ID_STRIDE = 0x10

#: Physical value of one raw step (the DBC factors; decoding is ``raw * factor`` like cantools).
DUTY_PER_RAW = 1.0 / 127.0
SEEBECK_V_PER_RAW = 0.0001
CURRENT_A_PER_RAW = 0.002
TEMP_C_PER_RAW = 0.01
#: Largest ReportDivider: 20 samples = 100 ms (10 Hz reports and commands).
MAX_REPORT_DIVIDER = 20

# Board-side behaviour (docs/protocol.md, "Watchdogs, enables and board-side limits"): the
# firmware and the simulator's board emulation implement these; the codec does not use them.
#: Host-silence watchdog, s: 80 ms (four missed 20 ms heartbeats), so that a board checking
#: it once a PWM period (5 ms) has its outputs off within 100 ms of the host's death,
#: whatever the phase of the host's last frame.
WATCHDOG_S = 0.08
#: Lifetime of a DUTY_CMD, s: 2.5 x the longest command period (100 ms at 10 Hz).
COMMAND_TIMEOUT_S = 0.25
#: Hardware duty clamp of the boards (leaves >= 0.5 ms undriven for settling and sampling).
BOARD_MAX_DUTY = 0.9
#: Over-current trip of a channel, A (latched).
OVERCURRENT_TRIP_A = 7.5
#: Open-TED detection: driven (pulse >= MIN_CURRENT_PULSE_S) below this current ...
OPEN_TED_CURRENT_A = 0.1
#: ... for this many consecutive PWM periods (latched).
OPEN_TED_PERIODS = 3
#: Shortest pulse that gives a valid mid-pulse current sample, s.
MIN_CURRENT_PULSE_S = 50e-6
#: Seebeck cutoff: heating of a channel is zeroed while its V_S exceeds this, V.
SEEBECK_CUTOFF_V = 0.95
#: Time of the undriven Seebeck sample within the 5 ms PWM period, s.
SEEBECK_SAMPLE_TIME_S = 4.8e-3
#: CRC-16/CCITT-FALSE: poly 0x1021, this init, no reflection, xorout 0 (FD frames).
CRC_INIT = 0xFFFF
#: The payload lengths a CAN FD frame can have, bytes.
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)


class Profile(Enum):
    """Bus profile: classic CAN (50 Hz reports in 6 frames) or CAN FD (200 Hz, 1 frame)."""

    CLASSIC = 'classic'
    FD = 'fd'

    @property
    def default_report_divider(self) -> int:
        """ReportDivider of the default configuration: 4 (50 Hz) classic, 1 (200 Hz) FD."""
        return 4 if self is Profile.CLASSIC else 1


class ReportPart(IntEnum):
    """Frame index k of a board's report frames, id = 0x200 + 0x10 * axis + k."""

    STATUS = 0
    SEEBECK_A = 1
    SEEBECK_B = 2
    DRIVE_A = 3
    DRIVE_B = 4
    DRIVE_C = 5
    REPORT_FD = 8


class BoardFlag(IntFlag):
    """STATUS byte 1: board fault and state flags (docs/protocol.md, "Fault bits")."""

    NONE = 0
    #: A channel had a terminal near an ADC rail this window (H-bridge leakage, seed 2.1).
    ADC_SATURATED = 0x01
    #: A channel tripped the over-current limit (latched until ClearFaults).
    OVER_CURRENT = 0x02
    #: A channel was driven without current (latched until ClearFaults).
    OPEN_TED = 0x04
    #: No valid host frame for WATCHDOG_S: outputs off (latched until ClearFaults).
    WATCHDOG_TRIPPED = 0x08
    #: Outputs disabled (Enable=0, OutputsEnabled=0, or power-on).
    DISABLED = 0x10
    #: No DUTY_CMD for COMMAND_TIMEOUT_S: duty held at zero (clears on the next command).
    COMMAND_TIMEOUT = 0x20
    #: An invalid host frame was received since the last report.
    COMMAND_REJECTED = 0x40
    #: Thermocouple open or out of range: heat-exchanger temperature not available.
    THERMOCOUPLE_FAULT = 0x80


#: The flags that summarise a per-TED mask: each is set if and only if its mask is non-zero.
MASK_FLAGS = BoardFlag.ADC_SATURATED | BoardFlag.OVER_CURRENT | BoardFlag.OPEN_TED


# -- the frame-layout table --------------------------------------------------------------------


@dataclass(frozen=True)
class Signal:
    """One signal of a frame: where it is, how its raw value maps to a physical one.

    ``start``: first bit (Intel order, bit n = bit n % 8 of byte n // 8), ``length`` bits,
    two's complement when ``signed``. Physical = raw * ``factor``. Raw values in
    ``low..high`` are valid, ``nan_raw`` (outside that range) stands for NaN ('Invalid' /
    'NotAvailable'), and ``choices`` names special raw values in the DBC (NaN's among them).
    """

    name: str
    start: int
    length: int
    signed: bool = False
    factor: float = 1.0
    low: int = 0
    high: int = -1                     # -1: the largest raw value of the width
    nan_raw: int | None = None
    choices: tuple[tuple[int, str], ...] = ()
    unit: str = ''
    comment: str = ''

    def __post_init__(self) -> None:
        if self.high == -1:
            top = (1 << (self.length - 1)) - 1 if self.signed else (1 << self.length) - 1
            object.__setattr__(self, 'high', top)

    @property
    def mask(self) -> int:
        """All ones over the signal's width (its raw field, unsigned)."""
        return (1 << self.length) - 1

    @property
    def minimum(self) -> float:
        """Smallest valid physical value (the DBC's minimum)."""
        return round(self.low * self.factor, 12)

    @property
    def maximum(self) -> float:
        """Largest valid physical value (the DBC's maximum)."""
        return round(self.high * self.factor, 12)

    def at(self, start: int, name: str | None = None, comment: str | None = None) -> Signal:
        """Return this signal moved to ``start`` (renamed, recommented where given)."""
        return dataclasses.replace(self, start=start, name=name or self.name,
                                   comment=self.comment if comment is None else comment)

    def to_physical(self, raw: int) -> float:
        """Return the physical value of an unsigned raw field (NaN for ``nan_raw``)."""
        value = raw - (1 << self.length) if self.signed and raw >> (self.length - 1) else raw
        return float('nan') if value == self.nan_raw else value * self.factor


@dataclass(frozen=True)
class FrameLayout:
    """One kind of frame: its id, DLC, profile, sender, period, comment and signals.

    Board frames (``per_board``) have id ``base_id + axis`` (host frames) or
    ``base_id + REPORT_ID_STRIDE * axis`` (report frames) and the DBC name
    ``{name}_{axis}``. ``profiles``: the profiles whose bus carries it. ``crc``: the last two
    bytes are the E2E CRC over the id and the rest. Bits no signal covers are reserved (0).
    """

    name: str
    base_id: int
    length: int
    sender: str                        # 'HOST' or 'BOARD'
    cycle_ms: int
    profiles: tuple[Profile, ...]
    comment: str
    signals: tuple[Signal, ...]
    per_board: bool = True
    fd: bool = False
    crc: bool = False

    def frame_id(self, axis: int = 0) -> int:
        """Return the arbitration id of this frame of board ``axis``."""
        if not self.per_board:
            return self.base_id
        stride = REPORT_ID_STRIDE if self.base_id >= REPORT_ID else 1
        return self.base_id + stride * axis

    def dbc_name(self, axis: int = 0) -> str:
        """Return the DBC message name of this frame of board ``axis``."""
        return f'{self.name}_{axis}' if self.per_board else self.name

    def signal(self, name: str) -> Signal:
        """Return the signal called ``name``; KeyError if the frame has none."""
        for signal in self.signals:
            if signal.name == name:
                return signal
        raise KeyError(f'{self.name} has no signal {name}')

    @property
    def reserved_mask(self) -> int:
        """The bits of the payload no signal covers, as an integer (little-endian)."""
        used = 0
        for s in self.signals:
            used |= s.mask << s.start
        return ((1 << (8 * self.length)) - 1) & ~used

    def reserved_text(self, mask: int | None = None) -> str:
        """Name the reserved bits of ``mask`` (default: all), e.g. 'bits 4-7' or 'byte 9'."""
        bits = self.reserved_mask if mask is None else mask
        low = (bits & -bits).bit_length() - 1
        high = bits.bit_length() - 1
        if low % 8 == 0 and high == low + 7:
            return f'byte {low // 8}'
        return f'bits {low}-{high}'


def _flag(name: str, bit: int, comment: str) -> Signal:
    return Signal(name, bit, 1, comment=comment)


COUNTER_COMMENT = ('Report index mod 16, the same in every frame of one report; the host '
                   'assembles a report from the frames that share it and detects loss.')
EMBEDDED_COUNTER_COMMENT = 'Counter of the embedded frame: must equal Counter (bits 0-3).'
_COUNTER = Signal('Counter', 0, 4, comment=COUNTER_COMMENT)
_DUTY = Signal('Duty', 0, 8, signed=True, factor=DUTY_PER_RAW, low=-127,
               choices=((-128, 'Invalid'),))
#: The raw duty value that is invalid in every duty signal (int8 -128).
DUTY_INVALID_RAW = -128
_SEEBECK = Signal('Seebeck', 0, 15, signed=True, factor=SEEBECK_V_PER_RAW, low=-16383,
                  nan_raw=-16384, choices=((-16384, 'Invalid'),), unit='V')
_CURRENT = Signal('Current', 0, 12, factor=CURRENT_A_PER_RAW, high=4094, nan_raw=4095,
                  choices=((4095, 'NotAvailable'),), unit='A')
_CRC = Signal('Crc', 0, 16)
#: Flag signals of STATUS, bit i of its byte 1 = BoardFlag value 1 << i.
FLAG_SIGNAL_NAMES = ('AdcSaturated', 'OverCurrent', 'OpenTed', 'WatchdogTripped', 'Disabled',
                     'CommandTimeout', 'CommandRejected', 'ThermocoupleFault')


def _duty_signal(i: int, start: int) -> Signal:
    return _DUTY.at(start, f'Duty{i}', (
        f'Commanded signed duty of TED {i} (pulse width / 5 ms PWM period); sign = H-bridge '
        f'direction, positive heats the SMA side. The board clamps |duty| to its hardware '
        f'maximum ({BOARD_MAX_DUTY:.2f}). Raw -128 is invalid: the board rejects the whole '
        'frame and sets CommandRejected.'))


def _seebeck_signal(ted: int, start: int) -> Signal:
    return _SEEBECK.at(start, f'Seebeck{ted}', (
        f'Seebeck voltage of TED {ted}: the undriven voltage between its terminals (positive '
        'terminal minus negative), mean of the valid undriven samples of the report window; '
        'about 10 mV/K of temperature difference across the TED. Raw -16384 = Invalid: no '
        'valid sample in the window (ADC at a rail, or open TED).'))


def _current_signal(ted: int, start: int) -> Signal:
    return _CURRENT.at(start, f'Current{ted}', (
        f'Drive current of TED {ted}: RMS over the driven time of the report window '
        '(pulse-width weighted), so that P = i^2 * |duty| (seed eq. 4-6) is exact for the '
        'window; 0 when not driven. Raw 4095 = NotAvailable / over range.'))


def _applied_duty_signal(ted: int, start: int) -> Signal:
    return _DUTY.at(start, f'AppliedDuty{ted}', (
        f'Duty actually applied to TED {ted}, window mean of the signed duty after the board '
        f'clamped it (hardware maximum {BOARD_MAX_DUTY:.2f}) and zeroed it for faults, '
        'timeouts and the Seebeck cutoff; sign = H-bridge direction, positive heats the SMA '
        'side. Raw -128 is invalid.'))


def _status_signals() -> tuple[Signal, ...]:
    watchdog_ms = round(1e3 * WATCHDOG_S)
    timeout_ms = round(1e3 * COMMAND_TIMEOUT_S)
    flag_comments = (
        'A channel had a terminal near an ADC rail during an undriven sample of this window '
        '(H-bridge leakage, seed sec. 2.1); its Seebeck value is from the valid samples '
        'only. Set iff SaturatedMask != 0.',
        f'A channel tripped its over-current limit ({OVERCURRENT_TRIP_A:g} A): its output is '
        'off until ClearFaults. Latched. Set iff OverCurrentMask != 0.',
        'A channel was driven without current flowing (open TED or wiring): its output is '
        'off until ClearFaults. Latched. Set iff OpenMask != 0.',
        f'No valid host frame for {watchdog_ms} ms: every output off. Latched until '
        'BOARD_CONTROL ClearFaults.',
        'Outputs disabled: by BOARD_CONTROL Enable=0, by HOST_HEARTBEAT OutputsEnabled=0, or '
        'at power-on until enabled.',
        f'No DUTY_CMD for {timeout_ms} ms: duty held at zero. Clears on the next valid '
        'command.',
        'An invalid host frame addressed to this board was received since the last report '
        '(and ignored).',
        'The heat-exchanger thermocouple is open or out of range; HeatExchangerTemp is then '
        'NotAvailable.')
    return (
        _COUNTER,
        *(_flag(name, 8 + i, comment)
          for i, (name, comment) in enumerate(zip(FLAG_SIGNAL_NAMES, flag_comments,
                                                  strict=True))),
        Signal('SaturatedMask', 16, 8, comment=(
            'Bit i = TED i had an ADC-saturated undriven sample in this window.')),
        Signal('OpenMask', 24, 8, comment='Bit i = TED i latched an open-TED fault.'),
        Signal('OverCurrentMask', 32, 8, comment='Bit i = TED i latched an over-current fault.'),
        Signal('HeatExchangerTemp', 40, 16, signed=True, factor=TEMP_C_PER_RAW, low=-32767,
               nan_raw=-32768, choices=((-32768, 'NotAvailable'),), unit='degC', comment=(
                   'Heat-exchanger (coolant) temperature T_C from the thermocouple, window '
                   'mean: the common reference of every TED (seed eq. 3, 5). Only the board '
                   'wired to the thermocouple (board 0 by default) reports it; the others '
                   'send raw -32768 = NotAvailable.')),
        Signal('ReportDivider', 56, 8, low=1, high=MAX_REPORT_DIVIDER, comment=(
            'Number of 200 Hz samples averaged into this report (report rate = 200 Hz / '
            'ReportDivider).')))


def _seebeck_signals(first_ted: int) -> tuple[Signal, ...]:
    return (_COUNTER, *(_seebeck_signal(first_ted + i, 4 + 15 * i) for i in range(4)))


def _drive_signals(first_ted: int, count: int) -> tuple[Signal, ...]:
    out = [_COUNTER]
    for i in range(count):
        out += [_current_signal(first_ted + i, 4 + 20 * i),
                _applied_duty_signal(first_ted + i, 16 + 20 * i)]
    return tuple(out)


_BOTH = (Profile.CLASSIC, Profile.FD)
_CLASSIC = (Profile.CLASSIC,)
_FD = (Profile.FD,)
_CRC_TEXT = ('CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0) over the '
             '2-byte big-endian id followed by bytes 0-{last}; stored little-endian in bytes '
             '{first}-{end}.')

HOST_HEARTBEAT = FrameLayout(
    'HOST_HEARTBEAT', HEARTBEAT_ID, 2, 'HOST', 20, _BOTH, (
        'Host heartbeat to every board, both profiles, classic frame. Any valid host frame '
        f'feeds the {round(1e3 * WATCHDOG_S)} ms host-silence watchdog of the boards. '
        'OutputsEnabled=0 zeroes the outputs of every board at once. Bits 9-15 reserved, 0.'),
    (Signal('Counter', 0, 8, comment='Heartbeat index mod 256.'),
     _flag('OutputsEnabled', 8, '1 = boards may drive; 0 = every board zeroes its outputs at '
           'once and reports Disabled.')),
    per_board=False)
_DUTIES = tuple(_duty_signal(i, 8 * i) for i in range(TEDS_PER_BOARD))
DUTY_CMD = FrameLayout(
    'DUTY_CMD', DUTY_CMD_ID, 8, 'HOST', 20, _CLASSIC, (
        'Duty command to board {a}, classic profile, once per report period. No end-to-end '
        'CRC: the classic profile relies on the CAN CRC-15 and strict decoding.'), _DUTIES)
DUTY_CMD_FD = FrameLayout(
    'DUTY_CMD_FD', DUTY_CMD_FD_ID, 12, 'HOST', 5, _FD, (
        'Duty command to board {a}, CAN FD profile (bit-rate switch), once per report period. '
        'Byte 9 reserved, 0. Crc = ' + _CRC_TEXT.format(last=9, first=10, end=11)),
    (*_DUTIES,
     Signal('Counter', 64, 8, comment=(
         'Command index mod 256 (lets the board detect repeated or lost commands).')),
     _CRC.at(80, comment=('CRC-16/CCITT-FALSE over the big-endian 11-bit id (2 bytes) then '
                          'bytes 0-9.'))),
    fd=True, crc=True)
BOARD_CONTROL = FrameLayout(
    'BOARD_CONTROL', BOARD_CONTROL_ID, 2, 'HOST', 1000, _BOTH, (
        'Control of board {a}, both profiles, classic frame: sent on change and at 1 Hz. '
        'Bits 2-7 reserved, 0.'),
    (_flag('Enable', 0, '1 = outputs enabled (power-on state is disabled).'),
     _flag('ClearFaults', 1, '1 = re-arm a tripped watchdog and clear latched channel faults '
           '(over-current, open TED).'),
     Signal('ReportDivider', 8, 8, high=MAX_REPORT_DIVIDER, choices=((0, 'KeepCurrent'),),
            comment=('0 = keep the current divider; 1..20 = report every N 200 Hz samples, '
                     'averaging the N samples (default 4 on classic CAN = 50 Hz, 1 on CAN FD '
                     '= 200 Hz). 21..255 invalid.'))))


def _report_frame(part: ReportPart, length: int, comment: str,
                  signals: tuple[Signal, ...]) -> FrameLayout:
    return FrameLayout(
        part.name, REPORT_ID + int(part), length, 'BOARD', 20, _CLASSIC, (
            f'Report frame {int(part)} of board {{a}}, classic profile (6 frames per report, '
            f'one Counter). {comment}'), signals)


STATUS = _report_frame(ReportPart.STATUS, 8, (
    'Board status: faults, per-TED fault masks, heat-exchanger temperature, averaging in '
    'effect. Bits 4-7 reserved, 0.'), _status_signals())
SEEBECK_A = _report_frame(ReportPart.SEEBECK_A, 8, 'Seebeck voltages of TEDs 0-3.',
                          _seebeck_signals(0))
SEEBECK_B = _report_frame(ReportPart.SEEBECK_B, 8, 'Seebeck voltages of TEDs 4-7.',
                          _seebeck_signals(4))
DRIVE_A = _report_frame(ReportPart.DRIVE_A, 8, 'Drive current and applied duty of TEDs 0-2.',
                        _drive_signals(0, 3))
DRIVE_B = _report_frame(ReportPart.DRIVE_B, 8, 'Drive current and applied duty of TEDs 3-5.',
                        _drive_signals(3, 3))
DRIVE_C = _report_frame(ReportPart.DRIVE_C, 6, (
    'Drive current and applied duty of TEDs 6-7. Bits 44-47 reserved, 0.'),
    _drive_signals(6, 2))
#: The classic report frames in ReportPart order (a REPORT_FD embeds their payloads so).
CLASSIC_REPORT = (STATUS, SEEBECK_A, SEEBECK_B, DRIVE_A, DRIVE_B, DRIVE_C)
#: Which TEDs each SEEBECK / DRIVE frame carries: (layout, first TED, count).
SEEBECK_FRAMES = ((SEEBECK_A, 0, 4), (SEEBECK_B, 4, 4))
DRIVE_FRAMES = ((DRIVE_A, 0, 3), (DRIVE_B, 3, 3), (DRIVE_C, 6, 2))
#: Bit offset of each embedded classic payload in REPORT_FD: 64 bits each, back to back.
EMBEDDED_OFFSETS = tuple(64 * k for k in range(len(CLASSIC_REPORT)))
#: REPORT_FD's bytes before its CRC: five 8-byte payloads and DRIVE_C's 6.
FD_BODY_BYTES = 8 * (len(CLASSIC_REPORT) - 1) + DRIVE_C.length


def _embedded_signals() -> tuple[Signal, ...]:
    out: list[Signal] = []
    for layout, offset in zip(CLASSIC_REPORT, EMBEDDED_OFFSETS, strict=True):
        for s in layout.signals:
            if offset and s.name == 'Counter':
                name = layout.name.title().replace('_', '') + 'Counter'
                out.append(s.at(offset, name, EMBEDDED_COUNTER_COMMENT))
            else:
                out.append(s.at(offset + s.start))
    return tuple(out)


REPORT_FD = FrameLayout(
    'REPORT_FD', REPORT_ID + int(ReportPart.REPORT_FD), FD_BODY_BYTES + 2, 'BOARD', 5, _FD, (
        'Whole report of board {a}, CAN FD profile (bit-rate switch): bytes 0-45 are the '
        'payloads of STATUS (8) | SEEBECK_A (8) | SEEBECK_B (8) | DRIVE_A (8) | DRIVE_B (8) '
        '| DRIVE_C (6) with one common counter; bytes 46-47 the CRC, little-endian.'),
    (*_embedded_signals(),
     _CRC.at(8 * FD_BODY_BYTES, comment=(
         f'CRC-16/CCITT-FALSE over the big-endian 11-bit id (2 bytes) then bytes '
         f'0-{FD_BODY_BYTES - 1}.'))),
    fd=True, crc=True)

#: Every frame kind of the protocol, host frames first, in id order.
FRAMES = (HOST_HEARTBEAT, DUTY_CMD, DUTY_CMD_FD, BOARD_CONTROL, *CLASSIC_REPORT, REPORT_FD)

#: The network's comment in the DBC.
NETWORK_COMMENT = (
    'TED array board protocol (docs/protocol.md). 11-bit ids, Intel (little-endian) signals '
    'packed from bit 0, reserved bits 0. Host to boards: 0x080 HOST_HEARTBEAT; 0x100+a '
    'DUTY_CMD_a (classic); 0x120+a DUTY_CMD_FD_a (CAN FD); 0x140+a BOARD_CONTROL_a. Board a '
    'to host: 0x200+0x10*a+k, k=0 STATUS, 1 SEEBECK_A, 2 SEEBECK_B, 3 DRIVE_A, 4 DRIVE_B, '
    '5 DRIVE_C (classic), 8 REPORT_FD (CAN FD); board a owns 0x2a0-0x2aF. Cycle times are '
    'those of the default configuration: classic reports and commands 20 ms (ReportDivider '
    '4), CAN FD 5 ms (ReportDivider 1).')
HOST_COMMENT = 'The driver (ROS 2 node) or any tool speaking for it.'
BOARD_COMMENT = ('dsPIC board of tendon axis {a}: 8 TEDs, 200 Hz PWM H-bridges, Seebeck and '
                 'current sampling.')


def report_frame_id(axis: int, part: ReportPart) -> int:
    """Return the arbitration id of report frame ``part`` of board ``axis``."""
    return REPORT_ID + REPORT_ID_STRIDE * axis + int(part)


def _check_table() -> None:
    # The codec relies on these properties of the table; a change that breaks one fails here.
    for layout in FRAMES:
        ends = sorted((s.start, s.start + s.length) for s in layout.signals)
        for (_s0, e0), (s1, _e1) in zip(ends, ends[1:], strict=False):
            assert e0 <= s1, f'{layout.name}: overlapping signals'
        assert ends[-1][1] <= 8 * layout.length, f'{layout.name}: a signal past its DLC'
    flags = [STATUS.signal(n).start for n in FLAG_SIGNAL_NAMES]
    assert flags == list(range(flags[0], flags[0] + 8)), 'flags must fill one byte'
    assert all(layout.length <= 8 for layout in CLASSIC_REPORT)


_check_table()
