"""The CAN bus as the driver uses it: opening, sending, receiving, reopening with back-off.

Any python-can interface works: ``socketcan`` on ``can0`` on the robot, ``virtual`` for both
nodes in one process, ``udp_multicast`` across processes inside a private network namespace
(``scripts/in_netns.sh``). :class:`CanLink` counts every failure, never retries a stale
frame, and closes and reopens a bus that keeps failing (bus-off), backing off while the
failure lasts. It has no thread and no clock of its own: the caller's thread drives it.
"""

from __future__ import annotations

import logging
import math
import socket
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import can

from ted_array_driver.core.config import CanConfig

_log = logging.getLogger(__name__)

#: Receive buffer asked for on udp_multicast sockets (the kernel doubles it): about 1,250
#: datagrams, ~290 ms of the bus's own traffic, so a reader descheduled for a while loses
#: nothing, but only ~30 ms of a 10x flood, so a reader that cannot keep up loses old frames
#: instead of acting on a backlog.
UDP_RECEIVE_BUFFER_BYTES = 512 * 1024
#: Consecutive failed send batches (or failed reads) after which the bus is reopened.
REOPEN_AFTER_FAILURES = 20
#: While the failures last (bus-off), reopens back off: from this, doubling, to the next, s.
REOPEN_BACKOFF_MIN_S = 0.2
REOPEN_BACKOFF_MAX_S = 3.2
#: A failure is logged at most this often, s (a failing bus fails on every frame).
FAILURE_LOG_INTERVAL_S = 1.0
#: Send timeout of one frame, s: a full transmit queue must not stall the control cycle.
SEND_TIMEOUT_S = 0.002


def open_bus(interface: str, channel: str, fd: bool = False, bitrate: int | None = None,
             data_bitrate: int | None = None) -> can.BusABC:
    """Open a python-can bus; raise can.CanError (or ValueError) with python-can's reason."""
    kwargs: dict[str, Any] = {'interface': interface, 'channel': channel}
    if fd:
        kwargs['fd'] = True
    if interface in ('udp_multicast', 'virtual'):
        kwargs['receive_own_messages'] = False
    elif bitrate is not None and interface != 'socketcan':
        # socketcan's bitrate is the kernel's (ip link set can0 type can bitrate ...).
        kwargs['bitrate'] = bitrate
        if fd and data_bitrate is not None:
            kwargs['data_bitrate'] = data_bitrate
    bus = can.Bus(**kwargs)
    if interface == 'udp_multicast':
        sock = getattr(getattr(bus, '_multicast', None), '_socket', None)
        if isinstance(sock, socket.socket):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RECEIVE_BUFFER_BYTES)
    return bus


class BusFactory(Protocol):
    """What opens the link's bus: :func:`open_bus`, or a test's wrapper around it."""

    def __call__(self, interface: str, channel: str, fd: bool = False,
                 bitrate: int | None = None, data_bitrate: int | None = None) -> can.BusABC:
        ...


def is_frame_error(exc: BaseException) -> bool:
    """Whether a receive error concerns one frame that arrived rather than the bus.

    python-can chains the OSError of a failed read to the CanOperationError it raises
    (socketcan, udp_multicast); a datagram that udp_multicast cannot turn into a frame raises
    it from the unpacker's error instead. That frame is lost, the bus is fine: no back-off,
    and no step towards reopening it.
    """
    cause = exc.__cause__
    return (isinstance(exc, can.CanOperationError) and cause is not None
            and not isinstance(cause, OSError))


class Throttle:
    """Say yes at most once per interval: a cheap log throttle for a hot thread.

    Not rclpy's ``throttle_duration_sec``: it finds its caller through ``inspect``, which
    stats source files (~1 ms a call), and a failing bus fails on every frame.
    """

    def __init__(self, interval_s: float) -> None:
        self.interval_s = interval_s
        self._next_s = -math.inf
        self.suppressed = 0

    def __call__(self, now_s: float) -> bool:
        if now_s < self._next_s:
            self.suppressed += 1
            return False
        self._next_s = now_s + self.interval_s
        return True

    def take_suppressed(self) -> str:
        """Return ' (N more since the last report)' for the next message, and reset N."""
        n, self.suppressed = self.suppressed, 0
        return f' ({n} more since the last report)' if n else ''


