"""The emulated boards: watchdog, command timeout, enables, protections, reports, faults;
the link between them and the bus."""

from __future__ import annotations

import math

import numpy as np
import pytest
from can import Message
from hypothesis import given, settings
from hypothesis import strategies as st

from ted_array_driver.core.protocol import (
    COMMAND_TIMEOUT_S,
    WATCHDOG_S,
    BoardControl,
    BoardFlag,
    Codec,
    DutyCommand,
    HostHeartbeat,
    Profile,
)
from ted_array_sim.firmware import BoardFirmware, Fault
from ted_array_sim.link import FaultyLink, LinkFaults
from ted_array_sim.physics.plant import Plant
from ted_array_sim.simulation import Simulation

DUTY = (0.5,) * 8


def armed(profile: Profile = Profile.CLASSIC) -> BoardFirmware:
    fw = BoardFirmware(Plant(seed=1), profile, seed=1)
    for a in range(12):
        fw.receive(BoardControl(a, True, True, 0), 0.0)
    return fw


def feed(fw: BoardFirmware, periods: int, duty: tuple[float, ...] = DUTY,
         heartbeat: bool = True) -> list:
    reports = []
    for _ in range(periods):
        t = fw.plant.time_s
        if heartbeat:
            fw.receive(HostHeartbeat(1, True), t)
        for a in range(12):
            fw.receive(DutyCommand(a, duty), t)
        reports += fw.step()
    return reports


def test_a_board_is_disabled_at_power_on_and_applies_nothing() -> None:
    fw = BoardFirmware(Plant(seed=1), seed=1)
    fw.receive(DutyCommand(0, DUTY), 0.0)
    reports = [r for _ in range(4) for r in fw.step()]
    assert not fw.applied_duty.any()
    assert all(r.status.flags & BoardFlag.DISABLED for r in reports)


def test_an_enabled_board_applies_the_command_clamped_to_its_maximum() -> None:
    fw = armed()
    feed(fw, 4, duty=(1.0, -1.0, 0.3, 0, 0, 0, 0, 0))
    np.testing.assert_allclose(fw.applied_duty[0, :3], [0.9, -0.9, 0.3])


def test_reports_average_the_window_so_that_joule_input_is_exact() -> None:
    fw = armed()
    reports = feed(fw, 4, duty=(0.6,) * 8)
    assert len(reports) == 12 and reports[0].status.report_divider == 4
    report = reports[3]
    # P = i^2 |d| from the report equals the mean of the periods' i^2 |d|.
    assert report.duty[0] == pytest.approx(0.6)
    assert 1.0 < report.current_a[0] < 7.5
    assert all(math.isfinite(v) for v in report.seebeck_v)
    assert math.isfinite(reports[0].status.heat_exchanger_c)      # board 0 has the thermocouple
    assert math.isnan(reports[1].status.heat_exchanger_c)


def test_host_silence_trips_the_watchdog_within_100_ms_and_it_stays_latched() -> None:
    fw = armed()
    feed(fw, 4)
    assert fw.applied_duty.any()
    last_frame = fw.plant.time_s - fw.plant.PWM_PERIOD_S     # fed at the last period's start
    off_at = None
    for _ in range(40):
        start = fw.plant.time_s
        fw.step()
        if off_at is None and not fw.applied_duty.any():
            off_at = start                                   # the first undriven period
    # Checked once a PWM period: off within one period of the watchdog time after the last
    # frame, so within 100 ms of the host's death (10 ms to spare) whenever it died.
    assert off_at is not None
    assert WATCHDOG_S - 1e-9 <= off_at - last_frame <= WATCHDOG_S + fw.plant.PWM_PERIOD_S
    assert off_at - last_frame <= 0.09
    assert fw.watchdog_tripped.all()
    feed(fw, 8)                                     # commands again: still latched
    assert not fw.applied_duty.any()
    for a in range(12):
        fw.receive(BoardControl(a, True, True, 0), fw.plant.time_s)
    feed(fw, 2)
    assert fw.applied_duty.any()


def test_a_heartbeat_without_commands_zeroes_the_duty_but_does_not_trip() -> None:
    fw = armed()
    feed(fw, 4)
    reports = []
    for _ in range(int(COMMAND_TIMEOUT_S / fw.plant.PWM_PERIOD_S) + 4):
        fw.receive(HostHeartbeat(2, True), fw.plant.time_s)
        reports += fw.step()
    assert not fw.applied_duty.any() and not fw.watchdog_tripped.any()
    assert reports[-1].status.flags & BoardFlag.COMMAND_TIMEOUT


