"""The installed executables start the way `ros2 run` starts them and stop cleanly."""

from __future__ import annotations

import signal
import time

import pytest
from support import Proc, executable_path


@pytest.mark.system
@pytest.mark.parametrize('name', ['driver', 'sim'])
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_executable_runs_until_signalled_and_exits_zero_without_traceback(name, sig) -> None:
    path = executable_path(name)
    assert path.parent.name == 'ted_array_driver' and path.parent.parent.name == 'lib'
    with Proc.executable(name) as proc:
        time.sleep(2.0)
        assert proc.alive(), f'{name} exited early: {proc.output()}'
        finished = proc.stop(sig)
    assert finished.returncode == 0, finished.stderr
    assert 'Traceback' not in finished.stderr + finished.stdout
