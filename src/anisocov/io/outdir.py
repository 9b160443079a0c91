"""The lock of an output directory: one anisocov process writes into an `--out` at a time.

`anisocov run` holds it on its `--out` (and on a `--resume` directory), `anisocov sweep` and
`anisocov compare` on theirs (`sweep.hold_out`): a second process into the same directory is
refused with one line instead of interleaving its files with the first one's. The lock is an
`flock` on `DIR/.anisocov.lock`, so it goes when its process ends, however it ends; on a
platform or file system without `flock` the process warns and goes on unlocked. Moved here from
cli.py unchanged (but for the exception it raises), so that the library's sweeps lock too.
"""

from __future__ import annotations

import contextlib
import logging
import os
from pathlib import Path

log = logging.getLogger("anisocov")

LOCK_NAME = ".anisocov.lock"
"""Lock file of the run that writes into a directory (flock; removed when the run ends)."""

_IN_USE = "--out {out} is in use by another anisocov run; wait for it to end or choose another"


class OutdirError(Exception):
    """An output directory that cannot be used: not writable, or in use by another process
    (one line; exit status 2 on the command line)."""


def _in_use(out: Path) -> bool:
    """Whether another process holds the lock of `out` (see `_lock_outdir`)."""
    try:
        import fcntl

        fd = os.open(out / LOCK_NAME, os.O_RDONLY)
    except (ImportError, OSError):
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:  # a file system without locks
        return False
    finally:
        os.close(fd)  # also releases a lock taken here
    return False


def _lock_outdir(out: Path, stack: contextlib.ExitStack) -> None:
    """Create `out` and hold an exclusive lock on it until `stack` closes; a second run into the
    same directory is refused (OutdirError) instead of replacing the first one's files. A
    directory made here and left empty (a refused run) is removed again."""
    if not out.exists():

        def remove_if_empty() -> None:
            with contextlib.suppress(OSError):
                out.rmdir()

        stack.callback(remove_if_empty)
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd = os.open(out / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as err:
        raise OutdirError(f"--out {out} is not writable: {err.strerror or err}") from None
    try:
        import fcntl

        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise OutdirError(_IN_USE.format(out=out)) from None
    except (ImportError, OSError) as err:  # no flock here (platform, file system)
        log.warning("cannot lock %s (%s): another run could write into it too", out, err)

    def release() -> None:
        with contextlib.suppress(OSError):
            (out / LOCK_NAME).unlink()  # while still locked, then let go
        os.close(fd)

    stack.callback(release)


__all__ = ["LOCK_NAME", "OutdirError"]
