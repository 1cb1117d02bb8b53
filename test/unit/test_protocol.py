"""The board protocol: codec round trips, agreement with the DBC, strictness, assembly, load."""

from __future__ import annotations

import importlib.util
import itertools
import math
import pathlib
import random
import sys
from collections.abc import Callable, Iterator

import cantools
import numpy as np
import pytest
from can import Message
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from ted_array_driver.core import protocol
from ted_array_driver.core.errors import ProtocolError
from ted_array_driver.core.protocol import (
    COMMAND_TIMEOUT_S,
    OVERCURRENT_TRIP_A,
    WATCHDOG_S,
    BoardControl,
    BoardFlag,
    BoardReport,
    BoardStatus,
    Codec,
    DriveFrame,
    DutyCommand,
    HostHeartbeat,
    Profile,
    ReportAssembler,
    ReportBatch,
    SeebeckFrame,
    bus_load,
    classic_frame_bits,
    fd_frame_bits,
    split_report,
    summary_flags,
)

REPO = pathlib.Path(__file__).resolve().parents[2]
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


# -- round trips ---------------------------------------------------------------------------

@HYPOTHESIS
@given(CLASSIC_VALUES)
def test_every_classic_frame_round_trips_value_frame_value(value: protocol.Frame) -> None:
    codec = CODECS[Profile.CLASSIC]
    msg = codec.encode(value)
    assert not msg.is_fd and not msg.is_extended_id
    assert same(codec.decode(msg), value)


@HYPOTHESIS
@given(FD_VALUES)
def test_every_fd_frame_round_trips_value_frame_value(value: protocol.Frame) -> None:
    codec = CODECS[Profile.FD]
    msg = codec.encode(value)
    assert same(codec.decode(msg), value)


@HYPOTHESIS
@given(reports(), st.sampled_from(list(Profile)))
def test_a_report_round_trips_through_its_frames_and_the_assembler(
        report: BoardReport, profile: Profile) -> None:
    codec = CODECS[profile]
    messages = codec.encode_report(report)
    assert len(messages) == (6 if profile is Profile.CLASSIC else 1)
    assembler = ReportAssembler(12)
    results = [assembler.feed(codec.decode(m), 0.001 * i) for i, m in enumerate(messages)]
    assert results[:-1] == [None] * (len(messages) - 1)
    assert same(results[-1], report)


@HYPOTHESIS
@given(st.lists(st.floats(-1.0, 1.0), min_size=8, max_size=8),
       st.sampled_from(list(Profile)))
def test_any_duty_in_range_is_rounded_to_the_nearest_raw_step(
        duty: list[float], profile: Profile) -> None:
    codec = CODECS[profile]
    decoded = codec.decode(codec.encode_duty_command(5, duty, counter=3))
    assert isinstance(decoded, DutyCommand)
    assert_allclose(decoded.duty, duty, rtol=0, atol=DUTY_STEP / 2 + 1e-12)


@HYPOTHESIS
@given(st.lists(st.floats(-1.6383, 1.6383), min_size=8, max_size=8),
       st.lists(st.floats(0.0, 8.188), min_size=8, max_size=8),
       st.floats(-327.67, 327.67))
def test_report_values_in_range_are_rounded_to_the_nearest_raw_step(
        seebeck_v: list[float], current_a: list[float], temp_c: float) -> None:
    codec = CODECS[Profile.FD]
    status = BoardStatus(1, 2, BoardFlag.NONE, 0, 0, 0, temp_c, 1)
    report = BoardReport(1, 2, status, tuple(seebeck_v), tuple(current_a), (0.0,) * 8)
    decoded = codec.decode(codec.encode_report(report)[0])
    assert isinstance(decoded, BoardReport)
    assert_allclose(decoded.seebeck_v, seebeck_v, rtol=0, atol=SEEBECK_STEP / 2 + 1e-12)
    assert_allclose(decoded.current_a, current_a, rtol=0, atol=CURRENT_STEP / 2 + 1e-12)
    assert_allclose(decoded.status.heat_exchanger_c, temp_c, rtol=0, atol=TEMP_STEP / 2 + 1e-9)


def test_every_raw_value_of_every_scaled_signal_re_encodes_to_itself() -> None:
    codec = CODECS[Profile.CLASSIC]
    seebeck_raws = list(range(-16384, 16384))
    for i in range(0, len(seebeck_raws), 4):
        data = cantools_encode('SEEBECK_A_0', {'Counter': 0, **{
            f'Seebeck{j}': r for j, r in enumerate(seebeck_raws[i:i + 4])}})
        msg = Message(arbitration_id=0x201, is_extended_id=False, data=data)
        assert codec.encode(codec.decode(msg)).data == msg.data
    for current_raw, duty_raw in zip(range(4096), itertools.cycle(range(-127, 128))):
        data = cantools_encode('DRIVE_C_0', {'Counter': 1, 'Current6': current_raw,
                                             'AppliedDuty6': duty_raw, 'Current7': 0,
                                             'AppliedDuty7': 0})
        msg = Message(arbitration_id=0x205, is_extended_id=False, data=data)
        assert codec.encode(codec.decode(msg)).data == msg.data


# -- agreement with the DBC (cantools is the oracle) -----------------------------------------

@HYPOTHESIS
@given(st.one_of(CLASSIC_VALUES.map(lambda v: (Profile.CLASSIC, v)),
                 FD_VALUES.map(lambda v: (Profile.FD, v))))
def test_the_codec_agrees_bit_for_bit_with_cantools_and_the_dbc(
        case: tuple[Profile, protocol.Frame]) -> None:
    profile, value = case
    codec = CODECS[profile]
    name, signals = dbc_view(value, profile)
    raw = raw_of(signals)
    message = DB.get_message_by_name(name)
    ours = codec.encode(value)
    # Same id, frame format and bytes as cantools encoding the raw values.
    assert ours.arbitration_id == message.frame_id
    assert ours.is_fd == message.is_fd and ours.dlc == message.length
    assert bytes(ours.data) == cantools_encode(name, raw)
    # cantools decodes our frame to the same raw values, and to the codec's physical values
    # exactly (NaN: the raw value is the Invalid / NotAvailable choice).
    decoded_raw = message.decode(ours.data, decode_choices=False, scaling=False)
    decoded_raw.pop('Crc', None)
    assert decoded_raw == raw
    physical = message.decode(ours.data, decode_choices=False)
    for signal_name, (_raw, value_physical) in signals.items():
        if not math.isnan(value_physical):
            assert physical[signal_name] == value_physical, signal_name
    # The reverse: cantools' frame decodes with the codec to the same value.
    theirs = Message(arbitration_id=message.frame_id, is_extended_id=False, is_fd=message.is_fd,
                     data=cantools_encode(name, raw))
    assert same(codec.decode(theirs), value)


