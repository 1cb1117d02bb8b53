"""What the command-line tools (``record``, ``calibrate``) share: exit codes and the parser.

Bad input is a :class:`~ted_array_driver.core.errors.UsageError` (exit code 2, one line);
argparse's own errors are one line too, pointing at ``--help``.
"""

from __future__ import annotations

import argparse
from typing import NoReturn

#: Exit codes: done; the output could not be written; bad input, nothing written;
#: interrupted (128 + SIGINT).
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class Parser(argparse.ArgumentParser):
    """An argument parser whose error is one line (exit code 2), not argparse's usage block."""

    def error(self, message: str) -> NoReturn:
        # One line, not argparse's usage block: the user can ask for --help.
        self.exit(EXIT_USAGE, f'{self.prog}: error: {message} (see {self.prog} --help)\n')


def one_line(text: str) -> str:
    """Return ``text`` with every run of whitespace (newlines too) as one space."""
    return ' '.join(str(text).split())
