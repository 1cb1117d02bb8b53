"""The estimate's uncertainty: the variance model stepped with the face, and its fit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.estimation import seed_params
from ted_array_driver.core.estimation.thermal import ThermalEstimator, make_estimator
from ted_array_driver.core.estimation.uncertainty import (
    RATE_TIME_CONSTANT_S,
    Uncertainty,
    UncertaintyParams,
    simulate_uncertainty,
    uncertainty_prior,
)
from ted_array_driver.core.estimation.wire import wire_prior
from ted_array_driver.core.geometry import ArrayShape
from ted_array_driver.core.identification.uncertainty_fit import (
    UncertaintyFitMethod,
    fit_uncertainty,
)

SHAPE = ArrayShape(2, 3)
RATE_HZ = 50.0


def test_sigma_is_the_floor_at_rest_and_grows_with_the_face_s_motion() -> None:
    params = UncertaintyParams(SHAPE.full(0.2), SHAPE.full(0.05))
    model = Uncertainty(params, RATE_HZ)
    still = SHAPE.full(60.0)
    for _ in range(10):
        sigma = model.step(still)
    np.testing.assert_allclose(sigma, 0.2)
    # A ramp of 30 K/s for 5 s (five time constants): r settles at 30 K/s.
    for k in range(int(5 * RATE_HZ)):
        sigma = model.step(still + 30.0 * (k + 1) / RATE_HZ)
    np.testing.assert_allclose(model.rate_c_per_s, 30.0, rtol=0.01)
    np.testing.assert_allclose(sigma, math.hypot(0.2, 0.05 * 30.0), rtol=0.01)
    # At rest again it decays with RATE_TIME_CONSTANT_S: after one, to 1/e of the rate.
    face = still + 150.0
    for _ in range(int(RATE_TIME_CONSTANT_S * RATE_HZ)):
        model.step(face)
    np.testing.assert_allclose(model.rate_c_per_s, 30.0 / math.e, rtol=0.02)


def test_an_unknown_face_gives_no_sigma_and_keeps_the_rate() -> None:
    model = Uncertainty(UncertaintyParams(SHAPE.full(0.2), SHAPE.full(0.05)), RATE_HZ)
    for k in range(100):
        model.step(SHAPE.full(40.0 + 0.4 * k))          # 20 K/s
    rate = model.rate_c_per_s.copy()
    gap = SHAPE.full(80.0)
    gap[1, 2] = math.nan
    sigma = model.step(gap)
    assert math.isnan(sigma[1, 2]) and np.isfinite(sigma[0]).all()
    assert model.rate_c_per_s[1, 2] == rate[1, 2]
    # The face returns 30 K away (restarted): that jump is no motion; the rate resumes
    # from the next step.
    back = SHAPE.full(80.0)
    back[1, 2] = 110.0
    sigma = model.step(back)
    assert np.isfinite(sigma).all() and model.rate_c_per_s[1, 2] == rate[1, 2]
    back[1, 2] = 110.2                          # 10 K/s
    model.step(back)
    decay = math.exp(-1.0 / (RATE_HZ * RATE_TIME_CONSTANT_S))
    assert model.rate_c_per_s[1, 2] == pytest.approx(decay * rate[1, 2] + (1 - decay) * 10.0)
    model.reset()
    assert np.isnan(model.sigma_c).all() and np.all(model.rate_c_per_s == 0.0)
    with pytest.raises(ValueError, match='rate_hz'):
        Uncertainty(uncertainty_prior(SHAPE), 0.0)


@pytest.mark.parametrize(('floor', 'gain', 'message'), [
    (0.0, 0.05, 'floor_c'), (0.2, -0.01, 'rate_gain_s'), (0.2, 2.0, 'rate_gain_s'),
    (math.nan, 0.05, 'NaN'),
])
def test_out_of_range_parameters_are_refused(floor, gain, message) -> None:
    with pytest.raises(CalibrationError, match=message):
        UncertaintyParams(SHAPE.full(floor), SHAPE.full(gain))
    with pytest.raises(CalibrationError, match='shape'):
        UncertaintyParams(SHAPE.full(0.2), np.zeros((3, 3)))


def test_the_thermal_estimator_publishes_sigma_and_arx_none() -> None:
    params = seed_params(SHAPE, RATE_HZ)
    thermal = ThermalEstimator(params, wire_prior(SHAPE),
                               uncertainty=UncertaintyParams(SHAPE.full(0.3), SHAPE.full(0.1)))
    zeros = SHAPE.full(0.0)
    for _ in range(5):
        thermal.step(22.0, zeros, SHAPE.full(0.5), peltier_w=zeros)
    assert np.all(thermal.sigma_c >= 0.3) and np.isfinite(thermal.sigma_c).all()
    arx = make_estimator('arx', params, 0.1, wire_prior(SHAPE))
    assert np.isnan(arx.sigma_c).all()
    with pytest.raises(ValueError, match='uncertainty parameters of shape'):
        ThermalEstimator(params, wire_prior(SHAPE), uncertainty=uncertainty_prior(
            ArrayShape(3, 3)))


def synthetic(floor_c: np.ndarray, gain_s: np.ndarray, seed: int = 7, seconds: float = 1200.0):
    """A face with rests and ramps, and errors drawn from the model with these parameters."""
    rng = np.random.default_rng(seed)
    n = int(seconds * RATE_HZ)
    # Rests and ramps (half of the time each, up to 60 K/s) of 0.2-3 s, between 30 and 90
    # degC: a ramp that would leave the range turns back.
    face = np.empty((n, *floor_c.shape))
    face[0] = 60.0
    rate = np.zeros(floor_c.shape)
    until = np.zeros(floor_c.shape, dtype=np.int64)
    for k in range(1, n):
        new = until <= k
        if new.any():
            draw = np.where(rng.random(floor_c.shape) < 0.5, 0.0,
                            rng.uniform(-60.0, 60.0, floor_c.shape))
            rate = np.where(new, draw, rate)
            until = np.where(new, k + (rng.uniform(0.2, 3.0, floor_c.shape) * RATE_HZ).astype(
                np.int64), until)
        step = face[k - 1] + rate / RATE_HZ
        out = (step > 90.0) | (step < 30.0)
        rate = np.where(out, -rate, rate)
        face[k] = face[k - 1] + rate / RATE_HZ
    truth = UncertaintyParams(floor_c, gain_s)
    sigma, _ = simulate_uncertainty(truth, face, RATE_HZ)
    error = sigma * rng.standard_normal(face.shape)
    reference = 70.0 + rng.uniform(-5, 5, face.shape)
    return face, reference + error, reference, sigma


def test_the_fit_recovers_the_model_s_own_parameters_within_2_percent() -> None:
    floor = np.array([[0.1, 0.2, 0.3], [0.15, 0.25, 0.12]])
    gain = np.array([[0.02, 0.03, 0.05], [0.04, 0.0, 0.025]])
    face, estimate, reference, _ = synthetic(floor, gain)
    usable = np.ones(face.shape, bool)
    usable[:, 1, 2] = False
    usable[:10000, 1, 2] = True                 # 10000 samples: still enough
    fit = fit_uncertainty(estimate, face, reference, usable, RATE_HZ, uncertainty_prior(SHAPE))
    assert np.all(fit.method == UncertaintyFitMethod.FITTED)
    np.testing.assert_allclose(fit.params.floor_c, floor, rtol=0.02)
    moving = gain > 0
    np.testing.assert_allclose(fit.params.rate_gain_s[moving], gain[moving], rtol=0.02)
    assert fit.params.rate_gain_s[~moving] < 0.002
    np.testing.assert_allclose(fit.coverage_1sigma, 0.683, atol=0.02)
    np.testing.assert_allclose(fit.coverage_2sigma, 0.954, atol=0.01)


def test_a_sigma_10_percent_off_is_visibly_worse_and_few_samples_keep_the_prior() -> None:
    floor, gain = SHAPE.full(0.2), SHAPE.full(0.03)
    face, estimate, reference, _ = synthetic(floor, gain, seed=8, seconds=600.0)
    usable = np.ones(face.shape, bool)
    prior = uncertainty_prior(SHAPE)
    fit = fit_uncertainty(estimate, face, reference, usable, RATE_HZ, prior)
    error = np.abs(estimate - reference)

    def coverage(scale: float) -> float:
        params = UncertaintyParams(scale * fit.params.floor_c, scale * fit.params.rate_gain_s)
        sigma, _ = simulate_uncertainty(params, face, RATE_HZ)
        return float(np.mean(error <= sigma))

    assert abs(coverage(1.0) - 0.683) < 0.01
    assert coverage(0.9) < 0.683 - 0.03 and coverage(1.1) > 0.683 + 0.03
    usable[400:] = False                       # fewer than MIN_SAMPLES
    fit = fit_uncertainty(estimate, face, reference, usable, RATE_HZ, prior)
    assert np.all(fit.method == UncertaintyFitMethod.PRIOR)
    np.testing.assert_array_equal(fit.params.floor_c, prior.floor_c)
