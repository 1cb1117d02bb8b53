"""Parameter specifications and validated configuration objects (pure, no rclpy).

Each node's parameters are declared from one table of :class:`ParamSpec` (name, type,
description, range); their default values live in ``config/<node>.yaml`` only, so the YAML
is the single place a user reads and edits them.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Union

import yaml

from ted_array_driver.errors import ConfigError

ParamValue = Union[bool, int, float, str, list[float], list[int], list[str]]


@dataclass(frozen=True)
class ParamSpec:
    """How one ROS parameter is declared and checked.

    ``kind`` is one of ``bool``, ``int``, ``float``, ``str``, ``float[]``, ``int[]``.
    ``minimum``/``maximum`` bound numeric values (inclusive); ``choices`` restrict strings;
    ``read_only`` parameters need a restart to change.
    """

    name: str
    kind: str
    description: str
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False

    def check(self, value: Any) -> ParamValue:
        """Return ``value`` converted to this parameter's type, or raise ConfigError."""
        try:
            converted = _convert(self.kind, value)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f'parameter {self.name!r}: {exc}') from exc
        numbers: Sequence[float]
        if isinstance(converted, list):
            numbers = [float(v) for v in converted if not isinstance(v, str)]
        elif isinstance(converted, (int, float)) and not isinstance(converted, bool):
            numbers = [float(converted)]
        else:
            numbers = []
        for number in numbers:
            if math.isnan(number):
                raise ConfigError(f'parameter {self.name!r}: NaN is not a valid value')
            if self.minimum is not None and number < self.minimum:
                raise ConfigError(
                    f'parameter {self.name!r}: {number:g} is below the minimum {self.minimum:g}')
            if self.maximum is not None and number > self.maximum:
                raise ConfigError(
                    f'parameter {self.name!r}: {number:g} is above the maximum {self.maximum:g}')
        if self.choices and converted not in self.choices:
            raise ConfigError(
                f'parameter {self.name!r}: {converted!r} is not one of {", ".join(self.choices)}')
        return converted


def _as_float(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f'expected a number, got {value!r}')
    return float(value)


def _as_int(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f'expected an integer, got {value!r}')
    return int(value)


def _as_list(value: Any) -> Sequence[Any]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise TypeError(f'expected a list, got {value!r}')
    return value


def _convert(kind: str, value: Any) -> ParamValue:
    if kind == 'bool':
        if not isinstance(value, bool):
            raise TypeError(f'expected a bool, got {value!r}')
        return value
    if kind == 'int':
        return _as_int(value)
    if kind == 'float':
        return _as_float(value)
    if kind == 'str':
        if not isinstance(value, str):
            raise TypeError(f'expected a string, got {value!r}')
        return value
    if kind == 'float[]':
        return [_as_float(v) for v in _as_list(value)]
    if kind == 'int[]':
        return [_as_int(v) for v in _as_list(value)]
    raise ValueError(f'unknown parameter kind {kind!r}')


def load_parameter_file(path: str | pathlib.Path, node_name: str) -> dict[str, Any]:
    """Read the ``ros__parameters`` of ``node_name`` (or of ``/**``) from a ROS params YAML."""
    path = pathlib.Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f'cannot read parameter file {path}: {exc}') from exc
    if not isinstance(document, Mapping):
        raise ConfigError(f'parameter file {path} is not a mapping of node names')
    merged: dict[str, Any] = {}
    for key in ('/**', node_name, '/' + node_name):
        section = document.get(key)
        if section is None:
            continue
        params = section.get('ros__parameters') if isinstance(section, Mapping) else None
        if not isinstance(params, Mapping):
            raise ConfigError(f'parameter file {path}: {key!r} has no ros__parameters mapping')
        merged.update(params)
    if not merged:
        raise ConfigError(f'parameter file {path} has no parameters for node {node_name!r}')
    return merged


def check_parameters(
        specs: Sequence[ParamSpec], values: Mapping[str, Any]) -> dict[str, ParamValue]:
    """Check a complete set of parameter values against their specs.

    Raises ConfigError naming the first unknown, missing or invalid parameter.
    """
    by_name = {spec.name: spec for spec in specs}
    unknown = sorted(set(values) - set(by_name))
    if unknown:
        raise ConfigError(f'unknown parameter(s): {", ".join(unknown)}')
    missing = sorted(set(by_name) - set(values))
    if missing:
        raise ConfigError(f'missing parameter(s): {", ".join(missing)}')
    return {name: by_name[name].check(value) for name, value in values.items()}
