"""Many reports at once: byte for byte what the codec sends one by one (core/protocol/batch.py)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from can import Message
from hypothesis import given, settings
from hypothesis import strategies as st
from protocol_cases import (
    CODECS,
    HYPOTHESIS,
    axes,
    counters,
    currents,
    duties,
    grid_report,
    masks,
    reports,
    same,
    seebecks,
    temps,
)

from ted_array_driver.core.errors import ProtocolError
from ted_array_driver.core.protocol import (
    BoardFlag,
    BoardReport,
    BoardStatus,
    Codec,
    Profile,
    ReportBatch,
    summary_flags,
)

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
    return ReportBatch.from_reports([grid_report(a, 5, 10 * a) for a in (0, 4, 11)])._replace(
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
    report = grid_report(1, 2)
    with pytest.raises(ProtocolError, match='status of axis 1 counter 2 in the report of'):
        ReportBatch.from_reports([report._replace(counter=3)])
    with pytest.raises(ProtocolError, match='counter must be an integer'):
        ReportBatch.from_reports([report._replace(counter=2.0, status=report.status._replace(
            counter=2.0))])
    with pytest.raises(ProtocolError, match='seebeck_v must have 8 entries'):
        ReportBatch.from_reports([report._replace(seebeck_v=(0.0,) * 7)])


def test_encode_report_rejects_huge_values_with_protocol_error() -> None:
    report = grid_report(1, 2)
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


