"""The SMA wire behind the TED face: contact lag, latent heat and hysteresis.

The second stage of the ``thermal`` estimator. Eq. 23 (:mod:`.arx`) follows the TED's top
face well, but the wire lies on that face through a thermal contact and absorbs latent heat
while it transforms: after a current reversal at full duty the face moves ~15 K in ~30 ms
and the wire follows over 0.03-0.1 s (longer inside the transformation band). Against the
sim's truth that lag is most of eq. 23's maximum error. This stage gives the wire its own
state, an enthalpy per segment, driven by the face estimate::

    C_w dT_w/dt + m L dxi/dt = G (T_face - T_w)
    tau = C_w / G                       (contact_time_s, s)
    H = T_w + (L / c_p) xi              (enthalpy over C_w, degC; latent_temp_k = L / c_p)

stepped at the estimation rate with the face linear over the step (a first-order hold): the
sensible update ``T* = a T_w + (1 - a) F_t + c (F_t - F_t-1)``, ``a = exp(-dt / tau)``,
``c = a - (1 - a) tau / dt``, exact outside the band for a face linear between the step's
ends, comes first, then the enthalpy ``H = T* + (L / c_p) xi`` is shared between temperature
and fraction on the hysteresis loop. On a latent plateau that split relaxes more slowly than
the plateau's own time constant (tau (1 + L / (c_p (Af - As)))), more so the longer the
step: at 50 Hz a wire stepped from 60 to 90 degC reads 81.3 degC after 0.1 s, 84.9 at
200 Hz, 86.0 exactly. The sim splits the same way at its 5 ms period, and against its truth
the split at 50 Hz does better than the exact plateau (maximum error 2.2 against 5.0 degC
on the default plant, replayed): the contact time fitted at a rate absorbs the rest
(identification.wire_fit), so calibrate at the rate the driver runs.

The face estimate is a window mean: eq. 23 runs on the mean V_S of the window's 200 Hz
samples (:mod:`.decimation`), which reads the face at the window's centre, ``face_lag_s``
= (1 / rate - 1 / 200 Hz) / 2 before the step's end (7.5 ms at 50 Hz, 0 at 200 Hz). So the
face at the step's end is extrapolated from the last two estimates,
``F_t = f_t + (face_lag_s / dt) (f_t - f_t-1)``, before the hold. Until 2026-12 the stage
held the last estimate over the step, which hides the window's lag in the hold (the wire
leads a ramping face by ~half a step): its fitted contact times sat off the data sheet's
and its maximum error was higher (README, Estimation, has the figures).

The loop has linear major branches (heating ``xi = (T - As) / (Af - As)``, cooling
``xi = (T - Mf) / (Ms - Mf)``): the fraction rises only on the heating branch, falls only on
the cooling branch and stays put inside the loop, so on a branch the wire sits on a latent
plateau. The foam's leak (~1% of the contact conductance) and the conduction along the wire
to the neighbouring segments are left out.

:func:`wire_prior` gives the parameters from the wire's data sheet and the contact's physics;
:mod:`ted_array_driver.core.identification.wire_fit` fits ``contact_time_s`` per segment
from an excitation recording. Arrays shape ``(axes, segments_per_axis)``; sequences put time
first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import BoolArray, FloatArray
from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.geometry import DEFAULT_SHAPE, SAMPLE_RATE_HZ, ArrayShape

# The prior, from data (docs/physical_parameters.md has each value's source):
#: Flexinol 0.010" (0.25 mm) NiTi wire: density, kg/m^3, and specific heat, J/(kg K).
NITI_DENSITY_KG_PER_M3 = 6450.0
NITI_SPECIFIC_HEAT_J_PER_KG_K = 837.0
#: Transformation enthalpy of NiTi, J/kg (24 J/g).
NITI_LATENT_HEAT_J_PER_KG = 24.0e3
#: Wire diameter and the length of wire over one TED, m.
WIRE_DIAMETER_M = 0.25e-3
SEGMENT_LENGTH_M = 30.0e-3
#: Wire to TED face through thermal paste under the foam's pressure, W/K (~10 W/(m K) per
#: metre of wire over the 30 mm).
CONTACT_CONDUCTANCE_W_PER_K = 0.3
#: Transformation temperatures of the 70 degC Flexinol alloy, degC: Mf, Ms, As, Af.
FLEXINOL_70C_TRANSFORMATION_C = (42.0, 52.0, 68.0, 78.0)


def prior_contact_time_s() -> float:
    """Return C_wire / G of the data-sheet wire on the paste contact, s (27 ms)."""
    mass_kg = (NITI_DENSITY_KG_PER_M3 * math.pi * (0.5 * WIRE_DIAMETER_M) ** 2
               * SEGMENT_LENGTH_M)
    return mass_kg * NITI_SPECIFIC_HEAT_J_PER_KG_K / CONTACT_CONDUCTANCE_W_PER_K


def parameter_grid(name: str, value: npt.ArrayLike,
                   shape: tuple[int, int] | None) -> FloatArray:
    """Return ``value`` as a read-only finite float grid of ``shape`` (any 2-D one if None).

    A scalar is taken for every segment of ``shape``. Raises CalibrationError naming
    ``name``: not numeric, a wrong shape, NaN or infinite values.
    """
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f'{name} is not numeric: {exc}') from exc
    if shape is not None:
        if array.ndim == 0:
            array = np.full(shape, float(array))
        if array.shape != shape:
            raise CalibrationError(f'{name} must have shape {shape}, got {array.shape}')
    elif array.ndim != 2:
        raise CalibrationError(f'{name} must have shape (axes, segments), got {array.shape}')
    if not np.all(np.isfinite(array)):
        raise CalibrationError(f'{name} contains NaN or infinite values')
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class WireParams:
    """Per-segment parameters of the wire stage, read-only arrays (axes, segments).

    Attributes:
        contact_time_s: tau = C_wire / G, the wire's lag behind the face, s (> 0).
        latent_temp_k: L / c_p, the temperature a full transformation would move an
            insulated wire by, K (>= 0; 0 leaves out the latent heat). A scalar is taken
            for every segment, as are the transformation temperatures.
        mf_c, ms_c, as_c, af_c: martensite finish/start and austenite start/finish, degC,
            with mf < ms, as < af, mf <= as and ms <= af.

    Construction raises :class:`CalibrationError` on a wrong shape, a non-finite or
    out-of-range value.
    """

    contact_time_s: FloatArray
    latent_temp_k: FloatArray = field(
        default_factory=lambda: np.array(NITI_LATENT_HEAT_J_PER_KG
                                         / NITI_SPECIFIC_HEAT_J_PER_KG_K))
    mf_c: FloatArray = field(default_factory=lambda: np.array(FLEXINOL_70C_TRANSFORMATION_C[0]))
    ms_c: FloatArray = field(default_factory=lambda: np.array(FLEXINOL_70C_TRANSFORMATION_C[1]))
    as_c: FloatArray = field(default_factory=lambda: np.array(FLEXINOL_70C_TRANSFORMATION_C[2]))
    af_c: FloatArray = field(default_factory=lambda: np.array(FLEXINOL_70C_TRANSFORMATION_C[3]))

    def __post_init__(self) -> None:
        tau = parameter_grid('contact_time_s', self.contact_time_s, None)
        shape = (int(tau.shape[0]), int(tau.shape[1]))
        if np.any(tau <= 0.0):
            raise CalibrationError('contact_time_s must be > 0 everywhere')
        object.__setattr__(self, 'contact_time_s', tau)
        for name in ('latent_temp_k', 'mf_c', 'ms_c', 'as_c', 'af_c'):
            object.__setattr__(self, name, parameter_grid(name, getattr(self, name), shape))
        if np.any(self.latent_temp_k < 0.0):
            raise CalibrationError('latent_temp_k must be >= 0 everywhere')
        mf, ms, as_, af = self.mf_c, self.ms_c, self.as_c, self.af_c
        if not (np.all(mf < ms) and np.all(as_ < af) and np.all(mf <= as_)
                and np.all(ms <= af)):
            raise CalibrationError('transformation temperatures need mf < ms, as < af, '
                                   'mf <= as and ms <= af')

    @property
    def shape(self) -> tuple[int, int]:
        """(axes, segments_per_axis)."""
        return (int(self.contact_time_s.shape[0]), int(self.contact_time_s.shape[1]))

    def with_contact_time(self, contact_time_s: npt.ArrayLike) -> WireParams:
        """Return a copy with ``contact_time_s`` replaced (the fit's result)."""
        return WireParams(np.broadcast_to(np.asarray(contact_time_s, dtype=np.float64),
                                          self.shape),
                          self.latent_temp_k, self.mf_c, self.ms_c, self.as_c, self.af_c)


def wire_prior(shape: ArrayShape = DEFAULT_SHAPE,
               transformation_c: tuple[float, float, float, float] = (
                   FLEXINOL_70C_TRANSFORMATION_C)) -> WireParams:
    """Return the data-sheet parameters for every segment (module constants).

    ``transformation_c`` is (Mf, Ms, As, Af), degC: the driver passes its own (mf_c ..
    af_c parameters, the alloy's).
    """
    mf, ms, as_, af = (shape.full(t) for t in transformation_c)
    return WireParams(shape.full(prior_contact_time_s()), shape.full(
        NITI_LATENT_HEAT_J_PER_KG / NITI_SPECIFIC_HEAT_J_PER_KG_K), mf, ms, as_, af)


def window_lag_s(rate_hz: float) -> float:
    """Return how long before a step's end its window-mean face reads, s (module docstring).

    The mean of the window's 200 Hz samples, the last at the step's end, reads the face at
    the window's centre: (1 / rate_hz - 1 / 200 Hz) / 2, 0 at 200 Hz and above.
    """
    return max(0.0, 0.5 * (1.0 / rate_hz - 1.0 / SAMPLE_RATE_HZ))


def project_into_loop(temp_c: FloatArray, fraction: FloatArray,
                      params: WireParams) -> FloatArray:
    """Return ``fraction`` clipped between the major branches at ``temp_c`` (a valid state)."""
    low = np.clip((temp_c - params.as_c) / (params.af_c - params.as_c), 0.0, 1.0)
    high = np.clip((temp_c - params.mf_c) / (params.ms_c - params.mf_c), 0.0, 1.0)
    return np.asarray(np.clip(fraction, low, high), dtype=np.float64)


class WireOutput(NamedTuple):
    """Read-only views of a :class:`WireStage`'s buffers, overwritten by each step.

    Attributes:
        temp_c: wire temperature, degC; NaN where the face is unknown.
        fraction: austenite fraction 0..1 (the last known value where the face is unknown;
            NaN before the first).
    """

    temp_c: FloatArray
    fraction: FloatArray


class WireStage:
    """The wire enthalpy of every segment, stepped in place at the estimation rate.

    A segment starts, and restarts after its face estimate was NaN, at the face temperature
    with the last fraction it had (martensite before the first) projected into the loop.
    """

    def __init__(self, params: WireParams, rate_hz: float,
                 face_lag_s: float | None = None) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f'rate_hz must be finite and > 0, got {rate_hz!r}')
        self.rate_hz = float(rate_hz)
        if face_lag_s is None:
            face_lag_s = window_lag_s(rate_hz)
        if not (math.isfinite(face_lag_s) and 0.0 <= face_lag_s < 1.0 / rate_hz):
            raise ValueError(f'face_lag_s must be in [0, 1 / rate_hz), got {face_lag_s!r}')
        self.face_lag_s = float(face_lag_s)
        self._lead = self.face_lag_s * self.rate_hz
        shape = params.shape
        self._set_coefficients(params)
        self._all_known = False
        self._ones = np.ones(shape[0] * shape[1])  # finite test: a dot product (np.sum: 5 us)
        self._buffers = tuple(np.empty(shape) for _ in range(3))
        self._led = np.full(shape, math.nan)    # (face_lag_s / dt) f_t-1, f the face estimate
        self._last_end = np.full(shape, math.nan)      # F_t-1, the face at the last step's end
        self._temp = np.full(shape, math.nan)
        self._fraction = np.zeros(shape)
        self._out_temp = np.full(shape, math.nan)
        self._out_fraction = np.full(shape, math.nan)
        self._known = np.zeros(shape, dtype=bool)    # a finite face at the last step
        self._seen = np.zeros(shape, dtype=bool)     # a finite face at some step
        self._out = WireOutput(self._out_temp.view(), self._out_fraction.view())
        for view in self._out:
            view.setflags(write=False)

    def _set_coefficients(self, params: WireParams) -> None:
        self.params = p = params
        self._a = np.exp(-1.0 / (self.rate_hz * p.contact_time_s))
        self._gain = 1.0 - self._a
        self._ramp = self._a - self._gain * (self.rate_hz * p.contact_time_s)
        self._hold = self._gain + self._ramp
        self._heat_rate = 1.0 / (p.af_c - p.as_c + p.latent_temp_k)
        self._cool_rate = 1.0 / (p.ms_c - p.mf_c + p.latent_temp_k)

    def set_params(self, params: WireParams) -> None:
        """Take new parameters of the same shape, keeping each segment's state.

        A known segment's fraction is projected into the new loop.
        """
        if params.shape != self.params.shape:
            raise ValueError(f'wire parameters of shape {params.shape} for a stage of '
                             f'{self.params.shape}')
        self._set_coefficients(params)
        known = self._known
        projected = project_into_loop(np.where(known, self._temp, 0.0), self._fraction, params)
        np.copyto(self._fraction, projected, where=known)

    @property
    def output(self) -> WireOutput:
        """The views the steps overwrite (all NaN before the first)."""
        return self._out

    def reset(self) -> None:
        """Forget every segment's state (the next finite face restarts it)."""
        self._known[:] = False
        self._seen[:] = False
        self._all_known = False
        self._fraction[:] = 0.0
        self._out_temp[:] = math.nan
        self._out_fraction[:] = math.nan

    def step(self, face_c: FloatArray) -> WireOutput:
        """Advance one estimation step with the face estimate ``face_c`` (NaN: unknown)."""
        if self._all_known and math.isfinite(face_c.reshape(-1).dot(self._ones)):
            self._fast_step(face_c)
        else:
            self._masked_step(face_c)
        return self._out

    def _fast_step(self, face_c: FloatArray) -> None:
        """Every segment known and its face finite: the update in place, no allocation.

        The state lies inside the loop and the heating branch's fraction at an enthalpy is
        never above the cooling branch's (mf <= as, ms <= af), so the rule of the module
        docstring is a clip of the fraction between the two: ``min(max(xi, rising),
        falling)``.
        """
        temp, xi = self._temp, self._fraction
        enthalpy, rising, falling = self._buffers
        np.multiply(face_c, 1.0 + self._lead, out=rising)
        rising -= self._led                               # F_t, the face at the step's end
        np.multiply(face_c, self._lead, out=self._led)
        np.multiply(temp, self._a, out=enthalpy)
        np.multiply(rising, self._hold, out=falling)
        enthalpy += falling
        np.multiply(self._last_end, self._ramp, out=falling)
        enthalpy -= falling                 # T* = a T + (1 - a) F_t + c (F_t - F_t-1)
        np.copyto(self._last_end, rising)
        self._split(enthalpy)
        np.copyto(self._out_temp, temp)
        np.copyto(self._out_fraction, xi)

    def _split(self, enthalpy: FloatArray) -> None:
        """Share ``enthalpy`` (T*, overwritten with H) between temperature and fraction."""
        p = self.params
        temp, xi = self._temp, self._fraction
        _, rising, falling = self._buffers
        np.multiply(p.latent_temp_k, xi, out=rising)
        enthalpy += rising                                # H = T* + (L / c_p) xi
        np.subtract(enthalpy, p.as_c, out=rising)
        rising *= self._heat_rate
        np.subtract(enthalpy, p.mf_c, out=falling)
        falling *= self._cool_rate
        np.maximum(xi, rising, out=xi)
        np.minimum(xi, falling, out=xi)
        np.maximum(xi, 0.0, out=xi)                       # np.clip costs twice these two
        np.minimum(xi, 1.0, out=xi)
        np.multiply(p.latent_temp_k, xi, out=rising)
        np.subtract(enthalpy, rising, out=temp)

    def run(self, face_c: FloatArray, temp_out: FloatArray,
            fraction_out: FloatArray | None = None) -> None:
        """Step over a block of faces (m, axes, segments): row k's output into ``temp_out[k]``.

        The same as :meth:`step` on each row (and ``fraction_out[k]``, if given), to
        rounding. With every segment known and the block's faces finite, the hold's inputs
        ``(1 - a + c) F_t - c F_t-1`` are formed for the whole block at once, which leaves
        each step its enthalpy split (the fit's stage runs: identification.wire_fit).
        """
        m = face_c.shape[0]
        if m == 0:
            return
        if not (self._all_known and np.isfinite(face_c).all()):
            for k in range(m):
                out = self.step(face_c[k])
                temp_out[k] = out.temp_c
                if fraction_out is not None:
                    fraction_out[k] = out.fraction
            return
        ends = np.empty_like(face_c)                      # F_t, the faces at the steps' ends
        np.multiply(face_c, 1.0 + self._lead, out=ends)
        ends[0] -= self._led
        ends[1:] -= self._lead * face_c[:-1]
        drive = ends * self._hold
        drive[0] -= self._ramp * self._last_end
        drive[1:] -= self._ramp * ends[:-1]
        np.multiply(face_c[-1], self._lead, out=self._led)
        np.copyto(self._last_end, ends[-1])
        temp, xi = self._temp, self._fraction
        enthalpy = self._buffers[0]
        for k in range(m):
            np.multiply(temp, self._a, out=enthalpy)
            enthalpy += drive[k]                          # T*
            self._split(enthalpy)
            temp_out[k] = temp
            if fraction_out is not None:
                fraction_out[k] = xi
        np.copyto(self._out_temp, temp)
        np.copyto(self._out_fraction, xi)

    def _masked_step(self, face_c: FloatArray) -> None:
        p = self.params
        finite: BoolArray = np.isfinite(face_c)
        start = finite & ~self._known
        temp = self._temp
        if start.any():
            np.copyto(temp, face_c, where=start)
            projected = project_into_loop(np.where(start, face_c, 0.0), self._fraction, p)
            np.copyto(self._fraction, projected, where=start)
        with np.errstate(invalid='ignore'):
            end = np.where(start, face_c, (1.0 + self._lead) * face_c - self._led)
            ramp = np.where(start, 0.0, end - self._last_end)
            sensible = np.where(start, temp,
                                self._a * temp + self._gain * end + self._ramp * ramp)
        np.copyto(self._led, self._lead * face_c, where=finite)
        np.copyto(self._last_end, end, where=finite)
        with np.errstate(invalid='ignore'):
            enthalpy = sensible + p.latent_temp_k * self._fraction
            rising = np.clip((enthalpy - p.as_c) * self._heat_rate, 0.0, 1.0)
            falling = np.clip((enthalpy - p.mf_c) * self._cool_rate, 0.0, 1.0)
        fraction = np.where(rising > self._fraction, rising,
                            np.where(falling < self._fraction, falling, self._fraction))
        np.copyto(self._fraction, fraction, where=finite)
        np.copyto(temp, enthalpy - p.latent_temp_k * fraction, where=finite)
        np.copyto(self._known, finite)
        self._seen |= finite
        np.copyto(self._out_temp, np.where(finite, temp, math.nan))
        np.copyto(self._out_fraction, np.where(self._seen, self._fraction, math.nan))
        self._all_known = bool(finite.all())


def face_sequence(face_c: npt.ArrayLike, shape: tuple[int, int]) -> FloatArray:
    """Return ``face_c`` as a float sequence (n, axes, segments) of the array ``shape``.

    Raises ValueError on another shape.
    """
    face = np.asarray(face_c, dtype=np.float64)
    if face.ndim != 3 or face.shape[1:] != shape:
        raise ValueError(f'face_c must have shape (n, {shape[0]}, {shape[1]}), got '
                         f'{face.shape}')
    return face


def simulate_wire(params: WireParams, face_c: npt.ArrayLike, rate_hz: float,
                  face_lag_s: float | None = None) -> tuple[FloatArray, FloatArray]:
    """Run the stage over a face sequence (n, axes, segments); return (temp_c, fraction)."""
    face = face_sequence(face_c, params.shape)
    stage = WireStage(params, rate_hz, face_lag_s)
    temp = np.empty_like(face)
    fraction = np.empty_like(face)
    block = 256
    for start in range(0, face.shape[0], block):
        stop = start + block
        stage.run(face[start:stop], temp[start:stop], fraction[start:stop])
    return temp, fraction
