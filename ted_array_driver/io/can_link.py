"""Opening the python-can bus, the one way the driver, the sim and the tools do it.

Any python-can interface works: ``socketcan`` on ``can0`` on the robot, ``virtual`` for both
nodes in one process, ``udp_multicast`` across processes inside a private network namespace
(this machine has no SocketCAN; see scripts/in_netns.sh).
"""

from __future__ import annotations

from typing import Any

import can

#: Receive buffer asked for on udp_multicast sockets. The kernel doubles it, and 1 MB holds
#: about 1,250 datagrams (measured): ~290 ms of the bus's own traffic, so a reader
#: descheduled for a while loses nothing, and ~30 ms of a 10x flood, so a reader that cannot
#: keep up (a flood, a starved CPU) loses old frames instead of acting on a backlog: with
#: the 8 MB used before, the driver under a 10x flood controlled on readings ~200 ms old
#: (test/system/test_flood.py).
UDP_RECEIVE_BUFFER_BYTES = 512 * 1024


def open_bus(interface: str, channel: str, fd: bool = False, bitrate: int | None = None,
             data_bitrate: int | None = None) -> can.BusABC:
    """Open a python-can bus; raise can.CanError (or ValueError) with python-can's reason."""
    kwargs: dict[str, Any] = {'interface': interface, 'channel': channel}
    if fd:
        kwargs['fd'] = True
    if interface == 'udp_multicast':
        kwargs['receive_own_messages'] = False
    elif interface == 'virtual':
        kwargs['receive_own_messages'] = False
    elif bitrate is not None and interface != 'socketcan':
        # socketcan's bitrate is the kernel's (ip link set can0 type can bitrate ...).
        kwargs['bitrate'] = bitrate
        if fd and data_bitrate is not None:
            kwargs['data_bitrate'] = data_bitrate
    bus = can.Bus(**kwargs)
    if interface == 'udp_multicast':
        _enlarge_receive_buffer(bus)
    return bus


def _enlarge_receive_buffer(bus: can.BusABC) -> None:
    import socket

    sock = getattr(getattr(bus, '_multicast', None), '_socket', None)
    if isinstance(sock, socket.socket):
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RECEIVE_BUFFER_BYTES)
