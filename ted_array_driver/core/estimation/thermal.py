"""The ``thermal`` estimator: eq. 23 for the TED's top face, then the wire behind it.

Eq. 23 (:mod:`.arx`) turns V_S, P, Q and T_C into the temperature under the wire; the wire
stage (:mod:`.wire`) adds what eq. 23 has no state for, the wire's own heat capacity on its
contact and the latent heat and hysteresis of its transformation. Against the sim's truth,
over the goal-cycling run of ``bench_estimators``, that takes the maximum error from ~11 to
~2.4 degC and the RMS from 0.65 to 0.24 (with the part below); the wire stage's fraction is
a sensorless estimate of each segment's austenite fraction, and :mod:`.uncertainty` gives
each estimate its 1 sigma.

Between the two, the face that drives the wire gets the Peltier work's fast part
(:class:`FastPeltier`). Eq. 23 lets the Peltier work Q (i duty V_S) reach the face only
through its pole, the plate's time constant of seconds, as in eq. 5's steady state
(e_ss Q); but the junctions' Peltier heat follows the current at once (in the sim the bottom
face warms by ~15 K within 80 ms of a reversal to full cooling), and eq. 23's face reads
~1 degC low under full drive either way. A share FAST_PELTIER_SHARE of e_ss Q is passed at
once: high-passed through eq. 23's own pole, so that the steady state (eq. 5, the
constraint of eq. 22) does not move. FAST_PELTIER_SHARE, 0.15, is the share of light
junction faces (the sim's even slab), chosen on the excitations (the l4 error of the wire
stage over their transients, the wire as fitted without the share, is lowest at 0.15-0.2
on the three plants of ``bench_estimators``); over their goal runs it took the RMS from
0.27-0.34 to 0.24-0.29 degC and the maximum from 3.0-4.3 to 2.4-3.1, and the shipped
calibration's fitted contact times from 25.4 to 27.5 ms (medians), the data sheet's
26.5. It is the prior and the upper bound of the share ``calibrate`` fits per array
(:mod:`ted_array_driver.core.identification.fast_peltier_fit`): a module whose ceramic
plates hold most of its heat passes less (0.046; 0 beside the gradient's part, below).

The gradient gets a fast part the same way: FAST_GRADIENT_SHARE of eq. 5's b_ss V_S,
high-passed through the same pole (one high-pass of the sum). V_S reads the gradient across
the TED at once, but eq. 23 passes only b0 / b_ss of a change in it to the face at once
(~0.53 on the shipped calibration) and the rest through its pole: through a full-duty
cooling its face read ~1.5 degC high against the sim's true face, late on the plateau's
exit near Mf. 0.02 was chosen on the excitations: the wire stage's e^4 over their
transients, with the wire and the Peltier share refitted at each value, is lowest there on
all three plants (0.01 and 0.03 cost 1.3-1.8x and 1.2-1.7x as much, 0 3.1-4.5x, 0.04
2.3-4x; offline, by hand); over the goal runs it took the maximum from 2.35 / 3.06 / 3.03 to
2.71 / 2.40 / 2.80 degC and p99 from 0.98-1.16 to 0.83-0.94 (README, Estimation). The
safety gate keeps eq. 23's own face (with the estimate plus two sigmas): the fast parts are
the wire's input, fitted for it.

Gaps are eq. 23's: a segment INVALID there has no face, and its wire restarts at the face
when readings return (:class:`.wire.WireStage`).
"""

from __future__ import annotations

import math
import numbers

import numpy as np
import numpy.typing as npt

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
from ted_array_driver.core.estimation.wire import WireParams, WireStage, face_sequence
from ted_array_driver.core.geometry import ArrayShape

#: The share of eq. 5's Peltier-work term e_ss Q that reaches the face at once with light
#: junction faces: the prior and upper bound of the fitted share (module docstring).
FAST_PELTIER_SHARE = 0.15
#: The share of eq. 5's gradient term b_ss V_S passed to the face at once on top of eq. 23's
#: own (module docstring): chosen on the excitations, where the wire stage's e^4 over their
#: transients is lowest at 0.02 on all three plants of ``bench_estimators``.
FAST_GRADIENT_SHARE = 0.02


def _share(name: str, value: float, low: float) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
            low <= float(value) <= 1.0):
        raise ValueError(f'{name} must be a number in [{low:g}, 1], got {value!r}')
    return float(value)


