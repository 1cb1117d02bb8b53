"""Segment status of an estimate, and how long a gap in a segment's readings is bridged.

Shared by every dynamic estimator (:mod:`.arx`, :mod:`.thermal`). A sample of a segment is
usable when its ``valid`` flag is set and V_S, P, Q and T_C are finite. A segment that misses
samples is propagated by its model with its last usable V_S held (status ``HELD``,
``hold_steps`` counting the missed samples) for at most ``max_hold_s``; beyond, its estimate
is NaN (status ``INVALID``), but the model keeps running underneath for up to
``max_bridge_s``: a usable sample within that resumes the segment from its propagated state,
a later one re-initialises it from the static estimate. Never-initialised segments are
``INVALID``.

Why resume, and why ``max_bridge_s`` = 2 s: eq. 5 is exact at steady state only; in a
transient it misses the part of the response still to come (the wire lags the TED, and after
a cooling step eq. 5 reads far below the wire), and an estimate that reads low makes the
controller heat. The propagated state carries the transient; what it lacks is the V_S of the
gap, so its error grows with the gap, while that of eq. 5 shrinks as the plant settles, with
the slow time constant of the TED. The two cross near one time constant (README, Faults and
safety, measures both): hence about one tau.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

#: Longest gap bridged by holding the last valid V_S, s.
DEFAULT_MAX_HOLD_S = 0.1
#: Longest gap after which a segment resumes from its propagated state, s: about one time
#: constant tau of eq. 20 (module docstring).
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


OK = np.uint8(SegmentStatus.OK)
HELD = np.uint8(SegmentStatus.HELD)
INVALID = np.uint8(SegmentStatus.INVALID)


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
