"""``record``: record topics to a rosbag2 bag where ``ros2 bag record`` is not available.

    record -o DIR [-s mcap|sqlite3] [--timeout S] TOPIC [TOPIC ...]

On a full ROS 2 Jazzy install ``ros2 bag record -o DIR TOPIC ...`` does the same job; this
tool exists for pip-based installs without rosbag2. The bag it writes is a regular rosbag2
bag (metadata version 9, as Jazzy writes it; mcap by default, sqlite3 with ``-s sqlite3``)
with complete message definitions, readable by ``ros2 bag info/play``, rosbags, the mcap
tools and :func:`ted_array_driver.io.bags.read_messages`.

How it records:

- It waits until every topic has a publisher (``--timeout`` bounds the wait; without it,
  it waits until interrupted), then creates the bag and subscribes. Recording starts when
  the last topic has appeared.
- The subscriptions are raw (the serialized CDR bytes go to the bag as they came, no
  deserialise/serialise round trip), with the publishers' type and a QoS adapted to their
  offers as rosbag2 does (reliable unless a publisher is best effort, transient local if
  every publisher is), keep-last with a depth of 1000.
- Each message is stored with its receive time: the DDS reception time, on the system
  clock, ns since the epoch (what rosbag2 stores), not the header stamp.
- The executor's callback only queues the bytes; a separate thread writes them (see
  :class:`ted_array_driver.io.bags.BagWriterThread`), so a slow disk never blocks the
  subscriptions, and flushes every second, so a killed recording keeps all but its last
  second (but has no metadata.yaml).
- SIGINT or SIGTERM stops the recording: the messages already received are written, the
  bag is closed (metadata.yaml, mcap summary and footer), a summary is printed and the exit
  code is 0. A second signal skips taking messages still waiting in DDS.

Exit codes: 0 recorded; 1 the bag could not be written; 2 bad arguments (an existing output
directory, an unknown storage, no topics, a topic without publisher within ``--timeout``,
...), with a one-line error and nothing written; 130 interrupted before recording started.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from contextlib import suppress
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from types import FrameType
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.expand_topic_name import expand_topic_name
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args, try_shutdown
from rclpy.validate_full_topic_name import validate_full_topic_name
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.typesys.store import Typestore

from ted_array_driver.core.errors import BagError, UsageError
from ted_array_driver.io.bags import (
    DEFAULT_STORAGE,
    STORAGES,
    BagWriterThread,
    Storage,
    TopicSpec,
    WriteSummary,
)
from ted_array_driver.io.typestore import add_message_types, jazzy_typestore
from ted_array_driver.tools.cli import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    Parser,
)

PROG = 'record'
NODE_NAME = 'ted_array_record'

# Subscription depth: 20 s of a 50 Hz topic, should the executor ever stall.
QOS_DEPTH = 1000
# Writer queue (all topics): minutes of the driver's topics at 50 Hz, ~40 MB at 2 kB.
QUEUE_SIZE = 20_000
# How often the writer makes the bag survive a SIGKILL (see BagWriterThread).
FLUSH_PERIOD_S = 1.0
# Graph polling while waiting for the topics.
POLL_PERIOD_S = 0.1
# After the stop signal: take what DDS already delivered, for at most this long.
DRAIN_LIMIT_S = 5.0

# rmw's infinite duration, as rosbag2 stores it in metadata version 9.
_INFINITE_NS = 2**63 - 1


@dataclass(frozen=True)
class Options:
    """The validated command line."""

    output: Path
    storage: Storage
    topics: tuple[str, ...]  # fully qualified, without duplicates
    timeout_s: float | None  # None: wait for the topics until interrupted


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser (the arguments of ``ros2 bag record`` it supports)."""
    parser = Parser(
        prog=PROG,
        description='Record topics to a rosbag2 bag (mcap or sqlite3) without rosbag2: '
                    'what `ros2 bag record -o DIR TOPIC ...` does on a full ROS 2 install. '
                    'Waits until every topic has a publisher, then records until SIGINT '
                    '(Ctrl-C) or SIGTERM, closes the bag and prints a summary. Messages are '
                    'stored with their receive time, as rosbag2 does.',
        epilog='Exit codes: 0 recorded, 1 writing failed, 2 bad arguments (nothing written), '
               '130 interrupted before recording started. '
               'Example: record -o calib_run readings state temperature')
    parser.add_argument(
        '-o', '--output', metavar='DIR',
        help='bag directory to create; must not exist '
             '(default: rosbag2_YYYY_MM_DD-HH_MM_SS, as ros2 bag names it)')
    parser.add_argument(
        '-s', '--storage', choices=STORAGES, default=DEFAULT_STORAGE,
        help=f'storage of the bag (default: {DEFAULT_STORAGE}, as in Jazzy)')
    parser.add_argument(
        '--timeout', type=float, metavar='S',
        help='give up (exit 2, nothing written) if a topic has no publisher after S seconds '
             '(default: wait until interrupted)')
    parser.add_argument(
        'topics', nargs='+', metavar='TOPIC',
        help='topics to record; relative names are taken from the root namespace '
             '(readings = /readings)')
    return parser


