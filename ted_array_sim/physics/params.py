"""Physical parameters of the simulated TED array, and their seeded per-segment spread.

:class:`PlantParams` holds the nominal values of one segment (TED, SMA wire, contacts) and
of the shared heat exchanger; :func:`draw_segment_params` turns them into per-segment arrays
of shape (axes, segments_per_axis) with a reproducible manufacturing spread.

Where the nominal values come from (seed, sec. 2-4, and the data sheets it cites):

- TED slab: rho 7180 kg/m3, c 179 J/kg K, k 1.67 W/m K, L 1.2 mm, 5 mm x 30 mm footprint
  (seed, sec. 3.2). k is the leg material's (Bi2Te3): a module's legs fill only part of its
  footprint, so it conducts through fill * k, fill 0.35 (real modules 0.3-0.4): K = fill k
  A / L = 0.073 W/K. Its capacity stays the seed's slab, 0.231 J/K (legs plus ceramics).
  The seed's Fourier time (0.5 L)^2 rho c / k = 0.28 s (eq. 9) is the legs' own; the
  module's gradient settles in that over fill, 0.79 s, still well under the ~3 s response.
  With the full footprint (K = 0.209 W/K) the module's figure of merit Z = alpha^2 / (R K)
  would be 8e-4 /K (ZT 0.25), too low for a Bi2Te3 module (2-2.5e-3 /K): active cooling
  would lose to its own Joule heat and never get below the passive temperature.
- Seebeck coefficient and resistance: alpha = 10.2 mV/K (1/alpha = 98.0 degC/V, the
  seed's b_ss), R_TED = 0.68 ohm: Z = 2.1e-3 /K, ZT = 0.63 at 300 K.
- Interface to the brass plate R_HE = 9.0 K/W (ceramic, paste): the seed's d_ss = R_HE
  R_TED (eq. 6) would be 6.1 degC/A^2, but the Peltier work alpha I dT reaches the plate
  too (and the foam leaks a little); fitted, eq. 5 lumps it into d_ss. With this R_HE the
  slowest mode of the slab (adiabatic top, convective bottom, lambda tan(lambda) = Bi =
  1 / (K R_HE) = 1.52, tau = L^2 rho c / (fill k lambda^2)) is 3.2 s, the seed's observed
  ~3 s; with the wire on top, 3.4 s.
- Drive: 2.2 V supply and 0.1 ohm of bridge. Cooling per unit duty at current I is
  about -(alpha I T - I^2 R / 2) / K + R_HE I^2 R, best at I = alpha T / (R (1 + 2 R_HE
  K)) = 1.9 A. The pulse is 2.8 A into a cold TED, 2.8..2.1 A cooling steadily at duty
  -0.05..-0.9, 2.1..1.9 A holding 90..110 degC (the back-EMF alpha dT opposes the drive),
  at most 3.8 A reversing from 110 degC: well inside the 7.5 A trip. At 3 V (3.3-3.7 A)
  the Joule heat would eat most of the cooling: duty -0.5 would hold 19 degC, not 10.
- Fitted to the simulator's steady states (spread 0, the duties of test_plant.py: heating
  0.1..0.55, wire ~40..100 degC, and cooling -0.1..-0.6, wire ~8..19 degC), eq. 5 returns
  b_ss ~97.5 degC/V and d_ss ~7.3 degC/A^2, R^2 0.999 (the split depends a little on the
  mix). Heating states alone cannot separate them: at a fixed supply P and V_S both grow
  with the duty, nearly collinear. Holding 90 degC takes duty 0.44 (T_C 21 degC), the 0.9
  clamp reaches ~135 degC (V_S 0.93 V, near the boards' 0.95 V heating cutoff); every
  cooling duty up to the clamp holds the wire below the passive temperature, duty -0.4 at
  ~11 degC, and takes it from 85 to 39 degC in 1.7 s instead of 3.8 s (test_plant.py).
- Wire contact 0.3 W/K: the wire, pressed by the foam into thermal paste along the 30 mm
  (about 10 W/m K per metre of wire), lags the TED surface by C_wire / G = 27 ms; the
  seed's reference thermocouple sat the same way.
- SMA: 0.25 mm NiTi over 30 mm (9.5 mg, 8 mJ/K), latent heat 24 J/g, transformation
  temperatures of a 70 degC Flexinol-like alloy, 4 % recoverable strain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.checks import (
    bounded,
    nonnegative,
    positive,
    require_declared_bounds,
)
from ted_array_driver.core.errors import ConfigError
from ted_array_driver.core.geometry import DEFAULT_SHAPE, ArrayShape

FloatArray = npt.NDArray[np.float64]

#: The spread at which PlantParams.transformation_spread_c applies; it scales linearly.
REFERENCE_SPREAD = 0.1


@dataclass(frozen=True)
class PlantParams:
    """Nominal physical parameters of one segment and of the heat exchanger.

    TED (thermoelectric device, one per segment), resolved through its thickness:

    ted_density_kg_per_m3, ted_specific_heat_j_per_kg_k, ted_conductivity_w_per_m_k:
        bulk material data of the slab (seed, sec. 3.2).
    ted_thickness_m, ted_width_m, ted_length_m: slab geometry; the wire lies along the length.
    ted_fill_factor: share of the footprint the thermoelectric legs fill (0..1]. The slab
        conducts through the legs only, with fill * k (the ceramics in series are thin and
        good conductors), while its heat capacity is the whole slab's, legs plus ceramics.
    ted_face_capacity_share: the share of the slab's heat capacity held at its two junction
        faces, half on each (the ceramic plates), the rest spread through the thickness with
        the legs, in [0, 0.95] (the legs keep some: every node needs a capacity). 0 (the
        default) spreads all of it evenly, the seed's slab; a real module's alumina plates
        hold most of it (docs/physical_parameters.md).
    ted_nodes: finite-volume nodes through the thickness (>= 5), the end nodes on the two
        junction faces.
    seebeck_v_per_k: lumped Seebeck coefficient alpha of the module, V/K.
    ted_resistance_ohm: lumped electrical resistance of the module, ohm.
    interface_resistance_k_per_w: R_HE, TED bottom to brass plate (ceramic, paste), K/W.

    Drive (H-bridge, seed Fig. 2):

    supply_v: bridge supply; a pulse applies +-supply_v to TED plus bridge resistance.
    bridge_resistance_ohm: switches plus current-sense resistor in series with the TED.

    SMA wire segment on top of the TED:

    wire_diameter_m, wire_density_kg_per_m3, wire_specific_heat_j_per_kg_k: NiTi wire.
    wire_conductivity_martensite_w_per_m_k, wire_conductivity_austenite_w_per_m_k: for the
        conduction along the wire across the gap to the neighbouring segments.
    gap_m: free wire between two TEDs of an axis.
    contact_conductance_w_per_k: wire to TED top face (paste, foam pressure); sets the
        wire's lag behind the TED surface, C_wire / G = 0.1 s.
    foam_conductance_w_per_k: wire through the polystyrene foam to ambient.
    latent_heat_j_per_kg: transformation enthalpy, absorbed on M->A, released on A->M.
    mf_c, ms_c, as_c, af_c: martensite finish/start and austenite start/finish, degC.
    recoverable_strain: tendon strain of a fully austenitic segment.

    Heat exchanger (one brass plate, water cooled):

    plate_capacity_j_per_k: brass plate and manifold.
    plate_to_water_k_per_w: convection to the coolant.
    water_temp_c, ambient_temp_c: initial coolant and room temperatures (both can be changed
        at run time on the Plant).

    Spread:

    transformation_spread_c: bound of the per-segment shift of each transformation
        temperature at a spread of REFERENCE_SPREAD (scaled linearly with the spread).

    Each field declares its bounds with its default (``positive``, ``nonnegative``,
    ``bounded``: core/checks.py); the temperatures may have any finite value, ted_nodes is
    an integer >= 5, and Mf < Ms < As < Af.
    """

    ted_density_kg_per_m3: float = positive(7180.0)
    ted_specific_heat_j_per_kg_k: float = positive(179.0)
    ted_conductivity_w_per_m_k: float = positive(1.67)
    ted_thickness_m: float = positive(1.2e-3)
    ted_width_m: float = positive(5.0e-3)
    ted_length_m: float = positive(30.0e-3)
    ted_fill_factor: float = bounded(0.35, 0.0, 1.0, low_open=True)
    ted_face_capacity_share: float = bounded(0.0, 0.0, 0.95)
    ted_nodes: int = 7
    seebeck_v_per_k: float = positive(0.0102)
    ted_resistance_ohm: float = positive(0.68)
    interface_resistance_k_per_w: float = positive(9.0)

    supply_v: float = nonnegative(2.2)
    bridge_resistance_ohm: float = nonnegative(0.1)

    wire_diameter_m: float = positive(0.25e-3)
    wire_density_kg_per_m3: float = positive(6450.0)
    wire_specific_heat_j_per_kg_k: float = positive(837.0)
    wire_conductivity_martensite_w_per_m_k: float = nonnegative(8.6)
    wire_conductivity_austenite_w_per_m_k: float = nonnegative(18.0)
    gap_m: float = positive(3.0e-3)
    contact_conductance_w_per_k: float = nonnegative(0.3)
    foam_conductance_w_per_k: float = nonnegative(0.002)
    latent_heat_j_per_kg: float = nonnegative(24.0e3)
    mf_c: float = 42.0
    ms_c: float = 52.0
    as_c: float = 68.0
    af_c: float = 78.0
    recoverable_strain: float = nonnegative(0.04)

    plate_capacity_j_per_k: float = positive(800.0)
    plate_to_water_k_per_w: float = positive(0.03)
    water_temp_c: float = 21.0
    ambient_temp_c: float = 25.0

    transformation_spread_c: float = nonnegative(2.0)

    def __post_init__(self) -> None:
        require_declared_bounds(self, label='PlantParams.')
        if not isinstance(self.ted_nodes, int) or self.ted_nodes < 5:
            raise ConfigError(f'PlantParams.ted_nodes must be an integer >= 5, '
                              f'got {self.ted_nodes!r}')
        _check_transformation(self.mf_c, self.ms_c, self.as_c, self.af_c)

    @property
    def ted_area_m2(self) -> float:
        """Footprint of one TED, m^2."""
        return self.ted_width_m * self.ted_length_m

    @property
    def ted_capacity_j_per_k(self) -> float:
        """Heat capacity of the TED slab, J/K (0.231 J/K nominal)."""
        return (self.ted_density_kg_per_m3 * self.ted_specific_heat_j_per_kg_k
                * self.ted_area_m2 * self.ted_thickness_m)

    @property
    def ted_conductance_w_per_k(self) -> float:
        """Through-thickness thermal conductance K = fill k A / L of the module, W/K (0.073)."""
        return (self.ted_fill_factor * self.ted_conductivity_w_per_m_k * self.ted_area_m2
                / self.ted_thickness_m)

    @property
    def fourier_time_s(self) -> float:
        """The seed's settling time of the gradient, (0.5 L)^2 rho c / k, s (eq. 9).

        With the legs' bulk k, as the seed computes it (0.28 s); the module's own gradient,
        conducting through fill * k, settles in this over ted_fill_factor (0.79 s).
        """
        return ((0.5 * self.ted_thickness_m) ** 2 * self.ted_density_kg_per_m3
                * self.ted_specific_heat_j_per_kg_k / self.ted_conductivity_w_per_m_k)

    @property
    def wire_cross_section_m2(self) -> float:
        """Cross section of the SMA wire, m^2."""
        return math.pi * (0.5 * self.wire_diameter_m) ** 2

    @property
    def wire_mass_kg(self) -> float:
        """Mass of the wire over one TED length, kg (9.5 mg nominal)."""
        return self.wire_density_kg_per_m3 * self.wire_cross_section_m2 * self.ted_length_m

    @property
    def wire_capacity_j_per_k(self) -> float:
        """Sensible heat capacity of one wire segment, J/K (8 mJ/K nominal)."""
        return self.wire_mass_kg * self.wire_specific_heat_j_per_kg_k

    @property
    def latent_temp_k(self) -> float:
        """Latent heat over sensible capacity of the wire, L / c_p, K (28.7 K nominal).

        The temperature by which a full transformation would change an insulated wire.
        """
        return self.latent_heat_j_per_kg / self.wire_specific_heat_j_per_kg_k

    @property
    def segment_stroke_m(self) -> float:
        """Tendon displacement of one fully austenitic segment, m (1.2 mm nominal)."""
        return self.recoverable_strain * self.ted_length_m


def default_plant_params() -> PlantParams:
    """Return the nominal parameters (see the module docstring for their sources)."""
    return PlantParams()


@dataclass(frozen=True)
class SegmentParams:
    """Per-segment parameters after the manufacturing spread, arrays (axes, segs).

    seebeck_v_per_k: alpha, V/K. ted_resistance_ohm: R_TED, ohm.
    interface_resistance_k_per_w: R_HE, K/W. contact_conductance_w_per_k: wire to TED, W/K.
    wire_mass_kg: wire over the TED, kg. ted_capacity_j_per_k: slab capacity, J/K.
    ted_conductance_w_per_k: module through-conductance fill k A / L, W/K.
    mf_c, ms_c, as_c, af_c: transformation temperatures, degC.
    """

    seebeck_v_per_k: FloatArray
    ted_resistance_ohm: FloatArray
    interface_resistance_k_per_w: FloatArray
    contact_conductance_w_per_k: FloatArray
    wire_mass_kg: FloatArray
    ted_capacity_j_per_k: FloatArray
    ted_conductance_w_per_k: FloatArray
    mf_c: FloatArray
    ms_c: FloatArray
    as_c: FloatArray
    af_c: FloatArray


#: The parameters that get a relative spread, in the order they are drawn (keep it: the
#: order makes a seed reproduce the same array across versions).
_RELATIVE = ('seebeck_v_per_k', 'ted_resistance_ohm', 'interface_resistance_k_per_w',
             'contact_conductance_w_per_k', 'wire_mass_kg', 'ted_capacity_j_per_k',
             'ted_conductance_w_per_k')
_TRANSFORMATION = ('mf_c', 'ms_c', 'as_c', 'af_c')


def draw_segment_params(params: PlantParams, shape: ArrayShape = DEFAULT_SHAPE,
                        seed: int = 0, spread: float = 0.1) -> SegmentParams:
    """Draw the per-segment parameters, reproducibly for a given seed.

    Every relative parameter is multiplied by an independent factor 1 + e, e normal with
    sigma = spread / 2 clipped to +-spread; each transformation temperature is shifted by
    a normal offset with sigma = b / 2 clipped to +-b, b = transformation_spread_c * spread
    / REFERENCE_SPREAD. spread = 0 gives the nominal values everywhere. The returned arrays
    are read-only.
    """
    if not math.isfinite(spread) or not 0.0 <= spread < 0.5:
        raise ConfigError(f'spread must be in [0, 0.5), got {spread}')
    rng = np.random.default_rng(seed)
    nominal = {
        'seebeck_v_per_k': params.seebeck_v_per_k,
        'ted_resistance_ohm': params.ted_resistance_ohm,
        'interface_resistance_k_per_w': params.interface_resistance_k_per_w,
        'contact_conductance_w_per_k': params.contact_conductance_w_per_k,
        'wire_mass_kg': params.wire_mass_kg,
        'ted_capacity_j_per_k': params.ted_capacity_j_per_k,
        'ted_conductance_w_per_k': params.ted_conductance_w_per_k,
        'mf_c': params.mf_c, 'ms_c': params.ms_c, 'as_c': params.as_c, 'af_c': params.af_c,
    }
    arrays: dict[str, FloatArray] = {}
    for name in _RELATIVE:
        factor = 1.0 + np.clip(rng.normal(0.0, 0.5 * spread, shape.shape), -spread, spread)
        arrays[name] = nominal[name] * factor
    bound_c = params.transformation_spread_c * spread / REFERENCE_SPREAD
    for name in _TRANSFORMATION:
        shift_c = np.clip(rng.normal(0.0, 0.5 * bound_c, shape.shape), -bound_c, bound_c)
        arrays[name] = nominal[name] + shift_c
    _check_transformation(arrays['mf_c'], arrays['ms_c'], arrays['as_c'], arrays['af_c'])
    for array in arrays.values():
        array.setflags(write=False)
    return SegmentParams(**arrays)


def _check_transformation(mf_c: npt.ArrayLike, ms_c: npt.ArrayLike, as_c: npt.ArrayLike,
                          af_c: npt.ArrayLike) -> None:
    # The hysteresis update needs both branches to rise and the heating branch to lie at
    # or right of the cooling branch at every fraction (mf <= as, ms <= af).
    mf, ms, as_, af = (np.asarray(t, dtype=np.float64) for t in (mf_c, ms_c, as_c, af_c))
    if not (np.all(mf < ms) and np.all(as_ < af) and np.all(mf <= as_) and np.all(ms <= af)):
        raise ConfigError(
            'transformation temperatures need mf < ms, as < af, mf <= as and ms <= af '
            f'(after the spread); got mf {mf.min():g}..{mf.max():g}, ms {ms.min():g}..'
            f'{ms.max():g}, as {as_.min():g}..{as_.max():g}, af {af.min():g}..{af.max():g}')
