"""Array shape shared by every module: (axes, segments_per_axis), row-major.

A flat index over the array is ``axis * segments_per_axis + segment``; every per-segment
array in the core has shape ``(axes, segments_per_axis)`` and every per-axis array shape
``(axes,)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

#: Tendon axes of the hand, one dsPIC board each.
AXES = 12
#: TEDs (segments) along each tendon's wire.
SEGMENTS_PER_AXIS = 8
#: Rate at which the boards drive the PWM and sample the Seebeck voltage, Hz (seed, sec. 2.1).
SAMPLE_RATE_HZ = 200.0


@dataclass(frozen=True)
class ArrayShape:
    """Shape of a TED array."""

    axes: int = AXES
    segments_per_axis: int = SEGMENTS_PER_AXIS

    def __post_init__(self) -> None:
        if not 1 <= self.axes <= 64:
            raise ValueError(f'axes must be in 1..64, got {self.axes}')
        if not 1 <= self.segments_per_axis <= 8:
            raise ValueError(f'segments_per_axis must be in 1..8, got {self.segments_per_axis}')

    @property
    def shape(self) -> tuple[int, int]:
        """The numpy shape of a per-segment array."""
        return (self.axes, self.segments_per_axis)

    @property
    def size(self) -> int:
        """Number of segments."""
        return self.axes * self.segments_per_axis

    def full(self, value: float) -> npt.NDArray[np.float64]:
        """Return a per-segment float array filled with ``value``."""
        return np.full(self.shape, value, dtype=np.float64)

    def check(self, name: str, array: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Return ``array`` as float64 of the per-segment shape, or raise ValueError."""
        out = np.asarray(array, dtype=np.float64)
        if out.shape != self.shape:
            raise ValueError(f'{name} must have shape {self.shape}, got {out.shape}')
        return out


DEFAULT_SHAPE = ArrayShape()
