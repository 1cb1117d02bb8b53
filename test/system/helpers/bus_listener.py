"""A listener on the udp_multicast CAN bus: every frame with its kernel receive time.

    python bus_listener.py CHANNEL OUTPUT.npz

What a bus analyser on the robot's bus would record, in its own process: it joins the bus
group, takes each datagram with the kernel's receive timestamp (SO_TIMESTAMPNS, the wall
clock) and keeps it undecoded until SIGINT/SIGTERM, so that reading costs ~3 us a frame.
Then it writes OUTPUT.npz (``time_s``: receive time, ``ids``: arbitration id, ``first``:
first data byte, 0 if none, ``fd``: CAN FD flag) and prints one JSON line: frames, and
datagrams the kernel dropped for its socket (none, with its 8 MB buffer, unless it
starved). test/system/bus_timing.py turns the record into figures.
"""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import struct
import sys

import msgpack
import numpy as np

PORT = 43113
SO_TIMESTAMPNS = 35
RECEIVE_BUFFER_BYTES = 8 * 1024 * 1024
_TIMESPEC = struct.Struct('@ll')


def open_socket(group: str) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
    sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    sock.bind(('', PORT))
    request = socket.inet_aton(group) + struct.pack('@I', socket.INADDR_ANY)
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, request)
    return sock


def kernel_drops(sock: socket.socket) -> int:
    """Datagrams the kernel dropped for ``sock`` (/proc/net/udp), -1 if not found."""
    inode = str(os.fstat(sock.fileno()).st_ino)
    with open('/proc/net/udp') as table:
        for line in list(table)[1:]:
            fields = line.split()
            if fields[9] == inode:
                return int(fields[-1])
    return -1


def main() -> int:
    group, output = sys.argv[1], sys.argv[2]
    sock = open_socket(group)
    stop: list[bool] = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.append(True))
    ancillary = socket.CMSG_SPACE(_TIMESPEC.size)
    datagrams: list[bytes] = []
    stamps: list[bytes] = []
    print('listening', file=sys.stderr, flush=True)
    while not stop:
        try:
            ready, _, _ = select.select([sock], [], [], 0.2)
            if not ready:
                continue
            data, cmsgs, _, _ = sock.recvmsg(4096, ancillary)
        except InterruptedError:
            continue
        datagrams.append(data)
        stamps.append(cmsgs[0][2] if cmsgs else b'')
    drops = kernel_drops(sock)
    sock.close()
    n = len(datagrams)
    time_s = np.empty(n)
    ids = np.empty(n, dtype=np.int32)
    first = np.zeros(n, dtype=np.uint8)
    fd = np.zeros(n, dtype=bool)
    for k, (data, stamp) in enumerate(zip(datagrams, stamps, strict=True)):
        frame = msgpack.unpackb(data, raw=False)
        seconds, nanoseconds = _TIMESPEC.unpack(stamp) if stamp else (0, 0)
        time_s[k] = seconds + 1e-9 * nanoseconds
        ids[k] = frame['arbitration_id'] | (1 << 30 if frame['is_extended_id'] else 0)
        payload = frame['data']
        first[k] = payload[0] if payload else 0
        fd[k] = frame['is_fd']
    np.savez(output, time_s=time_s, ids=ids, first=first, fd=fd)
    print(json.dumps({'frames': n, 'kernel_drops': drops}), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
