"""Throughput of the ``record`` executable: messages/s it writes without losing one.

A publisher process publishes BoardReadings (~1.7 kB, the driver's ``readings``) and
ArrayState (~2.6 kB, the driver's ``state``) at the same paced rate for a few seconds, with
the driver's QoS (reliable, volatile, depth 10); ``record`` (as ``python -m
ted_array_driver.tools.record``) records both into an mcap bag; after the publisher's messages are
all acknowledged, SIGINT. Figures, per total rate tried (both topics together):

- record_<rate>_published_per_s: the rate the publisher actually achieved,
- record_<rate>_lost: messages published but not in the bag (0 = no loss),

and record_sustained_msgs_per_s: the highest published rate with no loss. ``flat`` is the
publisher going as fast as it can (on 2 cores, publisher and recorder share the CPU).

Run: ``scripts/in_netns.sh python -m bench bench_record`` (DDS stays on loopback), or this
file directly with ``--rates 100 1000 ...`` for other rates.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

DURATION_S = 3.0
# Total rates (messages/s over both topics); 100 is the driver's readings + state at 50 Hz.
RATES = (100, 500, 1000, 2000, 4000, 0)  # 0 = flat out


def _publish(readings_topic: str, state_topic: str, count: int, rate_hz: float) -> None:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node
    from ted_array_msgs.msg import ArrayState, BoardReadings

    n = 96
    rclpy.init()
    node = Node('bench_record_publisher')
    pub_r = node.create_publisher(BoardReadings, readings_topic, 10)
    pub_s = node.create_publisher(ArrayState, state_topic, 10)
    readings, state = BoardReadings(), ArrayState()
    readings.seebeck_v = readings.current_a = readings.duty = readings.joule_a2 = [0.5] * n
    readings.valid = [1] * n
    state.temperature_c = state.static_temperature_c = state.setpoint_c = [40.0] * n
    state.seebeck_v = state.current_a = state.duty = [0.1] * n
    state.phase = state.segment_fault = [0] * n
    state.goal_hot_segments = state.hot_segments = state.board_status = [0] * 12
    state.feedback = 'dynamic'
    while pub_r.get_subscription_count() < 1 or pub_s.get_subscription_count() < 1:
        time.sleep(0.02)
    period_s = 1.0 / rate_hz if rate_hz > 0 else 0.0
    start = time.monotonic()
    for i in range(count):
        readings.cycle = state.cycle = i
        pub_r.publish(readings)
        pub_s.publish(state)
        if period_s:
            delay = start + (i + 1) * period_s - time.monotonic()
            if delay > 0:
                time.sleep(delay)
    elapsed_s = time.monotonic() - start
    pub_r.wait_for_all_acked(Duration(seconds=30))
    pub_s.wait_for_all_acked(Duration(seconds=30))
    print(f'{2 * count} {elapsed_s:.6f}', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def measure(total_rate: int, duration_s: float = DURATION_S) -> tuple[float, int, int]:
    """Return (published msgs/s, published, written) for one run at ``total_rate`` (0: flat)."""
    from ted_array_driver.io.bags import read_messages

    per_topic = total_rate / 2
    count = int(per_topic * duration_s) if total_rate else 6000
    tag = uuid.uuid4().hex[:8]
    topics = [f'/bench_readings_{tag}', f'/bench_state_{tag}']
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'bag'
        recorder = subprocess.Popen(
            [sys.executable, '-m', 'ted_array_driver.tools.record', '-o', str(bag),
             '--timeout', '60', *topics],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
        publisher = subprocess.run(
            [sys.executable, __file__, '--publish', *topics, str(count), str(per_topic)],
            capture_output=True, text=True, env=_env(), timeout=300, check=True)
        recorder.send_signal(signal.SIGINT)
        out, err = recorder.communicate(timeout=60)
        if recorder.returncode != 0:
            raise RuntimeError(f'record failed ({recorder.returncode}): {err}')
        published, elapsed_s = publisher.stdout.split()
        written = sum(1 for _ in read_messages(bag))
    return int(published) / float(elapsed_s), int(published), written


def run(rates: tuple[int, ...] = RATES) -> dict[str, float]:
    figures: dict[str, float] = {}
    sustained = 0.0
    for rate in rates:
        achieved, published, written = measure(rate)
        name = str(rate) if rate else 'flat'
        figures[f'record_{name}_published_per_s'] = achieved
        figures[f'record_{name}_lost'] = published - written
        print(f'   {name:>5}: published {published} at {achieved:.0f}/s, '
              f'bag has {written}, lost {published - written}', flush=True)
        if written == published:
            sustained = max(sustained, achieved)
    figures['record_sustained_msgs_per_s'] = sustained
    return figures


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--publish', nargs=4, metavar=('READINGS', 'STATE', 'COUNT', 'HZ'),
                        help=argparse.SUPPRESS)
    parser.add_argument('--rates', nargs='+', type=int, default=list(RATES))
    args = parser.parse_args()
    if args.publish:
        _publish(args.publish[0], args.publish[1], int(args.publish[2]),
                 float(args.publish[3]))
        return 0
    for key, value in sorted(run(tuple(args.rates)).items()):
        print(f'{key}  {value:.6g}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
