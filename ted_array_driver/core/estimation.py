"""Sensorless SMA temperature estimation from Seebeck voltages (seed, section 3).

Pure numpy; no ROS, no logging. Every per-segment array has shape ``(axes, segments_per_axis)``
(see :mod:`ted_array_driver.core.geometry`), float64, row-major; recorded sequences put time first,
``(n, axes, segments_per_axis)``.

Models
------
Static, eq. 5 (with eq. 6) completed by the Peltier work::

    T_SMA = T_C + d_ss * P + e_ss * Q + b_ss * V_S
    P = i**2 * |duty|   (A**2),    Q = i * duty * V_S   (W)

i is the drive current magnitude (A, as the boards report it), duty the signed applied duty
(-1..1, positive heats), V_S the signed Seebeck voltage. Eq. 4 counts only the Joule heat
``i^2 R_TED |duty|`` as the heat the TED sends into the heat exchanger; at steady state, with
the SMA side insulated, *all* of the electrical input ``i^2 R_TED |duty| + i duty V_S`` (the
Joule heat plus the work done against the Seebeck EMF) flows through R_HE, so
``d_ss = R_HE R_TED`` and ``e_ss = R_HE``. Q >= 0 whenever the TED pumps (heating: duty > 0,
V_S > 0; cooling: both < 0). ``e_ss = 0`` is the seed's eq. 5 exactly (the seed defaults).

Dynamic, eq. 21 constrained by eq. 22, i.e. eq. 23, at the estimation rate, with the
steady-state input ``u = T_C + d_ss P + e_ss Q`` in place of ``T_C + d_ss P`` (Q is heat
into the plate through R_HE, exactly like the Joule heat: the same pole)::

    T_t = a1 * T_{t-1} + c0 * T_C,t + d0 * P_t + e0 * Q_t + b0 * V_S,t + b1 * V_S,t-1
    a1 = 1 - (b0 + b1) / b_ss,   c0 = 1 - a1,   d0 = c0 * d_ss,   e0 = c0 * e_ss

The continuous model behind it, eq. 20, with time constant ``tau = R_HE * C_b`` and the
gradient shape factor ``alpha`` (eq. 15)::

    T_SMA(s) = [T_C + d_ss * P + e_ss * Q + ((1 - alpha) * tau * s + 1) * b_ss * V_S]
               / (tau * s + 1)

is discretised step-invariantly (zero-order hold) on the V_S path, which gives::

    a1 = exp(-dt / tau),   b0 = b_ss * (1 - alpha),   b1 = b_ss * (alpha - a1)

so ``b0 + b1 = b_ss * (1 - a1)`` (eq. 22) and a step in V_S is reproduced exactly at every
sample time, at any rate. T_C, P and Q enter at ``t`` as in eq. 21: that is exact when
``P_t`` and ``Q_t`` are the means over the window ``(t - dt, t]``, which is what
:class:`Decimator` produces. :meth:`EstimatorParams.at_rate` uses the same relations to
re-express a calibration at another rate; b_ss, d_ss and e_ss do not depend on the rate.

Q is required by every entry point, never defaulted (a keyword-only ``peltier_w`` of the
functions and methods, a field of :class:`Measurement`): a forgotten Q would silently drop up
to ``e_ss * 1.5 W`` (~13 degC) from the estimate, and keyword-only it cannot be bound by
mistake to a positional argument of a call written for the two-input API.

Invalid samples
---------------
A sample of a segment is usable when its ``valid`` flag is set and V_S, P, Q and T_C are
finite. A segment that misses samples is propagated by eq. 23 with its last usable V_S held
(status ``HELD``, ``hold_steps`` counting the missed samples) for at most ``max_hold_s``;
beyond, its estimate is NaN (status ``INVALID``), but the model keeps running underneath
(``bridged_temp_c``) for up to ``max_bridge_s``: a usable sample within that resumes the
segment from its propagated state, a later one re-initialises it from the static estimate.
A NaN P or Q makes the sample unusable and the last finite P or Q is used in its place; a
finite P or Q of an unusable sample is used as it is (the driver passes those of the duty
it commanded through a gap). A NaN T_C makes every segment's sample unusable (the last
finite T_C is used). Never-initialised segments are ``INVALID``.

Why resume, and why ``max_bridge_s`` = 2 s: eq. 5 is exact at steady state only; in a
transient it misses the part of the response still to come (the seed's known weakness: the
wire lags the TED, and after a cooling step eq. 5 reads ~25 degC for a wire at 56), and an
estimate that reads low makes the controller heat. The propagated state carries the
transient; what it lacks is the V_S of the gap, so its error grows with the gap, while that
of eq. 5 shrinks as the plant settles, with the time constant tau of eq. 20 (2.0-2.7 s in
the shipped calibration of the simulated hand, 3 s in the seed). The two cross near one
tau: with a board of the simulated hand silent for 0.3, 1 and 2 s (outputs off meanwhile),
the rms error over the 3 s after the gap is 1.5, 2.5 and 3.9 degC resuming against 7.5,
6.9 and 5.1 re-initialising, and resuming never read more than 5 degC below a wire being
heated (eq. 5: 22 degC); after 3-4 s eq. 5 is the better in rms. Hence 2 s, about one tau.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import NamedTuple, Union

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.geometry import DEFAULT_SHAPE, ArrayShape

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
StatusArray = npt.NDArray[np.uint8]
CountArray = npt.NDArray[np.int64]
ArrayOrScalar = Union[float, FloatArray]

#: Steady-state Seebeck gain of the seed's TEDs, degC/V (seed, sec. 4).
SEED_B_SS_C_PER_V = 98.4
#: Steady-state Joule-heat gain of the seed's TEDs, degC/A^2 (seed, sec. 4).
SEED_D_SS_C_PER_A2 = 7.37
#: Steady-state Peltier-work gain of the seed's model, degC/W: eq. 4 neglects the term.
SEED_E_SS_C_PER_W = 0.0
#: Observed response time of a TED segment, s (seed, sec. 3.2: "approximately 3 seconds").
SEED_TIME_CONSTANT_S = 3.0
#: Gradient shape factor of eq. 15; the seed gives none, 0.5 is a linear profile's midpoint.
SEED_ALPHA = 0.5
#: Rate the seed ran its estimator at, Hz (sec. 2.1: "downsampled from 200 Hz to 50 Hz").
SEED_ESTIMATION_RATE_HZ = 50.0
#: Longest gap bridged by holding the last valid V_S, s.
DEFAULT_MAX_HOLD_S = 0.1
#: Longest gap after which a segment resumes from its propagated state, s: about one time
#: constant tau of eq. 20 (module docstring, "Why resume").
DEFAULT_MAX_BRIDGE_S = 2.0


class SegmentStatus(IntEnum):
    """State of one segment's estimate (values of the ``status`` arrays, dtype uint8)."""

    OK = 0
    """Estimated from this step's valid sample."""
    HELD = 1
    """Propagated by the model with the last valid V_S; ``hold_steps`` samples missed."""
    INVALID = 2
    """No estimate (NaN): never initialised, or the gap outlasted ``max_hold_s``.

    Within ``max_bridge_s`` the model still runs underneath (``bridged_temp_c``)."""


