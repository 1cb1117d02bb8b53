"""The board protocol: one codec for every CAN frame between the host and the boards.

Used unchanged by the driver (encodes commands, decodes reports) and by the simulator's board
emulation (decodes commands, encodes reports), so the two cannot drift apart. The frame set,
the id scheme and every signal are specified in ``docs/protocol.md`` and written once, as a
table, in :mod:`.spec`; everything else is derived from that table, and so is
``config/ted_array.dbc`` (``scripts/gen_dbc.py``), which the tests use as the oracle of the
codec through cantools.

Modules: :mod:`.spec` (ids, limits, enums, the frame-layout table), :mod:`.values` (the
decoded values), :mod:`.codec` (:class:`Codec`, strict; its decoders in :mod:`.decoders`),
:mod:`.batch` (many reports at once with numpy, for the simulator), :mod:`.assembler`
(:class:`ReportAssembler`), :mod:`.bus_budget` (:func:`bus_load`).
``python -m ted_array_driver.core.protocol`` prints the bus-load budget.
"""

from __future__ import annotations

from ted_array_driver.core.protocol import assembler, batch, bus_budget, codec, spec, values
from ted_array_driver.core.protocol.assembler import *  # noqa: F403 - the package API
from ted_array_driver.core.protocol.batch import *  # noqa: F403 - the package API
from ted_array_driver.core.protocol.bus_budget import *  # noqa: F403 - the package API
from ted_array_driver.core.protocol.codec import *  # noqa: F403 - the package API
from ted_array_driver.core.protocol.spec import *  # noqa: F403 - the package API
from ted_array_driver.core.protocol.values import *  # noqa: F403 - the package API

__all__: list[str] = []
__all__ += spec.__all__
__all__ += values.__all__
__all__ += codec.__all__
__all__ += batch.__all__
__all__ += assembler.__all__
__all__ += bus_budget.__all__
