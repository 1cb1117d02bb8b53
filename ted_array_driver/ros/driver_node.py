"""The driver node: the ROS 2 shell around :class:`ted_array_driver.core.cycle.ArrayDriver`.

`ros2 run ted_array_driver driver`. Two threads:

* the control thread owns the bus (:class:`ted_array_driver.io.can_link.CanLink`): it
  receives every frame, feeds the core, sends a cycle's duty commands the moment its last
  report is in (plus the heartbeat every 20 ms), and then publishes the cycle's messages;
  the latency from readings to commands is not at the mercy of the executor, and a cycle
  costs the executor nothing (handing each cycle over through a guard condition cost the
  executor's wait-set and task machinery ~15% of a core on this machine);
* the executor thread serves the subscriptions, services, actions, parameters and the
  1 Hz /diagnostics; it is woken per cycle only while an action waits for cycles.

Both reach the core only under one lock; the core itself is single-threaded code.
"""

from __future__ import annotations

import collections
import functools
import gc
import math
import sys
import threading
import time
from typing import Any

import can
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from sensor_msgs.msg import Temperature
from std_srvs.srv import SetBool
from ted_array_msgs.msg import ArrayState, BoardReadings, SegmentTemperatures, TendonGoals

from ted_array_driver.core.calibration_file import Calibration
from ted_array_driver.core.config import DRIVER_PARAMS, DriverConfig
from ted_array_driver.core.cycle import HEARTBEAT_INTERVAL_S, ArrayDriver
from ted_array_driver.core.cycle_state import CycleState
from ted_array_driver.core.errors import CalibrationError, ConfigError, ProtocolError
from ted_array_driver.core.estimation import EstimatorParams
from ted_array_driver.core.geometry import SEGMENTS_PER_AXIS, ArrayShape
from ted_array_driver.io.can_link import BusFactory, CanLink, open_bus
from ted_array_driver.ros.actions import ExcitationServer, SetTendonsServer
from ted_array_driver.ros.diagnostics import LinkSnapshot, diagnostics
from ted_array_driver.ros.messages import cycle_messages, goals_of, segment_values, stamp_of
from ted_array_driver.ros.params import declare_from_specs
from ted_array_driver.ros.run import run

#: Cycle latencies kept for the statistics in /diagnostics.
LATENCY_WINDOW = 2000
#: Housekeeping period of the control thread: heartbeat, stale detection, late cycles, s.
TIMER_PERIOD_S = HEARTBEAT_INTERVAL_S
#: GIL switch interval of the driver process, s (Python's default is 5 ms): the control
#: thread must not wait behind a callback running on the executor's.
GIL_SWITCH_INTERVAL_S = 0.0005


def settle_memory() -> None:
    """Collect once, then exempt every object alive from the garbage collector.

    rclpy, numpy and the messages leave tens of thousands of objects behind the start; the
    interpreter's first full collections, within seconds of it, stop the whole process for
    tens of ms to scan them (longer on a loaded machine), long enough for the boards to miss
    the host. Frozen, they are never scanned again. Called by ``main`` (not by tests that
    build several nodes in one process), before the first frame to the boards.
    """
    gc.collect()
    gc.freeze()


