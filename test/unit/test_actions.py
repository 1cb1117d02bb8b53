"""What ends an action goal: a fault that lasts, not one that flickers."""

from __future__ import annotations

from ted_array_driver.ros.actions import ABORT_AFTER_S, PerBoard, Persistence


def test_a_condition_ends_a_goal_only_once_it_has_held_without_a_break() -> None:
    persistence = Persistence(0.5)
    assert not persistence.update(True, 0.0)
    assert not persistence.update(True, 0.4)
    assert not persistence.update(False, 0.45)      # a break starts it over
    assert not persistence.update(True, 0.6)
    assert not persistence.update(True, 1.0)
    assert persistence.update(True, 1.1)


def test_boards_stale_in_turn_never_add_up_to_one_board_gone() -> None:
    boards = PerBoard(3, after_s=ABORT_AFTER_S)
    # every observation has some board stale, never the same one twice running
    for k in range(40):
        stale = [k % 3 == a for a in range(3)]
        assert boards.update(stale, 0.1 * k) is None


def test_one_board_stale_throughout_is_named() -> None:
    boards = PerBoard(3, after_s=0.5)
    # board 0 never stale, board 1 on every other observation, board 2 throughout
    seen = [boards.update([False, k % 2 == 0, True], t)
            for k, t in enumerate([0.0, 0.2, 0.4, 0.6, 0.8])]
    assert seen == [None, None, None, 2, 2]
