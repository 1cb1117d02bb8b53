"""Write a file so that a reader sees the old file or the whole new one, never a half of it.

One helper for every file the packages replace (calibration files, report and experiment
figures and tables). It lives in the core, the lowest layer, because the core itself writes
calibration files and may import nothing above it; it needs only the standard library.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

#: Permissions of a written file (a temporary file is created 0600).
FILE_MODE = 0o644


def atomic_write(path: str | os.PathLike[str], write: Callable[[Path], object]) -> None:
    """Have ``write`` fill a temporary file beside ``path``, then rename it to ``path``.

    ``write`` gets the temporary file's path (so that writers that want a file name, such as
    matplotlib's ``savefig``, work alike). The data and the rename are flushed to disk
    (fsync) where the system supports it. On any error the temporary file is removed,
    ``path`` is left as it was and the error propagates (``OSError`` for a directory that
    does not exist or cannot be written).
    """
    path = Path(path)
    directory = path.parent
    handle, name = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=directory)
    os.close(handle)
    temporary = Path(name)
    try:
        write(temporary)
        with open(temporary, 'rb+') as stream:
            os.fsync(stream.fileno())
        os.chmod(temporary, FILE_MODE)
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise
    with contextlib.suppress(OSError):   # make the rename itself durable, where supported
        descriptor = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically: :func:`atomic_write`."""
    atomic_write(path, lambda temporary: temporary.write_text(text, encoding='utf-8'))