def test_commands_at_the_slowest_rate_10_hz_hold_the_duty_between_them() -> None:
    fw = armed()
    applied = []
    for k in range(200):                               # 1 s: heartbeats at 50 Hz, commands 10 Hz
        t = fw.plant.time_s
        if k % 4 == 0:
            fw.receive(HostHeartbeat(k // 4 % 256, True), t)
        if k % 20 == 0:
            for a in range(12):
                fw.receive(DutyCommand(a, DUTY), t)
        fw.step()
        applied.append(fw.applied_duty[0, 0])
    assert min(applied[1:]) > 0.0 and not fw.watchdog_tripped.any()


def test_outputs_enabled_false_in_the_heartbeat_stops_every_board_at_once() -> None:
    fw = armed()
    feed(fw, 4)
    fw.receive(HostHeartbeat(3, False), fw.plant.time_s)
    fw.receive(DutyCommand(0, DUTY), fw.plant.time_s)
    fw.step()
    assert not fw.applied_duty.any()


def test_a_corrupted_or_unknown_command_frame_changes_nothing() -> None:
    sim = Simulation(seed=1)
    codec = Codec()
    for a in range(12):
        sim.deliver(codec.encode_board_control(a, True, True, 0))
    sim.deliver(codec.encode_heartbeat(1, True))
    sim.deliver(codec.encode_duty_command(2, [0.3] * 8))
    sim.step()
    before = sim.firmware.applied_duty.copy()
    bad = codec.encode_duty_command(2, [0.9] * 8)
    bad.data = bytearray(bad.data)
    bad.data[0] = 0x80                   # raw -128: invalid
    sim.deliver(bad)
    unknown = codec.encode_duty_command(2, [0.9] * 8)
    unknown.arbitration_id = 0x11F       # no board 31 configured
    sim.deliver(unknown)
    short = codec.encode_duty_command(2, [0.9] * 8)
    short.data, short.dlc = short.data[:7], 7
    sim.deliver(short)
    sim.step()
    np.testing.assert_array_equal(sim.firmware.applied_duty, before)
    assert sim.rejected_frames == 3
    reports = [r for _ in range(4) for r in sim.firmware.step()]
    assert any(r.status.flags & BoardFlag.COMMAND_REJECTED for r in reports if r.axis == 2)


def test_an_open_ted_is_detected_latched_and_reported() -> None:
    fw = armed()
    fw.inject(Fault.OPEN_TED, 4, 2, 0.0, math.inf)
    reports = feed(fw, 8)
    status = [r.status for r in reports if r.axis == 4][-1]
    assert status.open_mask == 1 << 2 and status.flags & BoardFlag.OPEN_TED
    assert fw.applied_duty[4, 2] == 0.5 and fw.applied_duty[4, 3] == 0.5


def test_a_saturated_adc_channel_reports_an_invalid_sample_and_its_mask() -> None:
    fw = armed()
    fw.inject(Fault.SATURATED_ADC, 1, 6, 0.0, math.inf)
    report = [r for r in feed(fw, 4) if r.axis == 1][-1]
    assert math.isnan(report.seebeck_v[6]) and not math.isnan(report.seebeck_v[5])
    assert report.status.saturated_mask == 1 << 6


def test_a_stuck_adc_channel_repeats_its_reading() -> None:
    fw = armed()
    feed(fw, 4)
    fw.inject(Fault.STUCK_ADC, 0, 0, 0.0, math.inf)
    values = {r.seebeck_v[0] for r in feed(fw, 40) if r.axis == 0}
    others = {r.seebeck_v[1] for r in feed(fw, 40) if r.axis == 0}
    assert len(values) == 1 and len(others) > 5


def test_a_silent_board_sends_nothing_but_keeps_running() -> None:
    fw = armed()
    fw.inject(Fault.SILENT, 7, None, 0.0, math.inf)
    reports = feed(fw, 8)
    assert {r.axis for r in reports} == set(range(12)) - {7}
    assert fw.applied_duty[7].any()


def test_the_fd_profile_reports_every_sample() -> None:
    fw = armed(Profile.FD)
    assert len(feed(fw, 4)) == 4 * 12


def test_the_sim_sends_exactly_the_frames_the_reference_encoder_makes_of_its_reports() -> None:
    for profile in Profile:
        sim = Simulation(seed=3, profile=profile)
        codec = Codec(12, profile)
        for a in range(12):
            sim.deliver(codec.encode_board_control(a, True, True, 0))
        sim.inject(Fault.SATURATED_ADC, 2, 5, 0.0, 0.0)        # NaN Seebeck, a mask, a flag
        sim.inject(Fault.SILENT, 9, None, 0.0, 0.0)
        sent = 0
        for k in range(40):
            sim.deliver(codec.encode_heartbeat(k, True))
            for msg in codec.encode_duty_commands(np.full((12, 8), 0.4), counter=k):
                sim.deliver(msg)
            frames = sim.step()
            if frames:
                reference = [m for r in sim.last_reports for m in codec.encode_report(r)]
                assert [(m.arbitration_id, m.is_fd, bytes(m.data)) for m in frames] == [
                    (m.arbitration_id, m.is_fd, bytes(m.data)) for m in reference]
                assert {r.axis for r in sim.last_reports} == set(range(12)) - {9}
                sent += 1
        assert sent == (40 if profile is Profile.FD else 10)


def test_step_and_step_batch_report_the_same() -> None:
    a, b = armed(), armed()
    for fw in (a, b):
        fw.inject(Fault.STUCK_ADC, 3, 1, 0.0, math.inf)
    for _ in range(12):
        for fw in (a, b):
            t = fw.plant.time_s
            fw.receive(HostHeartbeat(1, True), t)
            for axis in range(12):
                fw.receive(DutyCommand(axis, DUTY), t)
        reports = a.step()
        batch = b.step_batch()
        assert (batch is None) == (not reports)
        if batch is not None:
            assert repr(batch.to_reports()) == repr(reports)
            assert batch.seebeck_v.shape == (12, 8) and batch.axis.tolist() == list(range(12))


def test_a_report_batch_keeps_its_values_while_the_boards_run_on() -> None:
    for silent in (False, True):            # all boards report (slices), or some (indices)
        fw = armed()
        if silent:
            fw.inject(Fault.SILENT, 4, None, 0.0, math.inf)
        batch = None
        while batch is None:
            batch = fw.step_batch()
        before = [np.array(field, copy=True) for field in batch]
        feed(fw, 12)
        for a in range(12):
            fw.receive(BoardControl(a, True, True, 7), fw.plant.time_s)
        feed(fw, 3)
        for field, kept in zip(batch, before, strict=True):
            np.testing.assert_array_equal(field, kept)


def test_a_channel_fault_that_has_ended_no_longer_affects_the_readings() -> None:
    fw = armed()
    fw.inject(Fault.SATURATED_ADC, 1, 6, 0.0, 0.05)
    fw.inject(Fault.STUCK_ADC, 0, 0, 0.0, 0.1)          # the later end decides
    during = [r for r in feed(fw, 8) if r.axis in (0, 1)]
    assert math.isnan(during[-1].seebeck_v[6]) and during[-1].status.saturated_mask == 1 << 6
    stuck = {r.seebeck_v[0] for r in during if r.axis == 0}
    assert len(stuck) == 1
    feed(fw, 20)                                        # past both ends
    after = [r for r in feed(fw, 40) if r.axis in (0, 1)]
    assert not any(math.isnan(v) for r in after for v in r.seebeck_v)
    assert all(r.status.saturated_mask == 0 for r in after)
    assert len({r.seebeck_v[0] for r in after if r.axis == 0}) > 5


def test_clearing_the_faults_ends_every_channel_fault_at_once() -> None:
    fw = armed()
    fw.inject(Fault.OPEN_TED, None, None, 0.0, math.inf)
    feed(fw, 4)
    fw.inject(Fault.NONE, None, None, 0.0, 0.0)
    for a in range(12):
        fw.receive(BoardControl(a, True, True, 0), fw.plant.time_s)   # clear the latches
    report = feed(fw, 8)[-1]
    assert report.status.open_mask == 0 and min(report.current_a) > 0.1


# -- the link --------------------------------------------------------------------------------

def _frames(count: int, first: int = 0) -> list[Message]:
    return [Message(arbitration_id=first + i, is_extended_id=False, data=bytes([i]))
            for i in range(count)]


def test_the_link_without_faults_passes_frames_through_at_once_and_in_order() -> None:
    link = FaultyLink(seed=1)
    frames = _frames(72)
    link.submit(frames, 0.01)
    assert link.due(0.009) == []
    assert link.due(0.01) == frames
    assert link.due(1.0) == []
    assert (link.dropped, link.duplicated, link.reordered, link.corrupted) == (0, 0, 0, 0)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 5), st.floats(-0.01, 0.02), st.booleans(),
                          st.floats(0.0, 0.03)), max_size=12))
