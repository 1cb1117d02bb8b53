"""The saturated P(I) temperature controller."""

from __future__ import annotations

import numpy as np
import pytest

from ted_array_driver.core.control import ControlParams, TemperatureController
from ted_array_driver.core.errors import ConfigError

SHAPE = (2, 3)


def test_proportional_law_is_gain_times_error_saturated_at_separate_limits() -> None:
    ctl = TemperatureController(SHAPE, ControlParams(kp_per_c=0.1, heat_duty_limit=0.8,
                                                     cool_duty_limit=0.5))
    setpoint = np.full(SHAPE, 80.0)
    temp = np.array([[79.0, 70.0, 60.0], [81.0, 90.0, 100.0]])
    duty = ctl.update(setpoint, temp, np.ones(SHAPE, bool), 0.02)
    np.testing.assert_allclose(duty, [[0.1, 0.8, 0.8], [-0.1, -0.5, -0.5]], atol=1e-12)


def test_inactive_and_nan_segments_get_zero_duty() -> None:
    ctl = TemperatureController(SHAPE, ControlParams(kp_per_c=0.1))
    temp = np.full(SHAPE, 50.0)
    temp[0, 1] = np.nan
    active = np.ones(SHAPE, bool)
    active[1, 2] = False
    duty = ctl.update(np.full(SHAPE, 60.0), temp, active, 0.02)
    assert duty[0, 1] == 0.0 and duty[1, 2] == 0.0 and duty[0, 0] > 0.0


def test_integral_action_removes_the_steady_state_error_of_a_first_order_plant() -> None:
    # Plant: T' = (T_amb - T)/tau + gain*duty; with P only, the error stays finite.
    def final_error(ki: float) -> float:
        ctl = TemperatureController((1, 1), ControlParams(kp_per_c=0.05, ki_per_c_s=ki))
        temp, dt = np.array([[25.0]]), 0.02
        for _ in range(int(60 / dt)):
            duty = ctl.update(np.array([[80.0]]), temp, np.ones((1, 1), bool), dt)
            temp = temp + dt * ((25.0 - temp) / 3.0 + 40.0 * duty)
        return float(80.0 - temp[0, 0])

    assert final_error(0.0) > 5.0
    assert abs(final_error(0.02)) < 0.1


def test_integrator_does_not_wind_up_while_saturated() -> None:
    ctl = TemperatureController((1, 1), ControlParams(kp_per_c=0.05, ki_per_c_s=0.05,
                                                      heat_duty_limit=0.85))
    for _ in range(5000):     # 100 s far below the setpoint: output saturated all along
        ctl.update(np.array([[90.0]]), np.array([[30.0]]), np.ones((1, 1), bool), 0.02)
    assert ctl.integral[0, 0] <= 0.85
    # Once at the setpoint the output must come off saturation at once.
    duty = ctl.update(np.array([[90.0]]), np.array([[95.0]]), np.ones((1, 1), bool), 0.02)
    assert duty[0, 0] < 0.85


@pytest.mark.parametrize('kwargs', [dict(kp_per_c=-1.0), dict(ki_per_c_s=float('nan')),
                                    dict(heat_duty_limit=0.95), dict(cool_duty_limit=-0.1)])
def test_invalid_gains_and_limits_are_rejected(kwargs) -> None:
    with pytest.raises(ConfigError):
        ControlParams(**kwargs)
