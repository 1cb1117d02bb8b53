"""Identification of eq. 5 and eq. 23 from synthetic calibration data with known parameters."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from ted_array_driver.calibration import Calibration
from ted_array_driver.errors import CalibrationError
from ted_array_driver.estimation import simulate
from ted_array_driver.identification import (
    FitFailure,
    FitMethod,
    IdentificationOptions,
    Recording,
    _trailing_span,
    detect_steady_state,
    fit_dynamic,
    fit_static,
    identify,
    require_fitted,
)

RATE_HZ = 50.0


class Truth(NamedTuple):
    b_ss: np.ndarray
    d_ss: np.ndarray
    b0: np.ndarray
    b1: np.ndarray
    temp_c: np.ndarray   # noise-free (n, axes, segments)
    plateaus: np.ndarray   # number of plateaus per segment


def eq23_reference(hx, joule, seebeck, b_ss, d_ss, b0, b1) -> np.ndarray:
    """Eq. 23 as printed in the seed, written independently of the code under test."""
    temp = np.empty(joule.shape)
    temp[0] = hx[0] + d_ss * joule[0] + b_ss * seebeck[0]   # start at equilibrium
    for t in range(1, joule.shape[0]):
        e = (hx[t] + d_ss * joule[t] - temp[t - 1]) / b_ss
        temp[t] = temp[t - 1] + b0 * (e + seebeck[t]) + b1 * (e + seebeck[t - 1])
    return temp


def synthetic(seed: int = 0, shape=(12, 8), duration_s: float = 420.0,
              reference_noise_c: float = 0.05, seebeck_noise_v: float = 1e-4,
              ) -> tuple[Recording, Truth]:
    """Plateaus of 18-30 s in P (0-6 A^2) and V_S (0-0.8 V), one or both changing at once."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * RATE_HZ)
    time_s = np.arange(n) / RATE_HZ
    b_ss, d_ss = rng.uniform(90, 106, shape), rng.uniform(6, 9, shape)
    tau_s, alpha = rng.uniform(2, 4, shape), rng.uniform(0.3, 0.7, shape)
    a1 = np.exp(-1 / (RATE_HZ * tau_s))
    b0, b1 = b_ss * (1 - alpha), b_ss * (alpha - a1)
    joule, seebeck = np.empty((n, *shape)), np.empty((n, *shape))
    plateaus = np.zeros(shape, dtype=int)
    for index in np.ndindex(shape):
        k, p, v = 0, rng.uniform(0, 6), rng.uniform(0, 0.8)
        while k < n:
            length = int(rng.uniform(18, 30) * RATE_HZ)
            joule[(slice(k, k + length), *index)] = p
            seebeck[(slice(k, k + length), *index)] = v
            plateaus[index] += 1
            k += length
            which = rng.integers(3)
            p = rng.uniform(0, 6) if which != 1 else p
            v = rng.uniform(0, 0.8) if which != 0 else v
    hx = 26 - 4 * np.cos(np.pi * time_s / duration_s)   # 22 -> 30 degC, slowly
    temp = eq23_reference(hx, joule, seebeck, b_ss, d_ss, b0, b1)
    recording = Recording(
        time_s, temp + rng.normal(0, reference_noise_c, temp.shape), hx, joule,
        seebeck + rng.normal(0, seebeck_noise_v, seebeck.shape))
    return recording, Truth(b_ss, d_ss, b0, b1, temp, plateaus)


@pytest.fixture(scope='module')
def data():
    recording, truth = synthetic()
    return recording, truth, identify(recording)


def test_identification_recovers_all_four_parameters_of_every_segment_within_2_percent(
        data) -> None:
    _, truth, result = data
    assert result.static.ok.all() and result.dynamic.ok.all()
    assert result.rate_hz == RATE_HZ
    assert_allclose(result.static.b_ss_c_per_v, truth.b_ss, rtol=0.02)
    assert_allclose(result.static.d_ss_c_per_a2, truth.d_ss, rtol=0.02)
    assert_allclose(result.dynamic.b0_c_per_v, truth.b0, rtol=0.02)
    assert_allclose(result.dynamic.b1_c_per_v, truth.b1, rtol=0.02)
    # the static gains are much better than that: the noise averages out over thousands
    assert_allclose(result.static.b_ss_c_per_v, truth.b_ss, rtol=0.005)


