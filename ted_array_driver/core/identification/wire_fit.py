"""The wire stage's fit: each segment's contact time constant from an excitation recording.

The face estimate (eq. 23 run open-loop over the recording, with the segment's fitted
parameters) drives :class:`~ted_array_driver.core.estimation.wire.WireStage` at a grid of
contact times around the prior, and the grid point with the lowest mean fourth power of
the error against the reference thermocouple wins, refined by a parabola through it and its
neighbours (in log tau). The error counts only in the transients, where the lag shows and
the maximum error is made: from a sample where the reference moves faster than 20 K/s to
0.2 s after. Over the whole recording the long plateaus, which eq. 23 (fitted to the wire
already) follows without any wire stage, would pull the fit toward too short a lag: on the
simulated hand that fit took the goal run's maximum error from 2.9 to 3.4-3.7 degC.

Identification degrades gracefully, never refuses: a segment whose recording has too few
fast transients to show the lag keeps the prior (:attr:`WireFitMethod.PRIOR`), one whose
best grid point lies on the grid's edge keeps that edge (:attr:`WireFitMethod.BOUNDED`, a
physical bound: a contact 2.5 times better or worse than the paste's), and the quality
record says which segment got what and why.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import BoolArray, CodeArray, CountArray, FloatArray
from ted_array_driver.core.estimation.wire import WireParams, WireStage

#: Contact times tried, as factors of the prior (log-spaced; the outer ones are the bounds).
GRID_FACTORS = np.geomspace(0.4, 2.5, 15)
#: Points of the fine pass, over one coarse step either side of the coarse best.
FINE_POINTS = 9
#: A reference moving faster than this is a transient that shows the lag, K/s.
FAST_RATE_K_PER_S = 20.0
#: How long after a fast sample the error still counts, s.
TRANSIENT_WINDOW_S = 0.2
#: Fast samples a segment needs for its contact time to be fitted.
MIN_FAST_SAMPLES = 20


class WireFitMethod(IntEnum):
    """How a segment's contact time was obtained (``method`` arrays, uint8)."""

    FITTED = 0
    """Minimum of the error inside the grid, refined."""
    BOUNDED = 1
    """Best at the grid's edge: held at that physical bound."""
    PRIOR = 2
    """Too few fast transients in the recording to show the lag: the data-sheet prior."""

    @property
    def description(self) -> str:
        """What the code means, for the report."""
        return _DESCRIPTIONS[self]


_DESCRIPTIONS = {
    WireFitMethod.FITTED: 'contact time fitted',
    WireFitMethod.BOUNDED: ('contact time at the bound of the physical range (the error '
                            'still fell there)'),
    WireFitMethod.PRIOR: ('contact time of the data-sheet prior (too few fast transients '
                          'to show the lag)'),
}


@dataclass(frozen=True, eq=False)
class WireFit:
    """Result of :func:`fit_wire`; arrays shape (axes, segments).

    Attributes:
        params: the wire parameters with the fitted contact times.
        method: :class:`WireFitMethod` codes, uint8.
        rms_c: RMS error of the wire stage with the result, degC (NaN: nothing compared).
        prior_rms_c: the same with the prior, degC.
        max_c, prior_max_c: the maximum errors, degC.
        fast_samples: samples where the reference moved faster than FAST_RATE_K_PER_S.
    """

    params: WireParams
    method: CodeArray
    rms_c: FloatArray
    prior_rms_c: FloatArray
    max_c: FloatArray
    prior_max_c: FloatArray
    fast_samples: CountArray


