"""The driver node in-process against the sim node: ROS interface and bad input."""

from __future__ import annotations

import gc
import math
import re
import time

import numpy as np
import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.context import Context
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool
from support import DISCOVERY_S, ActionClient, wait_future
from ted_array_msgs.action import SetTendons
from ted_array_msgs.msg import ArrayState, SegmentTemperatures, TendonGoals

from ted_array_driver.io.can_link import open_bus
from ted_array_driver.ros.driver_node import DriverNode


def test_the_driver_publishes_every_cycle_with_every_board_ok(hand) -> None:
    state = hand.wait_for(lambda s: s.cycle > 20)
    assert (state.axes, state.segments_per_axis) == (12, 8)
    assert list(state.board_status) == [ArrayState.BOARD_OK] * 12
    assert len(state.temperature_c) == 96 and all(math.isfinite(t) for t in state.temperature_c)
    assert state.enabled and state.feedback == 'dynamic'
    # The thermal estimator (the default) publishes each segment's austenite fraction and
    # each tendon's contraction, their mean; the idle hand is martensite.
    fraction = np.asarray(state.austenite_fraction)
    assert fraction.shape == (96,) and np.all((fraction >= 0.0) & (fraction <= 1.0))
    np.testing.assert_allclose(state.contraction, fraction.reshape(12, 8).mean(axis=1),
                               atol=1e-6)
    # ... and each estimate's 1 sigma: wide while the start's transient settles (its rate
    # term decays over 1 s), then near the calibration's floor, a fraction of a degree.
    sigma = np.asarray(state.temperature_sigma_c)
    assert sigma.shape == (96,) and np.all(sigma >= 0.01)
    state = hand.wait_for(lambda s: s.cycle > 300)
    assert np.all(np.asarray(state.temperature_sigma_c) < 1.0)


def test_a_tendon_goal_on_the_topic_is_taken_up(hand) -> None:
    pub = hand.probe.create_publisher(TendonGoals, 'tendon_goals', 10)
    hand.wait_for(lambda s: pub.get_subscription_count() > 0 or True)
    for _ in range(5):
        pub.publish(TendonGoals(axis=[2, 7], hot_segments=[3, 1]))
        time.sleep(0.05)
    state = hand.wait_for(lambda s: s.goal_hot_segments[2] == 3)
    assert state.goal_hot_segments[7] == 1


@pytest.mark.parametrize('axis, counts', [
    ([12], [1]), ([0], [9]), ([0, 1], [1]), ([3, 3], [1, 2])])
def test_a_malformed_goal_message_changes_nothing(hand, axis, counts) -> None:
    pub = hand.probe.create_publisher(TendonGoals, 'tendon_goals', 10)
    for _ in range(5):
        pub.publish(TendonGoals(axis=axis, hot_segments=counts))
        time.sleep(0.05)
    time.sleep(0.2)
    assert not any(hand.states[-1].goal_hot_segments)


def test_set_tendons_succeeds_when_the_tendon_has_its_count(hand) -> None:
    client = ActionClient(hand.probe, SetTendons, 'set_tendons')
    assert client.wait_for_server(timeout_sec=DISCOVERY_S)
    feedback = []
    handle = wait_future(client.send_goal_async(
        SetTendons.Goal(axis=[4], hot_segments=[2], timeout_s=30.0),
        feedback_callback=lambda f: feedback.append(f.feedback.hot_segments[0])))
    assert handle.accepted
    result = wait_future(handle.get_result_async(), 40.0).result
    assert result.success, result.message
    assert list(result.hot_segments) == [2]
    assert feedback and max(feedback) <= 2
    state = hand.states[-1]
    assert state.hot_segments[4] == 2
    assert sum(p == ArrayState.PHASE_HOT for p in state.phase[32:40]) == 2


@pytest.mark.parametrize('goal', [
    SetTendons.Goal(axis=[12], hot_segments=[1]), SetTendons.Goal(axis=[0], hot_segments=[9]),
    SetTendons.Goal(axis=[0, 1], hot_segments=[1]), SetTendons.Goal(axis=[], hot_segments=[]),
    SetTendons.Goal(axis=[0], hot_segments=[1], timeout_s=-1.0)])
def test_an_invalid_action_goal_is_rejected(hand, goal) -> None:
    client = ActionClient(hand.probe, SetTendons, 'set_tendons')
    assert client.wait_for_server(timeout_sec=DISCOVERY_S)
    handle = wait_future(client.send_goal_async(goal))
    assert not handle.accepted
    assert not any(hand.states[-1].goal_hot_segments)


