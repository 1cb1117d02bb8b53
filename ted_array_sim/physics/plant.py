"""Transient physics of the TED array: thermoelectric devices, SMA wires, heat exchanger.

What the twelve boards' ADCs and the thermocouple would see, for development and tests of
the driver. Deliberately *not* the estimator's model (seed, eq. 16-23): the TED is resolved
through its thickness, the Peltier heat depends on the absolute junction temperature, the
wire lags the TED surface and absorbs latent heat, and the plate warms with the load.

Per segment (vectorised over the batch of segments, row-major flat index
``axis * segments_per_axis + segment``):

- TED slab: ``ted_nodes`` finite-volume nodes through the thickness, node 0 on the bottom
  junction face (heat exchanger side), the last on the top junction face (under the wire);
  the face nodes carry half cells, so the faces *are* the junctions and the nodal steady
  state is exact for the quadratic profile of uniform Joule heating. Conduction between
  nodes through the legs only (fill * k, the module's K; the capacity is the whole
  slab's, legs plus ceramics, spread evenly, or with ``ted_face_capacity_share`` of it in
  the ceramic plates on the two faces), Joule heat I^2 R spread uniformly through the
  legs, Peltier heat alpha I T (T in kelvin) released at the top face and absorbed at the
  bottom one (positive current heats the SMA side); electrical input I^2 R + alpha I dT.
- Bottom face to the brass plate through R_HE; top face to the wire through the contact
  conductance; wire through the foam to ambient; wire to its neighbours on the same axis
  through the free wire in the gaps (conductivity between martensite and austenite).
- SMA wire: one node with sensible capacity, latent heat, and a hysteretic austenite
  fraction (see :func:`update_austenite_fraction`).
- Heat exchanger: one plate node, warmed by all TED bottoms, cooled by the water.

Numerics, one 5 ms PWM period per :meth:`Plant.step`: the pulse (``|duty| * 5 ms``) comes
first, the undriven rest follows and the Seebeck voltage is sampled at its end. The linear
conduction network of each segment is solved exactly in its modal coordinates (the network
is symmetric in the capacity metric, so it diagonalises with real negative eigenvalues),
with the plate and ambient temperatures and the wire-to-wire heat held over the period and
the electrical heat sources held over the pulse: exact for any pulse width, and so are the
heat flows into the plate and the foam integrated over the period. The nonlinear parts are
explicit: current and Peltier heat use the junction temperatures at the start of the
period (at full drive the top face moves ~2 K in the first one; against ten 0.5 ms
sub-steps the wire agrees within 0.25 K in transients, 0.1 K steady), latent heat and
hysteresis are an exact enthalpy update of the wire after the linear step, and the plate
is advanced exactly for the period's mean heat: electrical energy in = heat to water +
heat to ambient + stored energy, to rounding.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.geometry import DEFAULT_SHAPE, ArrayShape
from ted_array_driver.core.readonly import ReadOnly
from ted_array_sim.physics.params import (
    PlantParams,
    SegmentParams,
    default_plant_params,
    draw_segment_params,
)

__all__ = [
    'KELVIN_OFFSET',
    'Plant',
    'PlantParams',
    'PlantTrace',
    'PwmPeriod',
    'SegmentParams',
    'default_plant_params',
    'draw_segment_params',
    'update_austenite_fraction',
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: degC to kelvin, for the Peltier heat alpha * I * T.
KELVIN_OFFSET = 273.15

# Columns of the per-segment input matrix B: held over the period (plate, ambient,
# wire-to-wire heat) and held over the pulse (Joule, Peltier top, Peltier bottom).
_IN_PLATE, _IN_AMBIENT, _IN_NEIGHBOURS, _IN_JOULE, _IN_PELTIER_TOP, _IN_PELTIER_BOTTOM = range(6)
_PASSIVE_INPUTS = 3
_PULSE_INPUTS = 3


class PwmPeriod(NamedTuple):
    """What a board's ADCs can see during the PWM period just simulated, arrays (axes, segs).

    current_a: signed current amplitude during the pulse, A (0 where not driven or open).
    seebeck_v: open-circuit voltage alpha * (T_top - T_bottom) at the sampling instant, the
        end of the undriven part of the period, V. At |duty| = 1 there is no undriven
        part and this is the EMF at the end of the period all the same. For an
        open-circuit (disconnected) TED it is still the device's own EMF: what the board
        reads instead is the firmware's business.
    drive_v: voltage across the TED terminals during the pulse, V: I R_TED + alpha dT
        (= supply - I R_bridge); the full supply for an open TED; 0 where not driven.
    """

    current_a: FloatArray
    seebeck_v: FloatArray
    drive_v: FloatArray


class PlantTrace(NamedTuple):
    """A recorded run, one row per PWM period (state at the end of the period).

    time_s: (n,). heat_exchanger_c: (n,) true plate temperature. displacement_m:
    (n, axes). All others (n, axes, segs): sma_temp_c, ted_top_c, ted_bottom_c (degC),
    austenite_fraction, and the :class:`PwmPeriod` fields current_a, seebeck_v, drive_v.
    """

    time_s: FloatArray
    sma_temp_c: FloatArray
    ted_top_c: FloatArray
    ted_bottom_c: FloatArray
    austenite_fraction: FloatArray
    heat_exchanger_c: FloatArray
    displacement_m: FloatArray
    current_a: FloatArray
    seebeck_v: FloatArray
    drive_v: FloatArray


def update_austenite_fraction(
        sensible_temp_c: npt.ArrayLike, fraction: npt.ArrayLike, latent_temp_k: npt.ArrayLike,
        mf_c: npt.ArrayLike, ms_c: npt.ArrayLike, as_c: npt.ArrayLike,
        af_c: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Transform the wire after a sensible-heat update; return (temp_c, fraction).

    Hysteresis model: linear major branches, heating xi = (T - As) / (Af - As), cooling
    xi = (T - Mf) / (Ms - Mf), both clipped to [0, 1]; the fraction stays between them
    (rate independent): it rises only on the heating branch, falls only on the cooling
    branch, and inside the loop it stays put. So on heating xi can only increase, on
    cooling only decrease; cooling from austenite, xi stays 1 down to Ms; any minor loop
    inside the major loop is flat and returns to where it left the branch (no ratcheting
    under a controller's temperature ripple).

    Latent heat: ``sensible_temp_c`` is the wire temperature the heat flows of the step
    would give without transformation; the update conserves the wire's enthalpy
    T + (L / c_p) xi exactly, so heating through As..Af shows the latent plateau.
    ``latent_temp_k`` = L / c_p (K), 0 for no latent heat. Arrays broadcast; fraction in
    [0, 1], and the caller's (T, xi) state must lie inside the loop (it stays inside).
    """
    temp = np.asarray(sensible_temp_c, dtype=np.float64)
    xi = np.asarray(fraction, dtype=np.float64)
    latent = np.asarray(latent_temp_k, dtype=np.float64)
    mf, ms, as_, af = (np.asarray(t, dtype=np.float64) for t in (mf_c, ms_c, as_c, af_c))
    return _transform(temp, xi, latent, as_, 1.0 / (af - as_ + latent),
                      mf, 1.0 / (ms - mf + latent))


