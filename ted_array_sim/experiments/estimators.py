"""The estimators against the sim's truth on three plants, each calibrated from its own run.

The plants (:data:`PLANTS`):

- ``default``: the simulated hand with seed 1, calibrated with the shipped file (fitted from
  that hand's own excitation, ``calibration_loop calibrate --seed 1``);
- ``spread15``: seed 2 with a 15% manufacturing spread (instead of 10%);
- ``slow_faces``: seed 1 whose TEDs hold 30% more heat (heavier ceramic plates: specific
  heat x 1.3) and whose wires lie on a contact 30% worse (0.21 W/K): the face and the wire
  both slower than the defaults, the direction that makes the reversal lag worse;
- ``plates``: seed 1 whose TED slabs hold 89% of their heat capacity in their ceramic plates,
  on the junction faces (``ted_face_capacity_share``), as a real module does: the same total
  capacity and steady state, faces about three times slower after a reversal
  (docs/physical_parameters.md). The step toward grounding the plates, measured beside the
  acceptance's three plants (:data:`VARIANTS`), not instead of the default.

The last three are calibrated here from their own excitation (``excite`` with program seed
2, then ``calibration_loop.calibrate``: eq. 5 and eq. 23, then the wire and the share of
the Peltier work its face gets at once).
Each plant then runs :func:`goal_run` with the driver's default estimator (``thermal``) and
the estimators are replayed over the run's readings (``replay``): the same inputs for both.

Errors against the truth (:func:`errors`): over samples with a valid reading and a truth in
40..100 degC after the first 2 s; the fraction and the contraction (the tendon's mean
fraction: its displacement as a share of its full stroke) over every valid sample after
2 s, against the plant's own austenite fraction.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ted_array_driver.core.arrays import FloatArray
from ted_array_driver.core.calibration_file import Calibration, thermal_calibration
from ted_array_driver.core.estimation import simulate
from ted_array_driver.core.estimation.thermal import fast_peltier_face
from ted_array_driver.core.estimation.uncertainty import simulate_uncertainty, uncertainty_prior
from ted_array_driver.core.estimation.wire import simulate_wire, wire_prior
from ted_array_driver.core.geometry import ArrayShape
from ted_array_driver.core.segments import Phase
from ted_array_sim.experiments.calibration_loop import Trace, calibrate, cycle_goals, excite
from ted_array_sim.experiments.hand import CALIBRATION_FILE, SIM_SEED
from ted_array_sim.loopback import Loopback, default_driver_config
from ted_array_sim.physics.params import PlantParams

RANGE_C = (40.0, 100.0)
SETTLE_S = 2.0
PART_S = 64.0
_DEFAULT = PlantParams()
#: The ceramic plates' share of the slab's capacity in the ``plates`` plant (module docstring).
PLATES_FACE_CAPACITY_SHARE = 0.89

#: The simulator's arguments of each plant (module docstring).
PLANTS: dict[str, dict[str, Any]] = {
    'default': {'seed': SIM_SEED},
    'spread15': {'seed': 2, 'spread': 0.15},
    'slow_faces': {'seed': SIM_SEED, 'plant_params': dataclasses.replace(
        _DEFAULT, ted_specific_heat_j_per_kg_k=1.3 * _DEFAULT.ted_specific_heat_j_per_kg_k,
        contact_conductance_w_per_k=0.7 * _DEFAULT.contact_conductance_w_per_k)},
    'plates': {'seed': SIM_SEED, 'plant_params': dataclasses.replace(
        _DEFAULT, ted_face_capacity_share=PLATES_FACE_CAPACITY_SHARE)},
}


#: The plants the estimators' acceptance is judged on (the worst of them is reported).
VARIANTS = ('default', 'spread15', 'slow_faces')


def plant_calibration(name: str) -> Calibration:
    """Return the plant's calibration: the shipped file, or fitted from its own excitation."""
    if name == 'default':
        return Calibration.load(CALIBRATION_FILE)
    loop = Loopback(**PLANTS[name])
    loop.keep_states = False
    return calibrate(excite(loop, seed=2), source=f'estimators: plant {name}, excitation 2')