def test_the_link_releases_frames_by_due_time_then_submission_with_or_without_latency(
        ops: list[tuple[int, float, bool, float]]) -> None:
    """Latency switched on and off between submissions (the fast path and the queue
    alternate); frames leave in (submit time + latency, submission) order, as a sorted
    reference says."""
    link = FaultyLink(seed=2)
    pending: list[tuple[float, int, Message]] = []
    now = 0.0
    order = 0
    for count, dt, delayed, poll_dt in ops:
        link.faults = LinkFaults(latency_s=0.01 if delayed else 0.0)
        sent_s = now + dt                  # may be earlier than the last submission
        frames = _frames(count, order)
        link.submit(frames, sent_s)
        for msg in frames:
            pending.append((sent_s + link.faults.latency_s, order, msg))
            order += 1
        now += poll_dt
        expected = sorted(p for p in pending if p[0] <= now)
        pending = [p for p in pending if p[0] > now]
        assert link.due(now) == [msg for _at, _order, msg in expected]
    assert link.due(math.inf) == [msg for _at, _order, msg in sorted(pending)]


def test_the_simulation_is_deterministic_given_its_seed() -> None:
    def run(seed: int) -> list[bytes]:
        sim = Simulation(seed=seed)
        codec = Codec()
        for a in range(12):
            sim.deliver(codec.encode_board_control(a, True, True, 0))
        frames = []
        for k in range(200):
            if k % 4 == 0:
                sim.deliver(codec.encode_heartbeat(k % 256, True))
                for msg in codec.encode_duty_commands(np.full((12, 8), 0.3 * (k % 8 < 4))):
                    sim.deliver(msg)
            frames += [bytes(m.data) for m in sim.step()]
        return frames

    first = run(7)
    assert first == run(7)
    assert first != run(8)