class FastPeltier:
    """The face that drives the wire: eq. 23's plus the fast parts of Peltier work, gradient.

    ``share * e_ss * (Q - Q_lp) + gradient_share * b_ss * (V_S - V_lp)``, Q_lp and V_lp being
    Q and V_S through eq. 23's pole ``a1`` (one high-pass of the sum: the same pole). Gaps
    follow eq. 23: a NaN sum is the last finite one (a NaN Q or V_S holds both; eq. 23
    holds V_S through a NaN Q too, and passes its held V_S); the first finite one starts the
    low-pass, and so does the first after the face was unknown
    (eq. 23 restarts from eq. 5 there), so that a start is no step.
    """

    def __init__(self, params: EstimatorParams, share: float = FAST_PELTIER_SHARE,
                 gradient_share: float = 0.0) -> None:
        self.share = _share('share', share, 0.0)
        self.gradient_share = _share('gradient_share', gradient_share, -1.0)
        shape = params.shape
        self._pole: FloatArray = params.a1
        self._gain: FloatArray = self.share * params.e_ss_c_per_w
        self._gradient_gain: FloatArray | None = (
            self.gradient_share * params.b_ss_c_per_v if self.gradient_share else None)
        self._input: FloatArray = np.empty(shape)   # e_ss share Q (+ b_ss share V_S), degC
        self._slow: FloatArray = np.full(shape, math.nan)      # its low-pass
        self._last_q: FloatArray = np.full(shape, math.nan)    # its last finite value
        self._drive: FloatArray = np.empty(shape)    # the high-pass, then the face that drives
        self._flat: FloatArray = self._drive.reshape(-1)
        self._ones: FloatArray = np.ones(self._flat.size)
        self._out: FloatArray = self._drive.view()
        self._out.setflags(write=False)

    def step(self, face_c: FloatArray, peltier_w: FloatArray,
             seebeck_v: FloatArray | None = None) -> FloatArray:
        """Return ``face_c`` with the fast parts added (a read-only view, overwritten).

        ``seebeck_v`` is needed with a gradient share (eq. 23's V_S, held through gaps).
        """
        drive, slow, x = self._drive, self._slow, self._input
        np.multiply(peltier_w, self._gain, out=x)
        if self._gradient_gain is not None:
            if seebeck_v is None:
                raise ValueError('a gradient share needs seebeck_v')
            np.multiply(seebeck_v, self._gradient_gain, out=drive)
            x += drive
        np.subtract(x, slow, out=drive)
        if math.isfinite(self._flat.dot(self._ones)):
            np.copyto(self._last_q, x)
            drive *= self._pole                     # x_t - x_lp,t = a1 (x_t - x_lp,t-1)
            np.subtract(x, drive, out=slow)         # x_lp,t
        else:
            np.copyto(self._last_q, x, where=np.isfinite(x))
            q = self._last_q                        # NaN where x was never finite
            np.copyto(slow, q, where=np.isnan(slow))
            np.subtract(q, slow, out=drive)
            drive *= self._pole
            np.subtract(q, drive, out=slow)
            np.copyto(drive, 0.0, where=np.isnan(drive))
        drive += face_c
        if not math.isfinite(self._flat.dot(self._ones)):
            np.copyto(slow, math.nan, where=np.isnan(drive))   # a restart is a start
        out: FloatArray = self._out
        return out


def fast_peltier_face(params: EstimatorParams, face_c: npt.ArrayLike, peltier_w: npt.ArrayLike,
                      share: float = FAST_PELTIER_SHARE, seebeck_v: npt.ArrayLike | None = None,
                      gradient_share: float = 0.0) -> FloatArray:
    """Run :class:`FastPeltier` over sequences (n, axes, segments); return the faces.

    ``seebeck_v``: V_S as eq. 23 used it (:func:`.arx.simulate`'s held values), needed
    with a gradient share.
    """
    face = face_sequence(face_c, params.shape)
    peltier = face_sequence(peltier_w, params.shape)
    seebeck = None if seebeck_v is None else face_sequence(seebeck_v, params.shape)
    stage = FastPeltier(params, share, gradient_share)
    out = np.empty_like(face)
    for k in range(face.shape[0]):
        out[k] = stage.step(face[k], peltier[k], None if seebeck is None else seebeck[k])
    return out


class ThermalEstimator:
    """Eq. 23 then the wire stage, with :class:`DynamicEstimator`'s interface.

    ``output.temp_c`` is the wire's temperature; ``face_c`` eq. 23's face estimate,
    ``fraction`` the austenite fraction and ``sigma_c`` the estimate's 1 sigma (the prior's
    model without ``uncertainty``), read-only views overwritten by each step. The wire is
    driven by the face with ``fast_peltier_share`` of the Peltier work and
    ``fast_gradient_share`` of the gradient (:class:`FastPeltier`; the calibration's, which
    its wire was fitted with).
    """

    def __init__(self, params: EstimatorParams, wire: WireParams,
                 max_hold_s: float = DEFAULT_MAX_HOLD_S,
                 max_bridge_s: float = DEFAULT_MAX_BRIDGE_S,
                 uncertainty: UncertaintyParams | None = None,
                 fast_peltier_share: float = FAST_PELTIER_SHARE,
                 fast_gradient_share: float = FAST_GRADIENT_SHARE) -> None:
        if uncertainty is None:
            uncertainty = uncertainty_prior(ArrayShape(*params.shape))
        for name, shape in (('wire', wire.shape), ('uncertainty', uncertainty.shape)):
            if shape != params.shape:
                raise ValueError(f'{name} parameters of shape {shape} for an array of '
                                 f'{params.shape}')
        self.face = DynamicEstimator(params, max_hold_s, max_bridge_s)
        self.fast_peltier = FastPeltier(params, fast_peltier_share, fast_gradient_share)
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
        self.wire.step(self.fast_peltier.step(face.temp_c, peltier_w, self.face.seebeck_v))
        self.uncertainty.step(face.temp_c)
        return self.output


def make_estimator(name: str, params: EstimatorParams, max_hold_s: float,
                   wire: WireParams, uncertainty: UncertaintyParams | None = None,
                   fast_peltier_share: float = FAST_PELTIER_SHARE,
                   fast_gradient_share: float = FAST_GRADIENT_SHARE,
                   ) -> DynamicEstimator | ThermalEstimator:
    """Return the estimator the ``estimator`` parameter names: ``arx`` or ``thermal``."""
    if name == 'arx':
        return DynamicEstimator(params, max_hold_s)
    if name == 'thermal':
        return ThermalEstimator(params, wire, max_hold_s, uncertainty=uncertainty,
                                fast_peltier_share=fast_peltier_share,
                                fast_gradient_share=fast_gradient_share)
    raise ValueError(f"estimator must be 'arx' or 'thermal', got {name!r}")
