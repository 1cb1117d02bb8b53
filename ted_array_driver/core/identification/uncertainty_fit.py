"""The uncertainty's fit: each segment's floor and rate gain from the estimate's residuals.

The thermal estimate is run open-loop over the recording (as the driver runs it) and its
error against the reference thermocouple is ``e``. The variance model of
:mod:`ted_array_driver.core.estimation.uncertainty` is linear in its two parameters,
``v = floor_c^2 + rate_gain_s^2 r^2``, so the Gaussian likelihood's maximum is found by
iteratively reweighted least squares: regress ``e^2`` on ``(1, r^2)`` with weights
``1 / v^2`` (Var e^2 = 2 v^2), v from the previous pass, ITERATIONS times (the classical
fit of a variance function). Per segment, in closed form, vectorised over the array.

A segment with fewer than MIN_SAMPLES usable samples keeps the prior
(:attr:`UncertaintyFitMethod.PRIOR`); a fitted rate gain below 0 is held at 0 (the error
does not grow with the motion); values are clipped into the model's bounds. On data drawn
from the model itself the fit recovers both parameters within 2%
(test/unit/test_uncertainty.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from ted_array_driver.core.arrays import BoolArray, CodeArray, FloatArray
from ted_array_driver.core.estimation.uncertainty import (
    MAX_FLOOR_C,
    MAX_RATE_GAIN_S,
    MIN_FLOOR_C,
    UncertaintyParams,
    simulate_uncertainty,
)

#: Passes of the reweighted regression (it settles in 4-6 on the sim's residuals).
ITERATIONS = 8
#: Usable samples a segment needs for its own fit.
MIN_SAMPLES = 500


class UncertaintyFitMethod(IntEnum):
    """How a segment's uncertainty was obtained (``method`` arrays, uint8)."""

    FITTED = 0
    """Both parameters fitted."""
    PRIOR = 1
    """Too few usable samples: the prior."""


@dataclass(frozen=True)
class UncertaintyFit:
    """Result of :func:`fit_uncertainty`; arrays shape (axes, segments).

    Attributes:
        params: the fitted parameters (the prior's where method is PRIOR).
        method: :class:`UncertaintyFitMethod` codes, uint8.
        coverage_1sigma, coverage_2sigma: share of the usable samples whose error is
            within 1 (2) sigma of the result (NaN: no sample).
    """

    params: UncertaintyParams
    method: CodeArray
    coverage_1sigma: FloatArray
    coverage_2sigma: FloatArray


def fit_uncertainty(estimate_c: FloatArray, face_c: FloatArray, reference_c: FloatArray,
                    usable: BoolArray, rate_hz: float,
                    prior: UncertaintyParams) -> UncertaintyFit:
    """Fit the variance model per segment; sequences (n, axes, segments).

    ``estimate_c`` is the estimate whose error is modelled, ``face_c`` the face estimate
    that drives the rate term (eq. 23's output), ``usable`` the samples to fit on; every
    sequence of the shape ``(n, *prior.shape)``.
    """
    shapes = {np.shape(a) for a in (estimate_c, face_c, reference_c, usable)}
    if len(shapes) != 1 or np.shape(face_c)[1:] != prior.shape:
        raise ValueError(f'the sequences must share one shape (n, {prior.shape[0]}, '
                         f'{prior.shape[1]}), got {sorted(shapes)}')
    _, rate = simulate_uncertainty(prior, face_c, rate_hz)
    with np.errstate(invalid='ignore'):
        error2 = np.square(estimate_c - reference_c)
    use = usable & np.isfinite(error2) & np.isfinite(rate)
    weight_mask = use.astype(np.float64)
    e2 = np.where(use, error2, 0.0)
    x = np.where(use, np.square(rate), 0.0)
    count = weight_mask.sum(axis=0)
    # Start from the plain least-squares floor (the mean square error), no rate term.
    floor2 = np.maximum(e2.sum(axis=0) / np.maximum(count, 1.0), MIN_FLOOR_C ** 2)
    gain2 = np.zeros_like(floor2)
    for _ in range(ITERATIONS):
        w = weight_mask / np.square(floor2 + gain2 * x)
        s0, s1, s2 = w.sum(axis=0), (w * x).sum(axis=0), (w * x * x).sum(axis=0)
        t0, t1 = (w * e2).sum(axis=0), (w * x * e2).sum(axis=0)
        det = s0 * s2 - s1 * s1
        with np.errstate(invalid='ignore', divide='ignore'):
            a = (s2 * t0 - s1 * t1) / det
            b = (s0 * t1 - s1 * t0) / det
            flat = ~(b > 0.0) | ~np.isfinite(a)        # no growth with the motion (or x
            a = np.where(flat, t0 / s0, a)              # never moved): the floor alone
        b = np.where(flat, 0.0, b)
        floor2 = np.clip(np.nan_to_num(a, nan=MIN_FLOOR_C ** 2), MIN_FLOOR_C ** 2,
                         MAX_FLOOR_C ** 2)
        # A floor held at a bound: the gain's best with it (the other normal equation).
        with np.errstate(invalid='ignore', divide='ignore'):
            bound = (floor2 != a) & ~flat
            b = np.where(bound, (t1 - floor2 * s1) / s2, b)
        gain2 = np.clip(np.nan_to_num(b, nan=0.0), 0.0, MAX_RATE_GAIN_S ** 2)
    fitted = count >= MIN_SAMPLES
    params = UncertaintyParams(np.where(fitted, np.sqrt(floor2), prior.floor_c),
                               np.where(fitted, np.sqrt(gain2), prior.rate_gain_s))
    sigma = np.sqrt(np.square(params.floor_c) + np.square(params.rate_gain_s) * x)
    with np.errstate(invalid='ignore'):
        z = np.sqrt(e2) / sigma
        coverage = [np.where(count > 0, ((z <= k) & use).sum(axis=0) / np.maximum(count, 1),
                             np.nan) for k in (1.0, 2.0)]
    method = np.where(fitted, UncertaintyFitMethod.FITTED,
                      UncertaintyFitMethod.PRIOR).astype(np.uint8)
    return UncertaintyFit(params, method, coverage[0], coverage[1])
