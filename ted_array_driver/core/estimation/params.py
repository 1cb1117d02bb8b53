"""Per-segment parameters of eq. 5 and eq. 23, and their continuous form (eq. 20, eq. 22).

Every array has shape ``(axes, segments_per_axis)`` (see :mod:`ted_array_driver.core.geometry`),
float64, row-major. The models they parametrise are in :mod:`.static` (eq. 5) and :mod:`.arx`
(eq. 23).

The continuous model behind eq. 23, eq. 20, with time constant ``tau = R_HE * C_b`` and the
gradient shape factor ``alpha`` (eq. 15)::

    T_SMA(s) = [T_C + d_ss * P + e_ss * Q + ((1 - alpha) * tau * s + 1) * b_ss * V_S]
               / (tau * s + 1)

is discretised step-invariantly (zero-order hold) on the V_S path, which gives::

    a1 = exp(-dt / tau),   b0 = b_ss * (1 - alpha),   b1 = b_ss * (alpha - a1)

so ``b0 + b1 = b_ss * (1 - a1)`` (eq. 22) and a step in V_S is reproduced exactly at every
sample time, at any rate. :meth:`EstimatorParams.at_rate` uses the same relations to
re-express a calibration at another rate; b_ss, d_ss and e_ss do not depend on the rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import FloatArray
from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.geometry import DEFAULT_SHAPE, ArrayShape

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
