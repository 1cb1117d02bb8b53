"""Segmented control and temperature tracking on the simulated hand (seed 1, its calibration).

The experiments of ted_array_sim/experiments/flips.py and square_wave.py (definitions in
their docstrings), driver defaults everywhere but what each row changes, judged on the
simulator's truth:

- flips: the hand idle (every goal 0) for 10 s, then every tendon in turn, 0 to 11, stepped
  0 -> 8 hot segments, 8 s, 8 -> 0, 8 s (96 heating and 96 cooling flips per strategy).
  flip_time_standby_s / flip_time_naive_s: median flip time over all of them (truth:
  austenite fraction > 0.95 / < 0.05); flip_time_ratio: standby over naive (issue
  acceptance: <= 0.6); flip_time_ratio_reported: the same on the driver's reported phase;
  flip_time_reported_standby_s: the standby strategy's median on the reported phase (its
  lag behind the truth is the phase logic's: the dwell under arx, the sigmas under thermal);
  flips_missed: flips (truth) not done within the 8 s, both strategies together.
- tracking (the seed's Fig. 10): segment (0, 3) held at 70 degC for 10 s, then 85 / 70 degC
  alternately every 5 s for 60 s, the proportional law at the default kp, the others idle
  cold. tracking_mean_error_{reference,dynamic,static}_c: mean of truth - setpoint over the
  last 2 s of every half-period (negative = below the setpoint; the seed: -0.9 sensor,
  -1.4 dynamic); settling_ratio_{dynamic,static}: median settling time (to within 1 degC of
  the half-period's final value) over the reference-fed one's (acceptance: dynamic <= 1.2,
  static clearly slower); settling_reference_s: that reference time;
  tracking_ripple_static_c: rms ripple of the truth in the steady windows, static feedback;
  tracking_mean_error_dynamic_pi_c, tracking_overshoot_dynamic_pi_c: dynamic feedback with
  integral action (ki = DEFAULT_KI_PER_C_S).

Run: ``python -m bench bench_control`` (one to two minutes).
"""

from __future__ import annotations

import numpy as np

from ted_array_sim.experiments.flips import compare_strategies, flip_table
from ted_array_sim.experiments.square_wave import DEFAULT_KI_PER_C_S, fig10, fig10_table

AXES = tuple(range(12))


def run() -> dict[str, float]:
    flips = compare_strategies(AXES, settle_s=10.0, step_s=8.0)
    print(flip_table(flips), flush=True)
    missed = sum(int(np.isnan(run.heat_truth_s).sum() + np.isnan(run.cool_truth_s).sum())
                 for run in (flips.standby, flips.naive))
    tracking = fig10(ki_per_c_s=DEFAULT_KI_PER_C_S, pi_rows=('dynamic',),
                     duration_s=60.0, preroll_s=10.0)
    print(fig10_table(tracking), flush=True)
    m = {label: run.metrics for label, run in tracking.runs.items()}
    return {
        'flip_time_ratio': flips.ratio,
        'flip_time_standby_s': flips.standby.median_s,
        'flip_time_naive_s': flips.naive.median_s,
        'flip_time_ratio_reported': flips.ratio_reported,
        'flip_time_reported_standby_s': flips.standby.median_reported_s,
        'flips_missed': float(missed),
        'tracking_mean_error_reference_c': m['reference'].mean_error_c,
        'tracking_mean_error_dynamic_c': m['dynamic'].mean_error_c,
        'tracking_mean_error_static_c': m['static'].mean_error_c,
        'settling_ratio_dynamic': tracking.settling_ratio_dynamic,
        'settling_ratio_static': tracking.settling_ratio_static,
        'settling_reference_s': m['reference'].median_settling_s,
        'tracking_ripple_static_c': m['static'].rms_ripple_c,
        'tracking_mean_error_dynamic_pi_c': m['dynamic PI'].mean_error_c,
        'tracking_overshoot_dynamic_pi_c': m['dynamic PI'].max_overshoot_c,
    }
