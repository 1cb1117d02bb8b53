"""The driver node: the ROS 2 shell around :class:`ted_array_driver.core.cycle.ArrayDriver`.

`ros2 run ted_array_driver driver`. Two threads:

* the control thread owns the bus: it receives every frame, feeds the core, and sends a
  cycle's duty commands the moment its last report is in (plus the heartbeat every 20 ms);
  nothing else runs on it, so the latency from readings to commands is not at the mercy of
  the executor (an rclpy executor wake-up alone costs more than a whole cycle);
* the executor thread publishes each cycle's state (handed over through a queue and a
  guard condition) and serves topics, services, the action and parameters.

Both reach the core only under one lock; the core itself is single-threaded code.
"""

from __future__ import annotations

import array
import collections
import math
import sys
import threading
import time
from typing import Any

import can
import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from sensor_msgs.msg import Temperature
from std_srvs.srv import SetBool
from ted_array_msgs.action import RunExcitation, SetTendons
from ted_array_msgs.msg import ArrayState, BoardReadings, SegmentTemperatures, TendonGoals

from ted_array_driver.core.calibration_file import Calibration
from ted_array_driver.core.config import DRIVER_PARAMS, DriverConfig
from ted_array_driver.core.cycle import (
    HEARTBEAT_INTERVAL_S,
    ArrayDriver,
    BoardState,
    CycleState,
)
from ted_array_driver.core.errors import CalibrationError, ConfigError, ProtocolError
from ted_array_driver.core.estimation import EstimatorParams
from ted_array_driver.core.excitation import ExcitationParams, ExcitationProgram
from ted_array_driver.core.geometry import SEGMENTS_PER_AXIS, ArrayShape
from ted_array_driver.io.can_link import open_bus
from ted_array_driver.ros.params import declare_from_specs
from ted_array_driver.ros.run import run

#: Consecutive send failures after which the bus is closed and opened again.
REOPEN_AFTER_FAILURES = 20
#: While the failures last (bus-off), reopens back off: from this, doubling, to the next, s.
REOPEN_BACKOFF_MIN_S = 0.2
REOPEN_BACKOFF_MAX_S = 3.2
#: A set_tendons goal is aborted when its axes stay faulted (stale, unreachable) this long, s.
ABORT_AFTER_S = 0.5
#: Cycle latencies kept for the statistics in /diagnostics.
LATENCY_WINDOW = 2000
#: Housekeeping period of the control thread: heartbeat, stale detection, late cycles, s.
TIMER_PERIOD_S = HEARTBEAT_INTERVAL_S
#: GIL switch interval of the driver process, s (Python's default is 5 ms).
GIL_SWITCH_INTERVAL_S = 0.0005
#: A bus failure is logged at most this often, s. Not with rclpy's throttle_duration_sec:
#: its throttling finds its caller through inspect, which stats source files (~1 ms a call,
#: measured), and a failing bus fails on every frame: 13 frames a cycle.
FAILURE_LOG_INTERVAL_S = 1.0


def _is_frame_error(exc: BaseException) -> bool:
    """Whether a receive error concerns one frame that arrived rather than the bus.

    python-can chains the OSError of a failed read or wait to the CanOperationError it
    raises (socketcan, udp_multicast); a datagram that udp_multicast cannot turn into a
    frame raises it from the unpacker's error instead. That frame is lost, the bus is fine:
    no back-off, and no step towards reopening it.
    """
    cause = exc.__cause__
    return (isinstance(exc, can.CanOperationError) and cause is not None
            and not isinstance(cause, OSError))


class _Throttle:
    """Say yes at most once per interval (a cheap log throttle for the control thread)."""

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
        n, self.suppressed = self.suppressed, 0
        return f' ({n} more since the last report)' if n else ''


def _f32(values: npt.ArrayLike) -> array.array[float]:
    return array.array('f', np.asarray(values, dtype=np.float32).tobytes())


def _u8(values: npt.ArrayLike) -> array.array[int]:
    return array.array('B', np.asarray(values, dtype=np.uint8).tobytes())