def _errors(params: WireParams, face_c: FloatArray, reference_c: FloatArray,
            use: BoolArray, rate_hz: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Run the stage; return the per-segment sums of e^2 and e^4 and the max |e|."""
    stage = WireStage(params, rate_hz)
    shape = params.shape
    sum2, sum4, worst = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    for k in range(face_c.shape[0]):
        temp = stage.step(face_c[k]).temp_c
        err = np.where(use[k], temp - reference_c[k], 0.0)
        err2 = err * err
        sum2 += err2
        sum4 += err2 * err2
        np.maximum(worst, np.abs(err), out=worst)
    return sum2, sum4, worst


def _cost(prior: WireParams, log_factors: FloatArray, face: FloatArray, ref: FloatArray,
          use: BoolArray, rate_hz: float) -> FloatArray:
    """Return the sum of e^4 per segment at each of ``log_factors`` (g, axes, segs)."""
    grid = log_factors.shape[0]
    # Every grid point is one more block of axes: one pass simulates them all.
    tiled = WireParams(
        (prior.contact_time_s[None] * np.exp(log_factors)).reshape(-1, prior.shape[1]),
        *(np.tile(getattr(prior, n), (grid, 1))
          for n in ('latent_temp_k', 'mf_c', 'ms_c', 'as_c', 'af_c')))
    _, sum4, _ = _errors(tiled, np.tile(face, (1, grid, 1)), np.tile(ref, (1, grid, 1)),
                         np.tile(use, (1, grid, 1)), rate_hz)
    return sum4.reshape(log_factors.shape)


def _best(log_factors: FloatArray, cost: FloatArray) -> tuple[FloatArray, BoolArray]:
    """Return each segment's minimum and whether it lies on the grid's edge.

    Inside, the vertex of a parabola through the best point and its neighbours; on the
    edge, the edge itself.
    """
    grid = log_factors.shape[0]
    best = np.argmin(cost, axis=0)
    inner = np.clip(best, 1, grid - 2)

    def at(index: CountArray, values: FloatArray) -> FloatArray:
        return np.asarray(np.take_along_axis(values, index[None], 0)[0], dtype=np.float64)

    c_lo, c_mid, c_hi = (at(inner + d, cost) for d in (-1, 0, 1))
    step = at(inner + 1, log_factors) - at(inner, log_factors)
    curvature = c_lo - 2.0 * c_mid + c_hi
    with np.errstate(invalid='ignore', divide='ignore'):
        shift = np.where(curvature > 0.0, 0.5 * step * (c_lo - c_hi) / curvature, 0.0)
    edge = (best == 0) | (best == grid - 1)
    refined = at(inner, log_factors) + np.clip(shift, -step, step)
    return np.where(edge, at(best, log_factors), refined), edge


def fit_wire(face_c: npt.ArrayLike, reference_c: npt.ArrayLike, usable: npt.ArrayLike,
             prior: WireParams, rate_hz: float) -> WireFit:
    """Fit each segment's contact time (module docstring).

    Args:
        face_c: face estimate (eq. 23 open-loop over the recording), degC, (n, axes, segs);
            NaN where there is none.
        reference_c: reference wire temperature, degC, (n, axes, segs).
        usable: samples to compare, bool, (n, axes, segs).
        prior: the parameters whose contact time is the grid's centre; the others are kept.
        rate_hz: the recording's rate, Hz.

    """
    face = np.asarray(face_c, dtype=np.float64)
    ref = np.asarray(reference_c, dtype=np.float64)
    axes, segs = prior.shape
    if face.ndim != 3 or face.shape[1:] != prior.shape or ref.shape != face.shape:
        raise ValueError(f'face_c and reference_c must both have shape (n, {axes}, {segs}), '
                         f'got {face.shape} and {ref.shape}')
    use = np.asarray(usable, dtype=bool)
    if use.shape != face.shape:
        raise ValueError(f'usable must have shape {face.shape}, got {use.shape}')
    use = use & np.isfinite(face) & np.isfinite(ref)
    with np.errstate(invalid='ignore'):
        moving = np.abs(np.diff(ref, axis=0)) * rate_hz > FAST_RATE_K_PER_S
    fast = moving & use[1:] & use[:-1]
    transient = np.zeros_like(use)
    for lag in range(1, max(1, round(TRANSIENT_WINDOW_S * rate_hz)) + 1):
        transient[lag:] |= fast[:fast.shape[0] - lag + 1]
    weighted = use & transient
    # A coarse pass over the whole range, then a fine one around each segment's best.
    coarse = np.broadcast_to(np.log(GRID_FACTORS)[:, None, None],
                             (GRID_FACTORS.size, axes, segs))
    log_best, edge = _best(coarse, _cost(prior, coarse, face, ref, weighted, rate_hz))
    step = float(np.log(GRID_FACTORS[1] / GRID_FACTORS[0]))
    fine = log_best[None] + np.linspace(-step, step, FINE_POINTS)[:, None, None]
    refined, _ = _best(fine, _cost(prior, fine, face, ref, weighted, rate_hz))
    log_best = np.where(edge, log_best, refined)
    method = np.full((axes, segs), WireFitMethod.FITTED, dtype=np.uint8)
    method[edge] = WireFitMethod.BOUNDED
    fast_samples = fast.sum(axis=0)
    weak = fast_samples < MIN_FAST_SAMPLES
    log_best = np.where(weak, 0.0, log_best)
    method[weak] = WireFitMethod.PRIOR
    params = prior.with_contact_time(prior.contact_time_s * np.exp(log_best))
    count = np.maximum(use.sum(axis=0), 1)
    nothing = ~use.any(axis=0)
    sum2, _, worst = _errors(params, face, ref, use, rate_hz)
    prior2, _, prior_worst = _errors(prior, face, ref, use, rate_hz)

    def rms(total: FloatArray) -> FloatArray:
        return np.where(nothing, np.nan, np.sqrt(total / count))

    return WireFit(params=params, method=method, rms_c=rms(sum2), prior_rms_c=rms(prior2),
                   max_c=np.where(nothing, np.nan, worst),
                   prior_max_c=np.where(nothing, np.nan, prior_worst),
                   fast_samples=np.asarray(fast_samples, dtype=np.int64))
