"""require_range / require_positive: one check and one wording for the parameter classes."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from ted_array_driver.core.checks import require_positive, require_range
from ted_array_driver.core.control import ControlParams
from ted_array_driver.core.errors import CalibrationError, ConfigError
from ted_array_driver.core.identification.steady import SteadyStateCriteria
from ted_array_sim.link import LinkFaults
from ted_array_sim.physics.params import PlantParams


@dataclass(frozen=True)
class _Params:
    rate_hz: float = 1.0
    share: float = 0.5


@pytest.mark.parametrize('value', [math.nan, math.inf, True, '1.0', None])
def test_anything_but_a_finite_real_number_is_refused(value: object) -> None:
    with pytest.raises(ConfigError, match='rate_hz must be a finite number'):
        require_range(_Params(rate_hz=value), ('rate_hz',))  # type: ignore[arg-type]


@pytest.mark.parametrize('share, ok', [(0.0, True), (1.0, True), (-0.01, False), (1.01, False)])
def test_the_bounds_are_inclusive(share: float, ok: bool) -> None:
    params = _Params(share=share)
    if ok:
        require_range(params, ('share',), 0.0, 1.0)
    else:
        with pytest.raises(ConfigError, match=rf'share must be in 0..1, got {share}'):
            require_range(params, ('share',), 0.0, 1.0)


def test_positive_excludes_zero_and_the_caller_chooses_the_error_and_label() -> None:
    require_positive(_Params(rate_hz=1e-9), ('rate_hz',))
    with pytest.raises(CalibrationError, match=r'^P.rate_hz must be > 0, got 0.0$'):
        require_positive(_Params(rate_hz=0.0), ('rate_hz',), error=CalibrationError, label='P.')


@pytest.mark.parametrize('make, error, match', [
    (lambda: PlantParams(ted_fill_factor=1.2), ConfigError,
     'ted_fill_factor must be > 0 and <= 1'),
    (lambda: PlantParams(supply_v=-1.0), ConfigError, 'supply_v must be >= 0'),
    (lambda: PlantParams(gap_m=0.0), ConfigError, 'gap_m must be > 0'),
    (lambda: PlantParams(water_temp_c=math.nan), ConfigError, 'water_temp_c must be a finite'),
    (lambda: LinkFaults(drop=1.5), ValueError, 'drop must be in 0..1'),
    (lambda: LinkFaults(latency_s=-0.1), ValueError, 'latency_s must be >= 0'),
    (lambda: ControlParams(heat_duty_limit=0.95), ConfigError, 'heat_duty_limit must be in 0..'),
    (lambda: SteadyStateCriteria(max_band_c=0.0), CalibrationError,
     'steady-state criterion max_band_c must be > 0'),
])
def test_the_parameter_classes_refuse_a_value_out_of_their_range(make, error, match) -> None:
    with pytest.raises(error, match=match):
        make()
