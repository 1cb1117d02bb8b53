#!/usr/bin/env python3
"""Generate config/ted_array.dbc, the CAN database of the TED array board protocol.

The table below is written from the frame specification (docs/protocol.md), independently of
ted_array_driver/core/protocol.py, so that the DBC is a real test oracle for the codec: the tests
encode and decode every message with cantools and with the codec and compare bit for bit.

    python scripts/gen_dbc.py            # rewrite config/ted_array.dbc
    python scripts/gen_dbc.py --check    # exit 1 if the committed file is not up to date
    python scripts/gen_dbc.py -o -       # print to stdout
"""

from __future__ import annotations

import argparse
import pathlib
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

REPO = pathlib.Path(__file__).resolve().parents[1]
DEFAULT_OUTPUT = REPO / 'config' / 'ted_array.dbc'

BOARDS = 12
TEDS = 8

HEARTBEAT_ID = 0x080
DUTY_CMD_BASE = 0x100
DUTY_CMD_FD_BASE = 0x120
BOARD_CONTROL_BASE = 0x140
REPORT_BASE = 0x200
REPORT_STRIDE = 0x10

DUTY_FACTOR = 1.0 / 127.0
SEEBECK_FACTOR = 0.0001
CURRENT_FACTOR = 0.002
TEMP_FACTOR = 0.01
#: Host-silence watchdog (protocol.WATCHDOG_S) and command timeout (COMMAND_TIMEOUT_S), ms.
WATCHDOG_MS = 80
COMMAND_TIMEOUT_MS = 250
#: Channel over-current trip (protocol.OVERCURRENT_TRIP_A), A.
OVERCURRENT_A = 7.5


@dataclass(frozen=True)
class Signal:
    name: str
    start: int
    length: int
    signed: bool = False
    factor: float = 1.0
    minimum: float = 0.0
    maximum: float = 0.0
    unit: str = ''
    comment: str = ''
    choices: tuple[tuple[int, str], ...] = ()


@dataclass(frozen=True)
class Frame:
    name: str
    frame_id: int
    length: int
    sender: str
    receivers: tuple[str, ...]
    cycle_ms: int
    fd: bool
    comment: str
    signals: tuple[Signal, ...] = field(default=())


def _flag(name: str, bit: int, comment: str) -> Signal:
    return Signal(name, bit, 1, maximum=1, comment=comment)


def _counter(start: int = 0, name: str = 'Counter', what: str = '') -> Signal:
    return Signal(name, start, 4, maximum=15, comment=(
        what or 'Report index mod 16, the same in every frame of one report; the host '
                'assembles a report from the frames that share it and detects loss.'))


def _duty(name: str, start: int, comment: str) -> Signal:
    return Signal(name, start, 8, signed=True, factor=DUTY_FACTOR, minimum=-1, maximum=1,
                  comment=comment, choices=((-128, 'Invalid'),))


def _seebeck(ted: int, start: int) -> Signal:
    return Signal(
        f'Seebeck{ted}', start, 15, signed=True, factor=SEEBECK_FACTOR, minimum=-1.6383,
        maximum=1.6383, unit='V', choices=((-16384, 'Invalid'),), comment=(
            f'Seebeck voltage of TED {ted}: the undriven voltage between its terminals '
            '(positive terminal minus negative), mean of the valid undriven samples of the '
            'report window; about 10 mV/K of temperature difference across the TED. Raw '
            '-16384 = Invalid: no valid sample in the window (ADC at a rail, or open TED).'))


def _current(ted: int, start: int) -> Signal:
    return Signal(
        f'Current{ted}', start, 12, factor=CURRENT_FACTOR, maximum=8.188, unit='A',
        choices=((4095, 'NotAvailable'),), comment=(
            f'Drive current of TED {ted}: RMS over the driven time of the report window '
            '(pulse-width weighted), so that P = i^2 * |duty| (seed eq. 4-6) is exact for '
            'the window; 0 when not driven. Raw 4095 = NotAvailable / over range.'))


