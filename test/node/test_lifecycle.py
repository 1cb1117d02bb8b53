"""The driver as a managed node: every transition, its failures, and what reaches the boards.

In-process against the sim node on a virtual CAN bus. The transitions are requested the way
a lifecycle manager (or ``ros2 lifecycle set``) requests them, through the node's
``change_state`` service; what the boards were told is read from the emulated firmware
(per-board Enable, the heartbeat's OutputsEnabled, the applied duty) and from a listener
on the bus that sees every host frame.
"""

from __future__ import annotations

import gc
import threading
import time
import uuid
from collections.abc import Callable

import can
import numpy as np
import pytest
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.msg import Log
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_srvs.srv import SetBool
from support import ActionClient, wait_future
from ted_array_msgs.action import SetTendons
from ted_array_msgs.msg import ArrayState, TendonGoals

from ted_array_driver.core.protocol import BOARD_CONTROL_ID, HEARTBEAT_ID, REPORT_ID
from ted_array_driver.io.can_link import open_bus
from ted_array_driver.ros.driver_node import DriverNode
from ted_array_driver.ros.run import StartupError


def wait_until(predicate: Callable[[], bool], timeout_s: float = 5.0, what: str = '') -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f'not within {timeout_s} s: {what}'
        time.sleep(0.01)


