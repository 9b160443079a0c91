"""Reading the files a user names (scenario, GeoJSON, priority maps): regular files only, sized
before they are read (issue 24).

A path that names a FIFO, a device (`/dev/zero`, `/dev/urandom`), a socket or a directory is
refused before anything is read from it: opening a FIFO would block until a writer comes, and a
device never ends. The check runs on the opened descriptor (opened without blocking), so a path
that changes between the check and the read cannot slip through. A regular file is read up to a
byte limit and no further.

Errors are `InputError` (a `ValueError`) whose message starts with what the caller says the
file is (``"scenario file 'x.toml'"``, ``"domain.geojson 'site.json'"``) and says what is
wrong; the callers turn them into their own one-line errors.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

_NONBLOCK = getattr(os, "O_NONBLOCK", 0)  # opening a FIFO without it waits for a writer
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)


class InputError(ValueError):
    """A file that cannot be read as an input; the message names it and what is allowed."""


def _kind(mode: int) -> str:
    """What a non-regular file is, in words."""
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


@contextmanager
def open_regular(path: str | Path, what: str) -> Iterator[tuple[BinaryIO, int]]:
    """(binary file, size in bytes) of a regular file, opened for reading; InputError for a
    missing, unreadable or non-regular path (FIFO, device, socket, directory), which is never
    read from."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputError(f"{what} does not exist") from None
    except OSError as err:
        raise InputError(f"{what} cannot be read: {err.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{what} is {_kind(st.st_mode)}, not a regular file; give a regular file")
    try:
        fd = os.open(path, os.O_RDONLY | _NONBLOCK | _CLOEXEC)
    except FileNotFoundError:
        raise InputError(f"{what} does not exist") from None
    except OSError as err:
        raise InputError(f"{what} cannot be read: {err.strerror}") from None
    try:
        st = os.fstat(fd)  # what was opened, not what the path named a moment ago
        if not stat.S_ISREG(st.st_mode):
            raise InputError(
                f"{what} is {_kind(st.st_mode)}, not a regular file; give a regular file"
            )
        f = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with f:
        yield f, int(st.st_size)


def too_large(what: str, size: int | str, limit: int, key: str, unit: str = "bytes") -> InputError:
    """The refusal of an input over a limit of `[limits]` (size: a count, or words such as
    "more than 10")."""
    shown = f"{size:,}" if isinstance(size, int) else size
    return InputError(
        f"{what} has {shown} {unit}; allowed: at most {key} = {limit:,} (a smaller input, or "
        f"raise {key})"
    )


def read_bounded(path: str | Path, max_bytes: int, what: str, key: str) -> bytes:
    """The bytes of a regular file of at most `max_bytes` (`key` names the limit in messages);
    never more than max_bytes + 1 bytes are read, even from a file that grows meanwhile."""
    with open_regular(path, what) as (f, size):
        if size > max_bytes:
            raise too_large(what, size, max_bytes, key)
        try:
            raw = f.read(max_bytes + 1)
        except OSError as err:
            raise InputError(f"{what} cannot be read: {err.strerror}") from None
    if len(raw) > max_bytes:
        raise too_large(what, f"more than {max_bytes:,}", max_bytes, key)
    return raw


__all__ = ["InputError", "open_regular", "read_bounded", "too_large"]
