"""The frame-layout table (core/protocol/spec.py): what docs/protocol.md says, written once."""

from __future__ import annotations

import math

import pytest

from ted_array_driver.core.protocol import Codec, Profile, ReportPart
from ted_array_driver.core.protocol.spec import (
    CLASSIC_REPORT,
    FRAMES,
    REPORT_FD,
    FrameLayout,
    report_frame_id,
)

#: Reserved bits per frame as docs/protocol.md states them (frames not named have none).
DOCUMENTED_RESERVED = {'HOST_HEARTBEAT': 'bits 9-15', 'BOARD_CONTROL': 'bits 2-7',
                       'STATUS': 'bits 4-7', 'DRIVE_C': 'bits 44-47', 'DUTY_CMD_FD': 'byte 9'}


@pytest.mark.parametrize('layout', FRAMES, ids=lambda f: f.name)
def test_the_reserved_bits_of_each_frame_are_those_the_document_names(
        layout: FrameLayout) -> None:
    if layout is REPORT_FD:     # the reserved bits of its embedded STATUS and DRIVE_C
        assert layout.reserved_mask == 0xF0 | (0xF << (320 + 44))
    elif layout.name in DOCUMENTED_RESERVED:
        assert layout.reserved_text() == DOCUMENTED_RESERVED[layout.name]
    else:
        assert layout.reserved_mask == 0


@pytest.mark.parametrize('layout', FRAMES, ids=lambda f: f.name)
def test_every_signal_fits_its_frame_and_its_nan_raw_lies_outside_its_range(
        layout: FrameLayout) -> None:
    for signal in layout.signals:
        assert 0 <= signal.start and signal.start + signal.length <= 8 * layout.length
        width_low = -(1 << (signal.length - 1)) if signal.signed else 0
        width_high = (1 << (signal.length - 1)) - 1 if signal.signed else signal.mask
        assert width_low <= signal.low <= signal.high <= width_high, signal.name
        if signal.nan_raw is not None:
            assert not signal.low <= signal.nan_raw <= signal.high
            assert math.isnan(signal.to_physical(signal.nan_raw & signal.mask))
        assert signal.to_physical(signal.high & signal.mask) == pytest.approx(signal.maximum)


def test_a_fd_report_carries_the_classic_payloads_back_to_back_with_one_counter() -> None:
    for k, layout in enumerate(CLASSIC_REPORT):
        for signal in layout.signals:
            name = signal.name
            if k and name == 'Counter':
                name = layout.name.title().replace('_', '') + 'Counter'
            assert REPORT_FD.signal(name).start == 64 * k + signal.start
    assert REPORT_FD.signal('Crc').start == 8 * 46 and REPORT_FD.length == 48


@pytest.mark.parametrize('profile', list(Profile))
def test_the_codec_knows_exactly_the_frames_of_its_profile_under_their_dbc_names(
        profile: Profile) -> None:
    codec = Codec(3, profile)
    expected = {layout.frame_id(a): layout.dbc_name(a) for layout in FRAMES
                if profile in layout.profiles for a in range(3 if layout.per_board else 1)}
    assert codec.board_frame_ids | codec.host_frame_ids == set(expected)
    assert {i: codec.frame_name(i) for i in expected} == expected
    assert CLASSIC_REPORT[1].frame_id(2) == report_frame_id(2, ReportPart.SEEBECK_A) == 0x221
