"""The wire stage's fit: each segment's contact time and transformation temperatures.

The face estimate (eq. 23 run open-loop over the recording, with the segment's fitted
parameters, and the Peltier work's fast part: core/estimation/thermal.py) drives
:class:`~ted_array_driver.core.estimation.wire.WireStage`, and three
parameters per segment are fitted against the reference thermocouple, each by a grid and
a parabola through its best point and the neighbours, minimising the sum of e^4 (which
weights the largest errors):

- the contact time (log tau / tau_prior, within 0.4..2.5 of the paste's), on the
  transients only: from a sample where the reference moves faster than 20 K/s to 0.2 s
  after. On the whole recording the long plateaus, which eq. 23 (fitted to the wire
  already) follows without a wire stage, pull it toward too short a lag: on the simulated
  hand that took the goal run's maximum error from 2.9 to 3.4-3.7 degC;
- the shift of the heating branch (As, Af) on the rising samples and of the cooling
  branch (Mf, Ms) on the falling ones, within +-3 degC of the prior's, on every sample:
  a branch shows in its latent plateau.

The contact time first, then the shifts, then ROUNDS more of both, each with the others
where they are: they trade off (a wire that transforms later looks like one that lags
more). On data from the model itself this recovers the contact times within 1% and the
shifts within 0.15 degC (test/unit/test_wire_fit.py); on the simulated hand, whose wires
are not this model, the goal run's maximum error went from 4.4 (contact times only) to
2.8 degC (the shipped calibration of 2026-12-18, replayed on one run, before the fast
Peltier part; ``bench_estimators`` has today's).

Identification degrades gracefully, never refuses: a segment whose recording has too few
fast transients to show the lag keeps the prior (:attr:`WireFitMethod.PRIOR`), one whose
contact time ends on a bound keeps that bound (:attr:`WireFitMethod.BOUNDED`), and the
quality record says which segment got what and why.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import BoolArray, CodeArray, CountArray, FloatArray
from ted_array_driver.core.estimation.wire import WireParams, WireStage

#: Contact times tried, as factors of the prior (log-spaced; the outer ones are the bounds).
GRID_FACTORS = np.geomspace(0.4, 2.5, 9)
#: Points of the fine passes, over one coarse step either side of the best so far.
FINE_POINTS = 9
#: Steps whose errors are summed at once.
_BLOCK = 256
#: Rounds of (contact time, shifts) after the first.
ROUNDS = 2
#: A reference moving faster than this is a transient that shows the lag, K/s.
FAST_RATE_K_PER_S = 20.0
#: Shifts of a branch's temperatures tried, degC (a wire within +-3 degC of its data sheet).
SHIFT_GRID_C = np.linspace(-3.0, 3.0, 9)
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
        method: :class:`WireFitMethod` codes, uint8 (of the contact time).
        heating_shift_c, cooling_shift_c: the fitted shifts of the heating branch (As, Af)
            and of the cooling branch (Mf, Ms) from the prior's, degC (0 with the prior).
        rms_c: RMS error of the wire stage with the result, degC (NaN: nothing compared).
        prior_rms_c: the same with the prior, degC.
        max_c, prior_max_c: the maximum errors, degC.
        fast_samples: samples where the reference moved faster than FAST_RATE_K_PER_S.
    """

    params: WireParams
    method: CodeArray
    heating_shift_c: FloatArray
    cooling_shift_c: FloatArray
    rms_c: FloatArray
    prior_rms_c: FloatArray
    max_c: FloatArray
    prior_max_c: FloatArray
    fast_samples: CountArray


