"""Pacing simulated time against the wall clock (no ROS, no I/O: the node's clock goes in).

The sim runs one PWM period at a time and then waits until the wall clock has caught up with
``rate_factor`` times real time. When it falls behind (the process descheduled on a loaded
machine) it runs without waiting to make up, but by at most ``max_catch_up_s`` of simulated
time: beyond that the time is let go, as if the hand had paused. Replayed at full speed, the
lost time would show the boards a host slower than it is: a 0.4 s stall of the sim, caught up,
tripped every board's 80 ms host watchdog (firmware.WATCHDOG_S, in simulated time), and the
outputs' restart read as estimate error.
"""

from __future__ import annotations

#: The most simulated time, s, run faster than ``rate_factor`` to make up a lag.
MAX_CATCH_UP_S = 0.04


class Pacer:
    """Simulated time at ``rate_factor`` times the wall clock, from ``start_wall_s``."""

    def __init__(self, rate_factor: float, start_wall_s: float,
                 max_catch_up_s: float = MAX_CATCH_UP_S) -> None:
        if not rate_factor > 0.0:
            raise ValueError(f'rate_factor must be > 0, got {rate_factor}')
        self.rate_factor = rate_factor
        self.max_catch_up_s = max_catch_up_s
        self._wall0_s = start_wall_s
        #: Simulated time let go so far, s (a measure of how often the host fell behind).
        self.dropped_s = 0.0

    def wait_s(self, sim_time_s: float, now_wall_s: float) -> float:
        """How long to wait, s of wall clock, before the period after ``sim_time_s``."""
        ahead_s = sim_time_s / self.rate_factor - (now_wall_s - self._wall0_s)
        if ahead_s >= 0.0:
            return ahead_s
        behind_sim_s = -ahead_s * self.rate_factor
        if behind_sim_s > self.max_catch_up_s:
            # Keep max_catch_up_s of the lag to make up; let the rest go.
            let_go_s = behind_sim_s - self.max_catch_up_s
            self._wall0_s += let_go_s / self.rate_factor
            self.dropped_s += let_go_s
        return 0.0
