"""The sensorless estimator: eq. 5 and eq. 23 with the Peltier term, start-up, invalid samples,
rates, decimation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.estimation import (
    SEED_B_SS_C_PER_V,
    SEED_D_SS_C_PER_A2,
    SEED_E_SS_C_PER_W,
    Decimator,
    DynamicEstimator,
    EstimatorParams,
    Measurement,
    SegmentStatus,
    decimate,
    discretise,
    estimator_step,
    initial_state,
    seed_params,
    simulate,
    static_estimate,
)
from ted_array_driver.core.geometry import DEFAULT_SHAPE, ArrayShape

SHAPE = DEFAULT_SHAPE.shape
OK, HELD, INVALID = SegmentStatus.OK, SegmentStatus.HELD, SegmentStatus.INVALID


def uniform_params(b_ss=100.0, d_ss=5.0, b0=50.0, b1=-49.0, rate_hz=50.0,
                   e_ss=0.0) -> EstimatorParams:
    full = DEFAULT_SHAPE.full
    return EstimatorParams(full(b_ss), full(d_ss), full(b0), full(b1), rate_hz,
                           e_ss_c_per_w=full(e_ss))


def random_params(seed: int, rate_hz: float = 50.0) -> EstimatorParams:
    rng = np.random.default_rng(seed)
    return discretise(rng.uniform(90, 106, SHAPE), rng.uniform(6, 9, SHAPE),
                      rng.uniform(2, 4, SHAPE), rng.uniform(0.3, 0.7, SHAPE), rate_hz,
                      e_ss_c_per_w=rng.uniform(6, 10, SHAPE))


def peltier_of(joule: np.ndarray, seebeck: np.ndarray, current_a: float = 2.0) -> np.ndarray:
    """A Q consistent with P at a fixed current: i duty V_S with duty = P / i^2 (heating)."""
    return current_a * (joule / current_a**2) * seebeck


def test_static_estimate_is_eq5_computed_by_hand() -> None:
    params = uniform_params(b_ss=100.0, d_ss=5.0)
    temp = static_estimate(25.0, DEFAULT_SHAPE.full(2.0), DEFAULT_SHAPE.full(0.3), params,
                           peltier_w=DEFAULT_SHAPE.full(0.6))
    assert temp.shape == SHAPE
    assert_allclose(temp, 25.0 + 5.0 * 2.0 + 100.0 * 0.3, rtol=0, atol=1e-12)   # 65 degC


def test_static_estimate_with_the_peltier_term_is_computed_by_hand() -> None:
    # i = 2 A at duty 0.5 against V_S = 0.3 V: P = 4 * 0.5 = 2 A^2, Q = 2 * 0.5 * 0.3 = 0.3 W.
    # T = 25 + 5 * 2 + 9 * 0.3 + 100 * 0.3 = 25 + 10 + 2.7 + 30 = 67.7 degC
    params = uniform_params(b_ss=100.0, d_ss=5.0, e_ss=9.0)
    temp = static_estimate(25.0, DEFAULT_SHAPE.full(2.0), DEFAULT_SHAPE.full(0.3), params,
                           peltier_w=DEFAULT_SHAPE.full(0.3))
    assert_allclose(temp, 67.7, rtol=0, atol=1e-12)
    # cooling: i = 2 A at duty -0.5 against V_S = -0.1 V: Q = 2 * -0.5 * -0.1 = +0.1 W.
    # T = 25 + 5 * 2 + 9 * 0.1 + 100 * (-0.1) = 25.9 degC
    cool = static_estimate(25.0, DEFAULT_SHAPE.full(2.0), DEFAULT_SHAPE.full(-0.1), params,
                           peltier_w=DEFAULT_SHAPE.full(0.1))
    assert_allclose(cool, 25.9, rtol=0, atol=1e-12)


def test_static_estimate_broadcasts_over_a_recorded_sequence() -> None:
    params = random_params(1)
    joule = np.full((3, *SHAPE), 1.5)
    peltier = np.full((3, *SHAPE), 0.4)
    seebeck = np.full((3, *SHAPE), 0.2)
    hx = np.array([22.0, 23.0, 24.0])
    temp = static_estimate(hx[:, None, None], joule, seebeck, params, peltier_w=peltier)
    assert_allclose(temp[2], 24.0 + params.d_ss_c_per_a2 * 1.5 + params.e_ss_c_per_w * 0.4
                    + params.b_ss_c_per_v * 0.2, rtol=1e-14)


def test_every_entry_point_requires_q_and_checks_its_shape() -> None:
    params = uniform_params(e_ss=9.0)
    joule, seebeck = DEFAULT_SHAPE.full(2.0), DEFAULT_SHAPE.full(0.3)
    with pytest.raises(TypeError, match='peltier_w'):
        static_estimate(25.0, joule, seebeck, params)   # type: ignore[call-arg]
    with pytest.raises(ValueError, match='peltier_w'):
        static_estimate(25.0, joule, seebeck, params, peltier_w=np.ones(8))
    estimator = DynamicEstimator(params)
    with pytest.raises(TypeError, match='peltier_w'):
        estimator.step(25.0, joule, seebeck, None)   # type: ignore[call-arg]
    with pytest.raises(ValueError, match='shape'):
        estimator.step(25.0, joule, seebeck, peltier_w=np.ones((8, 12)))
    with pytest.raises(ValueError, match='peltier_w must have shape'):
        estimator_step(initial_state(), Measurement(25.0, joule, np.ones(8), seebeck,
                                                    np.ones(SHAPE, dtype=bool)), params)
    with pytest.raises(TypeError):   # the two-input Measurement no longer builds
        Measurement(25.0, joule, seebeck, np.ones(SHAPE, dtype=bool))   # type: ignore[call-arg]
    n = 3
    with pytest.raises(TypeError, match='peltier_w'):
        simulate(params, np.full(n, 25.0), np.zeros((n, *SHAPE)),   # type: ignore[call-arg]
                 np.zeros((n, *SHAPE)))
    with pytest.raises(ValueError, match='peltier_w'):
        simulate(params, np.full(n, 25.0), np.zeros((n, *SHAPE)), np.zeros((n, *SHAPE)),
                 peltier_w=np.zeros((n + 1, *SHAPE)))


def test_seed_defaults_are_the_zero_order_hold_discretisation_of_eq20() -> None:
    params = seed_params(rate_hz=50.0)
    a1 = math.exp(-0.02 / 3.0)
    assert_allclose(params.b_ss_c_per_v, SEED_B_SS_C_PER_V)
    assert_allclose(params.d_ss_c_per_a2, SEED_D_SS_C_PER_A2)
    assert_allclose(params.a1, a1, rtol=1e-14)
    assert_allclose(params.b0_c_per_v, 98.4 * 0.5, rtol=1e-14)
    assert_allclose(params.b1_c_per_v, 98.4 * (0.5 - a1), rtol=1e-14)
    # eq. 22: the dynamic model agrees with the static one for constant inputs.
    assert_allclose(params.b0_c_per_v + params.b1_c_per_v, 98.4 * (1 - a1), rtol=1e-12)
    assert_allclose(params.c0, 1 - a1, rtol=1e-12)
    assert_allclose(params.d0_c_per_a2, (1 - a1) * 7.37, rtol=1e-12)
    assert_allclose(params.time_constant_s, 3.0, rtol=1e-12)
    assert_allclose(params.alpha, 0.5, rtol=1e-12)
    # the seed's eq. 5 has no Peltier term
    assert SEED_E_SS_C_PER_W == 0.0
    assert_array_equal(params.e_ss_c_per_w, 0.0)
    assert_array_equal(params.e0_c_per_w, 0.0)
    assert params.e_ss_c_per_w.shape == SHAPE


def test_e_ss_defaults_to_zero_takes_a_scalar_and_must_not_be_negative() -> None:
    full = DEFAULT_SHAPE.full
    params = EstimatorParams(full(100.0), full(5.0), full(50.0), full(-49.0), 50.0)
    assert_array_equal(params.e_ss_c_per_w, np.zeros(SHAPE))
    scalar = EstimatorParams(full(100.0), full(5.0), full(50.0), full(-49.0), 50.0,
                             e_ss_c_per_w=9.0)
    assert_array_equal(scalar.e_ss_c_per_w, full(9.0))
    assert_allclose(scalar.e0_c_per_w, scalar.c0 * 9.0, rtol=1e-15)
    bad = full(9.0)
    bad[4, 2] = -0.1
    with pytest.raises(CalibrationError, match='e_ss_c_per_w must be >= 0 at axis 4 segment 2'):
        EstimatorParams(full(100.0), full(5.0), full(50.0), full(-49.0), 50.0,
                        e_ss_c_per_w=bad)
    with pytest.raises(CalibrationError, match='differ in shape'):
        EstimatorParams(full(100.0), full(5.0), full(50.0), full(-49.0), 50.0,
                        e_ss_c_per_w=np.zeros((12, 4)))
    with pytest.raises(CalibrationError, match='e_ss_c_per_w is not finite'):
        EstimatorParams(full(100.0), full(5.0), full(50.0), full(-49.0), 50.0,
                        e_ss_c_per_w=math.nan)
    with pytest.raises(ValueError):
        scalar.e_ss_c_per_w[0, 0] = 1.0   # read-only like the others


def hand_state(temp_c: float, seebeck_v: float):
    state = initial_state()
    return state._replace(
        temp_c=DEFAULT_SHAPE.full(temp_c), last_seebeck_v=DEFAULT_SHAPE.full(seebeck_v),
        last_joule_a2=DEFAULT_SHAPE.full(2.0), last_peltier_w=DEFAULT_SHAPE.full(0.3),
        last_heat_exchanger_c=25.0, status=np.full(SHAPE, OK, dtype=np.uint8))


def test_one_dynamic_step_is_eq23_computed_by_hand() -> None:
    # b_ss 100, d_ss 5, b0 50, b1 -49; T_{t-1} 60, V_{t-1} 0.30; now T_C 25, P 2, V 0.32:
    # e = (25 + 5 * 2 - 60) / 100 = -0.25
    # T = 60 + 50 * (-0.25 + 0.32) - 49 * (-0.25 + 0.30) = 60 + 3.5 - 2.45 = 61.05
    params = uniform_params()
    measurement = Measurement(25.0, DEFAULT_SHAPE.full(2.0), DEFAULT_SHAPE.full(0.32),
                              DEFAULT_SHAPE.full(0.32), np.ones(SHAPE, dtype=bool))
    pure = estimator_step(hand_state(60.0, 0.30), measurement, params)
    assert_allclose(pure.temp_c, 61.05, rtol=0, atol=1e-12)
    assert_array_equal(pure.status, OK)
    estimator = DynamicEstimator(params)
    estimator.set_state(hand_state(60.0, 0.30))
    out = estimator.step(25.0, measurement.joule_a2, measurement.seebeck_v, measurement.valid,
                         peltier_w=measurement.peltier_w)
    assert_allclose(out.temp_c, 61.05, rtol=0, atol=1e-12)


def test_one_dynamic_step_with_the_peltier_term_is_computed_by_hand() -> None:
    # As above with e_ss 9 and Q 0.32 W (2 A at duty 0.5 against 0.32 V):
    # a1 = 1 - (50 - 49) / 100 = 0.99, c0 = 0.01, e0 = c0 * 9 = 0.09
    # e = (25 + 5 * 2 + 9 * 0.32 - 60) / 100 = (37.88 - 60) / 100 = -0.2212
    # T = 60 + 50 * (-0.2212 + 0.32) - 49 * (-0.2212 + 0.30) = 60 + 4.94 - 3.8612 = 61.0788
    params = uniform_params(e_ss=9.0)
    assert_allclose(params.e0_c_per_w, 0.09, rtol=1e-12)
    measurement = Measurement(25.0, DEFAULT_SHAPE.full(2.0), DEFAULT_SHAPE.full(0.32),
                              DEFAULT_SHAPE.full(0.32), np.ones(SHAPE, dtype=bool))
    pure = estimator_step(hand_state(60.0, 0.30), measurement, params)
    assert_allclose(pure.temp_c, 61.0788, rtol=0, atol=1e-12)
    assert_array_equal(pure.status, OK)
    assert_array_equal(pure.last_peltier_w, 0.32)
    estimator = DynamicEstimator(params)
    estimator.set_state(hand_state(60.0, 0.30))
    out = estimator.step(25.0, measurement.joule_a2, measurement.seebeck_v, measurement.valid,
                         peltier_w=measurement.peltier_w)
    assert_allclose(out.temp_c, 61.0788, rtol=0, atol=1e-12)
    # A fresh segment starts from eq. 5 with the term: 25 + 10 + 2.88 + 32 = 69.88 degC.
    fresh = DynamicEstimator(params).step(25.0, measurement.joule_a2, measurement.seebeck_v,
                                          peltier_w=measurement.peltier_w)
    assert_allclose(fresh.temp_c, 69.88, rtol=0, atol=1e-12)
    first = estimator_step(initial_state(), measurement, params)
    assert_allclose(first.temp_c, 69.88, rtol=0, atol=1e-12)


def test_constant_inputs_give_the_static_estimate_from_the_first_step() -> None:
    rng = np.random.default_rng(2)
    params = random_params(2)
    joule, seebeck = rng.uniform(0, 6, SHAPE), rng.uniform(0, 0.8, SHAPE)
    peltier = peltier_of(joule, seebeck)
    expected = static_estimate(27.0, joule, seebeck, params, peltier_w=peltier)
    estimator = DynamicEstimator(params)
    for _ in range(300):
        out = estimator.step(27.0, joule, seebeck, peltier_w=peltier)
        assert_allclose(out.temp_c, expected, rtol=0, atol=1e-9)
        assert_array_equal(out.status, OK)


def test_a_q_step_moves_the_estimate_with_the_pole_of_the_joule_heat() -> None:
    # Q enters like P (heat into the plate through R_HE): a Q step of 1 W and a P step of
    # e_ss / d_ss A^2 give the same response, approaching e_ss * 1 W with the time constant.
    params = random_params(9)
    n = 400
    zeros = np.zeros((n, *SHAPE))
    step = np.ones((n, *SHAPE))
    step[0] = 0.0
    by_q = simulate(params, np.full(n, 25.0), zeros, zeros, peltier_w=step).temp_c
    by_p = simulate(params, np.full(n, 25.0), step * params.e_ss_c_per_w / params.d_ss_c_per_a2,
                    zeros, peltier_w=zeros).temp_c
    assert_allclose(by_q, by_p, rtol=0, atol=1e-9)
    t = np.arange(n)[:, None, None] / params.rate_hz
    analytic = 25.0 + params.e_ss_c_per_w * (1.0 - params.a1 ** (t * params.rate_hz))
    assert_allclose(by_q, analytic, rtol=0, atol=1e-9)


def v_step_response(params: EstimatorParams, duration_s: float, step_v: float) -> np.ndarray:
    """Run from equilibrium at V_S = 0, T_C = 25, P = 0 with a V_S step at t = 0."""
    n = int(round(duration_s * params.rate_hz)) + 1
    seebeck = np.full((n + 1, *SHAPE), step_v)
    seebeck[0] = 0.0   # one sample before t = 0 sets the equilibrium
    zeros = np.zeros((n + 1, *SHAPE))
    result = simulate(params, np.full(n + 1, 25.0), zeros, seebeck, peltier_w=zeros)
    return result.temp_c[1:]


def test_a_seebeck_step_follows_the_continuous_model_at_every_sample() -> None:
    params = random_params(3)
    for rate_hz in (50.0, 200.0):
        converted = params.at_rate(rate_hz)
        temp = v_step_response(converted, 6.0, 0.4)
        t = np.arange(temp.shape[0]) / rate_hz
        tau, alpha, b_ss = params.time_constant_s, params.alpha, params.b_ss_c_per_v
        analytic = 25.0 + b_ss * 0.4 * (1 - alpha * np.exp(-t[:, None, None] / tau))   # eq. 20
        assert_allclose(temp, analytic, rtol=0, atol=1e-9)


def test_rate_conversion_round_trips_50_to_200_to_50_hz() -> None:
    params = random_params(4)
    back = params.at_rate(200.0).at_rate(50.0)
    for name in ('b_ss_c_per_v', 'd_ss_c_per_a2', 'e_ss_c_per_w', 'b0_c_per_v', 'b1_c_per_v'):
        assert_allclose(getattr(back, name), getattr(params, name), rtol=1e-12, atol=1e-12)
    assert back.rate_hz == 50.0
    assert params.at_rate(50.0) is params
    # e_ss, like d_ss, does not depend on the rate; e0 = c0 e_ss does
    fast = params.at_rate(200.0)
    assert_array_equal(fast.e_ss_c_per_w, params.e_ss_c_per_w)
    assert_allclose(fast.e0_c_per_w, fast.c0 * params.e_ss_c_per_w, rtol=1e-15)


def test_converted_model_step_responses_match_at_common_sample_times() -> None:
    params = random_params(5)
    fast = params.at_rate(200.0)
    assert_allclose(v_step_response(fast, 5.0, 0.3)[::4], v_step_response(params, 5.0, 0.3),
                    rtol=0, atol=1e-9)
    # A P step: the window ending at the first sample after t = 0 is the first with new P.
    # The same for a Q step, and for both together.
    for p_step, q_step in ((4.0, 0.0), (0.0, 1.2), (4.0, 1.2)):
        responses = []
        for p in (params, fast):
            n = int(round(5.0 * p.rate_hz)) + 1
            joule = np.full((n, *SHAPE), p_step)
            peltier = np.full((n, *SHAPE), q_step)
            joule[0] = peltier[0] = 0.0
            responses.append(simulate(p, np.full(n, 25.0), joule, np.zeros((n, *SHAPE)),
                                      peltier_w=peltier).temp_c)
        assert_allclose(responses[1][::4], responses[0], rtol=0, atol=1e-9)


def test_parameters_are_validated_and_name_the_bad_segment() -> None:
    good = uniform_params()
    bad_b_ss = good.b_ss_c_per_v.copy()
    bad_b_ss[3, 5] = -1.0
    with pytest.raises(CalibrationError, match='axis 3 segment 5'):
        EstimatorParams(bad_b_ss, good.d_ss_c_per_a2, good.b0_c_per_v, good.b1_c_per_v, 50.0)
    nan = good.d_ss_c_per_a2.copy()
    nan[0, 1] = math.nan
    with pytest.raises(CalibrationError, match='not finite at axis 0 segment 1'):
        EstimatorParams(good.b_ss_c_per_v, nan, good.b0_c_per_v, good.b1_c_per_v, 50.0)
    with pytest.raises(CalibrationError, match='unstable'):   # b0 + b1 <= 0: a1 >= 1
        uniform_params(b0=50.0, b1=-50.0)
    with pytest.raises(CalibrationError, match='unstable'):   # b0 + b1 >= b_ss: a1 <= 0
        uniform_params(b0=150.0, b1=-40.0)
    with pytest.raises(CalibrationError, match='differ in shape'):
        EstimatorParams(good.b_ss_c_per_v, good.d_ss_c_per_a2[:, :4], good.b0_c_per_v,
                        good.b1_c_per_v, 50.0)
    with pytest.raises(CalibrationError, match='rate_hz'):
        uniform_params(rate_hz=0.0)


def test_parameter_arrays_are_read_only() -> None:
    params = uniform_params()
    with pytest.raises(ValueError):
        params.b0_c_per_v[0, 0] = 1.0


def run_with_gap(gap_steps: int, segment=(3, 5), max_hold_s: float = 0.1,
                 max_bridge_s: float = 2.0):
    """Ten good steps, then ``gap_steps`` invalid samples at ``segment``, then good again."""
    rng = np.random.default_rng(6)
    params = random_params(6)
    estimator = DynamicEstimator(params, max_hold_s, max_bridge_s)
    joule, seebeck = rng.uniform(0, 6, SHAPE), rng.uniform(0, 0.8, SHAPE)
    peltier = rng.uniform(0, 1.5, SHAPE)
    outputs = []
    for k in range(10 + gap_steps + 3):
        valid = np.ones(SHAPE, dtype=bool)
        v = seebeck + 0.01 * k   # a ramp, so that a held V_S differs from the live one
        if 10 <= k < 10 + gap_steps:
            valid[segment] = False
        out = estimator.step(25.0, joule, v, valid, peltier_w=peltier)
        outputs.append((out.temp_c.copy(), out.status.copy(), out.hold_steps.copy(), v))
    return params, joule, peltier, outputs


def test_a_short_gap_is_held_by_the_model_with_the_last_valid_seebeck_voltage() -> None:
    params, joule, peltier, outputs = run_with_gap(3)
    a, s = 3, 5
    temp = outputs[9][0][a, s]
    last_v = outputs[9][3][a, s]
    for k in range(10, 13):
        temp_k, status, hold, _ = outputs[k]
        assert status[a, s] == HELD and hold[a, s] == k - 9
        # eq. 23 with V_t = V_{t-1} = the last valid V_S
        temp = (params.a1[a, s] * temp + params.c0[a, s] * 25.0
                + params.d0_c_per_a2[a, s] * joule[a, s]
                + params.e0_c_per_w[a, s] * peltier[a, s]
                + (params.b0_c_per_v[a, s] + params.b1_c_per_v[a, s]) * last_v)
        assert temp_k[a, s] == pytest.approx(temp, abs=1e-9)
        others = np.ones(SHAPE, dtype=bool)
        others[a, s] = False
        assert np.all(status[others] == OK)
    assert outputs[13][1][a, s] == OK and outputs[13][2][a, s] == 0


def test_a_gap_longer_than_max_hold_is_nan_but_resumes_from_the_propagated_state() -> None:
    params, joule, peltier, outputs = run_with_gap(8)   # 50 Hz, 0.1 s: 5 samples may be held
    a, s = 3, 5
    statuses = [outputs[k][1][a, s] for k in range(10, 18)]
    assert statuses == [HELD] * 5 + [INVALID] * 3
    assert all(math.isnan(outputs[k][0][a, s]) for k in range(15, 18))
    # Underneath the NaN the model ran on with the last valid V_S, and resumes from there.
    temp, last_v = outputs[9][0][a, s], outputs[9][3][a, s]
    for _ in range(8):
        temp = (params.a1[a, s] * temp + params.c0[a, s] * 25.0
                + params.d0_c_per_a2[a, s] * joule[a, s]
                + params.e0_c_per_w[a, s] * peltier[a, s]
                + (params.b0_c_per_v[a, s] + params.b1_c_per_v[a, s]) * last_v)
    temp_18, status, hold, v = outputs[18]
    assert status[a, s] == OK and hold[a, s] == 0
    resumed = (params.a1[a, s] * temp + params.c0[a, s] * 25.0
               + params.d0_c_per_a2[a, s] * joule[a, s] + params.e0_c_per_w[a, s] * peltier[a, s]
               + params.b0_c_per_v[a, s] * v[a, s] + params.b1_c_per_v[a, s] * last_v)
    assert temp_18[a, s] == pytest.approx(resumed, abs=1e-9)
    static = static_estimate(25.0, joule, v, params, peltier_w=peltier)[a, s]
    assert abs(resumed - static) > 1.0   # the ramp of V_S: re-initialising would differ


def test_a_gap_longer_than_max_bridge_reinitialises_the_segment_from_eq5() -> None:
    params, joule, peltier, outputs = run_with_gap(8, max_bridge_s=0.12)   # 6 samples
    a, s = 3, 5
    statuses = [outputs[k][1][a, s] for k in range(10, 18)]
    assert statuses == [HELD] * 5 + [INVALID] * 3
    temp, status, hold, v = outputs[18]
    assert status[a, s] == OK and hold[a, s] == 0
    expected = static_estimate(25.0, joule, v, params, peltier_w=peltier)[a, s]
    assert temp[a, s] == pytest.approx(expected, abs=1e-9)


def test_the_pure_step_keeps_the_propagated_state_of_a_bridged_segment() -> None:
    params = uniform_params(e_ss=9.0)   # a1 0.99, c0 0.01; static 25 + 10 + 2.7 + 30 = 67.7
    joule, seebeck, peltier = (DEFAULT_SHAPE.full(v) for v in (2.0, 0.3, 0.3))
    state = estimator_step(initial_state(), Measurement(25.0, joule, peltier, seebeck,
                                                        np.ones(SHAPE, dtype=bool)), params)
    gap = np.ones(SHAPE, dtype=bool)
    gap[1, 2] = False
    for _ in range(7):   # 5 held, 2 bridged; P 0 now (outputs off): decays towards 55
        state = estimator_step(state, Measurement(25.0, DEFAULT_SHAPE.full(0.0),
                                                  DEFAULT_SHAPE.full(0.0), seebeck, gap),
                               params, max_hold_s=0.1, max_bridge_s=1.0)
    assert state.status[1, 2] == INVALID and math.isnan(state.temp_c[1, 2])
    expected = 55.0 + 12.7 * 0.99 ** 7
    assert state.bridged_temp_c is not None
    assert state.bridged_temp_c[1, 2] == pytest.approx(expected, abs=1e-9)
    assert np.isnan(state.bridged_temp_c[gap]).all()


def test_a_nan_seebeck_voltage_is_an_invalid_sample_even_if_flagged_valid() -> None:
    estimator = DynamicEstimator(uniform_params())
    seebeck = DEFAULT_SHAPE.full(0.3)
    peltier = DEFAULT_SHAPE.full(0.15)
    estimator.step(25.0, DEFAULT_SHAPE.full(1.0), seebeck, peltier_w=peltier)
    seebeck[0, 0] = math.nan
    out = estimator.step(25.0, DEFAULT_SHAPE.full(1.0), seebeck, np.ones(SHAPE, dtype=bool),
                         peltier_w=peltier)
    assert out.status[0, 0] == HELD and np.isfinite(out.temp_c[0, 0])
    assert np.count_nonzero(out.status == OK) == 95


def test_a_nan_q_holds_the_segment_with_its_last_finite_q_like_a_nan_p() -> None:
    # b_ss 100, d_ss 5, e_ss 9, P 2, Q 0.3, V 0.3, T_C 25: static 25 + 10 + 2.7 + 30 = 67.7.
    params = uniform_params(e_ss=9.0)
    estimator = DynamicEstimator(params)
    joule, seebeck = DEFAULT_SHAPE.full(2.0), DEFAULT_SHAPE.full(0.3)
    peltier = DEFAULT_SHAPE.full(0.3)
    state = initial_state()
    for k in range(3):
        q = peltier.copy()
        if k > 0:
            q[2, 6] = math.nan
        out = estimator.step(25.0, joule, seebeck, peltier_w=q)
        state = estimator_step(state, Measurement(25.0, joule, q, seebeck,
                                                  np.ones(SHAPE, dtype=bool)), params)
        assert_array_equal(out.status, state.status)
        assert_allclose(out.temp_c, state.temp_c, rtol=0, atol=1e-12)
    assert out.status[2, 6] == HELD and out.hold_steps[2, 6] == 2
    assert np.count_nonzero(out.status == OK) == 95
    # held with the last finite Q (and V_S): still at the static equilibrium, not at Q = 0
    assert_allclose(out.temp_c, 67.7, rtol=0, atol=1e-9)
    assert state.last_peltier_w[2, 6] == 0.3


def test_a_nan_heat_exchanger_temperature_holds_every_segment_then_invalidates_all() -> None:
    estimator = DynamicEstimator(uniform_params(e_ss=9.0), max_hold_s=0.04)   # 2 at 50 Hz
    joule, seebeck = DEFAULT_SHAPE.full(1.0), DEFAULT_SHAPE.full(0.3)
    q = DEFAULT_SHAPE.full(0.2)   # e_ss * Q = 1.8 degC
    estimator.step(25.0, joule, seebeck, peltier_w=q)
    held = estimator.step(math.nan, joule, seebeck, peltier_w=q)
    assert_array_equal(held.status, HELD)
    assert_allclose(held.temp_c, 25.0 + 5.0 + 1.8 + 30.0, atol=1e-9)   # held T_C: static
    estimator.step(math.nan, joule, seebeck, peltier_w=q)
    out = estimator.step(math.nan, joule, seebeck, peltier_w=q)
    assert_array_equal(out.status, INVALID)
    assert np.all(np.isnan(out.temp_c))
    # T_C back: resumed from the propagated state (61.8), which sees the new T_C through c0.
    out = estimator.step(26.0, joule, seebeck, peltier_w=q)
    assert_array_equal(out.status, OK)
    assert_allclose(out.temp_c, 61.8 + 0.01 * 1.0, atol=1e-9)


def test_after_a_gap_beyond_max_bridge_a_returning_heat_exchanger_reinitialises_all() -> None:
    estimator = DynamicEstimator(uniform_params(e_ss=9.0), max_hold_s=0.04, max_bridge_s=0.04)
    joule, seebeck, q = DEFAULT_SHAPE.full(1.0), DEFAULT_SHAPE.full(0.3), DEFAULT_SHAPE.full(0.2)
    estimator.step(25.0, joule, seebeck, peltier_w=q)
    for _ in range(3):
        out = estimator.step(math.nan, joule, seebeck, peltier_w=q)
    assert_array_equal(out.status, INVALID)
    out = estimator.step(26.0, joule, seebeck, peltier_w=q)
    assert_array_equal(out.status, OK)
    assert_allclose(out.temp_c, 26.0 + 5.0 + 1.8 + 30.0, atol=1e-9)


def test_a_finite_p_and_q_of_an_unusable_sample_drive_the_model_through_the_gap() -> None:
    # What the driver does with the duty it commanded: P and Q given, V_S unknown.
    params = uniform_params(e_ss=9.0)
    estimator = DynamicEstimator(params)
    joule, seebeck, q = DEFAULT_SHAPE.full(2.0), DEFAULT_SHAPE.full(0.3), DEFAULT_SHAPE.full(0.3)
    estimator.step(25.0, joule, seebeck, peltier_w=q)     # 67.7 degC, at equilibrium
    lost = np.zeros(SHAPE, dtype=bool)
    out = estimator.step(25.0, DEFAULT_SHAPE.full(0.0), DEFAULT_SHAPE.full(math.nan), lost,
                         peltier_w=DEFAULT_SHAPE.full(0.0))   # outputs off, V_S lost
    assert_array_equal(out.status, HELD)
    # T = a1 67.7 + c0 (25 + 0 + 0) + (b0 + b1) 0.3 = 67.023 + 0.25 + 0.3
    assert_allclose(out.temp_c, 0.99 * 67.7 + 0.25 + 0.3, atol=1e-9)


def test_a_segment_never_valid_stays_invalid_and_nan() -> None:
    estimator = DynamicEstimator(uniform_params())
    valid = np.ones(SHAPE, dtype=bool)
    valid[11, 7] = False
    for _ in range(20):
        out = estimator.step(25.0, DEFAULT_SHAPE.full(1.0), DEFAULT_SHAPE.full(0.3), valid,
                             peltier_w=DEFAULT_SHAPE.full(0.15))
    assert out.status[11, 7] == INVALID and math.isnan(out.temp_c[11, 7])
    assert out.hold_steps[11, 7] == 20


def test_estimator_outputs_are_read_only_views() -> None:
    estimator = DynamicEstimator(uniform_params())
    out = estimator.step(25.0, DEFAULT_SHAPE.full(1.0), DEFAULT_SHAPE.full(0.3),
                         peltier_w=DEFAULT_SHAPE.full(0.15))
    with pytest.raises(ValueError):
        out.temp_c[0, 0] = 0.0


def test_estimator_rejects_inputs_of_the_wrong_shape() -> None:
    estimator = DynamicEstimator(uniform_params())
    q = DEFAULT_SHAPE.full(0.15)
    with pytest.raises(ValueError, match='shape'):
        estimator.step(25.0, np.ones(8), DEFAULT_SHAPE.full(0.3), peltier_w=q)
    with pytest.raises(ValueError, match='shape'):
        estimator.step(25.0, DEFAULT_SHAPE.full(1.0), DEFAULT_SHAPE.full(0.3), np.ones((8, 12)),
                       peltier_w=q)
    with pytest.raises(ValueError, match='shape'):
        estimator.step(25.0, DEFAULT_SHAPE.full(1.0), DEFAULT_SHAPE.full(0.3),
                       peltier_w=np.ones(SHAPE[::-1]))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), fault_rate=st.floats(0.0, 0.7),
       nan_rate=st.floats(0.0, 0.2), hx_nan_rate=st.floats(0.0, 0.2),
       max_hold_s=st.sampled_from([0.0, 0.02, 0.1, 0.5]),
       max_bridge_s=st.sampled_from([0.0, 0.06, 0.2, 2.0]))
def test_the_in_place_estimator_agrees_with_the_pure_step_function(
        seed, fault_rate, nan_rate, hx_nan_rate, max_hold_s, max_bridge_s) -> None:
    rng = np.random.default_rng(seed)
    params = random_params(seed % 1000)
    estimator = DynamicEstimator(params, max_hold_s, max_bridge_s)
    state = initial_state()
    for k in range(40):
        joule, seebeck = rng.uniform(0, 6, SHAPE), rng.uniform(0, 0.8, SHAPE)
        peltier = rng.uniform(0, 1.5, SHAPE)
        seebeck[rng.random(SHAPE) < nan_rate] = math.nan
        joule[rng.random(SHAPE) < nan_rate] = math.nan
        peltier[rng.random(SHAPE) < nan_rate] = math.nan
        bursty = (k // 5) % 2 == 1   # alternate clean and faulty stretches
        valid = rng.random(SHAPE) >= (fault_rate if bursty else 0.0)
        hx = math.nan if rng.random() < hx_nan_rate else 25.0 + 0.1 * k
        out = estimator.step(hx, joule, seebeck, valid, peltier_w=peltier)
        state = estimator_step(state, Measurement(hx, joule, peltier, seebeck, valid), params,
                               max_hold_s, max_bridge_s)
        if k % 13 == 12:   # the state round-trips through set_state, bridged segments too
            estimator.set_state(estimator.state())
        assert_array_equal(out.status, state.status)
        assert_array_equal(out.hold_steps, state.hold_steps)
        assert_allclose(out.temp_c, state.temp_c, rtol=1e-12, atol=1e-9, equal_nan=True)
        assert np.all(np.isnan(out.temp_c) == (out.status == INVALID))
        assert_allclose(estimator.state().bridged_temp_c, state.bridged_temp_c, rtol=1e-12,
                        atol=1e-9, equal_nan=True)


def test_simulate_equals_stepping_the_estimator() -> None:
    rng = np.random.default_rng(7)
    params = random_params(7)
    n = 50
    hx = 25.0 + rng.normal(0, 0.1, n)
    joule, seebeck = rng.uniform(0, 6, (n, *SHAPE)), rng.uniform(0, 0.8, (n, *SHAPE))
    peltier = rng.uniform(0, 1.5, (n, *SHAPE))
    valid = rng.random((n, *SHAPE)) > 0.1
    result = simulate(params, hx, joule, seebeck, valid, peltier_w=peltier)
    estimator = DynamicEstimator(params)
    for t in range(n):
        out = estimator.step(hx[t], joule[t], seebeck[t], valid[t], peltier_w=peltier[t])
        assert_allclose(result.temp_c[t], out.temp_c, rtol=0, atol=0, equal_nan=True)
        assert_array_equal(result.status[t], out.status)


def test_decimation_computes_joule_heat_over_the_window_not_from_the_means() -> None:
    shape = ArrayShape(1, 1)
    current = np.array([1.0, 2.0, 3.0, 4.0]).reshape(4, 1, 1)
    duty = np.array([0.5, -0.5, 1.0, 0.0]).reshape(4, 1, 1)
    seebeck = np.array([0.1, 0.2, 0.3, 0.4]).reshape(4, 1, 1)
    window = decimate(seebeck, current, duty, factor=4)
    # mean(i^2 |d|) = (0.5 + 2 + 9 + 0) / 4 = 2.875, not mean(i)^2 |mean(d)| = 1.5625
    assert_allclose(window.joule_a2, [[[2.875]]], rtol=1e-14)
    assert_allclose(window.duty, [[[0.25]]], rtol=1e-14)
    assert_allclose(window.seebeck_v, [[[0.25]]], rtol=1e-14)
    assert window.valid.all() and window.valid_samples[0, 0, 0] == 4
    online = Decimator(4, shape)
    results = [online.push(seebeck[k], current[k], duty[k]) for k in range(4)]
    assert results[:3] == [None, None, None] and results[3] is not None
    assert_allclose(results[3].joule_a2, [[2.875]], rtol=1e-14)


def test_decimation_computes_the_peltier_work_over_the_window_not_from_the_means() -> None:
    shape = ArrayShape(1, 1)
    current = np.array([1.0, 2.0, 3.0, 4.0]).reshape(4, 1, 1)
    duty = np.array([0.5, -0.5, 1.0, 0.0]).reshape(4, 1, 1)
    seebeck = np.array([0.1, -0.2, 0.3, 0.4]).reshape(4, 1, 1)
    # mean(i d V) = (0.05 + 0.2 + 0.9 + 0) / 4 = 0.2875 W; the cooling sample (d < 0, V < 0)
    # adds, as it should; mean(i) mean(d) mean(V) = 2.5 * 0.25 * 0.15 = 0.09375 W would not.
    window = decimate(seebeck, current, duty, factor=4)
    assert_allclose(window.peltier_w, [[[0.2875]]], rtol=1e-14)
    online = Decimator(4, shape)
    results = [online.push(seebeck[k], current[k], duty[k]) for k in range(4)]
    assert results[3] is not None
    assert_allclose(results[3].peltier_w, [[0.2875]], rtol=1e-14)
    # over the same usable samples as P: drop the third one (0.9 W) and a NaN V_S
    valid = np.array([True, True, False, True]).reshape(4, 1, 1)
    partial = decimate(seebeck, current, duty, valid, factor=4)
    assert_allclose(partial.peltier_w, [[[(0.05 + 0.2 + 0.0) / 3]]], rtol=1e-14)
    assert_allclose(partial.joule_a2, [[[(0.5 + 2.0 + 0.0) / 3]]], rtol=1e-14)
    seebeck[0] = math.nan
    nan_v = decimate(seebeck, current, duty, valid, factor=4, min_valid=2)
    assert_allclose(nan_v.peltier_w, [[[(0.2 + 0.0) / 2]]], rtol=1e-14)
    assert_allclose(nan_v.joule_a2, [[[(2.0 + 0.0) / 2]]], rtol=1e-14)
    invalid = decimate(seebeck, current, duty, valid, factor=4)   # 2 of 4: not a majority
    assert not invalid.valid[0, 0, 0] and math.isnan(invalid.peltier_w[0, 0, 0])


def test_a_window_is_valid_with_a_strict_majority_of_usable_samples() -> None:
    seebeck = np.array([0.1, 0.2, 0.3, 0.4] * 2).reshape(8, 1, 1)
    current = np.full((8, 1, 1), 2.0)
    duty = np.full((8, 1, 1), 0.5)
    valid = np.array([True, False, True, True, False, True, False, False]).reshape(8, 1, 1)
    windows = decimate(seebeck, current, duty, valid, factor=4)
    # first window: 3 of 4 usable -> valid, the mean of the three
    assert windows.valid[0, 0, 0] and windows.valid_samples[0, 0, 0] == 3
    assert_allclose(windows.seebeck_v[0], [[(0.1 + 0.3 + 0.4) / 3]], rtol=1e-14)
    # second window: 1 of 4 usable -> invalid, NaN
    assert not windows.valid[1, 0, 0] and math.isnan(windows.seebeck_v[1, 0, 0])
    # a NaN current makes a sample unusable even if flagged valid
    current[0] = math.nan
    assert decimate(seebeck, current, duty, valid, factor=4).valid_samples[0, 0, 0] == 2


def test_the_online_decimator_matches_the_offline_one() -> None:
    rng = np.random.default_rng(8)
    n = 40
    seebeck, current = rng.uniform(0, 0.8, (n, *SHAPE)), rng.uniform(0, 3, (n, *SHAPE))
    duty = rng.uniform(-1, 1, (n, *SHAPE))
    valid = rng.random((n, *SHAPE)) > 0.3
    offline = decimate(seebeck, current, duty, valid, factor=4)
    online = Decimator(4)
    windows = [w for k in range(n) if (w := online.push(seebeck[k], current[k], duty[k],
                                                        valid[k])) is not None]
    assert len(windows) == n // 4
    for m, window in enumerate(windows):
        for name in ('seebeck_v', 'joule_a2', 'peltier_w', 'duty'):
            assert_allclose(getattr(window, name), getattr(offline, name)[m], rtol=1e-12,
                            equal_nan=True)
        assert_array_equal(window.valid, offline.valid[m])


def test_decimated_windows_feed_the_estimator() -> None:
    params = seed_params()
    decimator, estimator = Decimator(4), DynamicEstimator(params)
    current, duty = DEFAULT_SHAPE.full(2.0), DEFAULT_SHAPE.full(-0.5)
    seebeck = DEFAULT_SHAPE.full(0.3)
    for _ in range(8):
        window = decimator.push(seebeck, current, duty)
        if window is not None:
            out = estimator.step(25.0, window.joule_a2, window.seebeck_v, window.valid,
                                 peltier_w=window.peltier_w)
    assert_allclose(out.temp_c, 25.0 + 7.37 * 2.0 + 98.4 * 0.3, atol=1e-9)   # P = 4 * 0.5
    # with e_ss: Q = 2 * -0.5 * 0.3 = -0.3 W (a TED driven against its own EMF)
    fitted = discretise(98.4, 7.37, 3.0, 0.5, 50.0, e_ss_c_per_w=9.0)
    decimator, estimator = Decimator(4), DynamicEstimator(fitted)
    for _ in range(8):
        window = decimator.push(seebeck, current, duty)
        if window is not None:
            assert_allclose(window.peltier_w, -0.3, rtol=1e-14)
            out = estimator.step(25.0, window.joule_a2, window.seebeck_v, window.valid,
                                 peltier_w=window.peltier_w)
    assert_allclose(out.temp_c, 25.0 + 7.37 * 2.0 - 9.0 * 0.3 + 98.4 * 0.3, atol=1e-9)
