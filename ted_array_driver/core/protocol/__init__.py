"""The board protocol: one codec for every CAN frame between the host and the boards.

Used unchanged by the driver (encodes commands, decodes reports) and by the simulator's board
emulation (decodes commands, encodes reports), so the two cannot drift apart. The frame set,
the id scheme and every signal are specified in ``docs/protocol.md`` and written once, as a
table, in :mod:`.spec`; everything else is derived from that table, and so is
``config/ted_array.dbc`` (``scripts/gen_dbc.py``), which the tests use as the oracle of the
codec through cantools.

Modules: :mod:`.spec` (ids, limits, enums, the frame-layout table), :mod:`.values` (the
decoded values), :mod:`.codec` (:class:`Codec`, strict), :mod:`.batch` (many reports at
once with numpy, for the simulator), :mod:`.assembler` (:class:`ReportAssembler`),
:mod:`.bus_load`. ``python -m ted_array_driver.core.protocol`` prints the bus-load budget.
"""

from __future__ import annotations

from ted_array_driver.core.protocol.assembler import AssemblerCounts, ReportAssembler
from ted_array_driver.core.protocol.batch import ReportBatch
from ted_array_driver.core.protocol.bus_load import (
    BusLoad,
    FrameLoad,
    bus_load,
    classic_frame_bits,
    fd_frame_bits,
    frame_time_s,
)
from ted_array_driver.core.protocol.codec import Codec
from ted_array_driver.core.protocol.spec import (
    BOARD_CONTROL_ID,
    BOARD_MAX_DUTY,
    COMMAND_TIMEOUT_S,
    CURRENT_A_PER_RAW,
    DUTY_CMD_FD_ID,
    DUTY_CMD_ID,
    DUTY_PER_RAW,
    FRAMES,
    HEARTBEAT_ID,
    MASK_FLAGS,
    MAX_BOARDS,
    MAX_REPORT_DIVIDER,
    MIN_CURRENT_PULSE_S,
    OPEN_TED_CURRENT_A,
    OPEN_TED_PERIODS,
    OVERCURRENT_TRIP_A,
    REPORT_ID,
    REPORT_ID_STRIDE,
    SEEBECK_CUTOFF_V,
    SEEBECK_SAMPLE_TIME_S,
    SEEBECK_V_PER_RAW,
    TEDS_PER_BOARD,
    TEMP_C_PER_RAW,
    WATCHDOG_S,
    BoardFlag,
    FrameLayout,
    Profile,
    ReportPart,
    Signal,
    report_frame_id,
)
from ted_array_driver.core.protocol.values import (
    REPORT_PARTS_ALL,
    BoardControl,
    BoardReport,
    BoardStatus,
    DriveFrame,
    DutyCommand,
    Frame,
    HostHeartbeat,
    ReportFrame,
    SeebeckFrame,
    split_report,
    summary_flags,
)

__all__ = [
    'BOARD_CONTROL_ID', 'BOARD_MAX_DUTY', 'COMMAND_TIMEOUT_S', 'CURRENT_A_PER_RAW',
    'DUTY_CMD_FD_ID', 'DUTY_CMD_ID', 'DUTY_PER_RAW', 'FRAMES', 'HEARTBEAT_ID', 'MASK_FLAGS',
    'MAX_BOARDS', 'MAX_REPORT_DIVIDER', 'MIN_CURRENT_PULSE_S', 'OPEN_TED_CURRENT_A',
    'OPEN_TED_PERIODS', 'OVERCURRENT_TRIP_A', 'REPORT_ID', 'REPORT_ID_STRIDE',
    'REPORT_PARTS_ALL', 'SEEBECK_CUTOFF_V', 'SEEBECK_SAMPLE_TIME_S', 'SEEBECK_V_PER_RAW',
    'TEDS_PER_BOARD', 'TEMP_C_PER_RAW', 'WATCHDOG_S', 'AssemblerCounts', 'BoardControl',
    'BoardFlag', 'BoardReport', 'BoardStatus', 'BusLoad', 'Codec', 'DriveFrame',
    'DutyCommand', 'Frame', 'FrameLayout', 'FrameLoad', 'HostHeartbeat', 'Profile',
    'ReportAssembler', 'ReportBatch', 'ReportFrame', 'ReportPart', 'SeebeckFrame', 'Signal',
    'bus_load', 'classic_frame_bits', 'fd_frame_bits', 'frame_time_s', 'report_frame_id',
    'split_report', 'summary_flags',
]
