"""Flip times and the seed's Fig. 10 on the simulated hand (ted_array_sim.experiments).

Acceptance items with loose bounds; the figures themselves are measured by
bench/bench_control.py. The simulated hand with seed 1 and its shipped calibration.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ted_array_driver.core.segments import Phase
from ted_array_sim.experiments.control import main, plot_fig10, plot_flips
from ted_array_sim.experiments.flips import FlipComparison, compare_strategies, flip_table
from ted_array_sim.experiments.hand import phase_agreement
from ted_array_sim.experiments.square_wave import (
    DEFAULT_KI_PER_C_S,
    Fig10Result,
    TrackingTrace,
    fig10,
    fig10_table,
    tracking_metrics,
)


@pytest.fixture(scope='module')
def flips() -> FlipComparison:
    return compare_strategies((0,), settle_s=10.0, step_s=8.0)


@pytest.fixture(scope='module')
def square_wave() -> Fig10Result:
    # Four half-periods instead of the bench's twelve: two rising and two falling switches.
    return fig10(ki_per_c_s=DEFAULT_KI_PER_C_S, pi_rows=('dynamic',), duration_s=20.0,
                 preroll_s=6.0)


# --- flips --------------------------------------------------------------------------------------


def test_every_segment_of_a_stepped_tendon_reaches_its_phase_with_both_strategies(
        flips: FlipComparison) -> None:
    for run in (flips.standby, flips.naive):
        assert run.all_flipped, (run.strategy, run.heat_truth_s, run.cool_truth_s)
        assert run.all_reported, (run.strategy, run.heat_reported_s, run.cool_reported_s)


def test_standby_flips_take_at_most_60_percent_of_the_naive_median(
        flips: FlipComparison) -> None:
    assert flips.ratio <= 0.6, flip_table(flips)


def test_standby_idles_cold_segments_inside_the_loop_and_naive_at_the_cold_setpoint(
        flips: FlipComparison) -> None:
    # Settled idle before the step: standby near As - margin (63 degC, less the P offset),
    # naive near the 32 degC cold setpoint.
    assert 55.0 < float(flips.standby.idle_c.mean()) < 66.0
    assert float(flips.naive.idle_c.mean()) < 40.0


def test_the_reported_phase_follows_the_truth(flips: FlipComparison) -> None:
    # The planner reports a flip only after its threshold and dwell: never before the truth.
    for run in (flips.standby, flips.naive):
        assert (run.heat_reported_s >= run.heat_truth_s).all()
        assert (run.cool_reported_s >= run.cool_truth_s).all()


def test_the_flip_table_and_figure_are_written(flips: FlipComparison, tmp_path) -> None:
    text = flip_table(flips)
    assert 'standby' in text and 'naive' in text
    plot_flips(flips, tmp_path / 'flips.png')
    assert (tmp_path / 'flips.png').stat().st_size > 10_000


def test_the_flips_command_prints_the_table_and_writes_the_figure(tmp_path, capsys) -> None:
    assert main(['flips', '-o', str(tmp_path), '--settle-s', '4', '--step-s', '4']) == 0
    assert 'median flip time standby / naive' in capsys.readouterr().out
    assert (tmp_path / 'flips.png').exists() and (tmp_path / 'flips.txt').exists()


# --- Fig. 10 -----------------------------------------------------------------------------------


def test_dynamic_feedback_tracks_with_the_mean_error_of_a_thermocouple(
        square_wave: Fig10Result) -> None:
    assert square_wave.error_gap_c <= 0.5, fig10_table(square_wave)


def test_the_proportional_law_holds_a_heated_segment_below_its_setpoint(
        square_wave: Fig10Result) -> None:
    # The seed's sign: negative = below the setpoint (-0.9 sensor, -1.4 dynamic).
    for label in ('reference', 'dynamic'):
        assert square_wave.runs[label].metrics.mean_error_c < 0.0


def test_dynamic_feedback_settles_within_1_2_times_the_thermocouple(
        square_wave: Fig10Result) -> None:
    assert square_wave.settling_ratio_dynamic <= 1.2, fig10_table(square_wave)


def test_static_feedback_is_clearly_slower(square_wave: Fig10Result) -> None:
    assert square_wave.settling_ratio_static >= 2.0, fig10_table(square_wave)


def test_integral_action_removes_the_steady_error_without_overshoot_trouble(
        square_wave: Fig10Result) -> None:
    pi = square_wave.runs['dynamic PI'].metrics
    p = square_wave.runs['dynamic'].metrics
    assert abs(pi.mean_error_c) < 0.3 < abs(p.mean_error_c)
    assert pi.max_overshoot_c < 1.0
    assert pi.settled_fraction == 1.0


def test_the_fig10_table_and_figure_are_written(square_wave: Fig10Result, tmp_path) -> None:
    text = fig10_table(square_wave)
    for label in ('reference', 'dynamic', 'static', 'dynamic PI'):
        assert label in text
    plot_fig10(square_wave, tmp_path / 'fig10.png')
    assert (tmp_path / 'fig10.png').stat().st_size > 10_000


# --- the metrics on synthetic traces -----------------------------------------------------------


def _first_order(tau_s: float, offset_c: float, half_s: float = 5.0,
                 setpoints: tuple[float, ...] = (85.0, 70.0)) -> TrackingTrace:
    dt = 0.02
    since = np.arange(1, int(round(half_s / dt)) + 1) * dt
    rows, previous = [], 70.0 + offset_c
    for k, sp in enumerate(setpoints):
        target = sp + offset_c
        truth = target + (previous - target) * np.exp(-since / tau_s)
        rows.append((k * half_s + since, np.full(since.size, k), since, np.full(since.size, sp),
                     truth))
        previous = float(truth[-1])
    time_s, half, since_s, setpoint, truth = (np.concatenate(c) for c in zip(*rows, strict=True))
    return TrackingTrace(time_s=time_s, half=half.astype(np.int64), since_s=since_s,
                         setpoint_c=setpoint, truth_c=truth, dynamic_c=truth, static_c=truth,
                         feedback_c=truth, duty=np.zeros_like(truth))


def test_metrics_of_a_first_order_response_with_a_steady_offset() -> None:
    metrics = tracking_metrics(_first_order(tau_s=0.3, offset_c=-3.0), 5.0, 70.0)
    np.testing.assert_allclose(metrics.steady_error_c, -3.0, atol=1e-3)
    # Within 1 degC of the final value after tau ln(15 / 1), not of the setpoint (never).
    np.testing.assert_allclose(metrics.settling_s, 0.3 * math.log(15.0), atol=0.021)
    np.testing.assert_allclose(metrics.overshoot_c, 0.0, atol=1e-3)
    assert metrics.settled_fraction == 1.0
    assert metrics.mean_error_high_c == pytest.approx(-3.0, abs=1e-3)


def test_a_response_still_moving_in_its_steady_window_does_not_count_as_settled() -> None:
    metrics = tracking_metrics(_first_order(tau_s=4.0, offset_c=0.0), 5.0, 70.0)
    assert (metrics.settling_s > 3.0).all()
    assert metrics.settled_fraction == 0.0


def test_phase_agreement_counts_reported_phases_against_the_true_fraction() -> None:
    phase = np.array([Phase.HOT, Phase.HOT, Phase.COLD, Phase.COLD, Phase.HEATING],
                     dtype=np.uint8)
    fraction = np.array([0.99, 0.5, 0.0, 0.01, 0.7])
    assert phase_agreement(phase, fraction) == (0.5, 1.0)
    hot, cold = phase_agreement(np.full(2, Phase.COLD, dtype=np.uint8), np.zeros(2))
    assert math.isnan(hot) and cold == 1.0
