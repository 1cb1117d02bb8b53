"""The simulated hand the control experiments run on, and how its truth judges a phase.

The hand with seed 1 and its shipped calibration (config/calibration/sim_seed1.yaml), run by
the driver core in one process (:class:`~ted_array_sim.loopback.Loopback`: deterministic,
faster than real time). Experiments are judged on the simulator's truth
(``plant.sma_temp_c``, ``plant.austenite_fraction``), not on the driver's own estimates.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import FloatArray
from ted_array_driver.core.calibration_file import Calibration
from ted_array_driver.core.estimation import EstimatorParams
from ted_array_driver.core.segments import Phase
from ted_array_sim.loopback import Loopback, default_driver_config

#: The simulated hand the shipped calibration belongs to, and that calibration.
SIM_SEED = 1
CALIBRATION_FILE = (Path(__file__).resolve().parents[2] / 'config' / 'calibration'
                    / 'sim_seed1.yaml')
#: Truth thresholds of a finished flip: austenite fraction above (hot) / below (cold).
HOT_FRACTION = 0.95
COLD_FRACTION = 0.05


def shipped_params() -> EstimatorParams:
    """Return the calibration of the simulated hand with seed 1 (CALIBRATION_FILE)."""
    return Calibration.load(CALIBRATION_FILE).params



def hand_loopback(params: EstimatorParams | None, seed: int, **changes: Any) -> Loopback:
    """Return the driver on the simulated hand, in one process with the simulator.

    With the shipped calibration (its wire and uncertainty too), or ``params`` with the
    thermal estimator's priors; ``changes``: driver parameters.
    """
    wire = Calibration.load(CALIBRATION_FILE).wire if params is None else None
    loop = Loopback(default_driver_config(**changes),
                    shipped_params() if params is None else params, seed=seed, wire=wire)
    loop.keep_states = False
    return loop


def phase_agreement(phase: npt.NDArray[np.uint8],
                    austenite: FloatArray) -> tuple[float, float]:
    """Return how often the reported phase agrees with the truth, (hot, cold).

    hot: the fraction of the samples reported HOT whose true austenite fraction is above
    0.95; cold: of those reported COLD, the fraction below 0.05. ``phase`` and
    ``austenite``: equal shapes, e.g. (n, axes, segments). NaN when no sample was reported
    in that phase.
    """
    hot = phase == Phase.HOT
    cold = phase == Phase.COLD
    hot_ok = float(np.mean(austenite[hot] > HOT_FRACTION)) if hot.any() else math.nan
    cold_ok = float(np.mean(austenite[cold] < COLD_FRACTION)) if cold.any() else math.nan
    return hot_ok, cold_ok

