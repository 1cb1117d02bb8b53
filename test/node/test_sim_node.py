"""The sim node's own life cycle: its simulation thread against the ROS context."""

from __future__ import annotations

import threading
import time
import uuid

import numpy as np
import pytest
from rclpy.context import Context
from rclpy.parameter import Parameter

from ted_array_sim.node import SimNode


def test_a_context_shut_down_under_the_simulation_thread_is_a_shutdown_not_a_crash(
        context: Context, monkeypatch: pytest.MonkeyPatch) -> None:
    # SIGINT/SIGTERM: rclpy's handler shuts the context down first, and the node's
    # shutdown() stops the thread only afterwards; in between the thread publishes truth.
    crashed: list[threading.ExceptHookArgs] = []
    monkeypatch.setattr(threading, 'excepthook', crashed.append)
    node = SimNode(context=context, parameter_overrides=[
        Parameter('can_interface', value='virtual'),
        Parameter('can_channel', value=f'sim_test_{uuid.uuid4().hex[:8]}'),
        Parameter('truth_rate_hz', value=200.0), Parameter('rate_factor', value=5.0)])
    try:
        time.sleep(0.3)
        assert node._thread.is_alive()
        context.shutdown()
        node._thread.join(timeout=2.0)       # it publishes at once, and ends
        assert not node._thread.is_alive()
        assert crashed == []
    finally:
        node.shutdown()


@pytest.fixture
def sim(context: Context):
    node = SimNode(context=context, parameter_overrides=[
        Parameter('can_interface', value='virtual'),
        Parameter('can_channel', value=f'sim_test_{uuid.uuid4().hex[:8]}'),
        Parameter('rate_factor', value=3.0)])
    yield node
    node.shutdown()
    node.destroy_node()


def test_link_fault_parameters_take_effect_when_set(sim: SimNode) -> None:
    result = sim.set_parameters([Parameter('drop_probability', value=0.5)])[0]
    assert result.successful, result.reason
    assert sim.sim.link.faults.drop == 0.5
    result = sim.set_parameters([Parameter('latency_s', value=0.01)])[0]
    assert result.successful
    assert sim.sim.link.faults.latency_s == 0.01 and sim.sim.link.faults.drop == 0.5
    dropped = sim.sim.link.dropped
    time.sleep(0.3)
    assert sim.sim.link.dropped > dropped


def test_silent_boards_can_be_silenced_and_released_at_run_time(sim: SimNode) -> None:
    assert sim.set_parameters([Parameter('silent_boards', value=[3, 5])])[0].successful
    now = sim.sim.time_s
    assert list(np.flatnonzero(sim.sim.firmware.silent(now))) == [3, 5]
    assert sim.set_parameters([Parameter('silent_boards', value=[-1])])[0].successful
    assert not sim.sim.firmware.silent(sim.sim.time_s).any()


@pytest.mark.parametrize('name, value', [
    ('rate_factor', 2.0), ('seed', 3), ('drop_probability', 1.5),
    ('silent_boards', [12])])
def test_a_read_only_or_invalid_sim_parameter_is_rejected(sim: SimNode, name, value) -> None:
    before = sim.get_parameter(name).value
    result = sim.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and result.reason
    assert sim.get_parameter(name).value == before


def test_use_sim_time_can_be_set_on_the_sim(sim: SimNode) -> None:
    assert sim.set_parameters([Parameter('use_sim_time', value=True)])[0].successful


def test_the_sim_publishes_its_simulated_time_on_clock(context: Context, sim: SimNode) -> None:
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    from ted_array_sim.node import CLOCK_QOS
    probe = Node('clock_probe', context=context)
    clocks: list[float] = []
    probe.create_subscription(
        Clock, '/clock', lambda m: clocks.append(m.clock.sec + 1e-9 * m.clock.nanosec),
        CLOCK_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    try:
        deadline = time.monotonic() + 10.0
        while len(clocks) < 200 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        probe.destroy_node()
    values = np.array(clocks)
    assert len(values) >= 200
    assert np.all(np.diff(values) > 0.0)
    # Every PWM period: 5 ms of simulated time, whatever the rate factor.
    assert np.median(np.diff(values)) == pytest.approx(0.005, abs=1e-6)
    assert values[-1] <= sim.sim.time_s + 1e-9
