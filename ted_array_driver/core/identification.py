"""Least-squares identification of the estimator's parameters (seed, sec. 3.1-3.2 and 4).

Pure numpy; offline (the ``calibrate`` tool) and on simulator data. Input is a
:class:`Recording`: time-aligned samples at the estimation rate, time first, per-segment
arrays of shape ``(n, axes, segments_per_axis)``. Every fit is vectorised over segments.

Procedure:

1. :func:`detect_steady_state` marks, per segment, the samples at which the reference
   temperature, V_S, P, Q and T_C have stayed steady for ``min_duration_s``
   (:class:`SteadyStateCriteria`); the seed picked these by hand.
2. :func:`fit_static` fits eq. 5 with the Peltier term (see
   :mod:`ted_array_driver.core.estimation`), ``T_ref - T_C = d_ss * P + e_ss * Q + b_ss * V_S``,
   by least squares on the steady samples (no intercept, as in eq. 5), with ``e_ss >= 0``
   (:class:`PeltierTerm` says per segment how e_ss was obtained). With
   ``IdentificationOptions(peltier_term=False)`` it is the seed's two-regressor eq. 5.
3. :func:`fit_dynamic` fits b0, b1 of eq. 23 with b_ss, d_ss, e_ss fixed: first by the
   equation error (one-step prediction from the measured T_{t-1}, a linear least-squares
   problem), then refined by a few Gauss-Newton steps on the simulation (output) error,
   i.e. eq. 23 run open-loop on V_S from the measured start, which is how the estimator is
   used. Per segment the parameters with the lower simulation error are kept and the quality
   record says which (:class:`FitMethod`).
4. :func:`identify` then refits both with the steady samples corrected by what the fitted
   model says is left of the transient there (:func:`remaining_transient`,
   ``IdentificationOptions.transient_refinements`` rounds, default 1): the steady-state test
   lets through a few hundredths of a degree of it, which e_ss is sensitive to.

Both fits are parametrised by ``s = b0 + b1`` and ``b0`` (``b1 = s - b0``), which makes the
regressors nearly orthogonal: ``s`` multiplies the distance from the static equilibrium,
``b0`` the increments of V_S. The model is stable iff ``0 < s < b_ss``.

Failures are data: each fit carries a per-segment :class:`FitFailure` code (``NONE`` when
fitted) and :func:`require_fitted` turns failures into a :class:`CalibrationError` that
names the segments. Malformed input (wrong shapes, non-uniform time, too little data overall)
raises CalibrationError at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import NamedTuple, TypeVar

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.geometry import ArrayShape

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
CountArray = npt.NDArray[np.int64]
CodeArray = npt.NDArray[np.uint8]

#: Time steps simulated per block in the output-error passes (bounds the memory used).
_BLOCK = 4096


class FitFailure(IntEnum):
    """Why a segment could not be fitted (values of the ``reason`` arrays, dtype uint8)."""

    NONE = 0
    NO_VALID_SAMPLES = 1
    NO_STEADY_STATE = 2
    TOO_FEW_SAMPLES = 3
    NO_STATIC_EXCITATION = 4
    NO_DYNAMIC_EXCITATION = 5
    NOT_FINITE = 6
    OUT_OF_RANGE = 7
    STATIC_FAILED = 8
    UNSTABLE = 9
    PELTIER_NEGATIVE = 10

    @property
    def description(self) -> str:
        """Say what went wrong, for messages."""
        return _FAILURE_TEXT[self]


_FAILURE_TEXT = {
    FitFailure.NONE: 'fitted',
    FitFailure.NO_VALID_SAMPLES: 'no valid samples',
    FitFailure.NO_STEADY_STATE: 'no steady-state windows',
    FitFailure.TOO_FEW_SAMPLES: 'too few samples',
    FitFailure.NO_STATIC_EXCITATION:
        'no excitation: the steady-state windows do not span different P and V_S',
    FitFailure.NO_DYNAMIC_EXCITATION: 'no excitation: V_S does not move enough',
    FitFailure.NOT_FINITE: 'the least-squares solution is not finite',
    FitFailure.OUT_OF_RANGE: 'fitted b_ss <= 0 or d_ss < 0',
    FitFailure.STATIC_FAILED: 'no valid b_ss, d_ss, e_ss to fit the dynamics with',
    FitFailure.UNSTABLE: 'fitted model unstable: b0 + b1 not in (0, b_ss)',
    FitFailure.PELTIER_NEGATIVE:
        'fitted e_ss clearly negative: check the sign of Q = i * duty * V_S '
        '(duty > 0 heats, V_S > 0 hot side up), or fit without the Peltier term',
}


class PeltierTerm(IntEnum):
    """How a segment's e_ss was obtained (values of the ``peltier_term`` arrays, uint8).

    e_ss is a thermal resistance and is fitted under ``e_ss >= 0``. Every code but FITTED
    leaves e_ss = 0, and then b_ss, d_ss are the seed's two-regressor fit of eq. 5.
    """

    FITTED = 0
    """Fitted with P and V_S (three regressors)."""
    OFF = 1
    """Not in the model: ``peltier_term=False``, or not fitted (fallback parameters)."""
    NOT_SEPARABLE = 2
    """Q is too small or too nearly a combination of P and V_S on the steady states to be
    told apart: e_ss = 0 rather than an ill-conditioned fit (the seed's model)."""
    CONSTRAINED = 3
    """The unconstrained fit gave a slightly negative e_ss (within the tolerance): the
    least-squares solution under e_ss >= 0 is e_ss = 0, i.e. the two-regressor fit."""

    @property
    def description(self) -> str:
        """Say what the code means, for messages."""
        return _PELTIER_TEXT[self]


_PELTIER_TEXT = {
    PeltierTerm.FITTED: 'e_ss fitted',
    PeltierTerm.OFF: 'no Peltier term (e_ss = 0)',
    PeltierTerm.NOT_SEPARABLE:
        'e_ss = 0: Q is not separable from P and V_S on the steady states',
    PeltierTerm.CONSTRAINED: 'e_ss = 0: the unconstrained fit was slightly negative',
}


class FitMethod(IntEnum):
    """Which estimate of b0, b1 a segment's calibration holds (``method`` arrays, uint8)."""

    EQUATION_ERROR = 0
    """Linear least squares on the one-step prediction error."""
    OUTPUT_ERROR = 1
    """Gauss-Newton refinement on the open-loop simulation error."""
    FALLBACK = 2
    """Not fitted; filled in from fallback parameters (see calibration.Calibration)."""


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


@dataclass(frozen=True)
class SteadyStateCriteria:
    """When a sample counts as steady state, per segment.

    A sample is steady when it is usable and, over the trailing ``min_duration_s`` (itself
    included), at most ``max_unusable_fraction`` of the segment's samples are unusable (a
    lost frame must not cost a whole window) and, over the usable ones:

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
    max_unusable_fraction: float = 0.1

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (math.isfinite(value) and value > 0.0):
                raise CalibrationError(f'steady-state criterion {name} must be > 0, got {value}')

    def window_samples(self, rate_hz: float) -> int:
        """Return the window length in samples at ``rate_hz`` (at least 2)."""
        return max(2, int(round(self.min_duration_s * rate_hz)))


@dataclass(frozen=True)
class IdentificationOptions:
    """Settings of :func:`fit_static` and :func:`fit_dynamic`.

    Attributes:
        steady: steady-state detection for the static fit.
        min_static_samples: steady samples a segment needs for the static fit.
        min_joule_span_a2: the steady samples' P must span at least this (else d_ss is not
            told apart from an offset: no steady-state windows at different P).
        min_seebeck_span_v: V_S must span at least this, in the steady samples for the
            static fit and over the recording for the dynamic fit.
        rank_tolerance: smallest accepted det(G) / (G11 G22) of a 2x2 normal matrix G
            (1 - squared cosine between the two regressors).
        min_dynamic_samples: consecutive usable sample pairs needed for the dynamic fit.
        output_error_iterations: Gauss-Newton steps on the simulation error (0: equation
            error only).
        peltier_term: fit e_ss (three regressors P, Q, V_S); False fits the seed's eq. 5
            (P, V_S) and gives e_ss = 0 everywhere (:attr:`PeltierTerm.OFF`).
        min_peltier_span_w: the steady samples' Q must span at least this for e_ss to be
            fitted (else :attr:`PeltierTerm.NOT_SEPARABLE`, e_ss = 0).
        min_peltier_separation: smallest accepted 1 - R^2 of Q regressed on P and V_S over
            the steady samples (uncentred, as the model has no intercept; 1 / the variance
            inflation of e_ss); below it, :attr:`PeltierTerm.NOT_SEPARABLE`. At 0.001 the
            error of e_ss is at most ~30 times what it would be with Q at right angles to P
            and V_S: some 20% with the few hundredths of a degree of steady-state bias, which
            still predicts better than e_ss = 0 when the TED has the term (R_HE ~9 K/W). The
            simulator's excitation gives 0.03-0.11.
        peltier_negative_tolerance_c_per_w: an unconstrained e_ss in [-tolerance, 0) is
            noise around 0 and is put at 0 (:attr:`PeltierTerm.CONSTRAINED`); below
            -tolerance the segment fails (:attr:`FitFailure.PELTIER_NEGATIVE`): e_ss is R_HE,
            several K/W, so a clearly negative fit means Q has the wrong sign.
        transient_refinements: rounds of :func:`identify` refitting on steady samples
            corrected by the fitted model (:func:`remaining_transient`); 0 is the plain
            steady-state fit.

    """

    steady: SteadyStateCriteria = SteadyStateCriteria()
    min_static_samples: int = 50
    min_joule_span_a2: float = 0.5
    min_seebeck_span_v: float = 0.02
    rank_tolerance: float = 1e-6
    min_dynamic_samples: int = 200
    output_error_iterations: int = 8
    peltier_term: bool = True
    min_peltier_span_w: float = 0.1
    min_peltier_separation: float = 0.001
    peltier_negative_tolerance_c_per_w: float = 1.0
    transient_refinements: int = 1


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


@dataclass(frozen=True, eq=False)
class StaticFit:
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

    @property
    def ok(self) -> BoolArray:
        """Segments fitted."""
        return np.asarray(self.reason == FitFailure.NONE)

    def failures(self) -> list[str]:
        """Return one line per segment not fitted, e.g. 'axis 3 segment 5: no steady-state...'."""
        lines = []
        for axis, segment in np.argwhere(~self.ok):
            failure = FitFailure(int(self.reason[axis, segment]))
            lines.append(f'axis {int(axis)} segment {int(segment)}: {failure.description} '
                         f'({int(self.samples[axis, segment])} steady samples in '
                         f'{int(self.windows[axis, segment])} windows)')
        return lines

    def peltier_notes(self) -> list[str]:
        """Return one line per fitted segment whose e_ss was set to 0 by the fit itself."""
        lines = []
        noted = self.ok & np.isin(self.peltier_term,
                                  [PeltierTerm.NOT_SEPARABLE, PeltierTerm.CONSTRAINED])
        for axis, segment in np.argwhere(noted):
            term = PeltierTerm(int(self.peltier_term[axis, segment]))
            lines.append(f'axis {int(axis)} segment {int(segment)}: {term.description} '
                         f'(separation {float(self.peltier_separation[axis, segment]):.3g})')
        return lines


@dataclass(frozen=True, eq=False)
class DynamicFit:
    """Result of :func:`fit_dynamic`; arrays shape (axes, segments).

    Attributes:
        b0_c_per_v: b0 of eq. 23, degC/V; NaN where not fitted.
        b1_c_per_v: b1 of eq. 23, degC/V; NaN where not fitted.
        increment_r2: R^2 of the one-step increments T_t - T_{t-1} predicted by eq. 23
            from the measured T_{t-1}.
        one_step_rms_c: RMS one-step prediction error, degC.
        simulation_rms_c: RMS error of eq. 23 run open-loop on V_S from the measured start
            (restarted after each gap), degC.
        equation_error_simulation_rms_c: the same for the equation-error estimate, degC.
        samples: usable consecutive sample pairs, int64.
        method: :class:`FitMethod` of the kept estimate, uint8.
        reason: :class:`FitFailure` codes, uint8.

    """

    b0_c_per_v: FloatArray
    b1_c_per_v: FloatArray
    increment_r2: FloatArray
    one_step_rms_c: FloatArray
    simulation_rms_c: FloatArray
    equation_error_simulation_rms_c: FloatArray
    samples: CountArray
    method: CodeArray
    reason: CodeArray

    kind = 'dynamic'

    @property
    def ok(self) -> BoolArray:
        """Segments fitted."""
        return np.asarray(self.reason == FitFailure.NONE)

    def failures(self) -> list[str]:
        """Return one line per segment not fitted, e.g. 'axis 3 segment 5: too few samples'."""
        lines = []
        for axis, segment in np.argwhere(~self.ok):
            failure = FitFailure(int(self.reason[axis, segment]))
            lines.append(f'axis {int(axis)} segment {int(segment)}: {failure.description} '
                         f'({int(self.samples[axis, segment])} sample pairs)')
        return lines


FitT = TypeVar('FitT', StaticFit, DynamicFit)


def require_fitted(fit: FitT) -> FitT:
    """Return ``fit`` if every segment was fitted, else raise CalibrationError naming them."""
    lines = fit.failures()
    if lines:
        total = fit.reason.size
        raise CalibrationError(
            f'{fit.kind} fit failed for {len(lines)} of {total} segments:\n  '
            + '\n  '.join(lines))
    return fit


def _masked_sum(mask: BoolArray, *factors: FloatArray) -> FloatArray:
    product = factors[0]
    for factor in factors[1:]:
        product = product * factor
    return np.asarray(np.where(mask, product, 0.0).sum(axis=0), dtype=np.float64)


def _solve_2x2(g11: FloatArray, g12: FloatArray, g22: FloatArray, h1: FloatArray,
               h2: FloatArray, rank_tolerance: float,
               ) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Solve [[g11, g12], [g12, g22]] x = [h1, h2] per segment; flag rank deficiency."""
    det = g11 * g22 - g12 * g12
    with np.errstate(invalid='ignore', divide='ignore'):
        conditioned = (g11 > 0.0) & (g22 > 0.0) & (det > rank_tolerance * g11 * g22)
        safe = np.where(conditioned, det, 1.0)
        x1 = np.where(conditioned, (g22 * h1 - g12 * h2) / safe, np.nan)
        x2 = np.where(conditioned, (g11 * h2 - g12 * h1) / safe, np.nan)
    return x1, x2, np.asarray(~conditioned, dtype=np.bool_)


