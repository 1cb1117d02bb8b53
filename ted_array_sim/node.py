"""The simulator node: the twelve boards and the array's physics behind a python-can bus.

`ros2 run ted_array_driver sim`. A simulation thread runs :class:`Simulation` one PWM
period at a time, paced to ``rate_factor`` times real time (a lag of more than 40 ms of
simulated time is let go, not replayed: pacing.py): it hands the host's frames from the bus
to the emulated boards and sends their reports. The ROS side publishes the truth
the way the seed's calibration thermocouples gave it (``reference_temperature``) and a
richer ``truth`` topic, and offers the ``inject_fault`` service.

The sim is the clock, as Gazebo is: every PWM period it publishes ``/clock`` (simulated
time, from 0, before that period's frames go out). Nodes started with
``use_sim_time:=true`` stamp with it; the sim itself, with ``use_sim_time:=true``, stamps
its topics with its exact simulated time, so that truth, readings and state share one
clock at any ``rate_factor``. The link faults and ``silent_boards`` take effect when set
at run time; the other parameters are read-only.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import replace
from typing import Any

import can
import numpy as np
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import ROSClock
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time as RosTime
from rosgraph_msgs.msg import Clock
from ted_array_msgs.msg import SegmentTemperatures, SimTruth
from ted_array_msgs.srv import InjectFault

from ted_array_driver.core.config import ParamSpec, check_parameters
from ted_array_driver.core.errors import ConfigError
from ted_array_driver.core.protocol import REPORT_ID, Profile
from ted_array_driver.io.can_link import open_bus
from ted_array_driver.ros.params import declare_from_specs
from ted_array_driver.ros.run import run
from ted_array_sim.firmware import Fault
from ted_array_sim.link import LinkFaults
from ted_array_sim.pacing import Pacer
from ted_array_sim.simulation import Simulation

SIM_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('can_interface', 'str', 'python-can interface: virtual (one process), '
              'udp_multicast (test namespace), socketcan (vcan)', read_only=True),
    ParamSpec('can_channel', 'str', 'python-can channel', read_only=True),
    ParamSpec('can_fd', 'bool', 'CAN FD profile (48-byte reports at 200 Hz)', read_only=True),
    ParamSpec('axes', 'int', 'number of boards simulated', minimum=1, maximum=12,
              read_only=True),
    ParamSpec('seed', 'int', 'random seed of spread and noise: the run is deterministic '
              'given it', minimum=0, read_only=True),
    ParamSpec('spread', 'float', 'per-segment manufacturing spread (fraction)', minimum=0.0,
              maximum=0.3, read_only=True),
    ParamSpec('rate_factor', 'float', 'simulated seconds per wall-clock second (1.0 = real '
              'time)', minimum=0.01, maximum=1000.0, read_only=True),
    ParamSpec('truth_rate_hz', 'float', 'publishing rate of reference_temperature and truth, '
              'in simulated time, Hz', minimum=1.0, maximum=200.0, read_only=True),
    ParamSpec('reference_noise_c', 'float', 'rms noise of the reference thermocouples, degC',
              minimum=0.0, maximum=5.0, read_only=True),
    ParamSpec('silent_boards', 'int[]', 'boards that send nothing (faults; from the start, '
              'or from when it is set); -1 = none', minimum=-1, maximum=11),
    ParamSpec('drop_probability', 'float', 'probability that a board frame is lost',
              minimum=0.0, maximum=1.0),
    ParamSpec('duplicate_probability', 'float', 'probability that a board frame is sent twice',
              minimum=0.0, maximum=1.0),
    ParamSpec('reorder_probability', 'float', 'probability that a board frame is delayed '
              'behind later ones (by up to one report)', minimum=0.0, maximum=1.0),
    ParamSpec('corrupt_probability', 'float', 'probability that a board frame has a bit '
              'flipped', minimum=0.0, maximum=1.0),
    ParamSpec('latency_s', 'float', 'latency added to every board frame, s', minimum=0.0,
              maximum=1.0),
)
#: The parameters this node owns; any other name (use_sim_time, qos_overrides.*) is rclpy's.
OWNED_PARAMETERS = frozenset(spec.name for spec in SIM_PARAMS)
#: QoS of /clock: rclcpp's ClockQoS (best effort, keep last 1), what rclpy's TimeSource
#: subscribes with.
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)


#: Parameter name -> LinkFaults field.
LINK_FIELDS = {'drop_probability': 'drop', 'duplicate_probability': 'duplicate',
               'reorder_probability': 'reorder', 'corrupt_probability': 'corrupt',
               'latency_s': 'latency_s'}


def link_faults(p: dict[str, Any]) -> LinkFaults:
    """Return the link faults the parameters ``p`` ask for."""
    return LinkFaults(**{f: p[name] for name, f in LINK_FIELDS.items()})


def time_msg(time_s: float) -> Time:
    """Return ``time_s`` (s, >= 0) as a builtin_interfaces/Time."""
    ns = int(round(time_s * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class SimNode(Node):
    """Replaces the 12 boards and the physics of the array."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('ted_array_sim', **kwargs)
        p = check_parameters(SIM_PARAMS, declare_from_specs(self, SIM_PARAMS, 'sim.yaml'))
        self.params = p
        self.rate_factor = float(p['rate_factor'])
        self.sim = Simulation(axes=p['axes'], profile=Profile.FD if p['can_fd'] else
                              Profile.CLASSIC, seed=p['seed'], spread=p['spread'],
                              link_faults=link_faults(p))
        self._silent: set[int] = set()
        self._set_silent_boards(p['silent_boards'])
        self._rng = np.random.default_rng(p['seed'] + 7919)
        self._lock = threading.Lock()        # guards self.sim between the two threads
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='simulation', daemon=True)
        # No receive filters: python-can's recv(timeout=0) returns None at the first frame a
        # filter drops, which would end the drain below early (udp_multicast echoes our own
        # reports back to us). Board frames are skipped by id instead.
        self.bus = open_bus(p['can_interface'], p['can_channel'], p['can_fd'])
        try:
            self.reference_pub = self.create_publisher(
                SegmentTemperatures, 'reference_temperature', 10)
            self.truth_pub = self.create_publisher(SimTruth, 'truth', 10)
            self.clock_pub = self.create_publisher(Clock, '/clock', CLOCK_QOS)
            # The sim is the clock: under use_sim_time it sets its own every period and does
            # not listen to its /clock (200 wake-ups of the executor per simulated second).
            self._time_source.detach_node()
            self.create_service(InjectFault, 'inject_fault', self._on_inject_fault)
            self.add_on_set_parameters_callback(self._validate_parameters)
            self.add_post_set_parameters_callback(self._apply_parameters)
            self._truth_period_s = 1.0 / float(p['truth_rate_hz'])
            self._thread.start()
        except BaseException:
            # e.g. Ctrl-C while constructing: run() never gets this node to shut it down.
            self.shutdown()
            raise
        self.get_logger().info(
            f'sim up: {p["axes"]} boards on {p["can_interface"]}:{p["can_channel"]}, seed '
            f'{p["seed"]}, {self.rate_factor:g}x real time')

    # -- simulation thread ---------------------------------------------------------------------

    def _run(self) -> None:
        sim = self.sim
        pacer = Pacer(self.rate_factor, time.monotonic())
        clock = self.get_clock()
        assert isinstance(clock, ROSClock)
        next_truth = 0.0
        try:
            while not self._stop.is_set():
                with self._lock:
                    while True:      # the host's frames that arrived meanwhile
                        msg = self.bus.recv(timeout=0.0)
                        if msg is None:
                            break
                        if msg.arbitration_id < REPORT_ID or msg.is_extended_id:
                            sim.deliver(msg)
                    frames = sim.step()
                    sim_time = sim.time_s
                    # Before the period's frames: a node stamping a report on arrival reads
                    # the time of the period that sent it.
                    now_msg = time_msg(sim_time)
                    self.clock_pub.publish(Clock(clock=now_msg))
                    if clock.ros_time_is_active:
                        clock.set_ros_time_override(RosTime.from_msg(now_msg))
                    if sim_time >= next_truth:
                        next_truth += self._truth_period_s
                        self._publish_truth()
                for msg in frames:
                    try:
                        self.bus.send(msg)
                    except can.CanError as exc:
                        self.get_logger().warn(f'send failed: {exc}',
                                               throttle_duration_sec=1.0)
                # Simulated time at rate_factor times the wall clock; a lag let go (pacing.py).
                wait_s = pacer.wait_s(sim_time, time.monotonic())
                if wait_s > 0.0:
                    self._stop.wait(wait_s)
        except Exception as exc:  # noqa: BLE001 - a dead sim thread must be visible
            # On SIGINT/SIGTERM rclpy shuts the context down before shutdown() stops this
            # thread, so a publish can fail in between: that is the shutdown, not an error.
            if not self._stop.is_set() and self.context.ok():
                self.get_logger().error(f'simulation stopped: {exc!r}')
                raise

    def _publish_truth(self) -> None:
        plant = self.sim.plant
        shape = self.sim.shape
        # Under use_sim_time the exact simulated time (what /clock says), else the wall clock.
        clock = self.get_clock()
        stamp = (time_msg(plant.time_s) if clock.ros_time_is_active
                 else clock.now().to_msg())
        truth_c = plant.sma_temp_c
        reference = SegmentTemperatures()
        reference.header.stamp = stamp
        reference.header.frame_id = 'ted_array'
        reference.axes, reference.segments_per_axis = shape.axes, shape.segments_per_axis
        noise = float(self.params['reference_noise_c'])
        measured = truth_c + noise * self._rng.standard_normal(shape.shape) if noise else truth_c
        reference.temperature_c = measured.astype(np.float32).ravel().tolist()
        self.reference_pub.publish(reference)
        truth = SimTruth()
        truth.header = reference.header
        truth.axes, truth.segments_per_axis = shape.axes, shape.segments_per_axis
        truth.sim_time_s = plant.time_s
        truth.heat_exchanger_c = plant.heat_exchanger_c
        truth.sma_temperature_c = truth_c.astype(np.float32).ravel().tolist()
        truth.ted_top_c = plant.ted_top_c.astype(np.float32).ravel().tolist()
        truth.austenite_fraction = plant.austenite_fraction.astype(np.float32).ravel().tolist()
        truth.applied_duty = self.sim.firmware.applied_duty.astype(np.float32).ravel().tolist()
        truth.displacement_m = plant.displacement_m.astype(np.float32).tolist()
        truth.board_flags = self.sim.firmware.last_flags.astype(np.uint8).tolist()
        self.truth_pub.publish(truth)

    # -- ROS side ------------------------------------------------------------------------------

    def _set_silent_boards(self, boards: list[int]) -> None:
        """Silence exactly ``boards`` (-1 entries ignored); release the ones left out."""
        wanted = {int(b) for b in boards if b >= 0} & set(range(self.sim.shape.axes))
        for board in wanted - self._silent:
            self.sim.inject(Fault.SILENT, board, None, 0.0, 0.0)
        for board in self._silent - wanted:
            self.sim.firmware.inject(Fault.SILENT, board, None, 0.0, -math.inf)
        self._silent = wanted

    def _owned_values(self) -> dict[str, Any]:
        return {name: self.get_parameter(name).value for name in OWNED_PARAMETERS}

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in params if p.name in OWNED_PARAMETERS}
        if not changes:
            return SetParametersResult(successful=True)    # use_sim_time etc.: rclpy's
        try:
            values = check_parameters(SIM_PARAMS, {**self._owned_values(), **changes})
            link_faults(values)
            if any(b >= self.sim.shape.axes for b in values['silent_boards']):
                raise ConfigError(f'silent_boards: the sim has boards 0..'
                                  f'{self.sim.shape.axes - 1}')
        except (ConfigError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        changed = {p.name for p in params} & OWNED_PARAMETERS
        if not changed:
            return
        p = check_parameters(SIM_PARAMS, self._owned_values())
        # Only what was set: a latency or corruption from inject_fault stays otherwise.
        fields = {f: getattr(link_faults(p), f) for name, f in LINK_FIELDS.items()
                  if name in changed}
        with self._lock:
            self.sim.link.faults = replace(self.sim.link.faults, **fields)
            if 'silent_boards' in changed:
                self._set_silent_boards(p['silent_boards'])
            faults = self.sim.link.faults
        self.params = p
        self.get_logger().info(f'link faults now {faults}, silent boards '
                               f'{sorted(self._silent) or "none"}')

    def _on_inject_fault(self, request: InjectFault.Request,
                         response: InjectFault.Response) -> InjectFault.Response:
        try:
            fault = Fault(request.fault)
        except ValueError:
            response.success = False
            response.message = f'unknown fault {request.fault}'
            return response
        axes = self.sim.shape.axes
        axis = None if request.axis == 255 else int(request.axis)
        ted = None if request.segment == 255 else int(request.segment)
        if (axis is not None and axis >= axes) or (ted is not None and ted >= 8):
            response.success = False
            response.message = f'no board {request.axis} / segment {request.segment}'
            return response
        if not math.isfinite(request.value) or not math.isfinite(request.duration_s):
            response.success = False
            response.message = 'value and duration_s must be finite'
            return response
        with self._lock:
            self.sim.inject(fault, axis, ted, float(request.value), float(request.duration_s))
        response.success = True
        response.message = f'{fault.name} on board {request.axis} segment {request.segment}'
        self.get_logger().info(f'fault injected: {response.message}')
        return response

    def shutdown(self) -> None:
        """Stop the simulation thread and close the bus."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self.bus.shutdown()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ted_array_driver sim``."""
    run(SimNode, args, fatal=(ConfigError, can.CanError, OSError))
