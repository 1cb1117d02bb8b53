"""The transport's share of the driver's CPU: python-can udp_multicast and nothing else.

    python bare_transport.py CHANNEL DURATION_S [AXES] [--fd]

Opens the bus as the driver does (ted_array_driver.io.can_link.open_bus), receives every frame
with ``recv`` the way the driver's control thread does (a timeout up to its next send), and
sends what the driver sends, as many frames and as often: a DUTY_CMD per board every report
period (20 ms; with ``--fd`` a DUTY_CMD_FD every 5 ms, the 200 Hz profile), a heartbeat
every 20 ms and a BOARD_CONTROL per board every second. The frames are the codec's, with
the outputs disabled and zero duty, so that the boards stay off. Prints one JSON line:
frames received and sent, CPU seconds (process_time) and wall seconds.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from ted_array_driver.core.protocol import Codec, Profile
from ted_array_driver.io.can_link import open_bus

HEARTBEAT_PERIOD_S = 0.02
CONTROL_PERIOD_S = 1.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('channel')
    parser.add_argument('duration_s', type=float)
    parser.add_argument('axes', type=int, nargs='?', default=12)
    parser.add_argument('--fd', action='store_true', help='CAN FD profile, 200 Hz commands')
    args = parser.parse_args()
    axes = args.axes
    profile = Profile.FD if args.fd else Profile.CLASSIC
    period_s = 0.005 if args.fd else 0.02
    codec = Codec(axes, profile)
    duty = codec.encode_duty_commands(np.zeros((axes, 8)))
    controls = [codec.encode_board_control(a, False, False, profile.default_report_divider)
                for a in range(axes)]
    bus = open_bus('udp_multicast', args.channel, args.fd)
    received = sent = counter = 0
    cpu0, t0 = time.process_time(), time.monotonic()
    next_tick = next_heartbeat = next_control = t0
    end = t0 + args.duration_s
    try:
        while True:
            now = time.monotonic()
            if now >= end:
                break
            msg = bus.recv(timeout=max(0.0, next_tick - now))
            if msg is not None:
                received += 1
            now = time.monotonic()
            if now >= next_tick:
                next_tick = max(next_tick + period_s, now)
                frames = list(duty)
                if now >= next_heartbeat:
                    next_heartbeat += HEARTBEAT_PERIOD_S
                    counter = (counter + 1) % 256
                    frames.insert(0, codec.encode_heartbeat(counter, False))
                if now >= next_control:
                    next_control += CONTROL_PERIOD_S
                    frames += controls
                for frame in frames:
                    bus.send(frame, timeout=0.002)
                sent += len(frames)
    finally:
        bus.shutdown()
    print(json.dumps({'received': received, 'sent': sent,
                      'cpu_s': time.process_time() - cpu0,
                      'elapsed_s': time.monotonic() - t0}), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
