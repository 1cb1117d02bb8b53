"""Estimator hot path and identification cost for the full 12 x 8 array.

Figures (medians of repeated measurements):
    estimator_step_us: one DynamicEstimator.step, every sample valid (valid mask checked),
        with the Peltier term (P, Q and V_S, e_ss != 0).
    estimator_step_faults_us: the same with faults: 2 dead segments, 1 held at a time.
    estimator_thermal_step_us: one ThermalEstimator.step (eq. 23 then the wire stage), as
        estimator_step_us.
    decimator_push_us: one Decimator.push of a 200 Hz report.
    identify_420s_s: identify() on a synthetic 420 s recording at 50 Hz (three regressors,
        one transient refinement: the default options).
    identify_420s_plain_s: the same without the refinement (transient_refinements=0).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np

from ted_array_driver.core.estimation import (
    Decimator,
    DynamicEstimator,
    EstimatorParams,
    discretise,
    simulate,
)
from ted_array_driver.core.estimation.thermal import ThermalEstimator
from ted_array_driver.core.estimation.wire import wire_prior
from ted_array_driver.core.geometry import DEFAULT_SHAPE
from ted_array_driver.core.identification import IdentificationOptions, Recording, identify

SHAPE = DEFAULT_SHAPE.shape


def _per_call_us(call: Callable[[], object], calls: int, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        started = time.perf_counter()
        for _ in range(calls):
            call()
        samples.append((time.perf_counter() - started) / calls * 1e6)
    return statistics.median(samples)


def _params(rate_hz: float = 50.0) -> EstimatorParams:
    rng = np.random.default_rng(0)
    return discretise(rng.uniform(90, 106, SHAPE), rng.uniform(6, 9, SHAPE),
                      rng.uniform(2, 4, SHAPE), rng.uniform(0.3, 0.7, SHAPE), rate_hz,
                      e_ss_c_per_w=rng.uniform(6, 9, SHAPE))


def _synthetic_recording(duration_s: float = 420.0) -> Recording:
    rng = np.random.default_rng(1)
    params = _params()
    n = int(duration_s * 50.0)
    change = rng.uniform(0, 1, (n // 1000 + 1, *SHAPE))
    current = np.repeat(rng.uniform(1.0, 2.5, change.shape), 1000, axis=0)[:n]
    duty = np.repeat(np.where(change < 0.3, -1.0, 1.0) * rng.uniform(0.1, 0.9, change.shape),
                     1000, axis=0)[:n]
    seebeck = np.repeat(np.where(change < 0.3, -0.2, 0.7) * np.roll(change, 1, axis=0), 1000,
                        axis=0)[:n]
    joule, peltier = current**2 * np.abs(duty), current * duty * seebeck
    hx = np.full(n, 25.0)
    truth = simulate(params, hx, joule, seebeck, peltier_w=peltier).temp_c
    return Recording(np.arange(n) / 50.0, truth + rng.normal(0, 0.05, truth.shape), hx, joule,
                     seebeck + rng.normal(0, 1e-4, seebeck.shape), peltier_w=peltier)


def run() -> dict[str, float]:
    rng = np.random.default_rng(2)
    params = _params()
    joule, seebeck = rng.uniform(0, 6, SHAPE), rng.uniform(0, 0.8, SHAPE)
    peltier = rng.uniform(0, 1.5, SHAPE)
    valid = np.ones(SHAPE, dtype=bool)
    estimator = DynamicEstimator(params)
    estimator.step(25.0, joule, seebeck, valid, peltier_w=peltier)
    figures = {'estimator_step_us': _per_call_us(
        lambda: estimator.step(25.0, joule, seebeck, valid, peltier_w=peltier), 2000, 25)}

    thermal = ThermalEstimator(params, wire_prior())
    thermal.step(25.0, joule, seebeck, valid, peltier_w=peltier)
    figures['estimator_thermal_step_us'] = _per_call_us(
        lambda: thermal.step(25.0, joule, seebeck, valid, peltier_w=peltier), 2000, 25)

    faulty = valid.copy()
    faulty[3, 5] = faulty[7, 0] = False   # dead: INVALID every step
    masks = []
    for k in range(10):
        mask = faulty.copy()
        mask[k % 12, 3] = k % 2 == 0   # one segment dropping every other sample: HELD
        masks.append(mask)
    counter = iter(range(10**9))
    figures['estimator_step_faults_us'] = _per_call_us(
        lambda: estimator.step(25.0, joule, seebeck, masks[next(counter) % 10],
                               peltier_w=peltier), 2000, 25)

    decimator = Decimator(4)
    current, duty = rng.uniform(0, 3, SHAPE), rng.uniform(-1, 1, SHAPE)
    figures['decimator_push_us'] = _per_call_us(
        lambda: decimator.push(seebeck, current, duty, valid), 2000, 15)

    recording = _synthetic_recording()
    for name, options in (('identify_420s_s', IdentificationOptions()),
                          ('identify_420s_plain_s',
                           IdentificationOptions(transient_refinements=0))):
        durations = []
        for _ in range(3):
            started = time.perf_counter()
            identify(recording, options)
            durations.append(time.perf_counter() - started)
        figures[name] = statistics.median(durations)
    return figures
