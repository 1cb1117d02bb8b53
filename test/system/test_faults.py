"""Faults injected into the real processes: crashes, silent boards, broken channels, lossy bus.

Each test documents the expected behaviour it holds (README, "Faults and safety").
"""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest
from hand import (
    AXES,
    LIVE_RMS_BOUND_C,
    SEGMENTS,
    SystemHand,
    estimate_error_c,
    segment_temps,
    stamp,
)
from ted_array_msgs.msg import ArrayState
from ted_array_msgs.srv import InjectFault

pytestmark = pytest.mark.system


@pytest.fixture
def hand():
    h = SystemHand()
    try:
        yield h.start()
    finally:
        h.close()


def applied_off_time(hand: SystemHand, since: float) -> float | None:
    """Receive time of the first truth after ``since`` with every applied duty zero."""
    with hand._lock:
        for t, truth in hand.seen.truths:
            if t >= since and not np.any(np.asarray(truth.applied_duty)):
                stamp = truth.header.stamp.sec + 1e-9 * truth.header.stamp.nanosec
                return stamp
    return None


def test_a_killed_driver_leaves_every_output_off_within_100_ms_and_a_restart_resumes(
        hand) -> None:
    hand.set_goals(list(range(AXES)), [4] * AXES)
    hand.wait_state(lambda s: sum(s.hot_segments) >= 20, 40.0, 'segments hot')
    assert np.any(np.asarray(hand.truths_since(time.time() - 0.5)[-1].applied_duty))
    killed_at = hand.kill(hand.driver)
    time.sleep(0.5)
    off_at = applied_off_time(hand, killed_at - 0.05)
    assert off_at is not None and off_at - killed_at <= 0.1
    flags = np.asarray(hand.truths_since(killed_at + 0.3)[-1].board_flags)
    assert np.all(flags & 0x08), 'every board reports WATCHDOG_TRIPPED'
    before_c = segment_temps(hand.truths_since(killed_at + 0.4)[-1])

    restarted_at = time.time()
    hand.start_driver()
    hand.wait_state(lambda s: s.cycle > 25 and all(
        b == ArrayState.BOARD_OK for b in s.board_status), 30.0, 'driver back',
        since=restarted_at)
    # Fresh estimates (static initialisation, seed eq. 5): no heating spike; the goals were
    # lost with the process, so every segment cools from where it was.
    later = hand.truths_since(restarted_at)
    peak_c = np.max(np.stack([segment_temps(t) for t in later]), axis=0)
    assert np.all(peak_c <= np.maximum(before_c, 75.0) + 2.0)
    assert not any(hand.last_state().goal_hot_segments)


def test_killed_boards_go_stale_and_come_back_without_restarting_the_driver(hand) -> None:
    killed_at = hand.kill(hand.sim)

    def all_stale(s: ArrayState) -> bool:
        return all(b == ArrayState.BOARD_STALE for b in s.board_status)

    state = hand.wait_state(all_stale, 5.0, 'stale')
    assert not any(state.duty)
    # When the driver said so (its stamp), not when this probe got to it on a loaded machine.
    stale_at = min(stamp(s) for s in hand.states_since(killed_at) if all_stale(s))
    assert stale_at - killed_at < 1.0
    hand.start_sim()
    hand.wait_state(lambda s: all(b == ArrayState.BOARD_OK for b in s.board_status),
                    30.0, 'boards back')
    assert hand.driver.alive()
    hand.set_goals([3], [2])
    hand.wait_state(lambda s: s.hot_segments[3] == 2, 30.0, 'control works again')


def test_a_silent_board_goes_stale_within_150_ms_and_the_others_carry_on(hand) -> None:
    hand.set_goals([5, 6], [2, 2])
    t0 = time.time()
    hand.inject(InjectFault.Request.FAULT_SILENT, axis=5, duration_s=1.5)
    state = hand.wait_state(lambda s: s.board_status[5] == ArrayState.BOARD_STALE, 2.0,
                            'board 5 stale')
    assert time.time() - t0 < 0.15 + 0.1      # + the service call and the probe's latency
    assert [b for a, b in enumerate(state.board_status) if a != 5] == [
        ArrayState.BOARD_OK] * (AXES - 1)
    assert not any(state.duty[5 * SEGMENTS:6 * SEGMENTS])
    hand.wait_state(lambda s: s.board_status[5] == ArrayState.BOARD_OK, 5.0, 'back')
    hand.wait_state(lambda s: s.hot_segments[5] == 2 and s.hot_segments[6] == 2, 30.0,
                    'both tendons reach their goals')


