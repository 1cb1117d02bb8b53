"""The driver's two actions: ``set_tendons`` (hot segments per tendon) and ``run_excitation``.

Each goal runs as a coroutine on the executor, woken after each control cycle with the
newest cycle's state (on a busy executor a cycle may be skipped, never repeated); what the
core is told goes through the host's lock. Goals are accepted only while the driver is
active (lifecycle), and end when it is deactivated (the host's ``next_cycle`` then gives
None).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Protocol

import numpy as np
import numpy.typing as npt
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.node import Node
from rclpy.task import Future
from ted_array_msgs.action import RunExcitation, SetTendons

from ted_array_driver.core.config import DriverConfig
from ted_array_driver.core.cycle import ArrayDriver
from ted_array_driver.core.cycle_state import BoardState
from ted_array_driver.core.errors import ConfigError
from ted_array_driver.core.excitation import ExcitationParams, ExcitationProgram
from ted_array_driver.core.geometry import ArrayShape
from ted_array_driver.ros.messages import duration_of

#: A goal is aborted when its fault (a stale or unreachable axis, outputs disabled) lasts
#: this long, s: one lost report makes a board stale for a cycle, and a hand controller
#: wants its goal kept through that.
ABORT_AFTER_S = 0.5
#: run_excitation ends when one board has been stale this long, s: a board gone. Shorter
#: gaps, a loaded host's stall of a few hundred ms among them (every board stale at once,
#: the boards' watchdog off), cost a 275 s recording under 1% of its samples, which the
#: identification skips (and counts per segment).
EXCITATION_STALE_ABORT_S = 2.0
#: set_tendons feedback goes out when the counts change, at most this often (10 Hz), s.
FEEDBACK_MIN_INTERVAL_S = 0.1


class ActionHost(Protocol):
    """What the actions need of the driver node."""

    lock: threading.Lock
    core: ArrayDriver | None
    config: DriverConfig | None
    shape: ArrayShape

    @property
    def is_active(self) -> bool: ...

    def next_cycle(self) -> Future: ...

    def get_logger(self) -> RcutilsLogger: ...


class Persistence:
    """Whether a condition has held for ``after_s`` without a break."""

    def __init__(self, after_s: float = ABORT_AFTER_S) -> None:
        self.after_s = after_s
        self._since_s: float | None = None

    def update(self, holds: bool, now_s: float) -> bool:
        if not holds:
            self._since_s = None
            return False
        if self._since_s is None:
            self._since_s = now_s
        return now_s - self._since_s >= self.after_s


class PerBoard:
    """Whether a condition has held for ``after_s`` without a break on one board.

    On a loaded machine boards go stale for a cycle each, now one, now another: that is
    scattered lost samples, which the identification skips, not a board gone.
    """

    def __init__(self, axes: int, after_s: float = ABORT_AFTER_S) -> None:
        self._boards = [Persistence(after_s) for _ in range(axes)]

    def update(self, holds: npt.ArrayLike, now_s: float) -> int | None:
        """Return the first board whose condition has held long enough, else None."""
        lasting = [a for a, (board, h) in enumerate(zip(self._boards, np.asarray(holds),
                                                        strict=True))
                   if board.update(bool(h), now_s)]
        return lasting[0] if lasting else None


def running_core(host: ActionHost, handle: ServerGoalHandle,
                 result: SetTendons.Result | RunExcitation.Result
                 ) -> tuple[ArrayDriver, DriverConfig] | None:
    """Return the host's core and configuration, or abort the goal if it is not active."""
    core, config = host.core, host.config
    if core is None or config is None or not host.is_active:
        handle.abort()
        result.success, result.message = False, 'the driver is not active'
        return None
    return core, config


