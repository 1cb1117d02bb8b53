"""Segmented binary control: which segments of a tendon are hot, their phases and setpoints.

A tendon's displacement is set by how many of its segments are austenite (hot). Given a goal
of k hot segments per axis, the planner decides which k (keeping already-hot ones hot, and
switching the warmest cold ones or the coolest hot ones first), tracks each segment's phase
with hysteresis around the alloy's transformation temperatures, and chooses each segment's
temperature setpoint:

* ``standby`` strategy: a segment on its way is driven to the full hot (cold) setpoint until
  its estimate crosses Af + margin (Mf - margin); from then on it idles at a standby setpoint
  inside the hysteresis loop, hot ones just above Ms, cold ones just below As, so that the
  next flip only needs to cross the loop, not the whole range.
* ``naive`` strategy (for comparison): fixed order (segment 0 first), full hot/cold setpoints
  all the time.

Arrays have the array shape (axes, segments_per_axis); per-axis arrays shape (axes,).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, IntEnum

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import BoolArray, FloatArray
from ted_array_driver.core.checks import require_range
from ted_array_driver.core.errors import ConfigError

IntArray = npt.NDArray[np.int64]


class Phase(IntEnum):
    """Reported segment phase; the values are ArrayState's PHASE_* constants."""

    COLD = 0
    HEATING = 1
    HOT = 2
    COOLING = 3
    FAULT = 4


class Strategy(str, Enum):
    """How goals become hot/cold assignments and setpoints."""

    STANDBY = 'standby'
    NAIVE = 'naive'


# Physical state tracked with hysteresis (not reported directly).
_UNKNOWN, _COLD, _HOT = 0, 1, 2

#: A segment assigned hot keeps its assignment through a fault this short, s: a stale board
#: or a bridged gap must not make the planner hand the segment's work to another one and
#: back (each switch is a flip). A fault that lasts longer releases it.
RELEASE_AFTER_S = 0.5


@dataclass(frozen=True)
class SegmentParams:
    """Transformation temperatures of the alloy and the planner's setpoints, degC.

    mf_c < ms_c < as_c < af_c: martensite finish/start, austenite start/finish.
    margin_c: a segment counts as hot above af_c + margin_c, as cold below mf_c - margin_c.
    hot_setpoint_c / cold_setpoint_c: targets while heating / cooling through the loop.
    standby_margin_c: idle hot segments are held at ms_c + standby_margin_c, idle cold ones
    at as_c - standby_margin_c (standby strategy).
    dwell_s: a threshold counts as crossed once the estimate has stayed beyond it this long;
    it covers the estimate's lead over the wire in fast transients (and its latent heat),
    so that a segment declared hot has really transformed.
    phase_sigma: where the estimate has a 1-sigma uncertainty (the ``thermal`` estimator's)
    and this is > 0, the sigmas replace the dwell: a threshold counts as crossed once the
    estimate is beyond it by this many of them, at once. A transient's error moves the
    threshold instead of a fixed wait. Without a sigma (NaN: ``arx``, another
    feedback, or an estimate held through missing readings) the dwell applies.
    """

    mf_c: float = 42.0
    ms_c: float = 52.0
    as_c: float = 68.0
    af_c: float = 78.0
    margin_c: float = 3.0
    hot_setpoint_c: float = 90.0
    cold_setpoint_c: float = 32.0
    standby_margin_c: float = 5.0
    dwell_s: float = 0.3
    phase_sigma: float = 2.0
    strategy: Strategy = Strategy.STANDBY

    def __post_init__(self) -> None:
        require_range(self, ('mf_c', 'ms_c', 'as_c', 'af_c', 'hot_setpoint_c', 'cold_setpoint_c'))
        require_range(self, ('margin_c', 'standby_margin_c', 'dwell_s', 'phase_sigma'), 0.0)
        if not self.mf_c < self.ms_c < self.as_c < self.af_c:
            raise ConfigError('transformation temperatures must satisfy Mf < Ms < As < Af, got '
                              f'{self.mf_c}, {self.ms_c}, {self.as_c}, {self.af_c}')
        if self.cold_setpoint_c >= self.hot_setpoint_c:
            raise ConfigError(f'cold setpoint {self.cold_setpoint_c} degC must be below the hot '
                              f'setpoint {self.hot_setpoint_c} degC')
        if self.hot_setpoint_c <= self.hot_threshold_c:
            raise ConfigError(f'hot setpoint {self.hot_setpoint_c} degC must be above Af + '
                              f'margin = {self.hot_threshold_c} degC, or segments never get hot')
        if self.cold_setpoint_c >= self.cold_threshold_c:
            raise ConfigError(f'cold setpoint {self.cold_setpoint_c} degC must be below Mf - '
                              f'margin = {self.cold_threshold_c} degC, or segments never get cold')
        if self.standby_hot_c >= self.standby_cold_c:
            raise ConfigError('standby margin too large: the hot standby (Ms + margin) must stay '
                              'below the cold standby (As - margin)')

    @property
    def transformation_c(self) -> tuple[float, float, float, float]:
        """(Mf, Ms, As, Af), degC: the alloy's transformation temperatures."""
        return (self.mf_c, self.ms_c, self.as_c, self.af_c)

    @property
    def hot_threshold_c(self) -> float:
        """Above this estimate a segment is hot (austenite)."""
        return self.af_c + self.margin_c

    @property
    def cold_threshold_c(self) -> float:
        """Below this estimate a segment is cold (martensite)."""
        return self.mf_c - self.margin_c

    @property
    def standby_hot_c(self) -> float:
        """Idle setpoint of a hot segment, just above Ms."""
        return self.ms_c + self.standby_margin_c

    @property
    def standby_cold_c(self) -> float:
        """Idle setpoint of a cold segment, just below As."""
        return self.as_c - self.standby_margin_c


