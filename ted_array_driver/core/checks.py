"""Range checks of a frozen dataclass's number fields, for its ``__post_init__``.

``require_range(self, ('drop', 'corrupt'), 0.0, 1.0)`` raises naming the first field that is
not a finite real number (bools are not numbers here) within the bounds: one helper for the
parameter classes of the core and of the sim, one wording of the error. The error type is
the caller's (``ConfigError`` by default; the identification's criteria raise
``CalibrationError``).

A class with many fields under different rules declares each field's bounds with its
default instead (``ted_thickness_m: float = positive(1.2e-3)``) and checks them all with
:func:`require_declared_bounds`, so that no list of names has to follow the fields.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from dataclasses import Field, field, fields
from typing import Any, ClassVar, Protocol

from ted_array_driver.core.errors import ConfigError


class _Dataclass(Protocol):
    """An instance of a dataclass (what :func:`dataclasses.fields` takes)."""

    __dataclass_fields__: ClassVar[dict[str, Field[Any]]]


def require_range(owner: object, names: Iterable[str], low: float = -math.inf,
                  high: float = math.inf, *, low_open: bool = False,
                  error: type[Exception] = ConfigError, label: str = '') -> None:
    """Raise ``error`` unless every attribute ``names`` of ``owner`` is finite in the bounds.

    The bounds are inclusive, but for ``low`` with ``low_open``; ``label`` is put before
    the field's name in the message (for example ``'PlantParams.'``).
    """
    for name in names:
        value = getattr(owner, name)
        if (isinstance(value, bool) or not isinstance(value, numbers.Real)
                or not math.isfinite(value)):
            raise error(f'{label}{name} must be a finite number, got {value!r}')
        value = float(value)
        if value < low or value > high or (low_open and value == low):
            raise error(f'{label}{name} must be {_bounds(low, high, low_open)}, got {value}')


def require_positive(owner: object, names: Iterable[str], *,
                     error: type[Exception] = ConfigError, label: str = '') -> None:
    """Raise ``error`` unless every attribute ``names`` of ``owner`` is finite and > 0."""
    require_range(owner, names, 0.0, low_open=True, error=error, label=label)


#: Key of a field's (low, high, low_open) in its ``dataclasses.field`` metadata.
BOUNDS = 'bounds'


def bounded(default: float, low: float = -math.inf, high: float = math.inf, *,
            low_open: bool = False) -> float:
    """Declare a number field: its default and the bounds :func:`require_declared_bounds` holds."""
    return field(default=default, metadata={BOUNDS: (low, high, low_open)})


def positive(default: float) -> float:
    """Declare a number field that must be > 0."""
    return bounded(default, 0.0, low_open=True)


def nonnegative(default: float) -> float:
    """Declare a number field that must be >= 0."""
    return bounded(default, 0.0)


def require_declared_bounds(owner: _Dataclass, *, error: type[Exception] = ConfigError,
                            label: str = '') -> None:
    """Raise ``error`` unless every field of ``owner`` is a finite number in its bounds.

    A field declared without :func:`bounded` (or its shorthands) need only be finite.
    """
    for f in fields(owner):
        low, high, low_open = f.metadata.get(BOUNDS, (-math.inf, math.inf, False))
        require_range(owner, (f.name,), low, high, low_open=low_open, error=error, label=label)


def _bounds(low: float, high: float, low_open: bool) -> str:
    """Say the bounds as the messages do: '> 0', '>= 0', '<= 1', 'in 0..1'."""
    if math.isinf(high):
        return f'{">" if low_open else ">="} {low:g}'
    if math.isinf(low):
        return f'<= {high:g}'
    return f'in {low:g}..{high:g}' if not low_open else f'> {low:g} and <= {high:g}'
