"""The cycles' stamps: when the kernel took the frame that completed a cycle's newest report.

Not when the control thread got to it: a driver descheduled (a loaded machine, a process
just started) handles a backlog of frames late and in a burst, and stamps taken then lag
the readings (and the sim's truth, stamped as the sim sends the reports) by the time it
was away. python-can's timestamp is the kernel receive time on udp_multicast and socketcan
(SO_TIMESTAMPNS), the send time on virtual. A cycle without reports (a silent bus) is
stamped when it closed. Stamps are not forced to increase: a cycle closed on the clock can
precede one completed by a frame that had waited since before it, and each says when its
own readings were in.

Under use_sim_time the same frame is stamped with the simulated time of the PWM period
that sent it: the sim publishes each period's /clock just before its frames, so that is
the newest /clock the sim had published when the kernel took the frame
(:class:`ClockHistory`, fed from ``/clock`` by ros/clock_feed.py). Exact at any rate
factor and through a backlog; without a /clock older than the frame, the time the cycle
closed. The /clock's source timestamps and the frames' receive times are compared as one
clock: the sim and the driver on one machine, as the sim is run.
"""

from __future__ import annotations

import collections
import time
from collections.abc import Callable

import can

from ted_array_driver.core.cycle_state import CycleState

#: Frames whose receive times are kept (~1 s of a classic bus at 50 Hz, 12 boards).
FRAMES_KEPT = 4096
#: A frame's kernel receive time further than this from its handling is none, s (an
#: interface that does not timestamp, or a clock step).
MAX_WAIT_S = 5.0
#: /clock messages kept: 3.4 s of the sim at 3x real time (200 Hz of simulated time).
CLOCKS_KEPT = 2048


class ClockHistory:
    """The simulated times /clock gave, by when their publisher sent them (system clock)."""

    def __init__(self, kept: int = CLOCKS_KEPT) -> None:
        self._sent_ns: collections.deque[int] = collections.deque(maxlen=kept)
        self._sim_ns: collections.deque[int] = collections.deque(maxlen=kept)

    def add(self, sent_ns: int, sim_ns: int) -> None:
        """Keep one /clock message: its source timestamp and the time it carries, ns."""
        if self._sent_ns and sent_ns < self._sent_ns[-1]:
            return                  # out of order (a clock step, another publisher): skip it
        self._sent_ns.append(sent_ns)
        self._sim_ns.append(sim_ns)

    def at(self, system_ns: int) -> int | None:
        """Return the simulated time of the newest /clock sent at or before ``system_ns``.

        None if every one kept was sent after it (or none is kept).
        """
        # Newest first: the frame asked about is nearly always within the last few.
        for k in range(len(self._sent_ns) - 1, -1, -1):
            if self._sent_ns[k] <= system_ns:
                return self._sim_ns[k]
        return None


class CycleStamps:
    """The stamp of each cycle's messages; both methods on the control thread."""

    def __init__(self) -> None:
        # Handling time (monotonic, what the core's cycles carry) -> kernel receive time
        # (monotonic), of the frames taken last.
        self._received: dict[float, float] = {}
        self._order: collections.deque[float] = collections.deque()

    def took(self, msg: can.Message | None) -> float:
        """Return now (monotonic, s): the handling time of ``msg``, whose receive time it keeps.

        msg: the frame just received, or None.
        """
        now = time.monotonic()
        if msg is not None:
            waited_s = time.time() - msg.timestamp
            self._received[now] = now - waited_s if 0.0 < waited_s < MAX_WAIT_S else now
            self._order.append(now)
            if len(self._order) > FRAMES_KEPT:
                self._received.pop(self._order.popleft(), None)
        return now

    def stamp_ns(self, s: CycleState, clock_offset_ns: int,
                 sim_time_at: Callable[[int], int | None] | None = None) -> int:
        """Return the stamp of cycle ``s``, ns on the node's clock (never negative).

        clock_offset_ns: the node's clock less the monotonic one, read back to back.
        sim_time_at: under use_sim_time, the simulated time at a system time, both ns
        (:meth:`ClockHistory.at`). A receive time maps to sim time by the offset only if
        sim time runs with the monotonic clock, which at a rate factor of 3 it does not;
        without that mapping, the time the cycle closed.
        """
        time_s = self._received.get(s.time_s, s.time_s)
        if sim_time_at is not None:
            system_ns = int(time_s * 1e9) + time.time_ns() - time.monotonic_ns()
            sim_ns = sim_time_at(system_ns)
            if sim_ns is not None:
                return max(0, sim_ns)
            time_s = s.time_s
        return max(0, int(time_s * 1e9) + clock_offset_ns)
