"""`make demo`: start the simulator and the driver as `ros2 run` would and show they run."""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import time

from ament_index_python.packages import get_package_prefix


def _executable(name: str) -> pathlib.Path:
    return pathlib.Path(get_package_prefix('ted_array_driver')) / 'lib' / 'ted_array_driver' / name


def main() -> int:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    procs = {name: subprocess.Popen([str(_executable(name))], env=env)
             for name in ('sim', 'driver')}
    time.sleep(3.0)
    alive = {name: p.poll() is None for name, p in procs.items()}
    for p in procs.values():
        p.send_signal(signal.SIGINT)
    codes = {name: p.wait(10) for name, p in procs.items()}
    print(f'demo: running after 3 s: {alive}; exit codes after SIGINT: {codes}')
    return 0 if all(alive.values()) and not any(codes.values()) else 1


if __name__ == '__main__':
    sys.exit(main())