def test_fit_quality_is_reported_per_segment(data) -> None:
    _, truth, result = data
    static, dynamic = result.static, result.dynamic
    assert np.all(static.r2 > 0.999) and np.all(static.rms_c < 0.2)
    assert np.all(static.samples > 1000) and np.all(static.windows >= 5)
    assert np.all(dynamic.samples == truth.temp_c.shape[0] - 1)
    assert np.all(dynamic.increment_r2 > 0.3)
    assert np.all((dynamic.one_step_rms_c > 0.05) & (dynamic.one_step_rms_c < 0.1))   # ~0.07


def test_output_error_refinement_lowers_the_open_loop_simulation_error(data) -> None:
    _, _, result = data
    dynamic = result.dynamic
    assert np.all(dynamic.method == FitMethod.OUTPUT_ERROR)
    assert np.all(dynamic.simulation_rms_c <= dynamic.equation_error_simulation_rms_c)
    # open loop on V_S the estimate stays within a few noise levels of the reference
    assert np.all(dynamic.simulation_rms_c < 0.15)


def test_a_fitted_calibration_file_estimates_the_true_temperature_open_loop(
        data, tmp_path) -> None:
    recording, truth, result = data
    path = tmp_path / 'fitted.yaml'
    Calibration.from_identification(result, 'synthetic seed 0').save(path)
    calibration = Calibration.load(path)
    estimate = simulate(calibration.params, recording.heat_exchanger_c, recording.joule_a2,
                        recording.seebeck_v).temp_c
    error = estimate - truth.temp_c
    assert np.sqrt(np.mean(error**2, axis=0)).max() < 0.15   # degC, worst segment
    assert np.abs(error).max() < 0.5
    seed = simulate(Calibration.seed_default().params, recording.heat_exchanger_c,
                    recording.joule_a2, recording.seebeck_v).temp_c
    assert np.sqrt(np.mean((seed - truth.temp_c)**2)) > 10 * np.sqrt(np.mean(error**2))


def test_steady_state_windows_are_found_on_the_plateaus_only(data) -> None:
    recording, truth, _ = data
    steady = detect_steady_state(recording)
    # at most one window per plateau; the short plateaus after big steps never settle
    assert np.all(steady.windows <= truth.plateaus)
    assert np.all(steady.windows >= 0.6 * truth.plateaus)
    # steady samples are near equilibrium: the noise-free truth is close to eq. 5
    equilibrium = (recording.heat_exchanger_c[:, None, None] + truth.d_ss * recording.joule_a2
                   + truth.b_ss * recording.seebeck_v)
    error = np.abs(truth.temp_c - equilibrium)[steady.mask]
    assert np.percentile(error, 99) < 0.3


