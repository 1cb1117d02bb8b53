"""The share of the Peltier work the wire's face gets at once, fitted with the wire stage.

:class:`~ted_array_driver.core.estimation.thermal.FastPeltier` passes ``share * e_ss * (Q -
Q_lp)`` to the face that drives the wire: the junctions' Peltier heat follows the current
at once, and the bottom face warms within tens of milliseconds of a reversal to cooling.
How much of it shows on the top face within the wire's lag is a property of the module:
light junction faces (the sim's even slab, the seed's numbers) pass ~0.15 of it, a module
whose alumina plates hold most of its heat capacity much less (the ``plates`` plant of
``ted_array_sim.experiments.estimators``: ~0.05; docs/physical_parameters.md). So
``calibrate`` fits one share per array, the module being the same under every segment:

1. the wire stage (:func:`~.wire_fit.fit_wire`) is fitted with the prior share;
2. the sum over the array of e^4 (the wire estimate against the reference) is evaluated at
   SHARE_GRID_POINTS shares over [0, FAST_PELTIER_SHARE] in one pass, the wire as fitted,
   and the minimum refined by a parabola through its neighbours (:func:`best_share`);
3. while that moves the share by more than SHARE_TOLERANCE, the wire is refitted with the
   new share and step 2 repeated on a finer grid around it, SHARE_ROUNDS times at most
   (the contact time and the share trade off: both set how soon the wire follows a
   reversal, so the wire fitted at one share pulls the next toward it).

The upper bound is the prior, the even slab's: heavier faces only lower the share. On the
sim's even-slab plants the excitation's e^4 keeps falling to ~0.2, where their goal runs
are worse (maximum 2.4 -> 2.6, 3.1 -> 3.3 degC): the bound holds them at 0.15. A recording
that cannot tell the shares apart (no Peltier work, no transients: every cost the same)
keeps the prior. On data from the model itself the share is recovered within 2%
(test/unit/test_fast_peltier_fit.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.arrays import BoolArray, FloatArray
from ted_array_driver.core.estimation.params import EstimatorParams
from ted_array_driver.core.estimation.thermal import FAST_PELTIER_SHARE, fast_peltier_face
from ted_array_driver.core.estimation.wire import WireParams, WireStage
from ted_array_driver.core.identification.wire_fit import WireFit, fit_wire

#: Shares tried in the first pass, evenly over [0, FAST_PELTIER_SHARE].
SHARE_GRID_POINTS = 7
#: The later passes: LOCAL_POINTS shares within LOCAL_HALF_WIDTH of the last (in the bounds).
LOCAL_POINTS = 5
LOCAL_HALF_WIDTH = 0.02
#: A share that moves less than this ends the rounds (the move taken, the wire kept).
SHARE_TOLERANCE = 0.002
#: Refits of the wire with a moved share, at most.
SHARE_ROUNDS = 4
#: Steps whose drives are built at once.
_BLOCK = 256


@dataclass(frozen=True, eq=False)
class ShareFit:
    """Result of :func:`fit_wire_and_share`.

    Attributes:
        wire: the wire stage's fit with ``share``.
        share: the fitted share, 0..FAST_PELTIER_SHARE (the bound: the prior, also kept
            where the recording cannot tell the shares apart).
        rounds: refits of the wire with a moved share (0: the prior's fit kept).
    """

    wire: WireFit
    share: float
    rounds: int


def fast_part(params: EstimatorParams, face_c: npt.ArrayLike,
              peltier_w: npt.ArrayLike) -> FloatArray:
    """Return ``e_ss (Q - Q_lp)`` over a sequence (n, axes, segs): the drive per unit share.

    The drive of :class:`FastPeltier` at a share s is ``face_c + s * fast_part`` (0 where the
    face is unknown).
    """
    face = np.asarray(face_c, dtype=np.float64)
    fast = fast_peltier_face(params, face, peltier_w, 1.0) - face
    return np.asarray(np.nan_to_num(fast, nan=0.0), dtype=np.float64)


def share_costs(face_c: FloatArray, fast: FloatArray, reference_c: FloatArray,
                usable: BoolArray, wire: WireParams, rate_hz: float,
                shares: FloatArray) -> FloatArray:
    """Return the sum of e^4 over the array at each share, (g,): one run of the wire stage.

    The stage runs ``g`` copies of the array stacked along the axes, copy k driven by
    ``face_c + shares[k] * fast``; ``e`` is its temperature against ``reference_c`` where
    ``usable`` (and both are finite).
    """
    grid = int(shares.size)
    n, axes, segs = face_c.shape
    tiled = WireParams(*(np.tile(getattr(wire, name), (grid, 1)) for name in (
        'contact_time_s', 'latent_temp_k', 'mf_c', 'ms_c', 'as_c', 'af_c')))
    stage = WireStage(tiled, rate_hz)
    scale = np.repeat(shares, axes)[None, :, None]
    use = usable & np.isfinite(face_c) & np.isfinite(reference_c)
    temps = np.empty((_BLOCK, grid * axes, segs))
    total = np.zeros(grid)
    for start in range(0, n, _BLOCK):
        stop = min(n, start + _BLOCK)
        drives = np.tile(face_c[start:stop], (1, grid, 1)) + scale * np.tile(
            fast[start:stop], (1, grid, 1))
        for k in range(stop - start):
            temps[k] = stage.step(drives[k]).temp_c
        err = temps[:stop - start].reshape(-1, grid, axes, segs) - reference_c[start:stop, None]
        err = np.where(use[start:stop, None], np.nan_to_num(err), 0.0)
        err *= err
        total += (err * err).sum(axis=(0, 2, 3))
    return total


def best_share(shares: FloatArray, costs: FloatArray) -> float | None:
    """Return the share of least cost (a parabola's vertex inside the grid), None if flat."""
    if not np.all(np.isfinite(costs)) or float(np.ptp(costs)) <= 1e-9 * float(np.max(costs)):
        return None
    best = int(np.argmin(costs))
    if best in (0, shares.size - 1):
        return float(shares[best])
    low, mid, high = costs[best - 1], costs[best], costs[best + 1]
    step = float(shares[1] - shares[0])
    curvature = low - 2.0 * mid + high
    shift = 0.5 * step * (low - high) / curvature if curvature > 0.0 else 0.0
    return float(shares[best]) + float(np.clip(shift, -step, step))


def fit_wire_and_share(face_c: npt.ArrayLike, fast: npt.ArrayLike, reference_c: npt.ArrayLike,
                       usable: npt.ArrayLike, prior: WireParams, rate_hz: float) -> ShareFit:
    """Fit the wire stage and the fast Peltier share together (module docstring).

    ``face_c`` is eq. 23's face over the recording, ``fast`` its :func:`fast_part`, both
    (n, axes, segs); the other arguments are :func:`~.wire_fit.fit_wire`'s.
    """
    face = np.asarray(face_c, dtype=np.float64)
    part = np.asarray(fast, dtype=np.float64)
    ref = np.asarray(reference_c, dtype=np.float64)
    use = np.asarray(usable, dtype=bool)
    if part.shape != face.shape:
        raise ValueError(f'fast must have the shape of face_c {face.shape}, got {part.shape}')
    grid = np.linspace(0.0, FAST_PELTIER_SHARE, SHARE_GRID_POINTS)
    share = FAST_PELTIER_SHARE
    fit = fit_wire(face + share * part, ref, use, prior, rate_hz)   # checks the shapes
    rounds = 0
    while True:
        found = best_share(grid, share_costs(face, part, ref, use, fit.params, rate_hz, grid))
        if found is None:
            break
        if abs(found - share) < SHARE_TOLERANCE or rounds == SHARE_ROUNDS:
            share = found                       # a last small move, the wire kept
            break
        share = found
        fit = fit_wire(face + share * part, ref, use, prior, rate_hz)
        rounds += 1
        grid = np.linspace(max(0.0, share - LOCAL_HALF_WIDTH),
                           min(FAST_PELTIER_SHARE, share + LOCAL_HALF_WIDTH), LOCAL_POINTS)
    return ShareFit(fit, float(share), rounds)
