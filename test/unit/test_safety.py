"""The safety gate: no input drives a TED past its limits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from ted_array_driver.core.errors import ConfigError
from ted_array_driver.core.protocol import BOARD_MAX_DUTY, MIN_CURRENT_PULSE_S
from ted_array_driver.core.safety import (
    MIN_DRIVEN_DUTY,
    SafetyLimits,
    guard_temperatures,
    implausible,
    limit_duty,
)

SHAPE = (3, 4)
LIMITS = SafetyLimits(max_temp_c=110.0, heat_duty_limit=0.7, cool_duty_limit=0.6)
ONES = np.ones(SHAPE, bool)
AXES_OK = np.ones(SHAPE[0], bool)

any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=500, deadline=None)
@given(duty=hnp.arrays(np.float64, SHAPE, elements=any_float),
       dyn=hnp.arrays(np.float64, SHAPE, elements=any_float),
       stat=hnp.arrays(np.float64, SHAPE, elements=any_float),
       usable=hnp.arrays(np.bool_, SHAPE), axis_ok=hnp.arrays(np.bool_, (SHAPE[0],)),
       enabled=st.booleans())
def test_no_input_produces_heating_at_or_above_the_limit_or_beyond_the_duty_limits(
        duty, dyn, stat, usable, axis_ok, enabled) -> None:
    out, _ = limit_duty(duty, (dyn, stat), usable, axis_ok, enabled, LIMITS)
    assert np.isfinite(out).all()
    assert (out <= LIMITS.heat_duty_limit).all() and (out >= -LIMITS.cool_duty_limit).all()
    hot = ~np.isfinite(dyn) | ~np.isfinite(stat) | (dyn >= 110.0) | (stat >= 110.0)
    assert not (out[hot] > 0).any()
    assert not out[~usable].any() and not out[~axis_ok].any()
    if not enabled:
        assert not out.any()
    # Every pulse sent is one the boards can measure: zero, or >= MIN_CURRENT_PULSE_S.
    assert not ((out != 0) & (np.abs(out) < MIN_DRIVEN_DUTY - 1e-12)).any()


def test_heating_is_refused_at_the_limit_but_cooling_is_allowed() -> None:
    dyn = np.full(SHAPE, 100.0)
    dyn[0, 0] = 110.0
    out, refused = limit_duty(np.full(SHAPE, 0.5), (dyn, dyn), ONES, AXES_OK, True, LIMITS)
    assert out[0, 0] == 0.0 and refused[0, 0] and out[1, 1] == 0.5
    out, _ = limit_duty(np.full(SHAPE, -0.5), (dyn, dyn), ONES, AXES_OK, True, LIMITS)
    assert out[0, 0] == -0.5


def test_the_hottest_of_the_estimates_decides() -> None:
    dyn, stat = np.full(SHAPE, 100.0), np.full(SHAPE, 100.0)
    stat[2, 3] = 111.0
    out, _ = limit_duty(np.full(SHAPE, 0.3), (dyn, stat), ONES, AXES_OK, True, LIMITS)
    assert out[2, 3] == 0.0 and out[0, 0] == 0.3


def test_the_estimate_s_uncertainty_widens_the_limits_and_nan_sigma_does_not_block() -> None:
    estimate, face = np.full(SHAPE, 108.0), np.full(SHAPE, 100.0)
    sigma = np.full(SHAPE, 0.5)
    sigma[1, 1] = 1.5                          # 108 + 2 x 1.5 = 111: no more heating
    none = np.full(SHAPE, np.nan)
    temps = guard_temperatures('dynamic', estimate, face, sigma, none, estimate)
    out, refused = limit_duty(np.full(SHAPE, 0.3), temps, ONES, AXES_OK, True, LIMITS)
    assert refused[1, 1] and out[1, 1] == 0.0 and out[0, 0] == 0.3
    # The cooling limit with the estimate minus 2 sigma: 6 - 2 x 0.6 < 5 degC.
    cold = np.full(SHAPE, 6.0)
    temps = guard_temperatures('dynamic', cold, cold, np.full(SHAPE, 0.6), none, cold)
    out, _ = limit_duty(np.full(SHAPE, -0.3), temps, ONES, AXES_OK, True, LIMITS)
    assert np.all(out == 0.0)
    # Without an uncertainty (arx) the estimate alone; the static guard where it is known.
    static = np.full(SHAPE, 100.0)
    static[0, 1] = np.nan
    temps = guard_temperatures('static', estimate, face, none, static, static)
    out, _ = limit_duty(np.full(SHAPE, 0.3), temps, ONES, AXES_OK, True, LIMITS)
    assert np.all(out == 0.3)
    assert len(guard_temperatures('reference', estimate, face, none, static, face)) == 4


def test_a_stale_axis_and_an_unusable_segment_get_zero() -> None:
    t = np.full(SHAPE, 50.0)
    usable = ONES.copy()
    usable[0, 1] = False
    axis_ok = np.array([True, False, True])
    out, _ = limit_duty(np.full(SHAPE, 0.3), (t,), usable, axis_ok, True, LIMITS)
    assert out[0, 1] == 0.0 and not out[1].any() and out[2, 0] == 0.3


def test_implausible_temperatures_are_flagged() -> None:
    assert implausible(np.array([-40.0, 25.0, 170.0, np.nan])).tolist() == [
        True, False, True, False]


@pytest.mark.parametrize('kwargs', [dict(max_temp_c=200.0), dict(min_temp_c=120.0),
                                    dict(heat_duty_limit=BOARD_MAX_DUTY + 0.01),
                                    dict(max_temp_c=float('nan'))])
def test_invalid_limits_are_rejected(kwargs) -> None:
    with pytest.raises(ConfigError):
        SafetyLimits(**kwargs)


def test_the_smallest_duty_sent_is_a_pulse_the_boards_can_sample() -> None:
    assert MIN_DRIVEN_DUTY * 5e-3 >= MIN_CURRENT_PULSE_S      # 5 ms PWM period
    assert round(MIN_DRIVEN_DUTY * 127) == 2                  # 1/127 would be 39 us
    duty = np.array([[0.004, -0.004, 0.009, -0.009], [0.0157, 0.5, -0.013, 0.0],
                     [0.0, 0.0, 0.0, 0.0]])
    out, _ = limit_duty(duty, (np.full(SHAPE, 50.0),), ONES, AXES_OK, True, LIMITS)
    np.testing.assert_allclose(out[0], [0.0, 0.0, MIN_DRIVEN_DUTY, -MIN_DRIVEN_DUTY])
    np.testing.assert_allclose(out[1], [MIN_DRIVEN_DUTY, 0.5, -MIN_DRIVEN_DUTY, 0.0])
    tiny = SafetyLimits(heat_duty_limit=0.01, cool_duty_limit=0.01)
    out, _ = limit_duty(duty, (np.full(SHAPE, 50.0),), ONES, AXES_OK, True, tiny)
    assert not out.any()        # rounding up would pass the duty limit: zero instead
