"""Control experiments on the simulated hand: segment flip times and the seed's Fig. 10.

Both run the driver core against the simulator in one process
(:class:`~ted_array_sim.loopback.Loopback`: deterministic, faster than real time) and are
judged on the simulator's truth (``plant.sma_temp_c``, ``plant.austenite_fraction``), not
on the driver's own estimates.

**Flip times** (segmented binary control, ted_array_driver/core/segments.py). The whole hand is
first left idle with every goal 0 for ``settle_s`` (so the standby strategy's idle segments
sit at their standby setpoint, As - margin); then each chosen tendon in turn is stepped
0 -> 8 hot segments, left ``step_s``, stepped 8 -> 0 and left ``step_s`` again. A segment's
flip time runs from the goal change to the first driver cycle at which the segment is in
its target phase: on the truth, austenite fraction > 0.95 (hot) or < 0.05 (cold); on the
driver's reported phase, HOT or COLD (which adds the planner's dwell time and the margin
past Af / Mf). A segment that does not get there within ``step_s`` has no flip time (NaN),
and counts as slower than any that did.

**Square-wave tracking** (the seed's sec. 4 and Fig. 10). One segment's setpoint is
overridden, 70 degC for a pre-roll, then 85 / 70 degC alternately every 5 s; every other
segment idles cold (goal 0). The proportional law with the driver's default gain (the
seed's "identical gain", ki = 0), fed back from (a) a reference thermocouple: the truth plus
0.05 degC rms noise through ``set_reference`` after every cycle, so the controller sees it
one cycle (20 ms) late, as from a 50 Hz topic; (b) the dynamic estimate (eq. 23); (c) the
static estimate (eq. 5). Per half-period, on the truth:

* steady error: mean of truth - setpoint over the last ``steady_s`` (2 s). The seed's sign:
  negative = below the setpoint, which is where a proportional law holds a heated segment;
* settling time: from the switch until the truth stays within ``band_c`` (1 degC) of the
  half-period's final value (the mean of its last 0.2 s) to the end of the half-period; the
  half-period itself when it never does. Judged against the final value, not the setpoint,
  so that the P law's steady offset (several degC here) does not make every run "unsettled";
* overshoot: the largest excursion past the final value in the direction of the step;
* ripple: the rms of the truth about its mean over the same last 2 s.

Summaries: mean error over all half-periods, median settling time, the fraction of the
half-periods settled before their last 2 s began, largest overshoot, rms ripple.

CLI: ``python -m ted_array_sim.experiments.control flips -o DIR`` and
``python -m ted_array_sim.experiments.control fig10 -o DIR`` print the tables and write
DIR/flips.png and DIR/fig10.png (and the tables as .txt beside them).
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.calibration_file import Calibration
from ted_array_driver.core.cycle import CycleState
from ted_array_driver.core.estimation import EstimatorParams
from ted_array_driver.core.geometry import SEGMENTS_PER_AXIS
from ted_array_driver.core.segments import Phase
from ted_array_sim.experiments.calibration_loop import REFERENCE_NOISE_C
from ted_array_sim.loopback import Loopback, default_driver_config

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: The simulated hand the shipped calibration belongs to, and that calibration.
SIM_SEED = 1
CALIBRATION_FILE = (Path(__file__).resolve().parents[2] / 'config' / 'calibration'
                    / 'sim_seed1.yaml')
#: Truth thresholds of a finished flip: austenite fraction above (hot) / below (cold).
HOT_FRACTION = 0.95
COLD_FRACTION = 0.05
#: The integral gain of the extra PI rows, duty per degC s: integral time kp / ki = 0.8 s,
#: a little above the wire's closed-loop response (~0.5 s), so the integrator removes the
#: offset within a half-period without winding up during the saturated start of a step.
DEFAULT_KI_PER_C_S = 0.1


def shipped_params() -> EstimatorParams:
    """Return the calibration of the simulated hand with seed 1 (CALIBRATION_FILE)."""
    return Calibration.load(CALIBRATION_FILE).params


def _loopback(params: EstimatorParams | None, seed: int, **changes: Any) -> Loopback:
    loop = Loopback(default_driver_config(**changes),
                    shipped_params() if params is None else params, seed=seed)
    loop.keep_states = False
    return loop


# --- flip times --------------------------------------------------------------------------------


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
    loop = _loopback(params, seed, strategy=strategy)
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


# --- square-wave tracking (Fig. 10) ------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TrackingTrace:
    """One segment under the square wave, per driver cycle, arrays (n,).

    time_s: since the first switch, s. half: index of the half-period. since_s: since that
    half-period's switch, s. setpoint_c: commanded. truth_c: the simulator's wire
    temperature. dynamic_c, static_c: the driver's estimates. feedback_c: what the
    controller used. duty: the signed duty sent. All temperatures degC.
    """

    time_s: FloatArray
    half: npt.NDArray[np.int64]
    since_s: FloatArray
    setpoint_c: FloatArray
    truth_c: FloatArray
    dynamic_c: FloatArray
    static_c: FloatArray
    feedback_c: FloatArray
    duty: FloatArray


@dataclass(frozen=True, eq=False)
class TrackingMetrics:
    """Tracking figures on the truth; per-half arrays (halves,) and their summaries.

    steady_error_c: mean truth - setpoint over the last steady_s of each half (negative =
    below the setpoint). settling_s: until the truth stays within band_c of the half's final
    value (the half-period when it never does). overshoot_c: past the final value in the
    step's direction (>= 0). ripple_c: rms of the truth about its mean over the same last
    steady_s (a limit cycle shows here). setpoint_c: each half's setpoint. steady_s: the
    length of the steady-state window, s.
    """

    setpoint_c: FloatArray
    steady_error_c: FloatArray
    settling_s: FloatArray
    overshoot_c: FloatArray
    ripple_c: FloatArray
    half_period_s: float
    steady_s: float

    @property
    def mean_error_c(self) -> float:
        """Steady-state mean tracking error over every half-period, degC."""
        return float(np.mean(self.steady_error_c))

    @property
    def mean_error_high_c(self) -> float:
        """The same over the half-periods at the higher setpoint, degC."""
        return float(np.mean(self.steady_error_c[self.setpoint_c == self.setpoint_c.max()]))

    @property
    def mean_error_low_c(self) -> float:
        """The same over the half-periods at the lower setpoint, degC."""
        return float(np.mean(self.steady_error_c[self.setpoint_c == self.setpoint_c.min()]))

    @property
    def median_settling_s(self) -> float:
        """Median settling time over the switches, s."""
        return float(np.median(self.settling_s))

    @property
    def settled_fraction(self) -> float:
        """Fraction of the half-periods settled before their steady-state window began."""
        return float(np.mean(self.settling_s <= self.half_period_s - self.steady_s))

    @property
    def rms_ripple_c(self) -> float:
        """Ripple in the steady-state windows, rms over the half-periods, degC."""
        return float(np.sqrt(np.mean(self.ripple_c**2)))

    @property
    def max_overshoot_c(self) -> float:
        """Largest overshoot over the switches, degC."""
        return float(np.max(self.overshoot_c))


def tracking_metrics(trace: TrackingTrace, half_period_s: float, initial_setpoint_c: float,
                     steady_s: float = 2.0, band_c: float = 1.0,
                     final_s: float = 0.2) -> TrackingMetrics:
    """Judge a square-wave run on the truth (module docstring: the definitions)."""
    halves = int(trace.half.max()) + 1 if trace.half.size else 0
    setpoint = np.full(halves, math.nan)
    error, settling, overshoot, ripple = (np.full(halves, math.nan) for _ in range(4))
    previous = initial_setpoint_c
    for k in range(halves):
        here = trace.half == k
        since, truth = trace.since_s[here], trace.truth_c[here]
        sp = trace.setpoint_c[here]
        setpoint[k] = sp[0]
        steady = since >= half_period_s - steady_s
        error[k] = float(np.mean(truth[steady] - sp[steady]))
        ripple[k] = float(np.std(truth[steady]))
        final = float(np.mean(truth[since >= half_period_s - final_s]))
        outside = np.flatnonzero(np.abs(truth - final) > band_c)
        if outside.size == 0:
            settling[k] = 0.0
        elif outside[-1] + 1 < since.size:
            settling[k] = since[outside[-1] + 1]
        else:
            settling[k] = half_period_s
        direction = math.copysign(1.0, sp[0] - previous) if sp[0] != previous else 0.0
        overshoot[k] = max(0.0, float(np.max(direction * (truth - final))))
        previous = sp[0]
    return TrackingMetrics(setpoint_c=setpoint, steady_error_c=error, settling_s=settling,
                           overshoot_c=overshoot, ripple_c=ripple,
                           half_period_s=half_period_s, steady_s=steady_s)


@dataclass(frozen=True, eq=False)
class TrackingRun:
    """One row of the Fig. 10 table: how it was controlled, the trace, the figures."""

    label: str
    feedback: str
    kp_per_c: float
    ki_per_c_s: float
    trace: TrackingTrace
    metrics: TrackingMetrics


def track_square_wave(feedback: str, *, ki_per_c_s: float = 0.0, label: str | None = None,
                      segment: tuple[int, int] = (0, 3), low_c: float = 70.0,
                      high_c: float = 85.0, half_period_s: float = 5.0,
                      duration_s: float = 60.0, preroll_s: float = 10.0,
                      params: EstimatorParams | None = None, seed: int = SIM_SEED,
                      noise_c: float = REFERENCE_NOISE_C, noise_seed: int = 0) -> TrackingRun:
    """Run the seed's Fig. 10 on one segment: setpoint low_c / high_c every half_period_s.

    ``feedback``: 'reference' (the truth plus ``noise_c`` rms through set_reference after
    every cycle), 'dynamic' or 'static'. The segment is held at ``low_c`` for
    ``preroll_s`` (the others idle cold, goal 0), then the setpoint switches to ``high_c``
    at time 0 and alternates every ``half_period_s`` until ``duration_s``. The gain is the
    driver's default kp; ``ki_per_c_s`` > 0 adds integral action.
    """
    loop = _loopback(params, seed, feedback=feedback, ki_per_c_s=ki_per_c_s)
    axis, seg = segment
    rng = np.random.default_rng(noise_seed)
    shape = loop.driver.shape.shape

    fed = np.full(shape, math.nan)   # the reference last handed to the driver

    def feed(lp: Loopback) -> None:
        if feedback == 'reference':
            fed[:] = lp.sim.plant.sma_temp_c + noise_c * rng.standard_normal(shape)
            lp.driver.set_reference(fed, lp.sim.time_s)

    feed(loop)
    override = np.full(shape, math.nan)
    override[axis, seg] = low_c
    loop.driver.set_override(override)
    loop.run(preroll_s, lambda lp, _state: feed(lp))

    rows: list[tuple[float, int, float, float, float, float, float, float, float]] = []
    origin_s = loop.sim.time_s
    halves = int(round(duration_s / half_period_s))
    for k in range(halves):
        setpoint = high_c if k % 2 == 0 else low_c
        override[axis, seg] = setpoint
        loop.driver.set_override(override)
        switch_s = loop.sim.time_s

        def record(lp: Loopback, state: CycleState, k: int = k, switch_s: float = switch_s,
                   setpoint: float = setpoint) -> None:
            # The reference this cycle used was handed over after the previous cycle.
            used = {'dynamic': state.temperature_c, 'static': state.static_temperature_c,
                    'reference': fed}[feedback]
            rows.append((state.time_s - origin_s, k, state.time_s - switch_s, setpoint,
                         float(lp.sim.plant.sma_temp_c[axis, seg]),
                         float(state.temperature_c[axis, seg]),
                         float(state.static_temperature_c[axis, seg]), float(used[axis, seg]),
                         float(state.duty[axis, seg])))
            feed(lp)

        loop.run(half_period_s, record)
    data = np.array(rows, dtype=np.float64).reshape(-1, 9)
    trace = TrackingTrace(time_s=data[:, 0], half=data[:, 1].astype(np.int64),
                          since_s=data[:, 2], setpoint_c=data[:, 3], truth_c=data[:, 4],
                          dynamic_c=data[:, 5], static_c=data[:, 6], feedback_c=data[:, 7],
                          duty=data[:, 8])
    config = loop.driver.config.control
    name = label or (feedback + (' PI' if ki_per_c_s > 0.0 else ''))
    return TrackingRun(label=name, feedback=feedback, kp_per_c=config.kp_per_c,
                       ki_per_c_s=config.ki_per_c_s, trace=trace,
                       metrics=tracking_metrics(trace, half_period_s, low_c))


@dataclass(frozen=True, eq=False)
class Fig10Result:
    """The rows of the Fig. 10 experiment, by label ('reference', 'dynamic', 'static', ...)."""

    runs: dict[str, TrackingRun]

    def _settling_ratio(self, label: str) -> float:
        return (self.runs[label].metrics.median_settling_s
                / self.runs['reference'].metrics.median_settling_s)

    @property
    def error_gap_c(self) -> float:
        """|mean error (dynamic) - mean error (reference)|, degC (acceptance: <= 0.5)."""
        return abs(self.runs['dynamic'].metrics.mean_error_c
                   - self.runs['reference'].metrics.mean_error_c)

    @property
    def settling_ratio_dynamic(self) -> float:
        """Median settling, dynamic over reference (acceptance: <= 1.2)."""
        return self._settling_ratio('dynamic')

    @property
    def settling_ratio_static(self) -> float:
        """Median settling, static over reference (acceptance: clearly above 1)."""
        return self._settling_ratio('static')


def fig10(*, ki_per_c_s: float = DEFAULT_KI_PER_C_S, pi_rows: Sequence[str] = ('dynamic',),
          **kwargs: Any) -> Fig10Result:
    """Run the three feedbacks with the P law, plus ``pi_rows`` with integral action.

    ``kwargs`` go to :func:`track_square_wave` (segment, duration_s, preroll_s, params...).
    """
    runs = {fb: track_square_wave(fb, **kwargs) for fb in ('reference', 'dynamic', 'static')}
    for fb in pi_rows:
        run = track_square_wave(fb, ki_per_c_s=ki_per_c_s, **kwargs)
        runs[run.label] = run
    return Fig10Result(runs)


def fig10_table(result: Fig10Result) -> str:
    """Return the Fig. 10 figures as a text table."""
    first = next(iter(result.runs.values()))
    lines = [f'square wave {first.metrics.setpoint_c.min():g} <-> '
             f'{first.metrics.setpoint_c.max():g} degC every {first.metrics.half_period_s:g} s, '
             f'{first.metrics.setpoint_c.size} half-periods; kp {first.kp_per_c:g} duty/degC; '
             'errors truth - setpoint over the last 2 s; settling to within 1 degC of the '
             'final value',
             f'{"feedback":<13} {"ki":>5} {"mean err":>8} {"at high":>8} {"at low":>8} '
             f'{"settle s":>8} {"settled":>7} {"overshoot":>9} {"ripple":>6}']
    for run in result.runs.values():
        m = run.metrics
        lines.append(f'{run.label:<13} {run.ki_per_c_s:5.2f} {m.mean_error_c:+8.2f} '
                     f'{m.mean_error_high_c:+8.2f} {m.mean_error_low_c:+8.2f} '
                     f'{m.median_settling_s:8.2f} {100 * m.settled_fraction:6.0f}% '
                     f'{m.max_overshoot_c:9.2f} {m.rms_ripple_c:6.2f}')
    checks = (
        ('|mean error dynamic - reference| <= 0.5 degC', result.error_gap_c, 0.5),
        ('settling dynamic / reference <= 1.2', result.settling_ratio_dynamic, 1.2))
    for text, value, bound in checks:
        lines.append(f'{text}: {value:.3f} {"pass" if value <= bound else "FAIL"}')
    lines.append(f'settling static / reference (clearly slower): '
                 f'{result.settling_ratio_static:.2f}')
    return '\n'.join(lines)


# --- phase agreement ---------------------------------------------------------------------------


def phase_agreement(phase: npt.NDArray[np.uint8],
                    austenite: FloatArray) -> tuple[float, float]:
    """Return how often the reported phase agrees with the truth, (hot, cold).

    hot: the fraction of the samples reported HOT whose true austenite fraction is above
    0.95; cold: of those reported COLD, the fraction below 0.05. ``phase`` and
    ``austenite``: equal shapes, e.g. (n, axes, segments). NaN when no sample was reported
    in that phase.
    """
    hot = phase == Phase.HOT
    cold = phase == Phase.COLD
    hot_ok = float(np.mean(austenite[hot] > HOT_FRACTION)) if hot.any() else math.nan
    cold_ok = float(np.mean(austenite[cold] < COLD_FRACTION)) if cold.any() else math.nan
    return hot_ok, cold_ok


# --- figures -----------------------------------------------------------------------------------


def _figure(width_in: float, height_in: float) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), dpi=110, layout='constrained')


def _atomic(path: Path, write: Callable[[str], object]) -> None:
    """Write ``path`` through a temporary file in its directory, then rename it."""
    handle, temporary = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp',
                                         dir=path.parent)
    os.close(handle)
    try:
        write(temporary)
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def _save(figure: Figure, path: Path) -> None:
    _atomic(path, lambda temporary: figure.savefig(temporary, format='png'))


def plot_fig10(result: Fig10Result, path: Path) -> None:
    """Write the seed's Fig. 10: the setpoint and the true temperature of every row."""
    p_rows = [r for r in result.runs.values() if r.ki_per_c_s == 0.0]
    pi_rows = [r for r in result.runs.values() if r.ki_per_c_s > 0.0]
    panels = 2 if pi_rows else 1
    figure = _figure(12.0, 3.6 * panels)
    axes: list[Axes] = list(np.atleast_1d(figure.subplots(panels, 1, sharex=True)))
    colours = {'reference': 'tab:green', 'dynamic': 'tab:blue', 'static': 'tab:red'}
    for ax, rows, title in ((axes[0], p_rows, 'proportional law (the seed), kp = '),
                            (axes[-1], pi_rows, 'with integral action, kp = ')):
        if not rows:
            continue
        first = rows[0]
        ax.step(first.trace.time_s, first.trace.setpoint_c, where='post', color='0.2',
                lw=1.2, ls='--', label='setpoint')
        for run in rows:
            m = run.metrics
            ax.plot(run.trace.time_s, run.trace.truth_c,
                    lw=0.8 if run.feedback == 'static' else 1.2,
                    zorder=1 if run.feedback == 'static' else 2,
                    color=colours.get(run.feedback, None),
                    label=f'{run.label} feedback:\nmean error {m.mean_error_c:+.2f} °C, '
                          f'settling {m.median_settling_s:.2f} s')
        gains = f'{first.kp_per_c:g}/°C' + (
            f', ki = {first.ki_per_c_s:g}/(°C s)' if first.ki_per_c_s > 0.0 else '')
        ax.set_title(title + gains, fontsize=10)
        ax.set_ylabel('true SMA temperature (°C)')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.01, 1.0))
    axes[-1].set_xlabel('time (s)')
    figure.suptitle("Square-wave tracking of one segment, judged on the simulator's truth "
                    '(seed Fig. 10)', fontsize=11)
    _save(figure, path)


