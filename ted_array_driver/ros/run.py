"""Run a node until SIGINT/SIGTERM, the Jazzy way, for every executable of the package."""

from __future__ import annotations

import faulthandler
import sys
from collections.abc import Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

#: A shutdown still running after this long dumps every thread's stack to stderr and ends
#: the process with code 1, s: a stuck stop says where it is stuck, and stops. By then the
#: node's own shutdown has disabled the boards; what hangs is the middleware's teardown (a
#: demo's sim once spun in rcl's node destruction, node.destroy_node, for minutes: a busy
#: wait in Fast DDS 2.14's teardown, of the kind eProsima/Fast-DDS#6513 and
#: test/support.py's destroy_node describe).
STUCK_SHUTDOWN_S = 5.0


class StartupError(RuntimeError):
    """A managed node that could not bring itself up (``autostart``): the reason is logged."""


def run(factory: Callable[[], Node], args: list[str] | None = None,
        fatal: tuple[type[BaseException], ...] = ()) -> None:
    """Create the node, spin it until shutdown, then ``node.shutdown()`` and destroy it.

    ``fatal`` exceptions raised while creating the node (bad parameters, a missing
    calibration, a bus that cannot be opened) and :class:`StartupError` (a managed node's
    autostart transition failed) are logged in one line and exit with code 2, without a
    traceback.
    """
    try:
        rclpy.init(args=args)
    except _rclpy.RCLError as exc:
        # e.g. a malformed --ros-args: say so in one line, no traceback.
        print(f'invalid ROS arguments: {exc}', file=sys.stderr)
        raise SystemExit(2) from None
    except KeyboardInterrupt:
        # Ctrl-C before rclpy's handler was in (ted_array_driver/executables.py): a stop.
        rclpy.try_shutdown()
        return
    node = None
    try:
        node = factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        # rclpy's signal handler can shut the context down while the executor builds its
        # wait set (ros2/rclpy#1166): that is a shutdown, not an error.
        if rclpy.ok():
            raise
    except (*fatal, ParameterException, StartupError) as exc:
        # ParameterException: a --ros-args value of the wrong type or out of its range.
        rclpy.logging.get_logger('ted_array_driver').fatal(str(exc))
        raise SystemExit(2) from None
    finally:
        # Never cancelled: the interpreter's own teardown, after this, can be what hangs.
        faulthandler.dump_traceback_later(STUCK_SHUTDOWN_S, exit=True)
        if node is not None:
            shutdown = getattr(node, 'shutdown', None)
            if callable(shutdown):
                shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