def parse_options(argv: Sequence[str]) -> Options:
    """Parse and validate the command line (without ROS arguments).

    Raises:
        SystemExit: (code 2) from argparse, on malformed arguments.
        UsageError: valid syntax, unusable values.

    """
    args = build_parser().parse_args(list(argv))
    if args.timeout is not None and not args.timeout > 0.0:
        raise UsageError(f'--timeout must be a positive number of seconds, not {args.timeout}')
    output = Path(args.output or datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S'))
    if output.exists() or output.is_symlink():
        raise UsageError(f'output {output} exists already; choose a new directory '
                         '(a bag is never overwritten)')
    topics = tuple(dict.fromkeys(full_topic_name(t) for t in args.topics))
    return Options(output, args.storage, topics, args.timeout)


def full_topic_name(topic: str) -> str:
    """Return the fully qualified name of ``topic`` for a node in the root namespace.

    Raises:
        UsageError: not a valid ROS topic name.

    """
    try:
        full = expand_topic_name(topic, NODE_NAME, '/')
        validate_full_topic_name(full)
    except Exception as err:  # noqa: BLE001 - rclpy raises ValueError or its own exceptions
        reason = _rcl_reason(err).rpartition(' is invalid: ')[2]
        raise UsageError(f'invalid topic name {topic!r}: {reason}') from err
    return str(full)


def _rcl_reason(err: BaseException) -> str:
    # rcl errors end with ", at <source file>:<line>" and may add lines; keep the reason.
    return str(err).strip().splitlines()[0].split(', at /')[0].rstrip(':')


def adapted_qos(offered: Sequence[Any]) -> QoSProfile:
    """Return a subscription QoS that matches every publisher's offered QoS profile.

    As rosbag2 does: reliable unless a publisher is best effort; transient local (to get
    what such publishers keep for late joiners) only if every publisher is; keep-last
    with :data:`QOS_DEPTH`.
    """
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    latched = bool(offered) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    return QoSProfile(  # type: ignore[no-untyped-call]  # rclpy 7.1 leaves it untyped
        history=HistoryPolicy.KEEP_LAST, depth=QOS_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def bag_qos(profile: Any) -> Qos:
    """Return an rclpy QoS profile (a publisher's offer) as the bag metadata stores it."""
    def duration(value: Any) -> QosTime:
        ns = int(value.nanoseconds)
        if ns >= _INFINITE_NS:
            return QosTime(9223372036, 854775807)
        sec, nsec = divmod(ns, 1_000_000_000)
        return QosTime(sec, nsec)

    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=duration(profile.deadline),
        lifespan=duration(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def message_class(msgtype: str) -> type:
    """Import the Python class of ``pkg/msg/Name`` (what raw subscriptions need).

    Raises:
        BagError: the interface package is not importable.

    """
    package, _, name = msgtype.rpartition('/')
    try:
        cls = getattr(importlib.import_module(package.replace('/', '.')), name)
    except (ImportError, AttributeError, ValueError) as err:
        msg = f'cannot import the Python type of {msgtype!r} ({err}); is its package built?'
        raise BagError(msg) from err
    if not isinstance(cls, type):
        msg = f'{package.replace("/", ".")}.{name} is not a message type'
        raise BagError(msg)
    return cls


def format_summary(summary: WriteSummary) -> str:
    """Return the end-of-recording summary: the bag, then topic, counts and type per topic."""
    rows = [('topic', 'received', 'written', 'type')] + [
        (t.topic, str(t.received), str(t.written), t.msgtype) for t in summary.topics]
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = [f'{PROG}: closed bag {summary.path} ({summary.storage}): '
             f'{len(summary.topics)} topics, {summary.written} messages, '
             f'{summary.duration_s:.2f} s']
    for row in rows:
        lines.append(f'  {row[0]:<{widths[0]}}  {row[1]:>{widths[1]}}  '
                     f'{row[2]:>{widths[2]}}  {row[3]}')
    if summary.dropped:
        lines.append(f'{PROG}: warning: {summary.dropped} messages dropped: the disk did not '
                     f'keep up (queue of {QUEUE_SIZE} full)')
    return '\n'.join(lines)


class RecordNode(Node):
    """The recording node: discovery of the topics, raw subscriptions into a bag writer."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._offered: dict[str, list[Any]] = {}
        self._classes: dict[str, type] = {}
        self._subscriptions_by_topic: dict[str, Any] = {}

    def publishers_of(self, topic: str) -> list[Any]:
        """Return the publisher endpoints (rclpy TopicEndpointInfo) of ``topic``."""
        return list(self.get_publishers_info_by_topic(topic))

    def published_topics(self) -> list[str]:
        """Return the topics that have at least one publisher now (besides this node's)."""
        return sorted(name for name, _ in self.get_topic_names_and_types()
                      if name not in ('/rosout', '/parameter_events')
                      and self.count_publishers(name) > 0)

    def wait_for_publishers(
        self, topics: Sequence[str], timeout_s: float | None, stop: threading.Event,
        say: Callable[[str], None],
    ) -> dict[str, list[Any]] | None:
        """Wait until each topic has a publisher; return their endpoints per topic.

        Return None if ``stop`` was set first.

        Raises:
            UsageError: ``timeout_s`` passed with topics still unpublished.

        """
        found: dict[str, list[Any]] = {}
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        announced = False
        while True:
            for topic in topics:
                if topic not in found and (endpoints := self.publishers_of(topic)):
                    found[topic] = endpoints
                    types = sorted({e.topic_type for e in endpoints})
                    if announced:
                        say(f'found {topic} [{", ".join(types)}]')
            missing = [t for t in topics if t not in found]
            if not missing:
                return found
            if not announced:
                limit = '' if timeout_s is None else f' for up to {timeout_s:g} s'
                say(f'waiting{limit} for a publisher on {", ".join(missing)} '
                    '(Ctrl-C to stop)')
                announced = True
            if deadline is not None and time.monotonic() >= deadline:
                others = ', '.join(self.published_topics()) or 'none'
                raise UsageError(f'no publisher on {", ".join(missing)} within '
                                 f'{timeout_s:g} s (topics with publishers: {others})')
            if stop.wait(POLL_PERIOD_S):
                return None

    def subscribe(self, specs: Sequence[TopicSpec], sink: BagWriterThread) -> None:
        """Create a raw subscription per topic that queues each message into ``sink``."""
        for index, spec in enumerate(specs):
            qos = adapted_qos([e.qos_profile for e in self._offered[spec.name]])
            # rclpy 7.1's hint omits the (message, message_info) callback it supports.
            self._subscriptions_by_topic[spec.name] = self.create_subscription(
                self._classes[spec.msgtype], spec.name,
                _enqueue(sink, index), qos, raw=True)  # type: ignore[arg-type]

    def plan(self, endpoints: dict[str, list[Any]], store: Typestore) -> list[TopicSpec]:
        """Return what to record per topic; make sure ``store`` has every type's definition.

        Raises:
            UsageError: a topic is published with more than one type.
            BagError: a type has no installed definition or Python class.

        """
        self._offered = dict(endpoints)
        specs = []
        for topic, offers in endpoints.items():
            types = sorted({e.topic_type for e in offers})
            if len(types) != 1:
                raise UsageError(f'{topic} is published with several types '
                                 f'({", ".join(types)}); cannot record it')
            specs.append(TopicSpec(topic, types[0], tuple(bag_qos(e.qos_profile) for e in offers)))
        add_message_types(store, [s.msgtype for s in specs])
        self._classes = {s.msgtype: message_class(s.msgtype) for s in specs}
        for spec, offers in zip(specs, endpoints.values(), strict=True):
            mine = store.hash_rihs01(spec.msgtype)
            theirs = {str(e.topic_type_hash) for e in offers} - {mine}
            theirs = {h for h in theirs if h.startswith('RIHS01_')}
            if theirs:
                self.get_logger().warning(  # type: ignore[no-untyped-call]
                    f'the definition of {spec.msgtype} in the bag ({mine}) differs from the '
                    f"publisher's ({', '.join(sorted(theirs))}): rebuild or update the "
                    'interface packages, or readers may misinterpret the messages')
        return specs


def _enqueue(sink: BagWriterThread, index: int) -> Callable[[bytes, dict[str, Any]], None]:
    def on_message(data: bytes, info: dict[str, Any]) -> None:
        # The DDS reception time (system clock); 0 if the rmw does not provide it.
        stamp = int(info.get('received_timestamp') or 0) or time.time_ns()
        sink.put(index, stamp, data)

    return on_message


def _say(text: str) -> None:
    print(f'{PROG}: {text}', file=sys.stderr, flush=True)


def _install_signal_handlers(stop: threading.Event, hurry: threading.Event) -> dict[int, Any]:
    def on_signal(signum: int, frame: FrameType | None) -> None:
        if stop.is_set():
            hurry.set()
        stop.set()

    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, on_signal)
    return previous


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``record`` with ``argv`` (default: ``sys.argv[1:]``); return the exit code."""
    full_argv = [PROG, *(sys.argv[1:] if argv is None else argv)]
    try:
        user_argv = remove_ros_args(full_argv)[1:]
    except Exception as err:  # noqa: BLE001 - rclpy raises its own, unexported, error types
        print(f'{PROG}: error: invalid ROS arguments: {_rcl_reason(err)}', file=sys.stderr)
        return EXIT_USAGE
    try:
        options = parse_options(user_argv)
    except UsageError as err:
        print(f'{PROG}: error: {err}', file=sys.stderr)
        return EXIT_USAGE
    stop, hurry = threading.Event(), threading.Event()
    previous = _install_signal_handlers(stop, hurry)
    try:
        return _record(options, full_argv, stop, hurry)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _record(options: Options, ros_argv: list[str], stop: threading.Event,
            hurry: threading.Event) -> int:
    # Jazzy's interfaces; the recorded types not among them (ours) are added from their
    # installed .msg files once the publishers have told which types they are.
    store = jazzy_typestore()
    rclpy.init(args=ros_argv, signal_handler_options=SignalHandlerOptions.NO)
    node = RecordNode()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        try:
            endpoints = node.wait_for_publishers(options.topics, options.timeout_s, stop, _say)
            if endpoints is None:
                _say('interrupted before recording started; no bag written')
                return EXIT_INTERRUPTED
            specs = node.plan(endpoints, store)
        except UsageError as err:
            print(f'{PROG}: error: {err}', file=sys.stderr)
            return EXIT_USAGE
        except BagError as err:
            print(f'{PROG}: error: {err}', file=sys.stderr)
            return EXIT_FAILED
        sink = BagWriterThread(
            options.output, options.storage, specs, store, queue_size=QUEUE_SIZE,
            flush_period_s=FLUSH_PERIOD_S,
            custom_data={'recorder': 'ted_array_driver record',
                         'timestamps': 'receive time (DDS reception, system clock)'})
        try:
            sink.start()
        except BagError as err:
            print(f'{PROG}: error: {err}', file=sys.stderr)
            return EXIT_FAILED
        try:
            node.subscribe(specs, sink)
            _say(f'recording {len(specs)} topics to {options.output} ({options.storage}); '
                 'Ctrl-C to stop')
            _spin(executor, node, sink, stop)
            if not hurry.is_set():
                _drain(executor, sink, hurry)
        except BaseException:
            # Even on a bug, what was received goes into a closed, readable bag.
            with suppress(BagError):
                sink.close()
            raise
        try:
            summary = sink.close()
        except BagError as err:
            print(f'{PROG}: error: {err}', file=sys.stderr)
            return EXIT_FAILED
        print(format_summary(summary), flush=True)
        return EXIT_OK
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown()


def _spin(executor: SingleThreadedExecutor, node: RecordNode, sink: BagWriterThread,
          stop: threading.Event) -> None:
    last_dropped = 0
    while not stop.is_set() and sink.failure is None:
        executor.spin_once(timeout_sec=0.1)
        dropped = sink.dropped_count
        if dropped != last_dropped:
            node.get_logger().warning(  # type: ignore[no-untyped-call]
                f'{dropped} messages dropped so far: the disk does not keep up',
                throttle_duration_sec=5.0)
            last_dropped = dropped


def _drain(executor: SingleThreadedExecutor, sink: BagWriterThread,
           hurry: threading.Event) -> None:
    # Take what DDS has already delivered; stop at the first round that brings nothing (the
    # publishers may still be publishing: recording ends at the signal, not when they stop).
    deadline = time.monotonic() + DRAIN_LIMIT_S
    idle = 0
    while idle < 3 and not hurry.is_set() and time.monotonic() < deadline:
        before = sink.received_count
        executor.spin_once(timeout_sec=0.0)
        idle = idle + 1 if sink.received_count == before else 0


if __name__ == '__main__':
    sys.exit(main())
