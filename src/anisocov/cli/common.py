"""What every command of the `anisocov` command line shares: its exit statuses, the error of
bad command-line input and the stop by SIGTERM."""

from __future__ import annotations

import shlex
import sys
from collections.abc import Sequence

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
"""0 success, 1 a run (or study) that failed after it started, 2 bad input (nothing written)."""

EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143
"""A command stopped by SIGINT (Ctrl-C) / SIGTERM: 128 + the signal's number."""


class UsageError(Exception):
    """Bad command-line input: reported as one message with exit status 2."""


class Terminated(KeyboardInterrupt):
    """SIGTERM outside a run's step loop: unwinds like Ctrl-C, exit status 143."""


def command_line(argv: Sequence[str] | None) -> str:
    """The command as a shell would take it again: "anisocov" and its arguments, quoted
    (`argv`, or the process's own when None), for result.nc's `history`."""
    return shlex.join(["anisocov", *(sys.argv[1:] if argv is None else argv)])


__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_TERMINATED",
    "Terminated",
    "UsageError",
    "command_line",
]
