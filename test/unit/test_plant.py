"""The simulator's physics plant: thermoelectrics, energy, dynamics, SMA, seed models."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ted_array_driver.core.errors import ConfigError
from ted_array_driver.core.geometry import ArrayShape
from ted_array_sim.physics.plant import (
    KELVIN_OFFSET,
    Plant,
    PlantParams,
    default_plant_params,
    draw_segment_params,
    update_austenite_fraction,
)

ONE = ArrayShape(1, 1)
AXIS = ArrayShape(1, 8)
PERIOD_S = Plant.PWM_PERIOD_S
SEED_B_SS = 98.4      # degC/V, seed sec. 4
SEED_D_SS = 7.37      # degC/A^2, seed sec. 4


def steps(seconds: float) -> int:
    return int(round(seconds / PERIOD_S))


def hold(plant: Plant, duty: float | np.ndarray, seconds: float):
    duty = np.broadcast_to(np.asarray(duty, dtype=float), plant.shape.shape)
    period = None
    for _ in range(steps(seconds)):
        period = plant.step(duty)
    return period


# -- thermoelectric steady state -------------------------------------------------------------

@pytest.mark.parametrize('supply_v', [1.0, 3.0])
@pytest.mark.parametrize('duty', [1.0, -1.0])
def test_dc_steady_state_junction_heats_agree_with_the_thermoelectric_equations(
        supply_v: float, duty: float) -> None:
    # A known top boundary: the wire pressed hard onto the TED and losing to the room
    # through a thick foam leak, no latent heat; a light plate that settles at once. Then in
    # steady state the top junction's heat is what leaves to the room and the bottom
    # junction's heat is what the water carries away.
    params = dataclasses.replace(
        default_plant_params(), supply_v=supply_v, contact_conductance_w_per_k=10.0,
        foam_conductance_w_per_k=0.2, plate_capacity_j_per_k=1.0, latent_heat_j_per_kg=0.0)
    plant = Plant(params, shape=ONE, spread=0.0)
    hold(plant, duty, 20.0)                       # DC: the pulse fills the whole period
    ambient_j, water_j = plant.heat_to_ambient_j, plant.heat_to_water_j
    period = hold(plant, duty, 1.0)
    to_ambient_w = plant.heat_to_ambient_j - ambient_j
    to_water_w = plant.heat_to_water_j - water_j

    seg = plant.segment_params
    alpha, r_ohm = seg.seebeck_v_per_k[0, 0], seg.ted_resistance_ohm[0, 0]
    k_w_per_k = seg.ted_conductance_w_per_k[0, 0]
    current = abs(period.current_a[0, 0])
    top_k = plant.ted_top_c[0, 0] + KELVIN_OFFSET
    bottom_k = plant.ted_bottom_c[0, 0] + KELVIN_OFFSET
    hot_k, cold_k = (top_k, bottom_k) if duty > 0 else (bottom_k, top_k)
    # Heat released at the hot junction and absorbed at the cold junction, W.
    q_hot = alpha * current * hot_k + 0.5 * current**2 * r_ohm - k_w_per_k * (hot_k - cold_k)
    q_cold = alpha * current * cold_k - 0.5 * current**2 * r_ohm - k_w_per_k * (hot_k - cold_k)
    if duty > 0:     # top is the hot side: it heats the room; the bottom draws from the water
        measured_hot, measured_cold = to_ambient_w, -to_water_w
    else:            # top is the cold side: the room feeds it; the bottom heats the water
        measured_hot, measured_cold = to_water_w, -to_ambient_w
    np.testing.assert_allclose(measured_hot, q_hot, rtol=0.02, atol=1e-3)
    np.testing.assert_allclose(measured_cold, q_cold, rtol=0.02, atol=1e-3)
    # ... and the first law of the module: electrical power = Q_hot - Q_cold = I V.
    np.testing.assert_allclose(current * abs(period.drive_v[0, 0]), q_hot - q_cold, rtol=0.02)


def test_adiabatic_top_conducts_back_exactly_what_the_top_junction_releases() -> None:
    # Wire removed (no contact): Q_h = 0, so K dT = alpha I T_h + I^2 R / 2.
    params = dataclasses.replace(default_plant_params(), contact_conductance_w_per_k=0.0,
                                 plate_capacity_j_per_k=1.0, supply_v=1.0)
    plant = Plant(params, shape=ONE, spread=0.0)
    period = hold(plant, 1.0, 30.0)
    seg = plant.segment_params
    current = period.current_a[0, 0]
    top_k = plant.ted_top_c[0, 0] + KELVIN_OFFSET
    expected_dt = ((seg.seebeck_v_per_k[0, 0] * current * top_k
                    + 0.5 * current**2 * seg.ted_resistance_ohm[0, 0])
                   / seg.ted_conductance_w_per_k[0, 0])
    np.testing.assert_allclose(plant.ted_top_c[0, 0] - plant.ted_bottom_c[0, 0], expected_dt,
                               rtol=0.02)


# -- energy ---------------------------------------------------------------------------------

def test_energy_is_conserved_over_a_run_with_varying_duties_and_disturbances() -> None:
    rng = np.random.default_rng(7)
    plant = Plant(seed=3)
    open_circuit = rng.random(plant.shape.shape) < 0.1
    for i in range(steps(10.0)):
        if i % 40 == 0:
            duty = rng.uniform(-0.9, 0.9, plant.shape.shape)
        if i == steps(4.0):
            plant.set_water_temp_c(26.0)
            plant.set_ambient_temp_c(18.0)
        plant.step(duty, open_circuit if i > steps(6.0) else None)
    electrical = plant.electrical_energy_j
    balance = (plant.heat_to_water_j + plant.heat_to_ambient_j + plant.stored_energy_j())
    assert electrical > 100.0
    # Conserved by construction: the issue asks for 1 %, the exact solution gives rounding.
    np.testing.assert_allclose(balance, electrical, rtol=1e-6)


def test_undriven_plant_starts_and_stays_in_equilibrium() -> None:
    plant = Plant(seed=5)
    before = plant.sma_temp_c
    hold(plant, 0.0, 10.0)
    # Only the wire-to-wire conduction left out of the initial solve moves it (~1e-4 K).
    np.testing.assert_allclose(plant.sma_temp_c, before, atol=1e-3)
    assert plant.electrical_energy_j == 0.0
    assert 0.0 < plant.heat_exchanger_c - plant.water_c < 0.1


# -- dynamics -------------------------------------------------------------------------------

def test_step_response_dominant_time_constant_is_between_1_5_and_6_s() -> None:
    plant = Plant(shape=AXIS, seed=2)
    start = plant.sma_temp_c - plant.heat_exchanger_c
    trace = plant.run(np.full((steps(30.0), *AXIS.shape), 0.15))   # stays below As
    rise = trace.sma_temp_c - trace.heat_exchanger_c[:, None, None] - start
    fraction = rise / rise[-1]
    t63 = trace.time_s[np.argmax(fraction >= 1.0 - np.exp(-1.0), axis=0)]
    assert np.all((t63 > 1.5) & (t63 < 6.0)), t63
    # The slowest mode from the tail (50 %..95 % of the rise), log-linear fit.
    tail = (fraction[:, 0, 0] > 0.5) & (fraction[:, 0, 0] < 0.95)
    slope = np.polyfit(trace.time_s[tail], np.log(1.0 - fraction[tail, 0, 0]), 1)[0]
    print(f'\nstep response: t63 {t63.min():.2f}..{t63.max():.2f} s, slowest mode '
          f'{-1.0 / slope:.2f} s')
    assert 1.5 < -1.0 / slope < 6.0


def test_wire_lags_the_ted_surface_by_a_few_tens_of_milliseconds() -> None:
    plant = Plant(shape=ONE, spread=0.0)
    trace = plant.run(np.full((steps(1.0), 1, 1), 0.3))
    rate = np.gradient(trace.sma_temp_c[:, 0, 0], trace.time_s)
    lag_s = (trace.ted_top_c[-1, 0, 0] - trace.sma_temp_c[-1, 0, 0]) / rate[-1]
    assert 0.015 <= lag_s <= 0.06


def test_heat_exchanger_warms_with_the_total_load_over_tens_of_seconds() -> None:
    plant = Plant(seed=1)
    duty = np.full(plant.shape.shape, 0.2)
    plate = []
    for _ in range(steps(60.0)):
        plant.step(duty)
        plate.append(plant.heat_exchanger_c)
    rise = np.asarray(plate) - plate[0]
    time_s = PERIOD_S * np.arange(1, len(plate) + 1)
    # A first-order plate would reach 1 - exp(-60/tau); use the half-time read off the run.
    t_half = time_s[np.argmax(rise >= 0.5 * rise[-1])]
    assert 5.0 < t_half < 40.0
    assert rise[-1] > 1.0        # ~ 96 x 1 W x 0.03 K/W x (1 - e^-2.5)


# -- SMA: latent heat and hysteresis -------------------------------------------------------

def test_heating_through_the_transformation_shows_the_latent_heat_plateau() -> None:
    def run(latent_j_per_kg: float):
        params = dataclasses.replace(default_plant_params(), latent_heat_j_per_kg=latent_j_per_kg)
        plant = Plant(params, shape=ONE, spread=0.0)
        trace = plant.run(np.full((steps(8.0), 1, 1), 0.5))
        wire = trace.sma_temp_c[:, 0, 0]
        return trace.time_s, wire, np.gradient(wire, trace.time_s), trace.austenite_fraction

    p = default_plant_params()
    t_l, wire_l, rate_l, xi_l = run(p.latent_heat_j_per_kg)
    t_0, wire_0, rate_0, _ = run(0.0)

    def rate_at(temp_c: float, wire, rate) -> float:
        return float(rate[np.argmax(wire >= temp_c)])

    # Identical below As, a clear dip while xi rises (the TED's 0.23 J/K supplies most of the
    # 0.23 J of latent heat through the well-coupled contact), back to normal past Af.
    np.testing.assert_allclose(rate_at(60.0, wire_l, rate_l), rate_at(60.0, wire_0, rate_0),
                               rtol=1e-9)
    mid = 0.5 * (p.as_c + p.af_c)
    assert rate_at(mid, wire_l, rate_l) < 0.9 * rate_at(mid, wire_0, rate_0)
    assert 0.3 < xi_l[np.argmax(wire_l >= mid)] < 0.7
    # The transformation range takes longer to cross.
    crossing_l = np.sum((wire_l > p.as_c) & (wire_l < p.af_c))
    crossing_0 = np.sum((wire_0 > p.as_c) & (wire_0 < p.af_c))
    assert crossing_l > 1.2 * crossing_0


def test_cooling_from_austenite_keeps_xi_at_one_until_below_ms() -> None:
    plant = Plant(shape=AXIS, seed=4)
    heated = plant.run(np.full((steps(15.0), *AXIS.shape), 0.45))
    assert np.all(heated.austenite_fraction[-1] == 1.0)
    assert np.all(np.diff(heated.austenite_fraction, axis=0) >= 0.0)
    cooled = plant.run(np.zeros((steps(15.0), *AXIS.shape)))
    ms_c = plant.segment_params.ms_c
    above_ms = cooled.sma_temp_c > ms_c
    assert np.all(cooled.austenite_fraction[above_ms] == 1.0)
    assert np.all(np.diff(cooled.austenite_fraction, axis=0) <= 0.0)
    assert np.all(cooled.austenite_fraction[-1] == 0.0)     # water at 21 < Mf


def test_minor_loops_stay_flat_inside_the_major_loop_and_rejoin_its_branches() -> None:
    transform = dict(latent_temp_k=0.0, mf_c=42.0, ms_c=52.0, as_c=68.0, af_c=78.0)
    xi = np.zeros(1)
    path_c = [30, 73, 60, 72, 73, 75, 60, 47, 50, 60, 70, 73, 100, 53, 50]
    fractions = []
    for temp_c in path_c:
        _, xi = update_austenite_fraction(np.array([temp_c], float), xi, **transform)
        fractions.append(float(xi[0]))
    expected = [0.0, 0.5, 0.5, 0.5, 0.5, 0.7, 0.7, 0.5, 0.5, 0.5, 0.5, 0.5, 1.0, 1.0, 0.8]
    np.testing.assert_allclose(fractions, expected, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-8.0, 8.0), min_size=1, max_size=60),
       st.sampled_from([0.0, 28.67]))
def test_hysteresis_update_conserves_enthalpy_and_moves_only_along_the_branches(
        heat_k: list[float], latent_k: float) -> None:
    loop = dict(mf_c=42.0, ms_c=52.0, as_c=68.0, af_c=78.0)
    temp, xi = np.array([20.0]), np.array([0.0])
    for dq in [0.0, 55.0, *heat_k]:          # start in martensite, heat into the loop first
        sensible = temp + dq
        new_temp, new_xi = update_austenite_fraction(sensible, xi, latent_k, **loop)
        np.testing.assert_allclose(new_temp + latent_k * new_xi, sensible + latent_k * xi,
                                   atol=1e-9)
        assert 0.0 <= new_xi[0] <= 1.0
        # On a branch xi is recomputed from the enthalpy: it may move by rounding (1 ulp)
        # even for a step of no heat (hypothesis found dq = -2e-309).
        if dq > 0:
            assert new_xi[0] >= xi[0] - 1e-12
        if dq < 0:
            assert new_xi[0] <= xi[0] + 1e-12
        heating = np.clip((new_temp - 68.0) / 10.0, 0.0, 1.0)
        cooling = np.clip((new_temp - 42.0) / 10.0, 0.0, 1.0)
        assert heating[0] - 1e-9 <= new_xi[0] <= cooling[0] + 1e-9
        temp, xi = new_temp, new_xi


def test_displacement_is_four_percent_of_the_austenitic_length_per_axis() -> None:
    plant = Plant(shape=ArrayShape(2, 8), seed=1)
    duty = np.zeros((2, 8))
    duty[0, :3] = 0.45
    hold(plant, duty, 15.0)
    np.testing.assert_allclose(plant.displacement_m,
                               0.04 * 0.030 * plant.austenite_fraction.sum(axis=1), rtol=1e-12)
    np.testing.assert_allclose(plant.displacement_m, [3 * 0.04 * 0.030, 0.0], atol=1e-9)


# -- electrical interface ---------------------------------------------------------------------

def test_positive_duty_heats_the_sma_side_and_reads_a_positive_seebeck_voltage() -> None:
    plant = Plant(shape=ArrayShape(1, 3), spread=0.0)
    period = hold(plant, np.array([[0.5, 0.0, -0.5]]), 0.5)
    assert period.current_a[0, 0] > 0 and period.current_a[0, 2] < 0
    assert period.current_a[0, 1] == 0 and period.drive_v[0, 1] == 0
    assert period.seebeck_v[0, 0] > 0 and period.seebeck_v[0, 2] < 0
    np.testing.assert_allclose(
        period.seebeck_v,
        plant.segment_params.seebeck_v_per_k * (plant.ted_top_c - plant.ted_bottom_c),
        rtol=1e-12)
    # Terminal voltage I R + alpha dT: the back-EMF lowers the heating current.
    p = plant.params
    np.testing.assert_allclose(period.drive_v[0, 0],
                               p.supply_v - period.current_a[0, 0] * p.bridge_resistance_ohm)
    assert abs(period.current_a[0, 0]) < abs(period.current_a[0, 2])


def test_open_circuit_ted_carries_no_current_and_behaves_like_an_undriven_one() -> None:
    duty = np.full((2, 4), 0.6)
    open_circuit = np.zeros((2, 4), bool)
    open_circuit[1, 2] = True
    opened, undriven = Plant(shape=ArrayShape(2, 4), seed=9), Plant(shape=ArrayShape(2, 4),
                                                                    seed=9)
    zeroed = duty.copy()
    zeroed[1, 2] = 0.0
    for _ in range(200):
        period = opened.step(duty, open_circuit)
        undriven.step(zeroed)
    assert period.current_a[1, 2] == 0.0
    assert period.drive_v[1, 2] == opened.params.supply_v     # the bridge sees no load
    np.testing.assert_array_equal(opened.sma_temp_c, undriven.sma_temp_c)


# -- the module as a heat pump: fill factor, active cooling, heating authority ----------------

COOL_DUTY = -0.4          # a moderate cooling duty
CLAMP = 0.9               # the boards' hardware duty clamp
TRIP_A = 6.0              # stay well under the boards' 7.5 A over-current trip


def hold_at(plant: Plant, temp_c: float, seconds: float) -> np.ndarray:
    """Hold every wire at temp_c with a PI loop on its true temperature; return the duty."""
    integral = np.zeros(plant.shape.shape)
    duty = integral
    for _ in range(steps(seconds)):
        error_c = temp_c - plant.sma_temp_c
        integral = integral + error_c * PERIOD_S
        duty = np.clip(0.05 * error_c + 0.05 * integral, -CLAMP, CLAMP)
        plant.step(duty)
    return duty


def test_the_module_conducts_through_its_legs_and_stores_heat_in_the_whole_slab() -> None:
    p = default_plant_params()
    full = dataclasses.replace(p, ted_fill_factor=1.0)
    np.testing.assert_allclose(p.ted_conductance_w_per_k,
                               p.ted_fill_factor * full.ted_conductance_w_per_k, rtol=1e-12)
    assert p.ted_capacity_j_per_k == full.ted_capacity_j_per_k
    # A Bi2Te3 module's figure of merit, Z = alpha^2 / (R K) ~ 2-2.5e-3 /K.
    z_per_k = p.seebeck_v_per_k**2 / (p.ted_resistance_ohm * p.ted_conductance_w_per_k)
    assert 1.8e-3 < z_per_k < 2.6e-3
    seg = draw_segment_params(p, seed=0, spread=0.1)       # the spread acts on fill k A / L
    relative = seg.ted_conductance_w_per_k / p.ted_conductance_w_per_k - 1.0
    assert np.all(np.abs(relative) <= 0.1 + 1e-12) and relative.std() > 0.03


def test_ceramic_plates_slow_the_faces_after_a_reversal_and_leave_the_steady_state() -> None:
    # The plates' share of the slab's capacity on the junction faces: the same total, the
    # same steady state (the wire within 0.2 K: the even slab's light faces ripple with
    # the pulses, and the Peltier heat is taken at the start of each), a top face three times
    # slower right after a current reversal (21 against 7 K in its first 50 ms).
    base = dataclasses.replace(default_plant_params(), plate_capacity_j_per_k=1.0)
    plates = dataclasses.replace(base, ted_face_capacity_share=0.8)
    tops = {}
    for label, params in (('even', base), ('plates', plates)):
        plant = Plant(params, shape=ONE, spread=0.0)
        hold(plant, 0.5, 30.0)
        steady = plant.sma_temp_c[0, 0], plant.ted_top_c[0, 0]
        hold(plant, -1.0, 0.05)
        tops[label] = (*steady, steady[1] - plant.ted_top_c[0, 0])
    assert abs(tops['plates'][0] - tops['even'][0]) < 0.2, tops
    assert tops['even'][2] > 2.0 * tops['plates'][2] > 0.0, tops
    energy = Plant(plates, shape=AXIS, seed=4)
    hold(energy, 0.6, 2.0)
    hold(energy, -0.9, 1.0)
    np.testing.assert_allclose(energy.heat_to_water_j + energy.heat_to_ambient_j
                               + energy.stored_energy_j(), energy.electrical_energy_j, rtol=1e-6)


COOL_TIME_DUTIES = np.array([0.0, -0.2, -0.3, COOL_DUTY, -0.5, -0.6, -0.7, -0.85, -CLAMP])


def test_a_cooling_duty_takes_a_hot_segment_through_mf_much_faster_than_passive() -> None:
    # One segment per axis: independent wires, sharing only the plate.
    plant = Plant(shape=ArrayShape(COOL_TIME_DUTIES.size, 1), spread=0.0)
    hold_at(plant, 85.0, 30.0)
    np.testing.assert_allclose(plant.sma_temp_c, 85.0, atol=0.1)
    assert np.all(plant.austenite_fraction == 1.0)
    start_s = plant.time_s
    trace = plant.run(np.broadcast_to(COOL_TIME_DUTIES[None, :, None],
                                      (steps(15.0), COOL_TIME_DUTIES.size, 1)))
    below = trace.sma_temp_c[:, :, 0] < 39.0
    assert below[-1].all()
    to_39_s = trace.time_s[np.argmax(below, axis=0)] - start_s
    print('\n85 -> 39 degC: ' + ', '.join(f'duty {d:+.2f} {t:.2f} s'
                                          for d, t in zip(COOL_TIME_DUTIES, to_39_s, strict=True)))
    passive_s, active_s = to_39_s[0], to_39_s[COOL_TIME_DUTIES == COOL_DUTY][0]
    assert active_s < 0.5 * passive_s
    assert np.all(np.diff(to_39_s) < 0.0)            # the more cooling duty, the faster
    assert np.all(trace.austenite_fraction[-1] == 0.0)             # through Mf (42 degC)
    # Reversed against the back-EMF of the hot state: the largest current of all.
    assert np.abs(trace.current_a).max() < TRIP_A


@pytest.fixture(scope='module')
def cooling_sweep() -> tuple[np.ndarray, np.ndarray, float]:
    """Steady wire temperatures over cooling duties 0..-0.9 (duties, temps, plate)."""
    duties = -np.linspace(0.0, CLAMP, 19)
    plant = Plant(shape=ArrayShape(duties.size, 1), spread=0.0)
    hold(plant, duties[:, None], 40.0)
    return duties, plant.sma_temp_c[:, 0], plant.heat_exchanger_c


def test_steady_cooling_holds_the_wire_below_the_passive_temperature() -> None:
    plant = Plant(shape=ArrayShape(2, 1), spread=0.0)
    hold(plant, np.array([[COOL_DUTY], [0.0]]), 40.0)
    cooled_c, passive_c = plant.sma_temp_c[:, 0]
    print(f'\nsteady state: duty {COOL_DUTY} {cooled_c:.1f} degC, passive {passive_c:.1f} '
          f'degC, plate {plant.heat_exchanger_c:.2f} degC')
    assert cooled_c < passive_c - 5.0
    assert cooled_c < plant.heat_exchanger_c            # below the water: a heat pump


def test_steady_cooling_beats_passive_at_every_duty_up_to_the_clamp(
        cooling_sweep: tuple[np.ndarray, np.ndarray, float]) -> None:
    duties, temps_c, plate_c = cooling_sweep
    passive_c = temps_c[0]
    beats = temps_c < passive_c
    print(f'\nsteady cooling beats passive ({passive_c:.1f} degC, plate {plate_c:.2f}) for duty '
          f'{duties[beats].max():+.2f}..{duties[beats].min():+.2f}; best at '
          f'{duties[np.argmin(temps_c)]:+.2f}: {temps_c.min():.1f} degC')
    assert np.all(beats[1:])
    assert np.all(np.diff(temps_c) < 0.0)              # no optimum inside the clamp


def test_holding_90_degc_takes_a_moderate_heating_duty() -> None:
    plant = Plant(shape=ONE, spread=0.0)
    duty = hold_at(plant, 90.0, 40.0)
    held = float(duty[0, 0])
    print(f'\nholding 90 degC (plate {plant.heat_exchanger_c:.2f} degC): duty {held:.3f}')
    assert 0.25 < held < 0.6                        # headroom under the heating limit
    hold(plant, held, 20.0)                         # and it is a steady state
    np.testing.assert_allclose(plant.sma_temp_c, 90.0, atol=0.3)


def test_currents_and_seebeck_voltages_stay_in_the_boards_ranges_from_20_to_110_degc(
        ) -> None:
    targets_c = np.array([[20.0], [60.0], [90.0], [110.0]])
    plant = Plant(shape=ArrayShape(4, 1), spread=0.0)
    integral = np.zeros((4, 1))
    for _ in range(steps(40.0)):                      # hold_at, one target per segment
        error_c = targets_c - plant.sma_temp_c
        integral += error_c * PERIOD_S
        period = plant.step(np.clip(0.05 * error_c + 0.05 * integral, -CLAMP, CLAMP))
    np.testing.assert_allclose(plant.sma_temp_c, targets_c, atol=0.2)
    amplitude_a = np.abs(period.current_a)
    assert np.all((amplitude_a > 1.5) & (amplitude_a < 5.0)), amplitude_a
    assert np.all(np.abs(period.seebeck_v) < 1.0), period.seebeck_v
    # Full reversal from each held state, then full heating back from the cold end.
    reversed_ = plant.run(np.full((steps(5.0), 4, 1), -CLAMP))
    heated = plant.run(np.full((steps(5.0), 4, 1), CLAMP))
    for trace in (reversed_, heated):
        assert np.abs(trace.current_a).max() < TRIP_A
        in_range = (trace.sma_temp_c >= 0.0) & (trace.sma_temp_c <= 110.0)
        assert np.all(np.abs(trace.seebeck_v[in_range]) < 1.0)


# -- the seed's models fitted to the simulator ----------------------------------------------

HEATING_DUTIES = np.linspace(0.1, 0.55, 10)       # wire ~40..100 degC
COOLING_DUTIES = -np.linspace(0.1, 0.6, 6)        # wire ~8..19 degC, below the water


@pytest.fixture(scope='module')
def static_fit() -> dict[str, float]:
    """Eq. 5 fitted to steady states, spread 0: heating ~40..100 degC, and cooling.

    The cooling states (V_S < 0 with P > 0) are what separates d_ss from b_ss: over
    heating states alone, at a fixed supply, P and V_S both grow with the duty.
    """
    duty = np.concatenate([HEATING_DUTIES, COOLING_DUTIES]).reshape(2, 8)
    plant = Plant(shape=ArrayShape(2, 8), spread=0.0)
    period = hold(plant, duty, 40.0)
    rise_c = (plant.sma_temp_c - plant.heat_exchanger_c).ravel()
    power = (period.current_a**2 * np.abs(duty)).ravel()        # P = i^2 delta (eq. 6)
    regressors = np.stack([power, period.seebeck_v.ravel()], axis=1)
    (d_ss, b_ss), *_ = np.linalg.lstsq(regressors, rise_c, rcond=None)
    residual = rise_c - regressors @ [d_ss, b_ss]
    r2 = 1.0 - np.sum(residual**2) / np.sum((rise_c - rise_c.mean())**2)
    sma_c = plant.sma_temp_c
    print(f'\neq. 5 fit: b_ss {b_ss:.2f} degC/V, d_ss {d_ss:.3f} degC/A^2, R^2 {r2:.4f}, '
          f'T_SMA {sma_c.min():.1f}..{sma_c.max():.1f} degC')
    return dict(b_ss=b_ss, d_ss=d_ss, r2=r2, min_c=sma_c.min(), max_c=sma_c.max())


def test_fitting_eq5_to_steady_states_returns_the_seed_calibration(static_fit) -> None:
    assert static_fit['min_c'] < 45.0 and static_fit['max_c'] > 95.0
    assert abs(static_fit['b_ss'] / SEED_B_SS - 1.0) <= 0.25
    assert abs(static_fit['d_ss'] / SEED_D_SS - 1.0) <= 0.25
    assert static_fit['r2'] >= 0.95


def test_fitting_eq23_to_a_transient_leaves_a_clearly_nonzero_residual(static_fit) -> None:
    b_ss, d_ss = static_fit['b_ss'], static_fit['d_ss']
    rng = np.random.default_rng(11)
    n = steps(60.0)
    duty = np.zeros((n, *AXIS.shape))
    for segment in range(AXIS.segments_per_axis):
        i = 0
        while i < n:
            held = steps(rng.uniform(0.5, 4.0))
            duty[i:i + held, 0, segment] = rng.uniform(-0.5, 0.6)
            i += held
    trace = Plant(shape=AXIS, spread=0.0).run(duty)
    # 50 Hz: P and V_S averaged over 4 PWM periods, temperatures at the end of each block.
    blocks = n // 4

    def mean4(a):
        return a[:4 * blocks].reshape(blocks, 4, *a.shape[1:]).mean(axis=1)[:, 0]

    power = mean4(trace.current_a**2 * np.abs(duty))
    seebeck = mean4(trace.seebeck_v)
    sma = trace.sma_temp_c[3::4][:blocks, 0]
    plate = trace.heat_exchanger_c[3::4][:blocks, None]
    one_step, free_run = [], []
    for s in range(AXIS.segments_per_axis):
        t, v, p = sma[:, s], seebeck[:, s], power[:, s]
        ref = (plate[1:, 0] + d_ss * p[1:] - t[:-1]) / b_ss               # eq. 23
        x = np.stack([ref + v[1:], ref + v[:-1]], axis=1)
        (b0, b1), *_ = np.linalg.lstsq(x, t[1:] - t[:-1], rcond=None)
        one_step.append(np.sqrt(np.mean((t[1:] - t[:-1] - x @ [b0, b1])**2)))
        est = np.empty_like(t)
        est[0] = t[0]
        for k in range(1, blocks):
            r = (plate[k, 0] + d_ss * p[k] - est[k - 1]) / b_ss
            est[k] = est[k - 1] + b0 * (r + v[k]) + b1 * (r + v[k - 1])
        free_run.append(np.sqrt(np.mean((t - est)**2)))
    print(f'\neq. 23 residual RMS: one-step {np.min(one_step):.3f}..{np.max(one_step):.3f} '
          f'degC, free run {np.min(free_run):.2f}..{np.max(free_run):.2f} degC')
    assert min(one_step) > 0.05
    assert min(free_run) > 0.3


# -- spread, determinism, validation --------------------------------------------------------

RELATIVE = ('seebeck_v_per_k', 'ted_resistance_ohm', 'interface_resistance_k_per_w',
            'contact_conductance_w_per_k', 'wire_mass_kg', 'ted_capacity_j_per_k',
            'ted_conductance_w_per_k')


def test_per_segment_spread_is_seeded_reproducible_and_of_the_asked_size() -> None:
    p = default_plant_params()
    nominal = draw_segment_params(p, spread=0.0)
    first, again, other = (draw_segment_params(p, seed=s, spread=0.1) for s in (0, 0, 1))
    for name in RELATIVE:
        np.testing.assert_array_equal(getattr(first, name), getattr(again, name))
        assert not np.allclose(getattr(first, name), getattr(other, name))
        relative = getattr(first, name) / getattr(nominal, name) - 1.0
        assert np.all(np.abs(relative) <= 0.1 + 1e-12)
        assert 0.03 < relative.std() < 0.06
        assert np.all(getattr(nominal, name) == getattr(nominal, name)[0, 0])
    for name in ('mf_c', 'ms_c', 'as_c', 'af_c'):
        shift = getattr(first, name) - getattr(p, name)
        assert np.all(np.abs(shift) <= 2.0 + 1e-12) and shift.std() > 0.5
    assert Plant(seed=0).segment_params.seebeck_v_per_k[3, 4] == first.seebeck_v_per_k[3, 4]


def test_same_seed_and_inputs_give_identical_trajectories() -> None:
    duty = np.random.default_rng(3).uniform(-1, 1, (300, 12, 8))
    a, b = Plant(seed=12).run(duty), Plant(seed=12).run(duty)
    for field_a, field_b in zip(a, b, strict=True):
        np.testing.assert_array_equal(field_a, field_b)
    c = Plant(seed=13).run(duty)
    assert not np.array_equal(a.sma_temp_c, c.sma_temp_c)


@pytest.mark.parametrize('duty', [np.zeros((12, 7)), np.zeros(96), np.full((12, 8), 1.01),
                                  np.full((12, 8), -1.5), np.full((12, 8), np.nan)])
def test_wrong_duty_shape_range_or_nan_is_rejected(duty) -> None:
    with pytest.raises(ValueError):
        Plant().step(duty)


def test_wrong_open_circuit_mask_and_duty_sequence_are_rejected() -> None:
    plant = Plant()
    with pytest.raises(ValueError):
        plant.step(np.zeros((12, 8)), np.zeros((12, 8)))          # not bool
    with pytest.raises(ValueError):
        plant.step(np.zeros((12, 8)), np.zeros((8, 12), bool))
    with pytest.raises(ValueError):
        plant.run(np.zeros((12, 8)))


@pytest.mark.parametrize('change', [dict(ted_nodes=4), dict(ted_thickness_m=0.0),
                                    dict(ted_fill_factor=0.0), dict(ted_fill_factor=1.5),
                                    dict(ted_face_capacity_share=0.99),
                                    dict(mf_c=60.0), dict(as_c=80.0),
                                    dict(foam_conductance_w_per_k=-1.0),
                                    dict(supply_v=float('nan'))])
def test_invalid_parameters_are_rejected(change) -> None:
    with pytest.raises(ConfigError):
        dataclasses.replace(PlantParams(), **change)
