"""A python-can bus wrapper that fails on command, with python-can's own exceptions.

The wrapped bus is a real one (the virtual bus in node tests): frames really travel, and
the wrapper only injects failures into ``send`` and ``recv`` the way python-can's backends
report them, so the driver's error handling sees what it would see on a robot:

* a full transmit queue: socketcan raises ``CanOperationError('Transmit buffer full')``
  after the send timeout, or ``CanOperationError('Failed to transmit: No buffer space
  available', ENOBUFS)`` from the ``OSError`` of the write;
* bus-off (the controller left the bus; with ``restart-ms`` the kernel brings it back):
  every write fails with ``ENETDOWN``, ``'Failed to transmit: Network is down'``;
* a failing read: ``CanOperationError('Failed to receive: ...', errno)`` from an
  ``OSError``;
* a datagram that udp_multicast cannot unpack: ``CanOperationError('could not unpack
  received message')`` from the unpacker's ``ValueError`` (interleaved with good frames).

:class:`BusFaults` is shared by every bus the factory opens, so a fault outlives a
reopen unless it is tied to one bus (``broken_until_reopen``).
"""

from __future__ import annotations

import errno
import os
import threading
from collections.abc import Callable
from typing import Any

import can

SendFault = Callable[[], can.CanError]


def buffer_full() -> can.CanError:
    return can.CanOperationError('Transmit buffer full')


def no_buffer_space() -> can.CanError:
    return _from_os_error('Failed to transmit', errno.ENOBUFS)


def bus_off() -> can.CanError:
    return _from_os_error('Failed to transmit', errno.ENETDOWN)


def receive_failed() -> can.CanError:
    return _from_os_error('Failed to receive', errno.ENETDOWN)


def undecodable_datagram() -> can.CanError:
    try:
        raise ValueError('the DLC and the length of the data must match up for non remote '
                         'frames')
    except ValueError as cause:
        exc = can.CanOperationError('could not unpack received message')
        exc.__cause__ = cause
        return exc


def _from_os_error(what: str, code: int) -> can.CanError:
    cause = OSError(code, os.strerror(code))
    exc = can.CanOperationError(f'{what}: {cause.strerror}', code)
    exc.__cause__ = cause
    return exc


class _Injection:
    """One kind of failure: what to raise, every how many calls, how many times left."""

    def __init__(self) -> None:
        self.fault: SendFault | None = None
        self.budget: int | None = None          # None: until cleared
        self.every = 1                           # fail every n-th call
        self.calls = 0

    def set(self, fault: SendFault | None, count: int | None = None, every: int = 1) -> None:
        self.fault, self.budget, self.every, self.calls = fault, count, every, 0

    def take(self) -> can.CanError | None:
        """Count one call; return the failure it meets, or None."""
        if self.fault is None:
            return None
        self.calls += 1
        if self.calls % self.every:
            return None
        if self.budget is not None:
            if self.budget <= 0:
                self.fault = None
                return None
            self.budget -= 1
        return self.fault()


class BusFaults:
    """What the buses of one factory do wrong, and counts of what they did (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._send = _Injection()
        self._recv = _Injection()
        self.broken_generation = -1               # this bus generation fails every recv
        self.sends = 0
        self.failed_sends = 0
        self.failed_recvs = 0
        self.opened = 0
        self.closed = 0

    def fail_sends(self, fault: SendFault, count: int | None = None) -> None:
        """Fail the next ``count`` sends (None: every send until :meth:`clear`)."""
        with self._lock:
            self._send.set(fault, count)

    def fail_receives(self, fault: SendFault, count: int | None = None,
                      every: int = 1) -> None:
        """Fail every ``every``-th receive call, ``count`` times (None: until cleared)."""
        with self._lock:
            self._recv.set(fault, count, every)

    def break_receive_until_reopen(self) -> None:
        """Make the bus open now fail every receive; the next bus opened works."""
        with self._lock:
            self.broken_generation = self.opened - 1

    def clear(self) -> None:
        with self._lock:
            self._send.set(None)
            self._recv.set(None)
            self.broken_generation = -1

    def on_send(self) -> can.CanError | None:
        with self._lock:
            self.sends += 1
            error = self._send.take()
            self.failed_sends += error is not None
            return error

    def on_recv(self, generation: int) -> can.CanError | None:
        with self._lock:
            error = receive_failed() if generation == self.broken_generation else (
                self._recv.take())
            self.failed_recvs += error is not None
            return error


class FaultyBus(can.BusABC):
    """A real python-can bus whose send and recv fail as :class:`BusFaults` says."""

    def __init__(self, inner: can.BusABC, faults: BusFaults, generation: int) -> None:
        self._inner = inner
        self._faults = faults
        self._generation = generation
        super().__init__(channel=inner.channel_info)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        exc = self._faults.on_send()
        if exc is not None:
            raise exc
        self._inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        exc = self._faults.on_recv(self._generation)
        if exc is not None:
            raise exc
        return self._inner.recv(timeout), True

    def shutdown(self) -> None:
        with self._faults._lock:
            self._faults.closed += 1
        super().shutdown()
        self._inner.shutdown()


def faulty_open_bus(real_open_bus: Callable[..., can.BusABC], faults: BusFaults
                    ) -> Callable[..., can.BusABC]:
    """Return an ``open_bus`` replacement that wraps each bus ``real_open_bus`` opens."""
    def open_bus(*args: Any, **kwargs: Any) -> can.BusABC:
        inner = real_open_bus(*args, **kwargs)
        with faults._lock:
            generation = faults.opened
            faults.opened += 1
        return FaultyBus(inner, faults, generation)

    return open_bus
