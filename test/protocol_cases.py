"""What the protocol tests share: the spec's scales, hypothesis strategies, the DBC view.

The scales and the CRC are written here from docs/protocol.md, not imported from the codec,
so that the tests check the codec against the specification and the DBC (through cantools).
"""

from __future__ import annotations

import math
import pathlib

import cantools
from hypothesis import settings
from hypothesis import strategies as st

from ted_array_driver.core import protocol
from ted_array_driver.core.protocol import (
    BoardControl,
    BoardFlag,
    BoardReport,
    BoardStatus,
    Codec,
    DriveFrame,
    DutyCommand,
    HostHeartbeat,
    Profile,
    SeebeckFrame,
    split_report,
    summary_flags,
)

REPO = pathlib.Path(__file__).resolve().parents[1]
DBC_PATH = REPO / 'config' / 'ted_array.dbc'
DB = cantools.database.load_file(str(DBC_PATH))

# The scales, written here from the specification (not imported from the codec).
DUTY_STEP = 1 / 127
SEEBECK_STEP = 0.0001
CURRENT_STEP = 0.002
TEMP_STEP = 0.01
FLAG_SIGNALS = ('AdcSaturated', 'OverCurrent', 'OpenTed', 'WatchdogTripped', 'Disabled',
                'CommandTimeout', 'CommandRejected', 'ThermocoupleFault')
CODECS = {p: Codec(12, p) for p in Profile}
HYPOTHESIS = settings(max_examples=150, deadline=None)