def goal_run(name: str, calibration: Calibration, **changes: Any) -> Trace:
    """Run goals on all 12 tendons, a new one every 8 s; return the trace.

    64 s with the driver's defaults (goals seed 1), then 64 s naive at a 105 degC setpoint
    (goals seed 2): transitions through the loop and full swings between ~31 and ~100 degC,
    reversals at full duty in both.
    """
    loop = Loopback(default_driver_config(**changes), calibration.params,
                    wire=calibration.wire, **PLANTS[name])
    loop.keep_states = False
    first = cycle_goals(loop, PART_S, period_s=8.0, seed=1)
    loop.reconfigure(strategy='naive', hot_setpoint_c=105.0)
    second = cycle_goals(loop, PART_S, period_s=8.0, seed=2)
    return Trace(**{f.name: np.concatenate([getattr(first, f.name), getattr(second, f.name)])
                    for f in dataclasses.fields(Trace)})


@dataclass(frozen=True)
class Replay:
    """Both estimators over a run's readings, (n, axes, segments).

    sigma_c: the thermal estimate's 1 sigma (the calibration's uncertainty, else the prior's).
    """

    arx_c: FloatArray
    thermal_c: FloatArray
    fraction: FloatArray
    sigma_c: FloatArray


def replay(trace: Trace, calibration: Calibration, max_hold_s: float = 0.1) -> Replay:
    """Run eq. 23 and the thermal estimator (eq. 23, then the wire) over ``trace``."""
    eq23 = simulate(calibration.params, trace.heat_exchanger_c, trace.joule_a2,
                    trace.seebeck_v, trace.valid, max_hold_s, peltier_w=trace.peltier_w)
    face = eq23.temp_c
    shape = ArrayShape(*calibration.shape)
    wire, sigma, share, gradient = thermal_calibration(calibration.wire, wire_prior(shape))
    drive = fast_peltier_face(calibration.params, face, trace.peltier_w, share,
                              eq23.seebeck_v, gradient)
    temp, fraction = simulate_wire(wire, drive, calibration.rate_hz)
    sigma_c, _ = simulate_uncertainty(sigma or uncertainty_prior(shape), face, calibration.rate_hz)
    return Replay(face, temp, fraction, sigma_c)


@dataclass(frozen=True)
class Errors:
    """An estimate against the truth, degC; the fraction and contraction as shares."""

    rms_c: float
    p99_c: float
    max_c: float
    fraction_rms: float = math.nan
    contraction_rms: float = math.nan


def _start(trace: Trace) -> int:
    rate = 1.0 / float(np.median(np.diff(trace.time_s)))
    return int(round(SETTLE_S * rate))


def errors(trace: Trace, estimate_c: FloatArray, fraction: FloatArray | None = None) -> Errors:
    """Score ``estimate_c`` (and ``fraction``) against the run's truth (module docstring)."""
    start = _start(trace)
    truth = trace.truth_c[start:]
    valid = trace.valid[start:]
    estimate = estimate_c[start:]
    use = valid & np.isfinite(estimate) & (truth >= RANGE_C[0]) & (truth <= RANGE_C[1])
    err = np.abs(estimate - truth)[use]
    result = Errors(float(np.sqrt(np.mean(err * err))), float(np.percentile(err, 99)),
                    float(err.max()))
    if fraction is None:
        return result
    xi, true_xi = fraction[start:], trace.austenite[start:]
    seen = valid & np.isfinite(xi)
    fraction_err = (xi - true_xi)[seen]
    tendons = seen.all(axis=2)
    contraction_err = (np.nanmean(xi, axis=2) - true_xi.mean(axis=2))[tendons]
    return dataclasses.replace(
        result, fraction_rms=float(np.sqrt(np.mean(fraction_err ** 2))),
        contraction_rms=float(np.sqrt(np.mean(contraction_err ** 2))))