def test_the_codec_sends_each_scaled_value_as_the_dbc_physical_value() -> None:
    codec = CODECS[Profile.CLASSIC]
    status = BoardStatus(0, 9, BoardFlag.DISABLED, 0, 0, 0, 23.45, 4)
    report = BoardReport(0, 9, status, (0.0123, -0.5, math.nan, 1.6383, 0, 0, 0, 0),
                         (2.5, math.nan, 8.188, 0, 0, 0, 0, 0.004),
                         (0.5, -0.9, 1.0, 0, 0, 0, 0, 0))
    by_name = {DB.get_message_by_frame_id(m.arbitration_id).name:
               DB.decode_message(m.arbitration_id, m.data, decode_choices=True)
               for m in codec.encode_report(report)}
    assert by_name['STATUS_0']['HeatExchangerTemp'] == pytest.approx(23.45, abs=1e-9)
    assert by_name['STATUS_0']['Disabled'] == 1
    assert by_name['SEEBECK_A_0']['Seebeck0'] == pytest.approx(0.0123, abs=1e-12)
    assert str(by_name['SEEBECK_A_0']['Seebeck2']) == 'Invalid'
    assert str(by_name['DRIVE_A_0']['Current1']) == 'NotAvailable'
    assert by_name['DRIVE_A_0']['AppliedDuty0'] == pytest.approx(64 / 127, abs=1e-12)
    assert by_name['DRIVE_C_0']['Current7'] == pytest.approx(0.004, abs=1e-12)


# -- the DBC file itself ---------------------------------------------------------------------

def _load_generator():  # noqa: ANN202 - a module loaded from a script path
    spec = importlib.util.spec_from_file_location('gen_dbc', REPO / 'scripts' / 'gen_dbc.py')
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules['gen_dbc'] = module      # its dataclasses look their module up while defined
    try:
        spec.loader.exec_module(module)
    finally:
        del sys.modules['gen_dbc']
    return module


def test_the_committed_dbc_equals_the_generator_output() -> None:
    assert DBC_PATH.read_text() == _load_generator().render()


def test_the_dbc_comments_state_the_protocol_limits() -> None:
    gen = _load_generator()
    assert gen.WATCHDOG_MS == round(1e3 * WATCHDOG_S)
    assert gen.COMMAND_TIMEOUT_MS == round(1e3 * COMMAND_TIMEOUT_S)
    assert gen.OVERCURRENT_A == OVERCURRENT_TRIP_A


def test_the_dbc_defines_every_frame_of_both_profiles_and_nothing_else() -> None:
    ids = set(CODECS[Profile.CLASSIC].board_frame_ids | CODECS[Profile.CLASSIC].host_frame_ids
              | CODECS[Profile.FD].board_frame_ids | CODECS[Profile.FD].host_frame_ids)
    assert {m.frame_id for m in DB.messages} == ids
    assert len(DB.messages) == 1 + 12 * 10
    assert {n.name for n in DB.nodes} == {'HOST', *(f'BOARD{a}' for a in range(12))}
    for codec in CODECS.values():
        for frame_id in codec.board_frame_ids | codec.host_frame_ids:
            assert codec.frame_name(frame_id) == DB.get_message_by_frame_id(frame_id).name


def test_every_dbc_message_has_a_cycle_time_a_frame_format_and_commented_signals() -> None:
    cycle_ms = {'HOST_HEARTBEAT': 20, 'BOARD_CONTROL': 1000, 'DUTY_CMD_FD': 5,
                'REPORT_FD': 5}
    for message in DB.messages:
        kind = message.name.rstrip('0123456789').rstrip('_')
        assert message.cycle_time == cycle_ms.get(kind, 20), message.name
        assert message.is_fd == (kind in ('DUTY_CMD_FD', 'REPORT_FD')), message.name
        assert message.dbc.attributes['VFrameFormat'].value == (14 if message.is_fd else 0)
        assert message.comment
        assert not message.is_extended_frame
        for signal in message.signals:
            assert signal.comment, f'{message.name}.{signal.name}'
            assert signal.byte_order == 'little_endian'
            assert signal.minimum is not None and signal.maximum is not None


def test_the_fd_crc_is_crc16_ccitt_false_over_the_big_endian_id_and_the_payload() -> None:
    assert crc16_ccitt_false(b'123456789') == 0x29B1   # the catalogue check value
    codec = CODECS[Profile.FD]
    msg = codec.encode_duty_command(7, [0.1] * 8, counter=200)
    assert msg.arbitration_id == 0x127 and msg.dlc == 12 and msg.is_fd and msg.bitrate_switch
    assert int.from_bytes(msg.data[10:], 'little') == crc16_ccitt_false(
        b'\x01\x27' + bytes(msg.data[:10]))


# -- strictness --------------------------------------------------------------------------------

def _msg(arbitration_id: int, data: bytes, **kwargs: object) -> Message:
    options: dict[str, object] = {'is_extended_id': False, 'check': False, **kwargs}
    return Message(arbitration_id=arbitration_id, data=data, **options)


def _status_bytes(**override: int) -> bytearray:
    raw = {'Counter': 1, **{f: 0 for f in FLAG_SIGNALS}, 'SaturatedMask': 0, 'OpenMask': 0,
           'OverCurrentMask': 0, 'HeatExchangerTemp': 2000, 'ReportDivider': 4, **override}
    return bytearray(cantools_encode('STATUS_2', raw))


def _with(data: bytearray, index: int, value: int) -> bytes:
    data = bytearray(data)
    data[index] = value
    return bytes(data)


STATUS_OK = _status_bytes()
DRIVE_OK = cantools_encode('DRIVE_A_2', {'Counter': 1, **{f'Current{i}': 100 for i in range(3)},
                                         **{f'AppliedDuty{i}': 10 for i in range(3)}})
REJECTED_CLASSIC = [
    (_msg(0x080, b'\x00\x01', is_extended_id=True), 'extended'),
    (_msg(0x230, STATUS_OK, is_remote_frame=True), 'remote frame'),
    (_msg(0x230, STATUS_OK, is_error_frame=True), 'error frame'),
    (_msg(0x7FF, b''), 'unknown id'),
    (_msg(0x2A6, bytes(8)), 'unknown id'),
    (_msg(0x230, STATUS_OK[:7]), 'DLC 7'),
    (_msg(0x230, STATUS_OK, dlc=7), 'DLC 7'),
    (_msg(0x230, STATUS_OK, is_fd=True), 'classic CAN frame'),
    (_msg(0x238, bytes(48), is_fd=True), 'fd profile'),
    (_msg(0x122, bytes(12), is_fd=True), 'fd profile'),
    (_msg(0x080, b'\x00\x03'), 'reserved bits 9-15'),
    (_msg(0x102, bytes([0, 0, 0x80, 0, 0, 0, 0, 0])), 'Duty2 raw -128'),
    (_msg(0x142, b'\x04\x00'), 'reserved bits 2-7'),
    (_msg(0x142, b'\x01\x15'), 'ReportDivider 21'),
    (_msg(0x230, _with(STATUS_OK, 0, 0x11)), 'reserved bits 4-7'),
    (_msg(0x230, _status_bytes(ReportDivider=0)), 'ReportDivider 0'),
    (_msg(0x230, _status_bytes(ReportDivider=21)), 'ReportDivider 21'),
    (_msg(0x230, _status_bytes(SaturatedMask=4)), 'disagree with the fault masks'),
    (_msg(0x230, _status_bytes(OverCurrent=1)), 'disagree with the fault masks'),
    (_msg(0x230, _status_bytes(ThermocoupleFault=1)), 'THERMOCOUPLE_FAULT'),
    (_msg(0x233, _with(bytearray(DRIVE_OK), 2, 0x80)), 'AppliedDuty'),
    (_msg(0x235, bytes(5) + b'\x10'), 'reserved bits 44-47'),
]