class DriverNode(Node):
    """Talks to the boards, estimates and controls every segment, serves the hand controller."""

    def __init__(self, bus_factory: BusFactory = open_bus, freeze_gc: bool = False,
                 **kwargs: Any) -> None:
        super().__init__('ted_array_driver', **kwargs)
        self.config = DriverConfig.from_parameters(
            declare_from_specs(self, DRIVER_PARAMS, 'driver.yaml'))
        cfg = self.config
        self.core = ArrayDriver(cfg, self._load_calibration(), time.monotonic())
        self.shape = self.core.shape
        self.lock = threading.Lock()             # guards self.core
        # The actions wait for cycles on the executor (next_cycle): woken, only while one
        # waits, with the newest state.
        self._cycle_waiters: list[Future] = []
        self._waiters_lock = threading.Lock()    # next_cycle may run on several threads
        self._newest: CycleState | None = None
        self._delivered: CycleState | None = None
        self._waiters_wake = self.create_guard_condition(self._wake_waiters)
        self._stop = threading.Event()
        # Frames rejected before the core by their id alone (see _control_loop).
        self.foreign_ids = 0
        self._last_foreign: can.Message | None = None
        self._foreign_after = -1         # the core's decode_errors when it was rejected
        self._latencies_ms: collections.deque[float] = collections.deque(maxlen=LATENCY_WINDOW)
        logger = self.get_logger()
        self.link = CanLink(cfg.can, bus_factory, warn=logger.warn, error=logger.error)
        self.link.open()

        self.state_pub = self.create_publisher(ArrayState, 'state', 10)
        self.temperature_pub = self.create_publisher(SegmentTemperatures, 'temperature', 10)
        self.readings_pub = self.create_publisher(BoardReadings, 'readings', 10)
        self.hx_pub = self.create_publisher(Temperature, 'heat_exchanger_temperature', 10)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(TendonGoals, 'tendon_goals', self._on_goals, 10)
        self.create_subscription(SegmentTemperatures, 'setpoint_override', self._on_override, 10)
        self._reference_sub: Any = None
        self._follow_feedback_mode()
        self.create_service(SetBool, 'enable', self._on_enable)
        self.set_tendons = SetTendonsServer(self, self)
        self.excitation = ExcitationServer(self, self)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_timer(1.0, self._publish_diagnostics)
        if freeze_gc:
            settle_memory()      # before the first frame: the boards' watchdog starts with it
        with self.lock:
            frames = self.core.set_enabled(cfg.start_enabled)
        self.link.send(frames)
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        self._thread = threading.Thread(target=self._control_loop, name='control',
                                        daemon=True)
        self._thread.start()
        if not cfg.calibration_file:
            self.get_logger().warn(
                "no calibration_file: using the seed's b_ss = 98.4 degC/V and d_ss = 7.37 "
                "degC/A^2 for every segment; estimates will be off by the segments' spread")
        self.get_logger().info(
            f'driver up: {cfg.axes} boards on {cfg.can.interface}:{cfg.can.channel} '
            f'({self.core.profile.value}, {cfg.estimation_rate_hz:g} Hz, bus load '
            f'{100 * self.core.bus_load:.0f}%), feedback {cfg.feedback}, '
            f'{"enabled" if self.core.enabled else "disabled"}')

    # -- setup ------------------------------------------------------------------------------

    def _load_calibration(self) -> EstimatorParams:
        cfg = self.config
        shape = ArrayShape(cfg.axes, SEGMENTS_PER_AXIS)
        if not cfg.calibration_file:
            return Calibration.seed_default(shape, cfg.estimation_rate_hz).params
        calibration = Calibration.load(cfg.calibration_file, shape)
        self.get_logger().info(
            f'calibration {cfg.calibration_file}: fitted at {calibration.rate_hz:g} Hz on '
            f'{calibration.provenance.source}')
        return calibration.at_rate(cfg.estimation_rate_hz).params

    # -- the control thread ---------------------------------------------------------------------

    def _control_loop(self) -> None:
        core = self.core
        link = self.link
        # Every id the codec knows (board reports, and host frames, which the core counts
        # as another host's): anything else is rejected here, by a set lookup, without the
        # lock, the codec and its error message (a babbling node must not cost a cycle).
        known_ids = core.codec.board_frame_ids | core.codec.host_frame_ids
        counters = core.counters
        next_tick = time.monotonic()
        while not self._stop.is_set():
            if link.reopen_if_due(time.monotonic()):
                with self.lock:
                    core.assembler.reset()
                if not link.is_open:
                    self._stop.wait(0.5)
                continue
            msg = link.recv(max(0.0, next_tick - time.monotonic()))
            now = time.monotonic()
            if msg is not None and (msg.arbitration_id not in known_ids or msg.is_extended_id):
                self.foreign_ids += 1
                self._last_foreign = msg
                self._foreign_after = counters.decode_errors
                if now < next_tick:
                    continue
                msg = None
            frames: list[can.Message] = []
            with self.lock:
                if msg is not None:
                    core.receive(msg, now)
                if now >= next_tick:
                    next_tick = max(next_tick + TIMER_PERIOD_S, now)
                    frames = [core.heartbeat()] + core.housekeeping(now)
                    results = core.poll(now)
                elif core.ready:
                    results = core.poll(now)
                else:
                    results = []
            for result in results:
                link.send(result.commands)
                self._latencies_ms.append(1e3 * (time.monotonic() - now))
            link.send(frames)
            if results:
                # The offset from the monotonic clock (the core's) to the wall clock (ROS
                # time), read back to back: stamps then follow the cycles' own times.
                offset_ns = time.time_ns() - time.monotonic_ns()
                try:
                    for result in results:
                        self._publish(result.state, offset_ns)
                except Exception as exc:  # noqa: BLE001 - publishing must not stop control
                    # rclpy's signal handler shuts the context down before shutdown() stops
                    # this thread: publishing then fails, and the boards stay commanded.
                    if self.context.ok() and not self._stop.is_set():
                        self.get_logger().error(f'publishing cycle {result.state.cycle} '
                                                f'failed: {exc}', throttle_duration_sec=5.0)

    # -- publishing (on the control thread, once the commands are out) -----------------------

    def _publish(self, s: CycleState, wall_offset_ns: int) -> None:
        # Stamp: when the cycle's readings were in (the control thread's monotonic clock,
        # mapped to the wall clock), so that readings line up with other recordings (the
        # reference thermocouples).
        stamp = stamp_of(int(s.time_s * 1e9) + wall_offset_ns)
        out = cycle_messages(s, self.shape, stamp, self.config.frame_id)
        self.state_pub.publish(out.state)
        self.temperature_pub.publish(out.temperature)
        self.readings_pub.publish(out.readings)
        self.hx_pub.publish(out.heat_exchanger)
        self._newest = s
        if self._cycle_waiters:
            self._waiters_wake.trigger()

    def _wake_waiters(self) -> None:
        # On the executor; two triggers may come as one wake-up, or a wake-up find no state
        # newer than what the waiters were last given: they then wait for the next cycle.
        state = self._newest
        if state is None or state is self._delivered:
            return
        with self._waiters_lock:
            waiters, self._cycle_waiters = self._cycle_waiters, []
        self._delivered = state
        for future in waiters:
            if not future.done():
                future.set_result(state)

    def latency_stats_ms(self) -> tuple[float, float]:
        """Return the median and 99th percentile of recent cycle latencies, ms."""
        if not self._latencies_ms:
            return math.nan, math.nan
        values = np.fromiter(self._latencies_ms, dtype=np.float64)
        return float(np.percentile(values, 50)), float(np.percentile(values, 99))

    def _publish_diagnostics(self) -> None:
        p50, p99 = self.latency_stats_ms()
        with self.lock:
            reason = ''
            if self._last_foreign is not None and (
                    self._foreign_after == self.core.counters.decode_errors):
                reason = self._reason(self._last_foreign)   # the newest error was one of ours
            extra = LinkSnapshot(self.foreign_ids, reason, p50, p99)
            diag = diagnostics(self.get_name(), self.core, self.link, extra, time.monotonic(),
                               self.get_clock().now())
        self.diagnostics_pub.publish(diag)

    def _reason(self, msg: can.Message) -> str:
        """Return the codec's reason for rejecting ``msg`` (built at 1 Hz, not per frame)."""
        try:
            self.core.codec.decode(msg)
        except ProtocolError as exc:
            return str(exc)
        return ''

    # -- ROS inputs -------------------------------------------------------------------------------

    def _on_goals(self, msg: TendonGoals) -> None:
        try:
            axes, counts = goals_of(msg)
            with self.lock:
                self.core.set_goals(axes, counts)
        except ValueError as exc:
            self.get_logger().warn(f'tendon_goals rejected: {exc}')

    def _on_override(self, msg: SegmentTemperatures) -> None:
        try:
            values = segment_values(msg, self.shape)
            with self.lock:
                self.core.set_override(values)
        except ValueError as exc:
            self.get_logger().warn(f'setpoint_override rejected: {exc}')

    def _on_reference(self, msg: SegmentTemperatures) -> None:
        try:
            values = segment_values(msg, self.shape)
            with self.lock:
                self.core.set_reference(values, time.monotonic())
        except ValueError as exc:
            self.get_logger().warn(f'reference_temperature rejected: {exc}',
                                   throttle_duration_sec=5.0)

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response
                   ) -> SetBool.Response:
        with self.lock:
            frames = self.core.set_enabled(bool(request.data))
        self.link.send(frames)
        response.success = True
        response.message = 'outputs enabled' if request.data else 'outputs disabled'
        self.get_logger().info(response.message)
        return response

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        try:
            config = self.config.with_changes(**{p.name: p.value for p in params})
            with self.lock:
                self.core.set_config(config)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.config = config
        self._follow_feedback_mode()
        return SetParametersResult(successful=True)

    def _follow_feedback_mode(self) -> None:
        # The reference thermocouples are only listened to when they are the feedback (the
        # seed's comparison experiment): 96 floats at 50 Hz are not free.
        wanted = self.config.feedback == 'reference'
        if wanted and self._reference_sub is None:
            self._reference_sub = self.create_subscription(
                SegmentTemperatures, 'reference_temperature', self._on_reference, 10)
        elif not wanted and self._reference_sub is not None:
            self.destroy_subscription(self._reference_sub)
            self._reference_sub = None

    # -- the actions' clock: one wake-up per cycle ------------------------------------------

    def next_cycle(self) -> Future:
        """Return a future done with the newest cycle's state once the next is published."""
        future = Future()
        with self._waiters_lock:
            self._cycle_waiters.append(future)
        return future

    # -- shutdown ---------------------------------------------------------------------------------

    def shutdown(self) -> None:
        """Zero every output, then close the bus (SIGINT, SIGTERM, destruction)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        if self.link.is_open:
            # Disable every board (zero duty, OutputsEnabled=0, Enable=0): stopped, not
            # abandoned to its watchdog.
            with self.lock:
                frames = self.core.set_enabled(False)
            self.link.send(frames)
        self.link.close()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ted_array_driver driver``."""
    run(functools.partial(DriverNode, freeze_gc=True), args,
        fatal=(ConfigError, CalibrationError, can.CanError, OSError))
