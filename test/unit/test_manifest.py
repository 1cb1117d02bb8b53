"""The manifest cannot drift from the imports: package.xml, requirements*.txt and setup.py.

Every third-party module imported under ted_array_driver/ and ted_array_sim/ (at any depth,
also inside functions) is mapped here to its rosdep key and its pip distribution; the key is
an exec_depend of package.xml (or, without a key, package.xml and the README say the pip
line), the distribution is pinned in requirements.txt and, if pip can give it, in setup.py's
install_requires. What test/, bench/ and scripts/ import beyond that is a test_depend and is
pinned in requirements-dev.txt. A new import without its declaration fails here.
"""

from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from support import REPO, setup_kwargs

#: ROS packages from the ROS wheels: the rosdep key is the package's name, the pip
#: distribution ros-<name> with dashes.
ROS_PACKAGES = ('rclpy', 'ament_index_python', 'builtin_interfaces', 'diagnostic_msgs',
                'lifecycle_msgs', 'rcl_interfaces', 'rosgraph_msgs', 'sensor_msgs', 'std_msgs',
                'std_srvs')
#: module -> (rosdep key or None, pip distribution or None). None key: no rosdep key exists
#: (package.xml and the README give the pip line); None distribution: built here.
RUNTIME: dict[str, tuple[str | None, str | None]] = {
    **{name: (name, 'ros-' + name.replace('_', '-')) for name in ROS_PACKAGES},
    'ted_array_msgs': ('ted_array_msgs', None),
    'numpy': ('python3-numpy', 'numpy'),
    'can': ('python3-can', 'python-can'),
    'msgpack': ('python3-msgpack', 'msgpack'),
    'yaml': ('python3-yaml', 'PyYAML'),
    'matplotlib': ('python3-matplotlib', 'matplotlib'),
    'rosbags': ('python3-rosbags-pip', 'rosbags'),
    'mcap': (None, 'mcap'),
}
#: Declared at run time though no module imports them by name, and why.
INDIRECT = {
    'lifecycle_msgs': "the managed node's lifecycle services (rclpy.lifecycle)",
    'std_msgs': 'the Header of every published message',
    'msgpack': "python-can's udp_multicast bus (the sim and the driver as processes)",
}
#: What the tests, benchmarks and scripts add: module -> (rosdep key, pip distribution).
TESTS: dict[str, tuple[str, str]] = {
    'pytest': ('python3-pytest', 'pytest'),
    'hypothesis': ('python3-hypothesis', 'hypothesis'),
    'cantools': ('python3-cantools-pip', 'cantools'),
    'setuptools': ('python3-setuptools', 'setuptools'),
}
#: Used by configuration rather than import: pytest's ``timeout`` setting in pyproject.toml.
TEST_PLUGINS = {'python3-pytest-timeout': 'pytest-timeout'}
#: The Python packages of this repository (ted_array_msgs is built here too, but is a ROS
#: package like any other: an exec_depend).
OWN = {'ted_array_driver', 'ted_array_sim'}