@pytest.mark.parametrize(('msg', 'reason'), REJECTED_CLASSIC)
def test_the_classic_decoder_rejects_invalid_frames_naming_the_id_and_the_reason(
        msg: Message, reason: str) -> None:
    with pytest.raises(ProtocolError, match=reason) as info:
        CODECS[Profile.CLASSIC].decode(msg)
    assert f'0x{msg.arbitration_id:03x}' in str(info.value)


def test_the_decoder_rejects_frames_of_boards_not_configured() -> None:
    codec = Codec(axes=4)
    codec.decode(_msg(0x230, STATUS_OK))
    with pytest.raises(ProtocolError, match='board 4, which is not configured'):
        codec.decode(_msg(0x240, STATUS_OK))
    with pytest.raises(ProtocolError, match='board 11, which is not configured'):
        codec.decode(_msg(0x10B, bytes(8)))


def _fd_report_bytes(report: BoardReport) -> bytearray:
    return bytearray(CODECS[Profile.FD].encode_report(report)[0].data)


def _recrc(arbitration_id: int, data: bytearray) -> bytes:
    crc = crc16_ccitt_false(arbitration_id.to_bytes(2, 'big') + bytes(data[:-2]))
    return bytes(data[:-2]) + crc.to_bytes(2, 'little')


FD_REPORT = BoardReport(3, 7, BoardStatus(3, 7, BoardFlag.NONE, 0, 0, 0, 20.0, 1),
                        (0.01,) * 8, (1.0,) * 8, (0.5,) * 8)
FD_OK = _fd_report_bytes(FD_REPORT)


@pytest.mark.parametrize(('msg', 'reason'), [
    (_msg(0x238, FD_OK), 'CAN FD frame'),
    (_msg(0x238, FD_OK[:32], is_fd=True), 'DLC 32'),
    (_msg(0x238, _with(FD_OK, 20, FD_OK[20] ^ 1), is_fd=True), 'CRC mismatch'),
    (_msg(0x238, _with(FD_OK, 47, FD_OK[47] ^ 0x80), is_fd=True), 'CRC mismatch'),
    (_msg(0x238, _recrc(0x238, bytearray(_with(FD_OK, 8, FD_OK[8] ^ 1))), is_fd=True),
     'share one counter'),
    (_msg(0x238, _recrc(0x238, bytearray(_with(FD_OK, 7, 0))), is_fd=True), 'ReportDivider 0'),
    (_msg(0x230, STATUS_OK), 'classic profile'),
    (_msg(0x102, bytes(8)), 'classic profile'),
    (_msg(0x122, _recrc(0x122, bytearray(bytes(9) + b'\x01\x00\x00')), is_fd=True),
     'reserved byte 9'),
    (_msg(0x122, _recrc(0x122, bytearray(b'\x80' + bytes(11))), is_fd=True), 'Duty0 raw -128'),
    (_msg(0x122, bytes(12), is_fd=True), 'CRC mismatch'),
    (_msg(0x080, b'\x00\x01', is_fd=True), 'classic CAN frame'),
])
def test_the_fd_decoder_rejects_invalid_frames_naming_the_id_and_the_reason(
        msg: Message, reason: str) -> None:
    with pytest.raises(ProtocolError, match=reason):
        CODECS[Profile.FD].decode(msg)


def test_a_crc_computed_for_another_id_is_rejected() -> None:
    data = _recrc(0x239, bytearray(FD_OK))
    with pytest.raises(ProtocolError, match='CRC mismatch'):
        CODECS[Profile.FD].decode(_msg(0x238, data, is_fd=True))


@pytest.mark.parametrize(('call', 'reason'), [
    (lambda c: c.encode_duty_command(0, [0.0] * 7), 'shape'),
    (lambda c: c.encode_duty_command(0, [math.nan] + [0.0] * 7), 'finite'),
    (lambda c: c.encode_duty_command(0, [math.inf] + [0.0] * 7), 'finite'),
    (lambda c: c.encode_duty_command(0, [1.004] + [0.0] * 7), 'outside -1..1'),
    (lambda c: c.encode_duty_command(12, [0.0] * 8), 'axis 12 is not in 0..11'),
    (lambda c: c.encode_duty_command(0, 'abcdefgh'), 'duty'),
    (lambda c: c.encode_duty_commands(np.zeros((11, 8))), 'shape'),
    (lambda c: c.encode_heartbeat(256, True), 'counter 256'),
    (lambda c: c.encode_board_control(0, True, report_divider=21), 'report_divider 21'),
    (lambda c: c.encode(BoardStatus(0, 0, BoardFlag.NONE, 1, 0, 0, 0.0, 4)), 'summary_flags'),
    (lambda c: c.encode(BoardStatus(0, 0, BoardFlag.THERMOCOUPLE_FAULT, 0, 0, 0, 20.0, 4)),
     'NaN'),
    (lambda c: c.encode(BoardStatus(0, 16, BoardFlag.NONE, 0, 0, 0, 20.0, 4)), 'counter 16'),
    (lambda c: c.encode(BoardStatus(0, 0, BoardFlag.NONE, 0, 0, 0, 400.0, 4)), 'outside'),
    (lambda c: c.encode(SeebeckFrame(0, 0, 1, (0.0,) * 4)), 'first_ted'),
    (lambda c: c.encode(SeebeckFrame(0, 0, 0, (1.7, 0.0, 0.0, 0.0))), 'Seebeck0'),
    (lambda c: c.encode(SeebeckFrame(0, 0, 0, (0.0,) * 3)), '4 entries'),
    (lambda c: c.encode(DriveFrame(0, 0, 6, (-0.1, 0.0), (0.0, 0.0))), 'Current6'),
    (lambda c: c.encode(DriveFrame(0, 0, 3, (0.0,) * 3, (0.0, math.nan, 0.0))), 'AppliedDuty4'),
    (lambda c: c.encode_report(FD_REPORT._replace(counter=8)), 'counter 7'),
    (lambda c: c.encode(FD_REPORT), 'encode_report'),
    (lambda c: c.encode(3), 'cannot encode int'),
])
def test_encoding_validates_its_input_and_raises_protocol_error(call, reason: str) -> None:
    with pytest.raises(ProtocolError, match=reason):
        call(CODECS[Profile.CLASSIC])


