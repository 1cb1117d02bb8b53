"""The sim stops on SIGINT within 2 s, at any moment of its start, 50 times in a row.

The hang the issue saw (one start/stop in 12 ignored SIGINT for 15 s): a process started in
the background of a non-interactive shell inherits SIGINT ignored, and rclpy's handler only
comes with ``rclpy.init``, a second or more into the start; a SIGINT before then was lost
(12 of 32 starts here hung so). ted_array_driver/executables.py takes SIGINT back first.
Half the starts here inherit SIGINT ignored, half at its default; each gets its SIGINT at
a different moment of the start, up to after 'sim up': from the exec at the default, and
from the moment our code takes SIGINT back when inherited ignored (before that moment the
kernel discards it, and nothing in a Python program can help: the interpreter's start).
"""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

import pytest
from hand import ros_args
from support import child_env, executable_path, wait_for

pytestmark = pytest.mark.system

STARTS = 50
#: A stop slower than this fails, s (SIGINT to exit).
STOP_S = 2.0
#: How long a start may take on a loaded machine, s: a wait, not a measurement.
START_S = 60.0
#: Start the executable with SIGINT ignored ('ignore') or at its default ('default'): set
#: the disposition, then exec (an ignored signal stays ignored across exec).
LAUNCH = ('import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN if '
          "sys.argv[1] == 'ignore' else signal.SIG_DFL); os.execv(sys.argv[2], sys.argv[2:])")
#: Fractions of the start time at which the SIGINTs go (golden-ratio steps: spread evenly).
FRACTIONS = [(k * 0.6180339887) % 1.0 * 1.3 for k in range(STARTS)]


def sigint_ignored(pid: int) -> bool:
    """Whether process ``pid`` ignores SIGINT now (its SigIgn mask in /proc)."""
    for line in pathlib.Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('SigIgn:'):
            return bool(int(line.split()[1], 16) >> (signal.SIGINT - 1) & 1)
    raise AssertionError(f'no SigIgn in /proc/{pid}/status')


def execed(pid: int, exe: pathlib.Path) -> bool:
    """Whether the launcher of ``pid`` has exec'd the executable (its command line says so)."""
    cmdline = pathlib.Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
    return any(part == str(exe).encode() for part in cmdline) and b'-c' not in cmdline


def stopped_by_the_signal(code: int | None, output: str) -> bool:
    """Whether the exit was the SIGINT's doing: the node's stop, or before our code ran.

    0: the node stopped; -SIGINT: killed by it before Python had its handler in; 1 with
    Python's 'Fatal Python error' on a KeyboardInterrupt: interrupted during the
    interpreter's own start (its site imports), before any code of ours.
    """
    interpreter_start = 'Fatal Python error' in output and 'KeyboardInterrupt' in output
    return code in (0, -signal.SIGINT) or (code == 1 and interpreter_start)


class Start:
    """One start of the sim through the launcher, output to a file."""

    def __init__(self, exe: pathlib.Path, args: list[str], disposition: str) -> None:
        self.exe, self.ignored = exe, disposition == 'ignore'
        self.log = tempfile.TemporaryFile(mode='w+')
        self.popen = subprocess.Popen(
            [sys.executable, '-c', LAUNCH, disposition, str(exe), *args], stdout=self.log,
            stderr=subprocess.STDOUT, env=child_env(), start_new_session=True)
        self.began = time.monotonic()

    def output(self) -> str:
        self.log.seek(0)
        return self.log.read()

    def ready(self) -> bool:
        """Our code runs: exec'd, and (if started ignoring it) SIGINT taken back."""
        pid = self.popen.pid
        return self.popen.poll() is not None or (
            execed(pid, self.exe) and not (self.ignored and sigint_ignored(pid)))

    def stop(self) -> tuple[float, int | None]:
        """SIGINT now; return (seconds to exit, exit code), killing it after 15 s."""
        sent = time.monotonic()
        self.popen.send_signal(signal.SIGINT)
        try:
            self.popen.wait(STOP_S + 13.0)
        except subprocess.TimeoutExpired:
            os.killpg(self.popen.pid, signal.SIGKILL)
            self.popen.wait()
        return time.monotonic() - sent, self.popen.returncode


def test_the_sim_stops_within_2_s_of_sigint_at_any_moment_of_its_start() -> None:
    exe = executable_path('sim')
    # Lean: only the sim (12 boards on udp_multicast in the test's namespace), no peer.
    args = ros_args({'can_interface': 'udp_multicast', 'can_channel': '239.77.7.7'})
    # The start's length on this machine now, up to 'sim up': the SIGINTs spread over it.
    first = Start(exe, args, 'default')
    assert wait_for(lambda: 'sim up' in first.output() or first.popen.poll() is not None,
                    START_S), first.output()
    start_s = time.monotonic() - first.began
    took_s, code = first.stop()
    assert 'sim up' in first.output() and took_s <= STOP_S and code == 0, first.output()

    failed, before_up = [], 0
    for k, fraction in enumerate(FRACTIONS):
        disposition = 'ignore' if k % 2 else 'default'
        start = Start(exe, args, disposition)
        assert wait_for(start.ready, START_S), f'start {k}: not running our code in {START_S} s'
        time.sleep(fraction * start_s)
        took_s, code = start.stop()
        output = start.output()
        before_up += 'sim up' not in output
        if took_s > STOP_S or not stopped_by_the_signal(code, output):
            failed.append(f'start {k} ({disposition}, SIGINT {fraction * start_s:.2f} s in): '
                          f'stop took {took_s:.1f} s, exit code {code}:\n{output[-3000:]}')
    assert not failed, '\n'.join(failed)
    # The SIGINTs did land both during the start and once the sim was up.
    assert 0 < before_up < STARTS, before_up
