"""The output directory of a run or a study: its lock, the checks before anything is written
into it, the clean-up of what an earlier run left, and the rescue of a result it cannot take.

- **The lock.** One anisocov process writes into an `--out` at a time: `anisocov run` (and
  `anisocov.run(out=...)`) holds it on its output directory and on a `--resume` directory,
  `anisocov sweep` and `anisocov compare` on theirs (`study.sweep.hold_out`); a second process
  into the same directory is refused with one line instead of interleaving its files with the
  first one's. The lock is an `flock` on `DIR/.anisocov.lock`, so it goes when its process
  ends, however it ends; on a platform or file system without `flock` the process warns and
  goes on unlocked.
- **The checks** (`check_outdir`, `check_free_space`): a directory that is a file, in use, not
  empty (without overwrite) or without the space the run may write is refused before the run.
- **The clean-up** (`remove_leftovers`, `remove_stale`): the temporary files of interrupted
  writes, and the outputs of an earlier run that this one did not write again.
- **The rescue** (`write_or_rescue`): when writing into the directory fails (a full disk, a
  directory gone), the files go to a new directory under the system's temporary directory (or
  the current one) instead of being lost.

Every refusal is an `OutdirError` (one line; exit status 2 on the command line). The file names
a run writes are given by the caller (`study.runner.run_files`): this module knows directories,
not runs.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
from collections.abc import Callable, Collection, Sequence
from pathlib import Path
from typing import NamedTuple

from .atomic import PROBE

log = logging.getLogger("anisocov")

LOCK_NAME = ".anisocov.lock"
"""Lock file of the run that writes into a directory (flock; removed when the run ends)."""

IN_USE = "--out {out} is in use by another anisocov run; wait for it to end or choose another"
"""The refusal of a directory another process holds (`.format(out=...)`)."""


class OutdirError(Exception):
    """An output directory that cannot be used: not writable, in use by another process, not
    empty, too small (one line; exit status 2 on the command line)."""


# ---------------------------------------------------------------------------------- the lock


def in_use(out: Path) -> bool:
    """Whether another process holds the lock of `out` (see `lock_outdir`)."""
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


def lock_outdir(out: Path, stack: contextlib.ExitStack) -> None:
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
        raise OutdirError(IN_USE.format(out=out)) from None
    except (ImportError, OSError) as err:  # no flock here (platform, file system)
        log.warning("cannot lock %s (%s): another run could write into it too", out, err)

    def release() -> None:
        with contextlib.suppress(OSError):
            (out / LOCK_NAME).unlink()  # while still locked, then let go
        os.close(fd)

    stack.callback(release)


# -------------------------------------------------------------------------------- the checks


def check_outdir(out: Path, overwrite: bool, locked: bool = False) -> None:
    """Refuse (OutdirError) an output directory that is a file, in use, or not empty (unless
    overwrite). locked: this process holds its lock. The lock and probe files of a run
    (`.anisocov*`) are not results."""
    if out.exists() and not out.is_dir():
        raise OutdirError(f"--out {out} exists and is not a directory")
    if not locked and in_use(out):
        raise OutdirError(IN_USE.format(out=out))
    try:
        non_empty = out.is_dir() and any(not p.name.startswith(".anisocov") for p in out.iterdir())
    except OSError as err:
        raise OutdirError(f"--out {out} cannot be read: {err.strerror or err}") from None
    if non_empty and not overwrite:
        raise OutdirError(
            f"--out {out} is not empty; choose a new directory or pass --overwrite "
            "(files not written by anisocov are never removed)"
        )


def check_free_space(out: Path, need: int) -> None:
    """Refuse (OutdirError) an `out` with fewer than `need` bytes free."""
    free = shutil.disk_usage(out).free
    if free < need:
        raise OutdirError(
            f"--out {out} has {free / 1e6:.1f} MB free; this run may write up to "
            f"{need / 1e6:.1f} MB: free space or choose another directory"
        )


# ------------------------------------------------------------------------------ the clean-up


def remove_leftovers(out: Path, names: Collection[str]) -> None:
    """Delete the temporary files (`.NAME.*.tmp`) that interrupted writes of the files `names`
    (and of the write probe) left in `out`."""
    prefixes = tuple(f".{name}." for name in [*names, f"{PROBE}.nc", f"{PROBE}.json"])
    for p in out.glob(".*.tmp"):
        if p.name.startswith(prefixes):
            p.unlink(missing_ok=True)


def remove_stale(out: Path, written: Sequence[Path], names: Collection[str]) -> None:
    """Delete the files `names` in `out` that this run did not write (an earlier run's)."""
    keep = {p.name for p in written if p.parent == out}
    for name in names:
        if name not in keep:
            (out / name).unlink(missing_ok=True)


# ------------------------------------------------------------------------------- the rescue


class Rescued(NamedTuple):
    """Files that could not be written into their directory: why (`reason`, with the free
    space there when known), and the directory they went to instead (None: none could take
    them, they are lost). A NamedTuple: `dataclasses` would cost `anisocov --help` 10 ms."""

    reason: str
    where: Path | None


def write_or_rescue(out: Path, write: Callable[[Path], list[Path]]) -> list[Path] | Rescued:
    """`write(out)`, the paths it wrote; when it fails, `write` into a new directory
    `anisocov-rescue-*` under the system's temporary directory, else under the current one,
    and say where (`Rescued`)."""
    import tempfile

    try:
        return write(out)
    except Exception as err:
        reason = f"{type(err).__name__}: {getattr(err, 'strerror', None) or err}"
        with contextlib.suppress(OSError):  # HDF5 reports a full disk as EACCES
            reason += f"; {shutil.disk_usage(out).free / 1e6:.1f} MB free there"
    for parent in (None, "."):
        try:
            rescue = Path(tempfile.mkdtemp(prefix="anisocov-rescue-", dir=parent))
            write(rescue)
        except Exception:
            continue
        return Rescued(reason, rescue)
    return Rescued(reason, None)


__all__ = [
    "IN_USE",
    "LOCK_NAME",
    "OutdirError",
    "Rescued",
    "check_free_space",
    "check_outdir",
    "in_use",
    "lock_outdir",
    "remove_leftovers",
    "remove_stale",
    "write_or_rescue",
]
