"""The suite runs in a private network namespace with localhost-only DDS discovery."""

from __future__ import annotations

import os
import pathlib
import socket
import subprocess
import sys


def test_the_only_network_interface_is_loopback() -> None:
    # if_nameindex asks the kernel for this process's network namespace (sysfs may not).
    assert [name for _, name in socket.if_nameindex()] == ['lo']
    assert [line.split(':')[0].strip() for line in
            pathlib.Path('/proc/net/dev').read_text().splitlines()[2:]] == ['lo']


def test_multicast_is_routed_to_loopback_only() -> None:
    routes = subprocess.run(['ip', 'route', 'show', 'table', 'all'], capture_output=True,
                            text=True, check=True).stdout
    devices = {word for line in routes.splitlines() for word in
               line.split()[line.split().index('dev') + 1:][:1] if 'dev' in line.split()}
    assert devices <= {'lo'}, routes


def test_child_processes_inherit_localhost_only_discovery() -> None:
    assert os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST'
    out = subprocess.run(
        [sys.executable, '-c', 'import os; print(os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"])'],
        capture_output=True, text=True, check=True).stdout.strip()
    assert out == 'LOCALHOST'