class SetTendonsServer:
    """``set_tendons``: move tendons to hot-segment counts; one goal owns each axis.

    A goal that ends for any reason but success (timeout, a lasting fault, outputs disabled,
    deactivation, cancel, preemption by a newer goal or a ``tendon_goals`` message) leaves
    the tendons it still owns at the hot segments they have then
    (:meth:`SegmentPlanner.hold`), and its result gives those counts: nothing moves later
    because of an ended goal. Axes taken over by the newer goal or message follow that.
    Ownership changes under the host's lock, together with the goals, so that an ending goal
    never holds an axis just taken over.
    """

    def __init__(self, node: Node, host: ActionHost) -> None:
        self._host = host
        self._owner: dict[int, ServerGoalHandle] = {}
        # Goals preempted by a newer goal or a message, with the reason; guarded by host.lock.
        self._preempted: dict[int, str] = {}
        self.server = ActionServer(
            node, SetTendons, 'set_tendons', execute_callback=self._execute,
            goal_callback=self._on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT)

    def validate(self, goal: SetTendons.Goal) -> None:
        """Raise ValueError with the reason if ``goal`` is malformed or out of range."""
        shape = self._host.shape
        axes, counts = bytes(goal.axis), bytes(goal.hot_segments)
        if len(axes) != len(counts) or not axes:
            raise ValueError(f'axis and hot_segments must be non-empty and of equal length, '
                             f'got {len(axes)} and {len(counts)}')
        if max(axes) >= shape.axes:
            raise ValueError(f'axis {max(axes)} out of range 0..{shape.axes - 1}')
        if max(counts) > shape.segments_per_axis:
            raise ValueError(f'hot_segments {max(counts)} above {shape.segments_per_axis}')
        if len(set(axes)) != len(axes):
            raise ValueError('an axis appears twice')
        if not math.isfinite(goal.timeout_s) or goal.timeout_s < 0.0:
            raise ValueError(f'timeout_s must be >= 0, got {goal.timeout_s}')

    def preempt(self, axes: npt.ArrayLike, by: str) -> None:
        """Under the host's lock, with the goals of ``axes`` just set by ``by`` (a message).

        An active goal that owns one of the axes is preempted: it ends at its next cycle
        with a result saying so, and its other axes hold where they are.
        """
        self._take([int(a) for a in np.asarray(axes).ravel()], None, by)

    def _take(self, axes: list[int], handle: ServerGoalHandle | None, by: str) -> None:
        # Under host.lock: ``handle`` (None: nobody) owns ``axes`` from now on.
        for a in axes:
            previous = self._owner.pop(a, None)
            if previous is not None and previous is not handle:
                key = id(previous)
                self._preempted.setdefault(key, f'preempted by {by} on axis {a}')
            if handle is not None:
                self._owner[a] = handle

    def _on_goal(self, goal: SetTendons.Goal) -> GoalResponse:
        try:
            self.validate(goal)
        except ValueError as exc:
            self._host.get_logger().warn(f'set_tendons goal rejected: {exc}')
            return GoalResponse.REJECT
        if not self._host.is_active:
            self._host.get_logger().warn('set_tendons goal rejected: the driver is not active')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _end(self, handle: ServerGoalHandle, axes: list[int], result: SetTendons.Result,
             elapsed: float, message: str) -> SetTendons.Result:
        """End ``handle`` unfinished: hold the axes it still owns; the result says where."""
        host = self._host
        reached = dict(zip(axes, (int(c) for c in result.hot_segments), strict=False))
        with host.lock:
            mine = [a for a in axes if self._owner.get(a) is handle]
            if mine and host.core is not None:
                reached.update(zip(mine, host.core.planner.hold(mine).tolist(), strict=True))
            for a in mine:
                del self._owner[a]
            self._preempted.pop(id(handle), None)
        held = [a for a in mine if a in reached]
        result.hot_segments = [reached.get(a, 0) for a in axes]
        result.success = False
        result.elapsed = duration_of(elapsed)
        counts = ', '.join(f'axis {a} at {reached[a]}' for a in held)
        result.message = f'{message}; holding {counts} hot' if held else message
        if handle.is_cancel_requested:
            handle.canceled()
        elif handle.is_active:
            handle.abort()
        return result

    async def _execute(self, handle: ServerGoalHandle) -> SetTendons.Result:
        host = self._host
        goal = handle.request
        axes = list(bytes(goal.axis))
        counts = list(bytes(goal.hot_segments))
        started = time.monotonic()
        result = SetTendons.Result()
        running = running_core(host, handle, result)
        if running is None:
            return result
        core, config = running
        timeout = goal.timeout_s or config.action_timeout_s
        with host.lock:
            core.set_goals(axes, counts)
            self._take(axes, handle, 'a newer set_tendons goal')
        failing = Persistence()
        sent: list[int] | None = None      # the counts of the last feedback
        sent_s = -math.inf
        while True:
            state = await host.next_cycle()
            elapsed = time.monotonic() - started
            if state is None:               # deactivated: the outputs are off
                return self._end(handle, axes, result, elapsed, 'the driver was deactivated')
            reached_counts = [int(state.hot_segments[a]) for a in axes]
            result.hot_segments = reached_counts
            result.elapsed = duration_of(elapsed)
            with host.lock:
                preempted = self._preempted.get(id(handle))
            if preempted is not None:
                return self._end(handle, axes, result, elapsed, preempted)
            if handle.is_cancel_requested:
                return self._end(handle, axes, result, elapsed, 'canceled')
            if elapsed > timeout:
                return self._end(handle, axes, result, elapsed, f'timeout after {elapsed:.1f} s')
            if any(int(state.goal[a]) != c for a, c in zip(axes, counts, strict=True)):
                continue     # a cycle computed before the goal was set: not evidence
            if all(state.reached[a] for a in axes):
                with host.lock:
                    for a in axes:
                        if self._owner.get(a) is handle:
                            del self._owner[a]
                handle.succeed()
                result.success = True
                result.message = f'reached in {elapsed:.2f} s'
                return result
            bad = [a for a in axes if not state.reachable[a]
                   or state.board_status[a] in (BoardState.STALE, BoardState.FAULT)]
            if failing.update(bool(bad) or not state.enabled, elapsed):
                message = (f'axis {bad[0]} cannot reach its goal: board '
                           f'{BoardState(int(state.board_status[bad[0]])).name.lower()}, '
                           f'{int(np.count_nonzero(state.segment_fault[bad[0]] == 0))}'
                           ' healthy segments' if bad else 'outputs disabled')
                return self._end(handle, axes, result, elapsed, message)
            # Feedback when the counts change, at most FEEDBACK_MIN_INTERVAL_S apart.
            if reached_counts != sent and elapsed - sent_s >= FEEDBACK_MIN_INTERVAL_S:
                sent, sent_s = reached_counts, elapsed
                handle.publish_feedback(
                    SetTendons.Feedback(hot_segments=reached_counts, elapsed_s=elapsed))


