"""Frame-level faults between the emulated boards and the bus.

Loss, duplication, reordering, delay, corruption: what a marginal cable, a busy gateway or
a firmware bug does to frames.

Pure and seeded: ``submit`` the frames a board sends at a (sim or wall) time, collect the
ones ``due`` at a later time. With every probability 0 and no latency it passes frames
through unchanged and in order.
"""

from __future__ import annotations

import collections
import heapq
import itertools
from dataclasses import dataclass

import numpy as np
from can import Message

from ted_array_driver.core.checks import require_range


@dataclass(frozen=True)
class LinkFaults:
    """Probabilities per frame, and delays in seconds.

    drop: frame lost. duplicate: frame sent twice. reorder: frame held back behind the next
    ones by up to ``reorder_s``. corrupt: one random payload bit flipped (a fault CAN's own
    CRC would not see: the corruption happened before the controller). latency_s: constant
    delay added to every frame.
    """

    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    reorder_s: float = 0.02
    corrupt: float = 0.0
    latency_s: float = 0.0

    def __post_init__(self) -> None:
        require_range(self, ('drop', 'duplicate', 'reorder', 'corrupt'), 0.0, 1.0,
                      error=ValueError)
        require_range(self, ('reorder_s', 'latency_s'), 0.0, error=ValueError)

    @property
    def active(self) -> bool:
        """Whether any fault is configured."""
        return any((self.drop, self.duplicate, self.reorder, self.corrupt, self.latency_s))


class FaultyLink:
    """A seeded queue of frames with the configured faults applied.

    Frames leave in the order of (due time, submission). Without faults that is the order
    they were submitted in, so while no fault is configured and nothing is delayed, frames
    skip the priority queue: they wait in submission batches (the fast path, the same
    order as the queue would give).
    """

    def __init__(self, faults: LinkFaults | None = None, seed: int = 0) -> None:
        self.faults = faults or LinkFaults()
        self._rng = np.random.default_rng(np.random.SeedSequence([seed, 0x11C]))
        self._queue: list[tuple[float, int, Message]] = []
        self._order = itertools.count()
        # Fast path: (time, frames) batches in submission order, with non-decreasing times;
        # only ever used while the queue is empty.
        self._batches: collections.deque[tuple[float, list[Message]]] = collections.deque()
        self.dropped = 0
        self.duplicated = 0
        self.reordered = 0
        self.corrupted = 0

    def submit(self, frames: list[Message], time_s: float) -> None:
        """Queue the frames sent at ``time_s``."""
        f = self.faults
        active = f.active
        if not active and not self._queue and (
                not self._batches or self._batches[-1][0] <= time_s):
            self._batches.append((time_s, list(frames)))
            return
        self._flush_batches()
        for msg in frames:
            if not active:
                self._push(time_s, msg)
                continue
            u = self._rng.random(4)
            if u[0] < f.drop:
                self.dropped += 1
                continue
            if u[1] < f.corrupt and len(msg.data):
                msg = _flip_bit(msg, int(self._rng.integers(8 * len(msg.data))))
                self.corrupted += 1
            at = time_s + f.latency_s
            if u[2] < f.reorder:
                at += float(self._rng.uniform(0.0, f.reorder_s))
                self.reordered += 1
            self._push(at, msg)
            if u[3] < f.duplicate:
                self._push(at, msg)
                self.duplicated += 1

    def due(self, time_s: float) -> list[Message]:
        """Return the frames whose time has come, in the order they reach the bus."""
        out: list[Message] = []
        batches = self._batches
        while batches and batches[0][0] <= time_s:
            out += batches.popleft()[1]
        while self._queue and self._queue[0][0] <= time_s:
            out.append(heapq.heappop(self._queue)[2])
        return out

    def _push(self, at_s: float, msg: Message) -> None:
        heapq.heappush(self._queue, (at_s, next(self._order), msg))

    def _flush_batches(self) -> None:
        """Move the fast path's batches into the queue (they are older than what follows)."""
        while self._batches:
            at_s, frames = self._batches.popleft()
            for msg in frames:
                self._push(at_s, msg)


def _flip_bit(msg: Message, bit: int) -> Message:
    data = bytearray(msg.data)
    data[bit // 8] ^= 1 << (bit % 8)
    return replace_message(msg, bytes(data))


def replace_message(msg: Message, data: bytes) -> Message:
    """Return a copy of ``msg`` with other data bytes (same id, flags and length)."""
    return Message(arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                   is_fd=msg.is_fd, bitrate_switch=msg.bitrate_switch, data=data,
                   timestamp=msg.timestamp)


__all__ = ['FaultyLink', 'LinkFaults', 'replace_message']
