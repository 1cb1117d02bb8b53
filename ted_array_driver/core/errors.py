"""The one exception tree of the TED array packages.

The core raises only on programmer or configuration errors and on malformed input at its
edges (CAN frames, files); faults at run time are data (status arrays, flags).
"""

from __future__ import annotations


class TedArrayError(Exception):
    """Base of every error raised by the TED array packages."""


class ProtocolError(TedArrayError):
    """A CAN frame that is not a valid frame of the board protocol (see config/ted_array.dbc)."""


class ConfigError(TedArrayError):
    """An invalid parameter, parameter file or parameter combination."""


class CalibrationError(TedArrayError):
    """A calibration that cannot be loaded, or data that cannot identify a model."""


class BagError(TedArrayError):
    """A bag that cannot be written or read: missing, not a bag, incomplete, corrupt.

    The message is one line meant for the user; the rosbags error, if any, is chained.
    """


class UsageError(TedArrayError):
    """Bad command-line input that is not a bag or calibration problem (options, paths, topics).

    The tools report it as one line and exit with code 2, having written nothing.
    """