def crc16_ccitt_false(data: bytes) -> int:
    """Bitwise reference CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection)."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021 if crc & 0x8000 else crc << 1) & 0xFFFF
    return crc


def same(a: object, b: object) -> bool:
    """Equality of decoded values, NaN equal to NaN, types compared too."""
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    if isinstance(a, tuple) and isinstance(b, tuple):
        return (type(a) is type(b) and len(a) == len(b)
                and all(same(x, y) for x, y in zip(a, b, strict=True)))
    return type(a) is type(b) and a == b


# -- strategies: values exactly on the raw grid ----------------------------------------------

duties = st.integers(-127, 127).map(lambda r: r * DUTY_STEP)
seebecks = st.integers(-16384, 16383).map(lambda r: math.nan if r == -16384 else r * SEEBECK_STEP)
currents = st.integers(0, 4095).map(lambda r: math.nan if r == 4095 else r * CURRENT_STEP)
temps = st.integers(-32768, 32767).map(lambda r: math.nan if r == -32768 else r * TEMP_STEP)
masks = st.one_of(st.just(0), st.integers(0, 255))
axes = st.integers(0, 11)
counters = st.integers(0, 15)


@st.composite
def statuses(draw: st.DrawFn, axis: int | None = None, counter: int | None = None
             ) -> BoardStatus:
    saturated, open_mask, overcurrent = draw(masks), draw(masks), draw(masks)
    flags = summary_flags(draw(st.integers(0, 255)), saturated, open_mask, overcurrent)
    temp_c = draw(temps)
    if flags & BoardFlag.THERMOCOUPLE_FAULT:
        temp_c = math.nan
    return BoardStatus(draw(axes) if axis is None else axis,
                       draw(counters) if counter is None else counter, flags, saturated,
                       open_mask, overcurrent, temp_c, draw(st.integers(1, 20)))


@st.composite
def reports(draw: st.DrawFn, axis: int | None = None, counter: int | None = None
            ) -> BoardReport:
    a = draw(axes) if axis is None else axis
    c = draw(counters) if counter is None else counter
    eight = st.lists
    return BoardReport(a, c, draw(statuses(a, c)), tuple(draw(eight(seebecks, min_size=8,
                                                                    max_size=8))),
                       tuple(draw(eight(currents, min_size=8, max_size=8))),
                       tuple(draw(eight(duties, min_size=8, max_size=8))))


heartbeats = st.builds(HostHeartbeat, st.integers(0, 255), st.booleans())
controls = st.builds(BoardControl, axes, st.booleans(), st.booleans(), st.integers(0, 20))
duty_arrays = st.lists(duties, min_size=8, max_size=8).map(tuple)
classic_duties = st.builds(DutyCommand, axes, duty_arrays, st.none())
fd_duties = st.builds(DutyCommand, axes, duty_arrays, st.integers(0, 255))
classic_parts = reports().flatmap(lambda r: st.sampled_from(split_report(r)))
CLASSIC_VALUES = st.one_of(heartbeats, controls, classic_duties, classic_parts)
FD_VALUES = st.one_of(heartbeats, controls, fd_duties, reports())


# -- the DBC view of a value: message name, raw and physical signal values -------------------
#    (the test's own rounding; NaN stands for the "Invalid" / "NotAvailable" raw values)

Signals = dict[str, tuple[int, float]]


def _sig(value: float, step: float, nan_raw: int | None = None) -> tuple[int, float]:
    if math.isnan(value):
        assert nan_raw is not None
        return nan_raw, math.nan
    return round(value / step), value


def _int(value: int) -> tuple[int, float]:
    return int(value), float(value)


def _status_view(s: BoardStatus) -> Signals:
    out = {'Counter': _int(s.counter), 'SaturatedMask': _int(s.saturated_mask),
           'OpenMask': _int(s.open_mask), 'OverCurrentMask': _int(s.overcurrent_mask),
           'HeatExchangerTemp': _sig(s.heat_exchanger_c, TEMP_STEP, -32768),
           'ReportDivider': _int(s.report_divider)}
    out.update({name: _int(int(s.flags) >> i & 1) for i, name in enumerate(FLAG_SIGNALS)})
    return out


def _seebeck_view(first: int, values: tuple[float, ...]) -> Signals:
    return {f'Seebeck{first + i}': _sig(v, SEEBECK_STEP, -16384) for i, v in enumerate(values)}


def _drive_view(first: int, current: tuple[float, ...], duty: tuple[float, ...]) -> Signals:
    out = {}
    for i, (c, d) in enumerate(zip(current, duty, strict=True)):
        out[f'Current{first + i}'] = _sig(c, CURRENT_STEP, 4095)
        out[f'AppliedDuty{first + i}'] = _sig(d, DUTY_STEP)
    return out


def dbc_view(value: protocol.Frame, profile: Profile) -> tuple[str, Signals]:
    """Return the DBC message name and the signals of ``value`` (Crc excluded)."""
    if isinstance(value, HostHeartbeat):
        return 'HOST_HEARTBEAT', {'Counter': _int(value.counter),
                                  'OutputsEnabled': _int(value.outputs_enabled)}
    if isinstance(value, BoardControl):
        return f'BOARD_CONTROL_{value.axis}', {
            'Enable': _int(value.enable), 'ClearFaults': _int(value.clear_faults),
            'ReportDivider': _int(value.report_divider)}
    if isinstance(value, DutyCommand):
        duty = {f'Duty{i}': _sig(d, DUTY_STEP) for i, d in enumerate(value.duty)}
        if profile is Profile.CLASSIC:
            return f'DUTY_CMD_{value.axis}', duty
        assert value.counter is not None
        return f'DUTY_CMD_FD_{value.axis}', {**duty, 'Counter': _int(value.counter)}
    if isinstance(value, BoardStatus):
        return f'STATUS_{value.axis}', _status_view(value)
    if isinstance(value, SeebeckFrame):
        name = 'SEEBECK_A' if value.first_ted == 0 else 'SEEBECK_B'
        return f'{name}_{value.axis}', {'Counter': _int(value.counter),
                                        **_seebeck_view(value.first_ted, value.seebeck_v)}
    if isinstance(value, DriveFrame):
        name = {0: 'DRIVE_A', 3: 'DRIVE_B', 6: 'DRIVE_C'}[value.first_ted]
        return f'{name}_{value.axis}', {
            'Counter': _int(value.counter),
            **_drive_view(value.first_ted, value.current_a, value.duty)}
    assert isinstance(value, BoardReport)
    out = _status_view(value.status)
    out.update(_seebeck_view(0, value.seebeck_v))
    out.update(_drive_view(0, value.current_a, value.duty))
    for name in ('SeebeckACounter', 'SeebeckBCounter', 'DriveACounter', 'DriveBCounter',
                 'DriveCCounter'):
        out[name] = _int(value.counter)
    return f'REPORT_FD_{value.axis}', out


def raw_of(signals: Signals) -> dict[str, int]:
    return {name: raw for name, (raw, _physical) in signals.items()}


def cantools_encode(name: str, raw: dict[str, int]) -> bytes:
    """Encode raw signal values with cantools, adding the reference CRC for FD frames."""
    message = DB.get_message_by_name(name)
    has_crc = any(s.name == 'Crc' for s in message.signals)
    data = message.encode({**raw, 'Crc': 0} if has_crc else raw, scaling=False, strict=False)
    if has_crc:
        n = message.length - 2
        crc = crc16_ccitt_false(message.frame_id.to_bytes(2, 'big') + data[:n])
        data = data[:n] + crc.to_bytes(2, 'little')
    return bytes(data)



def grid_report(axis: int, counter: int, base: int = 0) -> BoardReport:
    """A report whose values are on the raw grid (they survive encoding exactly)."""
    status = BoardStatus(axis, counter, BoardFlag.NONE, 0, 0, 0, math.nan, 4)
    return BoardReport(axis, counter, status,
                       tuple((100 * base + i) * SEEBECK_STEP for i in range(8)),
                       (250 * CURRENT_STEP,) * 8, (DUTY_STEP,) * 8)