def stage_errors(params: WireParams, face_c: FloatArray, reference_c: FloatArray,
                 masks: tuple[BoolArray, ...], rate_hz: float, grid: int = 1,
                 fast: tuple[FloatArray, FloatArray] | None = None,
                 ) -> tuple[FloatArray, list[FloatArray], FloatArray]:
    """Run the stage; return per segment three sums of the error against the reference.

    ``params`` holds ``grid`` copies of the array stacked along the axes
    (:func:`tiled_params`), all driven by the same face, or with ``fast = (fast_c,
    shares)`` copy k by ``face_c + shares[k] * fast_c`` (the Peltier work's fast part per
    unit share, degC: :mod:`.fast_peltier_fit`); ``face_c``, ``reference_c`` and the masks
    are (n, axes, segs). Returns, each (grid, axes, segs): the sum of e^2 over ``masks[0]``,
    the sum of e^4 over each mask, the max |e| over ``masks[0]``, degC to those powers. The
    stage runs a block of steps at a time (:meth:`WireStage.run`), and the errors are summed
    a block at a time.
    """
    stage = WireStage(params, rate_hz)
    n, axes, segs = face_c.shape
    shape = (grid, axes, segs)
    sum2, worst = np.zeros(shape), np.zeros(shape)
    sum4 = [np.zeros(shape) for _ in masks]
    temps = np.empty((_BLOCK, grid * axes, segs))
    for start in range(0, n, _BLOCK):
        stop = min(n, start + _BLOCK)
        faces = np.tile(face_c[start:stop], (1, grid, 1))
        if fast is not None:
            fast_c, shares = fast
            faces += np.repeat(shares, axes)[None, :, None] * np.tile(fast_c[start:stop],
                                                                      (1, grid, 1))
        stage.run(faces, temps)
        err = temps[:stop - start].reshape(-1, grid, axes, segs) - reference_c[start:stop, None]
        np.nan_to_num(err, copy=False)
        err2 = err * err
        err4 = err2 * err2
        first = masks[0][start:stop, None]
        sum2 += np.where(first, err2, 0.0).sum(axis=0)
        np.maximum(worst, np.where(first, np.abs(err), 0.0).max(axis=0), out=worst)
        for total, mask in zip(sum4, masks, strict=True):
            total += np.where(mask[start:stop, None], err4, 0.0).sum(axis=0)
    return sum2, sum4, worst


def tiled_params(prior: WireParams, log_factors: FloatArray | None = None,
                 heat_c: FloatArray | None = None, cool_c: FloatArray | None = None,
                 grid: int | None = None) -> WireParams:
    """Stack one copy of the parameters per grid point along the axes, (g * axes, segs).

    Each change is (g, axes, segs): the contact times times exp(log_factors), the heating
    branch (As, Af) shifted by heat_c, the cooling branch (Mf, Ms) by cool_c; None: as the
    prior's. Without a change, ``grid`` copies of the prior.
    """
    change = next((c for c in (log_factors, heat_c, cool_c) if c is not None), None)
    if change is not None:
        if grid is not None and grid != change.shape[0]:
            raise ValueError(f'grid {grid} for changes of {change.shape[0]} points')
        grid = change.shape[0]
    elif grid is None:
        raise ValueError('tiled_params needs a change or a grid size')

    def stack(values: FloatArray, by: FloatArray | None, scale: bool = False) -> FloatArray:
        if by is None:
            return np.tile(values, (grid, 1))
        out = values[None] * np.exp(by) if scale else values[None] + by
        return out.reshape(-1, prior.shape[1])

    return WireParams(stack(prior.contact_time_s, log_factors, True),
                      stack(prior.latent_temp_k, None), stack(prior.mf_c, cool_c),
                      stack(prior.ms_c, cool_c), stack(prior.as_c, heat_c),
                      stack(prior.af_c, heat_c))


def _cost(tiled: WireParams, grid: int, face: FloatArray, ref: FloatArray,
          masks: tuple[BoolArray, ...], rate_hz: float) -> list[FloatArray]:
    """Return the sum of e^4 per mask and segment at each grid point, (g, axes, segs)."""
    _, sums, _ = stage_errors(tiled, face, ref, masks, rate_hz, grid)
    return sums


def grid_minimum(points: FloatArray, cost: FloatArray) -> tuple[FloatArray, BoolArray]:
    """Return each segment's minimum and whether it lies on the grid's edge.

    ``points`` and ``cost`` are (g, axes, segs), the grid evenly spaced along its first
    axis. Inside, the vertex of a parabola through the best point and its neighbours; on
    the edge, the edge itself.
    """
    grid = points.shape[0]
    best = np.argmin(cost, axis=0)
    inner = np.clip(best, 1, grid - 2)

    def at(index: CountArray, values: FloatArray) -> FloatArray:
        return np.asarray(np.take_along_axis(values, index[None], 0)[0], dtype=np.float64)

    c_lo, c_mid, c_hi = (at(inner + d, cost) for d in (-1, 0, 1))
    step = at(inner + 1, points) - at(inner, points)
    curvature = c_lo - 2.0 * c_mid + c_hi
    with np.errstate(invalid='ignore', divide='ignore'):
        shift = np.where(curvature > 0.0, 0.5 * step * (c_lo - c_hi) / curvature, 0.0)
    edge = (best == 0) | (best == grid - 1)
    refined = at(inner, points) + np.clip(shift, -step, step)
    return np.where(edge, at(best, points), refined), edge


