"""Both estimators against the sim's truth on three plants (ted_array_sim.experiments.estimators).

Each plant calibrated from its own excitation (the default one: the shipped file), then a
goal-cycling run of 128 s with reversals at full duty on all 12 tendons, both estimators
replayed over its readings. Figures, degC unless said:

- estimate_thermal_rms_c, _p99_c, _max_c: the thermal estimator on the default plant;
- estimate_arx_rms_c, _p99_c, _max_c: eq. 23 (the seed's) on the same readings;
- estimate_variants_rms_c, _max_c (the thermal estimator, the driver's default) and
  estimate_arx_variants_rms_c, _max_c: the worst over the three plants of the acceptance
  (experiments.estimators.VARIANTS);
- estimate_plates_rms_c, _p99_c, _max_c and estimate_arx_plates_*: the same on the fourth
  plant, whose TEDs' ceramic plates hold 89% of their capacity (not in the worst);
- fraction_rms, contraction_rms: the thermal estimator's austenite fraction per segment and
  the tendon's contraction (share of its full stroke), the worst over the three plants;
- phase_wrong_calls_per_1000, phase_wrong_calls_arx_per_1000: the driver's phase calls on
  the default plant that the truth contradicts (experiments.estimators), with each
  estimator in the loop;
- uncertainty_within_1sigma, _2sigma: the share of the thermal estimate's errors within
  1 (2) of its sigmas, the lowest over the three plants (0.68 and 0.95 for a Gaussian);
  uncertainty_transient_1sigma, _2sigma: the same in the second after a current reversal;
- guard_overshoot_c, guard_overshoot_no_sigma_c: on the default plant, how far the truth
  came above what the safety gate judges while heating (eq. 23's face and the estimate plus
  GUARD_SIGMAS sigmas; without the sigmas).

Run: ``python -m bench bench_estimators`` (about four minutes: three excitations).
"""

from __future__ import annotations

from ted_array_driver.core.safety import GUARD_SIGMAS
from ted_array_sim.experiments.estimators import (
    PLANTS,
    VARIANTS,
    coverage,
    errors,
    goal_run,
    guard_overshoot_c,
    phase_wrong_calls_per_1000,
    plant_calibration,
    replay,
)


def run() -> dict[str, float]:
    figures: dict[str, float] = {}
    worst = {key: 0.0 for key in ('thermal_rms', 'thermal_max', 'arx_rms', 'arx_max',
                                  'fraction', 'contraction')}
    cover = {key: 1.0 for key in ('within_1sigma', 'within_2sigma', 'transient_1sigma',
                                  'transient_2sigma')}
    for name in PLANTS:
        calibration = plant_calibration(name)
        trace = goal_run(name, calibration)
        result = replay(trace, calibration)
        arx = errors(trace, result.arx_c)
        thermal = errors(trace, result.thermal_c, result.fraction)
        print(f'   {name}: arx rms {arx.rms_c:.3f} p99 {arx.p99_c:.3f} max {arx.max_c:.3f}; '
              f'thermal rms {thermal.rms_c:.3f} p99 {thermal.p99_c:.3f} max '
              f'{thermal.max_c:.3f}; fraction rms {thermal.fraction_rms:.4f}, contraction '
              f'rms {thermal.contraction_rms:.4f}', flush=True)
        within = coverage(trace, result.thermal_c, result.sigma_c)
        print(f'   {name}: within 1 / 2 sigma {within.within_1sigma:.3f} / '
              f'{within.within_2sigma:.3f}; after a reversal {within.transient_1sigma:.3f} / '
              f'{within.transient_2sigma:.3f}', flush=True)
        if name not in VARIANTS:
            for label, e in (('', thermal), ('arx_', arx)):
                figures[f'estimate_{label}{name}_rms_c'] = e.rms_c
                figures[f'estimate_{label}{name}_p99_c'] = e.p99_c
                figures[f'estimate_{label}{name}_max_c'] = e.max_c
            continue
        for key in cover:
            cover[key] = min(cover[key], getattr(within, key))
        if name == 'default':
            figures['phase_wrong_calls_per_1000'] = phase_wrong_calls_per_1000(trace)
            figures['phase_wrong_calls_arx_per_1000'] = phase_wrong_calls_per_1000(
                goal_run(name, calibration, estimator='arx'))
            figures['guard_overshoot_c'] = guard_overshoot_c(trace, result, GUARD_SIGMAS)
            figures['guard_overshoot_no_sigma_c'] = guard_overshoot_c(trace, result, 0.0)
            for label, e in (('thermal', thermal), ('arx', arx)):
                figures[f'estimate_{label}_rms_c'] = e.rms_c
                figures[f'estimate_{label}_p99_c'] = e.p99_c
                figures[f'estimate_{label}_max_c'] = e.max_c
        for key, value in (('thermal_rms', thermal.rms_c), ('thermal_max', thermal.max_c),
                           ('arx_rms', arx.rms_c), ('arx_max', arx.max_c),
                           ('fraction', thermal.fraction_rms),
                           ('contraction', thermal.contraction_rms)):
            worst[key] = max(worst[key], value)
    figures.update({
        'estimate_variants_rms_c': worst['thermal_rms'],
        'estimate_variants_max_c': worst['thermal_max'],
        'estimate_arx_variants_rms_c': worst['arx_rms'],
        'estimate_arx_variants_max_c': worst['arx_max'],
        'fraction_rms': worst['fraction'],
        'contraction_rms': worst['contraction'],
        **{f'uncertainty_{key}': value for key, value in cover.items()},
    })
    return figures
