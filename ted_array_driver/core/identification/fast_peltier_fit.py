"""The share of the Peltier work the wire's face gets at once, fitted with the wire stage.

:class:`~ted_array_driver.core.estimation.thermal.FastPeltier` passes ``share * e_ss * (Q -
Q_lp)`` to the face that drives the wire: the junctions' Peltier heat follows the current
at once, and the bottom face warms within tens of milliseconds of a reversal to cooling.
How much of it shows on the top face within the wire's lag is a property of the module:
light junction faces (the sim's even slab, the seed's numbers) pass ~0.15 of it (0.08-0.11
beside the gradient's fast part), a module
whose alumina plates hold most of its heat capacity much less (the ``plates`` plant of
``ted_array_sim.experiments.estimators``: 0.046, 0 beside the gradient's part;
docs/physical_parameters.md). So
``calibrate`` fits one share per array, the module being the same under every segment:

1. the wire stage (:func:`~.wire_fit.fit_wire`) is fitted with the prior share;
2. the sum over the array of e^4 (the wire estimate against the reference, on every
   usable sample: the share moves the face through the whole of a transient, the latent
   plateau after it included) is evaluated, the wire as fitted, at SHARE_GRID_POINTS
   shares over [0, FAST_PELTIER_SHARE], then at LOCAL_POINTS within LOCAL_HALF_WIDTH of
   the best; the minimum is the vertex of a parabola through the square roots of the
   costs (e^4 grows with the fourth power of a share's error, its root with the square:
   :func:`best_share`);
3. while that moves the share by SHARE_TOLERANCE of itself or more, the wire is refitted
   with the new share (one round from the last fit: :func:`~.wire_fit.fit_wire`'s
   ``start``) and step 2's local pass repeated, SHARE_ROUNDS refits at most (the contact
   time and the share trade off: both set how soon the wire follows a reversal, so the
   wire fitted at one share pulls the next toward it, by a ratio of ~0.25 on the sim's
   plants); from the second refit on, the share refitted at is the fixed point of the
   secant through the last two rounds (share fitted at -> share found) when that ratio is
   within SECANT_RATIOS, moved at most LOCAL_HALF_WIDTH past the share found and not on
   the last refit, which saves a refit or two; a last move below the tolerance is taken with the
   wire kept, and after the last refit the share it was fitted at is kept.

The upper bound is the prior, the even slab's: heavier faces only lower the share. Before
the gradient's fast part (:data:`~ted_array_driver.core.estimation.thermal.
FAST_GRADIENT_SHARE`, with which the face is driven here) the sim's even-slab plants' e^4
kept falling to ~0.2, where their goal runs are worse, and the bound held them at 0.15
(:attr:`ShareFitMethod.BOUNDED`); with it they fit 0.08-0.11. A recording that cannot
tell the shares apart (no Peltier work to speak of: the costs over the coarse grid within
FLAT_COST of each other) keeps the prior (:attr:`ShareFitMethod.PRIOR`). On data from the
model itself the share is recovered within 2%, next to the bound too
(test/unit/test_fast_peltier_fit.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import BoolArray, FloatArray
from ted_array_driver.core.estimation.params import EstimatorParams
from ted_array_driver.core.estimation.thermal import FAST_PELTIER_SHARE, fast_peltier_face
from ted_array_driver.core.estimation.wire import WireParams
from ted_array_driver.core.identification.wire_fit import (
    WireFit,
    fit_wire,
    grid_minimum,
    stage_errors,
    tiled_params,
    with_quality,
)

#: Shares tried in the first pass, evenly over [0, FAST_PELTIER_SHARE].
SHARE_GRID_POINTS = 7
#: The local passes: LOCAL_POINTS shares within LOCAL_HALF_WIDTH of the best (in the bounds).
LOCAL_POINTS = 5
LOCAL_HALF_WIDTH = 0.02
#: The refits' contraction (share found per share fitted at) within which the secant steps.
SECANT_RATIOS = (0.05, 0.8)
#: A share that moves less than this share of itself (or than SHARE_TOLERANCE_MIN) ends the
#: rounds.
SHARE_TOLERANCE = 0.01
SHARE_TOLERANCE_MIN = 0.0005
#: Costs whose spread over the coarse grid is below this share of the largest cannot tell the
#: shares apart.
FLAT_COST = 1e-3
#: Refits of the wire with a moved share, at most.
SHARE_ROUNDS = 4


class ShareFitMethod(IntEnum):
    """How the share was obtained."""

    FITTED = 0
    """The minimum inside the bounds."""
    BOUNDED = 1
    """Best at the upper bound FAST_PELTIER_SHARE (light junction faces) or at 0."""
    PRIOR = 2
    """The recording cannot tell the shares apart: the prior FAST_PELTIER_SHARE."""


@dataclass(frozen=True, eq=False)
class ShareFit:
    """Result of :func:`fit_wire_and_share`.

    Attributes:
        wire: the wire stage's fit (with ``share``, or within the tolerance of it).
        share: the fitted share, 0..FAST_PELTIER_SHARE.
        method: how.
        rounds: refits of the wire with a moved share (0: the prior's fit kept).
    """

    wire: WireFit
    share: float
    method: ShareFitMethod
    rounds: int


def fast_part(params: EstimatorParams, face_c: npt.ArrayLike,
              peltier_w: npt.ArrayLike) -> FloatArray:
    """Return ``e_ss (Q - Q_lp)`` over a sequence (n, axes, segs), degC per unit share.

    The drive of :class:`FastPeltier` at a share s is ``face_c + s * fast_part`` (0 where the
    face is unknown).
    """
    face = np.asarray(face_c, dtype=np.float64)
    fast = fast_peltier_face(params, face, peltier_w, 1.0) - face
    return np.asarray(np.nan_to_num(fast, nan=0.0), dtype=np.float64)


def gradient_part(params: EstimatorParams, face_c: npt.ArrayLike,
                  seebeck_v: npt.ArrayLike) -> FloatArray:
    """Return ``b_ss (V_S - V_lp)`` over a sequence (n, axes, segs), degC per unit share.

    ``seebeck_v`` as eq. 23 used it (held through gaps). The drive of :class:`FastPeltier`
    at a gradient share g is ``face_c + g * gradient_part`` (0 where the face is unknown),
    with its Peltier share's part added.
    """
    face = np.asarray(face_c, dtype=np.float64)
    fast = fast_peltier_face(params, face, np.zeros_like(face), 0.0, seebeck_v, 1.0) - face
    return np.asarray(np.nan_to_num(fast, nan=0.0), dtype=np.float64)


def share_costs(face_c: FloatArray, fast_c: FloatArray, reference_c: FloatArray,
                usable: BoolArray, wire: WireParams, rate_hz: float,
                shares: FloatArray) -> FloatArray:
    """Return the sum of e^4 over the array at each share, degC^4, (g,): one stage run.

    Copy k of the array is driven by ``face_c + shares[k] * fast_c``; ``e`` is its
    temperature against ``reference_c`` where ``usable`` (and both are finite).
    """
    use = usable & np.isfinite(face_c) & np.isfinite(reference_c)
    _, (sum4,), _ = stage_errors(tiled_params(wire, grid=shares.size), face_c, reference_c,
                                 (use,), rate_hz, shares.size, fast=(fast_c, shares))
    return np.asarray(sum4.sum(axis=(1, 2)), dtype=np.float64)


def best_share(shares: FloatArray, costs: FloatArray) -> float | None:
    """Return the share of least cost (module docstring), None if the costs cannot tell.

    ``shares`` evenly spaced, at least 3; ``costs`` sums of e^4. None: a cost not finite, or
    their spread below FLAT_COST of the largest.
    """
    if shares.size < 3 or costs.shape != shares.shape:
        raise ValueError(f'best_share needs 3 or more shares and a cost each, got '
                         f'{shares.size} and {costs.shape}')
    if not np.all(np.isfinite(costs)) or float(np.ptp(costs)) <= FLAT_COST * float(
            np.max(costs)):
        return None
    best, _ = grid_minimum(shares[:, None, None], np.sqrt(costs)[:, None, None])
    return float(best[0, 0])


def _local(share: float) -> FloatArray:
    return np.linspace(max(0.0, share - LOCAL_HALF_WIDTH),
                       min(FAST_PELTIER_SHARE, share + LOCAL_HALF_WIDTH), LOCAL_POINTS)


def fit_wire_and_share(face_c: npt.ArrayLike, fast_c: npt.ArrayLike,
                       reference_c: npt.ArrayLike, usable: npt.ArrayLike, prior: WireParams,
                       rate_hz: float) -> ShareFit:
    """Fit the wire stage and the fast Peltier share together (module docstring).

    ``face_c`` is eq. 23's face over the recording, ``fast_c`` its :func:`fast_part`, both
    (n, axes, segs); the other arguments are :func:`~.wire_fit.fit_wire`'s.
    """
    face = np.asarray(face_c, dtype=np.float64)
    fast = np.asarray(fast_c, dtype=np.float64)
    ref = np.asarray(reference_c, dtype=np.float64)
    use = np.asarray(usable, dtype=bool)
    if fast.shape != face.shape:
        raise ValueError(f'fast_c must have the shape of face_c {face.shape}, got {fast.shape}')
    share = FAST_PELTIER_SHARE
    fit = fit_wire(face + share * fast, ref, use, prior, rate_hz, quality=False)
    coarse = np.linspace(0.0, FAST_PELTIER_SHARE, SHARE_GRID_POINTS)
    guess = best_share(coarse, share_costs(face, fast, ref, use, fit.params, rate_hz, coarse))
    if guess is None:
        return ShareFit(with_quality(fit, face + share * fast, ref, use, prior, rate_hz), share,
                        ShareFitMethod.PRIOR, 0)
    rounds = 0
    last: tuple[float, float] | None = None     # the round before's (share, found)
    while True:
        grid = _local(guess)
        found = best_share(grid, share_costs(face, fast, ref, use, fit.params, rate_hz, grid))
        found = guess if found is None else found
        if abs(found - share) < max(SHARE_TOLERANCE * share, SHARE_TOLERANCE_MIN):
            share = found
            break
        if rounds == SHARE_ROUNDS:
            break
        following = found
        if last is not None and rounds < SHARE_ROUNDS - 1:
            # The secant's fixed point of share -> found, where the two rounds show a clear
            # contraction, moved at most LOCAL_HALF_WIDTH past the share found (a ratio
            # near 1 from two tiny moves would throw it far) and not on the last refit.
            ratio = (found - last[1]) / (share - last[0])
            if SECANT_RATIOS[0] < ratio < SECANT_RATIOS[1]:
                leap = (found - ratio * share) / (1.0 - ratio) - found
                following = min(max(found + max(-LOCAL_HALF_WIDTH, min(LOCAL_HALF_WIDTH, leap)),
                                    0.0), FAST_PELTIER_SHARE)
        last = (share, found)
        share = guess = following
        fit = fit_wire(face + share * fast, ref, use, prior, rate_hz, start=fit, quality=False)
        rounds += 1
    edge = share <= 0.0 or share >= FAST_PELTIER_SHARE
    fit = with_quality(fit, face + share * fast, ref, use, prior, rate_hz)
    return ShareFit(fit, float(share), ShareFitMethod.BOUNDED if edge else ShareFitMethod.FITTED,
                    rounds)