def test_the_fd_profile_has_no_classic_report_frames_and_needs_a_duty_counter() -> None:
    codec = CODECS[Profile.FD]
    with pytest.raises(ProtocolError, match='classic profile only'):
        codec.encode(FD_REPORT.status)
    with pytest.raises(ProtocolError, match='needs a counter'):
        codec.encode(DutyCommand(0, (0.0,) * 8, None))
    with pytest.raises(ProtocolError, match='counter 256'):
        codec.encode_duty_command(0, [0.0] * 8, counter=256)


def test_encode_duty_commands_encodes_one_frame_per_board_from_the_array() -> None:
    duty = np.linspace(-0.9, 0.9, 96).reshape(12, 8)
    for profile, codec in CODECS.items():
        messages = codec.encode_duty_commands(duty, counter=9)
        decoded = [codec.decode(m) for m in messages]
        assert [d.axis for d in decoded] == list(range(12))
        assert_allclose(np.array([d.duty for d in decoded]), duty, rtol=0,
                        atol=DUTY_STEP / 2 + 1e-12)
        assert all(d.counter == (9 if profile is Profile.FD else None) for d in decoded)


# -- encoding many reports at once (the simulator's path) ----------------------------------

def frame_key(msg: Message) -> tuple[object, ...]:
    """Everything a Message carries, to compare frames field for field."""
    return (msg.arbitration_id, msg.is_extended_id, msg.is_fd, msg.bitrate_switch, msg.dlc,
            type(msg.data), bytes(msg.data), msg.is_remote_frame, msg.is_error_frame,
            msg.error_state_indicator, msg.timestamp, msg.channel, msg.is_rx)


def encoded(call: Callable[[], list[Message]]) -> list[tuple[object, ...]] | str:
    """The frames ``call`` returns, or 'rejected' if it raises ProtocolError."""
    try:
        return [frame_key(m) for m in call()]
    except ProtocolError:
        return 'rejected'


def one_by_one(codec: Codec, values: list[BoardReport]) -> list[Message]:
    return [m for r in values for m in codec.encode_report(r)]


def batched(codec: Codec, values: list[BoardReport]) -> list[Message]:
    return codec.encode_reports(ReportBatch.from_reports(values))


# Values in range but off the raw grid (rounded by the encoder), NaN where it is allowed.
off_grid = {
    'seebeck': st.one_of(seebecks, st.floats(-1.6383, 1.6383), st.just(math.nan)),
    'current': st.one_of(currents, st.floats(0.0, 8.188), st.just(math.nan)),
    'duty': st.one_of(duties, st.floats(-1.0, 1.0)),
    'temp': st.one_of(temps, st.floats(-327.67, 327.67)),
}
# ... and anything else too: out of range, non-finite, huge, integers beyond their range.
any_float = st.floats(allow_nan=True, allow_infinity=True)
loose = {
    'axis': st.one_of(axes, st.integers(-1, 40)),
    'counter': st.one_of(counters, st.integers(-2, 20)),
    'mask': st.one_of(masks, st.integers(-1, 300)),
    'flags': st.integers(0, 300),
    'divider': st.one_of(st.integers(1, 20), st.integers(-1, 25)),
    'seebeck': st.one_of(off_grid['seebeck'], st.floats(-1.7, 1.7), any_float),
    'current': st.one_of(off_grid['current'], st.floats(-0.1, 8.2), any_float),
    'duty': st.one_of(off_grid['duty'], st.floats(-1.01, 1.01), any_float),
    'temp': st.one_of(off_grid['temp'], st.floats(-330.0, 330.0), any_float),
}


@st.composite
def off_grid_reports(draw: st.DrawFn) -> BoardReport:
    report = draw(reports())
    eight = {name: tuple(draw(st.lists(off_grid[name], min_size=8, max_size=8)))
             for name in ('seebeck', 'current', 'duty')}
    status = report.status
    if not status.flags & BoardFlag.THERMOCOUPLE_FAULT:
        status = status._replace(heat_exchanger_c=draw(off_grid['temp']))
    return report._replace(status=status, seebeck_v=eight['seebeck'],
                           current_a=eight['current'], duty=eight['duty'])


@st.composite
def loose_reports(draw: st.DrawFn) -> BoardReport:
    if draw(st.booleans()):
        return draw(off_grid_reports())
    axis, counter = draw(loose['axis']), draw(loose['counter'])
    saturated, open_mask, overcurrent = (draw(loose['mask']) for _ in range(3))
    flags = draw(loose['flags'])
    if draw(st.booleans()) and all(0 <= m <= 255 for m in (saturated, open_mask, overcurrent)):
        flags = int(summary_flags(flags & 0xFF, saturated, open_mask, overcurrent))
    status = BoardStatus(axis, counter, flags, saturated, open_mask, overcurrent,
                         draw(loose['temp']), draw(loose['divider']))
    eight = {name: tuple(draw(st.lists(loose[name], min_size=8, max_size=8)))
             for name in ('seebeck', 'current', 'duty')}
    return BoardReport(axis, counter, status, eight['seebeck'], eight['current'],
                       eight['duty'])


@HYPOTHESIS
@given(st.lists(st.one_of(reports(), off_grid_reports()), max_size=12),
       st.sampled_from(list(Profile)))
def test_encode_reports_sends_exactly_the_frames_of_encode_report_for_each_report(
        values: list[BoardReport], profile: Profile) -> None:
    codec = CODECS[profile]
    frames = encoded(lambda: batched(codec, values))
    assert frames != 'rejected'
    assert frames == encoded(lambda: one_by_one(codec, values))


@settings(max_examples=600, deadline=None)
@given(st.lists(loose_reports(), min_size=1, max_size=3), st.sampled_from(list(Profile)))
def test_encode_reports_rejects_exactly_what_encode_report_rejects(
        values: list[BoardReport], profile: Profile) -> None:
    codec = CODECS[profile]
    assert encoded(lambda: batched(codec, values)) == encoded(lambda: one_by_one(codec, values))


def _batch(**changes: object) -> ReportBatch:
    """A valid batch of three reports, with fields replaced."""
    return ReportBatch.from_reports([_report(a, 5, 10 * a) for a in (0, 4, 11)])._replace(
        **changes)


