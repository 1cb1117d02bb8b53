"""The driver node: the ROS 2 shell around :class:`ted_array_driver.core.cycle.ArrayDriver`.

`ros2 run ted_array_driver driver`. A managed (lifecycle) node, as ros2_socketcan's and
ros2_canopen's drivers are:

* **configure**: validate the parameters, load the calibration, open the bus, start the
  control thread and see which boards answer; every board stays disabled;
* **activate**: re-arm the boards and enable the outputs (``start_enabled``);
* **deactivate**: every output off at once and the boards disabled; the bus stays open and
  the state is still published; goals end;
* **cleanup**: close the bus; **shutdown** (from any state) leaves every board disabled.

``autostart`` (default true) runs configure and activate at start, so that the driver
comes up controlling as an unmanaged node would. Two threads while configured:

* the control thread owns the bus (:class:`ted_array_driver.io.can_link.CanLink`): it
  receives every frame, feeds the core, sends a cycle's duty commands the moment its last
  report is in (plus the heartbeat every 20 ms), then publishes the cycle's messages: a
  cycle costs the executor nothing (handing each over through a guard condition cost its
  wait-set and task machinery ~15% of a core), nor does /clock (ros/clock_feed.py);
* the executor thread serves subscriptions, services, actions, parameters, transitions
  and the 1 Hz /diagnostics; it is woken per cycle only while an action waits.

Both reach the core only under one lock; the core is single-threaded code. Safety timing
(staleness, watchdog, action timeouts, /diagnostics) runs on the steady clock; stamps are
the node's clock (sim time under ``use_sim_time``).
"""

from __future__ import annotations

import collections
import functools
import gc
import math
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

import can
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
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
from ted_array_driver.core.geometry import SEGMENTS_PER_AXIS, ArrayShape
from ted_array_driver.io.can_link import BusFactory, CanLink, open_bus
from ted_array_driver.ros.actions import ExcitationServer, SetTendonsServer
from ted_array_driver.ros.clock_feed import ClockFeed
from ted_array_driver.ros.diagnostics import HealthLog, LinkSnapshot, diagnostics, start_warning
from ted_array_driver.ros.messages import cycle_messages, goals_of, segment_values, stamp_of
from ted_array_driver.ros.params import declare_from_specs
from ted_array_driver.ros.run import StartupError, run
from ted_array_driver.ros.stamps import CycleStamps

#: Cycle latencies kept for the statistics in /diagnostics.
LATENCY_WINDOW = 2000
#: A parsed command message (see DriverNode._command).
T = TypeVar('T')
#: Housekeeping period of the control thread: heartbeat, stale detection, late cycles, s.
TIMER_PERIOD_S = HEARTBEAT_INTERVAL_S
#: GIL switch interval of the driver process, s (Python's default is 5 ms): the control
#: thread must not wait behind a callback running on the executor's.
GIL_SWITCH_INTERVAL_S = 0.0005
#: Configure waits this long for every board to answer, s (50 report periods); boards that
#: answer later are taken up when they do.
BOARD_WAIT_S = 1.0
#: The parameters this node owns; any other name (use_sim_time, qos_overrides.*) is rclpy's.
OWNED_PARAMETERS = frozenset(spec.name for spec in DRIVER_PARAMS)
#: What a failed configure can raise: bad parameters, calibration, bus.
CONFIGURE_ERRORS = (ConfigError, CalibrationError, can.CanError, OSError, ValueError)


def settle_memory() -> None:
    """Collect once, then exempt every object alive from the garbage collector.

    rclpy, numpy and the messages leave tens of thousands of objects behind the start; the
    first full collections would stop the process for tens of ms to scan them, long enough
    for the boards to miss the host. Called by ``main``, before the first frame out.
    """
    gc.collect()
    gc.freeze()