def test_enable_false_zeroes_every_duty_and_true_resumes(hand) -> None:
    client = hand.probe.create_client(SetBool, 'enable')
    assert client.wait_for_service(timeout_sec=DISCOVERY_S)
    pub = hand.probe.create_publisher(TendonGoals, 'tendon_goals', 10)
    pub.publish(TendonGoals(axis=list(range(12)), hot_segments=[8] * 12))
    hand.wait_for(lambda s: any(d > 0 for d in s.duty))
    assert wait_future(client.call_async(SetBool.Request(data=False))).success
    state = hand.wait_for(lambda s: not s.enabled)
    assert not any(state.duty)
    hand.wait_for(lambda s: all(b == ArrayState.BOARD_DISABLED for b in s.board_status))
    # A board reports DISABLED from the enable frame on, but the PWM period under way when
    # the frame came keeps its duty: the next one starts at 0, and the duty stays there.
    firmware = hand.sim.sim.firmware
    hand.wait_for(lambda s: not firmware.applied_duty.any())
    seen = len(hand.states)
    hand.wait_for(lambda s: len(hand.states) >= seen + 5)
    assert not firmware.applied_duty.any()
    assert wait_future(client.call_async(SetBool.Request(data=True))).success
    hand.wait_for(lambda s: s.enabled and any(d > 0 for d in s.duty))


@pytest.mark.parametrize('name, value, reason', [
    ('kp_per_c', -1.0, 'out of range'),           # the descriptor's range, checked by rclpy
    ('feedback', 'psychic', 'one of'),
    ('cold_setpoint_c', 95.0, 'cold setpoint'),
    ('max_temp_c', float('nan'), 'NaN|out of range'),
    ('hot_setpoint_c', 115.0, 'below max_temp_c'),
])
def test_an_invalid_parameter_change_is_rejected_with_its_reason(hand, name, value,
                                                                  reason) -> None:
    before = hand.driver.get_parameter(name).value
    result = hand.driver.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and re.search(reason, result.reason), result.reason
    assert hand.driver.get_parameter(name).value == before
    assert hand.driver.config.parameters[name] == before


def test_a_read_only_parameter_cannot_change(hand) -> None:
    result = hand.driver.set_parameters([Parameter('can_channel', value='can9')])[0]
    assert not result.successful


def test_a_valid_parameter_change_reaches_the_controller(hand) -> None:
    result = hand.driver.set_parameters([Parameter('kp_per_c', value=0.05)])[0]
    assert result.successful
    assert hand.driver.core.controller.params.kp_per_c == 0.05


@pytest.mark.parametrize('values, shape', [
    ([float('inf')] * 96, (12, 8)), ([200.0] * 96, (12, 8)), ([60.0] * 95, (12, 8)),
    ([60.0] * 96, (8, 12))])
def test_garbage_on_setpoint_override_is_rejected(hand, values, shape) -> None:
    pub = hand.probe.create_publisher(SegmentTemperatures, 'setpoint_override', 10)
    for _ in range(5):
        pub.publish(SegmentTemperatures(axes=shape[0], segments_per_axis=shape[1],
                                        temperature_c=values))
        time.sleep(0.05)
    time.sleep(0.2)
    assert np.isnan(hand.driver.core._override_c).all()


def test_a_setpoint_override_sets_that_segment_setpoint(hand) -> None:
    pub = hand.probe.create_publisher(SegmentTemperatures, 'setpoint_override', 10)
    values = [math.nan] * 96
    values[10] = 55.0
    for _ in range(5):
        pub.publish(SegmentTemperatures(axes=12, segments_per_axis=8, temperature_c=values))
        time.sleep(0.05)
    state = hand.wait_for(lambda s: abs(s.setpoint_c[10] - 55.0) < 1e-3)
    assert state.setpoint_c[11] != pytest.approx(55.0)


def test_parameters_are_declared_with_descriptions_and_ranges(hand) -> None:
    desc = hand.driver.describe_parameter('kp_per_c')
    assert desc.description and desc.type == ParameterType.PARAMETER_DOUBLE
    assert desc.floating_point_range[0].from_value == 0.0
    assert hand.driver.describe_parameter('can_interface').read_only


def test_use_sim_time_can_be_set_on_the_running_driver(hand) -> None:
    result = hand.driver.set_parameters([Parameter('use_sim_time', value=True)])[0]
    assert result.successful, result.reason
    assert hand.driver.get_clock().ros_time_is_active
    # The sim publishes /clock: the stamps follow simulated time from now on.
    hand.wait_for(lambda s: abs(s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec
                                - hand.sim.sim.time_s) < 0.5, 5.0)


@pytest.mark.parametrize('changes, reason', [
    ([('kp_per_c', 0.05), ('hot_setpoint_c', 115.0)], 'below max_temp_c'),
    ([('use_sim_time', True), ('feedback', 'psychic')], 'one of'),
])
def test_an_invalid_change_is_rejected_whole_with_its_reason(hand, changes, reason) -> None:
    before = {name: hand.driver.get_parameter(name).value for name, _ in changes}
    result = hand.driver.set_parameters_atomically(
        [Parameter(name, value=value) for name, value in changes])
    assert not result.successful and re.search(reason, result.reason), result.reason
    assert {name: hand.driver.get_parameter(name).value for name, _ in changes} == before
    assert not hand.driver.get_clock().ros_time_is_active
    assert hand.driver.core.controller.params.kp_per_c == before.get('kp_per_c', 0.08)


