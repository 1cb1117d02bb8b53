"""Declare a node's parameters from a ParamSpec table and its YAML defaults (rclpy side)."""

from __future__ import annotations

import pathlib
from collections.abc import Sequence
from typing import Any

from ament_index_python.packages import get_package_share_directory
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.node import Node

from ted_array_driver.core.config import ParamSpec, load_parameter_file

_TYPES = {
    'bool': ParameterType.PARAMETER_BOOL,
    'int': ParameterType.PARAMETER_INTEGER,
    'float': ParameterType.PARAMETER_DOUBLE,
    'str': ParameterType.PARAMETER_STRING,
    'float[]': ParameterType.PARAMETER_DOUBLE_ARRAY,
    'int[]': ParameterType.PARAMETER_INTEGER_ARRAY,
}


def default_parameter_file(file_name: str) -> pathlib.Path:
    """Return the installed ``share/ted_array_driver/config/<file_name>``."""
    return pathlib.Path(get_package_share_directory('ted_array_driver')) / 'config' / file_name


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Build the ParameterDescriptor (type, description, range, read-only) of a spec."""
    desc = ParameterDescriptor(
        name=spec.name, type=_TYPES[spec.kind], description=spec.description,
        read_only=spec.read_only)
    if spec.choices:
        desc.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    if spec.kind == 'float' and (spec.minimum is not None or spec.maximum is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(spec.minimum if spec.minimum is not None else -1e308),
            to_value=float(spec.maximum if spec.maximum is not None else 1e308))]
    if spec.kind == 'int' and (spec.minimum is not None or spec.maximum is not None):
        desc.integer_range = [IntegerRange(
            from_value=int(spec.minimum if spec.minimum is not None else -(2**63)),
            to_value=int(spec.maximum if spec.maximum is not None else 2**63 - 1), step=1)]
    return desc


def declare_from_specs(
        node: Node, specs: Sequence[ParamSpec], defaults_file: str) -> dict[str, Any]:
    """Declare every spec with its default from ``config/<defaults_file>``; return the values.

    Values given on the command line (``--ros-args -p`` or ``--params-file``) override the
    defaults as usual in ROS 2.
    """
    defaults = load_parameter_file(default_parameter_file(defaults_file), node.get_name())
    values: dict[str, Any] = {}
    for spec in specs:
        if spec.name not in defaults:
            raise KeyError(f'{defaults_file} has no default for parameter {spec.name!r}')
        param = node.declare_parameter(spec.name, defaults[spec.name], descriptor(spec))
        values[spec.name] = param.value
    return values
