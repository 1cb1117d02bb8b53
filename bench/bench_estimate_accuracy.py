"""Temperature estimates against the simulator's truth over a closed-loop run of the hand.

The run (the simulated hand with seed 1, the driver calibrated with the shipped
config/calibration/sim_seed1.yaml, dynamic feedback, everything else the driver's default
unless said): ``ted_array_sim.experiments.calibration_loop.cycle_goals`` with a random goal
(0..8 hot segments) on every one of the 12 tendons every 8 s,

1. 64 s with the driver defaults (standby strategy, hot setpoint 90 degC: transitions through
   the loop, idle holds at 55-63 degC, cold flips down to ~35 degC), goals seed 1; then
2. 64 s with the naive strategy and hot setpoint 105 degC, goals seed 2: full swings between
   ~31 and ~100 degC.

Errors are taken over the samples with a valid reading and a truth within 40..100 degC,
after the first 2 s (``experiments.estimate_errors``). Figures:

- estimate_rms_c, estimate_max_c: the driver's own estimate during the run (its default
  estimator, ``thermal``: eq. 23 then the wire; bench_estimators compares both);
- static_estimate_rms_c, static_estimate_transient_rms_c: the driver's static estimate
  (eq. 5 with the Peltier term), over all samples / where the truth moves faster than
  2 degC/s; static_estimate_steady_rms_c: where it moves slower than 0.2 degC/s;
- calibration_default_rms_c: eq. 23 alone replayed over the same readings with the seed's default
  parameters (``estimation.simulate``: the same inputs, so the same run);
- calibration_fitted_rms_c: the same replay with a calibration fitted here, from a fresh
  excitation of the same hand (``experiments.excite`` with program seed 2, the shipped
  file used seed 1, then ``experiments.calibrate``): the figure of the whole calibration
  loop, to compare with estimate_rms_c;
- phase_agreement_hot / phase_agreement_cold: of the samples the driver reported HOT
  (COLD), the fraction whose true austenite fraction is > 0.95 (< 0.05), the whole run;
- estimate_run_truth_min_c / _max_c: the 0.1 / 99.9 percentiles of the truth over the run.

Run: ``python -m bench bench_estimate_accuracy`` (about a minute and a half, most of it the
excitation).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ted_array_driver.core.config import DriverConfig
from ted_array_driver.core.estimation import (
    EstimatorParams,
    seed_params,
    simulate,
    static_estimate,
)
from ted_array_driver.core.geometry import ArrayShape
from ted_array_sim.experiments.calibration_loop import (
    Trace,
    calibrate,
    cycle_goals,
    estimate_errors,
    excite,
)
from ted_array_sim.experiments.hand import SIM_SEED, phase_agreement, shipped_params
from ted_array_sim.loopback import Loopback, default_driver_config

RANGE_C = (40.0, 100.0)
PART_S = 64.0


def _concat(first: Trace, second: Trace) -> Trace:
    return Trace(**{f.name: np.concatenate([getattr(first, f.name), getattr(second, f.name)])
                    for f in dataclasses.fields(Trace)})


def goal_run() -> tuple[Trace, DriverConfig]:
    """The two-part run of the module docstring; return it and the driver's configuration."""
    loop = Loopback(default_driver_config(), shipped_params(), seed=SIM_SEED)
    loop.keep_states = False
    first = cycle_goals(loop, PART_S, period_s=8.0, seed=1)
    loop.reconfigure(strategy='naive', hot_setpoint_c=105.0)
    second = cycle_goals(loop, PART_S, period_s=8.0, seed=2)
    return _concat(first, second), loop.config


def replay(trace: Trace, params: EstimatorParams, max_hold_s: float) -> Trace:
    """The trace with both estimates recomputed from its readings with ``params``."""
    dynamic = simulate(params, trace.heat_exchanger_c, trace.joule_a2, trace.seebeck_v,
                       trace.valid, max_hold_s, peltier_w=trace.peltier_w).temp_c
    static = static_estimate(trace.heat_exchanger_c[:, None, None], trace.joule_a2,
                             trace.seebeck_v, params, peltier_w=trace.peltier_w)
    static = np.where(trace.valid, static, math.nan)
    return dataclasses.replace(trace, dynamic_c=dynamic, static_c=static)


def fitted_params() -> EstimatorParams:
    loop = Loopback(seed=SIM_SEED)
    loop.keep_states = False
    return calibrate(excite(loop, seed=2),
                     source='bench_estimate_accuracy: excitation seed 2').params


def _steady_static_rms(trace: Trace, settle_s: float = 2.0) -> float:
    rate = 1.0 / float(np.median(np.diff(trace.time_s)))
    start = int(round(settle_s * rate))
    slow = (np.abs(np.gradient(trace.truth_c, axis=0) * rate) < 0.2)[start:]
    truth = trace.truth_c[start:]
    err = (trace.static_c[start:] - truth)[
        slow & np.isfinite(trace.static_c[start:]) & (truth >= RANGE_C[0])
        & (truth <= RANGE_C[1])]
    return float(np.sqrt(np.mean(err * err)))


def run() -> dict[str, float]:
    trace, config = goal_run()
    max_hold_s = config.max_hold_s
    online = estimate_errors(trace, RANGE_C)
    print(f'   run: {trace.time_s.size} cycles, {online.samples} samples compared', flush=True)
    shipped = estimate_errors(replay(trace, shipped_params(), max_hold_s), RANGE_C)
    print(f'   replay with the shipped calibration: rms {shipped.rms_c:.4f} degC '
          f'(online {online.rms_c:.4f})', flush=True)
    default = estimate_errors(
        replay(trace, seed_params(ArrayShape(config.axes, trace.truth_c.shape[2]),
                                  config.estimation_rate_hz), max_hold_s), RANGE_C)
    fitted = estimate_errors(replay(trace, fitted_params(), max_hold_s), RANGE_C)
    hot, cold = phase_agreement(trace.phase, trace.austenite)
    low, high = np.percentile(trace.truth_c, [0.1, 99.9])
    return {
        'estimate_rms_c': online.rms_c,
        'estimate_max_c': online.max_c,
        'static_estimate_rms_c': online.static_rms_c,
        'static_estimate_transient_rms_c': online.static_transient_rms_c,
        'static_estimate_steady_rms_c': _steady_static_rms(trace),
        'calibration_default_rms_c': default.rms_c,
        'calibration_fitted_rms_c': fitted.rms_c,
        'phase_agreement_hot': hot,
        'phase_agreement_cold': cold,
        'estimate_run_truth_min_c': float(low),
        'estimate_run_truth_max_c': float(high),
    }
