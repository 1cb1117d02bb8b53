"""The bus listener's analysis (test/system/bus_timing.py) measures what it says it does."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from support import REPO

sys.path.insert(0, str(REPO / 'test' / 'system'))

from bus_timing import (  # noqa: E402
    BusRecord,
    cycle_latencies_s,
    duty_commands_per_window,
    host_silence_max_s,
)

from ted_array_driver.core.protocol import DUTY_CMD_ID, HEARTBEAT_ID, REPORT_ID  # noqa: E402

PERIOD_S = 0.02


def record(frames: list[tuple[float, int, int]]) -> BusRecord:
    frames.sort()
    t, ids, first = (np.array(x) for x in zip(*frames, strict=True))
    return BusRecord(t.astype(float), ids.astype(np.int32), first.astype(np.uint8),
                     np.zeros(len(frames), bool))


def bus(cycles: int, command_delay_s: float, axes: int = 2) -> list[tuple[float, int, int]]:
    """Boards reporting board after board (6 frames each), commands after each cycle."""
    frames = []
    for k in range(cycles):
        t = k * PERIOD_S
        for a in range(axes):
            for part in range(6):
                frames.append((t + 1e-4 * (6 * a + part), REPORT_ID + 0x10 * a + part, k % 16))
        end = t + 1e-4 * (6 * axes - 1)
        frames += [(end + command_delay_s + 1e-5 * a, DUTY_CMD_ID + a, 0) for a in range(axes)]
        frames.append((t + 0.015, HEARTBEAT_ID, k % 256))
    return frames


def test_a_cycle_latency_runs_from_its_last_report_frame_to_the_first_command() -> None:
    latency, skipped = cycle_latencies_s(record(bus(20, 0.001)))
    assert skipped <= 1      # the last cycle's command may be cut off
    np.testing.assert_allclose(latency, 0.001, atol=1e-9)


def test_commands_sent_when_the_next_cycle_begins_show_as_the_long_latency_they_are() -> None:
    frames = [f for f in bus(20, 0.001) if not DUTY_CMD_ID <= f[1] < DUTY_CMD_ID + 2]
    for k in range(1, 20):        # the commands of cycle k-1 leave after cycle k's first frame
        frames += [(k * PERIOD_S + 5e-4, DUTY_CMD_ID + a, 0) for a in range(2)]
    latency, _ = cycle_latencies_s(record(frames))
    assert np.all(latency > 0.015)


def test_two_commands_in_one_report_window_are_counted() -> None:
    frames = bus(10, 0.001)
    frames.append((5 * PERIOD_S + 0.004, DUTY_CMD_ID + 1, 0))
    counts = duty_commands_per_window(record(frames), 2)
    assert counts.max() == 2 and np.count_nonzero(counts == 2) == 1


# Host frames: the commands 1.2 ms after a cycle's last report frame, the heartbeat 15 ms
# after its first: the host is silent for 12.9 ms at most, for 107 ms across the hole.
@pytest.mark.parametrize('window, expected_s', [((0.0, 1.0), 0.1071), ((0.35, 1.0), 0.0129)])
def test_host_silence_is_the_longest_gap_between_host_frames_inside_the_window(
        window: tuple[float, float], expected_s: float) -> None:
    frames = bus(50, 0.001)
    frames = [f for f in frames if not (0.2 < f[0] < 0.3 and f[1] < REPORT_ID)]
    gap = host_silence_max_s(record(frames), [window])
    assert gap == pytest.approx(expected_s, abs=1e-4)
