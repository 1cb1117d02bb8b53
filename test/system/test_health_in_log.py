"""Health reaches the log once per transition, and /diagnostics says what is wrong in words."""

from __future__ import annotations

import re

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from hand import AXES, SystemHand
from support import wait_for
from ted_array_msgs.msg import ArrayState
from ted_array_msgs.srv import InjectFault

pytestmark = pytest.mark.system

#: rcutils' console format: [LEVEL] [seconds.nanoseconds] [node]: message
LOG_LINE = re.compile(r'^\[(\w+)\] \[(\d+\.\d+)\] \[[^\]]*\]: (.*)$')


def log_lines(hand: SystemHand) -> list[tuple[str, float, str]]:
    """(level, wall time, message) of every line the driver logged so far."""
    assert hand.driver is not None
    out, err = hand.driver.output()
    lines = []
    for line in (out + err).splitlines():
        match = LOG_LINE.match(line)
        if match:
            lines.append((match[1], float(match[2]), match[3]))
    return lines


def test_a_driver_without_boards_says_so_in_its_log_and_in_diagnostics() -> None:
    hand = SystemHand()          # no sim on this bus
    try:
        hand.start_driver()
        assert wait_for(lambda: any('no board answers' in m for _, _, m in log_lines(hand)),
                        30.0), hand.driver.output()[1][-3000:]
        assert wait_for(lambda: len(hand.seen.diagnostics) >= 2, 30.0), 'no /diagnostics'
        statuses = hand.seen.diagnostics[-1].status
        bus = [s for s in statuses if s.name.endswith('CAN bus')]
        boards = [s for s in statuses if ': board ' in s.name]
        assert len(bus) == 1 and len(boards) == AXES
        assert bus[0].level == DiagnosticStatus.WARN, bus[0]
        assert 'no frame received' in bus[0].message, bus[0].message
        for status in boards:
            assert status.level == DiagnosticStatus.ERROR, status
            assert status.message.startswith('never reported'), status.message
            values = {kv.key: kv.value for kv in status.values}
            assert values['flags'] == 'never reported'
        warnings = [m for level, _, m in log_lines(hand) if 'no board answers' in m]
        assert len(warnings) == 1, warnings
    finally:
        hand.close()


def test_a_silent_board_is_logged_stale_once_and_back_once() -> None:
    hand = SystemHand(priority=True)
    try:
        hand.start()
        axis = 5
        mine = f'board {axis} '

        def settled() -> bool:
            # Every 'stale' of this board so far has its 'back' (a loaded start can make a
            # board stale for a cycle): the next 'stale' line is the injected silence's.
            lines = [m for _, _, m in log_lines(hand) if mine in m]
            return (len([m for m in lines if ' stale' in m])
                    == len([m for m in lines if ' back' in m]))

        hand.wait_state(lambda s: s.board_status[axis] == ArrayState.BOARD_OK, 10.0,
                        'board ok')
        assert wait_for(settled, 10.0), log_lines(hand)[-20:]
        before = len([m for _, _, m in log_lines(hand) if mine in m])
        hand.inject(InjectFault.Request.FAULT_SILENT, axis=axis, duration_s=1.5)
        hand.wait_state(lambda s: s.board_status[axis] == ArrayState.BOARD_STALE, 5.0,
                        'board stale')
        hand.wait_state(lambda s: s.board_status[axis] == ArrayState.BOARD_OK, 10.0,
                        'board back')
        # Up to the first 'back' line: exactly one 'stale' line (the silence lasts 75
        # cycles; a log per cycle would give as many).
        assert wait_for(lambda: any(' back' in m for _, _, m in log_lines(hand)
                                    if mine in m), 10.0), log_lines(hand)[-20:]
        ours = [m for _, _, m in log_lines(hand) if mine in m][before:]
        first_back = next(i for i, m in enumerate(ours) if ' back' in m)
        until_back = ours[:first_back + 1]
        assert len([m for m in until_back if 'stale' in m]) == 1, until_back
        assert 'no report for' in until_back[0], until_back
        # Flags as names, not Python reprs.
        assert wait_for(lambda: len(hand.seen.diagnostics) >= 1, 5.0)
        assert re.fullmatch(r'[A-Z_|]+', hand.diagnostic_values(f'board {axis}')['flags'])
    finally:
        hand.close()
