"""Per-segment outcome codes of the fits: why a segment failed, how e_ss and b0, b1 were got.

Failures are data: each fit carries a per-segment :class:`FitFailure` code (``NONE`` when
fitted), and :func:`require_fitted` turns failures into a :class:`CalibrationError` that names
the segments.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import IntEnum
from typing import Protocol, TypeVar

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import CodeArray
from ted_array_driver.core.errors import CalibrationError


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


def set_reason(reason: CodeArray, where: npt.ArrayLike, code: FitFailure) -> None:
    """Record ``code`` where ``where`` and no earlier reason is recorded."""
    reason[np.asarray(where, dtype=np.bool_) & (reason == FitFailure.NONE)] = code


def failure_lines(reason: CodeArray, detail: Callable[[int, int], str]) -> list[str]:
    """Return 'axis A segment S: <failure> (<detail>)' for every segment not fitted.

    ``detail(axis, segment)`` returns the parenthesised note, e.g. the samples used.
    """
    lines = []
    for axis, segment in np.argwhere(reason != FitFailure.NONE):
        failure = FitFailure(int(reason[axis, segment]))
        note = detail(int(axis), int(segment))
        lines.append(f'axis {int(axis)} segment {int(segment)}: {failure.description} ({note})')
    return lines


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
