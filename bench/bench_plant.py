"""Cost of the physics plant alone, 12 x 8 segments (no firmware, no CAN, no ROS).

Figures (medians of repeated timed batches in one run):
- plant_step_us: one Plant.step (one 5 ms PWM period of all 96 segments), microseconds.
- plant_realtime_factor: simulated seconds per wall-clock second, plant alone (the whole
  sim must reach 20x; the plant's budget is >= 50x, i.e. <= 100 us per step).
- plant_construct_ms: Plant() with the default array (spread, modal decomposition,
  equilibrium), milliseconds.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from ted_array_sim.physics.plant import Plant

BATCHES = 15
STEPS = 400            # PWM periods per timed batch (2 simulated seconds)


def run() -> dict[str, float]:
    rng = np.random.default_rng(0)
    # Realistic load: duties change every 20 ms (the controller's rate), both signs.
    duties = np.repeat(rng.uniform(-0.9, 0.9, (STEPS // 4, 12, 8)), 4, axis=0)
    construct_s = []
    for _ in range(5):
        start = time.perf_counter()
        plant = Plant(seed=0)
        construct_s.append(time.perf_counter() - start)
    for duty in duties[:100]:                 # warm-up
        plant.step(duty)
    per_step_s = []
    for _ in range(BATCHES):
        start = time.perf_counter()
        for duty in duties:
            plant.step(duty)
        per_step_s.append((time.perf_counter() - start) / STEPS)
    step_s = statistics.median(per_step_s)
    return {
        'plant_step_us': step_s * 1e6,
        'plant_realtime_factor': Plant.PWM_PERIOD_S / step_s,
        'plant_construct_ms': statistics.median(construct_s) * 1e3,
    }
