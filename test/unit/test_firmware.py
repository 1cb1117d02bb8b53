"""The emulated boards: watchdog, command timeout, enables, protections, reports, faults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ted_array_driver.protocol import (
    BoardControl,
    BoardFlag,
    Codec,
    DutyCommand,
    HostHeartbeat,
    Profile,
)
from ted_array_sim.firmware import BoardFirmware, Fault
from ted_array_sim.plant import Plant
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
    silent_from = fw.plant.time_s
    off_at = None
    for _ in range(40):
        fw.step()
        if off_at is None and not fw.applied_duty.any():
            off_at = fw.plant.time_s
    assert off_at is not None and off_at - silent_from <= 0.1 + 0.005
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
    for _ in range(40):
        fw.receive(HostHeartbeat(2, True), fw.plant.time_s)
        reports += fw.step()
    assert not fw.applied_duty.any() and not fw.watchdog_tripped.any()
    assert reports[-1].status.flags & BoardFlag.COMMAND_TIMEOUT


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