class HostFrames:
    """Every frame the host sends on the hand's virtual channel, with its receive time."""

    def __init__(self, channel: str) -> None:
        self.bus = can.Bus(interface='virtual', channel=channel, receive_own_messages=False)
        self.frames: list[tuple[float, can.Message]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.bus.recv(timeout=0.05)
            if msg is not None and msg.arbitration_id < REPORT_ID:
                self.frames.append((time.monotonic(), msg))

    def since(self, t: float) -> list[can.Message]:
        return [m for ts, m in list(self.frames) if ts >= t]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.bus.shutdown()


class Managed:
    """An in-process hand whose driver waits unconfigured, with a lifecycle client."""

    def __init__(self, hand) -> None:
        self.hand = hand
        self.driver = hand.driver
        self.firmware = hand.sim.sim.firmware if hand.sim is not None else None
        probe = hand.probe
        self.change = probe.create_client(ChangeState, '/ted_array_driver/change_state')
        self.get = probe.create_client(GetState, '/ted_array_driver/get_state')
        self.enable = probe.create_client(SetBool, 'enable')
        self.goals = probe.create_publisher(TendonGoals, 'tendon_goals', 10)
        self.log: list[Log] = []
        # Transient local, as rcl's /rosout writer is: a line logged before discovery matched
        # this reader to the driver's writer (the first configure runs right away) still
        # arrives, from the writer's history.
        probe.create_subscription(Log, '/rosout', self.log.append, QoSProfile(
            depth=1000, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        assert self.change.wait_for_service(timeout_sec=10.0)
        assert self.get.wait_for_service(timeout_sec=10.0)
        self.bus = HostFrames(hand.channel)

    def transition(self, transition_id: int) -> bool:
        request = ChangeState.Request(transition=Transition(id=transition_id))
        return bool(wait_future(self.change.call_async(request), 30.0).success)

    def state(self) -> str:
        return wait_future(self.get.call_async(GetState.Request())).current_state.label

    def call_enable(self, on: bool) -> SetBool.Response:
        assert self.enable.wait_for_service(timeout_sec=5.0)
        return wait_future(self.enable.call_async(SetBool.Request(data=on)))

    def errors(self) -> list[str]:
        return [m.msg for m in list(self.log) if m.name == 'ted_array_driver'
                and m.level >= Log.ERROR]

    def boards_disabled(self) -> bool:
        """Every board disabled (its Enable 0) and every output off."""
        fw = self.firmware
        return not fw.enabled.any() and not fw.applied_duty.any()

    def heat_everything(self) -> None:
        for _ in range(5):
            self.goals.publish(TendonGoals(axis=list(range(12)), hot_segments=[8] * 12))
            time.sleep(0.02)

    def close(self) -> None:
        self.bus.close()


@pytest.fixture
def managed(hand_factory):
    m = Managed(hand_factory(driver={'autostart': False}))
    yield m
    m.close()


def test_an_unconfigured_driver_says_nothing_on_the_bus_and_publishes_no_state(
        managed: Managed) -> None:
    time.sleep(0.3)
    assert managed.state() == 'unconfigured'
    assert managed.bus.frames == []
    assert managed.hand.states == []
    assert managed.driver.link is None
    # Power-on: the boards are disabled and nobody enabled them.
    assert not managed.firmware.enabled.any()


def test_every_transition_tells_the_boards_what_the_state_means(managed: Managed) -> None:
    m = managed
    # configure: the bus is open, the boards answer, every board is disabled.
    t = time.monotonic()
    assert m.transition(Transition.TRANSITION_CONFIGURE)
    assert m.state() == 'inactive'
    state = m.hand.wait_for(lambda s: all(b == ArrayState.BOARD_DISABLED
                                          for b in s.board_status), 5.0)
    assert not state.enabled and not any(state.duty)
    sent = m.bus.since(t)
    heartbeats = [f for f in sent if f.arbitration_id == HEARTBEAT_ID]
    controls = [f for f in sent if BOARD_CONTROL_ID <= f.arbitration_id < BOARD_CONTROL_ID + 12]
    assert heartbeats and all(f.data[1] & 1 == 0 for f in heartbeats)   # OutputsEnabled 0
    assert {f.arbitration_id - BOARD_CONTROL_ID for f in controls} == set(range(12))
    assert all(f.data[0] & 1 == 0 for f in controls)                      # Enable 0
    assert m.boards_disabled() and not m.firmware.outputs_enabled
    # A goal given while inactive is not taken.
    m.heat_everything()
    time.sleep(0.2)
    assert not any(m.hand.states[-1].goal_hot_segments)

    # activate: re-armed, enabled, and it controls.
    assert m.transition(Transition.TRANSITION_ACTIVATE)
    assert m.state() == 'active'
    wait_until(lambda: m.firmware.enabled.all() and m.firmware.outputs_enabled, 2.0,
               'boards enabled')
    m.heat_everything()
    m.hand.wait_for(lambda s: s.enabled and any(d > 0 for d in s.duty), 5.0)
    wait_until(lambda: (m.firmware.applied_duty > 0).any(), 2.0, 'duty applied')

    # deactivate: every output off at once, boards disabled, the state still published.
    t = time.monotonic()
    assert m.transition(Transition.TRANSITION_DEACTIVATE)
    assert time.monotonic() - t < 1.0
    wait_until(lambda: m.boards_disabled() and not m.firmware.outputs_enabled, 0.2,
               'every output off within 200 ms')
    assert m.state() == 'inactive'
    cycle = m.hand.states[-1].cycle
    state = m.hand.wait_for(lambda s: s.cycle > cycle + 10, 5.0)
    assert not state.enabled and not any(state.duty)
    assert m.driver.link is not None and m.driver.link.is_open

    # cleanup: the bus is closed; the boards, disabled, do not trip their watchdogs.
    assert m.transition(Transition.TRANSITION_CLEANUP)
    assert m.state() == 'unconfigured'
    time.sleep(0.1)
    t, published = time.monotonic(), len(m.hand.states)
    time.sleep(0.4)
    assert m.bus.since(t) == [] and len(m.hand.states) == published
    assert m.driver.link is None
    assert m.boards_disabled() and not m.firmware.watchdog_tripped.any()

    # And again from the start: configure reopens the bus, activate enables.
    assert m.transition(Transition.TRANSITION_CONFIGURE)
    assert m.transition(Transition.TRANSITION_ACTIVATE)
    wait_until(lambda: m.firmware.enabled.all(), 2.0, 'boards enabled again')
    assert not any(m.hand.wait_for(lambda s: s.enabled, 5.0).goal_hot_segments), \
        'activation holds the tendons where they are'


@pytest.mark.parametrize('setup', [
    [], [Transition.TRANSITION_CONFIGURE],
    [Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE]],
    ids=['unconfigured', 'inactive', 'active'])
def test_shutdown_from_any_state_leaves_every_board_disabled(managed: Managed,
                                                              setup: list[int]) -> None:
    m = managed
    for transition in setup:
        assert m.transition(transition)
    if setup:
        m.heat_everything()
        time.sleep(0.3)
    label = m.state()
    shutdown = {'unconfigured': Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
                'inactive': Transition.TRANSITION_INACTIVE_SHUTDOWN,
                'active': Transition.TRANSITION_ACTIVE_SHUTDOWN}[label]
    assert m.transition(shutdown)
    assert m.state() == 'finalized'
    wait_until(m.boards_disabled, 0.2, 'every board disabled')
    time.sleep(0.3)
    t = time.monotonic()
    time.sleep(0.2)
    assert m.bus.since(t) == [] and m.driver.link is None
    assert m.boards_disabled() and not m.firmware.watchdog_tripped.any()


def test_a_configure_without_a_bus_fails_with_the_reason_and_a_retry_succeeds(
        hand_factory) -> None:
    attempts = []

    def flaky_bus(interface, channel, fd=False, bitrate=None, data_bitrate=None):
        attempts.append(channel)
        if len(attempts) == 1:
            raise can.CanInterfaceNotImplementedError('no such device: can0 is down')
        return open_bus(interface, channel, fd, bitrate, data_bitrate)

    m = Managed(hand_factory(driver={'autostart': False}, bus_factory=flaky_bus))
    try:
        assert not m.transition(Transition.TRANSITION_CONFIGURE)
        assert m.state() == 'unconfigured'
        assert 'can0 is down' in m.driver.transition_error
        wait_until(lambda: any('configure failed' in e and 'can0 is down' in e
                               for e in m.errors()), 5.0, 'the reason in the log')
        assert m.bus.frames == []
        assert m.transition(Transition.TRANSITION_CONFIGURE)
        assert m.transition(Transition.TRANSITION_ACTIVATE)
        m.heat_everything()
        m.hand.wait_for(lambda s: any(d > 0 for d in s.duty), 5.0)
    finally:
        m.close()


def test_a_bad_calibration_fails_configure_with_the_reason_and_the_node_stays_up(
        hand_factory, tmp_path) -> None:
    bad = tmp_path / 'hand.yaml'
    bad.write_text('version: 1\nthis is: not a calibration\n')
    m = Managed(hand_factory(driver={'autostart': False, 'calibration_file': str(bad)}))
    try:
        for _ in range(2):      # a retry fails the same way; nothing crashes
            assert not m.transition(Transition.TRANSITION_CONFIGURE)
            assert m.state() == 'unconfigured'
        assert str(bad) in m.driver.transition_error
        wait_until(lambda: any('configure failed' in e for e in m.errors()), 5.0, 'logged')
        assert m.bus.frames == [] and m.hand.states == []
    finally:
        m.close()


def test_an_invalid_combination_fails_configure_and_a_valid_change_lets_it_succeed(
        hand_factory) -> None:
    m = Managed(hand_factory(driver={'autostart': False, 'hot_setpoint_c': 115.0}))
    try:
        assert not m.transition(Transition.TRANSITION_CONFIGURE)
        assert 'below max_temp_c' in m.driver.transition_error
        result = m.driver.set_parameters([Parameter('hot_setpoint_c', value=95.0)])[0]
        assert result.successful, result.reason
        assert m.transition(Transition.TRANSITION_CONFIGURE)
        assert m.driver.config.segments.hot_setpoint_c == 95.0
    finally:
        m.close()


def test_autostart_with_a_bad_calibration_raises_the_reason(context: Context) -> None:
    with pytest.raises(StartupError, match='calibration'):
        DriverNode(context=context, parameter_overrides=[
            Parameter('can_channel', value=f'x_{uuid.uuid4().hex[:6]}'),
            Parameter('calibration_file', value='/nonexistent/hand.yaml')])


def test_the_enable_service_cannot_enable_an_inactive_driver(managed: Managed) -> None:
    m = managed
    response = m.call_enable(True)
    assert not response.success and 'not configured' in response.message
    assert m.transition(Transition.TRANSITION_CONFIGURE)
    response = m.call_enable(True)
    assert not response.success and 'activate' in response.message
    time.sleep(0.2)
    assert m.boards_disabled()
    assert m.call_enable(False).success
    assert m.transition(Transition.TRANSITION_ACTIVATE)
    assert m.call_enable(False).success
    wait_until(lambda: not m.firmware.outputs_enabled, 1.0, 'outputs off')
    assert m.state() == 'active'
    assert m.call_enable(True).success
    wait_until(lambda: m.firmware.outputs_enabled and m.firmware.enabled.all(), 1.0,
               're-armed')


def test_goals_are_refused_while_inactive_and_end_when_the_driver_is_deactivated(
        managed: Managed) -> None:
    m = managed
    client = ActionClient(m.hand.probe, SetTendons, 'set_tendons')
    assert client.wait_for_server(timeout_sec=5.0)
    goal = SetTendons.Goal(axis=[3], hot_segments=[8], timeout_s=30.0)
    assert m.transition(Transition.TRANSITION_CONFIGURE)
    assert not wait_future(client.send_goal_async(goal)).accepted
    assert m.transition(Transition.TRANSITION_ACTIVATE)
    handle = wait_future(client.send_goal_async(goal))
    assert handle.accepted
    m.hand.wait_for(lambda s: s.goal_hot_segments[3] == 8, 5.0)
    assert m.transition(Transition.TRANSITION_DEACTIVATE)
    response = wait_future(handle.get_result_async(), 5.0)
    assert not response.result.success
    assert 'deactivated' in response.result.message
    # States of cycles closed before the deactivation may still be on their way: judge a
    # later one.
    cycle = m.hand.states[-1].cycle
    state = m.hand.wait_for(lambda s: s.cycle > cycle + 10, 5.0)
    assert np.all(np.asarray(state.duty) == 0.0)
    assert m.boards_disabled()


def test_a_driver_collected_after_its_successor_leaves_the_successors_log_on_rosout(
        context: Context) -> None:
    # rcl keys /rosout publishers by logger name: a destroyed driver that the garbage
    # collector finalizes later must not take its successor's publisher with it.
    gc.disable()
    try:
        old = DriverNode(context=context, parameter_overrides=[
            Parameter('autostart', value=False)])
        old.destroy_node()
        new = DriverNode(context=context, parameter_overrides=[
            Parameter('autostart', value=False)])
        del old
        gc.collect()
    finally:
        gc.enable()
    probe = Node('probe', context=context)
    log: list[str] = []
    probe.create_subscription(Log, '/rosout', lambda m: log.append(m.msg), QoSProfile(
        depth=1000, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    try:
        new.get_logger().error('still on /rosout')
        deadline = time.monotonic() + 5.0
        while 'still on /rosout' not in log and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert 'still on /rosout' in log
    finally:
        executor.shutdown()
        new.destroy_node()
        probe.destroy_node()
