"""The contact-time fit of the wire stage, on data from its own model."""

from __future__ import annotations

import numpy as np
import pytest

from ted_array_driver.core.estimation.wire import WireParams, simulate_wire, wire_prior
from ted_array_driver.core.geometry import ArrayShape
from ted_array_driver.core.identification.wire_fit import WireFitMethod, fit_wire

SHAPE = ArrayShape(3, 4)
RATE_HZ = 50.0


def _face(seed: int, seconds: float = 120.0, hold_s: float = 1.5) -> np.ndarray:
    """A face temperature that jumps between random levels (reversals through the band)."""
    rng = np.random.default_rng(seed)
    steps = int(seconds * RATE_HZ)
    hold = int(hold_s * RATE_HZ)
    levels = rng.uniform(25.0, 110.0, (steps // hold + 1, *SHAPE.shape))
    face = np.repeat(levels, hold, axis=0)[:steps]
    # Finite slew, ~1 K per step, as a face moves through a 20 ms window.
    return face + rng.normal(0.0, 0.05, face.shape)


def _truth(seed: int) -> WireParams:
    rng = np.random.default_rng(seed)
    prior = wire_prior(SHAPE)
    return prior.with_contact_time(prior.contact_time_s * rng.uniform(0.7, 1.4, SHAPE.shape))


def _rms(params: WireParams, face: np.ndarray, reference: np.ndarray) -> float:
    temp, _ = simulate_wire(params, face, RATE_HZ)
    return float(np.sqrt(np.mean((temp - reference) ** 2)))


def test_recovers_the_contact_times_within_two_percent() -> None:
    face = _face(1)
    truth = _truth(2)
    reference, _ = simulate_wire(truth, face, RATE_HZ)
    fit = fit_wire(face, reference, np.ones(face.shape, bool), wire_prior(SHAPE), RATE_HZ)
    np.testing.assert_allclose(fit.params.contact_time_s, truth.contact_time_s, rtol=0.02)
    assert np.all(fit.method == WireFitMethod.FITTED)
    assert np.all(fit.rms_c < fit.prior_rms_c)
    # A calibration 10% off is visibly worse than the fitted one.
    off = truth.with_contact_time(truth.contact_time_s * 1.1)
    assert _rms(off, face, reference) > 5.0 * max(_rms(fit.params, face, reference), 1e-3)


def test_recovers_the_transformation_temperatures_of_each_branch() -> None:
    face = _face(6, seconds=240.0)
    prior = wire_prior(SHAPE)
    rng = np.random.default_rng(8)
    heat_c, cool_c = rng.uniform(-2.0, 2.0, SHAPE.shape), rng.uniform(-2.0, 2.0, SHAPE.shape)
    tau = prior.contact_time_s * rng.uniform(0.8, 1.25, SHAPE.shape)
    truth = WireParams(tau, prior.latent_temp_k, prior.mf_c + cool_c, prior.ms_c + cool_c,
                       prior.as_c + heat_c, prior.af_c + heat_c)
    reference, _ = simulate_wire(truth, face, RATE_HZ)
    fit = fit_wire(face, reference, np.ones(face.shape, bool), prior, RATE_HZ)
    np.testing.assert_allclose(fit.heating_shift_c, heat_c, atol=0.25)
    np.testing.assert_allclose(fit.cooling_shift_c, cool_c, atol=0.25)
    np.testing.assert_allclose(fit.params.as_c, prior.as_c + fit.heating_shift_c)
    np.testing.assert_allclose(fit.params.mf_c, prior.mf_c + fit.cooling_shift_c)
    np.testing.assert_allclose(fit.params.contact_time_s, tau, rtol=0.05)
    assert np.all(fit.rms_c < 0.05) and np.all(fit.rms_c < fit.prior_rms_c)


def test_a_contact_far_outside_the_range_is_held_at_the_bound() -> None:
    face = _face(3)
    prior = wire_prior(SHAPE)
    truth = prior.with_contact_time(prior.contact_time_s * 4.0)
    reference, _ = simulate_wire(truth, face, RATE_HZ)
    fit = fit_wire(face, reference, np.ones(face.shape, bool), prior, RATE_HZ)
    assert np.all(fit.method == WireFitMethod.BOUNDED)
    np.testing.assert_allclose(fit.params.contact_time_s, prior.contact_time_s * 2.5,
                               rtol=1e-9)


def test_without_fast_transients_the_prior_is_kept_with_its_reason() -> None:
    # Slow ramps only: the lag never shows, so nothing is fitted, nothing refused.
    t = np.arange(int(60 * RATE_HZ)) / RATE_HZ
    face = 60.0 + 30.0 * np.sin(2 * np.pi * t / 30.0)[:, None, None] * np.ones(SHAPE.shape)
    prior = wire_prior(SHAPE)
    reference, _ = simulate_wire(_truth(4), face, RATE_HZ)
    usable = np.ones(face.shape, bool)
    usable[:, 0, 0] = False                       # and one segment has no data at all
    fit = fit_wire(face, reference, usable, prior, RATE_HZ)
    assert np.all(fit.method == WireFitMethod.PRIOR)
    np.testing.assert_array_equal(fit.params.contact_time_s, prior.contact_time_s)
    assert not fit.heating_shift_c.any() and not fit.cooling_shift_c.any()
    assert np.isnan(fit.rms_c[0, 0]) and np.all(np.isfinite(fit.rms_c.ravel()[1:]))
    assert 'prior' in WireFitMethod.PRIOR.description


def test_shapes_are_checked() -> None:
    face = _face(5, seconds=4.0)
    with pytest.raises(ValueError, match='shape'):
        fit_wire(face, face[:, :2], np.ones(face.shape, bool), wire_prior(SHAPE), RATE_HZ)
    with pytest.raises(ValueError, match='usable'):
        fit_wire(face, face, np.ones((3, 3)), wire_prior(SHAPE), RATE_HZ)
