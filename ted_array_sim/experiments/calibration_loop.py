"""Experiments on the driver core against the simulated hand (ted_array_sim.loopback).

The calibration loop of issue 7 in one process (excite, record, identify), a validation run
of segmented control with goals cycling on every tendon, and the error figures the
benchmarks and tests report. What the ROS tools do with bags, done here with arrays, so that
runs are deterministic and fast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ted_array_driver.core.arrays import BoolArray, CodeArray, FloatArray
from ted_array_driver.core.calibration_file import Calibration
from ted_array_driver.core.calibration_fit import fit_wire_stage
from ted_array_driver.core.cycle_state import CycleState
from ted_array_driver.core.excitation import ExcitationParams, ExcitationProgram
from ted_array_driver.core.identification import Recording, identify
from ted_array_sim.loopback import Loopback

#: rms noise of the simulated reference thermocouples, degC (as the sim node publishes).
REFERENCE_NOISE_C = 0.05


@dataclass(frozen=True, eq=False)
class Trace:
    """Per-cycle arrays of a run: shapes (n,) or (n, axes, segments)."""

    time_s: FloatArray
    truth_c: FloatArray
    dynamic_c: FloatArray
    static_c: FloatArray
    heat_exchanger_c: FloatArray
    joule_a2: FloatArray
    peltier_w: FloatArray
    seebeck_v: FloatArray
    current_a: FloatArray
    duty: FloatArray
    valid: BoolArray
    phase: CodeArray
    austenite: FloatArray


class Recorder:
    """Collects a :class:`Trace` from a loopback run, one row per driver cycle."""

    def __init__(self) -> None:
        self._rows: list[tuple[float, FloatArray, CycleState, FloatArray]] = []

    def __call__(self, loop: Loopback, state: CycleState) -> None:
        plant = loop.sim.plant
        self._rows.append((state.time_s, plant.sma_temp_c, state, plant.austenite_fraction))

    def trace(self) -> Trace:
        rows = self._rows
        states = [r[2] for r in rows]
        return Trace(
            time_s=np.array([r[0] for r in rows]),
            truth_c=np.stack([r[1] for r in rows]),
            dynamic_c=np.stack([s.temperature_c for s in states]),
            static_c=np.stack([s.static_temperature_c for s in states]),
            heat_exchanger_c=np.array([s.heat_exchanger_c for s in states]),
            joule_a2=np.stack([s.joule_a2 for s in states]),
            peltier_w=np.stack([s.peltier_w for s in states]),
            seebeck_v=np.stack([s.seebeck_v for s in states]),
            current_a=np.stack([s.current_a for s in states]),
            duty=np.stack([s.applied_duty for s in states]),
            valid=np.stack([s.valid for s in states]),
            phase=np.stack([s.phase for s in states]),
            austenite=np.stack([r[3] for r in rows]))


def excite(loop: Loopback, params: ExcitationParams | None = None, seed: int = 0) -> Trace:
    """Play the calibration program on every segment and record it."""
    program = ExcitationProgram(loop.driver.shape, loop.config.estimation_rate_hz, params,
                                seed=seed)
    loop.driver.start_excitation(program)
    recorder = Recorder()
    loop.run(program.duration_s + 0.1, recorder)
    return recorder.trace()


def recording(trace: Trace, noise_c: float = REFERENCE_NOISE_C, seed: int = 0) -> Recording:
    """Return the identification input: readings plus thermocouple references with noise."""
    rng = np.random.default_rng(seed)
    reference = trace.truth_c + noise_c * rng.standard_normal(trace.truth_c.shape)
    return Recording(time_s=trace.time_s, reference_c=reference,
                     heat_exchanger_c=trace.heat_exchanger_c, joule_a2=trace.joule_a2,
                     peltier_w=trace.peltier_w, seebeck_v=trace.seebeck_v, valid=trace.valid)


def calibrate(trace: Trace, source: str = 'loopback excitation') -> Calibration:
    """Identify a per-segment calibration from an excitation trace."""
    data = recording(trace)
    calibration = Calibration.from_identification(identify(data), source)
    return calibration.with_wire(fit_wire_stage(data, calibration.params))


def cycle_goals(loop: Loopback, seconds: float, period_s: float = 8.0,
                seed: int = 0) -> Trace:
    """Segmented control with a random goal per tendon every ``period_s``; record it."""
    rng = np.random.default_rng(seed)
    axes = loop.driver.shape.axes
    recorder = Recorder()
    elapsed = 0.0
    while elapsed < seconds - 1e-9:
        loop.driver.set_goals(np.arange(axes), rng.integers(0, 9, axes))
        chunk = min(period_s, seconds - elapsed)
        loop.run(chunk, recorder)
        elapsed += chunk
    return recorder.trace()


@dataclass(frozen=True)
class EstimateErrors:
    """Estimate errors against the truth over a trace, degC.

    rms_c, max_c: dynamic estimate (eq. 23); static_rms_c, static_max_c: steady-state
    estimate (eq. 5); *_transient_rms_c: the same over the samples where the truth changes
    faster than 2 degC/s. samples: samples compared (valid, truth within the range).
    """

    rms_c: float
    max_c: float
    static_rms_c: float
    static_max_c: float
    transient_rms_c: float
    static_transient_rms_c: float
    samples: int


def estimate_errors(trace: Trace, range_c: tuple[float, float] = (-math.inf, math.inf),
                    settle_s: float = 2.0) -> EstimateErrors:
    """Compare the estimates with the truth, skipping the first ``settle_s`` of the run."""
    rate = 1.0 / float(np.median(np.diff(trace.time_s)))
    start = int(round(settle_s * rate))
    truth = trace.truth_c[start:]
    dynamic = trace.dynamic_c[start:]
    static = trace.static_c[start:]
    rising = np.abs(np.gradient(trace.truth_c, axis=0) * rate)[start:] > 2.0
    lo, hi = range_c
    use = (np.isfinite(dynamic) & np.isfinite(static) & trace.valid[start:]
           & (truth >= lo) & (truth <= hi))
    err = (dynamic - truth)[use]
    serr = (static - truth)[use]
    fast = rising[use]

    def rms(x: FloatArray) -> float:
        return float(np.sqrt(np.mean(x * x))) if x.size else math.nan

    return EstimateErrors(
        rms_c=rms(err), max_c=float(np.max(np.abs(err))) if err.size else math.nan,
        static_rms_c=rms(serr),
        static_max_c=float(np.max(np.abs(serr))) if serr.size else math.nan,
        transient_rms_c=rms(err[fast]), static_transient_rms_c=rms(serr[fast]),
        samples=int(err.size))


def main(argv: list[str] | None = None) -> int:
    """Calibrate a simulated hand, or evaluate one.

    ``python -m ted_array_sim.experiments.calibration_loop``.

    ``calibrate --seed N -o FILE`` plays the excitation program on the simulator with
    seed N (the sim node's ``seed`` parameter: the same per-segment spread) and writes the
    fitted calibration; ``evaluate --seed N [--calibration FILE]`` runs goal cycling and
    prints the estimate errors against the truth.
    """
    import argparse

    parser = argparse.ArgumentParser(prog='python -m ted_array_sim.experiments.calibration_loop',
                                     description=main.__doc__)
    sub = parser.add_subparsers(dest='command', required=True)
    cal = sub.add_parser('calibrate')
    cal.add_argument('--seed', type=int, default=1)
    cal.add_argument('-o', '--output', required=True)
    ev = sub.add_parser('evaluate')
    ev.add_argument('--seed', type=int, default=1)
    ev.add_argument('--calibration', default=None)
    ev.add_argument('--seconds', type=float, default=120.0)
    args = parser.parse_args(argv)
    if args.command == 'calibrate':
        loop = Loopback(seed=args.seed)
        loop.keep_states = False
        calibration = calibrate(excite(loop, seed=args.seed),
                                source=f'simulator seed {args.seed}, loopback excitation')
        calibration.save(args.output)
        print(f'wrote {args.output}')
        return 0
    params = Calibration.load(args.calibration).params if args.calibration else None
    loop = Loopback(params=params, seed=args.seed)
    loop.keep_states = False
    print(estimate_errors(cycle_goals(loop, args.seconds, seed=args.seed)))
    return 0


if __name__ == '__main__':
    import sys

    sys.exit(main())