@pytest.mark.parametrize(('changes', 'reason'), [
    ({'axis': np.array([0, 4, 12])}, 'report 2: axis 12 is not in 0..11'),
    ({'axis': np.array([0.0, 4.0, 11.0])}, 'axis must be integers'),
    ({'counter': np.array([True, False, True])}, 'counter must be integers'),
    ({'counter': np.array([5, 16, 5])}, 'report 1: counter 16 is not in 0..15'),
    ({'flags': np.array([0, 0, 256])}, 'report 2: flags 256 is not in 0..255'),
    ({'saturated_mask': np.array([0, 1, 0])}, 'report 1: .* summary_flags'),
    ({'open_mask': np.array([-1, 0, 0])}, 'report 0: open_mask -1 is not in 0..255'),
    ({'report_divider': np.array([4, 0, 4])}, 'report 1: report_divider 0 is not in 1..20'),
    ({'report_divider': np.array([4, 4])}, r'report_divider must be integers of shape \(n,\)'),
    ({'flags': np.array([0x80, 0, 0]), 'heat_exchanger_c': np.array([20.0, 0.0, 0.0])},
     'report 0: THERMOCOUPLE_FAULT requires heat_exchanger_c = NaN'),
    ({'heat_exchanger_c': np.array([0.0, math.inf, 0.0])},
     'report 1: heat_exchanger_c must be finite, got inf'),
    ({'heat_exchanger_c': np.array([0.0, 0.0, 400.0])},
     'report 2: heat_exchanger_c 400 is outside'),
    ({'seebeck_v': np.zeros((3, 7))}, r'seebeck_v must have shape \(3, 8\)'),
    ({'seebeck_v': np.full((3, 8), 1.7)}, 'report 0: Seebeck0 1.7 is outside'),
    ({'current_a': np.full((3, 8), -0.01)}, 'report 0: Current0 -0.01 is outside'),
    ({'current_a': np.full((3, 8), 1e308)}, 'report 0: Current0 1e\\+308 is outside'),
    ({'duty': np.array([[0.0] * 8, [0.0] * 3 + [math.nan] + [0.0] * 4, [0.0] * 8])},
     'report 1: AppliedDuty3 must be finite, got nan'),
    ({'duty': np.full((3, 8), 'x')}, 'duty must be numbers'),
])
def test_encode_reports_validates_the_arrays_and_names_the_report_and_signal(
        changes: dict[str, object], reason: str) -> None:
    with pytest.raises(ProtocolError, match=reason):
        CODECS[Profile.CLASSIC].encode_reports(_batch(**changes))


def test_report_batch_from_reports_checks_what_encode_report_checks_first() -> None:
    report = _report(1, 2)
    with pytest.raises(ProtocolError, match='status of axis 1 counter 2 in the report of'):
        ReportBatch.from_reports([report._replace(counter=3)])
    with pytest.raises(ProtocolError, match='counter must be an integer'):
        ReportBatch.from_reports([report._replace(counter=2.0, status=report.status._replace(
            counter=2.0))])
    with pytest.raises(ProtocolError, match='seebeck_v must have 8 entries'):
        ReportBatch.from_reports([report._replace(seebeck_v=(0.0,) * 7)])


def test_encode_report_rejects_huge_values_with_protocol_error() -> None:
    report = _report(1, 2)
    with pytest.raises(ProtocolError, match='Current0 1e\\+308 is outside'):
        CODECS[Profile.CLASSIC].encode_report(report._replace(current_a=(1e308,) * 8))


@HYPOTHESIS
@given(st.lists(reports(), max_size=12))
def test_a_report_batch_round_trips_through_board_reports(values: list[BoardReport]) -> None:
    assert same(tuple(ReportBatch.from_reports(values).to_reports()), tuple(values))


def test_an_empty_batch_encodes_to_no_frames_and_has_size_0() -> None:
    empty = ReportBatch.from_reports([])
    assert empty.size == 0 and empty.seebeck_v.shape == (0, 8)
    for codec in CODECS.values():
        assert codec.encode_reports(empty) == []


def _valid_corpus(profile: Profile, rng: random.Random, count: int) -> list[Message]:
    """Valid frames of ``profile``: reports with faults and sentinels, commands, heartbeats."""
    codec = CODECS[profile]
    out: list[Message] = []
    for _ in range(count):
        axis, counter = rng.randrange(12), rng.randrange(16)
        saturated = rng.choice((0, 0, rng.randrange(256)))
        flags = summary_flags(rng.randrange(256) & 0x78, saturated, 0, rng.choice((0, 4)))
        status = BoardStatus(axis, counter, flags, saturated, 0, flags >> 1 & 1 and 4,
                             rng.choice((math.nan, rng.randrange(-3000, 9000) * TEMP_STEP)),
                             rng.randrange(1, 21))
        report = BoardReport(
            axis, counter, status,
            tuple(rng.choice((math.nan, rng.randrange(-16383, 16384) * SEEBECK_STEP))
                  for _ in range(8)),
            tuple(rng.choice((math.nan, rng.randrange(4095) * CURRENT_STEP)) for _ in range(8)),
            tuple(rng.randrange(-127, 128) * DUTY_STEP for _ in range(8)))
        out += codec.encode_report(report)
        out.append(codec.encode_duty_command(axis, [rng.uniform(-1, 1) for _ in range(8)],
                                             counter=rng.randrange(256)))
        out.append(codec.encode_board_control(axis, rng.random() < 0.5, rng.random() < 0.5,
                                              rng.randrange(21)))
        out.append(codec.encode_heartbeat(rng.randrange(256), rng.random() < 0.5))
    return out


def _random_frames(profile: Profile, count: int, seed: int) -> Iterator[Message]:
    """Random frames: bit-flipped valid frames (FD: half with the CRC recomputed), ids of the
    protocol (both profiles, boards beyond the configured ones) with random bytes, random 11-
    and 29-bit ids, wrong DLCs, wrong FD flags, remote and error frames."""
    rng = random.Random(seed)
    corpus = _valid_corpus(profile, rng, 300)
    known = [(m.frame_id, m.length, m.is_fd) for m in DB.messages]
    known += [(0x200 + 0x10 * a + k, 8, False) for a in (12, 13, 31) for k in range(6)]
    fd_lengths = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
    for _ in range(count):
        kind = rng.random()
        extended = False
        if kind < 0.4:
            base = rng.choice(corpus)
            frame_id, is_fd, data = base.arbitration_id, base.is_fd, bytearray(base.data)
            for _flip in range(rng.choice((0, 1, 1, 2, 3))):
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
            if is_fd and rng.random() < 0.5:
                data = bytearray(_recrc(frame_id, data))
        else:
            frame_id, length, is_fd = rng.choice(known)
            if kind > 0.75:
                frame_id = rng.randrange(0x800)
            if kind > 0.9:
                frame_id, extended = rng.randrange(1 << 29), True
            if rng.random() < 0.2:
                length = rng.choice(fd_lengths) if is_fd else rng.randrange(9)
            data = bytearray(rng.randbytes(length))
            if is_fd and length >= 2 and rng.random() < 0.5:
                data = bytearray(_recrc(frame_id & 0x7FF, data))
        if rng.random() < 0.05:
            is_fd = not is_fd
        dlc = len(data) if rng.random() > 0.02 else rng.randrange(9)
        yield Message(arbitration_id=frame_id, is_extended_id=extended, data=data, dlc=dlc,
                      is_fd=is_fd, bitrate_switch=is_fd, is_remote_frame=rng.random() < 0.02,
                      is_error_frame=rng.random() < 0.01, check=False)


