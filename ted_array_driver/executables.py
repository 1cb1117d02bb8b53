"""The installed executables (setup.py's console_scripts): Ctrl-C works from their first instant.

A program started in the background of a non-interactive shell (``cmd &`` in a script, some
process managers) inherits SIGINT *ignored*. rclpy installs its own handler only in
``rclpy.init``, about a second after start (the imports come first), so a SIGINT before
then was discarded by the kernel and the node ran on as if never asked to stop. Each entry
point here takes SIGINT back before importing its program; an interrupt during the imports
ends the program quietly, as one while it runs does. This module imports nothing heavy. (The
interpreter's own start and the console-script wrapper run before it: a SIGINT inherited
ignored is still lost in those first tenths of a second.)
"""

from __future__ import annotations

import importlib
import signal
import sys

from ted_array_driver.tools.cli import EXIT_INTERRUPTED


def take_back_sigint() -> None:
    """Make SIGINT raise KeyboardInterrupt (Python's default) if it was inherited ignored."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _start(module: str, interrupted_code: int) -> None:
    take_back_sigint()
    try:
        main = importlib.import_module(module).main
    except KeyboardInterrupt:
        sys.exit(interrupted_code)
    sys.exit(main())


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