def _transform(temp: FloatArray, xi: FloatArray, latent: FloatArray | float,
               as_c: FloatArray,
               heating_slope: FloatArray, mf_c: FloatArray,
               cooling_slope: FloatArray) -> tuple[FloatArray, FloatArray]:
    # On a branch T = As + xi (Af - As) with T + latent xi = h (the enthalpy as a
    # temperature) gives xi = (h - As) / (Af - As + latent): the branch in terms of h.
    # The heating branch lies right of the cooling one at every xi (mf <= as, ms <= af),
    # so clamping xi between them picks the active branch without a direction test.
    enthalpy = temp + latent * xi
    heating = np.minimum((enthalpy - as_c) * heating_slope, 1.0)
    cooling = np.maximum((enthalpy - mf_c) * cooling_slope, 0.0)
    new = np.minimum(np.maximum(xi, heating), cooling)
    return enthalpy - latent * new, new


class _Network(NamedTuple):
    laplacian: FloatArray  # (S, nd, nd) symmetric conductance matrix incl. boundaries, W/K
    inputs: FloatArray     # (S, nd, 6) heat into each node per unit input, columns _IN_*
    capacity: FloatArray   # (S, nd) node heat capacities, J/K (TED nodes, then the wire)


def _network(params: PlantParams, seg: SegmentParams) -> _Network:
    """Build the linear conduction network of every segment, flattened over segments.

    Nodes: TED 0..n-1 (bottom to top face), then the wire (n). The network is
    C dx/dt = L x + Bw u, L symmetric (conduction), u the _IN_* inputs.
    """
    n = params.ted_nodes
    nd = n + 1
    wire = n
    c_ted = seg.ted_capacity_j_per_k.ravel()
    size = c_ted.size
    capacity = np.empty((size, nd))
    capacity[:, :n] = c_ted[:, None] / (n - 1)
    capacity[:, [0, n - 1]] *= 0.5                  # half cells on the junction faces
    # Joule heat per volume is uniform in the legs: each node gets its share of the legs.
    legs = capacity[:, :n] / c_ted[:, None]
    plates = params.ted_face_capacity_share
    if plates:                                      # the plates' share half on each face
        capacity[:, :n] *= 1.0 - plates
        capacity[:, [0, n - 1]] += 0.5 * plates * c_ted[:, None]
    capacity[:, wire] = seg.wire_mass_kg.ravel() * params.wire_specific_heat_j_per_kg_k
    g_link = seg.ted_conductance_w_per_k.ravel() * (n - 1)
    g_plate = 1.0 / seg.interface_resistance_k_per_w.ravel()
    g_contact = seg.contact_conductance_w_per_k.ravel()

    conductance = np.zeros((size, nd, nd))
    i = np.arange(n - 1)
    conductance[:, i, i + 1] = g_link[:, None]
    conductance[:, i + 1, i] = g_link[:, None]
    conductance[:, n - 1, wire] = g_contact
    conductance[:, wire, n - 1] = g_contact
    to_boundary = np.zeros((size, nd))
    to_boundary[:, 0] = g_plate
    to_boundary[:, wire] = params.foam_conductance_w_per_k
    diagonal = np.arange(nd)
    laplacian = conductance.copy()
    laplacian[:, diagonal, diagonal] -= conductance.sum(axis=-1) + to_boundary

    inputs = np.zeros((size, nd, _PASSIVE_INPUTS + _PULSE_INPUTS))
    inputs[:, 0, _IN_PLATE] = g_plate
    inputs[:, wire, _IN_AMBIENT] = params.foam_conductance_w_per_k
    inputs[:, wire, _IN_NEIGHBOURS] = 1.0
    inputs[:, :n, _IN_JOULE] = legs
    inputs[:, n - 1, _IN_PELTIER_TOP] = 1.0
    inputs[:, 0, _IN_PELTIER_BOTTOM] = -1.0
    return _Network(laplacian, inputs, capacity)


