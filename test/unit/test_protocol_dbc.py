"""The DBC and docs/protocol.md: generated from the table, and the codec agrees with both."""

from __future__ import annotations

import importlib.util
import math
import pathlib

import pytest
from can import Message
from hypothesis import given
from hypothesis import strategies as st
from protocol_cases import (
    CLASSIC_VALUES,
    CODECS,
    DB,
    DBC_PATH,
    FD_VALUES,
    HYPOTHESIS,
    REPO,
    cantools_encode,
    crc16_ccitt_false,
    dbc_view,
    raw_of,
    same,
)

from ted_array_driver.core import protocol
from ted_array_driver.core.protocol import (
    BOARD_MAX_DUTY,
    COMMAND_TIMEOUT_S,
    OVERCURRENT_TRIP_A,
    WATCHDOG_S,
    BoardFlag,
    BoardReport,
    BoardStatus,
    Profile,
    bus_load,
)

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
    spec.loader.exec_module(module)
    return module


def test_the_committed_dbc_equals_the_generator_output() -> None:
    assert DBC_PATH.read_text() == _load_generator().render()


def test_the_generator_check_fails_on_a_stale_dbc(tmp_path: pathlib.Path) -> None:
    gen = _load_generator()
    stale = tmp_path / 'ted_array.dbc'
    stale.write_text(DBC_PATH.read_text().replace('7.5 A', '8 A'))
    assert gen.main(['--check', '-o', str(stale)]) == 1
    assert gen.main(['--check', '-o', str(DBC_PATH)]) == 0


def test_the_dbc_comments_state_the_protocol_limits() -> None:
    def comment(message: str, signal: str | None = None) -> str:
        m = DB.get_message_by_name(message)
        return str(m.comment if signal is None else m.get_signal_by_name(signal).comment)

    watchdog = f'{round(1e3 * WATCHDOG_S)} ms'
    assert watchdog in comment('HOST_HEARTBEAT')
    assert f'No valid host frame for {watchdog}' in comment('STATUS_0', 'WatchdogTripped')
    assert (f'No DUTY_CMD for {round(1e3 * COMMAND_TIMEOUT_S)} ms'
            in comment('STATUS_0', 'CommandTimeout'))
    assert f'({OVERCURRENT_TRIP_A:g} A)' in comment('REPORT_FD_5', 'OverCurrent')
    assert f'maximum ({BOARD_MAX_DUTY:.2f})' in comment('DUTY_CMD_3', 'Duty0')
    assert f'maximum {BOARD_MAX_DUTY:.2f}' in comment('DRIVE_C_11', 'AppliedDuty7')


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
        # VFrameFormat 14 = StandardCAN_FD; classic frames have the default, StandardCAN.
        frame_format = message.dbc.attributes.get('VFrameFormat')
        assert (frame_format.value if frame_format else 0) == (14 if message.is_fd else 0)
        brs = message.dbc.attributes.get('CANFD_BRS')
        assert (brs.value if brs else 0) == (1 if message.is_fd else 0)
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

