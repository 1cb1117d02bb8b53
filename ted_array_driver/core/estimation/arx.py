"""The seed's dynamic estimator: eq. 21 constrained by eq. 22, i.e. eq. 23, for the whole array.

At the estimation rate, with the steady-state input ``u = T_C + d_ss P + e_ss Q`` in place of
``T_C + d_ss P`` (Q is heat into the plate through R_HE, exactly like the Joule heat: the same
pole; see :mod:`.static`)::

    T_t = a1 * T_{t-1} + c0 * T_C,t + d0 * P_t + e0 * Q_t + b0 * V_S,t + b1 * V_S,t-1
    a1 = 1 - (b0 + b1) / b_ss,   c0 = 1 - a1,   d0 = c0 * d_ss,   e0 = c0 * e_ss

T_C, P and Q enter at ``t`` as in eq. 21: that is exact when ``P_t`` and ``Q_t`` are the means
over the window ``(t - dt, t]``, which is what :class:`.decimation.Decimator` produces. The
parameters and their continuous form are in :mod:`.params`.

Invalid samples, holding and bridging follow :mod:`.status`. A NaN P or Q makes the sample
unusable and the last finite P or Q is used in its place; a finite P or Q of an unusable
sample is used as it is (the driver passes those of the duty it commanded through a gap). A
NaN T_C makes every segment's sample unusable (the last finite T_C is used).

:class:`DynamicEstimator` is the one implementation (in place, the driver's hot path);
``test/arx_oracle.py`` holds a plain restatement of the same rules that the tests compare it
with. Every per-segment array has shape ``(axes, segments_per_axis)``; recorded sequences put
time first, ``(n, axes, segments_per_axis)``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import BoolArray, CodeArray, CountArray, FloatArray
from ted_array_driver.core.estimation.params import EstimatorParams
from ted_array_driver.core.estimation.status import (
    DEFAULT_MAX_BRIDGE_S,
    DEFAULT_MAX_HOLD_S,
    SegmentStatus,
    max_bridge_steps,
    max_hold_steps,
)
from ted_array_driver.core.estimation.status import HELD as _HELD
from ted_array_driver.core.estimation.status import INVALID as _INVALID
from ted_array_driver.core.estimation.status import OK as _OK
from ted_array_driver.core.geometry import DEFAULT_SHAPE, ArrayShape
from ted_array_driver.core.readonly import ReadOnly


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
    status: CodeArray
    hold_steps: CountArray
    bridged_temp_c: FloatArray | None = None


def initial_state(shape: ArrayShape = DEFAULT_SHAPE) -> EstimatorState:
    """Return the state before the first sample: every segment INVALID, no history."""
    return EstimatorState(
        temp_c=shape.full(math.nan), last_seebeck_v=shape.full(math.nan),
        last_joule_a2=shape.full(math.nan), last_peltier_w=shape.full(math.nan),
        last_heat_exchanger_c=math.nan,
        status=np.full(shape.shape, SegmentStatus.INVALID, dtype=np.uint8),
        hold_steps=np.zeros(shape.shape, dtype=np.int64),
        bridged_temp_c=shape.full(math.nan))


class EstimatorOutput(NamedTuple):
    """Read-only views of a :class:`DynamicEstimator`'s buffers, overwritten by each step.

    Attributes:
        temp_c: estimate, degC, shape (axes, segments); NaN where INVALID.
        status: :class:`SegmentStatus` codes, uint8, shape (axes, segments).
        hold_steps: consecutive unusable samples (the hold age in samples; 0 when OK), int64.

    Copy them to keep a step's values.

    """

    temp_c: FloatArray
    status: CodeArray
    hold_steps: CountArray


class DynamicEstimator:
    """The eq. 23 estimator of the whole array, in preallocated buffers (the driver's hot path).

    Implements the rules of the module docstring (``test/arx_oracle.py`` restates them
    plainly; a test holds the two equal) with in-place numpy operations and no allocation: a
    fast path when every segment is OK and every sample usable, a masked path otherwise (a
    dead segment is a lasting fault, so that path is a steady state too, not a rarity).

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
        self._no_fraction = np.full(self._shape, math.nan)
        self._no_fraction.setflags(write=False)
        self._output = EstimatorOutput(*views)

    params = ReadOnly[EstimatorParams]('_params', 'The model in use.')
    output = ReadOnly[EstimatorOutput](
        '_output', 'Views of the latest estimate, status and hold ages.')

    @property
    def face_c(self) -> FloatArray:
        """The estimate read as the TED's top face (the thermal estimator's first stage)."""
        return self._output.temp_c

    @property
    def seebeck_v(self) -> FloatArray:
        """V_S as the last step used it (the last usable one through a gap), V; do not write.

        NaN before a segment's first usable V_S. The buffer alternates between steps: read it
        after each.
        """
        row: FloatArray = self._rows[self._latest][self._V]
        return row

    def set_alloy(self, old_c: tuple[float, ...], new_c: tuple[float, ...]) -> None:
        """Nothing to do: eq. 23 has no transformation temperatures (see ThermalEstimator)."""

    @property
    def fraction(self) -> FloatArray:
        """NaN everywhere: eq. 23 has no wire state (the thermal estimator has a fraction)."""
        return self._no_fraction

    @property
    def sigma_c(self) -> FloatArray:
        """NaN everywhere: no uncertainty is modelled for eq. 23 alone (the thermal one's)."""
        return self._no_fraction

    def state(self) -> EstimatorState:
        """Return a copy of the state, for inspection or :meth:`set_state`."""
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
        """Do the rules of the module docstring in place on this step's stacked inputs.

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
        seebeck_v: V_S as each step used it (the last usable one through a gap), V.

    """

    temp_c: FloatArray
    status: CodeArray
    seebeck_v: FloatArray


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
    used_v = np.empty(expected)
    for t in range(n):
        out = estimator.step(float(hx[t]), joule[t], seebeck[t],
                             None if mask is None else mask[t], peltier_w=peltier[t])
        temp_c[t] = out.temp_c
        status[t] = out.status
        used_v[t] = estimator.seebeck_v
    return SimulationResult(temp_c, status, used_v)