def _applied_duty(ted: int, start: int) -> Signal:
    return _duty(f'AppliedDuty{ted}', start, (
        f'Duty actually applied to TED {ted}, window mean of the signed duty after the '
        'board clamped it (hardware maximum 0.90) and zeroed it for faults, timeouts and '
        'the Seebeck cutoff; sign = H-bridge direction, positive heats the SMA side. '
        'Raw -128 is invalid.'))


def status_signals(base: int = 0) -> tuple[Signal, ...]:
    b = base
    return (
        _counter(b),
        _flag('AdcSaturated', b + 8, 'A channel had a terminal near an ADC rail during an '
              'undriven sample of this window (H-bridge leakage, seed sec. 2.1); its '
              'Seebeck value is from the valid samples only. Set iff SaturatedMask != 0.'),
        _flag('OverCurrent', b + 9, f'A channel tripped its over-current limit '
              f'({OVERCURRENT_A:g} A): its output is off until ClearFaults. Latched. '
              'Set iff OverCurrentMask != 0.'),
        _flag('OpenTed', b + 10, 'A channel was driven without current flowing (open TED '
              'or wiring): its output is off until ClearFaults. Latched. '
              'Set iff OpenMask != 0.'),
        _flag('WatchdogTripped', b + 11, f'No valid host frame for {WATCHDOG_MS} ms: every output '
              'off. Latched until BOARD_CONTROL ClearFaults.'),
        _flag('Disabled', b + 12, 'Outputs disabled: by BOARD_CONTROL Enable=0, by '
              'HOST_HEARTBEAT OutputsEnabled=0, or at power-on until enabled.'),
        _flag('CommandTimeout', b + 13, f'No DUTY_CMD for {COMMAND_TIMEOUT_MS} ms: duty held at '
              'zero. Clears on the next valid command.'),
        _flag('CommandRejected', b + 14, 'An invalid host frame addressed to this board was '
              'received since the last report (and ignored).'),
        _flag('ThermocoupleFault', b + 15, 'The heat-exchanger thermocouple is open or out '
              'of range; HeatExchangerTemp is then NotAvailable.'),
        Signal('SaturatedMask', b + 16, 8, maximum=255, comment=(
            'Bit i = TED i had an ADC-saturated undriven sample in this window.')),
        Signal('OpenMask', b + 24, 8, maximum=255, comment=(
            'Bit i = TED i latched an open-TED fault.')),
        Signal('OverCurrentMask', b + 32, 8, maximum=255, comment=(
            'Bit i = TED i latched an over-current fault.')),
        Signal('HeatExchangerTemp', b + 40, 16, signed=True, factor=TEMP_FACTOR,
               minimum=-327.67, maximum=327.67, unit='degC',
               choices=((-32768, 'NotAvailable'),), comment=(
                   'Heat-exchanger (coolant) temperature T_C from the thermocouple, window '
                   'mean: the common reference of every TED (seed eq. 3, 5). Only the '
                   'board wired to the thermocouple (board 0 by default) reports it; the '
                   'others send raw -32768 = NotAvailable.')),
        Signal('ReportDivider', b + 56, 8, minimum=1, maximum=20, comment=(
            'Number of 200 Hz samples averaged into this report (report rate = 200 Hz / '
            'ReportDivider).')),
    )


def seebeck_signals(first: int, base: int = 0, counter_name: str = 'Counter') -> tuple[
        Signal, ...]:
    what = ('' if counter_name == 'Counter' else
            'Counter of the embedded frame: must equal Counter (bits 0-3).')
    return (_counter(base, counter_name, what),
            *(_seebeck(first + i, base + 4 + 15 * i) for i in range(4)))


