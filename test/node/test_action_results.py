"""What a set_tendons result says is what the tendons do afterwards (SetTendons.action).

A goal that ends unfinished leaves the tendons it named at the counts its result gives, and
nothing moves later because of it; a tendon_goals message preempts a goal on its axes.
"""

from __future__ import annotations

import time

from rclpy.parameter import Parameter
from std_srvs.srv import SetBool
from support import DISCOVERY_S, ActionClient, wait_future
from ted_array_msgs.action import SetTendons
from ted_array_msgs.msg import TendonGoals

AXIS = 4
#: action_msgs/GoalStatus.STATUS_ABORTED (the tests depend on rclpy, not action_msgs).
STATUS_ABORTED = 6


def send(hand, goal: SetTendons.Goal, feedback: list | None = None):
    client = ActionClient(hand.probe, SetTendons, 'set_tendons')
    assert client.wait_for_server(timeout_sec=DISCOVERY_S)
    callback = None if feedback is None else feedback.append
    handle = wait_future(client.send_goal_async(goal, feedback_callback=callback))
    assert handle.accepted
    return handle


def assert_held_for(hand, axes: list[int], counts: list[int], duration_s: float = 3.0) -> None:
    """Every state over ``duration_s`` has goal and hot count ``counts`` on ``axes``."""
    time.sleep(0.3)          # states computed before the result may still be in flight
    start = len(hand.states)
    time.sleep(duration_s)
    states = hand.states[start:]
    assert len(states) > 10
    for state in states:
        assert [state.goal_hot_segments[a] for a in axes] == counts, state.goal_hot_segments
        # Never beyond the held count (a board late under load may hide a hot one a while).
        assert all(state.hot_segments[a] <= c for a, c in zip(axes, counts, strict=True))
    held = [s for s in states if [s.hot_segments[a] for a in axes] == counts]
    assert len(held) >= len(states) // 2, [list(s.hot_segments) for s in states[-5:]]


def test_a_goal_aborted_on_timeout_leaves_its_tendon_at_the_reached_count(hand) -> None:
    handle = send(hand, SetTendons.Goal(axis=[AXIS], hot_segments=[8], timeout_s=0.1))
    response = wait_future(handle.get_result_async())
    result = response.result
    assert response.status == STATUS_ABORTED
    assert not result.success and 'timeout' in result.message, result.message
    assert_held_for(hand, [AXIS], list(result.hot_segments))


def test_a_goal_aborted_on_outputs_disabled_does_not_run_when_they_are_enabled(hand) -> None:
    enable = hand.probe.create_client(SetBool, 'enable')
    assert enable.wait_for_service(timeout_sec=DISCOVERY_S)
    handle = send(hand, SetTendons.Goal(axis=[AXIS], hot_segments=[8], timeout_s=30.0))
    assert wait_future(enable.call_async(SetBool.Request(data=False))).success
    response = wait_future(handle.get_result_async())
    result = response.result
    assert response.status == STATUS_ABORTED
    assert 'outputs disabled' in result.message, result.message
    assert wait_future(enable.call_async(SetBool.Request(data=True))).success
    hand.wait_for(lambda s: s.enabled)
    assert_held_for(hand, [AXIS], list(result.hot_segments))


def test_a_tendon_goals_message_preempts_a_goal_and_its_other_axes_hold(hand) -> None:
    handle = send(hand, SetTendons.Goal(axis=[AXIS, AXIS + 1], hot_segments=[8, 8],
                                        timeout_s=30.0))
    hand.wait_for(lambda s: s.goal_hot_segments[AXIS] == 8)
    pub = hand.probe.create_publisher(TendonGoals, 'tendon_goals', 10)
    pub.publish(TendonGoals(axis=[AXIS], hot_segments=[2]))
    response = wait_future(handle.get_result_async(), 10.0)
    result = response.result
    assert response.status == STATUS_ABORTED
    assert not result.success and 'tendon_goals' in result.message, result.message
    held = int(result.hot_segments[1])
    hand.wait_for(lambda s: s.hot_segments[AXIS] == 2)
    assert_held_for(hand, [AXIS, AXIS + 1], [2, held])


def test_a_newer_goal_preempts_an_older_one_whose_other_axes_hold(hand) -> None:
    first = send(hand, SetTendons.Goal(axis=[AXIS, AXIS + 1], hot_segments=[8, 8],
                                       timeout_s=30.0))
    hand.wait_for(lambda s: s.goal_hot_segments[AXIS] == 8)
    second = send(hand, SetTendons.Goal(axis=[AXIS], hot_segments=[1], timeout_s=30.0))
    response = wait_future(first.get_result_async(), 10.0)
    assert response.status == STATUS_ABORTED
    assert 'newer' in response.result.message, response.result.message
    held = int(response.result.hot_segments[1])
    assert wait_future(second.get_result_async(), 40.0).result.success
    assert_held_for(hand, [AXIS, AXIS + 1], [1, held])


def test_feedback_comes_when_the_counts_change_at_most_10_per_second(hand) -> None:
    # Heating too weak to make a segment hot: the goal runs its whole 5 s timeout.
    assert hand.driver.set_parameters([Parameter('heat_duty_limit', value=0.05)])[0].successful
    feedback: list = []
    handle = send(hand, SetTendons.Goal(axis=[AXIS], hot_segments=[8], timeout_s=5.0),
                  feedback)
    result = wait_future(handle.get_result_async(), 20.0).result
    assert 'timeout' in result.message, result.message
    time.sleep(0.2)
    assert 1 <= len(feedback) <= 50, len(feedback)
    counts = [list(f.feedback.hot_segments) for f in feedback]
    assert all(a != b for a, b in zip(counts, counts[1:], strict=False)), counts