class Plant:
    """The physics of the whole array, advanced one PWM period at a time.

    ``params``: nominal parameters (default :func:`default_plant_params`); ``shape``: the
    array; ``seed`` and ``spread``: the per-segment manufacturing spread (see
    :func:`draw_segment_params`); ``initial_temp_c``: start every body (TEDs, wires, plate)
    at this temperature; by default the plant starts in its undriven equilibrium with the
    water and the room (the plate a few hundredths of a kelvin above the water). The wires
    start martensitic (or, started above As, on the heating branch).

    Read-only state arrays have the shape (axes, segs) and are copies.
    """

    PWM_PERIOD_S = 0.005

    def __init__(self, params: PlantParams | None = None, shape: ArrayShape = DEFAULT_SHAPE,
                 seed: int = 0, spread: float = 0.1,
                 initial_temp_c: float | None = None) -> None:
        self._params = default_plant_params() if params is None else params
        p = self._params
        self._shape = shape
        self._seg = draw_segment_params(p, shape, seed, spread)
        seg = self._seg
        size = shape.size
        n = p.ted_nodes
        self._n = n
        self._nd = n + 1
        self._wire = n
        self._top = n - 1

        net = _network(p, seg)
        self._capacity = net.capacity
        self._modal(net)

        self._alpha = seg.seebeck_v_per_k.ravel().copy()
        self._resistance = seg.ted_resistance_ohm.ravel().copy()
        self._inv_total_resistance = 1.0 / (self._resistance + p.bridge_resistance_ohm)
        self._latent_k = p.latent_temp_k
        self._as_c = seg.as_c.ravel().copy()
        self._mf_c = seg.mf_c.ravel().copy()
        self._heating_slope = 1.0 / (seg.af_c.ravel() - self._as_c + self._latent_k)
        self._cooling_slope = 1.0 / (seg.ms_c.ravel() - self._mf_c + self._latent_k)
        self._latent_j_per_unit = seg.wire_mass_kg.ravel() * p.latent_heat_j_per_kg
        self._stroke_m = p.segment_stroke_m
        # Free wire across a gap: conductance k A / gap, k between the phases by the mean
        # austenite fraction of the two segments; no link across the end of an axis.
        link = p.wire_cross_section_m2 / p.gap_m
        same_axis = (np.arange(1, size) % shape.segments_per_axis != 0).astype(np.float64)
        self._link_martensite = p.wire_conductivity_martensite_w_per_m_k * link * same_axis
        self._link_delta = 0.5 * (p.wire_conductivity_austenite_w_per_m_k
                                  - p.wire_conductivity_martensite_w_per_m_k) * link * same_axis
        self._plate_decay = math.exp(
            -self.PWM_PERIOD_S / (p.plate_capacity_j_per_k * p.plate_to_water_k_per_w))

        self._water_c = p.water_temp_c
        self._ambient_c = p.ambient_temp_c
        if initial_temp_c is None:
            x, self._plate_c = self._equilibrium(net)
        else:
            if not math.isfinite(initial_temp_c):
                raise ValueError(f'initial_temp_c must be finite, got {initial_temp_c}')
            x = np.full((size, self._nd), float(initial_temp_c))
            self._plate_c = float(initial_temp_c)
        self._y = np.ascontiguousarray(np.einsum('smn,sn->ms', self._to_modal, x))
        self._rows = np.ascontiguousarray(x[:, [self._top, 0, self._wire]].T)
        wire_c = x[:, self._wire]
        self._xi = np.clip((wire_c - self._as_c) / (seg.af_c.ravel() - self._as_c), 0.0, 1.0)

        self._x0 = x
        self._xi0 = self._xi.copy()
        self._plate0_c = self._plate_c
        self._time_s = 0.0
        self._electrical_j = 0.0
        self._to_water_j = 0.0
        self._to_ambient_j = 0.0
        self._neighbour_w = np.zeros(size)
        self._sources = np.empty((_PULSE_INPUTS, size))

    # -- construction ---------------------------------------------------------------------

    def _modal(self, net: _Network) -> None:
        """Diagonalise every segment's network and precompute the exact period map.

        C dx/dt = L x + Bw u with L symmetric: C^-1/2 L C^-1/2 = Q diag(lam) Q^T, modal
        coordinates y = Q^T C^1/2 x decouple into dy/dt = lam y + Q^T C^-1/2 Bw u. With
        the inputs held, each mode has a closed-form solution (used by step()): exact for
        any pulse width, and so are the heat flows through the plate and foam integrated
        over the period. Modal arrays are stored (modes, S), segments last, so per-segment
        values broadcast against them.
        """
        root = np.sqrt(net.capacity)
        sym = net.laplacian / (root[:, :, None] * root[:, None, :])
        lam, q = np.linalg.eigh(sym)                     # lam < 0: every node sees the plate
        period = self.PWM_PERIOD_S
        self._lam = np.ascontiguousarray(lam.T)
        self._inv_lam = 1.0 / self._lam
        self._lam_period = self._lam * period
        self._decay = np.exp(self._lam_period)           # e^(lam T)
        self._decay_m1 = np.expm1(self._lam_period)      # e^(lam T) - 1
        phi1 = self._decay_m1 * self._inv_lam            # int_0^T e^(lam s) ds
        phi2 = (phi1 - period) * self._inv_lam           # int_0^T int_0^s e^(lam r) dr ds
        self._phi1 = phi1
        to_physical = q / root[:, :, None]               # x = V y, (S, nd, modes)
        self._to_physical = to_physical
        to_modal = np.swapaxes(q, 1, 2) * root[:, None, :]           # (S, modes, nd)
        self._to_modal = to_modal
        modal_in = np.swapaxes(q, 1, 2) @ (net.inputs / root[:, :, None])   # (S, modes, 6)
        modal_in = np.ascontiguousarray(modal_in.transpose(2, 1, 0))       # (6, modes, S)
        self._in_plate = modal_in[_IN_PLATE]
        self._in_ambient = modal_in[_IN_AMBIENT]
        self._in_neighbours = modal_in[_IN_NEIGHBOURS]
        self._in_pulse = np.ascontiguousarray(modal_in[_IN_JOULE:_IN_PELTIER_BOTTOM + 1])
        # Rows of V for the junction faces and the wire: what step() needs in degC.
        rows = to_physical[:, [self._top, 0, self._wire], :]             # (S, 3, modes)
        self._rows_of_v = np.ascontiguousarray(np.transpose(rows, (1, 2, 0)))  # (3, m, S)
        self._wire_to_modal = np.ascontiguousarray(to_modal[:, :, self._wire].T)
        # Heat through the plate interface and the foam over a period, J, as weights on
        # the modal state, the passive input and the pulse integral; constant parts apart.
        g_plate = 1.0 / self._seg.interface_resistance_k_per_w.ravel()
        g_foam = self._params.foam_conductance_w_per_k
        flows = np.stack([g_plate[:, None] * to_physical[:, 0, :],
                          g_foam * to_physical[:, self._wire, :]]).transpose(0, 2, 1)
        self._flow_state = (flows * phi1).reshape(2, -1)
        self._flow_passive = (flows * phi2).reshape(2, -1)
        self._flow_pulse = np.ascontiguousarray(flows).reshape(2, -1)
        self._flow_boundary = np.array([g_plate.sum(), g_foam * g_plate.size]) * period

    def _equilibrium(self, net: _Network) -> tuple[FloatArray, float]:
        """Return the undriven steady state (nodes (S, nd), plate degC) with water and room.

        Each segment is a linear divider between plate and ambient: x = w_p T_p + w_a T_a.
        The plate balances the segments' heat against the water. Wire-to-wire conduction
        is left out: it carries only what the spread makes differ (microwatts), and
        relaxes the undriven plant by ~1e-4 K.
        """
        b = net.inputs[:, :, [_IN_PLATE, _IN_AMBIENT]]
        weights = -np.linalg.solve(net.laplacian, b)     # (S, nd, 2): d x / d (T_p, T_a)
        g_plate = 1.0 / self._seg.interface_resistance_k_per_w.ravel()
        # Heat into the plate: sum g (x_0 - T_p) = sum g ((w_p0 - 1) T_p + w_a0 T_a).
        g_water = 1.0 / self._params.plate_to_water_k_per_w
        plate_c = ((g_water * self._water_c + float(g_plate @ weights[:, 0, 1]) * self._ambient_c)
                   / (g_water - float(g_plate @ (weights[:, 0, 0] - 1.0))))
        x = weights[:, :, 0] * plate_c + weights[:, :, 1] * self._ambient_c
        return np.ascontiguousarray(x), plate_c

    # -- stepping -------------------------------------------------------------------------

    def step(self, duty: npt.ArrayLike,
             open_circuit: npt.ArrayLike | None = None) -> PwmPeriod:
        """Advance exactly one PWM period (5 ms) and return what the ADCs can see.

        ``duty``: (axes, segs) signed applied duty in [-1, 1]; positive heats the SMA side;
        the pulse lasts |duty| * 5 ms at the start of the period. ``open_circuit``:
        (axes, segs) bool, True where the TED is disconnected (no current). Raises
        ValueError on a wrong shape, a duty outside [-1, 1] or NaN.
        """
        d = np.asarray(duty, dtype=np.float64)
        if d.shape != self._shape.shape:
            raise ValueError(f'duty must have shape {self._shape.shape}, got {d.shape}')
        d = d.ravel()
        magnitude = np.abs(d)
        if not magnitude.max() <= 1.0:        # NaN fails the comparison too
            raise ValueError('duty must be finite and within [-1, 1]')
        top_c, bottom_c, wire_c = self._rows
        drive_v = self._params.supply_v * np.sign(d)
        connected = d != 0.0
        if open_circuit is not None:
            oc = np.asarray(open_circuit)
            if oc.shape != self._shape.shape or oc.dtype != np.bool_:
                raise ValueError(f'open_circuit must be a bool array of shape '
                                 f'{self._shape.shape}, got {oc.dtype} {oc.shape}')
            connected &= ~oc.ravel()
        # Back-EMF: the Seebeck voltage alpha dT (seed, eq. 2) opposes the drive.
        current_a = (drive_v - self._alpha * (top_c - bottom_c)) * self._inv_total_resistance
        current_a *= connected

        # Pulse heat sources, W, with the junction temperatures at the start of the period:
        # Joule in the legs, Peltier alpha I T released on top and absorbed at the bottom.
        sources = self._sources
        peltier = self._alpha * current_a
        np.multiply(current_a * current_a, self._resistance, out=sources[0])
        np.multiply(peltier, top_c + KELVIN_OFFSET, out=sources[1])
        np.multiply(peltier, bottom_c + KELVIN_OFFSET, out=sources[2])
        pulse = np.einsum('cms,cs->ms', self._in_pulse, sources)
        passive = self._in_neighbours * self._neighbour_heat_w(wire_c)
        passive += self._in_plate * self._plate_c + self._in_ambient * self._ambient_c

        # Each mode: the pulse acts over [0, t_on] and decays over the rest of the period:
        # gain = (e^(lam T) - e^(lam (T - t_on))) / lam; its integral is (gain - t_on)/lam.
        on_s = magnitude * self.PWM_PERIOD_S
        gain = (self._decay_m1 - np.expm1(self._lam_period - self._lam * on_s)) * self._inv_lam
        pulse_integral = (gain - on_s) * self._inv_lam
        pulse_integral *= pulse
        pulse *= gain
        y = self._y
        flows_j = (self._flow_state @ y.ravel() + self._flow_passive @ passive.ravel()
                   + self._flow_pulse @ pulse_integral.ravel())
        y *= self._decay
        y += self._phi1 * passive
        y += pulse
        rows = np.einsum('rms,ms->rs', self._rows_of_v, y)

        # Transformation and latent heat of the wire, then back into the modal state.
        wire_new, self._xi = _transform(rows[2], self._xi, self._latent_k, self._as_c,
                                        self._heating_slope, self._mf_c, self._cooling_slope)
        y += self._wire_to_modal * (wire_new - rows[2])
        rows[2] = wire_new
        self._rows = rows

        period = self.PWM_PERIOD_S
        boundary = self._flow_boundary
        to_plate_j = float(flows_j[0]) - float(boundary[0]) * self._plate_c
        self._to_ambient_j += float(flows_j[1]) - float(boundary[1]) * self._ambient_c
        self._advance_plate(to_plate_j)
        self._electrical_j += period * float(
            np.dot(magnitude, sources[0] + sources[1] - sources[2]))
        self._time_s += period

        shape = self._shape.shape
        seebeck_v = self._alpha * (rows[0] - rows[1])
        terminal_v = drive_v - current_a * self._params.bridge_resistance_ohm
        return PwmPeriod(current_a.reshape(shape), seebeck_v.reshape(shape),
                         terminal_v.reshape(shape))

    def _neighbour_heat_w(self, wire_c: FloatArray) -> FloatArray:
        """Return the heat into each wire from its neighbours on the axis, W (S,)."""
        q = self._neighbour_w
        # Flat links s -> s+1; the links across axis boundaries have zero conductance.
        g = self._link_martensite + self._link_delta * (self._xi[1:] + self._xi[:-1])
        flow = g * (wire_c[1:] - wire_c[:-1])            # from segment s+1 into s
        q[:-1] = flow
        q[-1] = 0.0
        q[1:] -= flow
        return q

    def _advance_plate(self, to_plate_j: float) -> None:
        # Exact for the period's mean heat input: first order towards water + R Q.
        p = self._params
        target_c = self._water_c + p.plate_to_water_k_per_w * to_plate_j / self.PWM_PERIOD_S
        plate_c = target_c + (self._plate_c - target_c) * self._plate_decay
        self._to_water_j += to_plate_j - p.plate_capacity_j_per_k * (plate_c - self._plate_c)
        self._plate_c = plate_c

    def run(self, duty_sequence: npt.ArrayLike,
            open_circuit: npt.ArrayLike | None = None) -> PlantTrace:
        """Step through ``duty_sequence`` (n, axes, segs) and record every period.

        ``open_circuit``: None, or a bool array (axes, segs) held over the run.
        """
        duties = np.asarray(duty_sequence, dtype=np.float64)
        if duties.ndim != 3 or duties.shape[1:] != self._shape.shape:
            raise ValueError(f'duty_sequence must have shape (n, {self._shape.axes}, '
                             f'{self._shape.segments_per_axis}), got {duties.shape}')
        n = duties.shape[0]
        shape = self._shape.shape
        sma, top, bottom, xi, current, seebeck, drive = (np.empty((n, *shape))
                                                         for _ in range(7))
        time_s = np.empty(n)
        plate_c = np.empty(n)
        displacement = np.empty((n, self._shape.axes))
        for i in range(n):
            period = self.step(duties[i], open_circuit)
            time_s[i] = self._time_s
            plate_c[i] = self._plate_c
            top[i] = self._rows[0].reshape(shape)
            bottom[i] = self._rows[1].reshape(shape)
            sma[i] = self._rows[2].reshape(shape)
            xi[i] = self._xi.reshape(shape)
            displacement[i] = self.displacement_m
            current[i] = period.current_a
            seebeck[i] = period.seebeck_v
            drive[i] = period.drive_v
        return PlantTrace(time_s, sma, top, bottom, xi, plate_c, displacement, current,
                          seebeck, drive)

    # -- disturbances ---------------------------------------------------------------------

    def set_water_temp_c(self, temp_c: float) -> None:
        """Set the coolant temperature from now on, degC."""
        if not math.isfinite(temp_c):
            raise ValueError(f'water temperature must be finite, got {temp_c}')
        self._water_c = float(temp_c)

    def set_ambient_temp_c(self, temp_c: float) -> None:
        """Set the room temperature above the foam from now on, degC."""
        if not math.isfinite(temp_c):
            raise ValueError(f'ambient temperature must be finite, got {temp_c}')
        self._ambient_c = float(temp_c)

    # -- state ----------------------------------------------------------------------------

    params = ReadOnly[PlantParams]('_params', 'The nominal parameters.')
    shape = ReadOnly[ArrayShape]('_shape', 'The array shape.')
    segment_params = ReadOnly[SegmentParams](
        '_seg', 'The per-segment parameters after the spread, read-only arrays (axes, segs).')
    time_s = ReadOnly[float]('_time_s', 'Simulated time since construction, s.')

    def _segment_array(self, flat: FloatArray) -> FloatArray:
        return np.array(flat.reshape(self._shape.shape), dtype=np.float64)

    def _nodes_c(self) -> FloatArray:
        """Return every node's temperature, degC (S, nd): TED bottom to top, then wire."""
        return np.asarray(np.einsum('snm,ms->sn', self._to_physical, self._y),
                          dtype=np.float64)

    @property
    def sma_temp_c(self) -> FloatArray:
        """Temperature of each wire segment, degC (axes, segs)."""
        return self._segment_array(self._rows[2])

    @property
    def ted_top_c(self) -> FloatArray:
        """Temperature of each TED's top junction face (under the wire), degC (axes, segs)."""
        return self._segment_array(self._rows[0])

    @property
    def ted_bottom_c(self) -> FloatArray:
        """Temperature of each TED's bottom junction face (plate side), degC (axes, segs)."""
        return self._segment_array(self._rows[1])

    @property
    def ted_profile_c(self) -> FloatArray:
        """Nodal temperatures through each TED, bottom to top, degC (axes, segs, nodes)."""
        return self._nodes_c()[:, :self._n].reshape(*self._shape.shape, self._n)

    @property
    def austenite_fraction(self) -> FloatArray:
        """Austenite fraction xi of each wire segment, 0..1 (axes, segs)."""
        return self._segment_array(self._xi)

    heat_exchanger_c = ReadOnly[float](
        '_plate_c', "True temperature of the brass plate (the thermocouple's point), degC.")
    water_c = ReadOnly[float]('_water_c', 'Coolant temperature, degC.')
    ambient_c = ReadOnly[float]('_ambient_c', 'Room temperature above the foam, degC.')

    @property
    def displacement_m(self) -> FloatArray:
        """Tendon displacement per axis, m (axes,): strain * segment length * sum of xi."""
        xi = self._xi.reshape(self._shape.shape)
        return np.asarray(self._stroke_m * xi.sum(axis=1), dtype=np.float64)

    electrical_energy_j = ReadOnly[float](
        '_electrical_j', 'Electrical energy delivered to the TED terminals since the start, J '
        "(the bridge and sense resistance's own dissipation is the board's, not counted).")
    heat_to_water_j = ReadOnly[float](
        '_to_water_j', 'Heat carried away by the coolant since the start, J.')
    heat_to_ambient_j = ReadOnly[float](
        '_to_ambient_j', 'Heat lost through the foam to the room since the start, J '
        '(negative: gained).')

    def stored_energy_j(self) -> float:
        """Return the sensible and latent heat stored relative to the start, J."""
        sensible = float(np.sum(self._capacity * (self._nodes_c() - self._x0)))
        latent = float(np.dot(self._latent_j_per_unit, self._xi - self._xi0))
        plate = self._params.plate_capacity_j_per_k * (self._plate_c - self._plate0_c)
        return sensible + latent + plate
