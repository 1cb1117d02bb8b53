"""The estimate's 1-sigma uncertainty per segment: a floor, and a term for the face's motion.

Against the sim's truth the ``thermal`` estimate is off by ~0.17 degC RMS while a segment
holds its temperature and by 0.7-1.0 degC in the second after its current reverses: what
is left of the error lives in the transients, where eq. 23's face and the wire's lag are
least exact. The variance is modelled that way::

    sigma^2 = floor_c^2 + (rate_gain_s * r)^2
    r: |d face / dt|, low-passed over RATE_TIME_CONSTANT_S (K/s)

``floor_c`` is the steady error (eq. 5's residual, the V_S noise through the model and the
reference's own); ``rate_gain_s`` the error per K/s of recent face motion. Both are
fitted per segment from the calibration's residuals against its reference
(:mod:`ted_array_driver.core.identification.uncertainty_fit`), as a variance model
(heteroscedastic, Gaussian likelihood), not from a filter's own covariance: the wire is
not observed, so a Kalman filter's covariance would only restate its assumed noises.

Fitted in-sample (the calibration's own residuals), on the goal-cycling runs of
``bench_estimators`` (other trajectories, three plants) it covers 66-69% of the errors at
1 sigma and 90-93% at 2 (a Gaussian: 68% and 95%); in the second after a current reversal
58-67% and 97-98%. It is widest where it should be and narrow at rest above 90 degC,
which the excitation barely holds (78% at 2 sigma there). So 2 sigma reads as about 90%.
The safety gate (:mod:`ted_array_driver.core.safety`) and the segment logic
(:mod:`ted_array_driver.core.segments`: a phase changes once the estimate is past its
threshold by ``phase_sigma`` sigmas) use it.

Arrays have the array shape ``(axes, segments_per_axis)``; sequences put time first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import FloatArray
from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.estimation.wire import face_sequence, parameter_grid
from ted_array_driver.core.geometry import DEFAULT_SHAPE, ArrayShape

#: The low-pass of the face's rate of change, s: the error of a transient outlasts it by
#: about this long (the wire settling on its contact, eq. 23's slow mode).
RATE_TIME_CONSTANT_S = 1.0
#: The prior, for a calibration without an uncertainty section: about three times what the
#: sim's default hand gives (medians 0.10 degC, 0.031 s), so that an uncalibrated sigma errs
#: wide.
PRIOR_FLOOR_C = 0.3
PRIOR_RATE_GAIN_S = 0.08
#: Bounds of a fitted or loaded value. A floor above 2 degC is a calibration gone wrong:
#: with ``phase_sigma`` 2 it would move the hot threshold by 4 degC, past what the default
#: setpoints leave, and a segment would never be called hot.
MIN_FLOOR_C = 0.01
MAX_FLOOR_C = 2.0
MAX_RATE_GAIN_S = 1.0


@dataclass(frozen=True, eq=False)
class UncertaintyParams:
    """Per-segment parameters of the variance model, read-only arrays (axes, segments).

    Attributes:
        floor_c: the error's 1 sigma at rest, degC, in [MIN_FLOOR_C, MAX_FLOOR_C].
        rate_gain_s: its growth per K/s of recent face motion, s, in [0, MAX_RATE_GAIN_S].

    Construction raises :class:`CalibrationError` on a wrong shape or value.
    """

    floor_c: FloatArray
    rate_gain_s: FloatArray

    def __post_init__(self) -> None:
        floor = parameter_grid('floor_c', self.floor_c, None)
        gain = parameter_grid('rate_gain_s', self.rate_gain_s, (int(floor.shape[0]),
                                                       int(floor.shape[1])))
        if np.any((floor < MIN_FLOOR_C) | (floor > MAX_FLOOR_C)):
            raise CalibrationError(f'floor_c must lie in [{MIN_FLOOR_C}, {MAX_FLOOR_C}] degC')
        if np.any((gain < 0.0) | (gain > MAX_RATE_GAIN_S)):
            raise CalibrationError(f'rate_gain_s must lie in [0, {MAX_RATE_GAIN_S}] s')
        object.__setattr__(self, 'floor_c', floor)
        object.__setattr__(self, 'rate_gain_s', gain)

    @property
    def shape(self) -> tuple[int, int]:
        """(axes, segments_per_axis)."""
        return (int(self.floor_c.shape[0]), int(self.floor_c.shape[1]))


def uncertainty_prior(shape: ArrayShape = DEFAULT_SHAPE) -> UncertaintyParams:
    """Return the prior for every segment (PRIOR_FLOOR_C, PRIOR_RATE_GAIN_S)."""
    return UncertaintyParams(shape.full(PRIOR_FLOOR_C), shape.full(PRIOR_RATE_GAIN_S))


class Uncertainty:
    """Each segment's sigma, stepped in place with the face estimate.

    ``sigma_c`` (degC) is a read-only view overwritten by each step, NaN where the face is
    unknown; ``rate_c_per_s`` is r of the module docstring. A segment's rate is kept through
    a gap and resumes with the first two finite faces after it (a face restarted after the
    gap is no motion).
    """

    def __init__(self, params: UncertaintyParams, rate_hz: float) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f'rate_hz must be finite and > 0, got {rate_hz!r}')
        self.rate_hz = float(rate_hz)
        self.params = params
        shape = params.shape
        self._decay = math.exp(-1.0 / (self.rate_hz * RATE_TIME_CONSTANT_S))
        # The state is r / _scale: the sum of decayed |face steps|, two operations a step.
        self._scale = self.rate_hz * (1.0 - self._decay)
        self._gain = params.rate_gain_s * self._scale
        self._last = np.full(shape, math.nan)
        self._steps = np.zeros(shape)
        self._sigma = np.full(shape, math.nan)
        self._buffer = np.empty(shape)
        # A dot product with ones is the cheapest test that every value is finite (np.sum
        # costs 5 us of the step's ~10).
        self._buffer_flat = self._buffer.reshape(-1)
        self._ones = np.ones(self._buffer_flat.size)
        self.sigma_c = self._sigma.view()
        self.sigma_c.setflags(write=False)

    @property
    def rate_c_per_s(self) -> FloatArray:
        """r: each segment's |d face / dt| low-passed over RATE_TIME_CONSTANT_S, K/s (a copy)."""
        rate: FloatArray = self._scale * self._steps
        return rate

    def reset(self) -> None:
        """Forget every segment's rate and face."""
        self._last[:] = math.nan
        self._steps[:] = 0.0
        self._sigma[:] = math.nan

    def step(self, face_c: FloatArray) -> FloatArray:
        """Advance one step with the face estimate (NaN: unknown); return ``sigma_c``."""
        change = self._buffer
        np.subtract(face_c, self._last, out=change)
        np.abs(change, out=change)
        if math.isfinite(self._buffer_flat.dot(self._ones)):
            self._steps *= self._decay
            self._steps += change
            np.copyto(self._last, face_c)
            np.multiply(self._gain, self._steps, out=change)
            np.hypot(self.params.floor_c, change, out=self._sigma)
        else:
            moving = np.isfinite(change)
            np.multiply(self._steps, self._decay, out=self._steps, where=moving)
            np.add(self._steps, change, out=self._steps, where=moving)
            np.copyto(self._last, face_c)
            np.hypot(self.params.floor_c, self._gain * self._steps, out=self._sigma)
            np.copyto(self._sigma, math.nan, where=np.isnan(face_c))
        sigma: FloatArray = self.sigma_c
        return sigma


def simulate_uncertainty(params: UncertaintyParams, face_c: npt.ArrayLike,
                         rate_hz: float) -> tuple[FloatArray, FloatArray]:
    """Run :class:`Uncertainty` over a face sequence (n, axes, segments); (sigma_c, rate)."""
    face = face_sequence(face_c, params.shape)
    model = Uncertainty(params, rate_hz)
    sigma = np.empty_like(face)
    rate = np.empty_like(face)
    for k in range(face.shape[0]):
        sigma[k] = model.step(face[k])
        rate[k] = model.rate_c_per_s
    return sigma, rate
