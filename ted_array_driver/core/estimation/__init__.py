"""Sensorless SMA temperature estimation from Seebeck voltages (seed, section 3).

Pure numpy; no ROS, no logging. Every per-segment array has shape ``(axes, segments_per_axis)``
(see :mod:`ted_array_driver.core.geometry`), float64, row-major; recorded sequences put time
first, ``(n, axes, segments_per_axis)``.

One module per idea:

- :mod:`.params`: the per-segment parameters of eq. 5 and eq. 23, their continuous form
  (eq. 20) and the seed's values.
- :mod:`.static`: the steady-state model, eq. 5 with the Peltier work.
- :mod:`.status`: segment status, and how gaps in the readings are held and bridged.
- :mod:`.arx`: the seed's constrained ARX model, eq. 23, for the whole array (the hot path).
- :mod:`.decimation`: 200 Hz board samples to estimation-rate window means.
- :mod:`.wire`: the wire behind the TED face: contact lag, latent heat, hysteresis.
- :mod:`.thermal`: the ``thermal`` estimator, eq. 23 for the face then the wire stage.
- :mod:`.uncertainty`: the estimate's 1 sigma per segment, a variance model.

The names below are the package's interface; import them from here.
"""

from __future__ import annotations

from ted_array_driver.core.estimation.arx import (
    DynamicEstimator,
    EstimatorOutput,
    EstimatorState,
    SimulationResult,
    initial_state,
    simulate,
)
from ted_array_driver.core.estimation.decimation import (
    Decimated,
    Decimator,
    decimate,
    default_min_valid,
)
from ted_array_driver.core.estimation.params import (
    SEED_ALPHA,
    SEED_B_SS_C_PER_V,
    SEED_D_SS_C_PER_A2,
    SEED_E_SS_C_PER_W,
    SEED_ESTIMATION_RATE_HZ,
    SEED_TIME_CONSTANT_S,
    EstimatorParams,
    discretise,
    seed_params,
)
from ted_array_driver.core.estimation.static import static_estimate
from ted_array_driver.core.estimation.status import (
    DEFAULT_MAX_BRIDGE_S,
    DEFAULT_MAX_HOLD_S,
    SegmentStatus,
    max_bridge_steps,
    max_hold_steps,
)

__all__ = [
    'DEFAULT_MAX_BRIDGE_S',
    'DEFAULT_MAX_HOLD_S',
    'SEED_ALPHA',
    'SEED_B_SS_C_PER_V',
    'SEED_D_SS_C_PER_A2',
    'SEED_ESTIMATION_RATE_HZ',
    'SEED_E_SS_C_PER_W',
    'SEED_TIME_CONSTANT_S',
    'Decimated',
    'Decimator',
    'DynamicEstimator',
    'EstimatorOutput',
    'EstimatorParams',
    'EstimatorState',
    'SegmentStatus',
    'SimulationResult',
    'decimate',
    'default_min_valid',
    'discretise',
    'initial_state',
    'max_bridge_steps',
    'max_hold_steps',
    'seed_params',
    'simulate',
    'static_estimate',
]
