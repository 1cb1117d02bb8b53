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


@pytest.mark.system
def test_malformed_ros_arguments_give_one_clear_line_and_exit_code_2() -> None:
    with Proc.executable('driver', '--ros-args', '-p', 'kp_per_c:=') as proc:
        finished = proc.wait(30.0)
    assert finished.returncode == 2
    assert 'invalid ROS arguments' in finished.stderr and 'Traceback' not in finished.stderr


@pytest.mark.system
@pytest.mark.parametrize('args, message', [
    (['-p', 'kp_per_c:=-1.0'], 'kp_per_c'),
    (['-p', 'calibration_file:=/nonexistent/cal.yaml'], 'calibration'),
    (['-p', 'feedback:=psychic'], 'feedback'),
])
def test_an_invalid_configuration_exits_2_with_the_reason(args, message) -> None:
    with Proc.executable('driver', '--ros-args', *args) as proc:
        finished = proc.wait(30.0)
    assert finished.returncode == 2, finished.stderr
    assert message in finished.stderr and 'Traceback' not in finished.stderr
