"""Fuzzed goals and parameter changes never raise unexpectedly and never overheat a segment.

The driver core runs against the simulated hand (loopback) while hypothesis throws goals
(valid and not), setpoint overrides and run-time parameter changes at it. Whatever it
throws: only ValueError/ConfigError come back, rejected input changes nothing, and no cycle
ever commands heating for a segment whose temperature (the dynamic estimate, and the
static one when it is the feedback) is at or above the temperature limit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support import REPO

from ted_array_driver.core.calibration_file import Calibration
from ted_array_driver.core.errors import ConfigError
from ted_array_driver.core.safety import GUARD_SIGMAS
from ted_array_sim.loopback import Loopback, default_driver_config

PARAMS = Calibration.load(REPO / 'config' / 'calibration' / 'sim_seed1.yaml').params
# A low limit, so that the fuzzing reaches it within seconds of simulated time.
LIMIT_C = 70.0

goal_action = st.tuples(
    st.just('goals'),
    st.lists(st.integers(-2, 14), max_size=14),
    st.lists(st.integers(-1, 10), max_size=14))
override_action = st.tuples(
    st.just('override'),
    st.lists(st.one_of(st.just(math.nan), st.floats(-50, 200), st.just(math.inf)),
             min_size=96, max_size=96),
    st.none())
param_action = st.tuples(
    st.just('param'),
    st.sampled_from(['kp_per_c', 'ki_per_c_s', 'heat_duty_limit', 'cool_duty_limit',
                     'max_temp_c', 'hot_setpoint_c', 'cold_setpoint_c', 'standby_margin_c',
                     'feedback', 'strategy', 'phase_dwell_s', 'axes']),
    st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 200),
              st.sampled_from(['dynamic', 'static', 'reference', 'naive', 'standby', 'x'])))
actions = st.lists(st.one_of(goal_action, override_action, param_action), min_size=1,
                   max_size=12)


def apply(loop: Loopback, action: tuple) -> None:
    kind, a, b = action
    driver = loop.driver
    try:
        if kind == 'goals':
            before = driver.planner.goal.copy()
            try:
                driver.set_goals(np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64))
            except ValueError:
                np.testing.assert_array_equal(driver.planner.goal, before)
        elif kind == 'override':
            before = driver._override_c.copy()
            try:
                driver.set_override(np.asarray(a).reshape(12, 8))
            except ValueError:
                np.testing.assert_array_equal(driver._override_c, before)
        else:
            before = loop.config
            try:
                # The limit under test stays put: the fuzz may lower it, never raise it.
                value = min(b, LIMIT_C) if a == 'max_temp_c' and isinstance(b, float) else b
                loop.reconfigure(**{a: value})
            except ConfigError:
                assert loop.config is before
    except (ValueError, ConfigError) as exc:     # nothing else may escape
        raise AssertionError(f'{action} escaped with {exc!r}') from exc


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(script=actions, seed=st.integers(0, 3))
def test_fuzzed_inputs_never_heat_a_segment_at_or_above_the_limit(script, seed) -> None:
    loop = Loopback(default_driver_config(max_temp_c=LIMIT_C, hot_setpoint_c=65.0,
                                          af_c=60.0, as_c=50.0, ms_c=40.0, mf_c=30.0,
                                          cold_setpoint_c=24.0, standby_margin_c=3.0),
                    params=PARAMS, seed=1)
    loop.keep_states = False
    loop.driver.set_goals(np.arange(12), np.full(12, 8))
    violations = []

    def check(lp: Loopback, state) -> None:
        limit = lp.config.safety.max_temp_c
        # The temperatures the driver acts on: the dynamic estimate, and the feedback in use.
        feedback = (state.static_temperature_c if state.feedback == 'static'
                    else state.temperature_c)
        hot = (state.temperature_c >= limit) | (feedback >= limit)
        unknown = ~np.isfinite(state.temperature_c)
        if np.any(state.duty[hot | unknown] > 0.0):
            violations.append(state.cycle)
        assert np.all(np.abs(state.duty) <= 0.9) and np.all(np.isfinite(state.duty))

    rng = np.random.default_rng(seed)
    for action in script:
        apply(loop, action)
        loop.run(float(rng.uniform(0.1, 0.6)), check)
    assert not violations


@pytest.mark.parametrize('estimator', ['thermal', 'arx'])
def test_a_segment_driven_into_the_limit_gets_no_heating_there(estimator: str) -> None:
    loop = Loopback(default_driver_config(max_temp_c=LIMIT_C, hot_setpoint_c=65.0,
                                          af_c=60.0, as_c=50.0, ms_c=40.0, mf_c=30.0,
                                          cold_setpoint_c=24.0, standby_margin_c=3.0,
                                          kp_per_c=0.5, estimator=estimator),
                    params=PARAMS, seed=1)
    loop.keep_states = False
    override = np.full((12, 8), math.nan)
    override[4] = LIMIT_C                       # the highest setpoint the driver accepts
    loop.driver.set_override(override)
    at_limit, heated_at_limit = [], []

    hottest: list[float] = []

    def check(lp: Loopback, state) -> None:
        # What the gate judges: the hotter of the estimate plus its sigmas (none for arx)
        # and eq. 23's face (the estimate for arx): the thermal estimator's wire lags its
        # face while heating, and the face, or the sigmas, stop the heating.
        band = GUARD_SIGMAS * np.nan_to_num(state.temperature_sigma_c[4], nan=0.0)
        guard = np.fmax(state.temperature_c[4] + band, lp.driver.estimator.face_c[4])
        hottest.append(float(np.nanmax(guard)))
        hot = guard >= LIMIT_C
        at_limit.append(int(np.count_nonzero(hot)))
        heated_at_limit.append(int(np.count_nonzero(state.duty[4][hot] > 0.0)))

    loop.run(15.0, check)
    if estimator == 'arx':
        # Eq. 23 overshoots its setpoint (the limit) and meets the gate; the thermal
        # estimator's wire creeps up to it from below, and its face with it.
        assert sum(at_limit) > 0, 'the estimate never reached the limit: the test proves nothing'
    else:
        assert max(hottest) > LIMIT_C - 1.0, 'never near the limit: the test proves nothing'
    assert sum(heated_at_limit) == 0
    assert np.nanmax(loop.sim.plant.sma_temp_c[4]) < LIMIT_C + 3.0
