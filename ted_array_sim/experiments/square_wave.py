"""Square-wave tracking of one segment on the simulated hand (the seed's sec. 4 and Fig. 10).

The driver core runs against the simulator in one process (:mod:`ted_array_sim.experiments.hand`)
and is judged on the simulator's truth.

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
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import FloatArray
from ted_array_driver.core.cycle_state import CycleState
from ted_array_driver.core.estimation import EstimatorParams
from ted_array_sim.experiments.calibration_loop import REFERENCE_NOISE_C
from ted_array_sim.experiments.hand import SIM_SEED, hand_loopback
from ted_array_sim.loopback import Loopback

#: The integral gain of the extra PI rows, duty per degC s: integral time kp / ki = 0.8 s,
#: a little above the wire's closed-loop response (~0.5 s), so the integrator removes the
#: offset within a half-period without winding up during the saturated start of a step.
DEFAULT_KI_PER_C_S = 0.1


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
    loop = hand_loopback(params, seed, feedback=feedback, ki_per_c_s=ki_per_c_s)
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
