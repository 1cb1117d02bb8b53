"""The simulated hand below the bus: plant, twelve boards' firmware, the link, the codec.

:class:`Simulation` is what the sim node runs against a python-can bus, and what in-process
tests and benchmarks run directly against the driver core (frames handed over as
``can.Message`` objects, no bus, deterministic). One :meth:`Simulation.step` is one 5 ms
PWM period of every board; host frames delivered before it act from that period on.
"""

from __future__ import annotations

import math
from dataclasses import replace

from can import Message

from ted_array_driver.core.errors import ProtocolError
from ted_array_driver.core.geometry import SEGMENTS_PER_AXIS, ArrayShape
from ted_array_driver.core.protocol import (
    BOARD_CONTROL_ID,
    DUTY_CMD_FD_ID,
    DUTY_CMD_ID,
    MAX_BOARDS,
    BoardReport,
    Codec,
    Profile,
    ReportBatch,
)
from ted_array_sim.firmware import BoardFirmware, Fault, FirmwareParams
from ted_array_sim.link import FaultyLink, LinkFaults
from ted_array_sim.physics.plant import Plant, PlantParams


def addressed_board(arbitration_id: int) -> int | None:
    """Return the board a host frame id is addressed to (None for broadcasts/others)."""
    for base in (DUTY_CMD_ID, DUTY_CMD_FD_ID, BOARD_CONTROL_ID):
        if base <= arbitration_id < base + MAX_BOARDS:
            return arbitration_id - base
    return None


class Simulation:
    """Plant + firmware of ``axes`` boards + a faulty link, speaking the real protocol."""

    def __init__(self, axes: int = 12, profile: Profile = Profile.CLASSIC, seed: int = 1,
                 spread: float = 0.1, plant_params: PlantParams | None = None,
                 firmware_params: FirmwareParams | None = None,
                 link_faults: LinkFaults | None = None,
                 initial_temp_c: float | None = None) -> None:
        self.shape = ArrayShape(axes, SEGMENTS_PER_AXIS)
        self.profile = profile
        self.codec = Codec(axes, profile)
        self.plant = Plant(plant_params, self.shape, seed=seed, spread=spread,
                           initial_temp_c=initial_temp_c)
        self.firmware = BoardFirmware(self.plant, profile, firmware_params, seed=seed,
                                      shape=self.shape)
        self.link = FaultyLink(link_faults, seed=seed)
        self.rejected_frames = 0
        self._last_batch: ReportBatch | None = None
        self._last_reports: list[BoardReport] | None = None

    @property
    def time_s(self) -> float:
        """Simulated time, s."""
        return self.plant.time_s

    @property
    def last_reports(self) -> list[BoardReport]:
        """The reports sent in the last period in which any board sent one ([] before)."""
        if self._last_reports is None:
            batch = self._last_batch
            self._last_reports = [] if batch is None else batch.to_reports()
        return self._last_reports

    def deliver(self, msg: Message) -> None:
        """Hand one frame from the bus to the boards (invalid ones are rejected and counted)."""
        try:
            frame = self.codec.decode(msg)
        except ProtocolError:
            board = addressed_board(msg.arbitration_id)
            if board is not None:
                self.rejected_frames += 1
                self.firmware.reject(board)
            return
        self.firmware.receive(frame, self.plant.time_s)

    def step(self) -> list[Message]:
        """Advance one PWM period; return the frames that reach the bus during it."""
        batch = self.firmware.step_batch()
        now = self.plant.time_s
        if batch is not None and batch.size:
            self._last_batch = batch
            self._last_reports = None           # built from the batch when asked for
            self.link.submit(self.codec.encode_reports(batch), now)
        return self.link.due(now)

    def run(self, seconds: float) -> list[Message]:
        """Advance ``seconds`` of simulated time; return every frame sent meanwhile."""
        out: list[Message] = []
        for _ in range(int(math.ceil(seconds / self.plant.PWM_PERIOD_S - 1e-9))):
            out.extend(self.step())
        return out

    def inject(self, fault: Fault, axis: int | None, ted: int | None, value: float,
               duration_s: float) -> None:
        """Inject a board or link fault (``duration_s`` 0 = until cleared)."""
        until = math.inf if duration_s <= 0.0 else self.plant.time_s + duration_s
        if fault is Fault.CORRUPT_FRAMES:
            self.link.faults = replace(self.link.faults, corrupt=value)
        elif fault is Fault.LATENCY:
            self.link.faults = replace(self.link.faults, latency_s=value)
        else:
            if fault is Fault.NONE:
                self.link.faults = LinkFaults()
            self.firmware.inject(fault, axis, ted, value, until)