class CanLink:
    """One bus, its failures counted, reopened with back-off when it keeps failing.

    ``send`` may be called from any thread (sends are serialised); ``recv`` and
    ``reopen_if_due`` from one thread only, the one that owns the link. ``warn`` and
    ``error`` receive the (throttled) log lines; the node passes its ROS logger's.
    """

    def __init__(self, config: CanConfig, factory: BusFactory = open_bus,
                 warn: Callable[[str], object] = _log.warning,
                 error: Callable[[str], object] = _log.error) -> None:
        self.config = config
        self._factory = factory
        self._warn = warn
        self._error = error
        self.bus: can.BusABC | None = None
        self._send_lock = threading.Lock()
        self.send_errors = 0
        self.receive_errors = 0
        #: Receive errors that were one bad frame (see :func:`is_frame_error`).
        self.undecodable_frames = 0
        self.reopens = 0
        self._send_log = Throttle(FAILURE_LOG_INTERVAL_S)
        self._receive_log = Throttle(FAILURE_LOG_INTERVAL_S)
        # Failed send batches and failed reads in a row; either reaching
        # REOPEN_AFTER_FAILURES reopens the bus.
        self._failed_sends = 0
        self._failed_reads = 0
        self._backoff_s = 0.0            # 0 until a reopen; reset by a successful send
        self._next_reopen_s = 0.0
        # When the last send batch or read failed (monotonic, s): a reopen waits for a
        # failure at or after its back-off time, so that a bus that has come back
        # meanwhile is found working by its next send instead of reopened.
        self._failed_at_s = -math.inf

    @property
    def is_open(self) -> bool:
        return self.bus is not None

    @property
    def reopening(self) -> bool:
        """Whether the bus keeps failing: due for a reopen, or reopened and not sent on since."""
        failing = max(self._failed_sends, self._failed_reads) >= REOPEN_AFTER_FAILURES
        return failing or self._backoff_s > 0.0

    def open(self) -> None:
        """Open the bus; raise can.CanError, OSError or ValueError with the reason."""
        cfg = self.config
        self.bus = self._factory(cfg.interface, cfg.channel, cfg.fd, cfg.bitrate,
                                 cfg.data_bitrate)

    def close(self) -> None:
        with self._send_lock:
            bus, self.bus = self.bus, None
        if bus is not None:
            bus.shutdown()

    def send(self, frames: Sequence[can.Message]) -> bool:
        """Send ``frames`` in order; return False if any failed (counted, never retried)."""
        if not frames:
            return True
        failed = False
        with self._send_lock:
            bus = self.bus
            for msg in frames:
                if bus is None:
                    failed = True
                    break
                try:
                    bus.send(msg, timeout=SEND_TIMEOUT_S)
                except (can.CanError, OSError) as exc:
                    self.send_errors += 1
                    failed = True
                    if self._send_log(time.monotonic()):
                        self._warn(f'CAN send failed: {exc}{self._send_log.take_suppressed()}')
        if failed:
            self._failed_sends += 1
            self._failed_at_s = time.monotonic()
        else:
            self._failed_sends = 0
            self._backoff_s = 0.0
        return not failed

    def recv(self, timeout_s: float) -> can.Message | None:
        """Return the next frame, or None after ``timeout_s`` or on a failed read.

        A failed read is counted and logged; if it concerns the bus (not one bad frame) it
        waits 10 ms and counts towards a reopen.
        """
        bus = self.bus
        if bus is None:
            return None
        try:
            msg = bus.recv(timeout=timeout_s)
            self._failed_reads = 0
            return msg
        except (can.CanError, OSError, ValueError) as exc:
            self.receive_errors += 1
            log = self._receive_log(time.monotonic())
            if is_frame_error(exc):
                self.undecodable_frames += 1
                if log:
                    self._warn(f'CAN frame lost: {exc} ({exc.__cause__})'
                               f'{self._receive_log.take_suppressed()}')
                return None
            if log:
                self._warn(f'CAN receive failed: {exc}{self._receive_log.take_suppressed()}')
            self._failed_reads += 1
            self._failed_at_s = time.monotonic()
            time.sleep(0.01)
            return None

    def reopen_if_due(self, now_s: float) -> bool:
        """Close and reopen a closed or failing bus when its back-off allows; True if done.

        Each reopen drops what the bus had buffered: while the failure lasts (bus-off without
        recovery) reopens come less and less often, from REOPEN_BACKOFF_MIN_S to _MAX_S.
        """
        failing = max(self._failed_sends, self._failed_reads) >= REOPEN_AFTER_FAILURES
        due = failing and now_s >= self._next_reopen_s and (
            self._failed_at_s >= self._next_reopen_s)
        if self.bus is not None and not due:
            return False
        self._error('CAN bus keeps failing: closing and opening it again')
        self._failed_sends = self._failed_reads = 0
        self.reopens += 1
        self.close()
        try:
            self.open()
        except (can.CanError, OSError, ValueError) as exc:
            self._error(f'cannot reopen the CAN bus: {exc}')
        self._backoff_s = min(max(2.0 * self._backoff_s, REOPEN_BACKOFF_MIN_S),
                              REOPEN_BACKOFF_MAX_S)
        self._next_reopen_s = now_s + self._backoff_s
        return True