class DriverNode(Node):
    """Talks to the boards, estimates and controls every segment, serves the hand controller."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('ted_array_driver', **kwargs)
        self.config = DriverConfig.from_parameters(
            declare_from_specs(self, DRIVER_PARAMS, 'driver.yaml'))
        cfg = self.config
        self.core = ArrayDriver(cfg, self._load_calibration(), time.monotonic())
        self.shape = self.core.shape
        self._lock = threading.Lock()            # guards self.core
        self._bus_lock = threading.Lock()        # serialises sends from both threads
        self._outbox: collections.deque[tuple[CycleState, int]] = collections.deque()
        self._publish_wake = self.create_guard_condition(self._publish_pending)
        self._stop = threading.Event()
        self.send_errors = 0
        self.receive_errors = 0
        self.undecodable_frames = 0      # receive errors that were one bad frame (see above)
        self.reopens = 0
        # Frames rejected before the core by their id alone (see _control_loop).
        self.foreign_ids = 0
        self._last_foreign: can.Message | None = None
        self._foreign_after = -1         # the core's decode_errors when it was rejected
        self._send_log = _Throttle(FAILURE_LOG_INTERVAL_S)
        self._receive_log = _Throttle(FAILURE_LOG_INTERVAL_S)
        self._consecutive_failures = 0
        self._reopen_backoff_s = 0.0     # 0 until a reopen; reset by a successful send
        self._next_reopen_s = 0.0
        self._latencies_ms: collections.deque[float] = collections.deque(maxlen=LATENCY_WINDOW)
        self._cycle_waiters: list[Future] = []
        self._goal_owner: dict[int, ServerGoalHandle] = {}
        self.bus: can.BusABC | None = None
        self._open_bus()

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
        self._action = ActionServer(
            self, SetTendons, 'set_tendons', execute_callback=self._execute_set_tendons,
            goal_callback=self._on_goal_request, cancel_callback=lambda _: CancelResponse.ACCEPT)
        self._excitation_action = ActionServer(
            self, RunExcitation, 'run_excitation', execute_callback=self._execute_excitation,
            goal_callback=self._on_excitation_request,
            cancel_callback=lambda _: CancelResponse.ACCEPT)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_timer(1.0, self._publish_diagnostics)
        with self._lock:
            frames = self.core.set_enabled(cfg.start_enabled)
        self._send(frames)
        # A thread waiting for the GIL gets it after at most this long (default 5 ms): the
        # control thread must not wait behind a message being built on the executor's.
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

    def _open_bus(self) -> None:
        can_cfg = self.config.can
        self.bus = open_bus(can_cfg.interface, can_cfg.channel, can_cfg.fd, can_cfg.bitrate,
                            can_cfg.data_bitrate)

    def _reopen_bus(self) -> None:
        """Close and open the bus again (control thread only), e.g. after bus-off."""
        self.get_logger().error('CAN bus keeps failing: closing and opening it again')
        self.reopens += 1
        with self._bus_lock:
            self._close_bus()
            try:
                self._open_bus()
            except (can.CanError, OSError, ValueError) as exc:
                self.get_logger().error(f'cannot reopen the CAN bus: {exc}')
        with self._lock:
            self.core.assembler.reset()

    def _close_bus(self) -> None:
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None

    # -- the control thread ---------------------------------------------------------------------

    def _control_loop(self) -> None:
        core = self.core
        # Every id the codec knows (board reports, and host frames, which the core counts
        # as another host's): anything else is rejected here, by a set lookup, without the
        # lock, the codec and its error message (a babbling node must not cost a cycle).
        known_ids = core.codec.board_frame_ids | core.codec.host_frame_ids
        counters = core.counters
        next_tick = time.monotonic()
        while not self._stop.is_set():
            bus = self.bus
            if bus is None or (self._consecutive_failures >= REOPEN_AFTER_FAILURES
                               and time.monotonic() >= self._next_reopen_s):
                self._consecutive_failures = 0
                self._reopen_bus()
                # Each reopen drops the reports being assembled: while the bus keeps failing
                # (bus-off without recovery), reopen less and less often.
                self._reopen_backoff_s = min(max(2.0 * self._reopen_backoff_s,
                                                 REOPEN_BACKOFF_MIN_S), REOPEN_BACKOFF_MAX_S)
                self._next_reopen_s = time.monotonic() + self._reopen_backoff_s
                if self.bus is None:
                    self._stop.wait(0.5)
                continue
            try:
                msg = bus.recv(timeout=max(0.0, next_tick - time.monotonic()))
            except (can.CanError, OSError, ValueError) as exc:
                self.receive_errors += 1
                if not _is_frame_error(exc):
                    if self._receive_log(time.monotonic()):
                        self.get_logger().warn(f'CAN receive failed: {exc}'
                                               f'{self._receive_log.take_suppressed()}')
                    self._consecutive_failures += 1
                    self._stop.wait(0.01)
                    continue
                self.undecodable_frames += 1
                if self._receive_log(time.monotonic()):
                    self.get_logger().warn(f'CAN frame lost: {exc} ({exc.__cause__})'
                                           f'{self._receive_log.take_suppressed()}')
                msg = None
            now = time.monotonic()
            if msg is not None and (msg.arbitration_id not in known_ids or msg.is_extended_id):
                self.foreign_ids += 1
                self._last_foreign = msg
                self._foreign_after = counters.decode_errors
                if now < next_tick:
                    continue
                msg = None
            frames: list[can.Message] = []
            with self._lock:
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
                self._send(result.commands)
                self._latencies_ms.append(1e3 * (time.monotonic() - now))
                # With the offset from the monotonic clock (the core's) to the wall clock (ROS
                # time), read here back to back: stamps then follow the cycles' own times.
                self._outbox.append(
                    (result.state, time.time_ns() - time.monotonic_ns()))
            if results:
                self._publish_wake.trigger()
            self._send(frames)

    # -- the executor thread ----------------------------------------------------------------------

    def _publish_pending(self) -> None:
        while self._outbox:
            self._publish(*self._outbox.popleft())

    def _send(self, frames: list[can.Message]) -> None:
        if not frames:
            return
        failed = False
        with self._bus_lock:
            bus = self.bus
            for msg in frames:
                if bus is None:
                    failed = True
                    break
                try:
                    bus.send(msg, timeout=0.002)
                except (can.CanError, OSError) as exc:
                    self.send_errors += 1
                    failed = True
                    if self._send_log(time.monotonic()):
                        self.get_logger().warn(f'CAN send failed: {exc}'
                                               f'{self._send_log.take_suppressed()}')
        # The control thread reopens the bus when the failures add up (see _control_loop).
        if failed:
            self._consecutive_failures += 1
        else:
            self._consecutive_failures = 0
            self._reopen_backoff_s = 0.0

    # -- publishing -------------------------------------------------------------------------------

    def _publish(self, s: CycleState, wall_offset_ns: int) -> None:
        # Stamp: when the cycle's readings were in (the control thread's monotonic clock,
        # mapped to the wall clock), not when the executor got round to publishing them, so
        # that readings line up with other recordings (the reference thermocouples).
        stamp_ns = int(s.time_s * 1e9) + wall_offset_ns
        stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        frame_id = self.config.frame_id
        shape = self.shape
        msg = ArrayState()
        msg.header.stamp = stamp
        msg.header.frame_id = frame_id
        msg.axes, msg.segments_per_axis = shape.axes, shape.segments_per_axis
        msg.cycle = s.cycle
        msg.enabled = s.enabled
        msg.feedback = s.feedback
        msg.heat_exchanger_c = float(s.heat_exchanger_c)
        msg.temperature_c = _f32(s.temperature_c)
        msg.static_temperature_c = _f32(s.static_temperature_c)
        msg.setpoint_c = _f32(s.setpoint_c)
        msg.seebeck_v = _f32(s.seebeck_v)
        msg.current_a = _f32(s.current_a)
        msg.duty = _f32(s.duty)
        msg.phase = _u8(s.phase)
        msg.segment_fault = _u8(s.segment_fault)
        msg.goal_hot_segments = _u8(s.goal)
        msg.hot_segments = _u8(s.hot_segments)
        msg.board_status = _u8(s.board_status)
        self.state_pub.publish(msg)

        temperature = SegmentTemperatures()
        temperature.header = msg.header
        temperature.axes, temperature.segments_per_axis = msg.axes, msg.segments_per_axis
        temperature.temperature_c = msg.temperature_c
        self.temperature_pub.publish(temperature)

        readings = BoardReadings()
        readings.header = msg.header
        readings.axes, readings.segments_per_axis = msg.axes, msg.segments_per_axis
        readings.rate_hz = float(s.rate_hz)
        readings.cycle = s.cycle
        readings.heat_exchanger_c = msg.heat_exchanger_c
        readings.seebeck_v = msg.seebeck_v
        readings.current_a = msg.current_a
        readings.duty = _f32(s.applied_duty)
        readings.joule_a2 = _f32(s.joule_a2)
        readings.peltier_w = _f32(s.peltier_w)
        readings.valid = _u8(s.valid)
        self.readings_pub.publish(readings)

        hx = Temperature()
        hx.header = msg.header
        hx.temperature = msg.heat_exchanger_c
        hx.variance = 0.0025      # the thermocouple's (0.05 degC)^2
        self.hx_pub.publish(hx)

        waiters, self._cycle_waiters = self._cycle_waiters, []
        for future in waiters:
            if not future.done():
                future.set_result(s)

    def latency_stats_ms(self) -> tuple[float, float]:
        """Return the median and 99th percentile of recent cycle latencies, ms."""
        if not self._latencies_ms:
            return math.nan, math.nan
        values = np.fromiter(self._latencies_ms, dtype=np.float64)
        return float(np.percentile(values, 50)), float(np.percentile(values, 99))

    def _publish_diagnostics(self) -> None:
        with self._lock:
            self._publish_diagnostics_locked()

    def _publish_diagnostics_locked(self) -> None:
        core = self.core
        counts = core.assembler.counts()
        now = time.monotonic()
        diag = DiagnosticArray()
        diag.header.stamp = self.get_clock().now().to_msg()
        p50, p99 = self.latency_stats_ms()
        c = core.counters
        bus = DiagnosticStatus(
            level=DiagnosticStatus.OK, name=f'{self.get_name()}: CAN bus',
            hardware_id=f'{self.config.can.interface}:{self.config.can.channel}')
        bus.message = 'ok'
        decode_errors = c.decode_errors + self.foreign_ids
        last_error = c.last_decode_error
        if self._last_foreign is not None and self._foreign_after == c.decode_errors:
            last_error = self._reason(self._last_foreign)   # the newest error was one of ours
        if self.send_errors or self.receive_errors or decode_errors:
            bus.level = DiagnosticStatus.WARN
            bus.message = 'errors on the bus (see values)'
        bus.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ('frames_received', c.frames + self.foreign_ids), ('decode_errors', decode_errors),
            ('last_decode_error', last_error), ('host_frames_seen', c.foreign_frames),
            ('send_errors', self.send_errors), ('receive_errors', self.receive_errors),
            ('undecodable_frames', self.undecodable_frames), ('bus_reopens', self.reopens),
            ('cycles', c.cycles), ('late_cycles', c.late_cycles),
            ('latency_p50_ms', f'{p50:.3f}'), ('latency_p99_ms', f'{p99:.3f}'),
            ('bus_load_worst_case_pct', f'{100 * core.bus_load:.1f}'),
            ('profile', core.profile.value))]
        diag.status.append(bus)
        states = core.last_status
        for a in range(self.shape.axes):
            status = DiagnosticStatus(name=f'{self.get_name()}: board {a}',
                                      hardware_id=f'axis {a}')
            age = now - core.last_seen_s[a]
            flags = states[a].flags if states[a] is not None else None
            if core.stale[a]:
                status.level, status.message = DiagnosticStatus.ERROR, 'stale: no data'
            elif flags and flags & ~0x10:
                status.level, status.message = DiagnosticStatus.WARN, f'flags {flags!r}'
            else:
                status.level, status.message = DiagnosticStatus.OK, 'ok'
            status.values = [KeyValue(key=k, value=str(v)) for k, v in (
                ('reports', int(c.reports[a])), ('sequence_gaps', int(counts.gaps[a])),
                ('incomplete_reports', int(counts.abandoned[a])),
                ('duplicate_frames', int(counts.duplicates[a])),
                ('stale_frames', int(counts.stale[a])),
                ('stale_events', int(c.stale_events[a])),
                ('age_s', f'{age:.3f}' if math.isfinite(age) else 'never'),
                ('flags', repr(flags)))]
            diag.status.append(status)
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
            with self._lock:
                self.core.set_goals(
                    np.frombuffer(bytes(msg.axis), np.uint8).astype(np.int64),
                    np.frombuffer(bytes(msg.hot_segments), np.uint8).astype(np.int64))
        except ValueError as exc:
            self.get_logger().warn(f'tendon_goals rejected: {exc}')

    def _on_override(self, msg: SegmentTemperatures) -> None:
        try:
            self._check_shape(msg)
            values = np.asarray(msg.temperature_c, dtype=np.float64).reshape(self.shape.shape)
            with self._lock:
                self.core.set_override(values)
        except ValueError as exc:
            self.get_logger().warn(f'setpoint_override rejected: {exc}')

    def _on_reference(self, msg: SegmentTemperatures) -> None:
        try:
            self._check_shape(msg)
            values = np.asarray(msg.temperature_c, dtype=np.float64).reshape(self.shape.shape)
            with self._lock:
                self.core.set_reference(values, time.monotonic())
        except ValueError as exc:
            self.get_logger().warn(f'reference_temperature rejected: {exc}',
                                   throttle_duration_sec=5.0)

    def _check_shape(self, msg: SegmentTemperatures) -> None:
        shape = self.shape
        if (msg.axes, msg.segments_per_axis) != (shape.axes, shape.segments_per_axis) or len(
                msg.temperature_c) != shape.size:
            raise ValueError(f'expected {shape.axes} x {shape.segments_per_axis} = {shape.size} '
                             f'values, got {msg.axes} x {msg.segments_per_axis} with '
                             f'{len(msg.temperature_c)}')

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response
                   ) -> SetBool.Response:
        with self._lock:
            frames = self.core.set_enabled(bool(request.data))
        self._send(frames)
        response.success = True
        response.message = 'outputs enabled' if request.data else 'outputs disabled'
        self.get_logger().info(response.message)
        return response

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        try:
            config = self.config.with_changes(**{p.name: p.value for p in params})
            with self._lock:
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

    # -- the set_tendons action -------------------------------------------------------------------

    def _on_goal_request(self, goal: SetTendons.Goal) -> GoalResponse:
        try:
            self._validate_goal(goal)
        except ValueError as exc:
            self.get_logger().warn(f'set_tendons goal rejected: {exc}')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _validate_goal(self, goal: SetTendons.Goal) -> None:
        axes, counts = bytes(goal.axis), bytes(goal.hot_segments)
        if len(axes) != len(counts) or not axes:
            raise ValueError(f'axis and hot_segments must be non-empty and of equal length, '
                             f'got {len(axes)} and {len(counts)}')
        if max(axes) >= self.shape.axes:
            raise ValueError(f'axis {max(axes)} out of range 0..{self.shape.axes - 1}')
        if max(counts) > self.shape.segments_per_axis:
            raise ValueError(f'hot_segments {max(counts)} above '
                             f'{self.shape.segments_per_axis}')
        if len(set(axes)) != len(axes):
            raise ValueError('an axis appears twice')
        if not math.isfinite(goal.timeout_s) or goal.timeout_s < 0.0:
            raise ValueError(f'timeout_s must be >= 0, got {goal.timeout_s}')

    def _next_cycle(self) -> Future:
        future = Future()
        self._cycle_waiters.append(future)
        return future

    async def _execute_set_tendons(self, handle: ServerGoalHandle) -> SetTendons.Result:
        goal = handle.request
        axes = list(bytes(goal.axis))
        counts = list(bytes(goal.hot_segments))
        started = time.monotonic()
        timeout = goal.timeout_s or self.config.action_timeout_s
        result = SetTendons.Result()
        for a in axes:
            previous = self._goal_owner.get(a)
            if previous is not None and previous.is_active:
                previous.abort()     # superseded; its execute loop notices and returns
            self._goal_owner[a] = handle
        with self._lock:
            self.core.set_goals(axes, counts)
        state: CycleState | None = None
        failing_since: float | None = None
        while True:
            state = await self._next_cycle()
            if any(int(state.goal[a]) != c for a, c in zip(axes, counts, strict=True)):
                # A cycle computed before the goal was set (or after another client changed
                # it): not evidence either way.
                if handle.is_active and time.monotonic() - started < timeout:
                    continue
            elapsed = time.monotonic() - started
            reached_counts = [int(state.hot_segments[a]) for a in axes]
            result.hot_segments = reached_counts
            result.elapsed = Duration(sec=int(elapsed), nanosec=int((elapsed % 1) * 1e9))
            if not handle.is_active:
                result.success = False
                result.message = 'superseded by a newer goal on the same axis'
                return result
            if handle.is_cancel_requested:
                with self._lock:
                    self.core.set_goals(axes, reached_counts)   # stay where we are
                handle.canceled()
                result.success = False
                result.message = 'canceled'
                return result
            if all(state.reached[a] for a in axes):
                handle.succeed()
                result.success = True
                result.message = f'reached in {elapsed:.2f} s'
                return result
            bad = [a for a in axes if not state.reachable[a]
                   or state.board_status[a] in (BoardState.STALE, BoardState.FAULT)]
            # A fault must persist before the goal is given up: one lost report makes a
            # board stale for a cycle, and a hand controller wants its goal kept through it.
            if bad or not state.enabled:
                failing_since = elapsed if failing_since is None else failing_since
            else:
                failing_since = None
            if failing_since is not None and elapsed - failing_since >= ABORT_AFTER_S:
                handle.abort()
                result.success = False
                result.message = (f'axis {bad[0]} cannot reach its goal: board '
                                  f'{BoardState(int(state.board_status[bad[0]])).name.lower()}, '
                                  f'{int(np.count_nonzero(state.segment_fault[bad[0]] == 0))}'
                                  ' healthy segments' if bad else 'outputs disabled')
                return result
            if elapsed > timeout:
                handle.abort()
                result.success = False
                result.message = f'timeout after {elapsed:.1f} s'
                return result
            feedback = SetTendons.Feedback(hot_segments=reached_counts, elapsed_s=elapsed)
            handle.publish_feedback(feedback)

    # -- the run_excitation action (calibration) -------------------------------------------

    def _excitation_params(self, goal: RunExcitation.Goal) -> ExcitationParams:
        default = ExcitationParams()
        if not math.isfinite(goal.plateau_s) or not 0.0 <= goal.plateau_s <= 600.0:
            raise ValueError(f'plateau_s must be within 0..600 s, got {goal.plateau_s}')
        levels = int(goal.levels) or len(default.heat_levels) + len(default.cool_levels)
        if not 3 <= levels <= 20:
            raise ValueError(f'levels must be within 3..20 (0 = default), got {goal.levels}')
        heat = tuple(float(v) for v in np.linspace(0.12, 0.48, levels - 2))
        return ExcitationParams(plateau_s=goal.plateau_s or default.plateau_s,
                                heat_levels=heat, cool_levels=default.cool_levels)

    def _on_excitation_request(self, goal: RunExcitation.Goal) -> GoalResponse:
        try:
            self._excitation_params(goal)
        except (ValueError, ConfigError) as exc:
            self.get_logger().warn(f'run_excitation goal rejected: {exc}')
            return GoalResponse.REJECT
        with self._lock:
            busy = self.core.excitation is not None
        if busy:
            self.get_logger().warn('run_excitation goal rejected: a program is running')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _execute_excitation(self, handle: ServerGoalHandle) -> RunExcitation.Result:
        program = ExcitationProgram(self.shape, self.config.estimation_rate_hz,
                                    self._excitation_params(handle.request),
                                    seed=int(handle.request.seed))
        with self._lock:
            self.core.start_excitation(program)
        started = time.monotonic()
        failing_since: float | None = None
        result = RunExcitation.Result()
        self.get_logger().info(f'calibration excitation: {program.duration_s:.0f} s, record '
                               'readings and reference_temperature now')
        while True:
            state = await self._next_cycle()
            elapsed = time.monotonic() - started
            result.elapsed = Duration(sec=int(elapsed), nanosec=int((elapsed % 1) * 1e9))
            with self._lock:
                running = self.core.excitation is program
            if handle.is_cancel_requested:
                with self._lock:
                    self.core.stop_excitation()
                handle.canceled()
                result.success, result.message = False, 'canceled'
                return result
            if not running and state.excitation_step < 0:
                handle.succeed()
                result.success = True
                result.message = f'excitation done in {elapsed:.0f} s'
                return result
            stale = [a for a in range(self.shape.axes)
                     if state.board_status[a] == BoardState.STALE]
            # As for set_tendons, a fault must persist: a board late by one report leaves a
            # few invalid samples, which the identification skips.
            failing_since = (None if state.enabled and not stale
                             else elapsed if failing_since is None else failing_since)
            if failing_since is not None and elapsed - failing_since >= ABORT_AFTER_S:
                with self._lock:
                    self.core.stop_excitation()
                handle.abort()
                result.success = False
                result.message = ('outputs disabled' if not state.enabled
                                  else f'board {stale[0]} stale: the recording is incomplete')
                return result
            step = max(state.excitation_step, 0)
            handle.publish_feedback(RunExcitation.Feedback(
                progress=step / program.steps, step=program.step_name(step)))

    # -- shutdown ---------------------------------------------------------------------------------

    def shutdown(self) -> None:
        """Zero every output, then close the bus (SIGINT, SIGTERM, destruction)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        if self.bus is not None:
            # Disable every board (zero duty, OutputsEnabled=0, Enable=0): stopped, not
            # abandoned to its watchdog.
            with self._lock:
                frames = self.core.set_enabled(False)
            self._send(frames)
        self._close_bus()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ted_array_driver driver``."""
    run(DriverNode, args, fatal=(ConfigError, CalibrationError, can.CanError, OSError))