def drive_signals(first: int, count: int, base: int = 0,
                  counter_name: str = 'Counter') -> tuple[Signal, ...]:
    what = ('' if counter_name == 'Counter' else
            'Counter of the embedded frame: must equal Counter (bits 0-3).')
    out: list[Signal] = [_counter(base, counter_name, what)]
    for i in range(count):
        start = base + 4 + 20 * i
        out += [_current(first + i, start), _applied_duty(first + i, start + 12)]
    return tuple(out)


def frames() -> list[Frame]:
    """Return every message of the database, in id order."""
    boards = tuple(f'BOARD{a}' for a in range(BOARDS))
    out = [Frame(
        'HOST_HEARTBEAT', HEARTBEAT_ID, 2, 'HOST', boards, 20, False,
        'Host heartbeat to every board, both profiles, classic frame. Any valid host frame '
        f'feeds the {WATCHDOG_MS} ms host-silence watchdog of the boards. OutputsEnabled=0 '
        'zeroes the outputs of every board at once. Bits 9-15 reserved, 0.',
        (Signal('Counter', 0, 8, maximum=255, comment='Heartbeat index mod 256.'),
         _flag('OutputsEnabled', 8, '1 = boards may drive; 0 = every board zeroes its '
               'outputs at once and reports Disabled.')))]
    for a in range(BOARDS):
        board = f'BOARD{a}'
        duties = tuple(_duty(f'Duty{i}', 8 * i, (
            f'Commanded signed duty of TED {i} (pulse width / 5 ms PWM period); sign = '
            'H-bridge direction, positive heats the SMA side. The board clamps |duty| to '
            'its hardware maximum (0.90). Raw -128 is invalid: the board rejects the '
            'whole frame and sets CommandRejected.')) for i in range(TEDS))
        out.append(Frame(
            f'DUTY_CMD_{a}', DUTY_CMD_BASE + a, 8, 'HOST', (board,), 20, False,
            f'Duty command to board {a}, classic profile, once per report period. No '
            'end-to-end CRC: the classic profile relies on the CAN CRC-15 and strict '
            'decoding.', duties))
        out.append(Frame(
            f'DUTY_CMD_FD_{a}', DUTY_CMD_FD_BASE + a, 12, 'HOST', (board,), 5, True,
            f'Duty command to board {a}, CAN FD profile (bit-rate switch), once per report '
            'period. Byte 9 reserved, 0. Crc = CRC-16/CCITT-FALSE (poly 0x1021, init '
            '0xFFFF, no reflection, xorout 0) over the 2-byte big-endian id followed by '
            'bytes 0-9; stored little-endian in bytes 10-11.',
            (*duties,
             Signal('Counter', 64, 8, maximum=255, comment=(
                 'Command index mod 256 (lets the board detect repeated or lost '
                 'commands).')),
             Signal('Crc', 80, 16, maximum=65535, comment=(
                 'CRC-16/CCITT-FALSE over the big-endian 11-bit id (2 bytes) then bytes '
                 '0-9.')))))
        out.append(Frame(
            f'BOARD_CONTROL_{a}', BOARD_CONTROL_BASE + a, 2, 'HOST', (board,), 1000, False,
            f'Control of board {a}, both profiles, classic frame: sent on change and at '
            '1 Hz. Bits 2-7 reserved, 0.',
            (_flag('Enable', 0, '1 = outputs enabled (power-on state is disabled).'),
             _flag('ClearFaults', 1, '1 = re-arm a tripped watchdog and clear latched '
                   'channel faults (over-current, open TED).'),
             Signal('ReportDivider', 8, 8, maximum=20, choices=((0, 'KeepCurrent'),),
                    comment=('0 = keep the current divider; 1..20 = report every N 200 Hz '
                             'samples, averaging the N samples (default 4 on classic CAN = '
                             '50 Hz, 1 on CAN FD = 200 Hz). 21..255 invalid.')))))
        rid = REPORT_BASE + REPORT_STRIDE * a
        classic = (
            ('STATUS', 0, 8, 'Board status: faults, per-TED fault masks, heat-exchanger '
             'temperature, averaging in effect. Bits 4-7 reserved, 0.', status_signals()),
            ('SEEBECK_A', 1, 8, 'Seebeck voltages of TEDs 0-3.', seebeck_signals(0)),
            ('SEEBECK_B', 2, 8, 'Seebeck voltages of TEDs 4-7.', seebeck_signals(4)),
            ('DRIVE_A', 3, 8, 'Drive current and applied duty of TEDs 0-2.',
             drive_signals(0, 3)),
            ('DRIVE_B', 4, 8, 'Drive current and applied duty of TEDs 3-5.',
             drive_signals(3, 3)),
            ('DRIVE_C', 5, 6, 'Drive current and applied duty of TEDs 6-7. Bits 44-47 '
             'reserved, 0.', drive_signals(6, 2)),
        )
        for name, k, length, comment, signals in classic:
            out.append(Frame(
                f'{name}_{a}', rid + k, length, board, ('HOST',), 20, False,
                f'Report frame {k} of board {a}, classic profile (6 frames per report, '
                f'one Counter). {comment}', signals))
        fd_signals = (
            *status_signals(0),
            *seebeck_signals(0, 64, 'SeebeckACounter'),
            *seebeck_signals(4, 128, 'SeebeckBCounter'),
            *drive_signals(0, 3, 192, 'DriveACounter'),
            *drive_signals(3, 3, 256, 'DriveBCounter'),
            *drive_signals(6, 2, 320, 'DriveCCounter'),
            Signal('Crc', 368, 16, maximum=65535, comment=(
                'CRC-16/CCITT-FALSE over the big-endian 11-bit id (2 bytes) then bytes '
                '0-45.')),
        )
        out.append(Frame(
            f'REPORT_FD_{a}', rid + 8, 48, board, ('HOST',), 5, True,
            f'Whole report of board {a}, CAN FD profile (bit-rate switch): bytes 0-45 are '
            'the payloads of STATUS (8) | SEEBECK_A (8) | SEEBECK_B (8) | DRIVE_A (8) | '
            'DRIVE_B (8) | DRIVE_C (6) with one common counter; bytes 46-47 the CRC, '
            'little-endian.', fd_signals))
    return sorted(out, key=lambda f: f.frame_id)


