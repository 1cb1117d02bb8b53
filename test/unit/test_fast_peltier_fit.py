"""The fast Peltier share's fit, on data from the thermal estimator's own model."""

from __future__ import annotations

import numpy as np
import pytest

from ted_array_driver.core.estimation import seed_params
from ted_array_driver.core.estimation.thermal import FAST_PELTIER_SHARE, fast_peltier_face
from ted_array_driver.core.estimation.wire import simulate_wire, wire_prior
from ted_array_driver.core.geometry import ArrayShape
from ted_array_driver.core.identification import fast_peltier_fit
from ted_array_driver.core.identification.fast_peltier_fit import (
    ShareFitMethod,
    best_share,
    fast_part,
    fit_wire_and_share,
    gradient_part,
    share_costs,
)

SHAPE = ArrayShape(3, 4)
RATE_HZ = 50.0


def _signals(seed: int, seconds: float = 120.0) -> tuple[np.ndarray, np.ndarray]:
    """A face jumping between random levels and a fast part of reversals of its own."""
    rng = np.random.default_rng(seed)
    steps = int(seconds * RATE_HZ)
    hold = int(1.5 * RATE_HZ)
    levels = rng.uniform(25.0, 110.0, (steps // hold + 1, *SHAPE.shape))
    face = np.repeat(levels, hold, axis=0)[:steps] + rng.normal(0.0, 0.05, (steps,
                                                                            *SHAPE.shape))
    # Q of a drive reversing every 0.4-2 s, its fast part through a 2.4 s pole (as eq. 23).
    flips = np.cumsum(rng.uniform(0.4, 2.0, 200))
    sign = np.where(np.searchsorted(flips, np.arange(steps) / RATE_HZ) % 2 == 0, 1.0, -1.0)
    q = 1.5 * sign[:, None, None] * rng.uniform(0.6, 1.4, SHAPE.shape)
    a1 = np.exp(-1.0 / (RATE_HZ * 2.4))
    fast = np.empty_like(q)
    slow = q[0].copy()
    for k in range(steps):
        fast[k] = a1 * (q[k] - slow)
        slow = q[k] - fast[k]
    return face, 9.0 * fast                        # e_ss ~ 9 degC/W


def _truth(seed: int):
    rng = np.random.default_rng(seed)
    prior = wire_prior(SHAPE)
    return prior.with_contact_time(prior.contact_time_s * rng.uniform(0.7, 1.4, SHAPE.shape))


def _fit(share: float, seed: int = 1):
    face, fast = _signals(seed)
    truth = _truth(seed + 1)
    reference, _ = simulate_wire(truth, face + share * fast, RATE_HZ)
    fit = fit_wire_and_share(face, fast, reference, np.ones(face.shape, bool),
                             wire_prior(SHAPE), RATE_HZ)
    return fit, truth, face, fast, reference


@pytest.mark.parametrize('share', [0.01, 0.05, 0.09, 0.14])
def test_recovers_the_share_and_the_contact_times_within_two_percent(share: float) -> None:
    fit, truth, _, _, _ = _fit(share)
    assert fit.share == pytest.approx(share, rel=0.02)
    assert fit.method == ShareFitMethod.FITTED and fit.rounds >= 1
    np.testing.assert_allclose(fit.wire.params.contact_time_s, truth.contact_time_s, rtol=0.02)


def test_a_share_10_percent_off_is_visibly_worse_than_the_fitted_one() -> None:
    fit, _, face, fast, reference = _fit(0.07)
    grid = np.array([fit.share, 0.9 * fit.share, 1.1 * fit.share])
    fitted, low, high = share_costs(face, fast, reference, np.ones(face.shape, bool),
                                    fit.wire.params, RATE_HZ, grid)
    assert min(low, high) > 3.0 * fitted > 0.0


def test_after_the_last_refit_the_share_stays_the_one_the_wire_was_fitted_at(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fast_peltier_fit, 'SHARE_ROUNDS', 1)
    drives, fits, found = [], [], []
    real_fit, real_best = fast_peltier_fit.fit_wire, fast_peltier_fit.best_share

    def fit_spy(face, *args, **kwargs):
        drives.append(face)
        fits.append(real_fit(face, *args, **kwargs))
        return fits[-1]

    def best_spy(*args):
        found.append(real_best(*args))
        return found[-1]

    monkeypatch.setattr(fast_peltier_fit, 'fit_wire', fit_spy)
    monkeypatch.setattr(fast_peltier_fit, 'best_share', best_spy)
    fit, _, face, fast, _ = _fit(0.05)
    assert fit.rounds == 1 and len(fits) == 2
    assert abs(found[-1] - fit.share) > 0.002         # the cap stopped a move ...
    # ... and the wire returned is the one fitted last, at the share returned, its errors
    # filled in (the refits leave them out).
    np.testing.assert_array_equal(fit.wire.params.contact_time_s,
                                  fits[-1].params.contact_time_s)
    np.testing.assert_array_equal(fit.wire.cooling_shift_c, fits[-1].cooling_shift_c)
    assert np.all(np.isnan(fits[-1].rms_c)) and np.all(np.isfinite(fit.wire.rms_c))
    np.testing.assert_allclose(drives[-1], face + fit.share * fast)


def test_a_share_above_the_light_faces_is_held_at_the_bound() -> None:
    face, fast = _signals(3)
    truth = _truth(4)
    reference, _ = simulate_wire(truth, face + 0.3 * fast, RATE_HZ)
    fit = fit_wire_and_share(face, fast, reference, np.ones(face.shape, bool),
                             wire_prior(SHAPE), RATE_HZ)
    assert fit.share == FAST_PELTIER_SHARE and fit.rounds == 0
    assert fit.method == ShareFitMethod.BOUNDED


def test_without_peltier_work_the_prior_share_is_kept() -> None:
    face, _ = _signals(5)
    truth = _truth(6)
    reference, _ = simulate_wire(truth, face, RATE_HZ)
    fit = fit_wire_and_share(face, np.zeros_like(face), reference, np.ones(face.shape, bool),
                             wire_prior(SHAPE), RATE_HZ)
    assert fit.share == FAST_PELTIER_SHARE and fit.rounds == 0
    assert fit.method == ShareFitMethod.PRIOR
    np.testing.assert_allclose(fit.wire.params.contact_time_s, truth.contact_time_s, rtol=0.02)


def test_an_almost_flat_cost_keeps_the_prior() -> None:
    # A fast part of noise, a reference with a thermocouple's noise: nothing to fit.
    face, _ = _signals(9)
    rng = np.random.default_rng(10)
    fast = 1e-4 * rng.standard_normal(face.shape)
    reference, _ = simulate_wire(_truth(11), face, RATE_HZ)
    reference = reference + 0.3 * rng.standard_normal(face.shape)
    fit = fit_wire_and_share(face, fast, reference, np.ones(face.shape, bool),
                             wire_prior(SHAPE), RATE_HZ)
    assert fit.method == ShareFitMethod.PRIOR
    assert fit.share == FAST_PELTIER_SHARE and fit.rounds == 0


def test_the_fast_part_is_the_drivers_per_unit_of_share() -> None:
    params = seed_params(SHAPE, RATE_HZ)
    rng = np.random.default_rng(7)
    face = rng.uniform(30.0, 90.0, (400, *SHAPE.shape))
    peltier = rng.normal(0.0, 1.0, face.shape)
    face[50:60, 1, 2] = np.nan                     # a gap: the driver's restart rule
    peltier[100:110, 0, 0] = np.nan
    part = fast_part(params, face, peltier)
    for share in (0.05, FAST_PELTIER_SHARE):
        np.testing.assert_allclose(face + share * part,
                                   fast_peltier_face(params, face, peltier, share),
                                   rtol=0, atol=1e-9, equal_nan=True)


def test_the_gradient_part_is_the_drivers_per_unit_of_share() -> None:
    params = seed_params(SHAPE, RATE_HZ)
    rng = np.random.default_rng(8)
    face = rng.uniform(30.0, 90.0, (400, *SHAPE.shape))
    peltier = rng.normal(0.0, 1.0, face.shape)
    seebeck = rng.normal(0.0, 0.2, face.shape)
    face[50:60, 1, 2] = np.nan
    fast, gradient = fast_part(params, face, peltier), gradient_part(params, face, seebeck)
    for share, gradient_share in ((0.05, 0.02), (FAST_PELTIER_SHARE, -0.03)):
        np.testing.assert_allclose(
            face + share * fast + gradient_share * gradient,
            fast_peltier_face(params, face, peltier, share, seebeck, gradient_share),
            rtol=0, atol=1e-9, equal_nan=True)


def test_best_share_refines_inside_and_holds_the_edges() -> None:
    shares = np.linspace(0.0, 0.15, 7)
    # e^4 of an error linear in the share: quartic, exact through its square root.
    for true in (0.045, 0.055, 0.062):
        assert best_share(shares, (shares - true) ** 4) == pytest.approx(true, abs=1e-9)
    assert best_share(shares, (shares - 0.4) ** 2) == 0.15
    assert best_share(shares, (shares + 0.1) ** 2) == 0.0
    assert best_share(shares, np.full(7, 3.0)) is None
    assert best_share(shares, 3.0 + 1e-6 * shares) is None       # flat within FLAT_COST
    assert best_share(shares, np.full(7, np.nan)) is None
    with pytest.raises(ValueError, match='3 or more'):
        best_share(shares[:2], np.ones(2))


def test_shapes_are_checked() -> None:
    face, fast = _signals(8, seconds=10.0)
    with pytest.raises(ValueError, match='fast_c must have'):
        fit_wire_and_share(face, fast[:, :2], face, np.ones(face.shape, bool),
                           wire_prior(SHAPE), RATE_HZ)
