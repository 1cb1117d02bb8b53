"""The input of every fit: time-aligned calibration data at the estimation rate."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import BoolArray, FloatArray
from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.geometry import ArrayShape


def _fail(message: str) -> CalibrationError:
    return CalibrationError(message)


@dataclass(frozen=True, eq=False)
class Recording:
    """Time-aligned calibration data at the estimation rate.

    Attributes:
        time_s: sample times, s, shape (n,), uniformly spaced.
        reference_c: reference SMA temperature (thermocouple on the wire), degC, shape
            (n, axes, segments).
        heat_exchanger_c: T_C, degC, shape (n,).
        joule_a2: P = mean(i^2 |duty|), A^2, shape (n, axes, segments).
        peltier_w: Q = mean(i duty V_S), W, shape (n, axes, segments); keyword-only and
            required (pass zeros only for a fit with ``peltier_term=False``).
        seebeck_v: V_S, V, shape (n, axes, segments).
        valid: usable flags, bool, shape (n, axes, segments); None means all valid.
        rate_tolerance: allowed relative deviation of a time step from the median step.

    ``usable`` (derived) is ``valid`` and every input finite; ``rate_hz`` (derived) is the
    inverse of the median time step, to 9 significant digits. Construction raises
    CalibrationError on wrong shapes or times.
    """

    time_s: FloatArray
    reference_c: FloatArray
    heat_exchanger_c: FloatArray
    joule_a2: FloatArray
    seebeck_v: FloatArray
    # Keyword-only: a positional call written for the earlier fields cannot bind V_S to it.
    peltier_w: FloatArray = field(kw_only=True)
    valid: BoolArray | None = None
    rate_tolerance: float = 0.01
    usable: BoolArray = field(init=False, repr=False)
    rate_hz: float = field(init=False)

    def __post_init__(self) -> None:
        time_s = np.asarray(self.time_s, dtype=np.float64)
        if time_s.ndim != 1 or time_s.shape[0] < 2:
            raise _fail(f'time_s must have shape (n,) with n >= 2, got {time_s.shape}')
        if not np.all(np.isfinite(time_s)):
            raise _fail('time_s contains NaN or infinite values')
        steps = np.diff(time_s)
        if np.any(steps <= 0.0):
            raise _fail('time_s must be strictly increasing')
        period_s = float(np.median(steps))
        worst = float(np.max(np.abs(steps - period_s))) / period_s
        if worst > self.rate_tolerance:
            raise _fail(f'time_s is not uniformly sampled: a step deviates {worst:.1%} from '
                        f'the median {period_s:.6g} s (resample onto a uniform grid first)')
        n = time_s.shape[0]
        hx = np.asarray(self.heat_exchanger_c, dtype=np.float64)
        if hx.shape != (n,):
            raise _fail(f'heat_exchanger_c must have shape ({n},), got {hx.shape}')
        arrays = {}
        for name in ('reference_c', 'joule_a2', 'peltier_w', 'seebeck_v'):
            array = np.asarray(getattr(self, name), dtype=np.float64)
            if array.ndim != 3 or array.shape[0] != n:
                raise _fail(f'{name} must have shape ({n}, axes, segments), got {array.shape}')
            arrays[name] = array
        shape = arrays['reference_c'].shape
        if any(array.shape != shape for array in arrays.values()):
            raise _fail('reference_c, joule_a2, peltier_w and seebeck_v differ in shape: '
                        + ', '.join(f'{k} {v.shape}' for k, v in arrays.items()))
        try:
            ArrayShape(shape[1], shape[2])
        except ValueError as exc:
            raise _fail(f'recording: {exc}') from exc
        given = np.ones(shape, dtype=np.bool_) if self.valid is None else np.asarray(self.valid)
        if given.shape != shape:
            raise _fail(f'valid must have shape {shape}, got {given.shape}')
        valid = given.astype(np.bool_)
        usable = (valid & np.isfinite(arrays['reference_c']) & np.isfinite(arrays['joule_a2'])
                  & np.isfinite(arrays['peltier_w']) & np.isfinite(arrays['seebeck_v'])
                  & np.isfinite(hx)[:, None, None])
        stored: list[tuple[str, npt.NDArray[np.generic]]] = [
            ('time_s', time_s), ('heat_exchanger_c', hx), ('valid', valid), ('usable', usable),
            *arrays.items()]
        for name, item in stored:
            item.flags.writeable = False
            object.__setattr__(self, name, item)
        # 9 significant digits: float time stamps carry rounding noise (50.00000000001 Hz)
        object.__setattr__(self, 'rate_hz', float(f'{1.0 / period_s:.9g}'))

    @property
    def n_samples(self) -> int:
        """Number of samples n."""
        return int(self.time_s.shape[0])

    @property
    def shape(self) -> tuple[int, int]:
        """Per-segment shape (axes, segments)."""
        return (int(self.reference_c.shape[1]), int(self.reference_c.shape[2]))

    @property
    def period_s(self) -> float:
        """Sample period, s."""
        return 1.0 / self.rate_hz
