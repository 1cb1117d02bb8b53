"""The transport's share of the driver's CPU: python-can udp_multicast and nothing else.

    python bare_transport.py CHANNEL DURATION_S [AXES]

Opens the bus as the driver does (ted_array_driver.io.can_link.open_bus), receives every frame
with ``recv`` the way the driver's control thread does (a timeout up to the next 20 ms
tick), and sends what the driver sends, as many frames and as often: a heartbeat and a
DUTY_CMD per board every 20 ms, a BOARD_CONTROL per board every second. The frames are
the codec's, with the outputs disabled and zero duty, so that the boards stay off. Prints
one JSON line: frames received and sent, CPU seconds (process_time) and wall seconds.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from ted_array_driver.core.protocol import Codec
from ted_array_driver.io.can_link import open_bus

PERIOD_S = 0.02
CONTROL_PERIOD_S = 1.0


def main() -> int:
    channel, duration_s = sys.argv[1], float(sys.argv[2])
    axes = int(sys.argv[3]) if len(sys.argv) > 3 else 12
    codec = Codec(axes)
    duty = codec.encode_duty_commands(np.zeros((axes, 8)))
    controls = [codec.encode_board_control(a, False, False, 4) for a in range(axes)]
    bus = open_bus('udp_multicast', channel)
    received = sent = counter = 0
    cpu0, t0 = time.process_time(), time.monotonic()
    next_tick = next_control = t0
    end = t0 + duration_s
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
                next_tick = max(next_tick + PERIOD_S, now)
                counter = (counter + 1) % 256
                frames = [codec.encode_heartbeat(counter, False), *duty]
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
