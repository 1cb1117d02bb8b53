"""Report assembly from classic frames: order, loss, duplicates, partial reports."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given
from hypothesis import strategies as st
from protocol_cases import (
    CODECS,
    CURRENT_STEP,
    DUTY_STEP,
    HYPOTHESIS,
    SEEBECK_STEP,
    grid_report,
    same,
)

from ted_array_driver.core import protocol
from ted_array_driver.core.errors import ProtocolError
from ted_array_driver.core.protocol import (
    BoardFlag,
    BoardReport,
    BoardStatus,
    HostHeartbeat,
    Profile,
    ReportAssembler,
    summary_flags,
)

# -- report assembly -----------------------------------------------------------------------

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
    report = grid_report(2, 5)
    parts = _parts(report)
    assembler = ReportAssembler()
    assert [same(r, report) for r in _feed_all(assembler, [parts[i] for i in order])] == [True]
    assert assembler.counts().completed[2] == 1


def test_a_lost_frame_abandons_its_report_and_the_next_report_completes() -> None:
    first, second = _parts(grid_report(0, 3)), _parts(grid_report(0, 4, 1))
    assembler = ReportAssembler()
    out = _feed_all(assembler, first[:2] + first[3:] + second)
    assert len(out) == 1 and same(out[0], grid_report(0, 4, 1))
    counts = assembler.counts()
    assert (counts.completed[0], counts.abandoned[0], counts.gaps[0]) == (1, 1, 0)


def test_duplicated_frames_are_counted_and_do_not_produce_a_second_report() -> None:
    parts = _parts(grid_report(1, 0))
    assembler = ReportAssembler()
    out = _feed_all(assembler, [parts[0], parts[0], *parts[1:], parts[5], parts[2]])
    assert len(out) == 1 and same(out[0], grid_report(1, 0))
    assert assembler.counts().duplicates[1] == 3


def test_a_frame_delayed_by_one_report_still_completes_its_report_in_order() -> None:
    first, second = _parts(grid_report(4, 15)), _parts(grid_report(4, 0, 2))
    assembler = ReportAssembler()
    # The last frame of report 15 arrives after half of report 0 (counter wrap included).
    out = _feed_all(assembler, first[:5] + second[:3] + first[5:] + second[3:])
    assert [r.counter for r in out] == [15, 0]
    assert same(out[0], grid_report(4, 15)) and same(out[1], grid_report(4, 0, 2))
    counts = assembler.counts()
    assert (counts.completed[4], counts.abandoned[4], counts.stale[4]) == (2, 0, 0)


def test_a_frame_delayed_by_more_than_one_report_is_stale_and_its_report_abandoned() -> None:
    r1, r2, r3 = (_parts(grid_report(0, c, c)) for c in (1, 2, 3))
    assembler = ReportAssembler()
    out = _feed_all(assembler, r1[:5] + r2 + r3 + r1[5:])
    assert [r.counter for r in out] == [2, 3]
    counts = assembler.counts()
    assert (counts.abandoned[0], counts.stale[0]) == (1, 1)


def test_a_report_completed_before_an_older_one_abandons_the_older_one() -> None:
    r1, r2 = _parts(grid_report(0, 1)), _parts(grid_report(0, 2))
    assembler = ReportAssembler()
    out = _feed_all(assembler, r1[:3] + r2 + r1[3:])
    assert [r.counter for r in out] == [2]
    counts = assembler.counts()
    assert (counts.abandoned[0], counts.stale[0]) == (1, 3)


def test_counters_wrap_and_missing_reports_count_as_gaps() -> None:
    assembler = ReportAssembler()
    counters = [13, 14, 15, 0, 1, 4, 5]            # 2 and 3 never arrive
    frames = [f for c in counters for f in _parts(grid_report(7, c))]
    out = _feed_all(assembler, frames)
    assert [r.counter for r in out] == counters
    counts = assembler.counts()
    assert (counts.completed[7], counts.gaps[7], counts.abandoned[7]) == (7, 2, 0)


def test_after_a_long_silence_the_counter_history_is_forgotten() -> None:
    assembler = ReportAssembler(report_period_s=0.02)
    for frame in _parts(grid_report(0, 9)):
        assembler.feed(frame, 0.0)
    # Counter 5 would be "older" than 9, but 1 s of silence means the board restarted.
    out = [assembler.feed(frame, 1.0) for frame in _parts(grid_report(0, 5))]
    assert out[-1] is not None and out[-1].counter == 5
    assert assembler.counts().stale[0] == 0


def test_boards_are_assembled_independently_when_their_frames_interleave() -> None:
    a, b = _parts(grid_report(0, 3)), _parts(grid_report(11, 8))
    assembler = ReportAssembler()
    out = _feed_all(assembler, [f for pair in zip(a, b, strict=True) for f in pair])
    assert sorted((r.axis, r.counter) for r in out) == [(0, 3), (11, 8)]


def test_fd_reports_pass_through_the_assembler_with_duplicates_and_stale_counted() -> None:
    assembler = ReportAssembler(report_period_s=0.005)
    reports = [grid_report(2, c) for c in (0, 1, 1, 0, 3)]
    out = [assembler.feed(r, 0.001 * i) for i, r in enumerate(reports)]
    assert [r.counter if r else None for r in out] == [0, 1, None, None, 3]
    counts = assembler.counts()
    assert (counts.completed[2], counts.duplicates[2], counts.stale[2], counts.gaps[2]) == (
        3, 1, 1, 1)


def test_the_assembler_rejects_frames_of_boards_it_does_not_have() -> None:
    with pytest.raises(ProtocolError, match='board 5'):
        ReportAssembler(axes=4).feed(_parts(grid_report(5, 0))[0], 0.0)
    with pytest.raises(TypeError):
        ReportAssembler().feed(HostHeartbeat(0, True), 0.0)  # type: ignore[arg-type]


@HYPOTHESIS
@given(st.integers(0, 2**32 - 1))
def test_a_lossy_duplicating_reordering_link_yields_only_true_reports_in_counter_order(
        seed: int) -> None:
    rng = random.Random(seed)
    sent = {c: grid_report(3, c % 16, c) for c in range(40)}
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
    report = grid_report(0, 3, 2)._replace(status=_status(0, 3, temp_c=21.5))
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
    out = _feed_all(assembler, _parts(grid_report(0, 4, 3)))
    assert len(out) == 1 and out[0].complete and same(out[0], grid_report(0, 4, 3))
    counts = assembler.counts()
    assert (counts.completed[0], counts.partial[0], counts.abandoned[0], counts.stale[0]) == (
        1, 1, 1, 1)
    assert assembler.flush(1.0) == []


def test_without_its_status_a_partial_report_takes_the_boards_previous_one() -> None:
    first = grid_report(5, 9)._replace(status=_status(5, 9, open_mask=0b100, temp_c=20.25))
    second = grid_report(5, 10, 1)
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
    _feed_all(assembler, _parts(grid_report(2, 0))[1:5])
    assert assembler.flush(1.0) == []
    counts = assembler.counts()
    assert (counts.partial[2], counts.abandoned[2]) == (0, 1)


def test_flush_hands_over_the_boards_asked_for_in_counter_order() -> None:
    assembler = ReportAssembler()
    a3, a4 = _parts(grid_report(1, 3)), _parts(grid_report(1, 4, 1))
    b = _parts(grid_report(7, 12))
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
    [assembled] = _feed_all(ReportAssembler(), _parts(grid_report(0, 1)))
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