@pytest.mark.parametrize('profile', list(Profile))
def test_random_frames_raise_only_protocol_error_and_every_accepted_one_re_encodes_exactly(
        profile: Profile, capsys: pytest.CaptureFixture[str]) -> None:
    codec = CODECS[profile]
    accepted: dict[str, int] = {}
    for msg in _random_frames(profile, 100_000, seed=3 + (profile is Profile.FD)):
        try:
            value = codec.decode(msg)
        except ProtocolError:
            continue
        again = codec.encode(value)
        assert (again.arbitration_id, again.is_fd, bytes(again.data)) == (
            msg.arbitration_id, msg.is_fd, bytes(msg.data))
        assert not msg.is_extended_id and not msg.is_remote_frame and not msg.is_error_frame
        kind = type(value).__name__
        accepted[kind] = accepted.get(kind, 0) + 1
    with capsys.disabled():
        print(f'\n{profile.value}: {sum(accepted.values())} of 100000 random frames '
              f'accepted: {accepted}')
    # The test is only meaningful if the generator reaches the deep checks.
    assert sum(accepted.values()) > 1000


# -- report assembly -----------------------------------------------------------------------

def _report(axis: int, counter: int, base: int = 0) -> BoardReport:
    """A report whose values are on the raw grid (they survive encoding exactly)."""
    status = BoardStatus(axis, counter, BoardFlag.NONE, 0, 0, 0, math.nan, 4)
    return BoardReport(axis, counter, status,
                       tuple((100 * base + i) * SEEBECK_STEP for i in range(8)),
                       (250 * CURRENT_STEP,) * 8, (DUTY_STEP,) * 8)


def _parts(report: BoardReport) -> list[protocol.ReportFrame]:
    codec = CODECS[Profile.CLASSIC]
    return [codec.decode(m) for m in codec.encode_report(report)]   # type: ignore[misc]


def _feed_all(assembler: ReportAssembler, frames: list[protocol.ReportFrame],
              dt_s: float = 0.0005) -> list[BoardReport]:
    out = []
    for i, frame in enumerate(frames):
        result = assembler.feed(frame, i * dt_s)
        if result is not None:
            out.append(result)
    return out


@HYPOTHESIS
@given(st.permutations(range(6)))
def test_the_six_frames_assemble_in_any_order(order: list[int]) -> None:
    report = _report(2, 5)
    parts = _parts(report)
    assembler = ReportAssembler()
    assert [same(r, report) for r in _feed_all(assembler, [parts[i] for i in order])] == [True]
    assert assembler.counts().completed[2] == 1


def test_a_lost_frame_abandons_its_report_and_the_next_report_completes() -> None:
    first, second = _parts(_report(0, 3)), _parts(_report(0, 4, 1))
    assembler = ReportAssembler()
    out = _feed_all(assembler, first[:2] + first[3:] + second)
    assert len(out) == 1 and same(out[0], _report(0, 4, 1))
    counts = assembler.counts()
    assert (counts.completed[0], counts.abandoned[0], counts.gaps[0]) == (1, 1, 0)


def test_duplicated_frames_are_counted_and_do_not_produce_a_second_report() -> None:
    parts = _parts(_report(1, 0))
    assembler = ReportAssembler()
    out = _feed_all(assembler, [parts[0], parts[0], *parts[1:], parts[5], parts[2]])
    assert len(out) == 1 and same(out[0], _report(1, 0))
    assert assembler.counts().duplicates[1] == 3


def test_a_frame_delayed_by_one_report_still_completes_its_report_in_order() -> None:
    first, second = _parts(_report(4, 15)), _parts(_report(4, 0, 2))
    assembler = ReportAssembler()
    # The last frame of report 15 arrives after half of report 0 (counter wrap included).
    out = _feed_all(assembler, first[:5] + second[:3] + first[5:] + second[3:])
    assert [r.counter for r in out] == [15, 0]
    assert same(out[0], _report(4, 15)) and same(out[1], _report(4, 0, 2))
    counts = assembler.counts()
    assert (counts.completed[4], counts.abandoned[4], counts.stale[4]) == (2, 0, 0)


def test_a_frame_delayed_by_more_than_one_report_is_stale_and_its_report_abandoned() -> None:
    r1, r2, r3 = (_parts(_report(0, c, c)) for c in (1, 2, 3))
    assembler = ReportAssembler()
    out = _feed_all(assembler, r1[:5] + r2 + r3 + r1[5:])
    assert [r.counter for r in out] == [2, 3]
    counts = assembler.counts()
    assert (counts.abandoned[0], counts.stale[0]) == (1, 1)


def test_a_report_completed_before_an_older_one_abandons_the_older_one() -> None:
    r1, r2 = _parts(_report(0, 1)), _parts(_report(0, 2))
    assembler = ReportAssembler()
    out = _feed_all(assembler, r1[:3] + r2 + r1[3:])
    assert [r.counter for r in out] == [2]
    counts = assembler.counts()
    assert (counts.abandoned[0], counts.stale[0]) == (1, 3)


def test_counters_wrap_and_missing_reports_count_as_gaps() -> None:
    assembler = ReportAssembler()
    counters = [13, 14, 15, 0, 1, 4, 5]            # 2 and 3 never arrive
    frames = [f for c in counters for f in _parts(_report(7, c))]
    out = _feed_all(assembler, frames)
    assert [r.counter for r in out] == counters
    counts = assembler.counts()
    assert (counts.completed[7], counts.gaps[7], counts.abandoned[7]) == (7, 2, 0)


def test_after_a_long_silence_the_counter_history_is_forgotten() -> None:
    assembler = ReportAssembler(report_period_s=0.02)
    for frame in _parts(_report(0, 9)):
        assembler.feed(frame, 0.0)
    # Counter 5 would be "older" than 9, but 1 s of silence means the board restarted.
    out = [assembler.feed(frame, 1.0) for frame in _parts(_report(0, 5))]
    assert out[-1] is not None and out[-1].counter == 5
    assert assembler.counts().stale[0] == 0


def test_boards_are_assembled_independently_when_their_frames_interleave() -> None:
    a, b = _parts(_report(0, 3)), _parts(_report(11, 8))
    assembler = ReportAssembler()
    out = _feed_all(assembler, [f for pair in zip(a, b, strict=True) for f in pair])
    assert sorted((r.axis, r.counter) for r in out) == [(0, 3), (11, 8)]