class ExcitationServer:
    """``run_excitation``: play the calibration program on every segment."""

    def __init__(self, node: Node, host: ActionHost) -> None:
        self._host = host
        self.server = ActionServer(
            node, RunExcitation, 'run_excitation', execute_callback=self._execute,
            goal_callback=self._on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT)

    @staticmethod
    def params_of(goal: RunExcitation.Goal) -> ExcitationParams:
        """Return the program's parameters, or raise ValueError if ``goal`` is out of range."""
        default = ExcitationParams()
        if not math.isfinite(goal.plateau_s) or not 0.0 <= goal.plateau_s <= 600.0:
            raise ValueError(f'plateau_s must be within 0..600 s, got {goal.plateau_s}')
        levels = int(goal.levels) or len(default.heat_levels) + len(default.cool_levels)
        if not 3 <= levels <= 20:
            raise ValueError(f'levels must be within 3..20 (0 = default), got {goal.levels}')
        heat = tuple(float(v) for v in np.linspace(0.12, 0.48, levels - 2))
        return ExcitationParams(plateau_s=goal.plateau_s or default.plateau_s,
                                heat_levels=heat, cool_levels=default.cool_levels)

    def _on_goal(self, goal: RunExcitation.Goal) -> GoalResponse:
        host = self._host
        try:
            self.params_of(goal)
        except (ValueError, ConfigError) as exc:
            host.get_logger().warn(f'run_excitation goal rejected: {exc}')
            return GoalResponse.REJECT
        if not host.is_active:
            host.get_logger().warn('run_excitation goal rejected: the driver is not active')
            return GoalResponse.REJECT
        with host.lock:
            busy = host.core is not None and host.core.excitation is not None
        if busy:
            host.get_logger().warn('run_excitation goal rejected: a program is running')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _execute(self, handle: ServerGoalHandle) -> RunExcitation.Result:
        host = self._host
        result = RunExcitation.Result()
        running = running_core(host, handle, result)
        if running is None:
            return result
        core, config = running
        program = ExcitationProgram(host.shape, config.estimation_rate_hz,
                                    self.params_of(handle.request),
                                    seed=int(handle.request.seed))
        with host.lock:
            core.start_excitation(program)
        started = time.monotonic()
        disabled, stale = Persistence(), PerBoard(host.shape.axes, EXCITATION_STALE_ABORT_S)
        host.get_logger().info(f'calibration excitation: {program.duration_s:.0f} s, record '
                               'readings and reference_temperature now')
        while True:
            state = await host.next_cycle()
            elapsed = time.monotonic() - started
            result.elapsed = duration_of(elapsed)
            if state is None:               # deactivated: the program was stopped
                handle.abort()
                result.success, result.message = False, 'the driver was deactivated'
                return result
            with host.lock:
                running = core.excitation is program
            if handle.is_cancel_requested:
                with host.lock:
                    core.stop_excitation()
                handle.canceled()
                result.success, result.message = False, 'canceled'
                return result
            if not running and state.excitation_step < 0:
                handle.succeed()
                result.success = True
                result.message = f'excitation done in {elapsed:.0f} s'
                return result
            # A board late by a few reports leaves invalid samples, which the identification
            # skips: only a lasting fault ends the program, one board stale throughout
            # EXCITATION_STALE_ABORT_S or the outputs disabled ABORT_AFTER_S.
            gone = stale.update(np.asarray(state.board_status) == BoardState.STALE, elapsed)
            off = disabled.update(not state.enabled, elapsed)
            if off or gone is not None:
                with host.lock:
                    core.stop_excitation()
                handle.abort()
                result.success = False
                result.message = ('outputs disabled' if off
                                  else f'board {gone} stale: the recording is incomplete')
                return result
            step = max(state.excitation_step, 0)
            handle.publish_feedback(RunExcitation.Feedback(
                progress=step / program.steps, step=program.step_name(step)))
