"""The ``thermal`` estimator: eq. 23 for the TED's top face, then the wire behind it.

Eq. 23 (:mod:`.arx`) turns V_S, P, Q and T_C into the temperature under the wire; the wire
stage (:mod:`.wire`) adds what eq. 23 has no state for, the wire's own heat capacity on its
contact and the latent heat and hysteresis of its transformation. Against the sim's truth,
over the goal-cycling run of ``bench_estimators``, that takes the maximum error from ~11 to
~3.4 degC and the RMS from 0.66 to 0.28, at ~23 us more per step (34 us for 96 segments);
the wire stage's fraction is a sensorless estimate of each segment's austenite fraction,
and :mod:`.uncertainty` gives each estimate its 1 sigma.

Gaps are eq. 23's: a segment INVALID there has no face, and its wire restarts at the face
when readings return (:class:`.wire.WireStage`).
"""

from __future__ import annotations

from ted_array_driver.core.arrays import BoolArray, FloatArray
from ted_array_driver.core.errors import CalibrationError, ConfigError
from ted_array_driver.core.estimation.arx import DynamicEstimator, EstimatorOutput
from ted_array_driver.core.estimation.params import EstimatorParams
from ted_array_driver.core.estimation.status import DEFAULT_MAX_BRIDGE_S, DEFAULT_MAX_HOLD_S
from ted_array_driver.core.estimation.uncertainty import (
    Uncertainty,
    UncertaintyParams,
    uncertainty_prior,
)
from ted_array_driver.core.estimation.wire import WireParams, WireStage
from ted_array_driver.core.geometry import ArrayShape


class ThermalEstimator:
    """Eq. 23 then the wire stage, with :class:`DynamicEstimator`'s interface.

    ``output.temp_c`` is the wire's temperature; ``face_c`` eq. 23's face estimate,
    ``fraction`` the austenite fraction and ``sigma_c`` the estimate's 1 sigma (the prior's
    model without ``uncertainty``), read-only views overwritten by each step.
    """

    def __init__(self, params: EstimatorParams, wire: WireParams,
                 max_hold_s: float = DEFAULT_MAX_HOLD_S,
                 max_bridge_s: float = DEFAULT_MAX_BRIDGE_S,
                 uncertainty: UncertaintyParams | None = None) -> None:
        if uncertainty is None:
            uncertainty = uncertainty_prior(ArrayShape(*params.shape))
        for name, shape in (('wire', wire.shape), ('uncertainty', uncertainty.shape)):
            if shape != params.shape:
                raise ValueError(f'{name} parameters of shape {shape} for an array of '
                                 f'{params.shape}')
        self.face = DynamicEstimator(params, max_hold_s, max_bridge_s)
        self.wire = WireStage(wire, params.rate_hz)
        self.uncertainty = Uncertainty(uncertainty, params.rate_hz)
        face = self.face.output
        self.output = EstimatorOutput(self.wire.output.temp_c, face.status, face.hold_steps)

    @property
    def face_c(self) -> FloatArray:
        """Eq. 23's estimate of the top face, degC."""
        return self.face.output.temp_c

    @property
    def fraction(self) -> FloatArray:
        """Austenite fraction of each wire segment, 0..1 (NaN before its first estimate)."""
        return self.wire.output.fraction

    @property
    def sigma_c(self) -> FloatArray:
        """The estimate's 1 sigma, degC (NaN where it is unknown)."""
        sigma: FloatArray = self.uncertainty.sigma_c
        return sigma

    def set_alloy(self, old_c: tuple[float, ...], new_c: tuple[float, ...]) -> None:
        """Move the wire's (Mf, Ms, As, Af) by the alloy's change, ``old_c`` to ``new_c``.

        For ``mf_c`` .. ``af_c`` set at run time: the calibration's shifts and the wire's
        state are kept. Raises ConfigError, changing nothing, if the loop's order would break.
        """
        if tuple(old_c) == tuple(new_c):
            return
        p = self.wire.params
        mf, ms, as_, af = (new - old for new, old in zip(new_c, old_c, strict=True))
        try:
            moved = WireParams(p.contact_time_s, p.latent_temp_k, p.mf_c + mf, p.ms_c + ms,
                               p.as_c + as_, p.af_c + af)
        except CalibrationError as exc:
            raise ConfigError("the new transformation temperatures with the calibration's "
                              f'wire shifts: {exc}') from exc
        self.wire.set_params(moved)

    def step(self, heat_exchanger_c: float, joule_a2: FloatArray, seebeck_v: FloatArray,
             valid: BoolArray | None = None, *, peltier_w: FloatArray) -> EstimatorOutput:
        """Advance one step (the arguments of :meth:`DynamicEstimator.step`)."""
        face = self.face.step(heat_exchanger_c, joule_a2, seebeck_v, valid, peltier_w=peltier_w)
        self.wire.step(face.temp_c)
        self.uncertainty.step(face.temp_c)
        return self.output


def make_estimator(name: str, params: EstimatorParams, max_hold_s: float,
                   wire: WireParams, uncertainty: UncertaintyParams | None = None,
                   ) -> DynamicEstimator | ThermalEstimator:
    """Return the estimator the ``estimator`` parameter names: ``arx`` or ``thermal``."""
    if name == 'arx':
        return DynamicEstimator(params, max_hold_s)
    if name == 'thermal':
        return ThermalEstimator(params, wire, max_hold_s, uncertainty=uncertainty)
    raise ValueError(f"estimator must be 'arx' or 'thermal', got {name!r}")