def _segment_list(mask: npt.NDArray[np.bool_], limit: int = 6) -> str:
    """Name the segments where ``mask`` (axes, segments) is set: 'axis 3 segment 5, ...'."""
    hits = np.argwhere(mask)
    names = [f'axis {int(a)} segment {int(s)}' for a, s in hits[:limit]]
    more = f' and {len(hits) - limit} more' if len(hits) > limit else ''
    return ', '.join(names) + more


def _parameter_array(name: str, value: npt.ArrayLike) -> FloatArray:
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f'{name} is not an array of numbers: {exc}') from exc
    if array.ndim != 2:
        raise CalibrationError(
            f'{name} must have shape (axes, segments_per_axis), got shape {array.shape}')
    if not np.all(np.isfinite(array)):
        raise CalibrationError(
            f'{name} is not finite at {_segment_list(~np.isfinite(array))}')
    array.flags.writeable = False
    return array


def _check_rate(rate_hz: float) -> float:
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float, np.floating)):
        raise CalibrationError(f'rate_hz must be a number, got {rate_hz!r}')
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise CalibrationError(f'rate_hz must be finite and > 0, got {rate_hz!r}')
    return float(rate_hz)


@dataclass(frozen=True, eq=False)
class EstimatorParams:
    """Per-segment parameters of eq. 5 and eq. 23 at one estimation rate.

    Every array has shape (axes, segments_per_axis) and is stored read-only. Construction
    validates shapes, finiteness, ``b_ss > 0``, ``d_ss >= 0``, ``e_ss >= 0`` and stability
    ``0 < a1 < 1`` and raises :class:`CalibrationError` naming the offending segments.
    Equality is identity (the fields are arrays); compare the arrays.

    ``e_ss`` is a thermal resistance (R_HE), so it is held >= 0 like d_ss: a negative value
    would make the TED create heat. It may be given as a scalar, taken for every segment;
    the default 0 is the seed's model (eq. 5 and eq. 23 without the Peltier term).

    Attributes:
        b_ss_c_per_v: steady-state Seebeck gain b_ss, degC/V (eq. 5).
        d_ss_c_per_a2: steady-state Joule gain d_ss, degC/A^2 (eq. 5).
        b0_c_per_v: eq. 23 coefficient of V_S,t, degC/V.
        b1_c_per_v: eq. 23 coefficient of V_S,t-1, degC/V.
        rate_hz: estimation rate the coefficients b0, b1 belong to, Hz.
        e_ss_c_per_w: steady-state Peltier-work gain e_ss (= R_HE), degC/W (module docstring).
        a1: derived pole of eq. 21, 1 - (b0 + b1) / b_ss (eq. 22).
        c0: derived T_C coefficient of eq. 21, 1 - a1 (eq. 22).
        d0_c_per_a2: derived P coefficient of eq. 21, c0 * d_ss, degC/A^2 (eq. 22).
        e0_c_per_w: derived Q coefficient of eq. 21, c0 * e_ss, degC/W.

    """

    b_ss_c_per_v: FloatArray
    d_ss_c_per_a2: FloatArray
    b0_c_per_v: FloatArray
    b1_c_per_v: FloatArray
    rate_hz: float
    e_ss_c_per_w: FloatArray = field(default_factory=lambda: np.zeros(()))
    a1: FloatArray = field(init=False, repr=False)
    c0: FloatArray = field(init=False, repr=False)
    d0_c_per_a2: FloatArray = field(init=False, repr=False)
    e0_c_per_w: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        names = ('b_ss_c_per_v', 'd_ss_c_per_a2', 'b0_c_per_v', 'b1_c_per_v')
        arrays = {name: _parameter_array(name, getattr(self, name)) for name in names}
        e_ss = self.e_ss_c_per_w
        if np.ndim(e_ss) == 0:   # one value for every segment (the default 0: the seed's)
            try:
                e_ss = np.full(arrays['b_ss_c_per_v'].shape, e_ss, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise CalibrationError(f'e_ss_c_per_w is not a number: {exc}') from exc
        arrays['e_ss_c_per_w'] = _parameter_array('e_ss_c_per_w', e_ss)
        shapes = {array.shape for array in arrays.values()}
        if len(shapes) != 1:
            raise CalibrationError(
                'parameter arrays differ in shape: '
                + ', '.join(f'{n} {a.shape}' for n, a in arrays.items()))
        try:
            ArrayShape(*arrays['b_ss_c_per_v'].shape)
        except ValueError as exc:
            raise CalibrationError(f'parameter arrays: {exc}') from exc
        object.__setattr__(self, 'rate_hz', _check_rate(self.rate_hz))
        b_ss, d_ss = arrays['b_ss_c_per_v'], arrays['d_ss_c_per_a2']
        e_ss = arrays['e_ss_c_per_w']
        if np.any(b_ss <= 0.0):
            raise CalibrationError(f'b_ss_c_per_v must be > 0 at {_segment_list(b_ss <= 0.0)}')
        if np.any(d_ss < 0.0):
            raise CalibrationError(f'd_ss_c_per_a2 must be >= 0 at {_segment_list(d_ss < 0.0)}')
        if np.any(e_ss < 0.0):
            raise CalibrationError(f'e_ss_c_per_w must be >= 0 at {_segment_list(e_ss < 0.0)}')
        a1 = 1.0 - (arrays['b0_c_per_v'] + arrays['b1_c_per_v']) / b_ss
        unstable = ~((a1 > 0.0) & (a1 < 1.0))
        if np.any(unstable):
            raise CalibrationError(
                'unstable or non-causal dynamic model: need 0 < (b0 + b1) / b_ss < 1 '
                f'(0 < a1 < 1, eq. 22) at {_segment_list(unstable)}')
        c0 = 1.0 - a1
        d0 = c0 * d_ss
        e0 = c0 * e_ss
        for name, array in (('a1', a1), ('c0', c0), ('d0_c_per_a2', d0), ('e0_c_per_w', e0)):
            array.flags.writeable = False
            object.__setattr__(self, name, array)
        for name, array in arrays.items():
            object.__setattr__(self, name, array)

    @property
    def shape(self) -> tuple[int, int]:
        """Numpy shape of the per-segment arrays, (axes, segments_per_axis)."""
        return (int(self.b_ss_c_per_v.shape[0]), int(self.b_ss_c_per_v.shape[1]))

    @property
    def array_shape(self) -> ArrayShape:
        """The array geometry these parameters are for."""
        return ArrayShape(*self.shape)

    @property
    def period_s(self) -> float:
        """Estimation period, s."""
        return 1.0 / self.rate_hz

    @property
    def time_constant_s(self) -> FloatArray:
        """Time constant tau of eq. 20 implied by the pole a1, s; shape (axes, segments)."""
        return np.asarray(-self.period_s / np.log(self.a1), dtype=np.float64)

    @property
    def alpha(self) -> FloatArray:
        """Gradient shape factor alpha of eq. 15/20 implied by b0 = b_ss (1 - alpha)."""
        return np.asarray(1.0 - self.b0_c_per_v / self.b_ss_c_per_v, dtype=np.float64)

    def at_rate(self, rate_hz: float) -> EstimatorParams:
        """Re-express these parameters at another estimation rate through eq. 20.

        Recovers tau from a1 and alpha from b0 / b_ss, then re-discretises (see the module
        docstring). b_ss, d_ss and e_ss do not depend on the rate. Returns ``self`` for the same
        rate. Raises CalibrationError where the coefficients are not consistent with the
        continuous model (a1 outside (0, 1)).
        """
        rate_hz = _check_rate(rate_hz)
        if rate_hz == self.rate_hz:
            return self
        bad = ~((self.a1 > 0.0) & (self.a1 < 1.0))
        if np.any(bad):   # unreachable after __post_init__, kept as the documented contract
            raise CalibrationError(
                f'cannot convert to {rate_hz:g} Hz: a1 outside (0, 1) at {_segment_list(bad)}')
        return discretise(self.b_ss_c_per_v, self.d_ss_c_per_a2, self.time_constant_s,
                          self.alpha, rate_hz, self.array_shape, e_ss_c_per_w=self.e_ss_c_per_w)


def discretise(b_ss_c_per_v: npt.ArrayLike, d_ss_c_per_a2: npt.ArrayLike,
               time_constant_s: npt.ArrayLike, alpha: npt.ArrayLike, rate_hz: float,
               shape: ArrayShape = DEFAULT_SHAPE, *,
               e_ss_c_per_w: npt.ArrayLike = SEED_E_SS_C_PER_W) -> EstimatorParams:
    """Build eq. 23 parameters from the continuous model of eq. 20.

    Every argument is a scalar or an array broadcastable to ``shape.shape``; ``time_constant_s``
    (tau, s) must be > 0. ``a1 = exp(-dt / tau)``, ``b0 = b_ss (1 - alpha)``,
    ``b1 = b_ss (alpha - a1)``: the zero-order-hold discretisation of the V_S path. d_ss and
    e_ss (default 0, the seed's model) pass through unchanged.
    """
    rate_hz = _check_rate(rate_hz)
    try:
        b_ss, d_ss, tau, alpha_, e_ss = (
            np.broadcast_to(np.asarray(v, dtype=np.float64), shape.shape)
            for v in (b_ss_c_per_v, d_ss_c_per_a2, time_constant_s, alpha, e_ss_c_per_w))
    except ValueError as exc:
        raise CalibrationError(f'continuous parameters do not fit shape {shape.shape}: {exc}'
                               ) from exc
    if not np.all(np.isfinite(tau) & (tau > 0.0)):
        raise CalibrationError(
            f'time constant must be finite and > 0 at {_segment_list(~(tau > 0.0))}')
    a1 = np.exp(-1.0 / (rate_hz * tau))
    return EstimatorParams(
        b_ss_c_per_v=b_ss, d_ss_c_per_a2=d_ss, b0_c_per_v=b_ss * (1.0 - alpha_),
        b1_c_per_v=b_ss * (alpha_ - a1), rate_hz=rate_hz, e_ss_c_per_w=e_ss)


def seed_params(shape: ArrayShape = DEFAULT_SHAPE,
                rate_hz: float = SEED_ESTIMATION_RATE_HZ) -> EstimatorParams:
    """Return the seed's parameters, the same for every segment.

    b_ss = 98.4 degC/V and d_ss = 7.37 degC/A^2 are the seed's (sec. 4); it gives no b0, b1,
    so they come from eq. 20 with tau = 3 s and alpha = 0.5 (see :func:`discretise`). e_ss is
    0: the seed's eq. 5 has no Peltier term (its d_ss lumps what of it it can).
    """
    return discretise(SEED_B_SS_C_PER_V, SEED_D_SS_C_PER_A2, SEED_TIME_CONSTANT_S,
                      SEED_ALPHA, rate_hz, shape, e_ss_c_per_w=SEED_E_SS_C_PER_W)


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


class EstimatorState(NamedTuple):
    """State of the dynamic estimator between steps; arrays shape (axes, segments).

    Attributes:
        temp_c: last estimate T_{t-1}, degC; NaN where INVALID.
        last_seebeck_v: last usable V_S, V (V_{t-1} of eq. 23; the held value during gaps).
        last_joule_a2: last finite P, A^2 (used while P is unknown).
        last_peltier_w: last finite Q, W (used while Q is unknown).
        last_heat_exchanger_c: last finite T_C, degC (NaN before the first).
        status: :class:`SegmentStatus` codes, uint8.
        hold_steps: consecutive unusable samples so far (0 when OK), int64.
        bridged_temp_c: the model's propagated T_{t-1}, degC, of the segments that are
            INVALID but still within ``max_bridge_s`` of their last usable sample (they
            resume from it); NaN elsewhere. None is all NaN.

    """

    temp_c: FloatArray
    last_seebeck_v: FloatArray
    last_joule_a2: FloatArray
    last_peltier_w: FloatArray
    last_heat_exchanger_c: float
    status: StatusArray
    hold_steps: CountArray
    bridged_temp_c: FloatArray | None = None


class Measurement(NamedTuple):
    """One estimation-rate sample of the whole array.

    Attributes:
        heat_exchanger_c: T_C, degC (NaN if unknown).
        joule_a2: P = mean(i^2 |duty|) over the sample's window, A^2, shape (axes, segments);
            NaN where unknown (the last finite value is then held).
        peltier_w: Q = mean(i duty V_S) over the same window, W, shape (axes, segments);
            NaN where unknown (the last finite value is then held).
        seebeck_v: V_S, V, shape (axes, segments).
        valid: usable flag per segment, bool, shape (axes, segments).

    """

    heat_exchanger_c: float
    joule_a2: FloatArray
    peltier_w: FloatArray
    seebeck_v: FloatArray
    valid: BoolArray


def initial_state(shape: ArrayShape = DEFAULT_SHAPE) -> EstimatorState:
    """Return the state before the first sample: every segment INVALID, no history."""
    return EstimatorState(
        temp_c=shape.full(math.nan), last_seebeck_v=shape.full(math.nan),
        last_joule_a2=shape.full(math.nan), last_peltier_w=shape.full(math.nan),
        last_heat_exchanger_c=math.nan,
        status=np.full(shape.shape, SegmentStatus.INVALID, dtype=np.uint8),
        hold_steps=np.zeros(shape.shape, dtype=np.int64),
        bridged_temp_c=shape.full(math.nan))


def max_hold_steps(max_hold_s: float, rate_hz: float) -> int:
    """Return how many consecutive samples may be bridged by holding, at ``rate_hz``."""
    if not (math.isfinite(max_hold_s) and max_hold_s >= 0.0):
        raise ValueError(f'max_hold_s must be finite and >= 0, got {max_hold_s!r}')
    return int(math.floor(max_hold_s * rate_hz + 1e-9))


def max_bridge_steps(max_bridge_s: float, max_hold_s: float, rate_hz: float) -> int:
    """Return after how many missed samples a segment still resumes from its model state.

    At least :func:`max_hold_steps`: a held segment always resumes from its state.
    """
    if not (math.isfinite(max_bridge_s) and max_bridge_s >= 0.0):
        raise ValueError(f'max_bridge_s must be finite and >= 0, got {max_bridge_s!r}')
    return max(max_hold_steps(max_hold_s, rate_hz), int(math.floor(max_bridge_s * rate_hz
                                                                   + 1e-9)))


def estimator_step(state: EstimatorState, measurement: Measurement, params: EstimatorParams,
                   max_hold_s: float = DEFAULT_MAX_HOLD_S,
                   max_bridge_s: float = DEFAULT_MAX_BRIDGE_S) -> EstimatorState:
    """Advance the eq. 23 estimator of the whole array by one sample (pure function).

    The reference implementation of the rules in the module docstring; allocates its
    result. :class:`DynamicEstimator` does the same in place, faster.

    Args:
        state: the state after the previous sample (:func:`initial_state` to start).
        measurement: this sample; arrays shape (axes, segments).
        params: the model at the rate of the samples.
        max_hold_s: longest gap bridged by holding V_S, s.
        max_bridge_s: longest gap after which a segment resumes from its propagated state
            instead of re-initialising from eq. 5, s.

    Returns:
        The new state; its ``temp_c`` is this sample's estimate (NaN where INVALID).

    """
    shape = params.shape
    joule = np.asarray(measurement.joule_a2, dtype=np.float64)
    peltier = np.asarray(measurement.peltier_w, dtype=np.float64)
    seebeck = np.asarray(measurement.seebeck_v, dtype=np.float64)
    valid = np.asarray(measurement.valid, dtype=np.bool_)
    for name, array in (('joule_a2', joule), ('peltier_w', peltier), ('seebeck_v', seebeck),
                        ('valid', valid)):
        if array.shape != shape:
            raise ValueError(f'{name} must have shape {shape}, got {array.shape}')
    temp_hx_c = float(measurement.heat_exchanger_c)
    hx_known = math.isfinite(temp_hx_c)
    joule_known = np.isfinite(joule)
    peltier_known = np.isfinite(peltier)
    usable = valid & np.isfinite(seebeck) & joule_known & peltier_known & hx_known
    invalid = state.status == SegmentStatus.INVALID
    bridged_prev = (state.bridged_temp_c if state.bridged_temp_c is not None
                    else np.full(shape, math.nan))
    was_bridging = invalid & np.isfinite(bridged_prev)
    running = ~invalid | was_bridging   # the model has a state T_{t-1}
    temp_prev = np.where(was_bridging, bridged_prev, state.temp_c)
    hold_steps = np.where(usable, 0, state.hold_steps + 1)
    unused = ~usable & running
    held = unused & (hold_steps <= max_hold_steps(max_hold_s, params.rate_hz))
    bridging = unused & ~held & (
        hold_steps <= max_bridge_steps(max_bridge_s, max_hold_s, params.rate_hz))
    fresh = usable & ~running

    tc_c = temp_hx_c if hx_known else state.last_heat_exchanger_c
    joule_used = np.where(joule_known, joule, state.last_joule_a2)
    peltier_used = np.where(peltier_known, peltier, state.last_peltier_w)
    seebeck_used = np.where(usable, seebeck, state.last_seebeck_v)
    # eq. 21 under the constraints of eq. 22 (= eq. 23); a held segment sees V_t = V_{t-1}.
    model_c = (params.a1 * temp_prev + params.c0 * tc_c + params.d0_c_per_a2 * joule_used
               + params.e0_c_per_w * peltier_used + params.b0_c_per_v * seebeck_used
               + params.b1_c_per_v * state.last_seebeck_v)
    # Start-up and re-initialisation from eq. 5, with V_{t-1} = V_t: no start-up transient.
    static_c = (tc_c + params.d_ss_c_per_a2 * joule_used + params.e_ss_c_per_w * peltier_used
                + params.b_ss_c_per_v * seebeck_used)
    temp_c = np.where(fresh, static_c, np.where(usable | held, model_c, math.nan))
    status = np.full(shape, SegmentStatus.INVALID, dtype=np.uint8)
    status[usable] = SegmentStatus.OK
    status[held] = SegmentStatus.HELD
    return EstimatorState(
        temp_c=temp_c, last_seebeck_v=seebeck_used,
        last_joule_a2=joule_used, last_peltier_w=peltier_used, last_heat_exchanger_c=tc_c,
        status=status,
        hold_steps=hold_steps,
        bridged_temp_c=np.where(bridging, model_c, math.nan))


class EstimatorOutput(NamedTuple):
    """Read-only views of a :class:`DynamicEstimator`'s buffers, overwritten by each step.

    Attributes:
        temp_c: estimate, degC, shape (axes, segments); NaN where INVALID.
        status: :class:`SegmentStatus` codes, uint8, shape (axes, segments).
        hold_steps: consecutive unusable samples (the hold age in samples; 0 when OK), int64.

    Copy them to keep a step's values.

    """

    temp_c: FloatArray
    status: StatusArray
    hold_steps: CountArray


_OK = np.uint8(SegmentStatus.OK)
_HELD = np.uint8(SegmentStatus.HELD)
_INVALID = np.uint8(SegmentStatus.INVALID)


class DynamicEstimator:
    """The eq. 23 estimator of the whole array, in preallocated buffers (the driver's hot path).

    Implements the rules of :func:`estimator_step` (the reference; a test holds the two
    equal) with in-place numpy operations and no allocation: a fast path when every segment
    is OK and every sample usable, a masked path otherwise (a dead segment is a lasting
    fault, so that path is a steady state too, not a rarity).

    The inputs of a step are stacked rows (eq. 21 is ``sum_k coefficient[k] * row[k]``) in
    one of two buffers used in turn: the other still holds the previous step's V_S, P and Q
    as used, which are the held values the masked path needs, so the fast path copies no
    history beyond T_{t-1} and V_{t-1}.
    """

    # Rows of a stacked input buffer.
    _T_PREV, _V_PREV, _P, _Q, _V, _TC = range(6)
    _ROWS = 6

    def __init__(self, params: EstimatorParams, max_hold_s: float = DEFAULT_MAX_HOLD_S,
                 max_bridge_s: float = DEFAULT_MAX_BRIDGE_S) -> None:
        """Create an estimator with every segment INVALID until its first valid sample."""
        self._max_hold_steps = max_hold_steps(max_hold_s, params.rate_hz)
        self._max_bridge_steps = max_bridge_steps(max_bridge_s, max_hold_s, params.rate_hz)
        self._max_hold_s = float(max_hold_s)
        self._max_bridge_s = float(max_bridge_s)
        shape = params.array_shape
        self._shape = shape.shape
        self._size = shape.size
        self._stacks = (np.zeros((self._ROWS, *shape.shape)),
                        np.zeros((self._ROWS, *shape.shape)))
        # The rows of each stack as views, made once: indexing costs ~0.1 us a time.
        self._rows = tuple(tuple(stack[k] for k in range(self._ROWS)) for stack in self._stacks)
        self._latest = 0   # index of the stack holding the last step's inputs as used
        self._coefficients = np.zeros((self._ROWS, *shape.shape))
        self._products = np.zeros((self._ROWS, *shape.shape))
        self._temp_c = shape.full(math.nan)
        self._temp_flat = self._temp_c.reshape(shape.size)
        self._static_c = shape.full(math.nan)
        self._scratch = shape.full(math.nan)
        self._bridged_c = shape.full(math.nan)      # EstimatorState.bridged_temp_c
        self._bridging = np.zeros(shape.shape, dtype=np.bool_)
        self._any_bridging = False
        self._last_hx_c = math.nan
        self._status = np.full(shape.shape, _INVALID, dtype=np.uint8)
        self._hold_steps = np.zeros(shape.shape, dtype=np.int64)
        self._running = np.zeros(shape.shape, dtype=np.bool_)
        self._usable = np.zeros(shape.shape, dtype=np.bool_)
        self._unusable = np.zeros(shape.shape, dtype=np.bool_)
        self._mask = np.zeros(shape.shape, dtype=np.bool_)
        self._held = np.zeros(shape.shape, dtype=np.bool_)
        self._ones = np.ones(shape.size)
        self._all_ok = False
        self._params = params
        self.set_params(params)
        self.set_state(initial_state(shape))
        views = []
        for buffer in (self._temp_c, self._status, self._hold_steps):
            view = buffer.view()
            view.flags.writeable = False
            views.append(view)
        self._output = EstimatorOutput(*views)

    @property
    def params(self) -> EstimatorParams:
        """The model in use."""
        return self._params

    @property
    def output(self) -> EstimatorOutput:
        """Views of the latest estimate, status and hold ages."""
        return self._output

    def state(self) -> EstimatorState:
        """Return a copy of the state, for :func:`estimator_step` or inspection."""
        latest = self._rows[self._latest]
        return EstimatorState(
            self._temp_c.copy(), latest[self._V].copy(), latest[self._P].copy(),
            latest[self._Q].copy(), self._last_hx_c, self._status.copy(),
            self._hold_steps.copy(), self._bridged_c.copy())

    def set_state(self, state: EstimatorState) -> None:
        """Overwrite the state (arrays shape (axes, segments))."""
        arrays = (state.temp_c, state.last_seebeck_v, state.last_joule_a2,
                  state.last_peltier_w, state.status, state.hold_steps)
        if any(np.shape(array) != self._shape for array in arrays):
            raise ValueError(f'state arrays must have shape {self._shape}')
        latest = self._rows[self._latest]
        self._temp_c[...] = state.temp_c
        latest[self._V][...] = state.last_seebeck_v
        latest[self._P][...] = state.last_joule_a2
        latest[self._Q][...] = state.last_peltier_w
        self._last_hx_c = float(state.last_heat_exchanger_c)
        self._status[...] = state.status
        self._hold_steps[...] = state.hold_steps
        if state.bridged_temp_c is None:
            self._bridged_c.fill(math.nan)
        else:
            if np.shape(state.bridged_temp_c) != self._shape:
                raise ValueError(f'state arrays must have shape {self._shape}')
            self._bridged_c[...] = state.bridged_temp_c
        np.not_equal(self._status, _INVALID, out=self._running)
        np.isfinite(self._bridged_c, out=self._bridging)
        self._bridging &= ~self._running
        self._bridged_c[~self._bridging] = math.nan
        self._any_bridging = bool(self._bridging.any())
        self._running |= self._bridging
        self._all_ok = bool(np.all(self._status == _OK))

    def reset(self) -> None:
        """Forget every segment's history: all INVALID until their next valid sample."""
        self.set_state(initial_state(self._params.array_shape))

    def set_params(self, params: EstimatorParams) -> None:
        """Swap in a new model (same shape and rate), keeping the current estimates."""
        if params.shape != self._shape or params.rate_hz != self._params.rate_hz:
            raise ValueError('new parameters must have the same shape and rate')
        self._params = params
        coefficients = self._coefficients
        coefficients[self._T_PREV] = params.a1
        coefficients[self._V_PREV] = params.b1_c_per_v
        coefficients[self._P] = params.d0_c_per_a2
        coefficients[self._Q] = params.e0_c_per_w
        coefficients[self._V] = params.b0_c_per_v
        coefficients[self._TC] = params.c0

    def step(self, heat_exchanger_c: float, joule_a2: FloatArray, seebeck_v: FloatArray,
             valid: BoolArray | None = None, *, peltier_w: FloatArray) -> EstimatorOutput:
        """Advance every segment by one sample at ``params.rate_hz``.

        Args:
            heat_exchanger_c: T_C, degC (NaN if unknown).
            joule_a2: P, A^2, shape (axes, segments); NaN where unknown.
            seebeck_v: V_S, V, shape (axes, segments).
            valid: usable flags, bool, shape (axes, segments); None means all valid.
            peltier_w: Q, W, shape (axes, segments); NaN where unknown (keyword-only,
                required: see the module docstring).

        Returns:
            :attr:`output`: views of the estimate (NaN where INVALID), status, hold ages.

        """
        joule = np.asarray(joule_a2)
        peltier = np.asarray(peltier_w)
        seebeck = np.asarray(seebeck_v)
        if joule.shape != self._shape or peltier.shape != self._shape or (
                seebeck.shape != self._shape):
            raise ValueError(f'joule_a2, peltier_w and seebeck_v must have shape {self._shape}, '
                             f'got {joule.shape}, {peltier.shape} and {seebeck.shape}')
        if valid is not None:
            valid = np.asarray(valid)
            if valid.shape != self._shape:
                raise ValueError(f'valid must have shape {self._shape}, got {valid.shape}')
        tc_c = float(heat_exchanger_c)
        previous = self._rows[self._latest]
        self._latest ^= 1
        rows = self._rows[self._latest]
        t_prev, v_prev, row_p, row_q, row_v, row_tc = rows
        np.copyto(row_p, joule)
        np.copyto(row_q, peltier)
        np.copyto(row_v, seebeck)
        row_tc.fill(tc_c)
        np.copyto(t_prev, self._temp_c)
        np.copyto(v_prev, previous[self._V])
        if self._all_ok and (valid is None or np.count_nonzero(valid) == self._size):
            # eq. 21 with the coefficients of eq. 22, i.e. eq. 23, for every segment at once.
            np.multiply(self._coefficients, self._stacks[self._latest], out=self._products)
            np.add.reduce(self._products, axis=0, out=self._temp_c)
            # A NaN in V_S, P, Q or T_C reaches the sum (0 * NaN is NaN too, so even where
            # e_ss = 0); only then is the masked path needed.
            if math.isfinite(self._temp_flat.dot(self._ones)):
                self._last_hx_c = tc_c
                return self._output
        self._masked_step(tc_c, valid, previous)
        return self._output

    def _masked_step(self, tc_c: float, valid: npt.NDArray[np.generic] | None,
                     previous: tuple[FloatArray, ...]) -> None:
        """Do the rules of :func:`estimator_step` in place on this step's stacked inputs.

        ``previous`` are the rows of the other stack: the last step's V_S, P and Q as used.
        """
        p = self._params
        usable, unusable, mask, held = self._usable, self._unusable, self._mask, self._held
        running, temp, static = self._running, self._temp_c, self._static_c
        bridging, bridged = self._bridging, self._bridged_c
        inputs = self._stacks[self._latest]
        t_prev, v_prev, row_p, row_q, row_v, row_tc = self._rows[self._latest]
        if self._any_bridging:   # INVALID, NaN in temp: T_{t-1} is the propagated state
            np.copyto(t_prev, bridged, where=bridging)
        hx_known = math.isfinite(tc_c)
        if not hx_known:
            tc_c = self._last_hx_c
            row_tc.fill(tc_c)
        np.isfinite(row_p, out=mask)
        np.logical_not(mask, out=unusable)   # P unknown: hold the last finite P
        np.copyto(row_p, previous[self._P], where=unusable)
        np.isfinite(row_v, out=usable)
        usable &= mask
        np.isfinite(row_q, out=mask)
        np.logical_not(mask, out=unusable)   # Q unknown: hold the last finite Q
        np.copyto(row_q, previous[self._Q], where=unusable)
        usable &= mask
        if valid is not None:
            np.logical_and(usable, valid, out=usable)
        if not hx_known:
            usable.fill(False)
        np.logical_not(usable, out=unusable)
        np.copyto(row_v, v_prev, where=unusable)   # V_t = last valid V_S
        # eq. 23 for every segment; the ones starting afresh and the dead are overwritten.
        np.multiply(self._coefficients, inputs, out=self._products)
        np.add.reduce(self._products, axis=0, out=temp)
        np.logical_not(running, out=mask)
        mask &= usable   # fresh: re-initialise from eq. 5 with V_{t-1} = V_t
        if np.count_nonzero(mask):
            np.multiply(p.b_ss_c_per_v, row_v, out=static)
            np.multiply(p.d_ss_c_per_a2, row_p, out=self._scratch)
            static += self._scratch
            np.multiply(p.e_ss_c_per_w, row_q, out=self._scratch)
            static += self._scratch
            static += tc_c
            np.copyto(temp, static, where=mask)
        self._hold_steps += 1
        np.copyto(self._hold_steps, 0, where=usable)
        unusable &= running                  # the segments the model propagates unseen
        np.less_equal(self._hold_steps, self._max_hold_steps, out=held)
        held &= unusable
        np.less_equal(self._hold_steps, self._max_bridge_steps, out=bridging)
        bridging &= unusable
        bridging &= ~held
        bridged.fill(math.nan)
        np.copyto(bridged, temp, where=bridging)
        self._any_bridging = bool(np.count_nonzero(bridging))
        np.logical_or(usable, held, out=running)
        np.logical_not(running, out=mask)
        np.copyto(temp, math.nan, where=mask)
        running |= bridging
        self._status.fill(_INVALID)
        np.copyto(self._status, _OK, where=usable)
        np.copyto(self._status, _HELD, where=held)
        self._last_hx_c = tc_c
        self._all_ok = np.count_nonzero(usable) == self._size


class SimulationResult(NamedTuple):
    """Estimates over a recorded sequence; arrays shape (n, axes, segments).

    Attributes:
        temp_c: estimate, degC; NaN where INVALID.
        status: :class:`SegmentStatus` codes, uint8.

    """

    temp_c: FloatArray
    status: StatusArray


def simulate(params: EstimatorParams, heat_exchanger_c: npt.ArrayLike, joule_a2: npt.ArrayLike,
             seebeck_v: npt.ArrayLike, valid: npt.ArrayLike | None = None,
             max_hold_s: float = DEFAULT_MAX_HOLD_S, *,
             peltier_w: npt.ArrayLike,
             max_bridge_s: float = DEFAULT_MAX_BRIDGE_S) -> SimulationResult:
    """Run the eq. 23 estimator over a recorded sequence at ``params.rate_hz``.

    A loop over time, vectorised over segments; starts every segment from its static estimate.

    Args:
        params: the model.
        heat_exchanger_c: T_C, degC, shape (n,).
        joule_a2: P, A^2, shape (n, axes, segments).
        seebeck_v: V_S, V, shape (n, axes, segments).
        valid: usable flags, shape (n, axes, segments); None means all valid.
        max_hold_s: longest gap bridged by holding V_S, s.
        peltier_w: Q, W, shape (n, axes, segments) (keyword-only, required).
        max_bridge_s: longest gap after which a segment resumes from its propagated state, s.

    Returns:
        Estimates and status per sample.

    """
    hx = np.asarray(heat_exchanger_c, dtype=np.float64)
    joule = np.asarray(joule_a2, dtype=np.float64)
    peltier = np.asarray(peltier_w, dtype=np.float64)
    seebeck = np.asarray(seebeck_v, dtype=np.float64)
    n = hx.shape[0] if hx.ndim == 1 else -1
    expected = (n, *params.shape)
    if hx.ndim != 1 or any(a.shape != expected for a in (joule, peltier, seebeck)):
        raise ValueError(f'need heat_exchanger_c (n,) and joule_a2, peltier_w, seebeck_v '
                         f'{expected}, got {hx.shape}, {joule.shape}, {peltier.shape}, '
                         f'{seebeck.shape}')
    mask = None if valid is None else np.asarray(valid, dtype=np.bool_)
    if mask is not None and mask.shape != expected:
        raise ValueError(f'valid must have shape {expected}, got {mask.shape}')
    estimator = DynamicEstimator(params, max_hold_s, max_bridge_s)
    temp_c = np.empty(expected)
    status = np.empty(expected, dtype=np.uint8)
    for t in range(n):
        out = estimator.step(float(hx[t]), joule[t], seebeck[t],
                             None if mask is None else mask[t], peltier_w=peltier[t])
        temp_c[t] = out.temp_c
        status[t] = out.status
    return SimulationResult(temp_c, status)


@dataclass(frozen=True, eq=False)
class Decimated:
    """Window means of board reports; arrays shape (axes, segments) or (m, axes, segments).

    Attributes:
        seebeck_v: mean V_S over the window's usable samples, V; NaN where not ``valid``.
        joule_a2: P = mean(i^2 |duty|) over the same samples, A^2 (not i_mean^2 |duty_mean|);
            NaN where not ``valid``.
        peltier_w: Q = mean(i duty V_S) over the same samples, W (not the product of the
            means); NaN where not ``valid``.
        duty: mean signed duty over the same samples; NaN where not ``valid``.
        valid: the window had at least ``min_valid`` usable samples.
        valid_samples: number of usable samples in the window, int64.

    """

    seebeck_v: FloatArray
    joule_a2: FloatArray
    peltier_w: FloatArray
    duty: FloatArray
    valid: BoolArray
    valid_samples: CountArray


def default_min_valid(factor: int) -> int:
    """Return the default rule: a window is valid when a strict majority of it is usable.

    With 4 samples per window one lost frame still gives a valid mean of 3 (a 15 ms instead
    of 20 ms mean), two do not: the window would be as much gap as measurement.
    """
    return factor // 2 + 1


def _check_factor(factor: int, min_valid: int | None) -> int:
    if isinstance(factor, bool) or not isinstance(factor, int) or factor < 1:
        raise ValueError(f'factor must be an integer >= 1, got {factor!r}')
    minimum = default_min_valid(factor) if min_valid is None else min_valid
    if not 1 <= minimum <= factor:
        raise ValueError(f'min_valid must be in 1..{factor}, got {minimum}')
    return minimum


def _finish(sum_v: FloatArray, sum_p: FloatArray, sum_q: FloatArray, sum_d: FloatArray,
            count: CountArray, min_valid: int) -> Decimated:
    window_valid = count >= min_valid
    with np.errstate(invalid='ignore', divide='ignore'):
        scale = np.where(window_valid, 1.0 / np.maximum(count, 1), math.nan)
    return Decimated(sum_v * scale, sum_p * scale, sum_q * scale, sum_d * scale, window_valid,
                     count.copy())


def _usable(seebeck: FloatArray, current: FloatArray, duty: FloatArray,
            valid: npt.NDArray[np.bool_]) -> BoolArray:
    return np.asarray(valid & np.isfinite(seebeck) & np.isfinite(current) & np.isfinite(duty),
                      dtype=np.bool_)


def decimate(seebeck_v: npt.ArrayLike, current_a: npt.ArrayLike, duty: npt.ArrayLike,
             valid: npt.ArrayLike | None = None, factor: int = 4,
             min_valid: int | None = None) -> Decimated:
    """Average a recorded 200 Hz sequence into windows of ``factor`` samples (offline form).

    Args:
        seebeck_v: V_S, V, shape (n, axes, segments).
        current_a: RMS current over the driven time of each PWM period, A, same shape.
        duty: signed duty cycle in [-1, 1], same shape.
        valid: usable flags, same shape; None means all valid. Non-finite inputs are unusable.
        factor: samples per window; a trailing partial window is dropped.
        min_valid: usable samples a window needs; default :func:`default_min_valid`.

    Returns:
        Window means, shape (n // factor, axes, segments).

    """
    minimum = _check_factor(factor, min_valid)
    v = np.asarray(seebeck_v, dtype=np.float64)
    i = np.asarray(current_a, dtype=np.float64)
    d = np.asarray(duty, dtype=np.float64)
    ok = np.ones(v.shape, dtype=np.bool_) if valid is None else np.asarray(valid, dtype=np.bool_)
    if not (v.ndim == 3 and v.shape == i.shape == d.shape == ok.shape):
        raise ValueError('seebeck_v, current_a, duty and valid need one shape (n, axes, '
                         f'segments), got {v.shape}, {i.shape}, {d.shape}, {ok.shape}')
    m = v.shape[0] // factor
    windows = (m, factor, *v.shape[1:])
    v, i, d, ok = (x[:m * factor].reshape(windows) for x in (v, i, d, ok))
    ok = _usable(v, i, d, ok)
    sum_v = np.where(ok, v, 0.0).sum(axis=1)
    sum_p = np.where(ok, i * i * np.abs(d), 0.0).sum(axis=1)
    sum_q = np.where(ok, i * d * v, 0.0).sum(axis=1)
    sum_d = np.where(ok, d, 0.0).sum(axis=1)
    return _finish(sum_v, sum_p, sum_q, sum_d, ok.sum(axis=1, dtype=np.int64), minimum)


class Decimator:
    """Average every ``factor`` board reports into one estimation-rate window (online form).

    With CAN FD the boards report every 200 Hz sample and the host decimates with factor 4;
    with classic CAN the boards average 4 samples themselves and factor is 1. P is the window
    mean of i^2 |duty| (eq. 4/6) and Q the window mean of i duty V_S, never computed from the
    mean current, duty and V_S.
    """

    def __init__(self, factor: int, shape: ArrayShape = DEFAULT_SHAPE,
                 min_valid: int | None = None) -> None:
        """Create an empty window; see :func:`default_min_valid` for the validity rule."""
        self._min_valid = _check_factor(factor, min_valid)
        self._factor = factor
        self._shape = shape.shape
        self._sum_v = shape.full(0.0)
        self._sum_p = shape.full(0.0)
        self._sum_q = shape.full(0.0)
        self._sum_d = shape.full(0.0)
        self._joule = shape.full(0.0)
        self._peltier = shape.full(0.0)
        self._count = np.zeros(shape.shape, dtype=np.int64)
        self._pending = 0

    @property
    def factor(self) -> int:
        """Reports per window."""
        return self._factor

    @property
    def min_valid(self) -> int:
        """Usable reports a window needs to be valid."""
        return self._min_valid

    @property
    def pending(self) -> int:
        """Reports accumulated in the current window."""
        return self._pending

    def reset(self) -> None:
        """Drop the partial window."""
        for array in (self._sum_v, self._sum_p, self._sum_q, self._sum_d, self._count):
            array.fill(0)
        self._pending = 0

    def push(self, seebeck_v: FloatArray, current_a: FloatArray, duty: FloatArray,
             valid: BoolArray | None = None) -> Decimated | None:
        """Add one report; return the window means when it completes a window, else None.

        Args:
            seebeck_v: V_S, V, shape (axes, segments).
            current_a: RMS current over the driven time, A, shape (axes, segments).
            duty: signed duty cycle, shape (axes, segments).
            valid: usable flags, shape (axes, segments); None means all valid.

        """
        v = np.asarray(seebeck_v, dtype=np.float64)
        i = np.asarray(current_a, dtype=np.float64)
        d = np.asarray(duty, dtype=np.float64)
        mask = np.ones(self._shape, dtype=np.bool_) if valid is None else np.asarray(valid)
        if not (v.shape == i.shape == d.shape == mask.shape == self._shape):
            raise ValueError(f'every input must have shape {self._shape}')
        ok = _usable(v, i, d, mask)
        np.add(self._sum_v, v, out=self._sum_v, where=ok)
        np.multiply(i, i, out=self._joule)
        self._joule *= np.abs(d)
        np.add(self._sum_p, self._joule, out=self._sum_p, where=ok)
        np.multiply(i, d, out=self._peltier)
        self._peltier *= v
        np.add(self._sum_q, self._peltier, out=self._sum_q, where=ok)
        np.add(self._sum_d, d, out=self._sum_d, where=ok)
        self._count += ok
        self._pending += 1
        if self._pending < self._factor:
            return None
        window = _finish(self._sum_v, self._sum_p, self._sum_q, self._sum_d, self._count,
                         self._min_valid)
        self.reset()
        return window