def _shifted(prior: WireParams, log_tau: FloatArray, heat_c: FloatArray,
             cool_c: FloatArray) -> WireParams:
    """Return the prior with its contact times times exp(log_tau), its branches shifted."""
    return WireParams(prior.contact_time_s * np.exp(log_tau), prior.latent_temp_k,
                      prior.mf_c + cool_c, prior.ms_c + cool_c, prior.as_c + heat_c,
                      prior.af_c + heat_c)


def _fit_shifts(params: WireParams, heat_c: FloatArray, cool_c: FloatArray,
                face: FloatArray, ref: FloatArray, use: BoolArray,
                rate_hz: float) -> tuple[FloatArray, FloatArray]:
    """Return each segment's best (heating, cooling) shift over SHIFT_GRID_C, degC.

    The heating branch judged on the rising samples with the cooling branch where it is
    (``cool_c``), and the other way round; one pass tries both grids.
    """
    grid = SHIFT_GRID_C.size
    offsets = np.broadcast_to(SHIFT_GRID_C[:, None, None], (grid, *params.shape))
    heat_grid = np.concatenate([offsets, np.broadcast_to(heat_c, offsets.shape)])
    cool_grid = np.concatenate([np.broadcast_to(cool_c, offsets.shape), offsets])
    rising = np.zeros_like(use)
    rising[1:] = ref[1:] > ref[:-1]
    heat_cost, cool_cost = _cost(tiled_params(params, heat_c=heat_grid, cool_c=cool_grid),
                                 2 * grid, face, ref, (use & rising, use & ~rising), rate_hz)
    heat, _ = grid_minimum(offsets, heat_cost[:grid])
    cool, _ = grid_minimum(offsets, cool_cost[grid:])
    return heat, cool


def _transients(reference_c: FloatArray, use: BoolArray,
               rate_hz: float) -> tuple[BoolArray, BoolArray]:
    """Return the fast samples and the transients of a recording (module docstring).

    ``fast`` (n - 1, axes, segs): the reference moved faster than FAST_RATE_K_PER_S between
    two usable samples; ``transient`` (n, axes, segs): usable samples up to
    TRANSIENT_WINDOW_S after a fast one.
    """
    with np.errstate(invalid='ignore'):
        moving = np.abs(np.diff(reference_c, axis=0)) * rate_hz > FAST_RATE_K_PER_S
    fast = moving & use[1:] & use[:-1]
    transient = np.zeros_like(use)
    for lag in range(1, max(1, round(TRANSIENT_WINDOW_S * rate_hz)) + 1):
        transient[lag:] |= fast[:fast.shape[0] - lag + 1]
    return fast, use & transient


