"""The sim node's own life cycle: its simulation thread against the ROS context."""

from __future__ import annotations

import threading
import time
import uuid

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
