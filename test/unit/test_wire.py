"""The wire stage of the thermal estimator: contact lag, latent heat, hysteresis, gaps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.estimation.wire import (
    WireParams,
    WireStage,
    prior_contact_time_s,
    project_into_loop,
    simulate_wire,
    window_lag_s,
    wire_prior,
)
from ted_array_driver.core.geometry import ArrayShape

SHAPE = ArrayShape(2, 3)
RATE_HZ = 50.0


def _params(tau_s: float = 0.03, latent_k: float = 28.7) -> WireParams:
    return WireParams(SHAPE.full(tau_s), SHAPE.full(latent_k))


def _hold(params: WireParams, face_c: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
    temp, fraction = simulate_wire(params, np.full((steps, *params.shape), face_c), RATE_HZ)
    return temp, fraction


def test_prior_is_the_data_sheet_wire_on_paste() -> None:
    # 0.25 mm NiTi over 30 mm: 9.5 mg, 8.0 mJ/K; on 0.3 W/K that is 26.5 ms.
    assert prior_contact_time_s() == pytest.approx(0.0265, abs=5e-4)
    assert wire_prior(SHAPE).shape == SHAPE.shape


def test_without_latent_heat_a_linear_face_gives_the_exact_first_order_lag() -> None:
    # The first-order hold: a face linear over the steps, the wire started on it, is the
    # continuous lag's exact response, T = f - s tau (1 - exp(-t / tau)).
    params = _params(tau_s=0.04, latent_k=0.0)
    slope, t = 100.0, np.arange(12) / RATE_HZ
    face = np.broadcast_to((20.0 + slope * t)[:, None, None], (12, *SHAPE.shape))
    temp, _ = simulate_wire(params, face, RATE_HZ, face_lag_s=0.0)
    expected = 20.0 + slope * t - slope * 0.04 * (1.0 - np.exp(-t / 0.04))
    np.testing.assert_allclose(temp[:, 0, 0], expected, rtol=1e-12)


def test_the_window_means_lag_is_made_up_by_extrapolation() -> None:
    # Window means of a ramp read it 7.5 ms late at 50 Hz; the wire, once settled, lags the
    # ramp by s tau as the continuous wire does, not by s (tau + 7.5 ms).
    assert window_lag_s(RATE_HZ) == pytest.approx(0.0075) and window_lag_s(200.0) == 0.0
    params = _params(tau_s=0.04, latent_k=0.0)
    slope, t = 100.0, np.arange(40) / RATE_HZ
    means = np.broadcast_to((20.0 + slope * (t - 0.0075))[:, None, None], (40, *SHAPE.shape))
    temp, _ = simulate_wire(params, means, RATE_HZ)
    assert temp[-1, 0, 0] == pytest.approx(20.0 + slope * (t[-1] - 0.04), abs=1e-5)
    late, _ = simulate_wire(params, means, RATE_HZ, face_lag_s=0.0)
    assert late[-1, 0, 0] == pytest.approx(temp[-1, 0, 0] - slope * 0.0075, abs=1e-5)
    with pytest.raises(ValueError, match='face_lag_s'):
        WireStage(params, RATE_HZ, face_lag_s=0.02)


def test_latent_heat_holds_the_wire_on_its_plateau() -> None:
    # From martensite at 60 degC, a face at 90 degC: the wire crosses As..Af (68..78)
    # later with latent heat than without, ends austenite at the face temperature.
    face = np.concatenate([np.full((1, *SHAPE.shape), 60.0), np.full((60, *SHAPE.shape), 90.0)])
    latent_temp, latent_fraction = simulate_wire(_params(), face, RATE_HZ)
    plain_temp, _ = simulate_wire(_params(latent_k=0.0), face, RATE_HZ)
    assert latent_temp[0, 0, 0] == 60.0 and latent_fraction[0, 0, 0] == 0.0
    assert np.all(np.diff(latent_fraction[:, 0, 0]) >= 0.0)
    reach_latent = int(np.argmax(latent_temp[:, 0, 0] > 80.0))
    reach_plain = int(np.argmax(plain_temp[:, 0, 0] > 80.0))
    assert reach_latent > reach_plain + 1
    assert latent_fraction[-1, 0, 0] == 1.0
    assert latent_temp[-1, 0, 0] == pytest.approx(90.0, abs=1e-6)
    # While transforming, the wire sits on the heating branch.
    inside = (latent_fraction[:, 0, 0] > 0.05) & (latent_fraction[:, 0, 0] < 0.95)
    assert inside.any()
    np.testing.assert_allclose(latent_temp[inside, 0, 0],
                               68.0 + 10.0 * latent_fraction[inside, 0, 0], atol=1e-9)


def test_cooling_from_austenite_keeps_the_fraction_until_ms() -> None:
    params = _params()
    stage = WireStage(params, RATE_HZ)
    stage.step(SHAPE.full(95.0))
    for _ in range(50):
        out = stage.step(SHAPE.full(95.0))
    assert out.fraction[0, 0] == 1.0
    for _ in range(50):            # 60 degC: inside the loop, below As, above Ms
        out = stage.step(SHAPE.full(60.0))
    assert out.fraction[0, 0] == 1.0
    assert out.temp_c[0, 0] == pytest.approx(60.0, abs=1e-6)
    for _ in range(200):
        out = stage.step(SHAPE.full(20.0))
    assert out.fraction[0, 0] == 0.0
    assert out.temp_c[0, 0] == pytest.approx(20.0, abs=1e-6)


def test_unknown_face_gives_nan_keeps_the_fraction_and_restarts_at_the_face() -> None:
    stage = WireStage(_params(), RATE_HZ)
    assert np.all(np.isnan(stage.step(SHAPE.full(math.nan)).fraction))
    for _ in range(100):
        stage.step(SHAPE.full(95.0))
    gap = SHAPE.full(95.0)
    gap[0, 1] = math.nan
    out = stage.step(gap)
    assert math.isnan(out.temp_c[0, 1]) and out.fraction[0, 1] == 1.0
    assert out.temp_c[0, 0] == pytest.approx(95.0)
    # Back at 60 degC: the last fraction (1) is inside the loop there and is kept.
    back = SHAPE.full(95.0)
    back[0, 1] = 60.0
    out = stage.step(back)
    assert out.temp_c[0, 1] == 60.0 and out.fraction[0, 1] == 1.0
    with pytest.raises(ValueError):
        out.temp_c[0, 0] = 1.0


def test_project_into_loop_clips_between_the_branches() -> None:
    params = _params()
    temps = np.array([[30.0, 60.0, 73.0], [90.0, 47.0, 73.0]])
    fraction = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 1.0]])
    projected = project_into_loop(temps, fraction, params)
    np.testing.assert_allclose(projected, [[0.0, 0.5, 0.5], [1.0, 0.5, 1.0]])


@pytest.mark.parametrize('change', [
    {'contact_time_s': np.zeros((2, 3))},
    {'contact_time_s': np.full((2, 3), math.nan)},
    {'contact_time_s': np.ones(3)},
    {'latent_temp_k': -1.0},
    {'ms_c': 40.0},                        # below Mf
    {'as_c': 30.0},                        # below Mf
    {'af_c': 50.0},                        # below Ms
    {'mf_c': np.ones((3, 2))},             # wrong shape
])
def test_invalid_parameters_are_refused(change: dict[str, object]) -> None:
    kwargs: dict[str, object] = {'contact_time_s': np.full((2, 3), 0.03)}
    kwargs.update(change)
    with pytest.raises(CalibrationError):
        WireParams(**kwargs)  # type: ignore[arg-type]


def test_simulate_wire_checks_the_shape() -> None:
    with pytest.raises(ValueError, match='shape'):
        simulate_wire(_params(), np.zeros((5, 3, 2)), RATE_HZ)
    with pytest.raises(ValueError, match='rate_hz'):
        WireStage(_params(), 0.0)


def test_the_in_place_path_equals_the_masked_rule() -> None:
    rng = np.random.default_rng(7)
    params = WireParams(rng.uniform(0.02, 0.04, SHAPE.shape), SHAPE.full(28.7))
    fast, masked = WireStage(params, RATE_HZ), WireStage(params, RATE_HZ)
    face = np.repeat(rng.uniform(20.0, 110.0, (40, *SHAPE.shape)), 6, axis=0)
    for row in face:
        a = fast.step(row)
        masked._masked_step(row)            # the general rule, every step
        b = masked.output
        np.testing.assert_allclose(a.temp_c, b.temp_c, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.fraction, b.fraction, rtol=0, atol=1e-12)
    assert fast._all_known


def test_a_block_run_equals_its_steps() -> None:
    # run() forms the hold's inputs for a block at once when it can; through starts and gaps
    # it steps. Either way it is step() row by row, to rounding.
    rng = np.random.default_rng(11)
    params = WireParams(rng.uniform(0.02, 0.04, SHAPE.shape), SHAPE.full(28.7))
    face = np.repeat(rng.uniform(20.0, 110.0, (40, *SHAPE.shape)), 6, axis=0)
    face[30:34, 1, 2] = np.nan                       # a gap: the segment restarts
    stepped, blocked = WireStage(params, RATE_HZ), WireStage(params, RATE_HZ)
    expected_t, expected_x = np.empty_like(face), np.empty_like(face)
    for k, row in enumerate(face):
        out = stepped.step(row)
        expected_t[k], expected_x[k] = out.temp_c, out.fraction
    temp, fraction = np.empty_like(face), np.empty_like(face)
    for start in range(0, face.shape[0], 25):
        blocked.run(face[start:start + 25], temp[start:start + 25], fraction[start:start + 25])
    np.testing.assert_allclose(temp, expected_t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fraction, expected_x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(blocked.output.temp_c, stepped.output.temp_c, atol=1e-9)
    assert np.any(np.isnan(temp[30:34, 1, 2])) and np.all(np.isfinite(temp[40:]))
