"""Files written atomically, and the text of summary.json: what `anisocov run` needs to write
its summary without importing xarray (the dataset itself is `result.py`'s)."""

from __future__ import annotations

import json
import math
import os
import tempfile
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


def default_mode() -> int:
    """0o666 minus the process umask: the permissions an ordinary open() would give."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def write_text_atomic(path: Path, text: str) -> None:
    """Write text to path via a temporary file and an atomic rename."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, default_mode())  # mkstemp creates files readable by the owner only
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
