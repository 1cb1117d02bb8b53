"""System-test harness: the sim and the driver as separate processes, and a probe.

The processes are the installed executables (what `ros2 run` starts), talking CAN over
udp_multicast inside the test's private network namespace and DDS on localhost. The probe
is an rclpy node in the test process that sees what a user sees (state, truth,
/diagnostics) and injects faults through the sim's inject_fault service, raw frames on the
bus, and signals.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from support import REPO, Proc, destroy_node
from ted_array_msgs.msg import ArrayState, SimTruth, TendonGoals
from ted_array_msgs.srv import InjectFault

AXES, SEGMENTS = 12, 8
#: The calibration of the simulator with seed 1
#: (python -m ted_array_sim.experiments.calibration_loop).
SIM_CALIBRATION = str(REPO / 'config' / 'calibration' / 'sim_seed1.yaml')


def ros_args(params: dict[str, Any]) -> list[str]:
    out = ['--ros-args']
    for key, value in params.items():
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        elif isinstance(value, (list, tuple)):
            value = '[' + ','.join(str(v) for v in value) + ']'
        out += ['-p', f'{key}:={value}']
    return out


@dataclass
class Seen:
    """What the probe received, with receive times (time.time(), the ROS clock)."""

    states: list[tuple[float, ArrayState]] = field(default_factory=list)
    truths: list[tuple[float, SimTruth]] = field(default_factory=list)
    diagnostics: list[DiagnosticArray] = field(default_factory=list)


def raise_priority(pid: int, nice: int = -5) -> bool:
    """Give every thread of ``pid`` the nice value ``nice``; False if not permitted.

    Linux keeps a nice value per thread (setpriority on a pid sets its main thread only),
    so each of /proc/PID/task is set; threads started later inherit their creator's.
    """
    try:
        for tid in os.listdir(f'/proc/{pid}/task'):
            try:
                os.setpriority(os.PRIO_PROCESS, int(tid), nice)
            except ProcessLookupError:
                pass                            # a thread that has just ended
    except PermissionError:
        return False
    except FileNotFoundError:                   # the process has ended
        return False
    return True


class SystemHand:
    """Sim + driver processes and a probe node; everything torn down by close()."""

    def __init__(self, driver: dict[str, Any] | None = None,
                 sim: dict[str, Any] | None = None, priority: bool = False) -> None:
        """``priority``: the sim and the driver run at nice -5 (see raise_priority), so that
        a test of their behaviour does not measure how the scheduler shares 2 cores with the
        probe, a recorder and whatever else runs (the sim stands for boards with processors
        of their own, and a hardware driver is deployed with a raised priority)."""
        self.priority = priority
        self.prioritised = priority
        self.channel = f'239.{np.random.randint(80, 250)}.{np.random.randint(1, 250)}.' \
                       f'{np.random.randint(1, 250)}'
        self.can = {'can_interface': 'udp_multicast', 'can_channel': self.channel}
        self.driver_params = {**self.can, 'calibration_file': SIM_CALIBRATION, **(driver or {})}
        self.sim_params = {**self.can, 'truth_rate_hz': 100.0, 'seed': 1, **(sim or {})}
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node(f'probe_{uuid.uuid4().hex[:6]}', context=self.context)
        self.seen = Seen()
        self._lock = threading.Lock()
        self.node.create_subscription(ArrayState, 'state', self._on_state, 200)
        self.node.create_subscription(SimTruth, 'truth', self._on_truth, 200)
        self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                      self.seen.diagnostics.append, 10)
        self.goals = self.node.create_publisher(TendonGoals, 'tendon_goals', 10)
        self.fault_client = self.node.create_client(InjectFault, 'inject_fault')
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._spinner.start()
        self.sim: Proc | None = None
        self.driver: Proc | None = None
        self.finished: list[Any] = []

    # -- ROS side ---------------------------------------------------------------------------

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def _on_state(self, msg: ArrayState) -> None:
        with self._lock:
            self.seen.states.append((time.time(), msg))

    def _on_truth(self, msg: SimTruth) -> None:
        with self._lock:
            self.seen.truths.append((time.time(), msg))

    def states_since(self, t: float) -> list[ArrayState]:
        with self._lock:
            return [m for ts, m in self.seen.states if ts >= t]

    def truths_since(self, t: float) -> list[SimTruth]:
        with self._lock:
            return [m for ts, m in self.seen.truths if ts >= t]

    def last_state(self, since: float = 0.0) -> ArrayState | None:
        with self._lock:
            if not self.seen.states or self.seen.states[-1][0] < since:
                return None
            return self.seen.states[-1][1]

    def wait_state(self, predicate: Callable[[ArrayState], bool], timeout_s: float = 30.0,
                   what: str = 'condition', since: float | None = None) -> ArrayState:
        """Wait for a state (received after ``since``, default: now) that satisfies it."""
        since = time.time() if since is None else since
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            state = self.last_state(since)
            if state is not None and predicate(state):
                return state
            time.sleep(0.02)
        raise AssertionError(f'{what} not met within {timeout_s} s; driver stderr:\n'
                             f'{self.driver.output()[1][-3000:] if self.driver else ""}')

    def set_goals(self, axes: list[int], counts: list[int]) -> None:
        for _ in range(3):
            self.goals.publish(TendonGoals(axis=axes, hot_segments=counts))
            time.sleep(0.03)

    def inject(self, fault: int, axis: int = 255, segment: int = 255, value: float = 0.0,
               duration_s: float = 0.0) -> InjectFault.Response:
        assert self.fault_client.wait_for_service(timeout_sec=10.0), 'no inject_fault service'
        future = self.fault_client.call_async(InjectFault.Request(
            fault=fault, axis=axis, segment=segment, value=value, duration_s=duration_s))
        deadline = time.monotonic() + 10.0
        while not future.done():
            assert time.monotonic() < deadline, 'inject_fault did not answer'
            time.sleep(0.01)
        response = future.result()
        assert response.success, response.message
        return response

    def diagnostic_values(self, name_part: str) -> dict[str, str]:
        """Key/values of the newest /diagnostics status whose name contains ``name_part``."""
        for array in reversed(self.seen.diagnostics):
            for status in array.status:
                if name_part in status.name:
                    return {kv.key: kv.value for kv in status.values}
        return {}

    # -- processes ----------------------------------------------------------------------------

    def start_sim(self, **extra: Any) -> Proc:
        self.sim = Proc.executable('sim', *ros_args({**self.sim_params, **extra}))
        self._prioritise(self.sim)
        return self.sim

    def start_driver(self, **extra: Any) -> Proc:
        self.driver = Proc.executable('driver', *ros_args({**self.driver_params, **extra}))
        self._prioritise(self.driver)
        return self.driver

    def _prioritise(self, proc: Proc) -> None:
        # Right after the start: the threads the process starts later inherit the value.
        if self.priority and not raise_priority(proc.popen.pid):
            self.prioritised = False

    def start(self) -> SystemHand:
        self.start_sim()
        self.start_driver()
        self.wait_state(lambda s: s.cycle > 10 and all(
            b == ArrayState.BOARD_OK for b in s.board_status), 30.0, 'every board ok')
        # Let discovery finish, so that the probe sees every topic from now on.
        deadline = time.monotonic() + 10.0
        while not self.truths_since(time.time() - 0.2) and time.monotonic() < deadline:
            time.sleep(0.05)
        return self

    def kill(self, proc: Proc | None, sig: int = signal.SIGKILL) -> float:
        assert proc is not None
        t = time.time()
        proc.popen.send_signal(sig)
        proc.popen.wait(10)
        return t

    def close(self) -> None:
        for proc in (self.driver, self.sim):
            if proc is not None and proc.alive():
                self.finished.append(proc.stop(signal.SIGINT))
        self._stop.set()
        self._spinner.join(timeout=5.0)
        destroy_node(self.node)
        self.executor.shutdown(timeout_sec=1.0)
        self.context.try_shutdown()


def segment_temps(msg: ArrayState | SimTruth) -> np.ndarray:
    values = msg.temperature_c if isinstance(msg, ArrayState) else msg.sma_temperature_c
    return np.asarray(values, dtype=np.float64).reshape(AXES, SEGMENTS)


#: degC RMS of the estimates against the sim's truth that a test over real processes holds:
#: an estimate that tracks (5% of the 40-100 degC the segments work over), not the
#: estimator's accuracy. The sim, the driver and the probe share 2 cores; a process
#: descheduled for a few hundred ms disturbs the loop for real (a late control, a paused
#: plant), and the comparison goes by stamps taken in two processes: fresh-clone runs on a
#: loaded machine read 1.2-3.1 degC where the same estimator reads 0.3 in simulated time.
#: A driver restarted on a warm array starts from the static estimate (eq. 5), off out of
#: equilibrium: the calibration loop's first seconds after the restart read 1.7-2.0 where
#: a fresh start reads 0.6. Accuracy is held in simulated time (ted_array_sim.loopback).
LIVE_RMS_BOUND_C = 3.0


def stamp(m: ArrayState | SimTruth) -> float:
    """A message's header stamp, s."""
    return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec


def estimate_error_c(hand: SystemHand, since: float) -> tuple[float, float]:
    """RMS and max |estimate - truth| over the states since ``since``.

    The truth is interpolated at each state's stamp (the time its readings were in).
    """
    with hand._lock:
        states = [m for t, m in hand.seen.states if t >= since]
        truths = [m for _, m in hand.seen.truths]
    if not states or len(truths) < 2:
        return math.nan, math.nan

    tt = np.array([stamp(m) for m in truths])
    truth = np.stack([segment_temps(m) for m in truths])
    errors = []
    for state in states:
        t = stamp(state)
        k = int(np.clip(np.searchsorted(tt, t), 1, len(tt) - 1))
        if not tt[k - 1] <= t <= tt[k] or tt[k] - tt[k - 1] > 0.05:
            continue      # outside the truth, or across a gap in it
        w = (t - tt[k - 1]) / max(tt[k] - tt[k - 1], 1e-9)
        errors.append(segment_temps(state) - ((1 - w) * truth[k - 1] + w * truth[k]))
    if not errors:
        return math.nan, math.nan
    err = np.stack(errors)
    err = err[np.isfinite(err)]
    return float(np.sqrt(np.mean(err ** 2))), float(np.max(np.abs(err)))
