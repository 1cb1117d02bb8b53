"""Window means of board reports at the estimation rate (seed, sec. 2.1: 200 Hz -> 50 Hz).

P is the window mean of i^2 |duty| (eq. 4/6) and Q the window mean of i duty V_S, never
computed from the mean current, duty and V_S. Arrays shape ``(axes, segments_per_axis)``;
recorded sequences put time first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import BoolArray, CountArray, FloatArray
from ted_array_driver.core.geometry import DEFAULT_SHAPE, ArrayShape
from ted_array_driver.core.readonly import ReadOnly


@dataclass(frozen=True, eq=False)
class Decimated:
    """Window means of board reports; arrays shape (axes, segments) or (m, axes, segments).

    Attributes:
        seebeck_v: mean V_S over the window's usable samples, V; NaN where not ``valid``.
        joule_a2: P = mean(i^2 |duty|) over the same samples, A^2 (not i_mean^2 |duty_mean|);
            NaN where not ``valid``.
        peltier_w: Q = mean(i duty V_S) over the same samples, W (not the product of the
            means); NaN where not ``valid``.
        duty: mean signed duty over the same samples; NaN where not ``valid``.
        valid: the window had at least ``min_valid`` usable samples.
        valid_samples: number of usable samples in the window, int64.

    """

    seebeck_v: FloatArray
    joule_a2: FloatArray
    peltier_w: FloatArray
    duty: FloatArray
    valid: BoolArray
    valid_samples: CountArray


def default_min_valid(factor: int) -> int:
    """Return the default rule: a window is valid when a strict majority of it is usable.

    With 4 samples per window one lost frame still gives a valid mean of 3 (a 15 ms instead
    of 20 ms mean), two do not: the window would be as much gap as measurement.
    """
    return factor // 2 + 1


def _check_factor(factor: int, min_valid: int | None) -> int:
    if isinstance(factor, bool) or not isinstance(factor, int) or factor < 1:
        raise ValueError(f'factor must be an integer >= 1, got {factor!r}')
    minimum = default_min_valid(factor) if min_valid is None else min_valid
    if not 1 <= minimum <= factor:
        raise ValueError(f'min_valid must be in 1..{factor}, got {minimum}')
    return minimum


def _finish(sum_v: FloatArray, sum_p: FloatArray, sum_q: FloatArray, sum_d: FloatArray,
            count: CountArray, min_valid: int) -> Decimated:
    window_valid = count >= min_valid
    with np.errstate(invalid='ignore', divide='ignore'):
        scale = np.where(window_valid, 1.0 / np.maximum(count, 1), math.nan)
    return Decimated(sum_v * scale, sum_p * scale, sum_q * scale, sum_d * scale, window_valid,
                     count.copy())


def _usable(seebeck: FloatArray, current: FloatArray, duty: FloatArray,
            valid: npt.NDArray[np.bool_]) -> BoolArray:
    return np.asarray(valid & np.isfinite(seebeck) & np.isfinite(current) & np.isfinite(duty),
                      dtype=np.bool_)


def decimate(seebeck_v: npt.ArrayLike, current_a: npt.ArrayLike, duty: npt.ArrayLike,
             valid: npt.ArrayLike | None = None, factor: int = 4,
             min_valid: int | None = None) -> Decimated:
    """Average a recorded 200 Hz sequence into windows of ``factor`` samples (offline form).

    Args:
        seebeck_v: V_S, V, shape (n, axes, segments).
        current_a: RMS current over the driven time of each PWM period, A, same shape.
        duty: signed duty cycle in [-1, 1], same shape.
        valid: usable flags, same shape; None means all valid. Non-finite inputs are unusable.
        factor: samples per window; a trailing partial window is dropped.
        min_valid: usable samples a window needs; default :func:`default_min_valid`.

    Returns:
        Window means, shape (n // factor, axes, segments).

    """
    minimum = _check_factor(factor, min_valid)
    v = np.asarray(seebeck_v, dtype=np.float64)
    i = np.asarray(current_a, dtype=np.float64)
    d = np.asarray(duty, dtype=np.float64)
    ok = np.ones(v.shape, dtype=np.bool_) if valid is None else np.asarray(valid, dtype=np.bool_)
    if not (v.ndim == 3 and v.shape == i.shape == d.shape == ok.shape):
        raise ValueError('seebeck_v, current_a, duty and valid need one shape (n, axes, '
                         f'segments), got {v.shape}, {i.shape}, {d.shape}, {ok.shape}')
    m = v.shape[0] // factor
    windows = (m, factor, *v.shape[1:])
    v, i, d, ok = (x[:m * factor].reshape(windows) for x in (v, i, d, ok))
    ok = _usable(v, i, d, ok)
    sum_v = np.where(ok, v, 0.0).sum(axis=1)
    sum_p = np.where(ok, i * i * np.abs(d), 0.0).sum(axis=1)
    sum_q = np.where(ok, i * d * v, 0.0).sum(axis=1)
    sum_d = np.where(ok, d, 0.0).sum(axis=1)
    return _finish(sum_v, sum_p, sum_q, sum_d, ok.sum(axis=1, dtype=np.int64), minimum)


class Decimator:
    """Average every ``factor`` board reports into one estimation-rate window (online form).

    With CAN FD the boards report every 200 Hz sample and the host decimates with factor 4;
    with classic CAN the boards average 4 samples themselves and factor is 1. P is the window
    mean of i^2 |duty| (eq. 4/6) and Q the window mean of i duty V_S, never computed from the
    mean current, duty and V_S.
    """

    def __init__(self, factor: int, shape: ArrayShape = DEFAULT_SHAPE,
                 min_valid: int | None = None) -> None:
        """Create an empty window; see :func:`default_min_valid` for the validity rule."""
        self._min_valid = _check_factor(factor, min_valid)
        self._factor = factor
        self._shape = shape.shape
        self._sum_v = shape.full(0.0)
        self._sum_p = shape.full(0.0)
        self._sum_q = shape.full(0.0)
        self._sum_d = shape.full(0.0)
        self._joule = shape.full(0.0)
        self._peltier = shape.full(0.0)
        self._count = np.zeros(shape.shape, dtype=np.int64)
        self._pending = 0

    factor = ReadOnly[int]('_factor', 'Reports per window.')
    min_valid = ReadOnly[int]('_min_valid', 'Usable reports a window needs to be valid.')
    pending = ReadOnly[int]('_pending', 'Reports accumulated in the current window.')

    def reset(self) -> None:
        """Drop the partial window."""
        for array in (self._sum_v, self._sum_p, self._sum_q, self._sum_d, self._count):
            array.fill(0)
        self._pending = 0

    def push(self, seebeck_v: FloatArray, current_a: FloatArray, duty: FloatArray,
             valid: BoolArray | None = None) -> Decimated | None:
        """Add one report; return the window means when it completes a window, else None.

        Args:
            seebeck_v: V_S, V, shape (axes, segments).
            current_a: RMS current over the driven time, A, shape (axes, segments).
            duty: signed duty cycle, shape (axes, segments).
            valid: usable flags, shape (axes, segments); None means all valid.

        """
        v = np.asarray(seebeck_v, dtype=np.float64)
        i = np.asarray(current_a, dtype=np.float64)
        d = np.asarray(duty, dtype=np.float64)
        mask = np.ones(self._shape, dtype=np.bool_) if valid is None else np.asarray(valid)
        if not (v.shape == i.shape == d.shape == mask.shape == self._shape):
            raise ValueError(f'every input must have shape {self._shape}')
        ok = _usable(v, i, d, mask)
        np.add(self._sum_v, v, out=self._sum_v, where=ok)
        np.multiply(i, i, out=self._joule)
        self._joule *= np.abs(d)
        np.add(self._sum_p, self._joule, out=self._sum_p, where=ok)
        np.multiply(i, d, out=self._peltier)
        self._peltier *= v
        np.add(self._sum_q, self._peltier, out=self._sum_q, where=ok)
        np.add(self._sum_d, d, out=self._sum_d, where=ok)
        self._count += ok
        self._pending += 1
        if self._pending < self._factor:
            return None
        window = _finish(self._sum_v, self._sum_p, self._sum_q, self._sum_d, self._count,
                         self._min_valid)
        self.reset()
        return window
