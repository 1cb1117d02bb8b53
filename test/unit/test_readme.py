"""The README keeps up with the code: every parameter and every executable is documented."""

from __future__ import annotations

import re

from support import REPO

from ted_array_driver.core.config import DRIVER_PARAMS
from ted_array_sim.node import SIM_PARAMS

README = (REPO / 'README.md').read_text()


def test_the_readme_documents_every_driver_and_sim_parameter() -> None:
    missing = [p.name for p in (*DRIVER_PARAMS, *SIM_PARAMS) if f'`{p.name}`' not in README]
    assert not missing, f'README lacks parameters: {missing}'


def test_the_readme_names_every_installed_executable() -> None:
    setup = (REPO / 'setup.py').read_text()
    names = [line.split('=')[0].strip().strip("'") for line in setup.splitlines()
             if ' = ted_array_' in line]
    assert names and all(f'`{name}`' in README for name in names), names


def _tree_map() -> dict[str, set[str]]:
    """The README's map of the package folders: folder -> the module names it lists."""
    section = README.split('## Where things are', 1)[1].split('\n## ', 1)[0]
    folders: dict[str, set[str]] = {}
    current = None
    for line in section.splitlines():
        if not line.startswith('    '):
            continue
        head, _, rest = line.strip().partition(' ')
        if head.endswith('/') and head.startswith(('ted_array_driver/', 'ted_array_sim/')):
            current = head.rstrip('/')
            folders[current] = set()
        elif head.endswith('/') or '.' in head:
            current = None
            continue
        else:
            rest = line
        if current is not None:
            text = re.sub(r'\([^)]*\)', '', rest.split(':', 1)[-1])
            folders[current] |= {w.strip(' ,/') for w in text.split(',')} - {''}
    return folders


def test_the_readme_map_of_the_tree_names_every_module_of_its_folders_and_no_other() -> None:
    folders = _tree_map()
    assert set(folders) == {'ted_array_driver/core', 'ted_array_driver/io',
                            'ted_array_driver/ros', 'ted_array_driver/tools', 'ted_array_sim'}
    for folder, named in folders.items():
        names = {w.split()[0] for w in named}
        present = {p.stem for p in (REPO / folder).glob('*.py')
                   if p.stem not in ('__init__', '__main__')}
        present |= {p.name for p in (REPO / folder).iterdir()
                    if p.is_dir() and (p / '__init__.py').exists()}
        assert names == present, (
            f'README, Where things are, {folder}: lists {sorted(names - present)} that are not '
            f'there and misses {sorted(present - names)}')
