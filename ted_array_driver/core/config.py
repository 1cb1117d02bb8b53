"""Parameter specifications and validated configuration objects (pure, no rclpy).

Each node's parameters are declared from one table of :class:`ParamSpec` (name, type,
description, range); their default values live in ``config/<node>.yaml`` only, so the YAML
is the single place a user reads and edits them.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Union

import yaml

from ted_array_driver.core.control import ControlParams
from ted_array_driver.core.errors import ConfigError
from ted_array_driver.core.protocol import BOARD_MAX_DUTY
from ted_array_driver.core.safety import SafetyLimits
from ted_array_driver.core.segments import SegmentParams, Strategy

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
        specs: Sequence[ParamSpec], values: Mapping[str, Any]) -> dict[str, Any]:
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


# --------------------------------------------------------------------------------------
# The driver's parameters: one table, one validated configuration object.

FEEDBACK_MODES = ('dynamic', 'static', 'reference')
ESTIMATORS = ('arx', 'thermal')
STRATEGIES = ('standby', 'naive')

DRIVER_PARAMS: tuple[ParamSpec, ...] = (
    # CAN bus
    ParamSpec('can_interface', 'str', 'python-can interface: socketcan on the robot; virtual '
              'or udp_multicast against the sim', read_only=True),
    ParamSpec('can_channel', 'str', 'python-can channel (can0 on the robot)', read_only=True),
    ParamSpec('can_bitrate', 'int', 'nominal CAN bitrate, bit/s', minimum=10_000,
              maximum=1_000_000, read_only=True),
    ParamSpec('can_data_bitrate', 'int', 'CAN FD data-phase bitrate, bit/s',
              minimum=1_000_000, maximum=8_000_000, read_only=True),
    ParamSpec('can_fd', 'bool', 'CAN FD profile: 48-byte reports at 200 Hz', read_only=True),
    # Array and estimation
    ParamSpec('axes', 'int', 'number of tendon axes (boards) on the bus', minimum=1,
              maximum=12, read_only=True),
    ParamSpec('estimation_rate_hz', 'float', 'estimation and control rate, Hz (the boards '
              'average 200 Hz samples down to it)', minimum=10.0, maximum=200.0,
              read_only=True),
    ParamSpec('calibration_file', 'str', "per-segment calibration YAML; empty: the seed's "
              'values (with a warning)', read_only=True),
    ParamSpec('estimator', 'str', "temperature estimator: arx (the seed's eq. 23) or thermal "
              '(eq. 23 for the TED face, then the wire with its contact lag and latent heat)',
              choices=ESTIMATORS, read_only=True),
    ParamSpec('heat_exchanger_board', 'int', 'board whose thermocouple reads the heat '
              'exchanger', minimum=0, maximum=11),
    ParamSpec('max_hold_s', 'float', "longest gap in a segment's readings bridged by the "
              'model before its estimate is invalid, s', minimum=0.0, maximum=1.0),
    ParamSpec('board_timeout_s', 'float', 'a board without data this long is stale: its '
              'outputs are zeroed, s', minimum=0.02, maximum=2.0),
    # Control
    ParamSpec('feedback', 'str', 'temperature feedback: dynamic (eq. 23), static (eq. 5) or '
              'reference (the reference_temperature topic)', choices=FEEDBACK_MODES),
    ParamSpec('kp_per_c', 'float', 'proportional gain, duty per degC', minimum=0.0,
              maximum=10.0),
    ParamSpec('ki_per_c_s', 'float', "integral gain, duty per degC s; 0 = the seed's "
              'proportional law', minimum=0.0, maximum=10.0),
    ParamSpec('heat_duty_limit', 'float', 'largest heating duty', minimum=0.0,
              maximum=BOARD_MAX_DUTY),
    ParamSpec('cool_duty_limit', 'float', 'largest cooling duty (magnitude)', minimum=0.0,
              maximum=BOARD_MAX_DUTY),
    ParamSpec('max_temp_c', 'float', 'no heating of a segment at or above this temperature, '
              'degC', minimum=40.0, maximum=150.0),
    ParamSpec('min_temp_c', 'float', 'no cooling of a segment at or below this temperature, '
              'degC', minimum=-20.0, maximum=40.0),
    # Segmented binary control
    ParamSpec('strategy', 'str', 'standby (hold idle segments inside the hysteresis loop) or '
              'naive (fixed order, full setpoints)', choices=STRATEGIES),
    ParamSpec('mf_c', 'float', 'martensite finish temperature, degC', minimum=0.0,
              maximum=150.0),
    ParamSpec('ms_c', 'float', 'martensite start temperature, degC', minimum=0.0,
              maximum=150.0),
    ParamSpec('as_c', 'float', 'austenite start temperature, degC', minimum=0.0,
              maximum=150.0),
    ParamSpec('af_c', 'float', 'austenite finish temperature, degC', minimum=0.0,
              maximum=150.0),
    ParamSpec('phase_margin_c', 'float', 'hot above Af + margin, cold below Mf - margin, degC',
              minimum=0.0, maximum=20.0),
    ParamSpec('hot_setpoint_c', 'float', 'setpoint of a segment being heated, degC',
              minimum=0.0, maximum=150.0),
    ParamSpec('cold_setpoint_c', 'float', 'setpoint of a segment being cooled, degC',
              minimum=-20.0, maximum=150.0),
    ParamSpec('standby_margin_c', 'float', 'idle hot segments held at Ms + margin, idle cold '
              'ones at As - margin, degC', minimum=0.0, maximum=20.0),
    ParamSpec('phase_dwell_s', 'float', 'a segment is hot (cold) once its estimate has stayed '
              'beyond the threshold this long, s (an estimate without a sigma)', minimum=0.0,
              maximum=5.0),
    ParamSpec('phase_sigma', 'float', 'an estimate with a sigma (thermal, dynamic feedback): '
              'hot (cold) once this many sigmas beyond the threshold, no dwell; 0: the dwell',
              minimum=0.0, maximum=10.0),
    # ROS interface
    ParamSpec('start_enabled', 'bool', 'enable the outputs on activation (else wait for the '
              'enable service)', read_only=True),
    ParamSpec('autostart', 'bool', 'configure and activate at start; false: wait unconfigured '
              'for the lifecycle transitions (a lifecycle manager)', read_only=True),
    ParamSpec('action_timeout_s', 'float', 'default timeout of a set_tendons goal, s',
              minimum=0.1, maximum=600.0),
    ParamSpec('frame_id', 'str', 'frame_id of published headers', read_only=True),
)


@dataclass(frozen=True)
class CanConfig:
    """How the driver reaches the boards."""

    interface: str
    channel: str
    bitrate: int
    data_bitrate: int
    fd: bool


@dataclass(frozen=True)
class DriverConfig:
    """The whole validated configuration of the driver, built from its parameters."""

    can: CanConfig
    axes: int
    estimation_rate_hz: float
    calibration_file: str
    estimator: str
    heat_exchanger_board: int
    max_hold_s: float
    board_timeout_s: float
    feedback: str
    control: ControlParams
    safety: SafetyLimits
    segments: SegmentParams
    start_enabled: bool
    autostart: bool
    action_timeout_s: float
    frame_id: str
    #: The parameter values this configuration was built from.
    parameters: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def with_changes(self, **changes: Any) -> DriverConfig:
        """Return the configuration with some parameters changed (validated as a whole)."""
        return DriverConfig.from_parameters({**self.parameters, **changes})

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> DriverConfig:
        """Check every parameter and their combination; raise ConfigError with the reason."""
        v = check_parameters(DRIVER_PARAMS, values)
        if v['heat_exchanger_board'] >= v['axes']:
            raise ConfigError(f'heat_exchanger_board {v["heat_exchanger_board"]} is not one of '
                              f'the {v["axes"]} configured boards')
        if v['hot_setpoint_c'] >= v['max_temp_c']:
            raise ConfigError(f'hot_setpoint_c {v["hot_setpoint_c"]:g} degC must be below '
                              f'max_temp_c {v["max_temp_c"]:g} degC')
        rate = float(v['estimation_rate_hz'])
        if not float(200.0 / rate).is_integer():
            raise ConfigError(f'estimation_rate_hz {rate:g} must divide the 200 Hz sample rate '
                              '(200, 100, 50, 40, 25, 20, 10 Hz)')
        control = ControlParams(
            kp_per_c=float(v['kp_per_c']), ki_per_c_s=float(v['ki_per_c_s']),
            heat_duty_limit=float(v['heat_duty_limit']),
            cool_duty_limit=float(v['cool_duty_limit']))
        return cls(
            can=CanConfig(str(v['can_interface']), str(v['can_channel']),
                          int(v['can_bitrate']), int(v['can_data_bitrate']),
                          bool(v['can_fd'])),
            axes=int(v['axes']),
            estimation_rate_hz=rate,
            calibration_file=str(v['calibration_file']),
            estimator=str(v['estimator']),
            heat_exchanger_board=int(v['heat_exchanger_board']),
            max_hold_s=float(v['max_hold_s']),
            board_timeout_s=float(v['board_timeout_s']),
            feedback=str(v['feedback']),
            control=control,
            safety=SafetyLimits(
                max_temp_c=float(v['max_temp_c']), min_temp_c=float(v['min_temp_c']),
                heat_duty_limit=control.heat_duty_limit,
                cool_duty_limit=control.cool_duty_limit),
            segments=SegmentParams(
                mf_c=float(v['mf_c']), ms_c=float(v['ms_c']),
                as_c=float(v['as_c']), af_c=float(v['af_c']),
                margin_c=float(v['phase_margin_c']),
                hot_setpoint_c=float(v['hot_setpoint_c']),
                cold_setpoint_c=float(v['cold_setpoint_c']),
                standby_margin_c=float(v['standby_margin_c']),
                dwell_s=float(v['phase_dwell_s']),
                phase_sigma=float(v['phase_sigma']),
                strategy=Strategy(v['strategy'])),
            start_enabled=bool(v['start_enabled']),
            autostart=bool(v['autostart']),
            action_timeout_s=float(v['action_timeout_s']),
            frame_id=str(v['frame_id']),
            parameters=dict(v),
        )
