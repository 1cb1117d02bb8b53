"""Flood a udp_multicast CAN bus with frames the protocol rejects, at a paced rate.

    python can_flood.py CHANNEL RATE_HZ DURATION_S [--seed N]

A separate process (as a babbling node or a misconfigured tool on the robot's bus would be)
sending malformed and foreign frames: unknown standard ids, extended ids, the protocol's
ids with a wrong length, with invalid content (reserved bits, raw values marked invalid),
as CAN FD, remote and error frames. Every frame is a valid CAN frame (python-can's
``Message(check=True)`` accepts it, so the receiver's transport does not fail on it) and
every frame is one that ``Codec.decode`` rejects, so none of them can ever act as a board
report or as a host command: the driver must count each one it receives as a decode error.

The frames are packed once, by python-can's own udp_multicast packing, and sent with
``sendto`` in a loop paced against the clock (bursts of at most 1 ms of frames), so that
the sender spends about 4 us per frame rather than python-can's ~13 us of ``send``.
On SIGINT/SIGTERM or after DURATION_S it prints one JSON line: frames sent per category
and to the boards' ids, the rate achieved, and the frames skipped when it fell more than
10 ms behind its schedule (the sender's own limit).

Two source addresses: frames a board's CAN controller would accept (standard ids of host
frames: HOST_HEARTBEAT, DUTY_CMD, BOARD_CONTROL) are sent from TO_BOARDS_SOURCE, all the
others from FILTERED_SOURCE, so that a test can block the latter on the simulated boards'
socket, as the boards' hardware acceptance filters drop them on a real bus (see
test/system/flood.py).
"""

from __future__ import annotations

import argparse
import json
import signal
import socket
import struct
import sys
import time

import can
import numpy as np
from can.interfaces.udp_multicast.utils import pack_message

from ted_array_driver.core.errors import ProtocolError
from ted_array_driver.core.protocol import (
    BOARD_CONTROL_ID,
    DUTY_CMD_ID,
    HEARTBEAT_ID,
    REPORT_ID,
    Codec,
    ReportPart,
    report_frame_id,
)

#: python-can's default udp_multicast port (the driver and the sim use it).
PORT = 43113
#: Distinct frames packed up front and sent round-robin.
POOL = 6000
#: Share of each kind of frame in the flood.
MIX = {
    'unknown_id': 0.30,       # standard ids that are not in the protocol, 0..8 bytes
    'extended_id': 0.15,      # 29-bit ids (among them our ids' numbers as extended ids)
    'wrong_length': 0.20,     # the protocol's ids with a DLC it does not use
    'bad_content': 0.15,      # the protocol's ids and DLC, reserved bits / invalid raw values
    'fd_flag': 0.15,          # CAN FD frames (with and without BRS) in classic ids
    'remote_or_error': 0.05,  # remote frames of our ids, error frames
}
FD_LENGTHS = (8, 12, 16, 20, 24, 32, 48, 64)
#: Source of the frames no board would accept (its acceptance filter drops them).
FILTERED_SOURCE = '127.0.0.2'
#: Source of the frames in the boards' own ids, which reach their firmware.
TO_BOARDS_SOURCE = '127.0.0.3'


def protocol_ids(codec: Codec) -> tuple[list[int], dict[int, int]]:
    """Return the protocol's ids (host and board) and each id's DLC."""
    dlc = {HEARTBEAT_ID: 2}
    for a in range(codec.axes):
        dlc[DUTY_CMD_ID + a] = 8
        dlc[BOARD_CONTROL_ID + a] = 2
        for part in (ReportPart.STATUS, ReportPart.SEEBECK_A, ReportPart.SEEBECK_B,
                     ReportPart.DRIVE_A, ReportPart.DRIVE_B):
            dlc[report_frame_id(a, part)] = 8
        dlc[report_frame_id(a, ReportPart.DRIVE_C)] = 6
    return sorted(dlc), dlc


def bad_content(rng: np.random.Generator, arbitration_id: int, dlc: int,
                codec: Codec) -> bytes | None:
    """Return a payload of the right length that the codec rejects for this id, or None."""
    data = bytearray(rng.integers(0, 256, dlc, dtype=np.uint8).tobytes())
    name = codec.frame_name(arbitration_id)
    if name.startswith('STATUS'):
        data[0] |= 0x10 << int(rng.integers(4))          # a reserved bit
    elif name.startswith('DRIVE_C'):
        data[5] |= 0x10 << int(rng.integers(4))          # reserved bits 44-47
    elif name.startswith('DRIVE'):
        bit = (16, 36, 56)[int(rng.integers(3))]       # an AppliedDuty raw -128 (invalid)
        value = int.from_bytes(data, 'little')
        value = (value & ~(0xFF << bit)) | (0x80 << bit)
        data = bytearray(value.to_bytes(dlc, 'little'))
    elif name.startswith('DUTY_CMD'):
        data[int(rng.integers(8))] = 0x80               # Duty raw -128
    elif name.startswith('BOARD_CONTROL'):
        data[0] |= 0x04 << int(rng.integers(6))          # reserved bits 2-7
    elif name.startswith('HOST_HEARTBEAT'):
        data[1] |= 0x02 << int(rng.integers(7))          # reserved bits 9-15
    else:
        return None                                     # SEEBECK: every payload is valid
    return bytes(data)