def fit_wire(face_c: npt.ArrayLike, reference_c: npt.ArrayLike, usable: npt.ArrayLike,
             prior: WireParams, rate_hz: float, start: WireFit | None = None,
             quality: bool = True) -> WireFit:
    """Fit each segment's contact time and branch shifts (module docstring).

    ``start``: a fit of the same recording with a face a little off this one (the share
    fit's refits, :mod:`.fast_peltier_fit`): one round from it instead of the coarse grid
    and ROUNDS. ``quality=False`` leaves the errors NaN (two stage runs fewer): for a fit
    that :func:`with_quality` completes, or that is thrown away.

    Args:
        face_c: face estimate (eq. 23 open-loop over the recording), degC, (n, axes, segs);
            NaN where there is none.
        reference_c: reference wire temperature, degC, (n, axes, segs).
        usable: samples to compare, bool, (n, axes, segs).
        prior: the data sheet's parameters: the contact time the grid is scaled from, the
            transformation temperatures the shifts are counted from, the latent heat kept.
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
    fast, weighted = _transients(ref, use, rate_hz)
    # The contact time over its range (on the transients), then the branches' shifts over
    # theirs (on every sample: a branch shows in its latent plateau), then ROUNDS more of
    # both, the contact time on a finer grid around its best (they trade off: a wire that
    # transforms later looks like one that lags more).
    zero = np.zeros((axes, segs))
    coarse = np.broadcast_to(np.log(GRID_FACTORS)[:, None, None],
                             (GRID_FACTORS.size, axes, segs))
    if start is None:
        (cost,) = _cost(tiled_params(prior, coarse), coarse.shape[0], face, ref, (weighted,),
                        rate_hz)
        log_tau, edge = grid_minimum(coarse, cost)
        heat_c, cool_c = _fit_shifts(_shifted(prior, log_tau, zero, zero), zero, zero, face,
                                     ref, use, rate_hz)
    else:
        log_tau = np.log(start.params.contact_time_s / prior.contact_time_s)
        edge = start.method == WireFitMethod.BOUNDED
        heat_c, cool_c = start.heating_shift_c, start.cooling_shift_c
    step = float(np.log(GRID_FACTORS[1] / GRID_FACTORS[0]))
    for _ in range(ROUNDS if start is None else 1):
        fine = log_tau[None] + np.linspace(-step, step, FINE_POINTS)[:, None, None]
        (cost,) = _cost(tiled_params(_shifted(prior, zero, heat_c, cool_c), fine), FINE_POINTS,
                        face, ref, (weighted,), rate_hz)
        refined, _ = grid_minimum(fine, cost)
        log_tau = np.where(edge, log_tau, np.clip(refined, coarse[0], coarse[-1]))
        heat_c, cool_c = _fit_shifts(_shifted(prior, log_tau, zero, zero), heat_c, cool_c,
                                     face, ref, use, rate_hz)
    method = np.full((axes, segs), WireFitMethod.FITTED, dtype=np.uint8)
    method[edge] = WireFitMethod.BOUNDED
    fast_samples = fast.sum(axis=0)
    weak = fast_samples < MIN_FAST_SAMPLES
    method[weak] = WireFitMethod.PRIOR
    # Keep the loop's order (mf <= as, ms <= af): a pair that would break it is not shifted.
    bad = weak | (prior.mf_c + cool_c > prior.as_c + heat_c) | (
        prior.ms_c + cool_c > prior.af_c + heat_c)
    heat_c, cool_c = np.where(bad, 0.0, heat_c), np.where(bad, 0.0, cool_c)
    params = _shifted(prior, np.where(weak, 0.0, log_tau), heat_c, cool_c)
    unknown = np.full((axes, segs), np.nan)
    fit = WireFit(params=params, method=method, heating_shift_c=heat_c, cooling_shift_c=cool_c,
                  rms_c=unknown, prior_rms_c=unknown, max_c=unknown, prior_max_c=unknown,
                  fast_samples=np.asarray(fast_samples, dtype=np.int64))
    return with_quality(fit, face, ref, use, prior, rate_hz) if quality else fit


def with_quality(fit: WireFit, face_c: FloatArray, reference_c: FloatArray, usable: BoolArray,
                 prior: WireParams, rate_hz: float) -> WireFit:
    """Return ``fit`` with its errors and the prior's over the recording (:func:`fit_wire`'s)."""
    use = usable & np.isfinite(face_c) & np.isfinite(reference_c)
    count = np.maximum(use.sum(axis=0), 1)
    nothing = ~use.any(axis=0)
    sum2, _, worst = (x[0] for x in stage_errors(fit.params, face_c, reference_c, (use,),
                                                 rate_hz))
    prior2, _, prior_worst = (x[0] for x in stage_errors(prior, face_c, reference_c, (use,),
                                                         rate_hz))

    def rms(total: FloatArray) -> FloatArray:
        return np.where(nothing, np.nan, np.sqrt(total / count))

    return dataclasses.replace(fit, rms_c=rms(sum2), prior_rms_c=rms(prior2),
                               max_c=np.where(nothing, np.nan, worst),
                               prior_max_c=np.where(nothing, np.nan, prior_worst))
