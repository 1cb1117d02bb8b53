"""Per-segment least-squares helpers, vectorised over the leading time axis."""

from __future__ import annotations

import numpy as np

from ted_array_driver.core.arrays import BoolArray, FloatArray


def masked_sum(mask: BoolArray, *factors: FloatArray) -> FloatArray:
    product = factors[0]
    for factor in factors[1:]:
        product = product * factor
    return np.asarray(np.where(mask, product, 0.0).sum(axis=0), dtype=np.float64)


def solve_2x2(g11: FloatArray, g12: FloatArray, g22: FloatArray, h1: FloatArray,
               h2: FloatArray, rank_tolerance: float,
               ) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Solve [[g11, g12], [g12, g22]] x = [h1, h2] per segment; flag rank deficiency."""
    det = g11 * g22 - g12 * g12
    with np.errstate(invalid='ignore', divide='ignore'):
        conditioned = (g11 > 0.0) & (g22 > 0.0) & (det > rank_tolerance * g11 * g22)
        safe = np.where(conditioned, det, 1.0)
        x1 = np.where(conditioned, (g22 * h1 - g12 * h2) / safe, np.nan)
        x2 = np.where(conditioned, (g11 * h2 - g12 * h1) / safe, np.nan)
    return x1, x2, np.asarray(~conditioned, dtype=np.bool_)


def masked_span(mask: BoolArray, x: FloatArray) -> FloatArray:
    high = np.where(mask, x, -np.inf).max(axis=0)
    low = np.where(mask, x, np.inf).min(axis=0)
    return np.asarray(np.where(mask.any(axis=0), high - low, 0.0), dtype=np.float64)