def plot_flips(result: FlipComparison, path: Path) -> None:
    """Write the first stepped tendon's true temperatures and austenite fractions."""
    figure = _figure(11.0, 6.0)
    grid = figure.subplots(2, 2, sharex='col', sharey='row')
    for col, run in enumerate((result.standby, result.naive)):
        trace = run.trace
        top, bottom = grid[0][col], grid[1][col]
        top.plot(trace.time_s, trace.truth_c, lw=0.9)
        top.plot(trace.time_s, trace.setpoint_c[:, 0], color='0.2', lw=1.0, ls='--',
                 label='setpoint of segment 0')
        bottom.plot(trace.time_s, trace.austenite, lw=0.9)
        for ax in (top, bottom):
            for t in trace.goal_times_s:
                ax.axvline(t, color='0.4', lw=0.8, ls=':')
            ax.grid(alpha=0.3)
        bottom.axhline(HOT_FRACTION, color='tab:red', lw=0.8, ls='--')
        bottom.axhline(COLD_FRACTION, color='tab:blue', lw=0.8, ls='--')
        top.set_title(f'{run.strategy}: median flip {run.median_s:.2f} s (truth), '
                      f'{run.median_reported_s:.2f} s (reported)', fontsize=10)
        top.legend(fontsize=7.5, loc='upper right')
        bottom.set_xlabel('time (s)')
    grid[0][0].set_ylabel(f'tendon {result.standby.axes[0]}: true wire temp (°C)')
    grid[1][0].set_ylabel('austenite fraction (truth)')
    figure.suptitle(f'Tendon stepped 0 -> 8 -> 0 hot segments; standby / naive median flip '
                    f'time = {result.ratio:.2f}', fontsize=11)
    _save(figure, path)


