"""The steady-state model, eq. 5 (with eq. 6) completed by the Peltier work.

::

    T_SMA = T_C + d_ss * P + e_ss * Q + b_ss * V_S
    P = i**2 * |duty|   (A**2),    Q = i * duty * V_S   (W)

i is the drive current magnitude (A, as the boards report it), duty the signed applied duty
(-1..1, positive heats), V_S the signed Seebeck voltage. Eq. 4 counts only the Joule heat
``i^2 R_TED |duty|`` as the heat the TED sends into the heat exchanger; at steady state, with
the SMA side insulated, *all* of the electrical input ``i^2 R_TED |duty| + i duty V_S`` (the
Joule heat plus the work done against the Seebeck EMF) flows through R_HE, so
``d_ss = R_HE R_TED`` and ``e_ss = R_HE``. Q >= 0 whenever the TED pumps (heating: duty > 0,
V_S > 0; cooling: both < 0). ``e_ss = 0`` is the seed's eq. 5 exactly (the seed defaults).

Q is required by every entry point, never defaulted (keyword-only ``peltier_w``): a forgotten
Q would silently drop up to ``e_ss * 1.5 W`` (~13 degC) from the estimate.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import FloatArray
from ted_array_driver.core.estimation.params import EstimatorParams


def _trailing_shape(name: str, array: npt.NDArray[np.generic], shape: tuple[int, int]) -> None:
    if array.shape[-2:] != shape:
        raise ValueError(f'{name} must end in shape {shape}, got {array.shape}')


def static_estimate(heat_exchanger_c: npt.ArrayLike, joule_a2: npt.ArrayLike,
                    seebeck_v: npt.ArrayLike, params: EstimatorParams, *,
                    peltier_w: npt.ArrayLike) -> FloatArray:
    """Return the steady-state SMA temperature of eq. 5 with the Peltier term, degC.

    ``T_C + d_ss P + e_ss Q + b_ss V_S`` (module docstring).

    Args:
        heat_exchanger_c: T_C, degC: a scalar, or an array broadcastable against ``joule_a2``
            (e.g. shape (n, 1, 1) for a sequence).
        joule_a2: P = i^2 |duty|, A^2, shape (..., axes, segments).
        seebeck_v: V_S, V, shape (..., axes, segments).
        params: supplies b_ss, d_ss and e_ss.
        peltier_w: Q = i duty V_S, W, shape (..., axes, segments) (keyword-only, required).

    Returns:
        T_SMA, degC, the broadcast shape of the inputs.

    """
    joule = np.asarray(joule_a2, dtype=np.float64)
    peltier = np.asarray(peltier_w, dtype=np.float64)
    seebeck = np.asarray(seebeck_v, dtype=np.float64)
    _trailing_shape('joule_a2', joule, params.shape)
    _trailing_shape('peltier_w', peltier, params.shape)
    _trailing_shape('seebeck_v', seebeck, params.shape)
    return np.asarray(np.asarray(heat_exchanger_c, dtype=np.float64)
                      + params.d_ss_c_per_a2 * joule + params.e_ss_c_per_w * peltier
                      + params.b_ss_c_per_v * seebeck, dtype=np.float64)
