"""The static fit: b_ss, d_ss, e_ss of eq. 5 with the Peltier term, per segment (seed, sec. 3.1).

Least squares of ``T_ref - T_C = d_ss * P + e_ss * Q + b_ss * V_S`` on the automatically
detected steady states (:mod:`.steady`), no intercept as in eq. 5, with ``e_ss >= 0``
(:class:`~.failures.PeltierTerm` says per segment how e_ss was obtained, and where the
data made the fit simplify the model). With
``IdentificationOptions(peltier_term=False)`` it is the seed's two-regressor eq. 5.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import BoolArray, CodeArray, CountArray, FloatArray
from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.identification.failures import (
    FitFailure,
    FitResult,
    PeltierTerm,
    set_reason,
)
from ted_array_driver.core.identification.lsq import masked_span, masked_sum, solve_2x2
from ted_array_driver.core.identification.options import (
    DEFAULT_OPTIONS,
    IdentificationOptions,
)
from ted_array_driver.core.identification.recording import Recording
from ted_array_driver.core.identification.steady import detect_steady_state

#: The PeltierTerm codes by which the fit itself simplified a segment's model (with the term
#: asked for): each gets a line in :meth:`StaticFit.peltier_notes` and the report.
#: Floor of the residual variance that weighs the prior, degC^2 ((0.01 degC)^2, a fifth of
#: the reference thermocouples' noise): noiseless data must not leave it weightless.
MIN_PRIOR_VARIANCE_C2 = 1e-4
SIMPLIFIED = (PeltierTerm.NOT_SEPARABLE, PeltierTerm.CONSTRAINED, PeltierTerm.DROPPED,
              PeltierTerm.NEGATIVE, PeltierTerm.PRIOR)


@dataclass(frozen=True, eq=False)
class StaticFit(FitResult):
    """Result of :func:`fit_static`; arrays shape (axes, segments).

    Attributes:
        b_ss_c_per_v: b_ss, degC/V; NaN where not fitted.
        d_ss_c_per_a2: d_ss, degC/A^2; NaN where not fitted.
        e_ss_c_per_w: e_ss, degC/W, >= 0; NaN where not fitted (0 where the Peltier term
            is off, not separable or constrained: see ``peltier_term``).
        r2: coefficient of determination of T_ref - T_C on the steady samples.
        rms_c: RMS residual on the steady samples, degC.
        samples: steady samples used, int64.
        windows: steady-state windows, int64.
        reason: :class:`FitFailure` codes, uint8.
        peltier_term: :class:`PeltierTerm` codes, uint8: how e_ss was obtained.
        peltier_separation: 1 - R^2 of Q on P and V_S over the steady samples (NaN where
            not computed).

    """

    b_ss_c_per_v: FloatArray
    d_ss_c_per_a2: FloatArray
    e_ss_c_per_w: FloatArray
    r2: FloatArray
    rms_c: FloatArray
    samples: CountArray
    windows: CountArray
    reason: CodeArray
    peltier_term: CodeArray
    peltier_separation: FloatArray

    kind = 'static'

    def failure_note(self, axis: int, segment: int) -> str:
        return (f'{int(self.samples[axis, segment])} steady samples in '
                f'{int(self.windows[axis, segment])} windows')

    def peltier_notes(self) -> list[str]:
        """Return one line per fitted segment whose model the fit simplified (SIMPLIFIED)."""
        lines = []
        noted = self.ok & np.isin(self.peltier_term, SIMPLIFIED)
        for axis, segment in np.argwhere(noted):
            term = PeltierTerm(int(self.peltier_term[axis, segment]))
            lines.append(f'axis {int(axis)} segment {int(segment)}: {term.description} '
                         f'(separation {float(self.peltier_separation[axis, segment]):.3g})')
        return lines


def fit_static(recording: Recording,
               options: IdentificationOptions = DEFAULT_OPTIONS, *,
               transient_c: npt.ArrayLike | None = None) -> StaticFit:
    """Fit b_ss, d_ss, e_ss of eq. 5 per segment on the automatically detected steady states.

    Least squares of ``T_ref - T_C = d_ss P + e_ss Q + b_ss V_S`` over each segment's steady
    samples, under ``e_ss >= 0``; with ``options.peltier_term`` False, of the seed's
    ``T_ref - T_C = d_ss P + b_ss V_S`` (e_ss = 0).

    P and V_S must be told apart (span and rank checks, else NO_STATIC_EXCITATION) as in the
    seed's model. Q must be told apart from them as well (span ``min_peltier_span_w`` and
    ``1 - R^2`` of Q on P, V_S at least ``min_peltier_separation``); where it is not, the
    segment keeps the seed's two-regressor fit with e_ss = 0 and ``peltier_term`` says
    NOT_SEPARABLE: eq. 5 without the term is still a sound model (the seed's), whereas an
    ill-conditioned e_ss would trade d_ss and b_ss against it arbitrarily.

    The fit degrades rather than refuse a segment a simpler model fits: a term that takes
    b_ss or d_ss out of their range is dropped (DROPPED), so is a clearly negative e_ss
    on a few segments (NEGATIVE; on ``peltier_sign_error_fraction`` of them Q's sign is
    wrong and they fail), and a segment whose steady states do not separate P from V_S
    gets e_ss from the array's median and b_ss, d_ss regularised toward the array's
    (PRIOR). Each says why in ``peltier_term`` (:meth:`StaticFit.peltier_notes`).

    ``transient_c`` (degC, shape (n, axes, segments)), when given, is added to the reference
    before the fit: the part of the transient a fitted dynamic model says is still to come
    (see :func:`remaining_transient`); the steady samples are detected on the recording as
    it is. Raises CalibrationError when the recording is shorter than one steady-state
    window; per-segment failures are in the result's ``reason``.
    """
    w = options.steady.window_samples(recording.rate_hz)
    if recording.n_samples < w + 1:
        raise CalibrationError(
            f'too little data: {recording.n_samples} samples at {recording.rate_hz:.4g} Hz, '
            f'a steady-state window alone is {w} samples')
    steady = detect_steady_state(recording, options.steady)
    mask = steady.mask
    y = recording.reference_c - recording.heat_exchanger_c[:, None, None]
    if transient_c is not None:
        transient = np.asarray(transient_c, dtype=np.float64)
        if transient.shape != y.shape:
            raise CalibrationError(f'transient_c must have shape {y.shape}, got '
                                   f'{transient.shape}')
        y = y + transient
    joule, peltier, seebeck = recording.joule_a2, recording.peltier_w, recording.seebeck_v
    g_pp = masked_sum(mask, joule, joule)
    g_pv = masked_sum(mask, joule, seebeck)
    g_vv = masked_sum(mask, seebeck, seebeck)
    h_p, h_v = masked_sum(mask, joule, y), masked_sum(mask, seebeck, y)
    # The seed's two-regressor fit: the answer where e_ss = 0, and the base of the three.
    d_ss, b_ss, rank_deficient = solve_2x2(g_pp, g_pv, g_vv, h_p, h_v, options.rank_tolerance)
    e_ss = np.zeros(recording.shape)
    term = np.full(recording.shape, PeltierTerm.OFF, dtype=np.uint8)
    separation = np.full(recording.shape, np.nan)
    too_negative = np.zeros(recording.shape, dtype=np.bool_)
    if options.peltier_term:
        # Block elimination of the 3x3 normal equations: with w = G_PV^-1 g_Q, the Schur
        # complement s = g_QQ - g_Q . w is the part of Q's square that P and V_S do not
        # explain; s / g_QQ = 1 - R^2 of Q on P and V_S.
        g_pq = masked_sum(mask, joule, peltier)
        g_vq = masked_sum(mask, seebeck, peltier)
        g_qq = masked_sum(mask, peltier, peltier)
        h_q = masked_sum(mask, peltier, y)
        w_p, w_v, _ = solve_2x2(g_pp, g_pv, g_vv, g_pq, g_vq, options.rank_tolerance)
        with np.errstate(invalid='ignore', divide='ignore'):
            schur = g_qq - (g_pq * w_p + g_vq * w_v)
            separation = np.where(g_qq > 0.0, schur / g_qq, 0.0)
            separable = ((separation >= options.min_peltier_separation)
                         & (masked_span(mask, peltier) >= options.min_peltier_span_w))
            e_free = np.where(separable, (h_q - (g_pq * d_ss + g_vq * b_ss))
                              / np.where(separable, schur, 1.0), 0.0)
        separation = np.where(np.isfinite(separation), separation, np.nan)
        tolerance = options.peltier_negative_tolerance_c_per_w
        fitted = separable & (e_free >= 0.0)
        constrained = separable & (e_free < 0.0) & (e_free >= -tolerance)
        negative = separable & (e_free < -tolerance)
        # A wrong sign of Q is array-wide; a clearly negative e_ss on a few segments is a
        # term their data did not identify: dropped there, not a refusal.
        separable_count = max(1, int(np.count_nonzero(separable)))
        sign_error = (int(np.count_nonzero(negative))
                      >= options.peltier_sign_error_fraction * separable_count)
        too_negative = negative if sign_error else np.zeros_like(negative)
        # Where e_ss < 0 the constrained optimum is on the bound: the two-regressor fit.
        d_three, b_three = d_ss - w_p * e_free, b_ss - w_v * e_free
        with np.errstate(invalid='ignore'):
            # Degrade, do not refuse: a term that drives b_ss or d_ss out of their range
            # is dropped where the two-regressor fit is inside it.
            dropped = (fitted & ((b_three <= 0.0) | (d_three < 0.0))
                       & (b_ss > 0.0) & (d_ss >= 0.0))
        fitted &= ~dropped
        d_ss = np.where(fitted, d_three, d_ss)
        b_ss = np.where(fitted, b_three, b_ss)
        e_ss = np.where(fitted, e_free, 0.0)
        term = np.select([fitted | too_negative, constrained, dropped, negative],
                         [PeltierTerm.FITTED, PeltierTerm.CONSTRAINED, PeltierTerm.DROPPED,
                          PeltierTerm.NEGATIVE],
                         PeltierTerm.NOT_SEPARABLE).astype(np.uint8)

    count = steady.samples
    reason = np.zeros(recording.shape, dtype=np.uint8)
    set_reason(reason, ~recording.usable.any(axis=0), FitFailure.NO_VALID_SAMPLES)
    set_reason(reason, steady.windows == 0, FitFailure.NO_STEADY_STATE)
    set_reason(reason, count < options.min_static_samples, FitFailure.TOO_FEW_SAMPLES)
    poorly_spread = ((masked_span(mask, joule) < options.min_joule_span_a2)
                     | (masked_span(mask, seebeck) < options.min_seebeck_span_v))
    set_reason(reason, poorly_spread | rank_deficient, FitFailure.NO_STATIC_EXCITATION)
    set_reason(reason, ~(np.isfinite(b_ss) & np.isfinite(d_ss) & np.isfinite(e_ss)),
                FitFailure.NOT_FINITE)
    with np.errstate(invalid='ignore'):
        set_reason(reason, (b_ss <= 0.0) | (d_ss < 0.0), FitFailure.OUT_OF_RANGE)
    set_reason(reason, too_negative, FitFailure.PELTIER_NEGATIVE)

    prior = _prior_fit(mask, y, joule, peltier, seebeck, reason, term, b_ss, d_ss, e_ss,
                       steady.windows, options)
    if prior is not None:
        use, b_prior, d_prior, e_prior = prior
        b_ss, d_ss, e_ss = (np.where(use, b_prior, b_ss), np.where(use, d_prior, d_ss),
                            np.where(use, e_prior, e_ss))
        term = np.where(use, PeltierTerm.PRIOR, term).astype(np.uint8)
        reason = np.where(use, FitFailure.NONE, reason).astype(np.uint8)

    with np.errstate(invalid='ignore', divide='ignore'):
        residual = y - d_ss * joule - e_ss * peltier - b_ss * seebeck
        sse = masked_sum(mask, residual, residual)
        mean = masked_sum(mask, y) / count
        centred = y - mean
        sst = masked_sum(mask, centred, centred)
        rms_c = np.sqrt(sse / count)
        r2 = 1.0 - sse / sst
    failed = reason != FitFailure.NONE
    return StaticFit(
        b_ss_c_per_v=np.where(failed, np.nan, b_ss), d_ss_c_per_a2=np.where(failed, np.nan, d_ss),
        e_ss_c_per_w=np.where(failed, np.nan, e_ss),
        r2=np.where(count > 0, r2, np.nan), rms_c=np.where(count > 0, rms_c, np.nan),
        samples=count, windows=steady.windows, reason=reason, peltier_term=term,
        peltier_separation=np.where(count > 0, separation, np.nan))


def _prior_fit(mask: BoolArray, y: FloatArray, joule: FloatArray, peltier: FloatArray,
               seebeck: FloatArray, reason: CodeArray, term: CodeArray, b_ss: FloatArray,
               d_ss: FloatArray, e_ss: FloatArray, windows: CountArray,
               options: IdentificationOptions,
               ) -> tuple[BoolArray, FloatArray, FloatArray, float] | None:
    """Fit b_ss, d_ss regularised toward the array, e_ss the array's, where eq. 5 failed.

    Candidates are the segments whose steady states did not tell P from V_S: failed with
    NO_STATIC_EXCITATION, or with NOT_FINITE, OUT_OF_RANGE or fitted at all while 1 - cos^2
    of P and V_S is below ``min_static_separation`` (out of range with P and V_S well apart
    is refused: the segment's own data say so), with enough steady samples and a V_S away
    from 0 (RMS >= ``min_seebeck_span_v``). The prior is the fitted segments
    of the more common model (with the Peltier term, or without it), ``min_prior_segments``
    and ``min_prior_fraction`` of the array at least: e_ss is their median; b_ss, d_ss
    minimise the segment's squared residual per steady window (its samples are one state,
    not independent draws) over the prior's residual variance, plus the squared distance
    from their median over their spread (MAD). So the data decide what they identify and
    the array the rest. Return (kept, b_ss, d_ss, e_ss), kept where b_ss > 0, d_ss >= 0 and
    the steady RMS residual <=
    ``max_prior_rms_c``; None when there is no candidate or no prior.
    """
    count = mask.sum(axis=0)
    per_sample = 1.0 / np.maximum(count, 1)
    with np.errstate(invalid='ignore', divide='ignore'):
        seebeck_rms = np.sqrt(masked_sum(mask, seebeck, seebeck) * per_sample)
        g_pp, g_pv = masked_sum(mask, joule, joule), masked_sum(mask, joule, seebeck)
        separation = 1.0 - g_pv * g_pv / (g_pp * masked_sum(mask, seebeck, seebeck))
    weak = np.nan_to_num(separation, nan=0.0) < options.min_static_separation
    ok = reason == FitFailure.NONE
    # Out of range or not finite with P and V_S well apart is the segment's own data
    # speaking (a reversed or damaged TED): refused, not pulled to the array.
    candidates = (((reason == FitFailure.NO_STATIC_EXCITATION)
                   | (np.isin(reason, [FitFailure.NOT_FINITE, FitFailure.OUT_OF_RANGE]) & weak)
                   | (ok & weak))
                  & (count >= options.min_static_samples)
                  & (seebeck_rms >= options.min_seebeck_span_v))
    ok &= ~weak
    with_term, without = ok & (term == PeltierTerm.FITTED), ok & (term != PeltierTerm.FITTED)
    group = with_term if np.count_nonzero(with_term) >= np.count_nonzero(without) else without
    needed = max(options.min_prior_segments, options.min_prior_fraction * reason.size)
    if not candidates.any() or np.count_nonzero(group) < needed:
        return None
    e_prior = float(np.median(e_ss[group]))
    b_prior, b_spread = _median_spread(b_ss[group])
    d_prior, d_spread = _median_spread(d_ss[group])
    with np.errstate(invalid='ignore', divide='ignore'):
        fitted = y - d_ss * joule - e_ss * peltier - b_ss * seebeck
        variance = max(MIN_PRIOR_VARIANCE_C2, float(np.median(
            (masked_sum(mask, fitted, fitted) * per_sample)[group])))
        # The normal equations per window, plus the prior's precision (variance / spread^2).
        weight = np.maximum(windows, 1) * per_sample
        target = y - e_prior * peltier
        g_pp = weight * masked_sum(mask, joule, joule) + variance / d_spread**2
        g_pv = weight * masked_sum(mask, joule, seebeck)
        g_vv = weight * masked_sum(mask, seebeck, seebeck) + variance / b_spread**2
        h_p = weight * masked_sum(mask, joule, target) + variance * d_prior / d_spread**2
        h_v = weight * masked_sum(mask, seebeck, target) + variance * b_prior / b_spread**2
        d_fit, b_fit, _ = solve_2x2(g_pp, g_pv, g_vv, h_p, h_v, 0.0)
        residual = target - d_fit * joule - b_fit * seebeck
        rms = np.sqrt(masked_sum(mask, residual, residual) * per_sample)
        kept = (candidates & np.isfinite(b_fit) & np.isfinite(d_fit) & (b_fit > 0.0)
                & (d_fit >= 0.0) & (rms <= options.max_prior_rms_c))
    return np.asarray(kept, dtype=np.bool_), b_fit, d_fit, e_prior


def _median_spread(values: FloatArray) -> tuple[float, float]:
    """Return the median and the robust spread (1.4826 MAD, at least 1% of |median|)."""
    median = float(np.median(values))
    mad = 1.4826 * float(np.median(np.abs(values - median)))
    return median, max(mad, 0.01 * abs(median), 1e-9)