def test_fd_reports_pass_through_the_assembler_with_duplicates_and_stale_counted() -> None:
    assembler = ReportAssembler(report_period_s=0.005)
    reports = [_report(2, c) for c in (0, 1, 1, 0, 3)]
    out = [assembler.feed(r, 0.001 * i) for i, r in enumerate(reports)]
    assert [r.counter if r else None for r in out] == [0, 1, None, None, 3]
    counts = assembler.counts()
    assert (counts.completed[2], counts.duplicates[2], counts.stale[2], counts.gaps[2]) == (
        3, 1, 1, 1)


def test_the_assembler_rejects_frames_of_boards_it_does_not_have() -> None:
    with pytest.raises(ProtocolError, match='board 5'):
        ReportAssembler(axes=4).feed(_parts(_report(5, 0))[0], 0.0)
    with pytest.raises(TypeError):
        ReportAssembler().feed(HostHeartbeat(0, True), 0.0)  # type: ignore[arg-type]


@HYPOTHESIS
@given(st.integers(0, 2**32 - 1))
def test_a_lossy_duplicating_reordering_link_yields_only_true_reports_in_counter_order(
        seed: int) -> None:
    rng = random.Random(seed)
    sent = {c: _report(3, c % 16, c) for c in range(40)}
    frames = [(c, f) for c in range(40) for f in _parts(sent[c])]
    link = []
    for item in frames:
        if rng.random() < 0.05:
            continue                                  # lost
        link.append(item)
        if rng.random() < 0.05:
            link.append(item)                         # duplicated
    for i in range(len(link) - 1):                    # reordered by up to a few frames
        if rng.random() < 0.2:
            j = min(len(link) - 1, i + rng.randint(1, 4))
            link[i], link[j] = link[j], link[i]
    assembler = ReportAssembler()
    returned = []
    for i, (_c, frame) in enumerate(link):
        result = assembler.feed(frame, 0.0002 * i)
        if result is not None:
            returned.append(result)
    true_counters = []
    for r in returned:
        matches = [c for c, s in sent.items() if same(s, r)]
        assert matches, 'the assembler returned a report that was never sent'
        true_counters.append(matches[0])
    assert true_counters == sorted(true_counters) and len(set(true_counters)) == len(returned)
    counts = assembler.counts()
    assert counts.completed[3] == len(returned)


def _status(axis: int, counter: int, open_mask: int = 0, temp_c: float = math.nan
            ) -> BoardStatus:
    return BoardStatus(axis, counter, summary_flags(0, 0, open_mask, 0), 0, open_mask, 0,
                       temp_c, 4)


def test_a_report_with_lost_frames_is_flushed_partial_with_nan_where_they_are_missing() -> None:
    report = _report(0, 3, 2)._replace(status=_status(0, 3, temp_c=21.5))
    parts = _parts(report)
    assembler = ReportAssembler(report_period_s=0.02)
    kept = [parts[k] for k in (0, 1, 3, 4)]           # SEEBECK_B and DRIVE_C lost
    assert _feed_all(assembler, kept, dt_s=0.0005) == []
    assert assembler.flush(0.003, min_age_s=0.004) == []     # not old enough yet
    flushed = assembler.flush(0.005, min_age_s=0.004)
    assert len(flushed) == 1
    partial, time_s = flushed[0]
    assert time_s == pytest.approx(0.0015)                    # its last frame
    assert not partial.complete and partial.parts == 0b011011
    assert (partial.axis, partial.counter) == (0, 3) and same(partial.status, report.status)
    assert same(partial.seebeck_v, report.seebeck_v[:4] + (math.nan,) * 4)
    assert same(partial.current_a, report.current_a[:6] + (math.nan,) * 2)
    assert same(partial.duty, report.duty[:6] + (math.nan,) * 2)
    # Its late frame is stale, and the next report assembles as usual.
    assert assembler.feed(parts[2], 0.006) is None
    out = _feed_all(assembler, _parts(_report(0, 4, 3)))
    assert len(out) == 1 and out[0].complete and same(out[0], _report(0, 4, 3))
    counts = assembler.counts()
    assert (counts.completed[0], counts.partial[0], counts.abandoned[0], counts.stale[0]) == (
        1, 1, 1, 1)
    assert assembler.flush(1.0) == []


def test_without_its_status_a_partial_report_takes_the_boards_previous_one() -> None:
    first = _report(5, 9)._replace(status=_status(5, 9, open_mask=0b100, temp_c=20.25))
    second = _report(5, 10, 1)
    assembler = ReportAssembler()
    assert len(_feed_all(assembler, _parts(first))) == 1
    _feed_all(assembler, _parts(second)[1:])              # STATUS lost, the rest arrived
    [(partial, _)] = assembler.flush(1.0)
    assert partial.parts == 0b111110 and not partial.complete
    # The latched masks of the previous window, this report's counter, no temperature.
    assert partial.status.counter == 10 and partial.status.open_mask == 0b100
    assert partial.status.flags == first.status.flags and math.isnan(
        partial.status.heat_exchanger_c)
    assert same(partial.seebeck_v, second.seebeck_v) and same(partial.duty, second.duty)


def test_a_partial_report_without_any_status_to_go_with_it_is_abandoned() -> None:
    assembler = ReportAssembler()
    _feed_all(assembler, _parts(_report(2, 0))[1:5])
    assert assembler.flush(1.0) == []
    counts = assembler.counts()
    assert (counts.partial[2], counts.abandoned[2]) == (0, 1)


def test_flush_hands_over_the_boards_asked_for_in_counter_order() -> None:
    assembler = ReportAssembler()
    a3, a4 = _parts(_report(1, 3)), _parts(_report(1, 4, 1))
    b = _parts(_report(7, 12))
    for frame in a3[:5]:
        assembler.feed(frame, 0.000)
    for frame in b[:4]:
        assembler.feed(frame, 0.001)
    for frame in a4[:2]:
        assembler.feed(frame, 0.010)                       # board 1's next report begins
    only_b = assembler.flush(0.012, 0.0, boards=[i == 7 for i in range(12)])
    assert [(r.axis, r.counter) for r, _ in only_b] == [(7, 12)]
    # Of board 1, report 3 is old enough and report 4 not yet: 3 first, 4 stays in progress.
    assert [(r.axis, r.counter) for r, _ in assembler.flush(0.012, 0.005)] == [(1, 3)]
    assert assembler.feed(a3[5], 0.013) is None            # too late now: stale
    out = [assembler.feed(frame, 0.014) for frame in a4[2:]]
    assert out[-1] is not None and out[-1].counter == 4 and out[-1].complete
    assert assembler.counts().stale[1] == 1


