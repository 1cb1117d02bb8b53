"""The worst-case bus load of a configuration: every periodic frame, with bit stuffing.

Frame lengths, formats and the set of frames of each profile come from the frame-layout
table (:mod:`ted_array_driver.core.protocol.spec`).
"""

from __future__ import annotations

from typing import NamedTuple

from ted_array_driver.core.errors import ProtocolError
from ted_array_driver.core.geometry import AXES
from ted_array_driver.core.protocol.spec import (
    BOARD_CONTROL,
    FD_LENGTHS,
    FRAMES,
    HOST_HEARTBEAT,
    MAX_BOARDS,
    Profile,
)
from ted_array_driver.core.protocol.values import check_int

__all__ = [
    'BusLoad', 'FrameLoad', 'bus_load', 'classic_frame_bits', 'fd_frame_bits', 'frame_time_s',
]


def classic_frame_bits(payload_bytes: int) -> int:
    """Worst-case bit times of a classic frame with an 11-bit id, incl. stuffing and IFS.

    55 + 10 n: 47 + 8 n bits plus worst-case stuff bits, with the 3-bit interframe space
    (135 for 8 bytes).
    """
    check_int('payload_bytes', payload_bytes, 0, 8)
    return 55 + 10 * payload_bytes


def fd_frame_bits(payload_bytes: int) -> tuple[int, int]:
    """Worst-case (nominal-rate, data-rate) bit times of a CAN FD frame, 11-bit id, BRS.

    ISO 11898-1: arbitration SOF+ID+RRS+IDE+FDF+res+BRS = 17 bits + floor(16/4) stuff bits
    at the nominal rate; ESI + DLC (5) + 8n data bits + floor((5+8n)/4) dynamic stuff bits
    + stuff count 4 + CRC (17 bits for n <= 16, else 21) + ceil((4+CRC)/4) fixed stuff bits
    + CRC delimiter at the data rate; ACK 2 + EOF 7 + IFS 3 at the nominal rate.
    """
    if payload_bytes not in FD_LENGTHS:
        raise ProtocolError(f'{payload_bytes} is not a CAN FD payload length')
    crc = 17 if payload_bytes <= 16 else 21
    stuffable = 5 + 8 * payload_bytes
    data_bits = stuffable + stuffable // 4 + 4 + crc + -(-(4 + crc) // 4) + 1
    nominal_bits = 17 + 16 // 4 + 2 + 7 + 3
    return nominal_bits, data_bits


def frame_time_s(payload_bytes: int, fd: bool = False, nominal_bitrate: float = 1e6,
                 data_bitrate: float = 5e6, bitrate_switch: bool = True) -> float:
    """Worst-case time one frame occupies the bus, s (stuffing and interframe space incl.)."""
    if not nominal_bitrate > 0 or not data_bitrate > 0:
        raise ProtocolError('bit rates must be positive')
    if not fd:
        return classic_frame_bits(payload_bytes) / nominal_bitrate
    nominal_bits, data_bits = fd_frame_bits(payload_bytes)
    return nominal_bits / nominal_bitrate + data_bits / (
        data_bitrate if bitrate_switch else nominal_bitrate)


class FrameLoad(NamedTuple):
    """Bus time taken by one kind of frame (all boards together)."""

    name: str
    fd: bool
    payload_bytes: int
    rate_hz: float           #: frames per second, all boards
    frame_time_s: float      #: worst-case bus time of one frame
    fraction: float          #: share of the bus time


class BusLoad(NamedTuple):
    """Worst-case bus load: the fraction of bus time in use and its breakdown."""

    fraction: float
    frames_per_s: float
    frames: tuple[FrameLoad, ...]

    def table(self) -> str:
        """Return the breakdown as a Markdown table."""
        rows = ['| frame | format | bytes | frames/s | us/frame | load |',
                '| --- | --- | ---: | ---: | ---: | ---: |']
        for f in self.frames:
            rows.append(f'| {f.name} | {"FD+BRS" if f.fd else "classic"} | '
                        f'{f.payload_bytes} | {f.rate_hz:g} | {f.frame_time_s * 1e6:.1f} | '
                        f'{100 * f.fraction:.2f} % |')
        rows.append(f'| **total** | | | {self.frames_per_s:g} | | '
                    f'**{100 * self.fraction:.2f} %** |')
        return '\n'.join(rows)


def bus_load(boards: int = AXES, report_rate_hz: float = 50.0,
             profile: Profile = Profile.CLASSIC, nominal_bitrate: float = 1e6,
             data_bitrate: float = 5e6, heartbeat_rate_hz: float = 50.0,
             control_rate_hz: float = 1.0) -> BusLoad:
    """Compute the worst-case load of every periodic frame of ``boards`` boards.

    Reports and duty commands at ``report_rate_hz`` per board, the heartbeat at
    ``heartbeat_rate_hz``, BOARD_CONTROL at ``control_rate_hz`` per board; bit times with
    worst-case stuffing (:func:`classic_frame_bits`, :func:`fd_frame_bits`), CAN FD frames
    with bit-rate switch to ``data_bitrate``.
    """
    check_int('boards', boards, 1, MAX_BOARDS)
    rate_hz = {HOST_HEARTBEAT.name: heartbeat_rate_hz,
               BOARD_CONTROL.name: boards * control_rate_hz}
    # The heartbeat and control first (as they are budgeted), then the frames of each report.
    layouts = sorted((f for f in FRAMES if profile in f.profiles),
                     key=lambda f: f.name not in rate_hz)
    frames = []
    for layout in layouts:
        rate = rate_hz.get(layout.name, boards * report_rate_hz)
        t = frame_time_s(layout.length, layout.fd, nominal_bitrate, data_bitrate)
        frames.append(FrameLoad(layout.name, layout.fd, layout.length, rate, t, rate * t))
    return BusLoad(sum(f.fraction for f in frames), sum(f.rate_hz for f in frames),
                   tuple(frames))
