"""The whole simulated hand below the bus: plant + 12 boards' firmware + codec + link.

What the sim node does every 5 ms PWM period, without ROS or a bus: ``Simulation.step()``
with all 12 boards enabled and commanded (duty commands once per report period as the
driver sends them, heartbeats every 20 ms, no faults), returning the report frames.

Figures (medians over RUNS runs of SECONDS simulated seconds each, after a warm-up):
- sim_realtime_factor: simulated seconds per wall-clock second spent in
  Simulation.step(), classic CAN profile (50 Hz reports, 72 frames per report period).
  The sim must reach 20x (<= 250 us per step), 30x to leave the node headroom.
- sim_step_us: one Simulation.step(), classic profile, microseconds.
- sim_realtime_factor_fd, sim_step_fd_us: the same in the CAN FD profile (200 Hz reports,
  12 REPORT_FD frames every period).
Only step() is timed: encoding the host's commands is the driver's work, and delivering
them (decoding 13 frames per report period) is not part of the figure.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from can import Message

from ted_array_driver.core.protocol import Codec, Profile
from ted_array_sim.physics.plant import Plant
from ted_array_sim.simulation import Simulation

RUNS = 9
SECONDS = 2.0           # simulated, per run
WARMUP_SECONDS = 0.5
HEARTBEAT_PERIODS = 4   # 20 ms


def _host_frames(profile: Profile, periods: int, seed: int = 0) -> list[list[Message]]:
    """The host frames delivered before each period: duties (both signs, changing every
    report period, as the controller's do) and heartbeats."""
    codec = Codec(12, profile)
    divider = profile.default_report_divider
    rng = np.random.default_rng(seed)
    frames: list[list[Message]] = []
    for k in range(periods):
        batch = []
        if k % HEARTBEAT_PERIODS == 0:
            batch.append(codec.encode_heartbeat(k // HEARTBEAT_PERIODS % 256, True))
        if k % divider == 0:
            batch += codec.encode_duty_commands(rng.uniform(-0.9, 0.9, (12, 8)),
                                                counter=k // divider % 256)
        frames.append(batch)
    return frames


def _step_seconds(profile: Profile) -> tuple[float, int]:
    """Return the median wall time of one step over the runs, and the frames per run."""
    sim = Simulation(12, profile, seed=1)
    control = Codec(12, profile)
    for axis in range(12):
        sim.deliver(control.encode_board_control(axis, True, True, 0))
    warmup = round(WARMUP_SECONDS / Plant.PWM_PERIOD_S)
    steps = round(SECONDS / Plant.PWM_PERIOD_S)
    host = _host_frames(profile, warmup + RUNS * steps)
    clock = time.perf_counter
    step = sim.step
    k = 0
    for _ in range(warmup):
        for msg in host[k]:
            sim.deliver(msg)
        step()
        k += 1
    per_step_s = []
    frames = 0
    for _ in range(RUNS):
        spent = 0.0
        frames = 0
        for _ in range(steps):
            for msg in host[k]:
                sim.deliver(msg)
            started = clock()
            out = step()
            spent += clock() - started
            frames += len(out)
            k += 1
        per_step_s.append(spent / steps)
    assert not sim.firmware.watchdog_tripped.any() and sim.firmware.applied_duty.any()
    return statistics.median(per_step_s), frames


def run() -> dict[str, float]:
    classic_s, classic_frames = _step_seconds(Profile.CLASSIC)
    fd_s, fd_frames = _step_seconds(Profile.FD)
    steps = round(SECONDS / Plant.PWM_PERIOD_S)
    # Every board reports every report period: 72 classic frames per 4 periods, 12 FD per 1.
    assert classic_frames == 72 * steps // 4 and fd_frames == 12 * steps, (
        classic_frames, fd_frames)
    period_s = Plant.PWM_PERIOD_S
    return {
        'sim_realtime_factor': period_s / classic_s,
        'sim_step_us': classic_s * 1e6,
        'sim_realtime_factor_fd': period_s / fd_s,
        'sim_step_fd_us': fd_s * 1e6,
    }
