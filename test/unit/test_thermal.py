"""The thermal estimator: eq. 23 for the face, the wire stage behind it, in the driver."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ted_array_driver.core.cycle_state import CycleState
from ted_array_driver.core.estimation import DynamicEstimator, seed_params
from ted_array_driver.core.estimation.thermal import ThermalEstimator, make_estimator
from ted_array_driver.core.estimation.wire import wire_prior
from ted_array_driver.core.geometry import ArrayShape
from ted_array_sim.experiments.hand import SIM_SEED, shipped_params
from ted_array_sim.loopback import Loopback, default_driver_config

SHAPE = ArrayShape(2, 3)


def test_the_wire_follows_the_face_and_shares_its_status() -> None:
    params = seed_params(SHAPE, 50.0)
    estimator = ThermalEstimator(params, wire_prior(SHAPE))
    face = DynamicEstimator(params)
    zeros = SHAPE.full(0.0)
    for volts in [0.0] * 5 + [0.8] * 600:
        seebeck = SHAPE.full(volts)
        out = estimator.step(22.0, zeros, seebeck, peltier_w=zeros)
        expected = face.step(22.0, zeros, seebeck, peltier_w=zeros)
    np.testing.assert_array_equal(out.status, expected.status)
    np.testing.assert_allclose(estimator.face_c, expected.temp_c)
    # After 12 s at a constant V_S the wire has caught up with the face, and is austenite.
    np.testing.assert_allclose(out.temp_c, expected.temp_c, atol=0.05)
    assert np.all(estimator.fraction == 1.0)
    # An invalid sample makes the wire unknown where the face is.
    invalid = np.ones(SHAPE.shape, bool)
    invalid[1, 2] = False
    for _ in range(20):
        out = estimator.step(22.0, zeros, SHAPE.full(0.8), invalid, peltier_w=zeros)
    assert math.isnan(out.temp_c[1, 2]) and np.isfinite(out.temp_c[0]).all()


def test_shapes_and_names_are_checked() -> None:
    with pytest.raises(ValueError, match='shape'):
        ThermalEstimator(seed_params(SHAPE, 50.0), wire_prior(ArrayShape(3, 3)))
    alloy = (42.0, 52.0, 68.0, 78.0)
    with pytest.raises(ValueError, match='estimator'):
        make_estimator('kalman', seed_params(SHAPE, 50.0), 0.1, alloy)
    assert isinstance(make_estimator('arx', seed_params(SHAPE, 50.0), 0.1, alloy),
                      DynamicEstimator)
    # The calibration's contact times reach the wire stage; the alloy's temperatures too.
    thermal = make_estimator('thermal', seed_params(SHAPE, 50.0), 0.1, (40.0, 50.0, 66.0, 76.0),
                             SHAPE.full(0.05))
    assert isinstance(thermal, ThermalEstimator)
    np.testing.assert_array_equal(thermal.wire.params.contact_time_s, SHAPE.full(0.05))
    assert np.all(thermal.wire.params.as_c == 66.0)


def _worst_error(estimator: str) -> tuple[float, float]:
    """Heat tendons 0-2 fully, then release them; return (max, rms) error in 40..100 degC."""
    loop = Loopback(default_driver_config(estimator=estimator), shipped_params(), seed=SIM_SEED)
    loop.keep_states = False
    errors: list[np.ndarray] = []

    def record(lp: Loopback, state: CycleState) -> None:
        truth = lp.sim.plant.sma_temp_c
        use = (truth >= 40.0) & (truth <= 100.0) & np.isfinite(state.temperature_c)
        errors.append((state.temperature_c - truth)[use])

    for goal in (8, 0, 8, 0):
        loop.driver.set_goals([0, 1, 2], [goal] * 3)
        loop.run(3.0, record)
    err = np.concatenate(errors[100:])
    return float(np.max(np.abs(err))), float(np.sqrt(np.mean(err * err)))


def test_in_the_loop_the_thermal_estimate_follows_the_wire_through_reversals() -> None:
    arx_max, arx_rms = _worst_error('arx')
    thermal_max, thermal_rms = _worst_error('thermal')
    # The reversals are where eq. 23 misses most (the wire lags its face): the wire
    # stage must take a clear part of that error away, in the loop it also controls.
    assert thermal_max < 0.6 * arx_max
    assert thermal_rms < 0.8 * arx_rms