@dataclass(frozen=True)
class Plan:
    """The planner's output for one cycle.

    want_hot: (axes, segs) bool, segments assigned hot. phase: (axes, segs) Phase values.
    setpoint_c: (axes, segs) degC, NaN for faulted segments. hot_segments: (axes,) segments
    physically hot now. reachable: (axes,) bool, False where too few healthy segments remain
    for the goal. reached: (axes,) bool, the axis has its goal and no segment in transit.
    """

    want_hot: BoolArray
    phase: npt.NDArray[np.uint8]
    setpoint_c: FloatArray
    hot_segments: IntArray
    reachable: BoolArray
    reached: BoolArray


class SegmentPlanner:
    """Turns per-axis hot-segment goals into per-segment assignments, phases and setpoints."""

    def __init__(self, shape: tuple[int, int], params: SegmentParams) -> None:
        self.shape = shape
        self.params = params
        self.goal = np.zeros(shape[0], dtype=np.int64)
        self._want_hot = np.zeros(shape, dtype=bool)
        self._state = np.full(shape, _UNKNOWN, dtype=np.int8)
        self._unhealthy_s = np.zeros(shape)  # how long a segment has been faulted
        self._above_s = np.zeros(shape)    # how long the estimate has been beyond a threshold
        self._below_s = np.zeros(shape)

    def set_params(self, params: SegmentParams) -> None:
        """Swap thresholds, setpoints or strategy; assignments and phases are kept."""
        self.params = params

    def set_goals(self, axes: npt.ArrayLike, hot_segments: npt.ArrayLike) -> None:
        """Set the goal of the given axes (the caller has validated ranges)."""
        axis_idx = np.asarray(axes, dtype=np.int64)
        counts = np.asarray(hot_segments, dtype=np.int64)
        if axis_idx.shape != counts.shape or axis_idx.ndim != 1:
            raise ValueError('axes and hot_segments must be 1-D arrays of equal length')
        if np.any((axis_idx < 0) | (axis_idx >= self.shape[0])):
            raise ValueError(f'axis out of range 0..{self.shape[0] - 1}')
        if np.any((counts < 0) | (counts > self.shape[1])):
            raise ValueError(f'hot segment count out of range 0..{self.shape[1]}')
        self.goal[axis_idx] = counts

    def hold(self, axes: npt.ArrayLike) -> IntArray:
        """Make the given axes keep the segments that are hot now; return their counts.

        The goal of each axis becomes its number of hot segments and exactly those stay
        assigned hot: segments in transit go back (a heating one cools, a cooling one is
        re-heated), so the count does not change. Used when an action goal ends unfinished.
        """
        axis_idx = np.asarray(axes, dtype=np.int64)
        if axis_idx.ndim != 1 or np.any((axis_idx < 0) | (axis_idx >= self.shape[0])):
            raise ValueError(f'axes must be a 1-D array within 0..{self.shape[0] - 1}')
        hot = self._state[axis_idx] == _HOT
        self._want_hot[axis_idx] = hot
        counts: IntArray = np.count_nonzero(hot, axis=1).astype(np.int64)
        self.goal[axis_idx] = counts
        return counts

    def update(self, temp_c: FloatArray, healthy: BoolArray, dt_s: float = 0.0,
               sigma_c: FloatArray | None = None) -> Plan:
        """Advance phases from the estimates and re-plan assignments and setpoints.

        temp_c: (axes, segs) temperature feedback, degC (NaN = unknown). healthy: (axes, segs)
        bool, segments that can be controlled (valid estimate, no channel fault, board ok).
        dt_s: time since the last update, s (for the dwell time). sigma_c: (axes, segs) the
        feedback's 1 sigma, degC, or None (NaN: none; the dwell then applies there).
        """
        p = self.params
        known = np.isfinite(temp_c) & healthy
        band: FloatArray | float
        dwell: FloatArray | float
        if sigma_c is None or not p.phase_sigma:
            band, dwell = 0.0, p.dwell_s
        else:
            band = p.phase_sigma * np.nan_to_num(sigma_c, nan=0.0)
            dwell = np.where(np.isfinite(sigma_c), 0.0, p.dwell_s)
        with np.errstate(invalid='ignore'):
            above = known & (temp_c - band >= p.hot_threshold_c)
            below = known & (temp_c + band <= p.cold_threshold_c)
        self._above_s = np.where(above, self._above_s + dt_s, 0.0)
        self._below_s = np.where(below, self._below_s + dt_s, 0.0)
        self._state[above & (self._above_s >= dwell)] = _HOT
        self._state[below & (self._below_s >= dwell)] = _COLD
        # A segment we could not observe has an unknown physical state until it crosses a
        # threshold again.
        self._state[~known] = _UNKNOWN
        self._unhealthy_s = np.where(healthy, 0.0, self._unhealthy_s + dt_s)
        self._assign(temp_c, healthy, healthy | (self._unhealthy_s < RELEASE_AFTER_S))

        want = self._want_hot
        state = self._state
        phase = np.where(want, np.where(state == _HOT, Phase.HOT, Phase.HEATING),
                         np.where(state == _COLD, Phase.COLD, Phase.COOLING)).astype(np.uint8)
        phase[~healthy] = Phase.FAULT

        if p.strategy is Strategy.STANDBY:
            setpoint = np.where(
                want, np.where(state == _HOT, p.standby_hot_c, p.hot_setpoint_c),
                np.where(state == _COLD, p.standby_cold_c, p.cold_setpoint_c))
        else:
            setpoint = np.where(want, p.hot_setpoint_c, p.cold_setpoint_c)
        setpoint = setpoint.astype(np.float64)
        setpoint[~healthy] = np.nan

        hot_now = np.count_nonzero((state == _HOT) & healthy, axis=1)
        in_transit = np.count_nonzero(
            (phase == Phase.HEATING) | (phase == Phase.COOLING), axis=1)
        reachable = np.count_nonzero(healthy, axis=1) >= self.goal
        reached = (hot_now == self.goal) & (in_transit == 0) & (
            np.count_nonzero(want & healthy, axis=1) == self.goal)
        return Plan(want_hot=want.copy(), phase=phase, setpoint_c=setpoint,
                    hot_segments=hot_now.astype(np.int64), reachable=reachable, reached=reached)

    def _assign(self, temp_c: FloatArray, healthy: BoolArray, keep: BoolArray) -> None:
        """Choose, per axis, which segments are wanted hot so that their count meets the goal.

        healthy: segments that may take a new assignment; keep: segments that keep theirs
        (healthy, or faulted for less than RELEASE_AFTER_S).
        """
        want = self._want_hot
        # A segment faulted for long cannot be held hot: release it so a healthy one can take
        # over.
        want &= keep
        if self.params.strategy is Strategy.NAIVE:
            # Fixed order among the usable segments: the first k are hot.
            rank = np.cumsum(keep, axis=1)
            want[:] = keep & (rank <= self.goal[:, None])
            return
        have = np.count_nonzero(want, axis=1)
        need = self.goal - have
        if not np.any(need):
            return
        # Rank candidates by temperature: for adding, warmest healthy cold ones first; for
        # removing, coolest hot ones first. Unknown temperatures go last.
        temp = np.where(np.isfinite(temp_c), temp_c, np.nan)
        add_key = np.where(healthy & ~want, -np.nan_to_num(temp, nan=-1e9), np.inf)
        remove_key = np.where(want, np.nan_to_num(temp, nan=1e9), np.inf)
        for axis in np.flatnonzero(need):      # at most one pass per axis whose goal changed
            n = int(need[axis])
            if n > 0:
                order = np.argsort(add_key[axis], kind='stable')
                picks = [i for i in order[:n] if np.isfinite(add_key[axis, i])]
                want[axis, picks] = True
            else:
                order = np.argsort(remove_key[axis], kind='stable')
                want[axis, order[:-n]] = False