@pytest.mark.parametrize('fault, bit', [
    (InjectFault.Request.FAULT_SATURATED_ADC, ArrayState.SEGMENT_FAULT_SATURATED),
    (InjectFault.Request.FAULT_OPEN_TED, ArrayState.SEGMENT_FAULT_OPEN),
    (InjectFault.Request.FAULT_STUCK_ADC, ArrayState.SEGMENT_FAULT_STUCK),
])
def test_a_broken_channel_is_flagged_turned_off_and_its_goal_unreachable(hand, fault,
                                                                        bit) -> None:
    axis, seg = 2, 3
    index = axis * SEGMENTS + seg
    hand.set_goals([axis], [8])
    hand.inject(fault, axis=axis, segment=seg)
    state = hand.wait_state(lambda s: s.segment_fault[index] & bit, 10.0, 'channel flagged')
    hand.wait_state(lambda s: s.phase[index] == ArrayState.PHASE_FAULT
                    and s.duty[index] == 0.0, 5.0, 'channel off')
    # The other seven of the tendon go hot; the goal of eight is unreachable.
    state = hand.wait_state(lambda s: s.hot_segments[axis] == 7, 40.0, 'seven hot')
    assert state.goal_hot_segments[axis] == 8
    others = [i for i in range(AXES * SEGMENTS) if i // SEGMENTS != axis]
    assert not any(state.segment_fault[i] for i in others)
    assert all(b == ArrayState.BOARD_OK for b in state.board_status)


# Over a real bus between real processes: the link's faults are counted and the estimates
# stay close (hand.LIVE_RMS_BOUND_C). The documented bounds (README, "Faults and safety") are
# held in simulated time (test/unit/test_driver.py, deterministic).
@pytest.mark.parametrize('sim_params', [
    {'drop_probability': 0.01}, {'drop_probability': 0.10}, {'duplicate_probability': 0.05},
    {'reorder_probability': 0.05}, {'latency_s': 0.015}])
def test_a_lossy_link_keeps_estimates_close_and_counts_gaps(sim_params) -> None:
    hand = SystemHand(sim=sim_params, priority=True)
    try:
        hand.start()
        hand.set_goals(list(range(AXES)), [2, 4, 6, 8, 1, 3, 5, 7, 2, 4, 6, 8])
        since = time.time() + 2.0
        time.sleep(10.0)
        rms, worst = estimate_error_c(hand, since)
        print(f'{sim_params}: estimate RMS {rms:.2f} degC, max {worst:.2f} degC')
        assert rms <= LIVE_RMS_BOUND_C
        state = hand.last_state()
        assert all(b == ArrayState.BOARD_OK for b in state.board_status)
        diag = hand.diagnostic_values('board 0')
        if sim_params.get('drop_probability'):
            assert int(diag['sequence_gaps']) + int(diag['incomplete_reports']) > 0
        if sim_params.get('duplicate_probability'):
            assert int(diag['duplicate_frames']) > 0
    finally:
        hand.close()


def test_sigterm_sends_zero_commands_before_the_driver_exits(hand) -> None:
    hand.set_goals(list(range(AXES)), [8] * AXES)
    hand.wait_state(lambda s: any(s.duty), 20.0, 'duty on')
    stopped_at = time.time()
    finished = hand.driver.stop(signal.SIGTERM)
    assert finished.returncode == 0
    off_at = applied_off_time(hand, stopped_at - 0.05)
    assert off_at is not None and off_at - stopped_at < 0.1   # before any watchdog trip
    time.sleep(0.3)
    flags = np.asarray(hand.truths_since(time.time() - 0.05)[-1].board_flags)
    assert not np.any(flags & 0x08), 'the boards were stopped, not abandoned'