def test_each_long_plateau_is_one_window_that_starts_after_the_transient() -> None:
    n, shape = 8000, (1, 1)   # four plateaus of 40 s
    seebeck = np.repeat([0.1, 0.6, 0.3, 0.7], n // 4).reshape(n, *shape)
    joule = np.repeat([1.0, 5.0, 0.0, 3.0], n // 4).reshape(n, *shape)
    hx = np.full(n, 25.0)
    b_ss, d_ss, b0, b1 = 98.4, 7.37, 49.2, 98.4 * (0.5 - math.exp(-1 / (RATE_HZ * 3.0)))
    temp = eq23_reference(hx, joule, seebeck, b_ss, d_ss, b0, b1)
    rng = np.random.default_rng(5)
    steady = detect_steady_state(Recording(
        np.arange(n) / RATE_HZ, temp + rng.normal(0, 0.05, temp.shape), hx, joule,
        seebeck + rng.normal(0, 1e-4, seebeck.shape)))
    assert steady.windows[0, 0] == 4
    mask = steady.mask[:, 0, 0]
    assert mask[:99].sum() == 0 and mask[99]   # the start is at equilibrium: after 2 s
    for plateau in range(1, 4):
        begin = plateau * (n // 4)
        first = mask[begin:begin + n // 4].argmax()
        assert 10.0 <= first / RATE_HZ <= 25.0   # settled: 3 s time constant, 2 s window
        assert mask[begin + first:begin + n // 4].mean() > 0.95   # and then stays steady


def test_invalid_and_corrupted_samples_are_excluded_from_the_fits() -> None:
    recording, truth = synthetic(seed=1, shape=(2, 3))
    rng = np.random.default_rng(11)
    valid = rng.random(recording.reference_c.shape) > 0.03
    reference = recording.reference_c.copy()
    reference[~valid] = 1000.0   # garbage the fit must never see
    seebeck = recording.seebeck_v.copy()
    seebeck[rng.random(seebeck.shape) < 0.01] = math.nan   # NaN is unusable too
    damaged = Recording(recording.time_s, reference, recording.heat_exchanger_c,
                        recording.joule_a2, seebeck, valid)
    result = identify(damaged)
    assert result.static.ok.all() and result.dynamic.ok.all()
    assert_allclose(result.static.b_ss_c_per_v, truth.b_ss, rtol=0.02)
    assert_allclose(result.static.d_ss_c_per_a2, truth.d_ss, rtol=0.02)
    assert_allclose(result.dynamic.b0_c_per_v, truth.b0, rtol=0.02)
    assert_allclose(result.dynamic.b1_c_per_v, truth.b1, rtol=0.02)


def constant_recording(n: int = 2000, shape=(2, 3)) -> Recording:
    rng = np.random.default_rng(3)
    reference = 60.0 + rng.normal(0, 0.05, (n, *shape))
    return Recording(np.arange(n) / RATE_HZ, reference, np.full(n, 25.0),
                     np.full((n, *shape), 2.0), 0.25 + rng.normal(0, 1e-4, (n, *shape)))


def test_constant_inputs_are_no_excitation_and_the_strict_wrapper_names_the_segments() -> None:
    result = identify(constant_recording())
    assert np.all(result.static.reason == FitFailure.NO_STATIC_EXCITATION)
    assert np.all(result.static.windows == 1)
    assert np.all(np.isnan(result.static.b_ss_c_per_v))
    assert np.all(result.dynamic.reason == FitFailure.STATIC_FAILED)
    with pytest.raises(CalibrationError, match='static fit failed for 6 of 6 segments') as info:
        require_fitted(result.static)
    assert 'axis 1 segment 2: no excitation' in str(info.value)
    # with b_ss, d_ss given, the dynamics still cannot be identified from constant inputs
    dynamic = fit_dynamic(constant_recording(), np.full((2, 3), 98.4), np.full((2, 3), 7.37))
    assert np.all(dynamic.reason == FitFailure.NO_DYNAMIC_EXCITATION)
    with pytest.raises(CalibrationError, match='axis 0 segment 0: no excitation: V_S'):
        require_fitted(dynamic)


def test_a_segment_with_only_nan_references_fails_alone() -> None:
    recording, truth = synthetic(seed=2, shape=(2, 2), duration_s=300.0)
    reference = recording.reference_c.copy()
    reference[:, 1, 0] = math.nan
    result = identify(Recording(recording.time_s, reference, recording.heat_exchanger_c,
                                recording.joule_a2, recording.seebeck_v))
    assert result.static.reason[1, 0] == FitFailure.NO_VALID_SAMPLES
    assert result.dynamic.reason[1, 0] == FitFailure.STATIC_FAILED
    assert result.static.ok.sum() == 3 and result.dynamic.ok.sum() == 3
    with pytest.raises(CalibrationError, match='axis 1 segment 0: no valid samples'):
        require_fitted(result.static)
    assert require_fitted(fit_static(recording)) is not None   # the undamaged data fits


def test_a_segment_that_never_settles_has_no_steady_state_windows() -> None:
    recording, _ = synthetic(seed=3, shape=(1, 2), duration_s=200.0)
    seebeck = recording.seebeck_v.copy()
    seebeck[:, 0, 1] = 0.4 + 0.3 * np.sin(2 * np.pi * recording.time_s / 1.5)   # never still
    fit = fit_static(Recording(recording.time_s, recording.reference_c,
                               recording.heat_exchanger_c, recording.joule_a2, seebeck))
    assert fit.reason[0, 1] == FitFailure.NO_STEADY_STATE and fit.windows[0, 1] == 0
    assert fit.reason[0, 0] == FitFailure.NONE
    assert 'axis 0 segment 1: no steady-state windows' in fit.failures()[0]


def test_too_few_samples_are_reported_per_segment_and_overall() -> None:
    recording, _ = synthetic(seed=4, shape=(1, 2), duration_s=200.0)
    valid = np.ones(recording.reference_c.shape, dtype=bool)
    valid[:, 0, 0] = False
    valid[::400, 0, 0] = True   # isolated samples: no steady window, no consecutive pairs
    sparse = Recording(recording.time_s, recording.reference_c, recording.heat_exchanger_c,
                       recording.joule_a2, recording.seebeck_v, valid)
    dynamic = fit_dynamic(sparse, np.full((1, 2), 98.4), np.full((1, 2), 7.37))
    assert dynamic.reason[0, 0] == FitFailure.TOO_FEW_SAMPLES and dynamic.samples[0, 0] == 0
    short = Recording(recording.time_s[:60], recording.reference_c[:60],
                      recording.heat_exchanger_c[:60], recording.joule_a2[:60],
                      recording.seebeck_v[:60])
    with pytest.raises(CalibrationError, match='too little data'):
        fit_static(short)
    with pytest.raises(CalibrationError, match='too little data'):
        fit_dynamic(short, np.full((1, 2), 98.4), np.full((1, 2), 7.37))
    strict = IdentificationOptions(min_static_samples=10**6)
    assert np.all(fit_static(recording, strict).reason == FitFailure.TOO_FEW_SAMPLES)


def test_malformed_recordings_are_clear_errors() -> None:
    n, shape = 100, (2, 3)
    time_s = np.arange(n) / RATE_HZ
    good = np.zeros((n, *shape))
    hx = np.full(n, 25.0)
    with pytest.raises(CalibrationError, match=r'seebeck_v must have shape \(100, axes'):
        Recording(time_s, good, hx, good, np.zeros((n, 6)))
    with pytest.raises(CalibrationError, match='differ in shape'):
        Recording(time_s, good, hx, good, np.zeros((n, 3, 2)))
    with pytest.raises(CalibrationError, match='heat_exchanger_c'):
        Recording(time_s, good, hx[:-1], good, good)
    with pytest.raises(CalibrationError, match='valid must have shape'):
        Recording(time_s, good, hx, good, good, np.ones((n, 3, 2), dtype=bool))
    with pytest.raises(CalibrationError, match='strictly increasing'):
        Recording(time_s[::-1], good, hx, good, good)
    jittered = time_s.copy()
    jittered[50] += 0.005
    with pytest.raises(CalibrationError, match='not uniformly sampled'):
        Recording(jittered, good, hx, good, good)
    with pytest.raises(CalibrationError, match='NaN'):
        Recording(np.where(time_s > 1, math.nan, time_s), good, hx, good, good)
    with pytest.raises(CalibrationError, match='b_ss and d_ss must have shape'):
        fit_dynamic(Recording(time_s, good, hx, good, good), np.ones(6), np.ones(6))


@settings(max_examples=60, deadline=None)
@given(values=st.lists(st.floats(-100, 100), min_size=1, max_size=60),
       window=st.integers(1, 40))
def test_the_trailing_span_equals_max_minus_min_of_each_window(values, window) -> None:
    x = np.array(values)
    if window > x.size:
        return
    expected = [x[t - window + 1:t + 1].max() - x[t - window + 1:t + 1].min()
                for t in range(window - 1, x.size)]
    assert_allclose(_trailing_span(x, window), expected, rtol=0, atol=0)