def test_under_use_sim_time_without_a_clock_diagnostics_are_still_published(
        hand_factory) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    hand = hand_factory(driver={'use_sim_time': True}, with_sim=False)
    received: list[DiagnosticArray] = []
    hand.probe.create_subscription(DiagnosticArray, '/diagnostics', received.append, 10)
    deadline = time.monotonic() + 6.0
    while len(received) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert len(received) >= 2, 'no /diagnostics without /clock'
    assert hand.driver.get_clock().now().nanoseconds == 0      # no /clock: time stands


def test_under_use_sim_time_clock_messages_do_not_wake_the_drivers_executor(
        hand_factory) -> None:
    hand = hand_factory(driver={'use_sim_time': True}, sim={'use_sim_time': True})
    hand.wait_for(lambda s: s.cycle > 20, 20.0)
    # /clock is read by the control thread through a helper node no executor spins
    # (ros/clock_feed.py); the driver node itself, which the executor waits on, has no
    # subscription to it, nor has the sim, which is the clock.
    readers = {(i.node_namespace, i.node_name)
               for i in hand.probe.get_subscriptions_info_by_topic('/clock')}
    assert ('/', f'{hand.driver.get_name()}_clock') in readers
    assert ('/', hand.driver.get_name()) not in readers
    assert ('/', hand.sim.get_name()) not in readers
    # And the driver's stamps follow the sim's time.
    hand.wait_for(lambda s: abs(s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec
                                - hand.sim.sim.time_s) < 0.5, 5.0)


def test_with_sim_time_on_both_the_state_and_the_truth_share_one_clock(hand_factory) -> None:
    from ted_array_msgs.msg import SimTruth
    hand = hand_factory(driver={'use_sim_time': True}, sim={'use_sim_time': True})
    truths: list[SimTruth] = []
    hand.probe.create_subscription(SimTruth, 'truth', truths.append, 100)

    def stamp(m) -> float:
        return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec

    # Each state's stamp beside the sim's own time when the state arrives.
    arrivals: list[tuple[int, float, float]] = []
    hand.probe.create_subscription(
        ArrayState, 'state',
        lambda m: arrivals.append((m.cycle, stamp(m), hand.sim.sim.time_s)), 100)
    hand.wait_for(lambda s: s.cycle > 260, 30.0)

    # The sim stamps its truth with its simulated time exactly.
    assert truths and all(abs(stamp(t) - t.sim_time_s) < 1e-6 for t in truths[-20:])
    # The driver's cycles are stamped in simulated time too: over 200 cycles their stamps
    # advance with the sim's time (slope 1; wall time at 3x would give 1/3). Each arrival
    # carries the probe's own lag, a few hundred ms of sim time at worst on a loaded
    # machine: over 4 s of sim time that moves the slope by less than 0.2.
    window = np.array([a for a in arrivals if a[0] >= 60])
    stamps = window[:, 1]
    slope = np.polyfit(window[:, 2], stamps, 1)[0]
    assert 0.8 < slope < 1.2, f'state stamps advance {slope:.2f} s per s of sim time'
    assert 0.0 < stamps[-1] <= hand.sim.sim.time_s
    # Exactly: each stamp is the time of the PWM period that sent the cycle's last report
    # (the sim's /clock then), a multiple of the 5 ms period, however late the driver was.
    off_ns = np.array([round(t * 1e9) % 5_000_000 for t in stamps])
    assert np.all(np.minimum(off_ns, 5_000_000 - off_ns) < 1000), off_ns


def test_a_node_name_remapped_on_the_command_line_is_the_drivers_alone() -> None:
    # `ros2 run ... --ros-args -r __node:=left_hand`, as launch_ros's name= passes it: the
    # remap applies to every node of the process, so the /clock helper must not take it.
    context = Context()
    rclpy.init(context=context, args=['--ros-args', '-r', '__node:=left_hand'])
    try:
        driver = DriverNode(open_bus, context=context, parameter_overrides=[
            Parameter('autostart', value=False)])
        try:
            assert driver.get_name() == 'left_hand'
            deadline = time.monotonic() + DISCOVERY_S
            while ('left_hand_clock' not in driver.get_node_names()
                   and time.monotonic() < deadline):
                time.sleep(0.05)
            names = driver.get_node_names()
            assert names.count('left_hand') == 1 and 'left_hand_clock' in names, names
        finally:
            driver.destroy_node()
    finally:
        context.try_shutdown()
        gc.collect()            # its participant goes now, not in a later test (conftest)
