"""Identify a whole calibration from a recording: the fits, the failures, the fallbacks.

What the ``calibrate`` tool does once its bag is read and aligned, without files or a
command line: :func:`calibrate_recording`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ted_array_driver.core.calibration_file import Calibration, WireCalibration
from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.estimation import (
    DEFAULT_MAX_HOLD_S,
    EstimatorParams,
    seed_params,
    simulate,
)
from ted_array_driver.core.estimation.thermal import FAST_GRADIENT_SHARE
from ted_array_driver.core.estimation.uncertainty import uncertainty_prior
from ted_array_driver.core.estimation.wire import WireParams, simulate_wire, wire_prior
from ted_array_driver.core.geometry import ArrayShape
from ted_array_driver.core.identification import (
    FitFailure,
    Identification,
    IdentificationOptions,
    Recording,
    identify,
)
from ted_array_driver.core.identification.fast_peltier_fit import (
    fast_part,
    fit_wire_and_share,
    gradient_part,
)
from ted_array_driver.core.identification.uncertainty_fit import fit_uncertainty


def failure_items(identification: Identification) -> list[str]:
    """Return 'axis A segment S: reason' for every segment not fitted (the first failure)."""
    static, dynamic = identification.static, identification.dynamic
    items = []
    failed = ~(static.ok & dynamic.ok)
    for axis, segment in np.argwhere(failed):
        a, s = int(axis), int(segment)
        if not static.ok[a, s]:
            reason = FitFailure(int(static.reason[a, s]))
        else:
            reason = FitFailure(int(dynamic.reason[a, s]))
        items.append(f'axis {a} segment {s}: {reason.description}')
    return items


def listed(items: Sequence[str], limit: int = 12) -> str:
    shown = '; '.join(items[:limit])
    return shown + (f'; and {len(items) - limit} more' if len(items) > limit else '')


def calibrate_recording(recording: Recording, source: str, allow_partial: bool,
                        options: IdentificationOptions | None = None,
                        ) -> tuple[Calibration, Identification, list[str]]:
    """Identify a calibration; return it, the identification and the fallback items.

    Raises:
        CalibrationError: too little data, or segments not fitted (named) without
            ``allow_partial``, or no segment fitted at all.

    """
    identification = identify(recording, options or IdentificationOptions())
    items = failure_items(identification)
    total = recording.shape[0] * recording.shape[1]
    if len(items) == total:
        raise CalibrationError(f'no segment could be fitted: {listed(items, 6)}')
    if items and not allow_partial:
        raise CalibrationError(
            f'{len(items)} of {total} segments could not be fitted: {listed(items)} '
            '(--allow-partial keeps the seed values for them)')
    fallback = seed_params(ArrayShape(*recording.shape), recording.rate_hz) if items else None
    calibration = Calibration.from_identification(identification, source, fallback=fallback)
    calibration = calibration.with_wire(fit_wire_stage(recording, calibration.params))
    return calibration, identification, items


def fit_wire_stage(recording: Recording, params: EstimatorParams,
                   prior: WireParams | None = None) -> WireCalibration:
    """Fit the wire stage's contact times and branch shifts, then the estimate's uncertainty.

    The face is eq. 23 run open-loop with ``params`` on the recording's readings, with the
    gradient's fast part at FAST_GRADIENT_SHARE and the Peltier work's
    (:class:`~ted_array_driver.core.estimation.thermal.FastPeltier`), as the driver runs
    it, the Peltier work's share fitted with the wire
    (:mod:`~ted_array_driver.core.identification.fast_peltier_fit`); ``prior`` defaults to
    the data sheet's (Flexinol 70 degC, the driver's default transformation temperatures).
    The uncertainty's variance model is fitted to the thermal estimate's residuals with the
    fitted wire (:mod:`~ted_array_driver.core.identification.uncertainty_fit`). Never raises
    for lack of data: such a segment keeps the prior, with its reason
    (:mod:`~ted_array_driver.core.identification.wire_fit`).
    """
    shape = ArrayShape(*recording.shape)
    eq23 = simulate(params, recording.heat_exchanger_c, recording.joule_a2,
                    recording.seebeck_v, recording.usable, DEFAULT_MAX_HOLD_S,
                    peltier_w=recording.peltier_w)
    face = eq23.temp_c
    drive = face + FAST_GRADIENT_SHARE * gradient_part(params, face, eq23.seebeck_v)
    fast = fast_part(params, face, recording.peltier_w)
    fitted = fit_wire_and_share(drive, fast, recording.reference_c, recording.usable,
                                prior or wire_prior(shape), recording.rate_hz)
    estimate, _ = simulate_wire(fitted.wire.params, drive + fitted.share * fast,
                                recording.rate_hz)
    sigma = fit_uncertainty(estimate, face, recording.reference_c, recording.usable,
                            recording.rate_hz, uncertainty_prior(shape))
    return WireCalibration.from_fit(fitted.wire, sigma.params, fitted.share,
                                    FAST_GRADIENT_SHARE)
