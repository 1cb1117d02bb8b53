"""Steady-state detection: the samples a static fit may use, per segment (seed, sec. 4).

The seed picked its steady states by hand; :func:`detect_steady_state` marks, per segment,
the samples at which the reference temperature, V_S, P, Q and T_C have stayed steady for
``min_duration_s`` (:class:`SteadyStateCriteria`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import BoolArray, CountArray, FloatArray
from ted_array_driver.core.checks import require_positive
from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.identification.recording import Recording


@dataclass(frozen=True)
class SteadyStateCriteria:
    """When a sample counts as steady state, per segment.

    A sample is steady when it is usable and, over the trailing ``min_duration_s`` (itself
    included), at most ``max_unusable_fraction`` of the segment's samples are unusable (a
    lost frame must not cost a whole window: the calibration loop at real time on a loaded
    2-core machine loses ~7% of the cycles, nearly all singly, and at 0.1 a third of its
    windows went with them) and, over the usable ones:

    * the reference temperature, V_S, P and Q each stay within a band (max - min), and
    * the reference temperature, V_S and T_C each change slowly: the difference of the means
      of the window's two halves, over the time between their centres, is below a rate.

    The rate test averages noise away (the band alone would need a band wider than the
    noise, which lets slow transients through); the band catches what the rate test misses,
    a step and its return inside one window. Defaults suit a 3 s time constant at 50 Hz
    with ~0.05 degC reference and ~0.1 mV V_S noise: after a step, a segment becomes steady
    within ~0.15 degC of its equilibrium (which :func:`identify` then corrects for). The Q
    band, 0.1 W, is worth ~0.9 degC at e_ss ~9 degC/W, like the P band's 0.1 A^2 at d_ss ~7.
    """

    min_duration_s: float = 2.0
    max_rate_c_per_s: float = 0.05
    max_band_c: float = 0.5
    max_seebeck_rate_v_per_s: float = 0.0005
    max_seebeck_band_v: float = 0.005
    max_joule_band_a2: float = 0.1
    max_heat_exchanger_rate_c_per_s: float = 0.05
    max_peltier_band_w: float = 0.1
    max_unusable_fraction: float = 0.2

    def __post_init__(self) -> None:
        require_positive(self, vars(self), error=CalibrationError,
                         label='steady-state criterion ')

    def window_samples(self, rate_hz: float) -> int:
        """Return the window length in samples at ``rate_hz`` (at least 2)."""
        return max(2, int(round(self.min_duration_s * rate_hz)))


class SteadyState(NamedTuple):
    """Steady-state samples per segment.

    Attributes:
        mask: steady samples, bool, shape (n, axes, segments).
        samples: steady samples per segment, int64, shape (axes, segments).
        windows: runs of consecutive steady samples per segment, int64, (axes, segments).

    """

    mask: BoolArray
    samples: CountArray
    windows: CountArray


def _trailing_sums(x: FloatArray, w: int) -> FloatArray:
    """Return sums over x[t - w + 1 .. t] along axis 0, for t = w - 1 .. n - 1."""
    zero = np.zeros((1, *x.shape[1:]))
    cumulative = np.concatenate([zero, np.cumsum(x, axis=0)])
    return np.asarray(cumulative[w:] - cumulative[:-w], dtype=np.float64)


def _trailing_span(x: FloatArray, w: int) -> FloatArray:
    """Return max - min over x[t - w + 1 .. t] along axis 0, for t = w - 1 .. n - 1.

    Doubling windows: O(n log w). NaNs are ignored; a window of NaNs only gives NaN.
    """
    high, low, k = x, x, 1
    with np.errstate(invalid='ignore'):
        while 2 * k <= w:
            high, low = np.fmax(high[:-k], high[k:]), np.fmin(low[:-k], low[k:])
            k *= 2
        if k < w:   # two overlapping windows of length k cover w
            high = np.fmax(high[:-(w - k)], high[w - k:])
            low = np.fmin(low[:-(w - k)], low[w - k:])
    return np.asarray(high - low, dtype=np.float64)


def _trailing_rate(x: FloatArray, usable: npt.NDArray[np.bool_], w: int,
                   period_s: float) -> FloatArray:
    """Return the half-window-means slope over x[t - w + 1 .. t], per s.

    The means are over the usable samples of each half; NaN where a half has none.
    """
    h = w // 2
    zero = np.zeros((1, *x.shape[1:]))
    sums = np.concatenate([zero, np.cumsum(np.where(usable, x, 0.0), axis=0)])
    counts = np.concatenate([zero, np.cumsum(usable, axis=0, dtype=np.float64)])
    t1 = np.arange(w - 1, x.shape[0]) + 1   # exclusive end of each window in `sums`
    with np.errstate(invalid='ignore', divide='ignore'):
        first = (sums[t1 - w + h] - sums[t1 - w]) / (counts[t1 - w + h] - counts[t1 - w])
        second = (sums[t1] - sums[t1 - h]) / (counts[t1] - counts[t1 - h])
    return np.asarray((second - first) / (0.5 * w * period_s), dtype=np.float64)


def detect_steady_state(recording: Recording,
                        criteria: SteadyStateCriteria = SteadyStateCriteria()) -> SteadyState:
    """Mark the steady-state samples of every segment (see :class:`SteadyStateCriteria`)."""
    n = recording.n_samples
    w = criteria.window_samples(recording.rate_hz)
    mask = np.zeros((n, *recording.shape), dtype=np.bool_)
    if n >= w:
        usable = recording.usable
        unusable_count = _trailing_sums((~usable).astype(np.float64), w)
        steady = (unusable_count <= criteria.max_unusable_fraction * w) & usable[w - 1:]
        dt = recording.period_s
        for values, band, rate in (
                (recording.reference_c, criteria.max_band_c, criteria.max_rate_c_per_s),
                (recording.seebeck_v, criteria.max_seebeck_band_v,
                 criteria.max_seebeck_rate_v_per_s),
                (recording.joule_a2, criteria.max_joule_band_a2, None),
                (recording.peltier_w, criteria.max_peltier_band_w, None)):
            masked = np.where(usable, values, np.nan)
            steady &= _trailing_span(masked, w) <= band
            if rate is not None:
                steady &= np.abs(_trailing_rate(values, usable, w, dt)) <= rate
        hx = recording.heat_exchanger_c
        hx_rate = np.abs(_trailing_rate(hx, np.isfinite(hx), w, dt))
        steady &= (hx_rate <= criteria.max_heat_exchanger_rate_c_per_s)[:, None, None]
        mask[w - 1:] = steady
    # A window starts at a steady sample with none in the window before it: noise making
    # the test flicker at the end of a transient does not multiply the windows.
    cumulative = np.concatenate([np.zeros((1, *recording.shape)),
                                 np.cumsum(mask, axis=0, dtype=np.float64)])
    before = cumulative[1:-1] - cumulative[np.maximum(np.arange(1, n) - w, 0)]
    starts = mask.copy()
    starts[1:] &= before < 0.5
    return SteadyState(mask, mask.sum(axis=0, dtype=np.int64),
                       starts.sum(axis=0, dtype=np.int64))
