"""The README keeps up with the code: every parameter and every executable is documented."""

from __future__ import annotations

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
