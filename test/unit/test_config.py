"""Parameter specs: conversion, ranges, and parameter files."""

from __future__ import annotations

import math

import pytest

from ted_array_driver.core.config import ParamSpec, check_parameters, load_parameter_file
from ted_array_driver.core.errors import ConfigError

GAIN = ParamSpec('gain', 'float', 'a gain', minimum=0.0, maximum=10.0)
MODE = ParamSpec('mode', 'str', 'a mode', choices=('a', 'b'))


def test_a_float_parameter_accepts_an_integer_and_returns_a_float() -> None:
    assert GAIN.check(2) == 2.0 and isinstance(GAIN.check(2), float)


@pytest.mark.parametrize('bad', [-0.1, 10.5, math.nan, 'x', True, None, [1.0]])
def test_a_float_parameter_rejects_out_of_range_nan_and_wrong_types(bad) -> None:
    with pytest.raises(ConfigError, match='gain'):
        GAIN.check(bad)


def test_a_string_parameter_with_choices_rejects_others() -> None:
    assert MODE.check('b') == 'b'
    with pytest.raises(ConfigError, match='one of a, b'):
        MODE.check('c')


def test_check_parameters_names_unknown_and_missing_parameters() -> None:
    with pytest.raises(ConfigError, match='unknown parameter'):
        check_parameters([GAIN], {'gain': 1.0, 'other': 2})
    with pytest.raises(ConfigError, match='missing parameter'):
        check_parameters([GAIN, MODE], {'gain': 1.0})


def test_parameter_file_sections_merge_wildcard_then_node(tmp_path) -> None:
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    a: 1\n    b: 2\n'
                    'me:\n  ros__parameters:\n    b: 3\n')
    assert load_parameter_file(path, 'me') == {'a': 1, 'b': 3}


@pytest.mark.parametrize('text', [
    '', ': :', '- 1\n- 2\n', 'other:\n  ros__parameters:\n    a: 1\n', '/**:\n  nothing: 1\n'])
def test_a_corrupt_or_foreign_parameter_file_is_a_config_error(tmp_path, text) -> None:
    path = tmp_path / 'p.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError):
        load_parameter_file(path, 'me')


def test_a_missing_parameter_file_is_a_config_error(tmp_path) -> None:
    with pytest.raises(ConfigError, match='cannot read'):
        load_parameter_file(tmp_path / 'absent.yaml', 'me')
