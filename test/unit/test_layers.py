"""The layers of the tree hold: the core is numpy only, io never reaches up into ros.

core/    pure: numpy, the standard library, PyYAML; python-can only for its frame type
         (``can.Message``), never a bus; no rclpy, ament, rosbags or generated messages.
io/      the bus and the bags: may use python-can and rosbags, never ``ros`` or ``tools``.
ros/     the node shells; tools/ the command-line programs over core and io.
The sim's physics is as pure as the core.
"""

from __future__ import annotations

import ast
import pathlib

import pytest
from support import REPO

#: Top-level modules no pure module may import.
ROS_MODULES = ('rclpy', 'rcl_interfaces', 'ament_index_python', 'rosbags', 'rosidl_runtime_py',
               'builtin_interfaces', 'std_msgs', 'sensor_msgs', 'std_srvs', 'diagnostic_msgs',
               'action_msgs', 'rosgraph_msgs', 'ted_array_msgs', 'mcap')
#: From python-can, the pure layers may take the frame type and nothing else.
CAN_ALLOWED = {('can', 'Message')}


def _imports(path: pathlib.Path) -> list[tuple[int, str, str | None]]:
    """Return (line, module, imported name or None) for every import of a module."""
    out: list[tuple[int, str, str | None]] = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name, None) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out += [(node.lineno, node.module, alias.name) for alias in node.names]
    return out


def violations(folder: pathlib.Path, forbidden_packages: tuple[str, ...],
               pure: bool) -> list[str]:
    """Return one line per import under ``folder`` that breaks its layer's rule."""
    found = []
    for path in sorted(folder.rglob('*.py')):
        for line, module, name in _imports(path):
            top = module.split('.')[0]
            where = f'{path.relative_to(REPO)}:{line}: imports {module}'
            if any(module == p or module.startswith(p + '.') for p in forbidden_packages):
                found.append(where)
            elif pure and top in ROS_MODULES:
                found.append(where)
            elif pure and top == 'can' and (module, name) not in CAN_ALLOWED:
                found.append(where + (f'.{name}' if name else '') + ' (only can.Message)')
    return found


LAYERS = {
    'ted_array_driver/core': (('ted_array_driver.io', 'ted_array_driver.ros',
                               'ted_array_driver.tools', 'ted_array_sim'), True),
    'ted_array_driver/io': (('ted_array_driver.ros', 'ted_array_driver.tools',
                             'ted_array_sim'), False),
    'ted_array_sim/physics': (('ted_array_driver.io', 'ted_array_driver.ros',
                               'ted_array_driver.tools'), True),
}


@pytest.mark.parametrize('folder', sorted(LAYERS))
def test_each_layer_imports_only_what_its_rule_allows(folder: str) -> None:
    forbidden, pure = LAYERS[folder]
    assert (REPO / folder).is_dir()
    assert violations(REPO / folder, forbidden, pure) == []


def test_the_layer_check_catches_a_core_module_importing_rclpy_or_a_bus(
        tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(f'{__name__}.REPO', tmp_path)
    core = tmp_path / 'core'
    core.mkdir()
    (core / 'ok.py').write_text('import numpy as np\nfrom can import Message\n')
    (core / 'bad.py').write_text('import rclpy\nfrom can import Bus\n'
                                 'from ted_array_driver.ros import driver_node\n')
    found = violations(core, LAYERS['ted_array_driver/core'][0], pure=True)
    assert found == ['core/bad.py:1: imports rclpy',
                     'core/bad.py:2: imports can.Bus (only can.Message)',
                     'core/bad.py:3: imports ted_array_driver.ros']


#: The longest a source file may grow, lines: a module a newcomer can read whole.
MAX_SOURCE_LINES = 600
SOURCE_FOLDERS = ('ted_array_driver', 'ted_array_sim', 'test', 'bench', 'scripts', 'launch')


def test_no_source_file_is_longer_than_600_lines() -> None:
    lengths = {path: len(path.read_text().splitlines())
               for folder in SOURCE_FOLDERS for path in sorted((REPO / folder).rglob('*.py'))}
    assert len(lengths) > 100
    assert [f'{p.relative_to(REPO)}: {n} lines' for p, n in lengths.items()
            if n > MAX_SOURCE_LINES] == []
