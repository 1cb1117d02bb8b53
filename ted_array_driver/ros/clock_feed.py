"""``/clock`` read by the control thread when it needs the time, not by the executor.

Under ``use_sim_time`` rclpy's TimeSource subscribes the node to ``/clock``, which the sim
publishes every PWM period (200 Hz of simulated time, 600 Hz at ``rate_factor`` 3). Each
message wakes the node's executor, which rebuilds its wait set over every entity of the
node (parameter, lifecycle and action services, subscriptions, timers) to run a callback
of a few microseconds: the driver's executor thread took ~17% of a core doing so at 1x.

:class:`ClockFeed` subscribes a helper node that no executor spins; :meth:`take` drains
it and sets the node's ROS clock to the newest time, from the thread that is about to
read the clock (the control thread, once per cycle), and keeps every message's time by
when the sim sent it (:attr:`history`, what stamps the cycles). The node's
``use_sim_time`` parameter still decides: rclpy's own callback sets the node's clock
active or not.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from rclpy.clock import ROSClock
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.time import Time
from rclpy.time_source import CLOCK_TOPIC, TimeSource
from rosgraph_msgs.msg import Clock

from ted_array_driver.ros.stamps import ClockHistory

#: /clock messages queued between two takes: 0.4 s of the sim at 3x (a descheduled driver).
QUEUE_DEPTH = 256


class ClockFeed:
    """Supply ``node``'s ROS clock from ``/clock``, drained on demand by :meth:`take`."""

    def __init__(self, node: Node) -> None:
        own: TimeSource = node._time_source   # noqa: SLF001 - rclpy has no public accessor
        clock = node.get_clock()
        assert isinstance(clock, ROSClock)
        self._clock = clock
        # Not the process's --ros-args: a `-r __node:=left_hand` (launch_ros's name=) would
        # give it the driver's own name.
        self._helper = Node(f'{node.get_name()}_clock', namespace=node.get_namespace(),
                            context=node.context, start_parameter_services=False,
                            enable_rosout=False, use_global_arguments=False)
        self._sub: Subscription | None = None     # made when first needed
        self.history = ClockHistory()
        self._lock = threading.Lock()             # the control thread and the executor's
        # The node's own source keeps following its use_sim_time parameter (and sets the
        # clock active with it) but, detached, never subscribes to /clock.
        own.detach_node()

    def take(self) -> Callable[[int], int | None] | None:
        """Set the node's clock to the newest /clock message received, if any.

        Returns :meth:`sim_time_at` while the node's clock is sim time (use_sim_time),
        else None.
        """
        if not self._clock.ros_time_is_active:
            return None
        with self._lock:
            self._take()
        return self.sim_time_at

    def sim_time_at(self, system_ns: int) -> int | None:
        """Return the simulated time at ``system_ns`` (:meth:`ClockHistory.at`), ns."""
        with self._lock:
            return self.history.at(system_ns)

    def _take(self) -> None:
        sub = self._sub
        if sub is None:
            sub = self._sub = self._helper.create_subscription(
                Clock, CLOCK_TOPIC, lambda _msg: None,
                QoSProfile(depth=QUEUE_DEPTH, reliability=ReliabilityPolicy.BEST_EFFORT))
        newest = None
        history = self.history
        with sub.handle:
            while True:
                taken = sub.handle.take_message(sub.msg_type, False)
                if taken is None:
                    break
                newest, info = taken
                clock = newest.clock
                history.add(int(info['source_timestamp']),
                            clock.sec * 1_000_000_000 + clock.nanosec)
        if newest is not None:
            self._clock.set_ros_time_override(Time.from_msg(newest.clock))

    def close(self) -> None:
        self._helper.destroy_node()
