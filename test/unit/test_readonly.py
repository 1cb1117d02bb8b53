"""ReadOnly: a typed, documented, unassignable view of a private attribute."""

from __future__ import annotations

import pytest

from ted_array_driver.core.readonly import ReadOnly


class _Counter:
    count = ReadOnly[int]('_count', 'How many so far.')

    def __init__(self) -> None:
        self._count = 0


def test_a_read_only_view_follows_its_private_attribute() -> None:
    counter = _Counter()
    counter._count = 3
    assert counter.count == 3


def test_assigning_to_a_read_only_view_raises_and_changes_nothing() -> None:
    counter = _Counter()
    with pytest.raises(AttributeError, match='count is read-only'):
        counter.count = 5  # type: ignore[misc]
    assert counter.count == 0 and 'count' not in vars(counter)


def test_the_class_attribute_is_the_descriptor_with_its_doc() -> None:
    assert isinstance(_Counter.count, ReadOnly)
    assert _Counter.count.__doc__ == 'How many so far.'
