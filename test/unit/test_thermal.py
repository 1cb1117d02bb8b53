"""The thermal estimator: eq. 23 for the face, the wire stage behind it, in the driver."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ted_array_driver.core.calibration_file import WireCalibration
from ted_array_driver.core.cycle import ArrayDriver
from ted_array_driver.core.cycle_state import CycleState
from ted_array_driver.core.errors import ConfigError
from ted_array_driver.core.estimation import DynamicEstimator, seed_params
from ted_array_driver.core.estimation.thermal import (
    FAST_GRADIENT_SHARE,
    FAST_PELTIER_SHARE,
    FastPeltier,
    ThermalEstimator,
    fast_peltier_face,
    make_estimator,
)
from ted_array_driver.core.estimation.uncertainty import (
    PRIOR_FLOOR_C,
    PRIOR_RATE_GAIN_S,
    UncertaintyParams,
)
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
    with pytest.raises(ValueError, match='estimator'):
        make_estimator('kalman', seed_params(SHAPE, 50.0), 0.1, wire_prior(SHAPE))
    assert isinstance(make_estimator('arx', seed_params(SHAPE, 50.0), 0.1, wire_prior(SHAPE)),
                      DynamicEstimator)


def test_the_driver_gives_the_wire_the_alloy_and_the_calibration() -> None:
    # The driver's alloy (mf_c .. af_c) with the calibration's contact times and shifts.
    shape = ArrayShape(12, 8)
    wire = WireCalibration(shape.full(0.05), shape.full(1.5), shape.full(-1.0),
                           np.zeros(shape.shape, np.uint8), shape.full(0.3), shape.full(0.4))
    config = default_driver_config(mf_c=40.0, ms_c=50.0, as_c=66.0, af_c=76.0)
    driver = ArrayDriver(config, shipped_params(), 0.0, wire)
    assert isinstance(driver.estimator, ThermalEstimator)
    p = driver.estimator.wire.params
    np.testing.assert_array_equal(p.contact_time_s, shape.full(0.05))
    assert np.all(p.as_c == 67.5) and np.all(p.af_c == 77.5)
    assert np.all(p.mf_c == 39.0) and np.all(p.ms_c == 49.0)
    # The calibration's uncertainty reaches the estimator; without one, the prior's.
    assert driver.estimator.uncertainty.params is uncertainty_prior_default(driver)
    floor = np.linspace(0.1, 0.5, 96).reshape(shape.shape)
    sigma = UncertaintyParams(floor, shape.full(0.02))
    driver = ArrayDriver(config, shipped_params(), 0.0, dataclasses.replace(wire, sigma=sigma))
    assert isinstance(driver.estimator, ThermalEstimator)
    assert driver.estimator.uncertainty.params is sigma
    # The share the calibration's wire was fitted with: format 2 (none) 0, format 3 its own,
    # no wire section the default a new calibration is fitted with.
    assert driver.estimator.fast_peltier.share == 0.0
    driver = ArrayDriver(config, shipped_params(), 0.0,
                         dataclasses.replace(wire, sigma=sigma, fast_peltier_share=0.3))
    assert isinstance(driver.estimator, ThermalEstimator)
    assert driver.estimator.fast_peltier.share == 0.3
    driver = ArrayDriver(config, shipped_params(), 0.0, None)
    assert isinstance(driver.estimator, ThermalEstimator)
    assert driver.estimator.fast_peltier.share == FAST_PELTIER_SHARE


def uncertainty_prior_default(driver: ArrayDriver) -> UncertaintyParams:
    """The estimator's uncertainty parameters, checked to be the prior's values."""
    assert isinstance(driver.estimator, ThermalEstimator)
    params = driver.estimator.uncertainty.params
    np.testing.assert_array_equal(params.floor_c, PRIOR_FLOOR_C)
    np.testing.assert_array_equal(params.rate_gain_s, PRIOR_RATE_GAIN_S)
    return params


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


@pytest.mark.parametrize('estimator', ['thermal', 'arx'])
def test_the_cycle_reports_the_austenite_fraction_against_the_truth(estimator: str) -> None:
    loop = Loopback(default_driver_config(estimator=estimator), shipped_params(), seed=SIM_SEED)
    loop.keep_states = False
    rows: list[tuple[np.ndarray, np.ndarray]] = []

    def record(lp: Loopback, state: CycleState) -> None:
        rows.append((state.austenite_fraction, lp.sim.plant.austenite_fraction))

    for goal in (8, 0, 4):
        loop.driver.set_goals([0, 5], [goal, 8 - goal])
        loop.run(3.0, record)
    estimated = np.stack([r[0] for r in rows[50:]])
    truth = np.stack([r[1] for r in rows[50:]])
    if estimator == 'arx':
        assert np.all(np.isnan(estimated))      # eq. 23 has no wire state
        return
    assert truth[:, 0].max() == 1.0 and truth[:, 0].min() == 0.0   # both ways through it
    assert np.sqrt(np.mean((estimated - truth) ** 2)) < 0.05
    contraction = estimated.mean(axis=2)[:, [0, 5]]
    assert np.abs(contraction - truth.mean(axis=2)[:, [0, 5]]).max() < 0.15


def test_an_alloy_changed_at_run_time_moves_the_wire_and_keeps_its_state() -> None:
    shape = ArrayShape(12, 8)
    wire = WireCalibration(shape.full(0.03), shape.full(1.0), shape.full(-0.5),
                           np.zeros(shape.shape, np.uint8), shape.full(0.3), shape.full(0.4))
    loop = Loopback(default_driver_config(), shipped_params(), wire=wire, seed=SIM_SEED)
    loop.keep_states = False
    loop.driver.set_goals([0], [8])
    loop.run(2.0)
    estimator = loop.driver.estimator
    assert isinstance(estimator, ThermalEstimator)
    before = estimator.fraction.copy()
    assert before[0].min() == 1.0
    loop.driver.set_config(loop.config.with_changes(as_c=70.0, af_c=80.0))
    p = estimator.wire.params
    assert np.all(p.as_c == 71.0) and np.all(p.af_c == 81.0) and np.all(p.mf_c == 41.5)
    np.testing.assert_array_equal(estimator.fraction, before)   # hot wires stay hot
    # The estimator is read-only, and an alloy the shifts would turn inside out is refused
    # with nothing changed.
    with pytest.raises(ConfigError, match='estimator'):
        loop.driver.set_config(loop.driver.config.with_changes(estimator='arx'))
    with pytest.raises(ConfigError):
        estimator.set_alloy((42.0, 52.0, 70.0, 80.0), (42.0, 52.0, 40.0, 80.0))
    assert np.all(estimator.wire.params.as_c == 71.0)


def test_the_fast_peltier_part_passes_a_share_at_once_and_leaves_the_steady_state() -> None:
    params = shipped_params()
    shape = params.shape
    pole = 1.0 - (params.b0_c_per_v + params.b1_c_per_v) / params.b_ss_c_per_v
    stage = FastPeltier(params, 0.15)
    face = np.full(shape, 50.0)
    q = np.full(shape, 0.5)
    np.testing.assert_array_equal(stage.step(face, q), face)      # a start is no step
    step = stage.step(face, q + 1.0)                               # Q up by 1 W
    np.testing.assert_allclose(step - face, 0.15 * params.e_ss_c_per_w * pole, rtol=1e-12)
    for _ in range(3000):                                           # 60 s, ~25 poles
        out = stage.step(face, q + 1.0)
    np.testing.assert_allclose(out, face, atol=1e-6)                # eq. 5 unchanged
    # A NaN Q is the last finite one (as in eq. 23): Q held at q + 1, no new fast part.
    lost = q + 2.0
    lost[0, 0] = math.nan
    out = stage.step(face, lost)
    assert out[0, 0] == pytest.approx(50.0, abs=1e-6) and out[1, 1] > 50.0
    np.testing.assert_allclose(stage.step(face, q + 2.0)[0, 0] - 50.0,
                               0.15 * params.e_ss_c_per_w[0, 0] * pole[0, 0], rtol=1e-6)
    # A face unknown for a step (eq. 23 restarts from eq. 5 after it): the first Q after
    # starts the low-pass again, no step however far Q moved.
    gone = face.copy()
    gone[1, 1] = math.nan
    assert math.isnan(stage.step(gone, q + 2.0)[1, 1])
    moved = q + 2.0
    moved[1, 1] = 9.0
    assert stage.step(face, moved)[1, 1] == 50.0
    # A share of 0 (a format-2 calibration, fitted without) gives eq. 23's face exactly.
    plain = FastPeltier(params, 0.0)
    for value in (0.5, 3.0, math.nan, 1.0):
        np.testing.assert_array_equal(plain.step(face, np.full(shape, value)), face)
    assert plain.share == 0.0 and stage.share == 0.15
    # Sequences give the same as the steps; the share is checked.
    faces = np.full((5, *shape), 50.0)
    qs = np.stack([q, q + 1.0, q + 1.0, q, q])
    expected = FastPeltier(params, 0.15)
    for k, row in enumerate(fast_peltier_face(params, faces, qs, 0.15)):
        np.testing.assert_array_equal(row, expected.step(faces[k], qs[k]))
    for bad in (1.5, -0.1, math.nan, True):
        with pytest.raises(ValueError, match='share'):
            FastPeltier(params, bad)


def test_the_fast_gradient_part_passes_its_share_at_once_and_leaves_the_steady_state() -> None:
    params = shipped_params()
    shape = params.shape
    pole = 1.0 - (params.b0_c_per_v + params.b1_c_per_v) / params.b_ss_c_per_v
    stage = FastPeltier(params, 0.0, FAST_GRADIENT_SHARE)
    face, q, v = np.full(shape, 50.0), np.zeros(shape), np.full(shape, 0.1)
    np.testing.assert_array_equal(stage.step(face, q, v), face)          # a start is no step
    step = stage.step(face, q, v - 0.3)                                  # V_S down by 0.3 V
    np.testing.assert_allclose(step - face, -0.3 * FAST_GRADIENT_SHARE * params.b_ss_c_per_v
                               * pole, rtol=1e-12)
    for _ in range(3000):                                                 # ~25 poles
        out = stage.step(face, q, v - 0.3)
    np.testing.assert_allclose(out, face, atol=1e-6)                     # eq. 5 unchanged
    # With both shares the parts add (one pole); a gradient share needs V_S.
    both = FastPeltier(params, 0.15, FAST_GRADIENT_SHARE)
    alone = (FastPeltier(params, 0.15), FastPeltier(params, 0.0, FAST_GRADIENT_SHARE))
    for k in range(4):
        qk, vk = q + 0.5 * k, v - 0.1 * k
        np.testing.assert_allclose(
            both.step(face, qk, vk) - face,
            alone[0].step(face, qk) - face + alone[1].step(face, q, vk) - face, rtol=1e-9)
    with pytest.raises(ValueError, match='seebeck_v'):
        both.step(face, q)
    for bad in (1.5, -1.5, math.nan, True):
        with pytest.raises(ValueError, match='gradient_share'):
            FastPeltier(params, 0.15, bad)


def test_the_thermal_estimator_drives_the_wire_with_eq23s_held_seebeck_voltage() -> None:
    # Through a gap eq. 23 holds V_S, and so does the gradient's fast part: a wild V_S of an
    # invalid sample moves neither the face nor the wire.
    params = shipped_params()
    shape = params.shape
    estimators = [ThermalEstimator(params, wire_prior(ArrayShape(*shape)),
                                   fast_gradient_share=FAST_GRADIENT_SHARE) for _ in range(2)]
    joule, q = np.full(shape, 0.5), np.full(shape, 0.2)
    for k in range(60):
        v = np.full(shape, 0.05 + 0.002 * k)
        for estimator in estimators:
            estimator.step(25.0, joule, v, peltier_w=q)
    valid = np.ones(shape, dtype=bool)
    valid[0, 0] = False
    wild = np.full(shape, 0.05 + 0.002 * 60)
    held = wild.copy()
    wild[0, 0], held[0, 0] = 5.0, 0.05 + 0.002 * 59
    a = estimators[0].step(25.0, joule, wild, valid, peltier_w=q).temp_c.copy()
    b = estimators[1].step(25.0, joule, held, valid, peltier_w=q).temp_c
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(estimators[0].face.seebeck_v[0, 0], held[0, 0])
