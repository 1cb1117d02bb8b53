"""Helpers shared by the tests: installed executables, processes, ROS contexts."""

from __future__ import annotations

import os
import pathlib
import runpy
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import rclpy.action
import rclpy.node
import setuptools
from ament_index_python.packages import get_package_prefix

REPO = pathlib.Path(__file__).resolve().parents[1]
#: How long a new node's services and actions may take to show in the graph: a wait, not a
#: measured time (one run in a fresh-clone `make test` took longer than 5 s).
DISCOVERY_S = 30.0


def setup_kwargs() -> dict[str, Any]:
    """What setup.py passes to setuptools.setup (run for real, setup() captured)."""
    captured: dict[str, Any] = {}
    cwd = os.getcwd()
    original = setuptools.setup
    setuptools.setup = lambda **kw: captured.update(kw)  # type: ignore[assignment]
    try:
        os.chdir(REPO)
        runpy.run_path(str(REPO / 'setup.py'))
    finally:
        setuptools.setup = original
        os.chdir(cwd)
    return captured


def executable_path(name: str, package: str = 'ted_array_driver') -> pathlib.Path:
    """Resolve an executable the way ``ros2 run`` does: <prefix>/lib/<package>/<name>."""
    path = pathlib.Path(get_package_prefix(package)) / 'lib' / package / name
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'no executable {name!r} in {path.parent}')
    return path


def child_env(**extra: str) -> dict[str, str]:
    """The environment for a child process: this one, localhost-only DDS, unbuffered output."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    env.update(extra)
    return env


@dataclass
class Finished:
    returncode: int
    stdout: str
    stderr: str


class Proc:
    """A child process with its output captured to files (no pipe can fill up and block)."""

    def __init__(self, args: Sequence[str | os.PathLike[str]], **env: str) -> None:
        self._out = tempfile.TemporaryFile(mode='w+')
        self._err = tempfile.TemporaryFile(mode='w+')
        self.args = [str(a) for a in args]
        self.popen = subprocess.Popen(
            self.args, stdout=self._out, stderr=self._err, env=child_env(**env),
            start_new_session=True)

    @classmethod
    def executable(cls, name: str, *args: str, **env: str) -> Proc:
        return cls([executable_path(name), *args], **env)

    @classmethod
    def python(cls, *args: str, **env: str) -> Proc:
        return cls([sys.executable, *args], **env)

    def output(self) -> tuple[str, str]:
        self._out.seek(0)
        self._err.seek(0)
        return self._out.read(), self._err.read()

    def alive(self) -> bool:
        return self.popen.poll() is None

    def send(self, sig: int) -> None:
        if self.alive():
            self.popen.send_signal(sig)

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 15.0) -> Finished:
        """Send ``sig``, wait for the exit (SIGKILL after ``timeout_s``), return the result."""
        self.send(sig)
        try:
            self.popen.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait()
        out, err = self.output()
        return Finished(self.popen.returncode, out, err)

    def wait(self, timeout_s: float) -> Finished:
        self.popen.wait(timeout_s)
        out, err = self.output()
        return Finished(self.popen.returncode, out, err)

    def __enter__(self) -> Proc:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.alive():
            self.popen.kill()
            self.popen.wait()


class ActionClient(rclpy.action.ActionClient):
    """rclpy's ActionClient, safe to call from a thread other than the one that spins it.

    rclpy 7.1 notes a goal, result or cancel request as pending only after it has sent it, with
    no lock: a response that the spinning thread takes in between is dropped ("Ignoring
    unexpected goal response. There may be more than one action server") and its future
    never completes. CI hit it once, in the calibration loop on a loaded machine. Here sending
    and noting, and handling a response, exclude each other.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._requests_lock = threading.RLock()

    def send_goal_async(self, *args: Any, **kwargs: Any):
        with self._requests_lock:
            return super().send_goal_async(*args, **kwargs)

    def _get_result_async(self, goal_handle):
        with self._requests_lock:
            return super()._get_result_async(goal_handle)

    def _cancel_goal_async(self, goal_handle):
        with self._requests_lock:
            return super()._cancel_goal_async(goal_handle)

    async def execute(self, taken_data):
        with self._requests_lock:      # rclpy's execute awaits only the feedback callback
            return await super().execute(taken_data)


def destroy_node(node: rclpy.node.Node) -> None:
    """Destroy ``node`` and the action clients on it, so that its DDS participant goes now.

    rclpy's destroy_node leaves waitables (action clients) to the garbage collector, and
    they hold the rcl node, so the context's participant outlived its test and went when
    the collector ran, during a later test. Fast DDS 2.14 can hang destroying a participant
    while another in the process delivers it discovery data: a fresh-clone run stopped for
    good in test_lifecycle, six participants alive, the main thread spinning in
    DomainParticipant::set_listener (rmw's destroy_participant) while another participant's
    thread waited on a lock inside the dying one's listener (eProsima/Fast-DDS#6513 is
    that busy wait).
    """
    for waitable in list(node.waitables):
        if isinstance(waitable, rclpy.action.ActionClient):
            waitable.destroy()
    node.destroy_node()


def wait_future(future, timeout_s: float = 20.0):
    """Wait (polling; another thread spins) until ``future`` is done; return its result."""
    deadline = time.monotonic() + timeout_s
    while not future.done():
        assert time.monotonic() < deadline, 'future not done in time'
        time.sleep(0.01)
    return future.result()


def wait_for(predicate: Callable[[], bool], timeout_s: float, poll_s: float = 0.05) -> bool:
    """Poll ``predicate`` until it is true or ``timeout_s`` passes; return its last value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return predicate()
