"""Segmented binary control: assignments, phases with hysteresis, setpoints."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ted_array_driver.core.errors import ConfigError
from ted_array_driver.core.segments import (
    RELEASE_AFTER_S,
    Phase,
    SegmentParams,
    SegmentPlanner,
    Strategy,
)

SHAPE = (2, 8)
P = SegmentParams()
ALL = np.ones(SHAPE, bool)


def planner(strategy: Strategy = Strategy.STANDBY, dwell_s: float = 0.0) -> SegmentPlanner:
    return SegmentPlanner(SHAPE, SegmentParams(strategy=strategy, dwell_s=dwell_s))


def test_adding_hot_segments_picks_the_warmest_cold_ones() -> None:
    pl = planner()
    temp = np.full(SHAPE, 30.0)
    temp[0, [2, 5, 6]] = [60.0, 64.0, 50.0]
    pl.set_goals([0], [2])
    plan = pl.update(temp, ALL)
    assert sorted(np.flatnonzero(plan.want_hot[0])) == [2, 5]
    assert not plan.want_hot[1].any()


def test_removing_hot_segments_picks_the_coolest_hot_ones_and_keeps_the_others() -> None:
    pl = planner()
    temp = np.full(SHAPE, 90.0)
    pl.set_goals([0], [4])
    pl.update(temp, ALL)
    hot = set(np.flatnonzero(pl.update(temp, ALL).want_hot[0]))
    temp[0, sorted(hot)] = [85.0, 88.0, 84.0, 86.0]
    pl.set_goals([0], [2])
    after = set(np.flatnonzero(pl.update(temp, ALL).want_hot[0]))
    assert after < hot and len(after) == 2
    coolest_two = {sorted(hot)[i] for i in (0, 2)}   # 85 and 84 degC
    assert after == hot - coolest_two


def test_already_hot_segments_stay_hot_when_the_goal_grows() -> None:
    pl = planner()
    temp = np.full(SHAPE, 30.0)
    pl.set_goals([1], [3])
    first = set(np.flatnonzero(pl.update(temp, ALL).want_hot[1]))
    temp[1, :] = 70.0     # every segment now warmer than the hot ones were
    pl.set_goals([1], [5])
    second = set(np.flatnonzero(pl.update(temp, ALL).want_hot[1]))
    assert first < second


def test_phase_tracking_uses_hysteresis_around_the_transformation() -> None:
    pl = planner()
    pl.set_goals([0], [8])
    temp = np.full(SHAPE, 30.0)
    assert (pl.update(temp, ALL).phase[0] == Phase.HEATING).all()
    temp[0] = P.hot_threshold_c + 0.1
    assert (pl.update(temp, ALL).phase[0] == Phase.HOT).all()
    temp[0] = P.ms_c + 1.0                 # cooled to standby: still austenite
    plan = pl.update(temp, ALL)
    assert (plan.phase[0] == Phase.HOT).all() and plan.hot_segments[0] == 8
    pl.set_goals([0], [0])
    plan = pl.update(temp, ALL)
    assert (plan.phase[0] == Phase.COOLING).all() and plan.hot_segments[0] == 8
    temp[0] = P.cold_threshold_c - 0.1
    plan = pl.update(temp, ALL)
    assert (plan.phase[0] == Phase.COLD).all() and plan.hot_segments[0] == 0 and plan.reached[0]


def test_a_threshold_counts_as_crossed_only_after_the_dwell_time() -> None:
    pl = planner(dwell_s=0.3)
    pl.set_goals([0], [8])
    temp = np.full(SHAPE, P.hot_threshold_c + 1.0)
    phases = [pl.update(temp, ALL, 0.1).phase[0, 0] for _ in range(4)]
    assert phases == [Phase.HEATING, Phase.HEATING, Phase.HOT, Phase.HOT]
    # Dipping below the threshold restarts the count.
    pl2 = planner(dwell_s=0.3)
    pl2.set_goals([0], [8])
    for t in (1.0, 1.0, -1.0, 1.0, 1.0):
        plan = pl2.update(np.full(SHAPE, P.hot_threshold_c + t), ALL, 0.1)
    assert plan.phase[0, 0] == Phase.HEATING


def test_a_phase_changes_once_the_estimate_is_past_its_threshold_by_k_sigma() -> None:
    # The sigmas replace the dwell where there is a sigma.
    pl = SegmentPlanner(SHAPE, SegmentParams(dwell_s=0.3, phase_sigma=2.0))
    pl.set_goals([0], [8])
    temp = np.full(SHAPE, P.hot_threshold_c + 1.0)
    sigma = np.full(SHAPE, 0.6)                # 1.0 past, 2 sigma = 1.2: not yet
    sigma[0, 3] = 0.4                          # 2 sigma = 0.8: hot
    plan = pl.update(temp, ALL, 0.02, sigma)
    assert plan.phase[0, 3] == Phase.HOT and plan.phase[0, 0] == Phase.HEATING
    nan_sigma = np.full(SHAPE, np.nan)         # no uncertainty (arx): the threshold and dwell
    phases = [pl.update(temp, ALL, 0.1, nan_sigma).phase[0, 0] for _ in range(4)]
    assert phases == [Phase.HEATING, Phase.HEATING, Phase.HOT, Phase.HOT]
    pl.set_goals([0], [0])
    temp = np.full(SHAPE, P.cold_threshold_c - 1.0)
    assert pl.update(temp, ALL, 0.02, sigma).phase[0, 0] == Phase.COOLING
    assert pl.update(temp, ALL, 0.02, sigma / 2).phase[0, 0] == Phase.COLD
    # Sigma per segment: where it is NaN (a held estimate) the dwell applies there alone.
    mixed = SegmentPlanner(SHAPE, SegmentParams(dwell_s=0.3, phase_sigma=2.0))
    mixed.set_goals([0], [8])
    some = np.full(SHAPE, 0.1)
    some[0, 5] = np.nan
    hot = np.full(SHAPE, P.hot_threshold_c + 1.0)
    plan = mixed.update(hot, ALL, 0.1, some)
    assert plan.phase[0, 0] == Phase.HOT and plan.phase[0, 5] == Phase.HEATING
    for _ in range(2):
        plan = mixed.update(hot, ALL, 0.1, some)
    assert plan.phase[0, 5] == Phase.HOT
    # phase_sigma 0 ignores sigma.
    plain = SegmentPlanner(SHAPE, SegmentParams(dwell_s=0.0, phase_sigma=0.0))
    plain.set_goals([0], [8])
    hot = np.full(SHAPE, P.hot_threshold_c + 0.1)
    assert plain.update(hot, ALL, 0.02, np.full(SHAPE, 5.0)).phase[0, 0] == Phase.HOT


def test_standby_strategy_holds_idle_segments_inside_the_hysteresis_loop() -> None:
    pl = planner()
    temp = np.full(SHAPE, 30.0)
    pl.set_goals([0], [4])
    plan = pl.update(temp, ALL)
    hot = plan.want_hot[0]
    np.testing.assert_allclose(plan.setpoint_c[0, hot], P.hot_setpoint_c)
    np.testing.assert_allclose(plan.setpoint_c[0, ~hot], P.standby_cold_c)  # already cold
    temp[0, hot] = 85.0
    plan = pl.update(temp, ALL)
    np.testing.assert_allclose(plan.setpoint_c[0, hot], P.standby_hot_c)
    assert P.ms_c < P.standby_hot_c < P.standby_cold_c < P.as_c


def test_naive_strategy_uses_fixed_order_and_full_setpoints() -> None:
    pl = planner(Strategy.NAIVE)
    temp = np.full(SHAPE, 30.0)
    temp[0, 7] = 75.0
    pl.set_goals([0], [3])
    plan = pl.update(temp, ALL)
    assert list(np.flatnonzero(plan.want_hot[0])) == [0, 1, 2]
    np.testing.assert_allclose(plan.setpoint_c[0, :3], P.hot_setpoint_c)
    np.testing.assert_allclose(plan.setpoint_c[0, 3:], P.cold_setpoint_c)


def test_a_faulted_segment_is_replaced_and_an_unreachable_goal_is_reported() -> None:
    pl = planner()
    temp = np.full(SHAPE, 30.0)
    pl.set_goals([0], [7])
    pl.update(temp, ALL)
    healthy = ALL.copy()
    healthy[0, :2] = False
    brief = pl.update(temp, healthy, 0.1)          # a short fault keeps the assignment
    assert brief.want_hot[0].sum() == 7
    plan = pl.update(temp, healthy, RELEASE_AFTER_S)
    assert plan.want_hot[0].sum() == 6 and not plan.want_hot[0, :2].any()
    assert not plan.reachable[0] and plan.reachable[1]
    assert (plan.phase[0, :2] == Phase.FAULT).all() and np.isnan(plan.setpoint_c[0, :2]).all()


@settings(max_examples=200, deadline=None)
@given(goals=st.lists(st.integers(0, 8), min_size=2, max_size=2),
       temps=st.lists(st.one_of(st.floats(-50, 200), st.just(float('nan'))),
                      min_size=16, max_size=16),
       healthy=st.lists(st.booleans(), min_size=16, max_size=16),
       strategy=st.sampled_from(list(Strategy)))
def test_the_assignment_never_exceeds_the_goal_or_uses_a_faulted_segment(
        goals, temps, healthy, strategy) -> None:
    pl = planner(strategy)
    pl.set_goals([0, 1], goals)
    ok = np.array(healthy).reshape(SHAPE)
    plan = pl.update(np.array(temps).reshape(SHAPE), ok, RELEASE_AFTER_S + 0.1)
    count = plan.want_hot.sum(axis=1)
    assert (count == np.minimum(goals, ok.sum(axis=1))).all()
    assert not (plan.want_hot & ~ok).any()


@pytest.mark.parametrize('kwargs', [
    dict(mf_c=60.0), dict(hot_setpoint_c=80.0), dict(cold_setpoint_c=40.0),
    dict(cold_setpoint_c=95.0), dict(standby_margin_c=9.0), dict(margin_c=float('nan')),
    dict(dwell_s=-0.1), dict(phase_sigma=-1.0)])
def test_inconsistent_segment_parameters_are_rejected_with_a_reason(kwargs) -> None:
    with pytest.raises(ConfigError):
        SegmentParams(**kwargs)


def test_goals_out_of_range_are_refused() -> None:
    pl = planner()
    for axes, counts in (([2], [1]), ([0], [9]), ([0, 1], [1])):
        with pytest.raises(ValueError):
            pl.set_goals(axes, counts)
    assert (pl.goal == 0).all()


def test_hold_keeps_exactly_the_hot_segments_and_sends_those_in_transit_back() -> None:
    pl = planner()
    temp = np.full(SHAPE, 30.0)
    temp[0, [1, 3]] = 90.0                      # hot already
    pl.set_goals([0, 1], [5, 1])
    pl.update(temp, ALL)
    # Three more are heating, hotter than the two idle hot ones would be at standby.
    temp[0, [1, 3]] = P.standby_hot_c
    assert list(pl.hold([0])) == [2]
    plan = pl.update(temp, ALL)
    assert sorted(np.flatnonzero(plan.want_hot[0])) == [1, 3]
    assert plan.hot_segments[0] == 2 and pl.goal[0] == 2
    assert pl.goal[1] == 1                      # an axis not held keeps its goal
    with pytest.raises(ValueError):
        pl.hold([2])
