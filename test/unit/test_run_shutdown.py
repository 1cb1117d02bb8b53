"""ted_array_driver.ros.run: a stop that hangs says where, and ends the process.

A node whose destruction never returns (as the middleware's teardown once did in a
demo's sim) runs under ``run`` in a Python process of its own; SIGINT stops its spin.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

from ted_array_driver.ros.run import STUCK_SHUTDOWN_S

NODE = textwrap.dedent("""
    import os, sys, time
    from rclpy.node import Node
    from ted_array_driver.ros.run import run

    class Stuck(Node):
        def __init__(self):
            super().__init__('stuck_' + str(os.getpid()))
            self.create_timer(0.05, lambda: print('spinning', flush=True))

        def destroy_node(self):
            time.sleep(float(sys.argv[1]))    # as a hung teardown
            super().destroy_node()

    run(Stuck)
    print('returned', flush=True)
""")


def stop(hang_s: float) -> tuple[subprocess.CompletedProcess[str], float]:
    proc = subprocess.Popen([sys.executable, '-c', NODE, str(hang_s)], text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == 'spinning'     # up and spinning
    proc.send_signal(signal.SIGINT)
    stopped = time.monotonic()
    out, err = proc.communicate(timeout=STUCK_SHUTDOWN_S + 30.0)
    return (subprocess.CompletedProcess(proc.args, proc.returncode, out, err),
            time.monotonic() - stopped)


def test_a_shutdown_stuck_in_destroy_node_is_dumped_and_ends_the_process() -> None:
    done, took_s = stop(hang_s=60.0)
    assert done.returncode == 1
    assert STUCK_SHUTDOWN_S <= took_s < STUCK_SHUTDOWN_S + 10.0   # not the 60 s of the hang
    assert 'Timeout' in done.stderr and 'destroy_node' in done.stderr, done.stderr
    assert 'returned' not in done.stdout


def test_a_shutdown_that_ends_in_time_exits_cleanly() -> None:
    done, _ = stop(hang_s=0.0)
    assert done.returncode == 0, done.stderr
    assert 'returned' in done.stdout and 'Timeout' not in done.stderr
