"""A read-only public view of a private attribute, declared in one line.

``time_s = ReadOnly[float]('_time_s', 'Simulated time, s.')`` in a class body does what a
``@property`` whose body is ``return self._time_s`` does (typed, documented, not
assignable), without the four lines each. It lives in the core so that the sim may use it
too; it needs only the standard library.
"""

from __future__ import annotations

from typing import Any, Generic, NoReturn, TypeVar, overload

T = TypeVar('T')


class ReadOnly(Generic[T]):
    """Data descriptor returning ``instance.<attribute>``; assigning to it raises."""

    def __init__(self, attribute: str, doc: str) -> None:
        """Show ``attribute`` (a private name the class sets) under the name assigned to."""
        self._attribute = attribute
        self.__doc__ = doc
        self._name = attribute

    def __set_name__(self, owner: type[Any], name: str) -> None:
        self._name = name

    @overload
    def __get__(self, instance: None, owner: type[Any] | None = None) -> ReadOnly[T]: ...

    @overload
    def __get__(self, instance: object, owner: type[Any] | None = None) -> T: ...

    def __get__(self, instance: object, owner: type[Any] | None = None) -> T | ReadOnly[T]:
        if instance is None:
            return self
        value: T = getattr(instance, self._attribute)
        return value

    def __set__(self, instance: object, value: NoReturn) -> NoReturn:
        raise AttributeError(f'{self._name} is read-only')
