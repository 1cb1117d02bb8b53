"""The codec: round trips, rounding, strictness, random frames (core/protocol/codec.py)."""

from __future__ import annotations

import itertools
import math
import random
from collections.abc import Iterator

import numpy as np
import pytest
from can import Message
from hypothesis import given
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from protocol_cases import (
    CLASSIC_VALUES,
    CODECS,
    CURRENT_STEP,
    DB,
    DUTY_STEP,
    FD_VALUES,
    FLAG_SIGNALS,
    HYPOTHESIS,
    SEEBECK_STEP,
    TEMP_STEP,
    cantools_encode,
    crc16_ccitt_false,
    reports,
    same,
)

from ted_array_driver.core import protocol
from ted_array_driver.core.errors import ProtocolError
from ted_array_driver.core.protocol import (
    BoardFlag,
    BoardReport,
    BoardStatus,
    Codec,
    DriveFrame,
    DutyCommand,
    Profile,
    ReportAssembler,
    SeebeckFrame,
    summary_flags,
)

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