def _masked_span(mask: BoolArray, x: FloatArray) -> FloatArray:
    high = np.where(mask, x, -np.inf).max(axis=0)
    low = np.where(mask, x, np.inf).min(axis=0)
    return np.asarray(np.where(mask.any(axis=0), high - low, 0.0), dtype=np.float64)


def _set_reason(reason: CodeArray, where: npt.ArrayLike, code: FitFailure) -> None:
    """Record ``code`` where ``where`` and no earlier reason is recorded."""
    reason[np.asarray(where, dtype=np.bool_) & (reason == FitFailure.NONE)] = code


def fit_static(recording: Recording,
               options: IdentificationOptions = IdentificationOptions(), *,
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
    g_pp = _masked_sum(mask, joule, joule)
    g_pv = _masked_sum(mask, joule, seebeck)
    g_vv = _masked_sum(mask, seebeck, seebeck)
    h_p, h_v = _masked_sum(mask, joule, y), _masked_sum(mask, seebeck, y)
    # The seed's two-regressor fit: the answer where e_ss = 0, and the base of the three.
    d_ss, b_ss, rank_deficient = _solve_2x2(g_pp, g_pv, g_vv, h_p, h_v, options.rank_tolerance)
    e_ss = np.zeros(recording.shape)
    term = np.full(recording.shape, PeltierTerm.OFF, dtype=np.uint8)
    separation = np.full(recording.shape, np.nan)
    too_negative = np.zeros(recording.shape, dtype=np.bool_)
    if options.peltier_term:
        # Block elimination of the 3x3 normal equations: with w = G_PV^-1 g_Q, the Schur
        # complement s = g_QQ - g_Q . w is the part of Q's square that P and V_S do not
        # explain; s / g_QQ = 1 - R^2 of Q on P and V_S.
        g_pq = _masked_sum(mask, joule, peltier)
        g_vq = _masked_sum(mask, seebeck, peltier)
        g_qq = _masked_sum(mask, peltier, peltier)
        h_q = _masked_sum(mask, peltier, y)
        w_p, w_v, _ = _solve_2x2(g_pp, g_pv, g_vv, g_pq, g_vq, options.rank_tolerance)
        with np.errstate(invalid='ignore', divide='ignore'):
            schur = g_qq - (g_pq * w_p + g_vq * w_v)
            separation = np.where(g_qq > 0.0, schur / g_qq, 0.0)
            separable = ((separation >= options.min_peltier_separation)
                         & (_masked_span(mask, peltier) >= options.min_peltier_span_w))
            e_free = np.where(separable, (h_q - (g_pq * d_ss + g_vq * b_ss))
                              / np.where(separable, schur, 1.0), 0.0)
        separation = np.where(np.isfinite(separation), separation, np.nan)
        tolerance = options.peltier_negative_tolerance_c_per_w
        fitted = separable & (e_free >= 0.0)
        constrained = separable & (e_free < 0.0) & (e_free >= -tolerance)
        too_negative = separable & (e_free < -tolerance)
        # Where e_ss < 0 the constrained optimum is on the bound: the two-regressor fit.
        d_ss = np.where(fitted, d_ss - w_p * e_free, d_ss)
        b_ss = np.where(fitted, b_ss - w_v * e_free, b_ss)
        e_ss = np.where(fitted, e_free, 0.0)
        term = np.select([fitted | too_negative, constrained], [PeltierTerm.FITTED,
                         PeltierTerm.CONSTRAINED], PeltierTerm.NOT_SEPARABLE).astype(np.uint8)

    count = steady.samples
    with np.errstate(invalid='ignore', divide='ignore'):
        residual = y - d_ss * joule - e_ss * peltier - b_ss * seebeck
        sse = _masked_sum(mask, residual, residual)
        mean = _masked_sum(mask, y) / count
        centred = y - mean
        sst = _masked_sum(mask, centred, centred)
        rms_c = np.sqrt(sse / count)
        r2 = 1.0 - sse / sst

    reason = np.zeros(recording.shape, dtype=np.uint8)
    _set_reason(reason, ~recording.usable.any(axis=0), FitFailure.NO_VALID_SAMPLES)
    _set_reason(reason, steady.windows == 0, FitFailure.NO_STEADY_STATE)
    _set_reason(reason, count < options.min_static_samples, FitFailure.TOO_FEW_SAMPLES)
    poorly_spread = ((_masked_span(mask, joule) < options.min_joule_span_a2)
                     | (_masked_span(mask, seebeck) < options.min_seebeck_span_v))
    _set_reason(reason, poorly_spread | rank_deficient, FitFailure.NO_STATIC_EXCITATION)
    _set_reason(reason, ~(np.isfinite(b_ss) & np.isfinite(d_ss) & np.isfinite(e_ss)),
                FitFailure.NOT_FINITE)
    with np.errstate(invalid='ignore'):
        _set_reason(reason, (b_ss <= 0.0) | (d_ss < 0.0), FitFailure.OUT_OF_RANGE)
    _set_reason(reason, too_negative, FitFailure.PELTIER_NEGATIVE)
    failed = reason != FitFailure.NONE
    return StaticFit(
        b_ss_c_per_v=np.where(failed, np.nan, b_ss), d_ss_c_per_a2=np.where(failed, np.nan, d_ss),
        e_ss_c_per_w=np.where(failed, np.nan, e_ss),
        r2=np.where(count > 0, r2, np.nan), rms_c=np.where(count > 0, rms_c, np.nan),
        samples=count, windows=steady.windows, reason=reason, peltier_term=term,
        peltier_separation=np.where(count > 0, separation, np.nan))


class _Passes(NamedTuple):
    """Sums of one output-error pass per segment; arrays shape (axes, segments)."""

    sse: FloatArray
    samples: CountArray
    jtj11: FloatArray
    jtj12: FloatArray
    jtj22: FloatArray
    jtr1: FloatArray
    jtr2: FloatArray


def _output_error_pass(recording: Recording, b_ss: FloatArray, d_ss: FloatArray,
                       e_ss: FloatArray, s: FloatArray, b0: FloatArray,
                       trajectory: FloatArray | None = None) -> _Passes:
    """Simulate eq. 23 open-loop on V_S with sensitivities to (s, b0); sum the residuals.

    With ``u_t = (T_C,t + d_ss P_t + e_ss Q_t) / b_ss + V_t-1``, eq. 23 reads
    ``T_t = a1 T_t-1 + s u_t + b0 (V_t - V_t-1)``, ``a1 = 1 - s / b_ss``; its sensitivities
    ``dT/ds`` and ``dT/db0`` obey the same recursion with inputs ``u_t - T_t-1 / b_ss`` and
    ``V_t - V_t-1``, so the three are run as one stacked recursion. A run starts from the
    measured temperature at the first usable sample after a gap (and at t = 0). The simulated
    temperature is stored in ``trajectory`` (shape (n, axes, segments)) when one is given.
    """
    n = recording.n_samples
    usable = recording.usable
    start = usable.copy()
    start[1:] &= ~usable[:-1]
    counted = usable & ~start
    restart_any = start.any(axis=(1, 2))
    a1 = 1.0 - s / b_ss
    inv_b = 1.0 / b_ss
    state = np.zeros((3, *recording.shape))
    drop = np.zeros(recording.shape)
    sums = [np.zeros(recording.shape) for _ in range(6)]
    for first in range(0, n, _BLOCK):
        last = min(n, first + _BLOCK)
        lo = max(first - 1, 0)
        seebeck = recording.seebeck_v[lo:last]
        previous = seebeck[:-1] if first > 0 else np.concatenate([seebeck[:1], seebeck[:-1]])
        current = seebeck[1:] if first > 0 else seebeck
        hx = recording.heat_exchanger_c[first:last, None, None]
        u = (hx + d_ss * recording.joule_a2[first:last]
             + e_ss * recording.peltier_w[first:last]) * inv_b + previous
        dv = current - previous
        drive = np.stack([s * u + b0 * dv, u, dv], axis=1)   # (block, 3, axes, segments)
        out = np.empty_like(drive)
        reference = recording.reference_c[first:last]
        for k in range(last - first):
            t = first + k
            np.multiply(state[0], inv_b, out=drop)
            state *= a1
            state += drive[k]
            state[1] -= drop
            if restart_any[t]:
                here = start[t]
                state[0][here] = reference[k][here]
                state[1][here] = 0.0
                state[2][here] = 0.0
            out[k] = state
        if trajectory is not None:
            trajectory[first:last] = out[:, 0]
        mask = counted[first:last]
        residual = reference - out[:, 0]
        for i, (x, y) in enumerate(((residual, residual), (out[:, 1], out[:, 1]),
                                    (out[:, 1], out[:, 2]), (out[:, 2], out[:, 2]),
                                    (out[:, 1], residual), (out[:, 2], residual))):
            sums[i] += _masked_sum(mask, x, y)
    return _Passes(sums[0], counted.sum(axis=0, dtype=np.int64), *sums[1:])


def fit_dynamic(recording: Recording, b_ss_c_per_v: npt.ArrayLike, d_ss_c_per_a2: npt.ArrayLike,
                e_ss_c_per_w: npt.ArrayLike,
                options: IdentificationOptions = IdentificationOptions()) -> DynamicFit:
    """Fit b0, b1 of eq. 23 per segment with b_ss, d_ss, e_ss fixed (from :func:`fit_static`).

    The steady-state input is ``T_C + d_ss P + e_ss Q`` (pass zeros for e_ss to fit the
    seed's eq. 23). Equation error first, then ``options.output_error_iterations``
    Gauss-Newton steps on the simulation error; the estimate with the lower simulation error
    is kept. Segments whose b_ss, d_ss or e_ss is NaN (or out of range) fail with
    STATIC_FAILED. Raises CalibrationError when the recording has fewer than
    ``min_dynamic_samples`` + 1 samples or the arrays have the wrong shape.
    """
    if isinstance(e_ss_c_per_w, IdentificationOptions):   # a call written before e_ss
        raise TypeError('fit_dynamic takes (recording, b_ss, d_ss, e_ss, options): '
                        'e_ss_c_per_w is missing')
    b_ss = np.asarray(b_ss_c_per_v, dtype=np.float64)
    d_ss = np.asarray(d_ss_c_per_a2, dtype=np.float64)
    e_ss = np.asarray(e_ss_c_per_w, dtype=np.float64)
    if any(a.shape != recording.shape for a in (b_ss, d_ss, e_ss)):
        raise CalibrationError(f'b_ss, d_ss and e_ss must have shape {recording.shape}, got '
                               f'{b_ss.shape}, {d_ss.shape} and {e_ss.shape}')
    if recording.n_samples < options.min_dynamic_samples + 1:
        raise CalibrationError(f'too little data: {recording.n_samples} samples, the dynamic '
                               f'fit needs at least {options.min_dynamic_samples + 1}')
    with np.errstate(invalid='ignore'):
        static_ok = (np.isfinite(b_ss) & np.isfinite(d_ss) & np.isfinite(e_ss) & (b_ss > 0.0)
                     & (d_ss >= 0.0) & (e_ss >= 0.0))
    b_ss = np.where(static_ok, b_ss, 1.0)   # placeholders keep the arithmetic finite
    d_ss = np.where(static_ok, d_ss, 0.0)
    e_ss = np.where(static_ok, e_ss, 0.0)

    usable = recording.usable
    pair = usable[1:] & usable[:-1]
    reference, seebeck = recording.reference_c, recording.seebeck_v
    hx = recording.heat_exchanger_c[1:, None, None]
    with np.errstate(invalid='ignore'):
        # Distance from the static equilibrium (eq. 5) in volts, and the V_S increments.
        z1 = (hx + d_ss * recording.joule_a2[1:] + e_ss * recording.peltier_w[1:]
              - reference[:-1]) / b_ss + seebeck[:-1]
        z2 = seebeck[1:] - seebeck[:-1]
        y = reference[1:] - reference[:-1]
        s_ee, b0_ee, rank_deficient = _solve_2x2(
            _masked_sum(pair, z1, z1), _masked_sum(pair, z1, z2), _masked_sum(pair, z2, z2),
            _masked_sum(pair, z1, y), _masked_sum(pair, z2, y), options.rank_tolerance)
    samples = pair.sum(axis=0, dtype=np.int64)

    reason = np.zeros(recording.shape, dtype=np.uint8)
    _set_reason(reason, ~static_ok, FitFailure.STATIC_FAILED)
    _set_reason(reason, ~usable.any(axis=0), FitFailure.NO_VALID_SAMPLES)
    _set_reason(reason, samples < options.min_dynamic_samples, FitFailure.TOO_FEW_SAMPLES)
    moves = _masked_span(usable, seebeck) >= options.min_seebeck_span_v
    _set_reason(reason, ~moves | rank_deficient, FitFailure.NO_DYNAMIC_EXCITATION)
    _set_reason(reason, ~(np.isfinite(s_ee) & np.isfinite(b0_ee)), FitFailure.NOT_FINITE)

    # Start the refinement from a stable point even where the equation error is not.
    candidate = reason == FitFailure.NONE
    s_lo, s_hi = 1e-9 * b_ss, (1.0 - 1e-9) * b_ss
    s0 = np.where(candidate, np.clip(np.nan_to_num(s_ee), s_lo, s_hi), 0.5 * b_ss)
    b00 = np.where(candidate, np.nan_to_num(b0_ee), 0.0)
    ee_stable = candidate & (s_ee > 0.0) & (s_ee < b_ss)

    passes = _output_error_pass(recording, b_ss, d_ss, e_ss, s0, b00)
    ee_sse = np.where(ee_stable, passes.sse, np.inf)
    best_s, best_b0, best_sse, best = s0, b00, passes.sse, passes
    step_scale = np.ones(recording.shape)
    improved = np.zeros(recording.shape, dtype=np.bool_)
    for _ in range(options.output_error_iterations):
        ds, db0, singular = _solve_2x2(best.jtj11, best.jtj12, best.jtj22, best.jtr1,
                                       best.jtr2, 0.0)
        ds, db0 = np.where(singular, 0.0, ds), np.where(singular, 0.0, db0)
        relative = np.maximum(np.abs(ds) / np.abs(best_s), np.abs(db0) / (np.abs(best_b0) + 1.0))
        if not np.any(candidate & (step_scale * relative > 1e-10)):
            break   # converged: Gauss-Newton steps no longer move any fitted segment
        new_s = best_s + step_scale * ds
        for _ in range(60):   # keep the candidate stable (0 < s < b_ss): shorten its step
            outside = (new_s <= s_lo) | (new_s >= s_hi)
            if not np.any(outside):
                break
            step_scale = np.where(outside, 0.5 * step_scale, step_scale)
            new_s = best_s + step_scale * ds
        new_s = np.where((new_s <= s_lo) | (new_s >= s_hi), best_s, new_s)
        new_b0 = best_b0 + step_scale * db0
        trial = _output_error_pass(recording, b_ss, d_ss, e_ss, new_s, new_b0)
        better = trial.sse < best_sse
        improved |= better
        best_s, best_b0 = np.where(better, new_s, best_s), np.where(better, new_b0, best_b0)
        best_sse = np.where(better, trial.sse, best_sse)
        best = _Passes(*(np.where(better, new, old) for new, old in zip(trial, best, strict=True)))
        step_scale = np.where(better, 1.0, 0.5 * step_scale)

    # Where the equation error was unstable only a real improvement on the (clipped)
    # start counts; where it was stable any improvement is below its simulation error.
    refined = improved & (best_sse < ee_sse)
    s_fit = np.where(refined, best_s, s_ee)
    b0_fit = np.where(refined, best_b0, b0_ee)
    _set_reason(reason, ~(refined | ee_stable), FitFailure.UNSTABLE)
    failed = reason != FitFailure.NONE

    with np.errstate(invalid='ignore', divide='ignore'):
        prediction = s_fit * z1 + b0_fit * z2
        error = y - prediction
        sse_step = _masked_sum(pair, error, error)
        mean_y = _masked_sum(pair, y) / samples
        centred = y - mean_y
        increment_r2 = 1.0 - sse_step / _masked_sum(pair, centred, centred)
        one_step_rms = np.sqrt(sse_step / samples)
        sim_rms = np.sqrt(np.minimum(best_sse, ee_sse) / passes.samples)
        ee_rms = np.sqrt(ee_sse / passes.samples)

    def masked(values: FloatArray) -> FloatArray:
        return np.asarray(np.where(failed, np.nan, values), dtype=np.float64)

    method = np.where(refined, FitMethod.OUTPUT_ERROR, FitMethod.EQUATION_ERROR)
    return DynamicFit(
        b0_c_per_v=masked(b0_fit), b1_c_per_v=masked(s_fit - b0_fit),
        increment_r2=masked(increment_r2), one_step_rms_c=masked(one_step_rms),
        simulation_rms_c=masked(sim_rms),
        equation_error_simulation_rms_c=np.where(ee_stable, ee_rms, np.nan),
        samples=samples, method=method.astype(np.uint8), reason=reason)


def remaining_transient(recording: Recording, static: StaticFit,
                        dynamic: DynamicFit) -> FloatArray:
    """Return, per sample, how far the fitted model says the temperature still has to go, degC.

    ``T_C + d_ss P + e_ss Q + b_ss V_S - T_sim``: the static equilibrium (eq. 5 with the
    Peltier term) minus eq. 23 run open-loop on the recording from the measured start (as in
    the output-error fit). On a steady-state sample it is what the steady-state test let
    through: the tail of the last step (up to ``tau * max_rate_c_per_s``, ~0.15 degC at the
    defaults) and the lag behind a drifting T_C (``tau * dT_C/dt``). Shape (n, axes,
    segments); 0 for segments either fit failed for, and at unusable samples.
    """
    fitted = static.ok & dynamic.ok
    b_ss = np.where(fitted, static.b_ss_c_per_v, 1.0)
    d_ss = np.where(fitted, static.d_ss_c_per_a2, 0.0)
    e_ss = np.where(fitted, static.e_ss_c_per_w, 0.0)
    b0 = np.where(fitted, dynamic.b0_c_per_v, 0.0)
    s = np.where(fitted, dynamic.b0_c_per_v + dynamic.b1_c_per_v, 0.5)
    simulated = np.empty_like(recording.reference_c)
    _output_error_pass(recording, b_ss, d_ss, e_ss, s, b0, simulated)
    with np.errstate(invalid='ignore'):
        equilibrium = (recording.heat_exchanger_c[:, None, None] + d_ss * recording.joule_a2
                       + e_ss * recording.peltier_w + b_ss * recording.seebeck_v)
        transient = equilibrium - simulated
    keep = fitted & recording.usable & np.isfinite(transient)
    return np.asarray(np.where(keep, transient, 0.0), dtype=np.float64)


class Identification(NamedTuple):
    """Both fits of one recording, as :func:`identify` returns them."""

    static: StaticFit
    dynamic: DynamicFit
    rate_hz: float


def identify(recording: Recording,
             options: IdentificationOptions = IdentificationOptions()) -> Identification:
    """Run :func:`fit_static` then :func:`fit_dynamic` with its b_ss, d_ss, e_ss (lenient).

    Then, ``options.transient_refinements`` times, refit both with the steady samples
    corrected by :func:`remaining_transient` of the fits so far. Steady-state detection
    leaves a bias of a few hundredths of a degree (the tails of the steps, the lag behind
    T_C); d_ss and b_ss hardly notice, but e_ss, the least well determined of the three
    (Q is never far from a combination of P and V_S), moves by several percent: on the
    synthetic data of the tests one refinement takes its worst error from 7% to 0.7%.
    """
    static = fit_static(recording, options)
    dynamic = fit_dynamic(recording, static.b_ss_c_per_v, static.d_ss_c_per_a2,
                          static.e_ss_c_per_w, options)
    for _ in range(options.transient_refinements):
        if not np.any(static.ok & dynamic.ok):
            break
        transient = remaining_transient(recording, static, dynamic)
        static = fit_static(recording, options, transient_c=transient)
        dynamic = fit_dynamic(recording, static.b_ss_c_per_v, static.d_ss_c_per_a2,
                              static.e_ss_c_per_w, options)
    return Identification(static, dynamic, recording.rate_hz)
