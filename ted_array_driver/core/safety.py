"""The last gate before a duty reaches a board: limits that hold whatever came before.

Whatever the goal, the feedback mode, the controller or a parameter change asked for, the
duty that leaves the driver satisfies, per segment:

* no heating (duty > 0) where any of the temperatures the driver acts on is at or above
  ``max_temp_c``, or unknown: the estimate GUARD_SIGMAS of its uncertainty above itself,
  eq. 23's face and the feedback in use (:func:`guard_temperatures`);
* no cooling (duty < 0) where a temperature is at or below ``min_temp_c`` (condensation);
* zero where the segment is invalid (no valid estimate, channel fault), its board is stale or
  faulted, or outputs are disabled;
* heating at most ``heat_duty_limit``, cooling at most ``cool_duty_limit``, both at most the
  boards' maximum; never NaN;
* zero or at least MIN_DRIVEN_DUTY in magnitude: a shorter pulse gives the board no current
  sample (docs/protocol.md), so its Joule heat could not be measured.

Arrays have the array shape (axes, segments_per_axis); per-axis arrays shape (axes,).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import BoolArray, FloatArray
from ted_array_driver.core.errors import ConfigError
from ted_array_driver.core.geometry import SAMPLE_RATE_HZ
from ted_array_driver.core.protocol import BOARD_MAX_DUTY, DUTY_PER_RAW, MIN_CURRENT_PULSE_S

#: Estimates outside this range are physically implausible for this array (degC): they mean
#: a broken channel or a wrong calibration, and the segment is turned off.
PLAUSIBLE_RANGE_C = (-30.0, 160.0)
#: The smallest nonzero duty magnitude sent: the shortest duty step of the protocol whose
#: pulse the boards can sample (MIN_CURRENT_PULSE_S at 200 Hz: 2/127, a 79 us pulse; 1/127
#: would be 39 us). Smaller requests become 0 or this, whichever is nearer.
MIN_DRIVEN_DUTY = DUTY_PER_RAW * math.ceil(
    MIN_CURRENT_PULSE_S * SAMPLE_RATE_HZ / DUTY_PER_RAW - 1e-9)
#: The heating limit holds for the estimate plus this many of its sigmas (the cooling one
#: for the estimate minus them): on the goal run of ``bench_estimators`` the truth while
#: heating came at most 0.74 degC above the hottest of the estimate and the face, 0.35 with
#: 2 sigma (``guard_overshoot_c``, ``guard_overshoot_no_sigma_c``).
GUARD_SIGMAS = 2.0


@dataclass(frozen=True)
class SafetyLimits:
    """Limits enforced on every segment, every cycle.

    max_temp_c: no heating at or above this temperature (default 110 degC).
    min_temp_c: no cooling at or below this temperature.
    heat_duty_limit, cool_duty_limit: duty magnitude limits, at most BOARD_MAX_DUTY.
    """

    max_temp_c: float = 110.0
    min_temp_c: float = 5.0
    heat_duty_limit: float = 0.85
    cool_duty_limit: float = 0.85

    def __post_init__(self) -> None:
        values = (self.max_temp_c, self.min_temp_c, self.heat_duty_limit, self.cool_duty_limit)
        if not all(math.isfinite(v) for v in values):
            raise ConfigError('safety limits must be finite')
        lo, hi = PLAUSIBLE_RANGE_C
        if not lo < self.min_temp_c < self.max_temp_c < hi:
            raise ConfigError(f'need {lo} < min_temp_c < max_temp_c < {hi} degC, got '
                              f'{self.min_temp_c}, {self.max_temp_c}')
        for name in ('heat_duty_limit', 'cool_duty_limit'):
            if not 0.0 <= getattr(self, name) <= BOARD_MAX_DUTY:
                raise ConfigError(f'{name} must be in 0..{BOARD_MAX_DUTY}')


def guard_temperatures(feedback: str, estimate_c: FloatArray, face_c: FloatArray,
                       sigma_c: FloatArray, static_c: FloatArray,
                       feedback_c: FloatArray) -> tuple[FloatArray, ...]:
    """Return the temperatures :func:`limit_duty` judges heating and cooling on.

    The estimate GUARD_SIGMAS sigmas above and below itself (sigma NaN, as under ``arx``:
    the estimate itself), eq. 23's face (hotter than the wire while heating) and the
    feedback if another: the static estimate where it has this cycle's reading (the
    estimate in a bridged gap), or the reference. Not the static estimate in dynamic
    mode: 20-50 degC above the wire in a heating transient.
    """
    band = GUARD_SIGMAS * np.nan_to_num(sigma_c, nan=0.0)
    temps = (estimate_c + band, estimate_c - band, face_c)
    if feedback == 'static':
        return (*temps, np.where(np.isfinite(static_c), static_c, estimate_c))
    if feedback == 'reference':
        return (*temps, feedback_c)
    return temps


def implausible(temp_c: FloatArray) -> BoolArray:
    """Return where a finite temperature lies outside PLAUSIBLE_RANGE_C."""
    lo, hi = PLAUSIBLE_RANGE_C
    with np.errstate(invalid='ignore'):
        return np.isfinite(temp_c) & ((temp_c < lo) | (temp_c > hi))


def limit_duty(duty: FloatArray, temps_c: tuple[FloatArray, ...], usable: BoolArray,
               axis_ok: npt.NDArray[np.bool_], enabled: bool, limits: SafetyLimits
               ) -> tuple[FloatArray, BoolArray]:
    """Return the duty that may be sent, and where heating was refused for temperature.

    duty: (axes, segs) requested signed duty. temps_c: every temperature available for the
    segments, e.g. (dynamic, static) estimates, each (axes, segs) degC; the hottest decides
    about heating and the coldest about cooling, a NaN forbids both. usable: (axes, segs)
    segments that may be driven at all. axis_ok: (axes,) boards that are fresh and healthy.
    enabled: host outputs enabled.
    """
    out = np.nan_to_num(np.asarray(duty, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    if not enabled:
        return np.zeros_like(out), np.zeros(out.shape, dtype=bool)
    np.clip(out, -limits.cool_duty_limit, limits.heat_duty_limit, out=out)
    stacked = np.stack(temps_c)
    unknown = ~np.all(np.isfinite(stacked), axis=0)
    with np.errstate(invalid='ignore'):
        hottest = np.max(stacked, axis=0)
        coldest = np.min(stacked, axis=0)
        too_hot = unknown | (hottest >= limits.max_temp_c)
        too_cold = unknown | (coldest <= limits.min_temp_c)
    refused_heat = too_hot & (out > 0.0)
    out[refused_heat] = 0.0
    out[too_cold & (out < 0.0)] = 0.0
    out[~usable] = 0.0
    out[~np.asarray(axis_ok, dtype=bool)] = 0.0
    _no_unmeasurable_pulses(out, limits)
    return out, refused_heat


def _no_unmeasurable_pulses(duty: FloatArray, limits: SafetyLimits) -> None:
    """Round (in place) duties below MIN_DRIVEN_DUTY to 0 or to it, never beyond a limit."""
    magnitude = np.abs(duty)
    small = (magnitude > 0.0) & (magnitude < MIN_DRIVEN_DUTY)
    if not small.any():
        return
    limit = np.where(duty > 0.0, limits.heat_duty_limit, limits.cool_duty_limit)
    up = small & (magnitude >= 0.5 * MIN_DRIVEN_DUTY) & (limit >= MIN_DRIVEN_DUTY)
    duty[small & ~up] = 0.0
    duty[up] = np.sign(duty[up]) * MIN_DRIVEN_DUTY