# --- CLI ---------------------------------------------------------------------------------------


def _write_text(path: Path, text: str) -> None:
    _atomic(path, lambda temporary: Path(temporary).write_text(text + '\n'))


def main(argv: list[str] | None = None) -> int:
    """``python -m ted_array_sim.experiments.control {flips,fig10} -o DIR``.

    ``flips`` steps tendons 0 -> 8 -> 0 hot segments with both strategies and prints the
    flip times (``--axes``: which tendons, one after another; default 0); ``fig10`` runs the
    seed's square-wave experiment with the three feedbacks and the PI rows. Both write the
    table and a figure into DIR. The simulated hand with seed 1 and its shipped calibration.
    """
    import argparse

    parser = argparse.ArgumentParser(prog='python -m ted_array_sim.experiments.control',
                                     description=main.__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest='command', required=True)
    flips = sub.add_parser('flips', help='flip times, standby vs naive')
    flips.add_argument('-o', '--output', required=True, help='directory for the results')
    flips.add_argument('--axes', type=int, nargs='+', default=[0])
    flips.add_argument('--settle-s', type=float, default=10.0)
    flips.add_argument('--step-s', type=float, default=8.0)
    fig = sub.add_parser('fig10', help="the seed's Fig. 10 square-wave tracking")
    fig.add_argument('-o', '--output', required=True, help='directory for the results')
    fig.add_argument('--duration-s', type=float, default=60.0)
    fig.add_argument('--ki', type=float, default=DEFAULT_KI_PER_C_S,
                     help='integral gain of the PI rows, duty per degC s')
    fig.add_argument('--segment', type=int, nargs=2, default=[0, 3], metavar=('AXIS', 'SEG'))
    args = parser.parse_args(argv)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    if args.command == 'flips':
        comparison = compare_strategies(args.axes, settle_s=args.settle_s, step_s=args.step_s)
        text = flip_table(comparison)
        _write_text(out / 'flips.txt', text)
        plot_flips(comparison, out / 'flips.png')
        print(text)
        print(f'wrote {out / "flips.txt"}, {out / "flips.png"}')
        return 0
    result = fig10(ki_per_c_s=args.ki, pi_rows=('reference', 'dynamic'),
                   segment=(args.segment[0], args.segment[1]), duration_s=args.duration_s)
    text = fig10_table(result)
    _write_text(out / 'fig10.txt', text)
    plot_fig10(result, out / 'fig10.png')
    print(text)
    print(f'wrote {out / "fig10.txt"}, {out / "fig10.png"}')
    return 0


if __name__ == '__main__':
    import sys

    sys.exit(main())
