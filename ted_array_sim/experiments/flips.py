"""Flip times of segmented binary control on the simulated hand, standby vs naive strategy.

The driver core runs against the simulator in one process (:mod:`ted_array_sim.experiments.hand`)
and is judged on the simulator's truth.

**Flip times** (segmented binary control, ted_array_driver/core/segments.py). The whole hand is
first left idle with every goal 0 for ``settle_s`` (so the standby strategy's idle segments
sit at their standby setpoint, As - margin); then each chosen tendon in turn is stepped
0 -> 8 hot segments, left ``step_s``, stepped 8 -> 0 and left ``step_s`` again. A segment's
flip time runs from the goal change to the first driver cycle at which the segment is in
its target phase: on the truth, austenite fraction > 0.95 (hot) or < 0.05 (cold); on the
driver's reported phase, HOT or COLD (which adds the planner's dwell time and the margin
past Af / Mf). A segment that does not get there within ``step_s`` has no flip time (NaN),
and counts as slower than any that did.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import BoolArray, FloatArray
from ted_array_driver.core.cycle_state import CycleState
from ted_array_driver.core.estimation import EstimatorParams
from ted_array_driver.core.geometry import SEGMENTS_PER_AXIS
from ted_array_driver.core.segments import Phase
from ted_array_sim.experiments.hand import COLD_FRACTION, HOT_FRACTION, SIM_SEED, hand_loopback
from ted_array_sim.loopback import Loopback


@dataclass(frozen=True, eq=False)
class TendonTrace:
    """Per-cycle state of one tendon over a flip run, arrays (n,) or (n, segments).

    time_s: simulated time. truth_c: true wire temperature, degC. austenite: true austenite
    fraction. setpoint_c: the driver's setpoint, degC. phase: reported Phase values.
    goal_times_s: when the goal of this tendon changed (0 -> 8, then 8 -> 0).
    """

    time_s: FloatArray
    truth_c: FloatArray
    austenite: FloatArray
    setpoint_c: FloatArray
    phase: npt.NDArray[np.uint8]
    goal_times_s: tuple[float, ...]


@dataclass(frozen=True, eq=False)
class FlipRun:
    """Flip times of one strategy; arrays (tendons stepped, segments_per_axis), s.

    axes: the tendons stepped, one after another. heat_*: after the goal 0 -> 8; cool_*:
    after 8 -> 0. *_truth_s: on the simulator's austenite fraction; *_reported_s: on the
    driver's reported phase. NaN: not within the step. *_kept: the truth stayed in the
    phase from the flip to the end of the step. idle_c / hot_c: true temperatures when the
    goal went 0 -> 8 / 8 -> 0, degC. trace: the first stepped tendon, for the figure.
    """

    strategy: str
    axes: tuple[int, ...]
    heat_truth_s: FloatArray
    cool_truth_s: FloatArray
    heat_reported_s: FloatArray
    cool_reported_s: FloatArray
    heat_kept: BoolArray
    cool_kept: BoolArray
    idle_c: FloatArray
    hot_c: FloatArray
    trace: TendonTrace

    @property
    def all_flipped(self) -> bool:
        """Every segment reached its phase (truth) in both steps and stayed there."""
        return bool(np.isfinite(self.heat_truth_s).all() and np.isfinite(self.cool_truth_s).all()
                    and self.heat_kept.all() and self.cool_kept.all())

    @property
    def all_reported(self) -> bool:
        """The driver reported every segment in its phase in both steps."""
        return bool(np.isfinite(self.heat_reported_s).all()
                    and np.isfinite(self.cool_reported_s).all())

    @property
    def median_s(self) -> float:
        """Median flip time over every heating and cooling flip (truth), s."""
        return _median(self.heat_truth_s, self.cool_truth_s)

    @property
    def median_reported_s(self) -> float:
        """Median flip time over every flip (reported phase), s."""
        return _median(self.heat_reported_s, self.cool_reported_s)


def _median(*arrays: FloatArray) -> float:
    # A flip that never happened is slower than any that did.
    values = np.concatenate([a.ravel() for a in arrays])
    return float(np.median(np.where(np.isnan(values), np.inf, values)))


@dataclass(frozen=True, eq=False)
class FlipComparison:
    """The two strategies on the same hand and the same steps."""

    standby: FlipRun
    naive: FlipRun

    @property
    def ratio(self) -> float:
        """Median flip time, standby over naive (truth)."""
        return self.standby.median_s / self.naive.median_s

    @property
    def ratio_reported(self) -> float:
        """Median flip time, standby over naive (reported phase)."""
        return self.standby.median_reported_s / self.naive.median_reported_s


class _FlipWatch:
    """Times the flips of one tendon after a goal change, from the cycles that follow."""

    def __init__(self, axis: int, hot: bool, start_s: float) -> None:
        self.axis = axis
        self.hot = hot
        self.start_s = start_s
        self.truth_s = np.full(SEGMENTS_PER_AXIS, math.nan)
        self.reported_s = np.full(SEGMENTS_PER_AXIS, math.nan)
        self.kept = np.ones(SEGMENTS_PER_AXIS, dtype=bool)

    def __call__(self, loop: Loopback, state: CycleState) -> None:
        fraction = loop.sim.plant.austenite_fraction[self.axis]
        there = fraction > HOT_FRACTION if self.hot else fraction < COLD_FRACTION
        target = Phase.HOT if self.hot else Phase.COLD
        elapsed = state.time_s - self.start_s
        flipped = np.isfinite(self.truth_s)
        self.kept &= there | ~flipped
        self.truth_s[there & ~flipped] = elapsed
        reported = state.phase[self.axis] == target
        self.reported_s[reported & np.isnan(self.reported_s)] = elapsed


class _TendonRecorder:
    def __init__(self, axis: int) -> None:
        self.axis = axis
        self.rows: list[tuple[float, FloatArray, FloatArray, FloatArray,
                              npt.NDArray[np.uint8]]] = []

    def __call__(self, loop: Loopback, state: CycleState) -> None:
        plant = loop.sim.plant
        a = self.axis
        self.rows.append((state.time_s, plant.sma_temp_c[a], plant.austenite_fraction[a],
                          state.setpoint_c[a].copy(), state.phase[a].copy()))

    def trace(self, goal_times_s: Sequence[float]) -> TendonTrace:
        rows = self.rows
        return TendonTrace(
            time_s=np.array([r[0] for r in rows]), truth_c=np.stack([r[1] for r in rows]),
            austenite=np.stack([r[2] for r in rows]), setpoint_c=np.stack([r[3] for r in rows]),
            phase=np.stack([r[4] for r in rows]), goal_times_s=tuple(goal_times_s))


def flip_times(strategy: str, axes: Sequence[int] = (0,), *,
               params: EstimatorParams | None = None, seed: int = SIM_SEED,
               settle_s: float = 10.0, step_s: float = 8.0) -> FlipRun:
    """Step each tendon of ``axes`` 0 -> 8 -> 0 hot segments in turn; time every flip.

    ``strategy``: 'standby' or 'naive'. ``params``: the driver's calibration (default: the
    shipped one of the hand with seed 1). Every other parameter is the driver's default.
    """
    axes = tuple(int(a) for a in axes)
    if not axes:
        raise ValueError('flip_times needs at least one tendon to step')
    loop = hand_loopback(params, seed, strategy=strategy)
    recorder = _TendonRecorder(axes[0])
    loop.run(settle_s, recorder)
    shape = (len(axes), SEGMENTS_PER_AXIS)
    out = {name: np.full(shape, math.nan) for name in
           ('heat_truth_s', 'cool_truth_s', 'heat_reported_s', 'cool_reported_s',
            'idle_c', 'hot_c')}
    kept = {name: np.ones(shape, dtype=bool) for name in ('heat_kept', 'cool_kept')}
    goal_times: list[float] = []
    for i, axis in enumerate(axes):
        for hot, kind, before in ((True, 'heat', 'idle_c'), (False, 'cool', 'hot_c')):
            out[before][i] = loop.sim.plant.sma_temp_c[axis]
            start_s = loop.sim.time_s
            if i == 0:
                goal_times.append(start_s)
            loop.driver.set_goals(np.array([axis]), np.array([SEGMENTS_PER_AXIS if hot else 0]))
            watch = _FlipWatch(axis, hot, start_s)

            def both(lp: Loopback, state: CycleState, watch: _FlipWatch = watch) -> None:
                watch(lp, state)
                recorder(lp, state)

            loop.run(step_s, both if i == 0 else watch)
            out[f'{kind}_truth_s'][i] = watch.truth_s
            out[f'{kind}_reported_s'][i] = watch.reported_s
            kept[f'{kind}_kept'][i] = watch.kept & np.isfinite(watch.truth_s)
    return FlipRun(strategy=strategy, axes=axes, trace=recorder.trace(goal_times),
                   **out, **kept)


def compare_strategies(axes: Sequence[int] = (0,), *, params: EstimatorParams | None = None,
                       seed: int = SIM_SEED, settle_s: float = 10.0,
                       step_s: float = 8.0) -> FlipComparison:
    """:func:`flip_times` of both strategies on the same hand and the same steps."""
    runs = [flip_times(s, axes, params=params, seed=seed, settle_s=settle_s, step_s=step_s)
            for s in ('standby', 'naive')]
    return FlipComparison(*runs)


def flip_table(result: FlipComparison) -> str:
    """Return the flip times as a text table (medians, s)."""
    lines = [f'tendons stepped 0 -> 8 -> 0 hot segments, one after another: '
             f'{", ".join(str(a) for a in result.standby.axes)}',
             f'{"strategy":<9} {"idle degC":>9} {"heat s":>7} {"cool s":>7} {"all s":>7} '
             f'{"max s":>7} {"reported heat/cool/all s":>25} {"all flipped":>11}']
    for run in (result.standby, result.naive):
        flips = np.concatenate([run.heat_truth_s.ravel(), run.cool_truth_s.ravel()])
        worst = float(np.max(np.where(np.isnan(flips), np.inf, flips)))
        reported = (f'{_median(run.heat_reported_s):.2f} / {_median(run.cool_reported_s):.2f}'
                    f' / {run.median_reported_s:.2f}')
        lines.append(
            f'{run.strategy:<9} {float(np.mean(run.idle_c)):9.1f} '
            f'{_median(run.heat_truth_s):7.2f} {_median(run.cool_truth_s):7.2f} '
            f'{run.median_s:7.2f} {worst:7.2f} {reported:>25} '
            f'{"yes" if run.all_flipped else "NO":>11}')
    lines.append(f'median flip time standby / naive: {result.ratio:.3f} (truth), '
                 f'{result.ratio_reported:.3f} (reported phase); acceptance <= 0.6: '
                 f'{"pass" if result.ratio <= 0.6 else "FAIL"}')
    return '\n'.join(lines)
