"""The driver node when the CAN bus fails: full transmit queue, bus-off, failing reads.

In-process against the sim node on the virtual bus; the driver's bus is wrapped by
:class:`faulty_bus.FaultyBus`, which raises python-can's own exceptions on command. The sim
runs at 3x real time (test/node/conftest.py), so its time, not the wall clock, tells how
many control cycles were due: one per 20 ms of simulated time. A loaded machine may leave
some of them unread in the driver's receive queue at the end of a window: those are due,
not missed, and are counted as such (:func:`queued_reports`), so the figure does not depend
on how the two threads were scheduled.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from faulty_bus import (
    BusFaults,
    buffer_full,
    bus_off,
    faulty_open_bus,
    no_buffer_space,
    receive_failed,
    undecodable_datagram,
)
from ted_array_msgs.msg import ArrayState, TendonGoals

from ted_array_driver.core.protocol.spec import REPORT_FD, REPORT_ID, REPORT_ID_STRIDE, STATUS
from ted_array_driver.io.can_link import REOPEN_AFTER_FAILURES, open_bus

#: Cycles per second of simulated time (the boards' report rate).
CYCLE_HZ = 50.0
#: Share of the due cycles that may be missing in a window (start/end alignment, one late
#: report now and then on a 2-core machine shared with the sim).
MISSED_BUDGET = 0.1
#: While bus-off lasts the bus is reopened after REOPEN_AFTER_FAILURES failed batches, then
#: again and again, backing off from 0.2 s to 3.2 s, and each reopen drops the reports being
#: assembled: a few cycles each.
BUS_OFF_MISSED_BUDGET = 0.25


@pytest.fixture
def faults() -> BusFaults:
    return BusFaults()


class Watched:
    """The in-process hand plus what /diagnostics said."""

    def __init__(self, hand) -> None:
        self.hand = hand
        self.driver = hand.driver
        self.diagnostics: list[DiagnosticArray] = []
        hand.probe.create_subscription(DiagnosticArray, '/diagnostics',
                                       self.diagnostics.append, 10)
        self.goals = hand.probe.create_publisher(TendonGoals, 'tendon_goals', 10)

    def bus_values(self, since: int = 0) -> dict[str, str]:
        for array in reversed(self.diagnostics[since:]):
            for status in array.status:
                if status.name.endswith('CAN bus'):
                    return {kv.key: kv.value for kv in status.values}
        return {}

    def wait_diagnostics(self, predicate: Callable[[dict[str, str]], bool],
                         timeout_s: float = 10.0) -> dict[str, str]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            values = self.bus_values()
            if values and predicate(values):
                return values
            time.sleep(0.05)
        raise AssertionError(f'diagnostics not as expected; last: {self.bus_values()}')

    def sim_time_s(self) -> float:
        return self.hand.sim.sim.time_s

    def set_goal(self, axis: int, count: int) -> None:
        """Publish a tendon goal (a few times: the first may precede discovery)."""
        for _ in range(5):
            self.goals.publish(TendonGoals(axis=[axis], hot_segments=[count]))
            time.sleep(0.02)
        self.hand.wait_for(lambda s: s.goal_hot_segments[axis] == count, 5.0)

    def wait_all_ok(self, timeout_s: float = 20.0) -> ArrayState:
        return self.hand.wait_for(lambda s: all(
            b == ArrayState.BOARD_OK for b in s.board_status), timeout_s)


@pytest.fixture
def watched(faults: BusFaults, hand_factory) -> Watched:
    hand = hand_factory(bus_factory=faulty_open_bus(open_bus, faults))
    w = Watched(hand)
    w.wait_all_ok()
    w.wait_diagnostics(lambda v: int(v['cycles']) > 0)
    return w


#: The part (arbitration id within a board's stride) of the frame that opens each report.
_OPENING_PARTS = frozenset({STATUS.base_id - REPORT_ID, REPORT_FD.base_id - REPORT_ID})


def queued_reports(w: Watched) -> int:
    """Reports the sim has sent that the driver has not read yet, for the busiest board.

    Counted in the virtual bus's receive queue under the faulty wrapper (our seam).
    """
    bus = w.driver.link.bus if w.driver.link is not None else None
    inner = getattr(bus, '_inner', None)
    if inner is None:
        return 0
    per_board = Counter(
        (m.arbitration_id - REPORT_ID) // REPORT_ID_STRIDE for m in list(inner.queue.queue)
        if m.arbitration_id >= REPORT_ID
        and (m.arbitration_id - REPORT_ID) % REPORT_ID_STRIDE in _OPENING_PARTS)
    return max(per_board.values(), default=0)


def _mark(w: Watched) -> tuple[int, float, int]:
    # Under the sim's lock its thread is between two periods, so its time and the frames
    # it sent agree (to the one period it may still be sending); under the driver's lock the
    # control thread neither reads a frame into a cycle nor runs one, so the queue and the
    # counter agree (to the one frame it may hold).
    with w.hand.sim._lock, w.driver.lock:
        t = w.sim_time_s()
        queued = queued_reports(w)
        return w.driver.core.counters.cycles, t, queued


def cycles_during(w: Watched, seconds: float) -> tuple[int, float]:
    """Run for ``seconds`` of wall time; return (cycles run, cycles due by the sim's time).

    Read in-process (the core's counter, the sim's clock, the driver's receive queue): no
    DDS delivery in between. Cycles run are those run in the window plus the reports still
    queued at its end, less those queued at its start (a cycle closed late, its late boards'
    reports in a cycle of their own, counts twice: the figure is a lower bound's test, not an
    exact one). The states of the window must have been published too.
    """
    published = len(w.hand.states)
    c0, t0, q0 = _mark(w)
    time.sleep(seconds)
    c1, t1, q1 = _mark(w)
    due = (t1 - t0) * CYCLE_HZ
    w.hand.wait_for(lambda s: s.cycle >= c1, 5.0)
    assert len(w.hand.states) - published >= (1.0 - MISSED_BUDGET) * (c1 - c0)
    return c1 - c0 + q1 - q0, due


@pytest.mark.parametrize('fault', [buffer_full, no_buffer_space],
                         ids=['buffer-full', 'enobufs'])
def test_a_full_transmit_queue_for_a_while_is_counted_and_control_carries_on(
        watched: Watched, faults: BusFaults, fault) -> None:
    watched.set_goal(1, 3)
    # Five cycles' worth of commands: fewer failed batches than a reopen needs.
    faults.fail_sends(fault, count=60)
    done, due = cycles_during(watched, 1.0)
    assert faults.failed_sends == 60
    assert done >= (1.0 - MISSED_BUDGET) * due, f'{done} cycles run, {due:.0f} due'
    values = watched.wait_diagnostics(lambda v: int(v['send_errors']) == 60)
    assert values['bus_reopens'] == '0'
    assert watched.driver.link.send_errors == 60
    watched.hand.wait_for(lambda s: s.hot_segments[1] == 3, 30.0)


def test_bus_off_reopens_the_bus_keeps_publishing_and_control_recovers_after_it(
        watched: Watched, faults: BusFaults) -> None:
    watched.set_goal(2, 2)
    watched.hand.wait_for(lambda s: s.hot_segments[2] == 2, 30.0)
    faults.fail_sends(bus_off)
    # Every batch of frames fails: the bus is closed and opened again after
    # REOPEN_AFTER_FAILURES of them, and again while bus-off lasts.
    watched.wait_diagnostics(lambda v: int(v['bus_reopens']) >= 2, 10.0)
    assert faults.opened >= 3 and faults.closed >= 2
    # Meanwhile the reports still come in: the state is published every cycle, and the
    # boards, hearing nothing from the host, have tripped their watchdogs.
    done, due = cycles_during(watched, 1.0)
    assert done >= (1.0 - BUS_OFF_MISSED_BUDGET) * due, f'{done} cycles run, {due:.0f} due'
    state = watched.hand.wait_for(lambda s: all(
        b == ArrayState.BOARD_FAULT for b in s.board_status), 5.0)
    assert not any(state.duty)
    assert not watched.hand.sim.sim.firmware.applied_duty.any()
    # Bus-off lasting seconds: the reopens have backed off (0.2, 0.4, 0.8, 1.6 s apart...);
    # without the back-off there would be about ten in this window.
    reopens = watched.driver.link.reopens
    time.sleep(1.5)
    assert watched.driver.link.reopens - reopens <= 2

    faults.clear()
    reopens = watched.driver.link.reopens
    watched.wait_all_ok()
    watched.hand.wait_for(lambda s: s.hot_segments[2] == 2, 30.0)
    assert watched.driver.link.reopens == reopens, 'a working bus is not reopened'
    values = watched.wait_diagnostics(
        lambda v: int(v['send_errors']) == faults.failed_sends)
    assert int(values['bus_reopens']) == reopens
    assert watched.driver.link.send_errors == faults.failed_sends


def test_a_few_failed_reads_are_counted_and_survived(watched: Watched,
                                                     faults: BusFaults) -> None:
    watched.set_goal(3, 2)
    faults.fail_receives(receive_failed, count=5)
    done, due = cycles_during(watched, 1.0)
    assert faults.failed_recvs == 5
    assert done >= (1.0 - MISSED_BUDGET) * due - 5, f'{done} cycles run, {due:.0f} due'
    values = watched.wait_diagnostics(lambda v: int(v.get('receive_errors', -1)) == 5)
    assert values['bus_reopens'] == '0' and values['undecodable_frames'] == '0'
    watched.hand.wait_for(lambda s: s.hot_segments[3] == 2, 30.0)


def test_a_bus_that_cannot_be_read_any_more_is_reopened_and_control_resumes(
        watched: Watched, faults: BusFaults) -> None:
    faults.break_receive_until_reopen()
    watched.wait_diagnostics(lambda v: int(v['bus_reopens']) >= 1, 10.0)
    assert faults.failed_recvs >= REOPEN_AFTER_FAILURES
    watched.wait_all_ok()
    watched.set_goal(4, 2)
    watched.hand.wait_for(lambda s: s.hot_segments[4] == 2, 30.0)
    assert watched.driver.link.reopens == 1


def test_undecodable_datagrams_among_good_frames_do_not_slow_the_control_cycle(
        watched: Watched, faults: BusFaults) -> None:
    # udp_multicast raises from recv() for a datagram it cannot unpack; here one receive
    # call in four fails so, among the sim's 10,800 frames per wall-clock second.
    watched.set_goal(5, 3)
    faults.fail_receives(undecodable_datagram, every=4)
    done, due = cycles_during(watched, 2.0)
    faults.clear()
    assert faults.failed_recvs > 100
    assert done >= (1.0 - MISSED_BUDGET) * due, f'{done} cycles run, {due:.0f} due'
    values = watched.wait_diagnostics(
        lambda v: int(v.get('receive_errors', -1)) == faults.failed_recvs)
    assert values['undecodable_frames'] == values['receive_errors']
    assert values['bus_reopens'] == '0'
    assert all(b == ArrayState.BOARD_OK for b in watched.hand.states[-1].board_status)
    watched.hand.wait_for(lambda s: s.hot_segments[5] == 3, 30.0)
