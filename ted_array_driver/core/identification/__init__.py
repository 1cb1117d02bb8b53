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

from typing import NamedTuple

import numpy as np

from ted_array_driver.core.identification.arx_fit import (
    DynamicFit,
    fit_dynamic,
    remaining_transient,
)
from ted_array_driver.core.identification.failures import (
    FitFailure,
    FitMethod,
    PeltierTerm,
    require_fitted,
)
from ted_array_driver.core.identification.options import (
    DEFAULT_OPTIONS,
    IdentificationOptions,
)
from ted_array_driver.core.identification.recording import Recording
from ted_array_driver.core.identification.static_fit import SIMPLIFIED, StaticFit, fit_static
from ted_array_driver.core.identification.steady import (
    SteadyState,
    SteadyStateCriteria,
    detect_steady_state,
)

__all__ = [
    'DynamicFit',
    'FitFailure',
    'FitMethod',
    'Identification',
    'IdentificationOptions',
    'SIMPLIFIED',
    'PeltierTerm',
    'Recording',
    'StaticFit',
    'SteadyState',
    'SteadyStateCriteria',
    'detect_steady_state',
    'fit_dynamic',
    'fit_static',
    'identify',
    'remaining_transient',
    'require_fitted',
]


class Identification(NamedTuple):
    """Both fits of one recording, as :func:`identify` returns them."""

    static: StaticFit
    dynamic: DynamicFit
    rate_hz: float


def identify(recording: Recording,
             options: IdentificationOptions = DEFAULT_OPTIONS) -> Identification:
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