def test_a_board_report_of_six_fields_is_complete_as_before() -> None:
    report = BoardReport(3, 7, BoardStatus(3, 7, BoardFlag.NONE, 0, 0, 0, 20.0, 1),
                         (0.0,) * 8, (0.0,) * 8, (0.0,) * 8)
    assert report.complete and report.parts == protocol.REPORT_PARTS_ALL
    fd = CODECS[Profile.FD]
    decoded = fd.decode(fd.encode_report(report)[0])
    assert isinstance(decoded, BoardReport) and decoded.complete and same(decoded, report)
    [assembled] = _feed_all(ReportAssembler(), _parts(_report(0, 1)))
    assert assembled.complete


def _numbered_report(axis: int, index: int) -> BoardReport:
    """Report ``index`` (counter index mod 16): every frame but STATUS says which it is."""
    status = BoardStatus(axis, index % 16, BoardFlag.NONE, 0, 0, 0, math.nan, 4)
    return BoardReport(axis, index % 16, status,
                       tuple((100 * index + i) * SEEBECK_STEP for i in range(8)),
                       tuple((10 * index + i) * CURRENT_STEP for i in range(8)),
                       (DUTY_STEP,) * 8)


@HYPOTHESIS
@given(st.integers(0, 2**32 - 1))
def test_with_flushes_a_lossy_link_yields_true_reports_whole_or_partial_in_order(
        seed: int) -> None:
    rng = random.Random(seed)
    sent = {c: _numbered_report(3, c) for c in range(40)}
    link = [(0.02 * c + 0.0002 * k, frame) for c in range(40)
            for k, frame in enumerate(_parts(sent[c])) if rng.random() >= 0.15]
    for i in range(len(link) - 1):                    # reordered by up to a few frames
        if rng.random() < 0.2:
            j = min(len(link) - 1, i + rng.randint(1, 4))
            link[i], link[j] = link[j], link[i]
    assembler = ReportAssembler()
    returned: list[BoardReport] = []
    time_s = 0.0
    for sent_s, frame in link:
        time_s = max(time_s, sent_s)                  # received in order, a late one late
        returned += [r for r, _ in assembler.flush(time_s, 0.004)]
        result = assembler.feed(frame, time_s)
        if result is not None:
            returned.append(result)
    returned += [r for r, _ in assembler.flush(math.inf)]
    previous = -1
    for r in returned:
        index = next(c for c in range(previous + 1, 40) if c % 16 == r.counter)
        expected = sent[index]
        for name, first, part in (('seebeck_v', 0, 1), ('seebeck_v', 4, 2),
                                  ('current_a', 0, 3), ('current_a', 3, 4),
                                  ('current_a', 6, 5), ('duty', 0, 3)):
            n = {1: 4, 2: 4, 3: 3, 4: 3, 5: 2}[part]
            got = getattr(r, name)[first:first + n]
            if r.parts >> part & 1:
                assert same(got, getattr(expected, name)[first:first + n])
            else:
                assert all(math.isnan(x) for x in got)
        assert r.complete == (r.parts == protocol.REPORT_PARTS_ALL)
        previous = index
    assert any(not r.complete for r in returned)
    counts = assembler.counts()
    assert counts.completed[3] + counts.partial[3] == len(returned)


# -- bus load ------------------------------------------------------------------------------

def test_worst_case_frame_bits_follow_the_stuffing_formulas() -> None:
    assert [classic_frame_bits(n) for n in (0, 2, 6, 8)] == [55, 75, 115, 135]
    assert fd_frame_bits(12) == (33, 101 + 25 + 4 + 17 + 6 + 1)
    assert fd_frame_bits(48) == (33, 389 + 97 + 4 + 21 + 7 + 1)
    with pytest.raises(ProtocolError):
        fd_frame_bits(9)


def test_the_default_classic_configuration_fits_the_bus_budget() -> None:
    load = bus_load()
    assert load.fraction <= 0.60
    # 12 x 50 Hz x (5 x 135 + 115) + 600 x 135 + 50 x 75 + 12 x 75 bits per second at 1 Mbit/s.
    assert_allclose(load.fraction, (600 * (5 * 135 + 115) + 600 * 135 + 50 * 75 + 12 * 75) / 1e6,
                    rtol=1e-12)
    assert {f.name for f in load.frames} == {
        'HOST_HEARTBEAT', 'BOARD_CONTROL', 'DUTY_CMD', 'STATUS', 'SEEBECK_A', 'SEEBECK_B',
        'DRIVE_A', 'DRIVE_B', 'DRIVE_C'}


def test_the_default_fd_configuration_fits_the_bus_budget() -> None:
    load = bus_load(report_rate_hz=200.0, profile=Profile.FD)
    assert load.fraction <= 0.60
    report_s = 33e-6 + 519 / 5e6
    duty_s = 33e-6 + 154 / 5e6
    assert_allclose(load.fraction, 2400 * (report_s + duty_s) + 62 * 75e-6, rtol=1e-12)


def test_classic_can_at_200_hz_does_not_fit() -> None:
    assert bus_load(report_rate_hz=200.0).fraction > 1.0


def test_the_module_prints_the_bus_load_budget(capsys: pytest.CaptureFixture[str]) -> None:
    assert protocol._main() == 0
    out = capsys.readouterr().out
    assert '56.0 %' in out and '48.6 %' in out


# -- the protocol document stays in step with the code -----------------------------------------

DOC = (REPO / 'docs' / 'protocol.md').read_text()


def test_the_documented_bus_load_tables_are_the_function_output() -> None:
    for load in (bus_load(), bus_load(report_rate_hz=200.0),
                 bus_load(report_rate_hz=200.0, profile=Profile.FD)):
        assert load.table() in DOC


def test_the_documented_test_vectors_are_what_the_codec_sends() -> None:
    classic, fd = CODECS[Profile.CLASSIC], CODECS[Profile.FD]
    duty = [0.5, -0.25, 0.9, 0, 0, 0, -1.0, 0.1]
    status = BoardStatus(3, 5, BoardFlag.ADC_SATURATED, 0x04, 0, 0, math.nan, 4)
    report = BoardReport(3, 5, status, (0.4321, 0.0123, math.nan, -0.0050, 0.3, 0.3, 0.3, 0.3),
                         (2.5, 0.0, 1.234, 0, 0, 0, 0, math.nan),
                         (0.5, 0.0, 0.9, 0, 0, 0, -1.0, 0.1))
    messages = [classic.encode_heartbeat(7, True), classic.encode_duty_command(3, duty),
                fd.encode_duty_command(3, duty, counter=42),
                classic.encode_board_control(3, True, False, 4),
                *classic.encode_report(report), *fd.encode_report(report)]
    for msg in messages:
        fd_mark = ' FD' if msg.is_fd else ''
        row = f'`0x{msg.arbitration_id:03x}`{fd_mark} | `{msg.data.hex(" ").upper()}` |'
        assert row in DOC, row
