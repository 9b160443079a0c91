"""Files written atomically (`write_atomic`, the package's one file writer: temporary file,
fsync, rename, fsync of the directory, the mode of an ordinary file), and the text of
summary.json: what `anisocov run` needs to write its summary without importing xarray (the
dataset itself is `result.py`'s)."""

from __future__ import annotations

import json
import math
import os
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

PROBE = ".anisocov-probe"
"""Name (with .nc and .json) of the files `result.probe_problem` writes and removes again."""

SUMMARY_DIGITS = 12
"""Significant digits of the floats in summary.json: enough for every quantity it reports
(times are multiples of dt, fractions counts over at most 4e8 cells), few enough that float
noise does not show (a time of 1817 steps of 0.05 s is written 90.85, not 90.85000000000001)."""


def tidy_numbers(value: Any) -> Any:
    """A JSON-able value with every float rounded to SUMMARY_DIGITS significant digits
    (ints, strings, booleans and None as they are; dicts and lists walked)."""
    if isinstance(value, float):
        return float(f"{value:.{SUMMARY_DIGITS}g}") if math.isfinite(value) else value
    if isinstance(value, dict):
        return {k: tidy_numbers(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [tidy_numbers(v) for v in value]
    return value


def summary_text(summary: dict[str, Any]) -> str:
    """summary.json's text: the summary with its numbers rounded to what they mean
    (`tidy_numbers`; the in-memory `RunResult.summary` keeps every bit)."""
    return json.dumps(tidy_numbers(summary), indent=2) + "\n"


_MODE_LOCK = threading.Lock()
_MODE: list[int] = []  # the file mode, once read (a list: filled once, no `global` statement)


def _umask() -> int:
    """The process umask, read without changing it where the OS says it (Linux >= 4.7:
    /proc/self/status, "Umask:"); elsewhere by os.umask, which can only read it by setting
    it, so it is set back at once (the caller holds `_MODE_LOCK` and does this once)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def default_mode() -> int:
    """0o666 minus the process umask: the permissions an ordinary open() would give.

    Read once per process, under a lock, and kept: os.umask is process-wide, so toggling it on
    every write (as earlier versions did) could let another thread create a file with the
    wrong mode. A umask changed after the first atomic write is not seen."""
    with _MODE_LOCK:
        if not _MODE:
            _MODE.append(0o666 & ~_umask())
        return _MODE[0]


def _fsync_path(path: str | Path, directory: bool = False) -> None:
    """fsync a file (or a directory: its entries, so a rename survives a crash) by name.
    Directories cannot be opened on Windows; there the rename is not made durable."""
    if directory and not hasattr(os, "O_DIRECTORY"):
        return
    flags = (os.O_RDONLY | os.O_DIRECTORY) if directory else os.O_RDWR
    fd = os.open(path, flags)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomic(path: str | os.PathLike[str], data: str | bytes | Callable[[str], object]) -> Path:
    """Write `path` atomically: a reader (or a crash) sees the old file or the whole new one,
    never a part. The one file writer of the package (docs/architecture.md, io).

    data: the text (UTF-8) or bytes to write, or a callback `write(tmp)` that writes the
    content to the file name it is given (xarray's to_netcdf, pandas' to_parquet, ...).

    Steps: a temporary file beside `path` (same directory, so the rename stays on one file
    system), the content, fsync of the file, mode `default_mode()` (what an ordinary open()
    gives: mkstemp makes it owner-only), rename over `path`, fsync of the directory. On any
    failure the temporary file is removed and `path` is left as it was. Returns `path`."""
    out = Path(path)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp")
    try:
        if callable(data):
            os.close(fd)
            data(tmp)
            _fsync_path(tmp)
        else:
            with os.fdopen(fd, "wb") as f:
                f.write(data.encode("utf-8") if isinstance(data, str) else data)
                f.flush()
                os.fsync(f.fileno())
        os.chmod(tmp, default_mode())
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_path(out.parent, directory=True)
    return out


def write_text_atomic(path: Path, text: str) -> None:
    """`write_atomic(path, text)`: the name earlier versions and other branches call."""
    write_atomic(path, text)