def make_frames(seed: int, count: int = POOL) -> tuple[list[bytes], list[str], list[bool]]:
    """Return ``count`` packed frames (udp_multicast datagrams), each one's category, and
    whether a board's acceptance filter would let it through (a host frame's id)."""
    rng = np.random.default_rng(seed)
    codec = Codec(12)
    ids, dlc_of = protocol_ids(codec)
    ours = set(ids)
    unknown = [i for i in range(0x800) if i not in ours]
    kinds = list(MIX)
    weights = np.array([MIX[k] for k in kinds])
    to_boards = {i for i in ids if i < REPORT_ID}
    packed: list[bytes] = []
    labels: list[str] = []
    accepted: list[bool] = []
    while len(packed) < count:
        kind = kinds[int(rng.choice(len(kinds), p=weights / weights.sum()))]
        own = ids[int(rng.integers(len(ids)))]
        kwargs: dict[str, object] = {'is_extended_id': False}
        if kind == 'unknown_id':
            n = int(rng.integers(0, 9))
            kwargs.update(arbitration_id=unknown[int(rng.integers(len(unknown)))],
                          data=rng.bytes(n))
        elif kind == 'extended_id':
            n = int(rng.integers(0, 9))
            number = own if rng.random() < 0.3 else int(rng.integers(0, 1 << 29))
            kwargs.update(arbitration_id=number, is_extended_id=True, data=rng.bytes(n))
        elif kind == 'wrong_length':
            n = int(rng.choice([k for k in range(9) if k != dlc_of[own]]))
            kwargs.update(arbitration_id=own, data=rng.bytes(n))
        elif kind == 'bad_content':
            data = bad_content(rng, own, dlc_of[own], codec)
            if data is None:
                continue
            kwargs.update(arbitration_id=own, data=data)
        elif kind == 'fd_flag':
            n = int(rng.choice(FD_LENGTHS))
            number = own if rng.random() < 0.7 else unknown[int(rng.integers(len(unknown)))]
            kwargs.update(arbitration_id=number, data=rng.bytes(n), is_fd=True,
                          bitrate_switch=bool(rng.integers(2)))
        elif rng.random() < 0.7:
            kwargs.update(arbitration_id=own, is_remote_frame=True, dlc=dlc_of[own])
        else:
            kwargs.update(arbitration_id=0, is_error_frame=True, data=rng.bytes(8))
        msg = can.Message(check=True, timestamp=0.0, **kwargs)
        try:
            codec.decode(msg)
        except ProtocolError:
            pass
        else:
            continue                 # decodes: not a flood frame (it could act on the boards)
        packed.append(pack_message(msg))
        labels.append(kind)
        accepted.append(not msg.is_extended_id and msg.arbitration_id in to_boards)
    return packed, labels, accepted


def _socket(source: str) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((source, 0))
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, struct.pack('@I', 1))
    return sock


def flood(channel: str, rate_hz: float, duration_s: float, seed: int) -> dict[str, object]:
    packed, labels, accepted = make_frames(seed)
    stop = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.append(True))
    filtered, to_boards = _socket(FILTERED_SOURCE), _socket(TO_BOARDS_SOURCE)
    senders = [to_boards.sendto if ok else filtered.sendto for ok in accepted]
    destination = (channel, PORT)
    sent = np.zeros(len(packed), dtype=np.int64)
    n = len(packed)
    i = 0                          # frames due so far (sent or skipped)
    failures = 0
    skipped = 0
    burst = max(1, int(rate_hz * 0.001))          # 1 ms of frames
    lag_limit = max(10, int(rate_hz * 0.01))      # 10 ms of frames (at least 10)
    print(f'flooding {channel}:{PORT} at {rate_hz:g} frames/s', file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    end = t0 + duration_s
    while not stop:
        now = time.perf_counter()
        if now >= end:
            break
        due = int((now - t0) * rate_hz) - i
        if due > lag_limit:              # more than 10 ms behind: this is as fast as we go
            skipped += due - burst
            i += due - burst
            due = burst
        for _ in range(due):
            k = i % n
            try:
                senders[k](packed[k], destination)
                sent[k] += 1
            except OSError:
                failures += 1
            i += 1
        time.sleep(0.0005)
    elapsed = time.perf_counter() - t0
    by_kind: dict[str, int] = {}
    for k, label in enumerate(labels):
        by_kind[label] = by_kind.get(label, 0) + int(sent[k])
    total = int(sent.sum())
    to_boards_sent = int(sent[np.asarray(accepted)].sum())
    return {'sent': total, 'elapsed_s': elapsed, 'rate_hz': total / elapsed,
            'target_hz': rate_hz, 'skipped': skipped, 'send_failures': failures,
            'by_kind': by_kind, 'to_boards': to_boards_sent}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('channel')
    parser.add_argument('rate_hz', type=float)
    parser.add_argument('duration_s', type=float)
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args()
    print(json.dumps(flood(args.channel, args.rate_hz, args.duration_s, args.seed)),
          flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
