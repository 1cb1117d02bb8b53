"""The cycles' stamps: when the kernel took the frame that completed a cycle's newest report.

Not when the control thread got to it: a driver descheduled (a loaded machine, a process
just started) handles a backlog of frames late and in a burst, and stamps taken then lag
the readings (and the sim's truth, stamped as the sim sends the reports) by the time it
was away. python-can's timestamp is the kernel receive time on udp_multicast and socketcan
(SO_TIMESTAMPNS), the send time on virtual. A cycle without reports (a silent bus) is
stamped when it closed, and so is every cycle under use_sim_time (stamp_ns). Stamps are
not forced to increase: a cycle closed on the clock can precede one completed by a frame
that had waited since before it, and each says when its own readings were in.
"""

from __future__ import annotations

import collections
import time

import can

from ted_array_driver.core.cycle_state import CycleState

#: Frames whose receive times are kept (~1 s of a classic bus at 50 Hz, 12 boards).
FRAMES_KEPT = 4096
#: A frame's kernel receive time further than this from its handling is none, s (an
#: interface that does not timestamp, or a clock step).
MAX_WAIT_S = 5.0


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

    def stamp_ns(self, s: CycleState, clock_offset_ns: int, received: bool = True) -> int:
        """Return the stamp of cycle ``s``, ns on the node's clock (never negative).

        clock_offset_ns: the node's clock less the monotonic one, read back to back.
        received: stamp with the receive time; False, with the time the cycle closed. A
        receive time maps to the node's clock by the offset now only if that clock runs
        with the monotonic one: sim time at a rate factor of 3 moves 3 s in a second of
        backlog, and its own stamps (the sim's /clock as the driver took it) say when.
        """
        time_s = self._received.get(s.time_s, s.time_s) if received else s.time_s
        return max(0, int(time_s * 1e9) + clock_offset_ns)