NETWORK_COMMENT = (
    'TED array board protocol (docs/protocol.md). 11-bit ids, Intel (little-endian) '
    'signals packed from bit 0, reserved bits 0. '
    'Host to boards: 0x080 HOST_HEARTBEAT; 0x100+a DUTY_CMD_a (classic); 0x120+a '
    'DUTY_CMD_FD_a (CAN FD); 0x140+a BOARD_CONTROL_a. '
    'Board a to host: 0x200+0x10*a+k, k=0 STATUS, 1 SEEBECK_A, 2 SEEBECK_B, 3 DRIVE_A, '
    '4 DRIVE_B, 5 DRIVE_C (classic), 8 REPORT_FD (CAN FD); board a owns 0x2a0-0x2aF. '
    'Cycle times are those of the default configuration: classic reports and commands '
    '20 ms (ReportDivider 4), CAN FD 5 ms (ReportDivider 1).')


def _num(value: float) -> str:
    text = repr(float(value))
    return text[:-2] if text.endswith('.0') else text


def _quote(text: str) -> str:
    return '"' + text.replace('\\', '\\\\').replace('"', '\\"') + '"'


def render() -> str:
    """Return the text of the DBC file."""
    nodes = ['HOST', *(f'BOARD{a}' for a in range(BOARDS))]
    all_frames = frames()
    lines = [
        'VERSION "ted_array 1"',
        '',
        '',
        'NS_ :',
        *(f'\t{ns}' for ns in ('NS_DESC_', 'CM_', 'BA_DEF_', 'BA_', 'VAL_', 'BA_DEF_DEF_')),
        '',
        'BS_:',
        '',
        'BU_: ' + ' '.join(nodes),
        '',
    ]
    for frame in all_frames:
        lines.append(f'BO_ {frame.frame_id} {frame.name}: {frame.length} {frame.sender}')
        for s in frame.signals:
            sign = '-' if s.signed else '+'
            lines.append(
                f' SG_ {s.name} : {s.start}|{s.length}@1{sign} ({_num(s.factor)},0) '
                f'[{_num(s.minimum)}|{_num(s.maximum)}] {_quote(s.unit)} '
                + ','.join(frame.receivers))
        lines.append('')
    lines.append('')
    lines.append(f'CM_ {_quote(NETWORK_COMMENT)};')
    lines.append('CM_ BU_ HOST "The driver (ROS 2 node) or any tool speaking for it.";')
    for a in range(BOARDS):
        lines.append(f'CM_ BU_ BOARD{a} "dsPIC board of tendon axis {a}: 8 TEDs, 200 Hz '
                     'PWM H-bridges, Seebeck and current sampling.";')
    for frame in all_frames:
        lines.append(f'CM_ BO_ {frame.frame_id} {_quote(frame.comment)};')
        for s in frame.signals:
            lines.append(f'CM_ SG_ {frame.frame_id} {s.name} {_quote(s.comment)};')
    vformat = ('"StandardCAN","ExtendedCAN","reserved","J1939PG","reserved","reserved",'
               '"reserved","reserved","reserved","reserved","reserved","reserved",'
               '"reserved","reserved","StandardCAN_FD","ExtendedCAN_FD"')
    lines += [
        'BA_DEF_  "BusType" STRING ;',
        'BA_DEF_  "DBName" STRING ;',
        'BA_DEF_ BO_  "GenMsgCycleTime" INT 0 65535;',
        f'BA_DEF_ BO_  "VFrameFormat" ENUM  {vformat};',
        'BA_DEF_ BO_  "CANFD_BRS" ENUM  "0","1";',
        'BA_DEF_DEF_  "BusType" "CAN FD";',
        'BA_DEF_DEF_  "DBName" "";',
        'BA_DEF_DEF_  "GenMsgCycleTime" 0;',
        'BA_DEF_DEF_  "VFrameFormat" "StandardCAN";',
        'BA_DEF_DEF_  "CANFD_BRS" "0";',
        'BA_ "BusType" "CAN FD";',
        'BA_ "DBName" "ted_array";',
    ]
    for frame in all_frames:
        lines.append(f'BA_ "GenMsgCycleTime" BO_ {frame.frame_id} {frame.cycle_ms};')
        lines.append(f'BA_ "VFrameFormat" BO_ {frame.frame_id} {14 if frame.fd else 0};')
        if frame.fd:
            lines.append(f'BA_ "CANFD_BRS" BO_ {frame.frame_id} 1;')
    for frame in all_frames:
        for s in frame.signals:
            if s.choices:
                values = ' '.join(f'{raw} {_quote(text)}' for raw, text in s.choices)
                lines.append(f'VAL_ {frame.frame_id} {s.name} {values} ;')
    return '\n'.join(lines) + '\n'


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('-o', '--output', default=str(DEFAULT_OUTPUT),
                        help='file to write, - for stdout (default: %(default)s)')
    parser.add_argument('--check', action='store_true',
                        help='compare with the output file instead of writing it')
    args = parser.parse_args(argv)
    text = render()
    if args.output == '-':
        sys.stdout.write(text)
        return 0
    output = pathlib.Path(args.output)
    if args.check:
        if not output.exists() or output.read_text() != text:
            print(f'{output} is not up to date: run python scripts/gen_dbc.py', file=sys.stderr)
            return 1
        return 0
    output.write_text(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
