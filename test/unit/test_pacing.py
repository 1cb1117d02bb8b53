"""ted_array_sim.pacing: simulated time at rate_factor x the wall clock; a lag let go."""

from __future__ import annotations

import pytest

from ted_array_sim.pacing import MAX_CATCH_UP_S, Pacer

PERIOD_S = 0.005


def run(pacer: Pacer, periods: int, stall_at: int = -1, stall_s: float = 0.0,
        step_cost_s: float = 0.0005) -> list[tuple[float, float]]:
    """(wall, sim) after each period of a sim loop on a clock of our own."""
    wall_s, sim_s, trace = 0.0, 0.0, []
    for k in range(periods):
        wall_s += step_cost_s
        if k == stall_at:
            wall_s += stall_s          # the process descheduled
        sim_s += PERIOD_S
        trace.append((wall_s, sim_s))
        wall_s += pacer.wait_s(sim_s, wall_s)
    return trace


@pytest.mark.parametrize('rate_factor', [1.0, 3.0])
def test_an_unhindered_sim_runs_at_rate_factor_times_the_wall_clock(rate_factor) -> None:
    pacer = Pacer(rate_factor, 0.0)
    wall_s, sim_s = run(pacer, 1000)[-1]
    assert sim_s == pytest.approx(5.0)
    assert wall_s == pytest.approx(5.0 / rate_factor, abs=PERIOD_S)   # the last wait not in
    assert pacer.dropped_s == 0.0


@pytest.mark.parametrize('rate_factor', [1.0, 3.0])
def test_a_stall_is_made_up_by_at_most_max_catch_up_s_and_the_rest_let_go(rate_factor) -> None:
    pacer = Pacer(rate_factor, 0.0)
    trace = run(pacer, 600, stall_at=200, stall_s=0.4)
    # After the stall: the simulated time run faster than rate_factor x wall clock.
    wall_after, sim_after = trace[200]
    wall_end, sim_end = trace[-1]
    sprint_s = (sim_end - sim_after) - rate_factor * (wall_end - wall_after)
    assert 0.0 < sprint_s <= MAX_CATCH_UP_S + PERIOD_S
    assert pacer.dropped_s == pytest.approx(0.4 * rate_factor - MAX_CATCH_UP_S, abs=2 * PERIOD_S)
    # ...and the sim is back on pace, neither ahead nor behind.
    assert trace[-1][1] / rate_factor - trace[-1][0] == pytest.approx(
        trace[-2][1] / rate_factor - trace[-2][0], abs=1e-3)


def test_a_small_lag_is_made_up_in_full() -> None:
    pacer = Pacer(1.0, 0.0)
    trace = run(pacer, 100, stall_at=50, stall_s=0.02)
    assert pacer.dropped_s == 0.0
    assert trace[-1][1] - trace[-1][0] == pytest.approx(trace[40][1] - trace[40][0], abs=1e-3)


def test_a_rate_factor_that_is_not_positive_is_refused() -> None:
    with pytest.raises(ValueError, match='rate_factor'):
        Pacer(0.0, 0.0)
