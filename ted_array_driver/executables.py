"""The installed executables (setup.py's console_scripts): Ctrl-C works from their first instant.

A program started in the background of a non-interactive shell (``cmd &`` in a script, some
process managers) inherits SIGINT *ignored*. rclpy installs its own handler only in
``rclpy.init``, about a second after start (the imports come first), so a SIGINT before
then was discarded by the kernel and the node ran on as if never asked to stop. Each entry
point here takes SIGINT back before importing its program; an interrupt during the imports
ends the program quietly, as one while it runs does. This module imports nothing heavy. (The
interpreter's own start and the console-script wrapper run before it: a SIGINT inherited
ignored is still lost in those first tenths of a second.)

An interrupt during the imports does not always arrive as KeyboardInterrupt: raised inside
an extension module's initialisation, it comes out as that module's ImportError
('initialization failed', pybind11's wrapping, e.g. rclpy's _rclpy_pybind11). So the imports
run under a handler that notes the SIGINT before raising, and any failure after one is the
SIGINT's (test/system/test_sim_shutdown.py caught it: about 1 start in 300 exited 1 with
that traceback).
"""

from __future__ import annotations

import importlib
import signal
import sys
from collections.abc import Callable
from types import FrameType
from typing import Any

from ted_array_driver.tools.cli import EXIT_INTERRUPTED


def import_main(module: str, interrupted_code: int) -> Callable[[], Any]:
    """Import ``module`` and return its ``main``; on SIGINT meanwhile, exit ``interrupted_code``.

    SIGINT raises KeyboardInterrupt (Python's default) from now on, also if it was inherited
    ignored; a SIGINT during the imports ends the program quietly, however the import failed
    on it, and so does one that a library caught and swallowed.
    """
    interrupted: list[int] = []

    def on_sigint(signum: int, frame: FrameType | None) -> None:
        interrupted.append(signum)
        signal.default_int_handler(signum, frame)        # raises KeyboardInterrupt

    signal.signal(signal.SIGINT, on_sigint)
    try:
        main: Callable[[], Any] = importlib.import_module(module).main
    except BaseException:
        if interrupted:
            sys.exit(interrupted_code)
        raise
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if interrupted:
        sys.exit(interrupted_code)
    return main


def _start(module: str, interrupted_code: int) -> None:
    sys.exit(import_main(module, interrupted_code)())


def driver() -> None:
    """``ros2 run ted_array_driver driver``: ted_array_driver.ros.driver_node."""
    _start('ted_array_driver.ros.driver_node', 0)


def sim() -> None:
    """``ros2 run ted_array_driver sim``: ted_array_sim.node."""
    _start('ted_array_sim.node', 0)


def record() -> None:
    """``ros2 run ted_array_driver record``: ted_array_driver.tools.record."""
    _start('ted_array_driver.tools.record', EXIT_INTERRUPTED)


def calibrate() -> None:
    """``ros2 run ted_array_driver calibrate``: ted_array_driver.tools.calibrate."""
    _start('ted_array_driver.tools.calibrate', EXIT_INTERRUPTED)
