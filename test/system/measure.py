"""What the flood and soak tests and the system benchmarks measure, from outside the processes.

CPU time and resident memory from /proc (all threads of a process), kernel drops of a
process's UDP sockets (the udp_multicast CAN bus), a goal cycler publishing tendon goals
like a hand controller, and cycle accounting from the states the probe received.
Linux only, like the test namespace.
"""

from __future__ import annotations

import ctypes
import os
import socket
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

from hand import AXES, SystemHand, raise_priority  # noqa: F401 - re-exported
from ted_array_msgs.msg import ArrayState

#: Control cycles per second (the driver's estimation_rate_hz).
CYCLE_HZ = 50.0
#: python-can's udp_multicast port.
UDP_PORT = 43113
#: Segment fault bits that tell of a broken reading, channel or board. Not OVER_TEMPERATURE:
#: it marks heating refused at max_temp_c, the safety limit working (the driver does not
#: show it as a FAULT phase either), which goals driving segments hot may well meet.
CHANNEL_FAULTS = 0xFF & ~ArrayState.SEGMENT_FAULT_OVER_TEMPERATURE
_TICK_S = 1.0 / os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid``, all its threads, s."""
    with open(f'/proc/{pid}/stat') as stat:
        fields = stat.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) * _TICK_S


def rss_mb(pid: int) -> float:
    """Resident set size (VmRSS) of process ``pid``, MB."""
    with open(f'/proc/{pid}/status') as status:
        for line in status:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    raise ValueError(f'no VmRSS for {pid}')


def _udp_sockets(pid: int, port: int) -> dict[int, int]:
    """``pid``'s UDP sockets bound to ``port``: file descriptor -> kernel drop count."""
    inodes = {}
    for fd in os.listdir(f'/proc/{pid}/fd'):
        try:
            target = os.readlink(f'/proc/{pid}/fd/{fd}')
        except OSError:
            continue
        if target.startswith('socket:['):
            inodes[target[8:-1]] = int(fd)
    found = {}
    with open('/proc/net/udp') as table:
        for line in list(table)[1:]:
            fields = line.split()
            if fields[9] in inodes and int(fields[1].split(':')[1], 16) == port:
                found[inodes[fields[9]]] = int(fields[-1])
    return found


def udp_drops(pid: int, port: int = UDP_PORT) -> int:
    """Datagrams the kernel dropped for ``pid``'s UDP sockets on ``port`` (full buffer)."""
    return sum(_udp_sockets(pid, port).values())


_SYS_PIDFD_GETFD = 438          # x86_64 and aarch64 (asm-generic) alike
_IP_BLOCK_SOURCE = 38


def block_multicast_source(pid: int, group: str, source: str, port: int = UDP_PORT) -> int:
    """Make ``pid``'s udp_multicast sockets on ``group`` drop datagrams from ``source``.

    The kernel's per-socket source filter (IP_BLOCK_SOURCE), set from outside through a
    duplicate of the process's socket (pidfd_getfd, Linux >= 5.6; allowed for our own
    children): the process's code is not touched. Return the number of sockets filtered;
    raise OSError when the kernel refuses.
    """
    libc = ctypes.CDLL(None, use_errno=True)
    request = socket.inet_aton(group) + socket.inet_aton('0.0.0.0') + socket.inet_aton(source)
    pidfd = os.pidfd_open(pid)
    try:
        sockets = _udp_sockets(pid, port)
        for fd in sockets:
            copy = libc.syscall(_SYS_PIDFD_GETFD, pidfd, fd, 0)
            if copy < 0:
                code = ctypes.get_errno()
                raise OSError(code, f'pidfd_getfd of fd {fd} of {pid}: {os.strerror(code)}')
            with socket.socket(fileno=copy) as sock:
                sock.setsockopt(socket.IPPROTO_IP, _IP_BLOCK_SOURCE, request)
    finally:
        os.close(pidfd)
    return len(sockets)


class CpuMeter:
    """CPU use of a process between start() and stop(), % of one core."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self._cpu0 = self._t0 = 0.0

    def start(self) -> CpuMeter:
        self._cpu0, self._t0 = cpu_seconds(self.pid), time.monotonic()
        return self

    def stop(self) -> float:
        return 100.0 * (cpu_seconds(self.pid) - self._cpu0) / (time.monotonic() - self._t0)


class GoalCycler:
    """A hand controller: new goals for all 12 tendons every ``period_s``, on the topic.

    Each tendon steps through 0..8 hot segments, the tendons out of phase, so that at any
    time some heat, some cool and some hold.
    """

    def __init__(self, hand: SystemHand, period_s: float = 2.0) -> None:
        self.hand = hand
        self.period_s = period_s
        self.published = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name='goals')

    def goals(self, k: int) -> list[int]:
        return [(3 * k + 5 * a) % 9 for a in range(AXES)]

    def start(self) -> GoalCycler:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        k = 0
        while not self._stop.is_set():
            self.hand.set_goals(list(range(AXES)), self.goals(k))
            self.published += 1
            k += 1
            self._stop.wait(self.period_s)


def stamp_s(state: ArrayState) -> float:
    return state.header.stamp.sec + 1e-9 * state.header.stamp.nanosec


@dataclass(frozen=True)
class Cycles:
    """Control cycles over a window of received states.

    due: elapsed time (between the first and the last state's stamps, or on the boards'
    clock over the same window, where given: see soak.py) x 50 Hz. run: the
    driver's cycle counter advance. missed: due - run (negative: more cycles than due, e.g.
    a cycle closed early and its late boards' reports run as one more). published: states
    received in the window, gaps: cycle numbers within the range the probe never received.
    """

    elapsed_s: float
    due: float
    run: int
    published: int
    gaps: int

    @property
    def missed(self) -> float:
        return self.due - self.run

    @property
    def missed_fraction(self) -> float:
        return self.missed / self.due if self.due else 0.0


def cycles(seen: Sequence[tuple[int, float]], elapsed_s: float | None = None) -> Cycles:
    """Account the cycles of ``seen``: (cycle, stamp_s) of each state received, in order.

    elapsed_s: the window's length on the clock that makes cycles due (default: between
    the first and the last stamp).
    """
    if len(seen) < 2:
        return Cycles(0.0, 0.0, 0, len(seen), 0)
    (first, t0), (last, t1) = seen[0], seen[-1]
    elapsed_s = t1 - t0 if elapsed_s is None else elapsed_s
    run = last - first
    return Cycles(elapsed_s, elapsed_s * CYCLE_HZ, run, len(seen),
                  run + 1 - len({c for c, _ in seen}))
