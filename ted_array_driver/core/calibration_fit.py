"""Identify a whole calibration from a recording: the fits, the failures, the fallbacks.

What the ``calibrate`` tool does once its bag is read and aligned, without files or a
command line: :func:`calibrate_recording`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ted_array_driver.core.calibration_file import Calibration
from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.estimation import seed_params
from ted_array_driver.core.geometry import ArrayShape
from ted_array_driver.core.identification import (
    FitFailure,
    Identification,
    IdentificationOptions,
    Recording,
    identify,
)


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
    return calibration, identification, items
