"""The shipped parameter files: every parameter has a default, and the defaults are valid."""

from __future__ import annotations

import pytest
from support import REPO

from ted_array_driver.core.config import DRIVER_PARAMS, DriverConfig, load_parameter_file
from ted_array_driver.core.errors import ConfigError

DRIVER_YAML = REPO / 'config' / 'driver.yaml'


def test_driver_yaml_has_a_default_for_exactly_the_declared_parameters() -> None:
    defaults = load_parameter_file(DRIVER_YAML, 'ted_array_driver')
    assert set(defaults) == {spec.name for spec in DRIVER_PARAMS}


def test_the_driver_defaults_make_a_valid_configuration() -> None:
    config = DriverConfig.from_parameters(load_parameter_file(DRIVER_YAML, 'ted_array_driver'))
    assert config.axes == 12 and config.feedback == 'dynamic'
    assert config.segments.standby_hot_c < config.segments.standby_cold_c


@pytest.mark.parametrize('change, reason', [
    ({'kp_per_c': -0.1}, 'below the minimum'),
    ({'feedback': 'psychic'}, 'one of dynamic'),
    ({'cold_setpoint_c': 95.0}, 'cold setpoint'),
    ({'mf_c': 70.0}, 'Mf < Ms'),
    ({'max_temp_c': float('nan')}, 'NaN'),
    ({'estimation_rate_hz': 30.0}, 'divide the 200 Hz'),
    ({'heat_exchanger_board': 11, 'axes': 4}, 'not one of'),
])
def test_an_invalid_combination_is_rejected_with_its_reason(change, reason) -> None:
    values = load_parameter_file(DRIVER_YAML, 'ted_array_driver') | change
    with pytest.raises(ConfigError, match=reason):
        DriverConfig.from_parameters(values)
