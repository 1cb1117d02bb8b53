"""The calibration excitation program: open-loop duty steps and rests for every segment.

What offline identification (ted_array_driver/core/identification/) needs from a recording:

* steady-state plateaus at several heating *and* cooling duties, for the static fit (seed
  eq. 5): with heating states alone P and V_S are nearly collinear and b_ss, d_ss cannot be
  told apart;
* rich transients (random duty steps of random length, through the phase transitions), for
  the dynamic fit (seed eq. 23).

Every segment runs the same levels in its own seeded order, so that the heat exchanger
sees an even load and no two segments' inputs are correlated. The driver plays the program
through its safety gate (no heating at or above the temperature limit), so it cannot drive
a TED past its limits whatever the levels.

Arrays have the array shape (axes, segments_per_axis); a schedule has shape
(steps, axes, segments_per_axis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.errors import ConfigError
from ted_array_driver.core.geometry import ArrayShape
from ted_array_driver.core.protocol import BOARD_MAX_DUTY

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ExcitationParams:
    """The program's shape.

    plateau_s: length of each constant-duty plateau, s (about 5 time constants).
    heat_levels, cool_levels: plateau duties (positive heats, negative cools).
    transient_s: length of the random-step part, s.
    hold_s: range of the random steps' lengths, s.
    transient_duty: range of the random steps' duties.
    rest_s: duty 0 at the start and the end, s.
    """

    plateau_s: float = 25.0
    heat_levels: tuple[float, ...] = (0.12, 0.22, 0.32, 0.40, 0.48)
    cool_levels: tuple[float, ...] = (-0.15, -0.35)
    transient_s: float = 90.0
    hold_s: tuple[float, float] = (0.2, 2.5)
    transient_duty: tuple[float, float] = (-0.5, 0.6)
    rest_s: float = 5.0

    def __post_init__(self) -> None:
        numbers = (self.plateau_s, self.transient_s, self.rest_s, *self.hold_s,
                   *self.transient_duty, *self.heat_levels, *self.cool_levels)
        if not all(math.isfinite(v) for v in numbers):
            raise ConfigError('excitation parameters must be finite')
        if self.plateau_s <= 0.0 or self.transient_s < 0.0 or self.rest_s < 0.0:
            raise ConfigError('excitation durations must be positive')
        if not 0.0 < self.hold_s[0] <= self.hold_s[1]:
            raise ConfigError(f'hold_s must be an increasing positive range, got {self.hold_s}')
        levels = (*self.heat_levels, *self.cool_levels, *self.transient_duty)
        if any(abs(v) > BOARD_MAX_DUTY for v in levels):
            raise ConfigError("excitation duties must lie within the boards' range "
                              f'-{BOARD_MAX_DUTY:g}..{BOARD_MAX_DUTY:g}')
        if not self.heat_levels or not self.cool_levels:
            raise ConfigError('the static fit needs heating and cooling plateaus')

    @property
    def duration_s(self) -> float:
        """Length of the whole program, s."""
        plateaus = len(self.heat_levels) + len(self.cool_levels)
        return 2 * self.rest_s + plateaus * self.plateau_s + self.transient_s


class ExcitationProgram:
    """A precomputed duty schedule for every segment at the estimation rate."""

    def __init__(self, shape: ArrayShape, rate_hz: float,
                 params: ExcitationParams | None = None, seed: int = 0) -> None:
        self.params = params or ExcitationParams()
        self.rate_hz = float(rate_hz)
        p = self.params
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0xE7C]))
        size = shape.size
        per_plateau = int(round(p.plateau_s * rate_hz))
        rest = np.zeros((int(round(p.rest_s * rate_hz)), size))
        levels = np.array(p.heat_levels + p.cool_levels)
        # Each segment visits the levels in its own order: independent inputs, even load.
        order = np.argsort(rng.random((size, levels.size)), axis=1)
        plateaus = np.repeat(levels[order].T, per_plateau, axis=0)
        transients = self._random_steps(rng, int(round(p.transient_s * rate_hz)), size)
        schedule = np.concatenate([rest, plateaus, transients, rest])
        self._schedule = schedule.reshape(-1, *shape.shape)
        self._plateau_end = rest.shape[0] + plateaus.shape[0]
        self._transient_end = self._plateau_end + transients.shape[0]
        self._plateaus = levels.size

    def _random_steps(self, rng: np.random.Generator, steps: int, size: int) -> FloatArray:
        p = self.params
        out = np.empty((steps, size))
        lo, hi = (max(1, int(round(h * self.rate_hz))) for h in p.hold_s)
        for segment in range(size):   # construction only, not the hot path
            t = 0
            while t < steps:
                hold = int(rng.integers(lo, hi + 1))
                out[t:t + hold, segment] = rng.uniform(*p.transient_duty)
                t += hold
        return out

    @property
    def steps(self) -> int:
        """Number of cycles of the program."""
        return int(self._schedule.shape[0])

    @property
    def duration_s(self) -> float:
        """Length of the program, s."""
        return self.steps / self.rate_hz

    def duty(self, step: int) -> FloatArray:
        """Return the duty of every segment at cycle ``step`` (0 after the end)."""
        out: FloatArray = (self._schedule[step].copy() if 0 <= step < self.steps
                           else np.zeros(self._schedule.shape[1:]))
        return out

    def step_name(self, step: int) -> str:
        """Name the part of the program that cycle ``step`` belongs to (for feedback)."""
        rest = int(round(self.params.rest_s * self.rate_hz))
        if step < rest:
            return 'rest'
        if step < self._plateau_end:
            plateau = (step - rest) // int(round(self.params.plateau_s * self.rate_hz))
            return f'plateau {plateau + 1}/{self._plateaus}'
        if step < self._transient_end:
            return 'transients'
        return 'rest' if step < self.steps else 'done'
