"""Array type aliases of the core, written once: per-segment arrays and their codes."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

#: Temperatures, voltages, parameters: float64.
FloatArray = npt.NDArray[np.float64]
#: Masks (valid, usable, fitted).
BoolArray = npt.NDArray[np.bool_]
#: Counts (samples, hold steps): int64.
CountArray = npt.NDArray[np.int64]
#: Enum codes (status, failure reasons, methods): uint8.
CodeArray = npt.NDArray[np.uint8]
