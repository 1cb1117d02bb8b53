"""Per-segment temperature control: the seed's saturated proportional law, plus integral action.

The seed (sec. 2.1, Fig. 5) feeds the temperature estimate to a proportional controller whose
output is saturated and turned into a pulse width. Here the output is a signed duty per TED
(positive heats the SMA), with separate limits for heating and cooling. Optional integral
action removes the proportional law's steady-state error (the seed measured -0.9 degC with
a thermocouple and -1.4 degC with its estimator); anti-windup by conditional integration:
the integrator only moves while the output is not pushed further into saturation, and is
itself clamped to the duty range.

All arrays have the array shape (axes, segments_per_axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ted_array_driver.core.arrays import BoolArray, FloatArray
from ted_array_driver.core.checks import require_range
from ted_array_driver.core.protocol.spec import BOARD_MAX_DUTY


@dataclass(frozen=True)
class ControlParams:
    """Gains and limits of the temperature controller.

    kp_per_c: proportional gain, duty per degC of error (seed: proportional only).
    ki_per_c_s: integral gain, duty per degC per second; 0 disables integral action.
    heat_duty_limit: largest heating duty, 0..BOARD_MAX_DUTY.
    cool_duty_limit: largest cooling duty (magnitude), 0..BOARD_MAX_DUTY.
    """

    kp_per_c: float = 0.08
    ki_per_c_s: float = 0.0
    heat_duty_limit: float = 0.85
    cool_duty_limit: float = 0.85

    def __post_init__(self) -> None:
        require_range(self, ('kp_per_c', 'ki_per_c_s'), 0.0)
        require_range(self, ('heat_duty_limit', 'cool_duty_limit'), 0.0, BOARD_MAX_DUTY)


class TemperatureController:
    """Saturated PI control of every segment's temperature (P only when ki_per_c_s = 0)."""

    def __init__(self, shape: tuple[int, int], params: ControlParams) -> None:
        self.shape = shape
        self.params = params
        self._integral = np.zeros(shape)
        self._error = np.zeros(shape)

    @property
    def integral(self) -> FloatArray:
        """Integrator state, in duty units (read-only view)."""
        view: FloatArray = self._integral.view()
        view.flags.writeable = False
        return view

    def set_params(self, params: ControlParams) -> None:
        """Swap gains and limits; the integrator is kept, clamped to the new limits."""
        self.params = params
        np.clip(self._integral, -params.cool_duty_limit, params.heat_duty_limit,
                out=self._integral)
        if params.ki_per_c_s == 0.0:
            self._integral.fill(0.0)

    def reset(self, mask: BoolArray | None = None) -> None:
        """Zero the integrator of the masked segments (all when mask is None)."""
        if mask is None:
            self._integral.fill(0.0)
        else:
            self._integral[mask] = 0.0

    def update(self, setpoint_c: FloatArray, temp_c: FloatArray, active: BoolArray,
               dt_s: float) -> FloatArray:
        """Return the signed duty for every segment; inactive or NaN segments get 0.

        setpoint_c, temp_c: (axes, segs) degC; active: (axes, segs) bool, segments under
        control; dt_s: time since the last update, s. The result is a new array.
        """
        p = self.params
        np.subtract(setpoint_c, temp_c, out=self._error)
        usable = active & np.isfinite(self._error)
        error = np.where(usable, self._error, 0.0)
        unsaturated = p.kp_per_c * error + self._integral
        if p.ki_per_c_s > 0.0 and dt_s > 0.0:
            # Conditional integration: do not integrate further into saturation.
            pushing_up = (unsaturated >= p.heat_duty_limit) & (error > 0.0)
            pushing_down = (unsaturated <= -p.cool_duty_limit) & (error < 0.0)
            step = np.where(usable & ~pushing_up & ~pushing_down, p.ki_per_c_s * dt_s * error, 0.0)
            self._integral += step
            np.clip(self._integral, -p.cool_duty_limit, p.heat_duty_limit, out=self._integral)
            unsaturated = p.kp_per_c * error + self._integral
        # An inactive segment's integrator is reset, so it restarts without a kick.
        self._integral[~usable] = 0.0
        duty = np.clip(unsaturated, -p.cool_duty_limit, p.heat_duty_limit)
        duty[~usable] = 0.0
        return duty
