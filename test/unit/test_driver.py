"""The driver core against the simulated hand, in one process (ted_array_sim.loopback)."""

from __future__ import annotations

import numpy as np
import pytest

from ted_array_driver.driver import BoardState, SegmentFault
from ted_array_driver.errors import ConfigError
from ted_array_driver.segments import Phase
from ted_array_sim.firmware import Fault
from ted_array_sim.loopback import Loopback, default_driver_config


@pytest.fixture(scope='module')
def warm() -> Loopback:
    loop = Loopback(seed=5)
    loop.run(1.0)
    return loop


def test_the_cycle_runs_at_the_estimation_rate_with_every_board_ok(warm) -> None:
    rates = [s.time_s for s in warm.states[-20:]]
    np.testing.assert_allclose(np.diff(rates), 0.02, atol=1e-9)
    last = warm.states[-1]
    assert (last.board_status == BoardState.OK).all()
    assert not last.segment_fault.any()
    assert np.isfinite(last.temperature_c).all() and np.isfinite(last.heat_exchanger_c)


def test_a_tendon_goes_hot_and_back_cold_segment_by_segment() -> None:
    loop = Loopback(seed=2)
    loop.driver.set_goals([3], [8])
    loop.run(25.0)
    state = loop.states[-1]
    assert state.hot_segments[3] == 8 and state.reached[3]
    assert (state.phase[3] == Phase.HOT).all()
    assert (state.phase[np.arange(12) != 3] == Phase.COLD).all()
    loop.driver.set_goals([3], [0])
    loop.run(25.0)
    state = loop.states[-1]
    assert state.hot_segments[3] == 0 and (state.phase[3] == Phase.COLD).all()


def test_a_silent_board_goes_stale_within_150_ms_and_recovers_by_itself() -> None:
    loop = Loopback(seed=3)
    loop.run(1.0)
    silenced_at = loop.sim.time_s
    loop.sim.inject(Fault.SILENT, 5, None, 0.0, 0.5)
    stale_at = []

    def watch(lp: Loopback, state) -> None:
        if state.board_status[5] == BoardState.STALE and not stale_at:
            stale_at.append(state.time_s)
            assert (state.board_status[np.arange(12) != 5] == BoardState.OK).all()
            assert (state.segment_fault[5] & SegmentFault.STALE).all()
            assert not state.duty[5].any()

    loop.run(1.5, watch)
    assert stale_at and stale_at[0] - silenced_at <= 0.15
    assert loop.states[-1].board_status[5] == BoardState.OK


@pytest.mark.parametrize('axes, counts, reason', [
    ([12], [1], 'axis 12 out of range'), ([0], [9], 'hot_segments 9'),
    ([0, 1], [1], 'equal lengths'), ([2, 2], [1, 1], 'twice')])
def test_invalid_goals_are_rejected_whole_and_change_nothing(warm, axes, counts, reason) -> None:
    before = warm.driver.planner.goal.copy()
    with pytest.raises(ValueError, match=reason):
        warm.driver.set_goals(axes, counts)
    np.testing.assert_array_equal(warm.driver.planner.goal, before)


def test_disabling_zeroes_every_command_at_once() -> None:
    loop = Loopback(seed=4)
    loop.driver.set_goals(list(range(12)), [8] * 12)
    loop.run(2.0)
    assert loop.states[-1].duty.any()
    for msg in loop.driver.set_enabled(False):
        loop.sim.deliver(msg)
    loop.run(0.1)
    assert not loop.states[-1].duty.any()
    assert (loop.states[-1].board_status == BoardState.DISABLED).all()
    assert not loop.sim.firmware.applied_duty.any()


def test_a_run_time_change_is_validated_as_a_whole() -> None:
    loop = Loopback(seed=4)
    with pytest.raises(ConfigError, match='cold setpoint'):
        loop.reconfigure(cold_setpoint_c=95.0)
    with pytest.raises(ConfigError, match='read-only'):
        loop.driver.set_config(default_driver_config(axes=6))
    loop.reconfigure(kp_per_c=0.05)
    assert loop.driver.controller.params.kp_per_c == 0.05
