"""Fixtures: the driver and the sim nodes in one process, one private Context, a virtual bus."""

from __future__ import annotations

import gc
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from support import destroy_node
from ted_array_msgs.msg import ArrayState

from ted_array_driver.io.can_link import BusFactory, open_bus
from ted_array_driver.ros.driver_node import DriverNode
from ted_array_sim.node import SimNode


class Hand:
    """Sim (unless ``sim_params`` is None) + driver + a probe node spinning in a background
    executor, on a virtual CAN channel of their own (``channel``)."""

    def __init__(self, context: Context, driver_params: dict[str, Any],
                 sim_params: dict[str, Any] | None, bus_factory: BusFactory = open_bus) -> None:
        # As the driver's main does (settle_memory): what is alive now is exempt from the
        # collector until the context's teardown. This process holds pytest, every test
        # module and what earlier tests left; a full collection scanning all of it stopped
        # the sim and the driver together for 80-140 ms. Before the sim starts sending.
        gc.collect()
        gc.freeze()
        self.channel = f'node_test_{uuid.uuid4().hex[:8]}'
        common = {'can_interface': 'virtual', 'can_channel': self.channel}
        self.sim = None if sim_params is None else SimNode(
            context=context, parameter_overrides=[Parameter(k, value=v) for k, v in {
                **common, 'rate_factor': 3.0, **sim_params}.items()])
        self.driver = DriverNode(bus_factory, context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in {**common, **driver_params}.items()])
        self.probe = Node('probe', context=context)
        self.states: list[ArrayState] = []
        self.probe.create_subscription(ArrayState, 'state', self.states.append, 100)
        self.executor = MultiThreadedExecutor(num_threads=2, context=context)
        for node in (self.sim, self.driver, self.probe):
            if node is not None:
                self.executor.add_node(node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        # Stopped from here, not by executor.shutdown() from another thread, which races with
        # a spin in progress (rclpy clears its guard conditions under the running wait).
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for(self, predicate: Callable[[ArrayState], bool], timeout_s: float = 20.0
                 ) -> ArrayState:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.states and predicate(self.states[-1]):
                return self.states[-1]
            time.sleep(0.02)
        last = self.states[-1] if self.states else None
        raise AssertionError(f'condition not met within {timeout_s} s; last state: {last}')

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=2.0)
        for node in (self.driver, self.sim):
            if node is not None:
                node.shutdown()
                node.destroy_node()
        destroy_node(self.probe)


@pytest.fixture
def hand_factory(context: Context) -> Iterator[Callable[..., Hand]]:
    hands: list[Hand] = []

    def make(driver: dict[str, Any] | None = None, sim: dict[str, Any] | None = None,
             bus_factory: BusFactory = open_bus, with_sim: bool = True) -> Hand:
        hand = Hand(context, driver or {}, (sim or {}) if with_sim else None, bus_factory)
        hands.append(hand)
        return hand

    yield make
    for hand in hands:
        hand.close()


@pytest.fixture
def hand(hand_factory: Callable[..., Hand]) -> Hand:
    h = hand_factory()
    h.wait_for(lambda s: s.cycle > 5)
    return h