@dataclass(frozen=True)
class Coverage:
    """How often the error lies within 1 and 2 sigma.

    ``transient_*``: within 1 s of a current reversal (the duty changing sign), where the
    error is largest.
    """

    within_1sigma: float
    within_2sigma: float
    transient_1sigma: float
    transient_2sigma: float


def coverage(trace: Trace, estimate_c: FloatArray, sigma_c: FloatArray) -> Coverage:
    """Score ``sigma_c`` against the errors of ``estimate_c`` (the samples of :func:`errors`)."""
    start = _start(trace)
    truth = trace.truth_c[start:]
    use = (trace.valid[start:] & np.isfinite(estimate_c[start:]) & (truth >= RANGE_C[0])
           & (truth <= RANGE_C[1]))
    z = np.abs(estimate_c[start:] - truth) / sigma_c[start:]
    sign = np.sign(trace.duty)
    reversed_ = np.zeros(sign.shape, dtype=bool)
    reversed_[1:] = (sign[1:] * sign[:-1]) < 0
    rate = 1.0 / float(np.median(np.diff(trace.time_s)))
    recent = np.zeros(sign.shape, dtype=bool)
    for k in range(int(round(rate))):          # within 1 s after a reversal
        recent[k:] |= reversed_[:sign.shape[0] - k]
    transient = use & recent[start:]
    return Coverage(*(float(np.mean(z[m] <= k)) for m in (use, transient) for k in (1.0, 2.0)))


def guard_overshoot_c(trace: Trace, result: Replay, sigmas: float) -> float:
    """Return how far the truth came above what the safety gate judges while heating, degC.

    The gate judges the hottest of eq. 23's face and the estimate plus ``sigmas`` sigmas;
    the figure is the largest excess of the truth over that.
    """
    start = _start(trace)
    heating = trace.valid[start:] & (trace.duty[start:] > 0.0)
    guard = np.maximum(result.arx_c, result.thermal_c + sigmas * result.sigma_c)[start:]
    return float(np.max((trace.truth_c[start:] - guard)[heating & np.isfinite(guard)]))


def phase_wrong_calls_per_1000(trace: Trace) -> float:
    """Return the driver's wrong phase calls per 1000 calls over the run.

    A call is a sample reported HOT or COLD; it is wrong when reported HOT while the wire's
    true austenite fraction is below 0.9, or COLD while it is above 0.1.
    """
    hot, cold = trace.phase == Phase.HOT, trace.phase == Phase.COLD
    wrong = (hot & (trace.austenite < 0.9)) | (cold & (trace.austenite > 0.1))
    return 1000.0 * float(wrong.sum()) / max(1, int((hot | cold).sum()))


def main(argv: list[str] | None = None) -> int:
    """Print both estimators' errors on each plant.

    ``python -m ted_array_sim.experiments.estimators [PLANT ...]``.
    """
    names = argv if argv else list(PLANTS)
    for name in names:
        if name not in PLANTS:
            print(f'unknown plant {name!r}; the plants: {", ".join(PLANTS)}')
            return 2
        calibration = plant_calibration(name)
        trace = goal_run(name, calibration)
        run = replay(trace, calibration)
        for label, result in (('arx', errors(trace, run.arx_c)),
                              ('thermal', errors(trace, run.thermal_c, run.fraction))):
            print(f'{name:10s} {label:8s} rms {result.rms_c:.3f} p99 {result.p99_c:.3f} '
                  f'max {result.max_c:.3f} degC; fraction rms {result.fraction_rms:.3f}, '
                  f'contraction rms {result.contraction_rms:.4f}', flush=True)
        cover = coverage(trace, run.thermal_c, run.sigma_c)
        print(f'{name:10s} sigma    within 1 / 2 sigma {cover.within_1sigma:.3f} / '
              f'{cover.within_2sigma:.3f}, in the second after a reversal '
              f'{cover.transient_1sigma:.3f} / {cover.transient_2sigma:.3f}', flush=True)
    return 0


if __name__ == '__main__':
    import sys

    sys.exit(main(sys.argv[1:]))