class DriverNode(LifecycleNode):
    """Talks to the boards, estimates and controls every segment, serves the hand controller."""

    def __init__(self, bus_factory: BusFactory = open_bus, freeze_gc: bool = False,
                 **kwargs: Any) -> None:
        super().__init__('ted_array_driver', **kwargs)
        self._bus_factory = bus_factory
        values = declare_from_specs(self, DRIVER_PARAMS, 'driver.yaml')
        # axes is read-only: the shape is known (and checked again at configure).
        self.shape = ArrayShape(int(values['axes']), SEGMENTS_PER_AXIS)
        self.lock = threading.Lock()             # guards self.core
        # Set by configure, cleared by cleanup; the config follows parameter changes.
        self.config: DriverConfig | None = None
        self.core: ArrayDriver | None = None
        self.link: CanLink | None = None
        self.health: HealthLog | None = None     # logs health transitions, per configure
        self._active = False
        #: The reason of the last failed transition ('' after a successful one).
        self.transition_error = ''
        self._thread: threading.Thread | None = None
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
        self._frame_id, self.stamps = '', CycleStamps()

        self.state_pub = self.create_publisher(ArrayState, 'state', 10)
        self.temperature_pub = self.create_publisher(SegmentTemperatures, 'temperature', 10)
        self.readings_pub = self.create_publisher(BoardReadings, 'readings', 10)
        self.hx_pub = self.create_publisher(Temperature, 'heat_exchanger_temperature', 10)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(TendonGoals, 'tendon_goals', self._on_goals, 10)
        self.create_subscription(SegmentTemperatures, 'setpoint_override', self._on_override, 10)
        self._reference_sub: Any = None
        self.create_service(SetBool, 'enable', self._on_enable)
        self.set_tendons = SetTendonsServer(self, self)
        self.excitation = ExcitationServer(self, self)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.clock_feed = ClockFeed(self)
        self.create_timer(1.0, self._publish_diagnostics,   # steady: fires without /clock
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        if freeze_gc:
            settle_memory()      # before the first frame: the boards' watchdog starts with it
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        if values['autostart']:
            for transition in (self.trigger_configure, self.trigger_activate):
                if transition() != TransitionCallbackReturn.SUCCESS:
                    self._teardown()
                    self.destroy_node()
                    raise StartupError(f'autostart failed: {self.transition_error}')

    @property
    def is_active(self) -> bool:
        """Whether the node is in the active state (outputs may be enabled)."""
        return self._active

    # -- lifecycle transitions ----------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self._configure()
        except CONFIGURE_ERRORS as exc:
            self._teardown()
            return self._failed('configure', exc)
        self.transition_error = ''
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        assert self.core is not None and self.link is not None and self.config is not None
        with self.lock:
            core = self.core
            # Hold every tendon: a goal given before deactivation moves nothing now.
            if self._newest is not None:
                core.set_goals(np.arange(self.shape.axes), self._newest.hot_segments)
            frames = core.set_enabled(self.config.start_enabled)
            self._active = True
        self.link.send(frames)
        self.get_logger().info('active: outputs ' + (
            'enabled' if self.config.start_enabled else 'disabled until the enable service'))
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._disable()
        self.get_logger().info('inactive: every output off, boards disabled; state published')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        self.get_logger().info('unconfigured: bus closed')
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def _failed(self, transition: str, exc: BaseException) -> TransitionCallbackReturn:
        self.transition_error = str(exc)
        self.get_logger().error(f'{transition} failed: {exc}')
        return TransitionCallbackReturn.FAILURE

    def _configure(self) -> None:
        """Build everything from the parameters; raise one of CONFIGURE_ERRORS on failure."""
        config = DriverConfig.from_parameters(self._owned_values())
        calibration = self._load_calibration(config)
        core = ArrayDriver(config, calibration.params, time.monotonic(), calibration.wire)
        frames = core.set_enabled(False)         # inactive: every board disabled
        logger = self.get_logger()
        link = CanLink(config.can, self._bus_factory, warn=logger.warn, error=logger.error)
        link.open()
        with self.lock:
            self.config, self.core, self.link = config, core, link
            self.health = HealthLog(logger, core, time.monotonic())
            self._frame_id = config.frame_id
            self._newest = self._delivered = None
            self.foreign_ids, self._last_foreign, self._foreign_after = 0, None, -1
            self._latencies_ms.clear()
        self._follow_feedback_mode()
        link.send(frames)
        self._stop.clear()
        self._thread = threading.Thread(target=self._control_loop, name='control',
                                        daemon=True)
        self._thread.start()
        if not config.calibration_file:
            logger.warn(
                "no calibration_file: using the seed's b_ss = 98.4 degC/V and d_ss = 7.37 "
                "degC/A^2 for every segment; estimates will be off by the segments' spread")
        answering = self._wait_for_boards(BOARD_WAIT_S)
        logger.info(
            f'configured: {config.axes} boards on {config.can.interface}:{config.can.channel} '
            f'({core.profile.value}, {config.estimation_rate_hz:g} Hz, bus load '
            f'{100 * core.bus_load:.0f}%), feedback {config.feedback}'
            f'{", use_sim_time" if self.get_clock().ros_time_is_active else ""}; '
            f'{len(answering)} of {config.axes} boards answer')
        warning = start_warning(answering, config.axes, BOARD_WAIT_S)
        if warning:
            logger.warn(warning)

    def _wait_for_boards(self, timeout_s: float) -> list[int]:
        """Wait until every board has reported (at most ``timeout_s``); return those that did."""
        assert self.core is not None
        deadline = time.monotonic() + timeout_s
        while True:
            with self.lock:
                seen = np.isfinite(self.core.last_seen_s)
            if seen.all() or time.monotonic() >= deadline:
                return [int(a) for a in np.flatnonzero(seen)]
            time.sleep(0.01)

    def _disable(self) -> None:
        """Every output off at once, boards disabled, goals ended (the bus stays open)."""
        with self.lock:
            self._active = False
            core = self.core
            frames = core.set_enabled(False) if core is not None else []
            if core is not None:
                core.stop_excitation()
        if self.link is not None:
            self.link.send(frames)
        self._end_waiters()

    def _teardown(self) -> None:
        """Disable every board, stop the control thread, close the bus (idempotent)."""
        self._disable()
        self._stop.set()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._thread = None
        link = self.link
        if link is not None and link.is_open:
            # The control thread has stopped: this is the last word the boards hear. Disable
            # every board (zero duty, OutputsEnabled=0, Enable=0): stopped, not abandoned to
            # its watchdog.
            with self.lock:
                frames = self.core.set_enabled(False) if self.core is not None else []
            link.send(frames)
        if link is not None:
            link.close()
        with self.lock:
            self.core = self.link = self.config = None
        if self._reference_sub is not None:
            self.destroy_subscription(self._reference_sub)
            self._reference_sub = None

    # -- setup ------------------------------------------------------------------------------

    def _owned_values(self) -> dict[str, Any]:
        return {name: self.get_parameter(name).value for name in OWNED_PARAMETERS}

    def _load_calibration(self, cfg: DriverConfig) -> Calibration:
        shape = ArrayShape(cfg.axes, SEGMENTS_PER_AXIS)
        if not cfg.calibration_file:
            return Calibration.seed_default(shape, cfg.estimation_rate_hz)
        calibration = Calibration.load(cfg.calibration_file, shape)
        self.get_logger().info(
            f'calibration {cfg.calibration_file}: fitted at {calibration.rate_hz:g} Hz on '
            f'{calibration.provenance.source}')
        return calibration.at_rate(cfg.estimation_rate_hz)

    # -- the control thread ---------------------------------------------------------------------

    def _control_loop(self) -> None:
        core = self.core
        link = self.link
        assert core is not None and link is not None
        clock = self.get_clock()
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
            now = self.stamps.took(msg)          # time.monotonic(); keeps the receive time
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
                # The offset from the monotonic clock (the core's) to the node's clock,
                # read back to back: stamps then follow the cycles' own times; under
                # use_sim_time, the sim's /clock as it sent it (ros/stamps.py).
                sim_time_at = self.clock_feed.take()
                offset_ns = clock.now().nanoseconds - time.monotonic_ns()
                try:
                    for result in results:
                        self._publish(result.state, offset_ns, sim_time_at)
                except Exception as exc:  # noqa: BLE001 - publishing must not stop control
                    # rclpy's signal handler shuts the context down before shutdown() stops
                    # this thread: publishing then fails, and the boards stay commanded.
                    if self.context.ok() and not self._stop.is_set():
                        self.get_logger().error(f'publishing cycle {result.state.cycle} '
                                                f'failed: {exc}', throttle_duration_sec=5.0)

    # -- publishing (on the control thread, once the commands are out) -----------------------

    def _publish(self, s: CycleState, clock_offset_ns: int,
                 sim_time_at: Callable[[int], int | None] | None) -> None:
        # Stamp (ros/stamps.py): when the kernel took the cycle's newest report (under
        # use_sim_time, the sim's time then), so that readings line up with other recordings.
        stamp = stamp_of(self.stamps.stamp_ns(s, clock_offset_ns, sim_time_at))
        out = cycle_messages(s, self.shape, stamp, self._frame_id)
        self.state_pub.publish(out.state)
        self.temperature_pub.publish(out.temperature)
        self.readings_pub.publish(out.readings)
        self.hx_pub.publish(out.heat_exchanger)
        self._newest = s
        health = self.health
        if health is not None:
            health.on_cycle(s, self.foreign_ids)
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
        self.clock_feed.take()
        p50, p99 = self.latency_stats_ms()
        with self.lock:
            core, link = self.core, self.link
            if core is None or link is None:
                return                  # unconfigured: no bus to report on
            reason = ''
            if self._last_foreign is not None and (
                    self._foreign_after == core.counters.decode_errors):
                reason = self._reason(core, self._last_foreign)  # the newest error was ours
            now_s = time.monotonic()
            frame_age_s = self.health.monitor.frame_age_s(now_s) if self.health else math.inf
            extra = LinkSnapshot(self.foreign_ids, reason, p50, p99, frame_age_s)
            diag = diagnostics(self.get_name(), core, link, extra, now_s,
                               self.get_clock().now())
        self.diagnostics_pub.publish(diag)

    @staticmethod
    def _reason(core: ArrayDriver, msg: can.Message) -> str:
        """Return the codec's reason for rejecting ``msg`` (built at 1 Hz, not per frame)."""
        try:
            core.codec.decode(msg)
            return ''
        except ProtocolError as exc:
            return str(exc)

    # -- ROS inputs -------------------------------------------------------------------------------

    def _commandable(self, topic: str) -> ArrayDriver | None:
        """Return the core if commands are taken now (active), else warn and return None."""
        core = self.core
        if core is None or not self._active:
            self.get_logger().warn(f'{topic} ignored: the driver is not active',
                                   throttle_duration_sec=5.0)
            return None
        return core

    def _command(self, topic: str, parse: Callable[[], T],
                 apply: Callable[[ArrayDriver, T], None]) -> None:
        """Parse a command message and apply it to the core if active (else it is ignored).

        A ValueError of either (a malformed or out-of-range command) is logged and changes
        nothing.
        """
        try:
            command = parse()
            with self.lock:
                core = self._commandable(topic)
                if core is not None:
                    apply(core, command)
        except ValueError as exc:
            self.get_logger().warn(f'{topic} rejected: {exc}')

    def _on_goals(self, msg: TendonGoals) -> None:
        self._command('tendon_goals', lambda: goals_of(msg), self._set_goals)

    def _set_goals(self, core: ArrayDriver, goals: tuple[Any, Any]) -> None:
        """Set the goals; an action goal on these axes is preempted (its result says so)."""
        core.set_goals(*goals)
        self.set_tendons.preempt(goals[0], 'a tendon_goals message')

    def _on_override(self, msg: SegmentTemperatures) -> None:
        self._command('setpoint_override', lambda: segment_values(msg, self.shape),
                      lambda core, values: core.set_override(values))

    def _on_reference(self, msg: SegmentTemperatures) -> None:
        try:
            values = segment_values(msg, self.shape)
            with self.lock:
                if self.core is not None:
                    self.core.set_reference(values, time.monotonic())
        except ValueError as exc:
            self.get_logger().warn(f'reference_temperature rejected: {exc}',
                                   throttle_duration_sec=5.0)

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response
                   ) -> SetBool.Response:
        enable = bool(request.data)
        with self.lock:
            core, link = self.core, self.link
            # Inactive, the outputs are off already; only activation turns them on.
            refused = core is None or link is None or (enable and not self._active)
            frames = [] if refused or core is None else core.set_enabled(enable)
        if refused:
            response.success = False
            response.message = ('the driver is not active: activate it (lifecycle) to enable '
                                'the outputs' if core is not None else
                                'the driver is not configured: no bus')
            self.get_logger().warn(f'enable {enable} refused: {response.message}')
            return response
        assert link is not None
        link.send(frames)
        response.success = True
        response.message = 'outputs enabled' if enable else 'outputs disabled'
        self.get_logger().info(response.message)
        return response

    # -- parameters: validated whole in the on-set callback, applied in the post-set one -----

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in params if p.name in OWNED_PARAMETERS}
        if not changes:
            return SetParametersResult(successful=True)    # use_sim_time etc.: rclpy's
        try:
            DriverConfig.from_parameters({**self._owned_values(), **changes})
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        if not any(p.name in OWNED_PARAMETERS for p in params):
            return
        with self.lock:
            if self.core is None:
                return              # unconfigured: configure reads the parameters
            try:
                config = DriverConfig.from_parameters(self._owned_values())
                self.core.set_config(config)
            except ConfigError as exc:      # validated already: a bug if it happens
                self.get_logger().error(f'parameter change not applied: {exc}')
                return
            self.config = config
        self._follow_feedback_mode()

    def _follow_feedback_mode(self) -> None:
        # The reference thermocouples are only listened to when they are the feedback (the
        # seed's comparison experiment): 96 floats at 50 Hz are not free.
        wanted = self.config is not None and self.config.feedback == 'reference'
        if wanted and self._reference_sub is None:
            self._reference_sub = self.create_subscription(
                SegmentTemperatures, 'reference_temperature', self._on_reference, 10)
        elif not wanted and self._reference_sub is not None:
            self.destroy_subscription(self._reference_sub)
            self._reference_sub = None

    # -- the actions' clock: one wake-up per cycle ------------------------------------------

    def next_cycle(self) -> Future:
        """Return a future done with the newest cycle's state once the next is published.

        Done with None at once while the node is not active (and for every waiter when it
        is deactivated): the goals waiting on it end.
        """
        future = Future()
        if not self._active:
            future.set_result(None)
            return future
        with self._waiters_lock:
            self._cycle_waiters.append(future)
        return future

    def _end_waiters(self) -> None:
        with self._waiters_lock:
            waiters, self._cycle_waiters = self._cycle_waiters, []
        for future in waiters:
            if not future.done():
                future.set_result(None)

    # -- shutdown ---------------------------------------------------------------------------------

    def shutdown(self) -> None:
        """Disable every board, then close the bus (SIGINT, SIGTERM, destruction).

        Through the lifecycle's shutdown transition while the context is up; directly (the
        same work) once rclpy has shut it down on a signal.
        """
        if self.context.ok():
            try:
                self.trigger_shutdown()
            except Exception as exc:  # noqa: BLE001 - already finalized, or the context went
                self.get_logger().debug(f'shutdown transition: {exc}')
        self._teardown()

    def destroy_node(self) -> None:
        """Destroy the node, its action servers and its lifecycle state machine.

        rclpy's destroy_node leaves those three, which hold the rcl node, to the collector.
        rcl keys the /rosout publisher by logger name: collected later, they would unregister
        that of a node of the same name created meanwhile (a restart in the same process).
        """
        self.set_tendons.server.destroy()
        self.excitation.server.destroy()
        self.clock_feed.close()
        super().destroy_node()
        self._state_machine.destroy_when_not_in_use()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ted_array_driver driver``."""
    run(functools.partial(DriverNode, freeze_gc=True), args, fatal=CONFIGURE_ERRORS)
