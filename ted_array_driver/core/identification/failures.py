"""Per-segment outcome codes of the fits: why a segment failed, how e_ss and b0, b1 were got.

Failures are data: each fit carries a per-segment :class:`FitFailure` code (``NONE`` when
fitted), and :func:`require_fitted` turns failures into a :class:`CalibrationError` that names
the segments.
"""

from __future__ import annotations

from enum import IntEnum
from typing import ClassVar, Protocol, TypeVar

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import BoolArray, CodeArray
from ted_array_driver.core.errors import CalibrationError


class _Described(IntEnum):
    """An IntEnum whose members carry the text that says what they mean, for messages.

    Members are written ``NAME = value, 'text'``; a lookup by value (``FitFailure(3)``)
    passes the value alone.
    """

    description: str

    def __new__(cls, value: int, description: str = '') -> _Described:
        member = int.__new__(cls, value)
        member._value_ = value
        member.description = description
        return member


class FitFailure(_Described):
    """Why a segment could not be fitted (values of the ``reason`` arrays, dtype uint8)."""

    NONE = 0, 'fitted'
    NO_VALID_SAMPLES = 1, 'no valid samples'
    NO_STEADY_STATE = 2, 'no steady-state windows'
    TOO_FEW_SAMPLES = 3, 'too few samples'
    NO_STATIC_EXCITATION = 4, ('no excitation: the steady-state windows do not span different '
                               'P and V_S')
    NO_DYNAMIC_EXCITATION = 5, 'no excitation: V_S does not move enough'
    NOT_FINITE = 6, 'the least-squares solution is not finite'
    OUT_OF_RANGE = 7, 'fitted b_ss <= 0 or d_ss < 0'
    STATIC_FAILED = 8, 'no valid b_ss, d_ss, e_ss to fit the dynamics with'
    UNSTABLE = 9, 'fitted model unstable: b0 + b1 not in (0, b_ss)'
    PELTIER_NEGATIVE = 10, ('fitted e_ss clearly negative: check the sign of Q = i * duty * '
                            'V_S (duty > 0 heats, V_S > 0 hot side up), or fit without the '
                            'Peltier term')


class PeltierTerm(_Described):
    """How a segment's e_ss was obtained (values of the ``peltier_term`` arrays, uint8).

    e_ss is a thermal resistance and is fitted under ``e_ss >= 0``. Every code but FITTED
    leaves e_ss = 0, and then b_ss, d_ss are the seed's two-regressor fit of eq. 5.
    """

    FITTED = 0, 'e_ss fitted'
    """Fitted with P and V_S (three regressors)."""
    OFF = 1, 'no Peltier term (e_ss = 0)'
    """Not in the model: ``peltier_term=False``, or not fitted (fallback parameters)."""
    NOT_SEPARABLE = 2, 'e_ss = 0: Q is not separable from P and V_S on the steady states'
    """Q is too small or too nearly a combination of P and V_S on the steady states to be
    told apart: e_ss = 0 rather than an ill-conditioned fit (the seed's model)."""
    CONSTRAINED = 3, 'e_ss = 0: the unconstrained fit was slightly negative'
    """The unconstrained fit gave a slightly negative e_ss (within the tolerance): the
    least-squares solution under e_ss >= 0 is e_ss = 0, i.e. the two-regressor fit."""
    DROPPED = 4, ('e_ss = 0: with it b_ss or d_ss left the physical range (the '
                  'two-regressor fit)')
    """With the term the fit left the physical range (b_ss <= 0 or d_ss < 0: Q traded
    against P and V_S) while the two-regressor fit is inside it: e_ss = 0, the seed's
    model, rather than a refused segment."""
    NEGATIVE = 5, ('e_ss = 0: fitted clearly negative on this segment only (Q weakly '
                   'excited; the two-regressor fit)')
    """The unconstrained e_ss was below -tolerance on a few segments only: a wrong sign of Q
    would be array-wide (the driver computes Q alike for all), so the term is taken as
    not identified there and dropped (:attr:`FitFailure.PELTIER_NEGATIVE` when it is on
    many)."""
    PRIOR = 6, ("b_ss, d_ss regularised toward the array's fitted segments, e_ss their "
                'median (the steady states did not tell P from V_S well enough)')
    """The steady states cannot separate d_ss from b_ss (too few windows, or all at nearly
    proportional P and V_S), so the two-regressor fit is missing, out of range or
    ill-conditioned (``min_static_separation``): e_ss is
    the median over the segments of the same recording fitted with the more common model,
    and b_ss, d_ss are fitted on the segment's steady states with a prior, those segments'
    median and spread (kept only if in range and with a small residual:
    ``max_prior_rms_c``)."""


class FitMethod(IntEnum):
    """Which estimate of b0, b1 a segment's calibration holds (``method`` arrays, uint8)."""

    EQUATION_ERROR = 0
    """Linear least squares on the one-step prediction error."""
    OUTPUT_ERROR = 1
    """Gauss-Newton refinement on the open-loop simulation error."""
    FALLBACK = 2
    """Not fitted; filled in from fallback parameters (see calibration.Calibration)."""


def set_reason(reason: CodeArray, where: npt.ArrayLike, code: FitFailure) -> None:
    """Record ``code`` where ``where`` and no earlier reason is recorded."""
    reason[np.asarray(where, dtype=np.bool_) & (reason == FitFailure.NONE)] = code


class FitResult:
    """What the results of the fits share: the lines naming the segments not fitted.

    ``reason`` holds a :class:`FitFailure` code per segment, uint8, shape (axes, segments).
    """

    kind: ClassVar[str]
    reason: CodeArray

    @property
    def ok(self) -> BoolArray:
        """Segments fitted."""
        return np.asarray(self.reason == FitFailure.NONE)

    def failures(self) -> list[str]:
        """Return 'axis A segment S: <failure> (<note>)' for every segment not fitted."""
        lines = []
        for axis, segment in np.argwhere(self.reason != FitFailure.NONE):
            failure = FitFailure(int(self.reason[axis, segment]))
            note = self.failure_note(int(axis), int(segment))
            lines.append(f'axis {int(axis)} segment {int(segment)}: {failure.description} '
                         f'({note})')
        return lines

    def failure_note(self, axis: int, segment: int) -> str:
        """Return the note of a segment's failure line, e.g. the samples the fit had."""
        raise NotImplementedError


class Fit(Protocol):
    """What :func:`require_fitted` needs of a fit result."""

    kind: str
    reason: CodeArray

    def failures(self) -> list[str]: ...


FitT = TypeVar('FitT', bound=Fit)


def require_fitted(fit: FitT) -> FitT:
    """Return ``fit`` if every segment was fitted, else raise CalibrationError naming them."""
    lines = fit.failures()
    if lines:
        total = fit.reason.size
        raise CalibrationError(
            f'{fit.kind} fit failed for {len(lines)} of {total} segments:\n  '
            + '\n  '.join(lines))
    return fit