def imported_modules(roots: list[Path]) -> dict[str, set[str]]:
    """Top-level third-party modules imported under ``roots`` -> the files importing them."""
    local = {p.stem for root in roots for p in root.rglob('*.py')}
    local |= {p.name for root in roots for p in root.rglob('*') if p.is_dir()}
    found: dict[str, set[str]] = {}
    for root in roots:
        for path in root.rglob('*.py'):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    names = [alias.name for alias in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    top = name.split('.')[0]
                    if top in sys.stdlib_module_names or top in local or top in OWN:
                        continue
                    found.setdefault(top, set()).add(path.name)
    return found


PACKAGES = imported_modules([REPO / 'ted_array_driver', REPO / 'ted_array_sim'])
OTHERS = imported_modules([REPO / 'test', REPO / 'bench', REPO / 'scripts'])
MANIFEST = ET.parse(REPO / 'package.xml').getroot()


def depends(tag: str) -> set[str]:
    return {e.text.strip() for e in MANIFEST.iter(tag) if e.text} | {
        e.text.strip() for e in MANIFEST.iter('depend') if e.text}


def pins(path: Path) -> dict[str, str]:
    """Distribution (normalised, extras dropped) -> version of every ``name==v`` line."""
    out = {}
    for line in path.read_text().splitlines():
        line = line.split('#')[0].strip()
        if not line or line.startswith('-r '):
            continue
        name, sep, version = line.partition('==')
        assert sep and version, f'{path.name}: {line!r} is not pinned'
        out[normalise(name.split('[')[0])] = version
    return out


def normalise(name: str) -> str:
    return re.sub(r'[-_.]+', '-', name).lower()


RUN_PINS = pins(REPO / 'requirements.txt')
DEV_PINS = pins(REPO / 'requirements-dev.txt')


def test_every_module_the_packages_import_is_mapped() -> None:
    unmapped = {m: sorted(files) for m, files in PACKAGES.items() if m not in RUNTIME}
    assert not unmapped, f'declare these in package.xml, requirements.txt and RUNTIME: {unmapped}'


def test_every_mapped_module_is_imported_or_declared_for_a_reason() -> None:
    unused = set(RUNTIME) - set(PACKAGES) - set(INDIRECT)
    assert not unused, f'declared but not imported: {sorted(unused)}'


@pytest.mark.parametrize('module', sorted(RUNTIME))
def test_each_runtime_module_is_an_exec_depend_or_has_its_pip_line(module: str) -> None:
    key, distribution = RUNTIME[module]
    if key is not None:
        assert key in depends('exec_depend'), f'package.xml lacks <exec_depend>{key}'
    else:
        xml = (REPO / 'package.xml').read_text()
        readme = (REPO / 'README.md').read_text()
        assert f'pip install {distribution}' in xml
        assert re.search(rf'pip install [^\n]*\b{distribution}\b', readme), 'README pip line'


@pytest.mark.parametrize('module', sorted(RUNTIME))
def test_each_runtime_distribution_is_pinned_in_requirements_txt(module: str) -> None:
    distribution = RUNTIME[module][1]
    if distribution is not None:
        assert normalise(distribution) in RUN_PINS, f'requirements.txt lacks {distribution}'


def test_setup_py_requires_what_pip_gives_and_no_ros_package() -> None:
    wanted = {normalise(d) for _, d in RUNTIME.values()
              if d is not None and not d.startswith('ros-')}
    requires = {normalise(r) for r in setup_kwargs()['install_requires']}
    assert requires - {'setuptools'} == wanted


def test_every_exec_depend_is_mapped() -> None:
    keys = {key for key, _ in RUNTIME.values()}
    assert depends('exec_depend') <= keys, depends('exec_depend') - keys


def test_what_the_tests_benchmarks_and_scripts_add_is_a_test_depend_pinned_for_development(
        ) -> None:
    extra = {m: sorted(f) for m, f in OTHERS.items() if m not in RUNTIME}
    unmapped = set(extra) - set(TESTS)
    assert not unmapped, f'declare as test_depend and in requirements-dev.txt: {unmapped}'
    wanted = {TESTS[m] for m in extra} | set(TEST_PLUGINS.items())
    for key, distribution in wanted:
        assert key in depends('test_depend'), f'package.xml lacks <test_depend>{key}'
        assert normalise(distribution) in DEV_PINS | RUN_PINS, distribution
    assert depends('test_depend') == {key for key, _ in wanted}


def test_requirements_dev_includes_the_runtime_file_and_repeats_none_of_it() -> None:
    lines = [line.strip() for line in (REPO / 'requirements-dev.txt').read_text().splitlines()]
    assert '-r requirements.txt' in lines
    assert not set(RUN_PINS) & set(DEV_PINS), set(RUN_PINS) & set(DEV_PINS)


def test_make_setup_installs_both_files_and_its_stamp_depends_on_both() -> None:
    makefile = (REPO / 'Makefile').read_text()
    stamp = re.search(r'^\$\(STAMP_VENV\):(.*)$', makefile, re.M)
    assert stamp and {'requirements.txt', 'requirements-dev.txt'} <= set(stamp.group(1).split())
    assert 'pip install --quiet -r requirements-dev.txt' in makefile


def test_the_scan_sees_an_import_inside_a_function(tmp_path: Path) -> None:
    (tmp_path / 'mod.py').write_text('def f():\n    import scipy.signal\n    from . import x\n')
    assert set(imported_modules([tmp_path])) == {'scipy'}
