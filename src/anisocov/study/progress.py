"""Progress bars that suit where they are written: tqdm's bar on a terminal, and on anything
else (a log file, a CI job, a pipe) one plain line every `PLAIN_STEP` percent, so a log holds
a readable line per step instead of hundreds of carriage-return updates (issue 28).

`progress_bar(total, desc, unit, ...)` is what the run and sweep bars are made with; both kinds
answer the part of tqdm's interface they use: `n`, `update(k)`, `set_postfix(...)`,
`set_postfix_str(s)`, `close()`.
"""

from __future__ import annotations

import sys
from typing import IO, Any

PLAIN_STEP = 5
"""Percent of the total between two plain progress lines (when not on a terminal)."""


class PlainProgress:
    """A tqdm stand-in that writes `desc: P% (n/total unit), postfix` as a whole line each
    time the done fraction crosses a multiple of `step` percent (0 %, 5 %, ... 100 %: at most
    100 / step + 1 lines), and once more at `close()` if the last state was not written. No
    carriage returns, no terminal codes."""

    def __init__(
        self,
        total: float,
        desc: str,
        unit: str,
        file: IO[str],
        initial: float = 0,
        step: int = PLAIN_STEP,
    ) -> None:
        self.total, self.desc, self.unit, self.file, self.step = total, desc, unit, file, step
        self.n = initial
        self.postfix = ""
        self._written = -1  # the last multiple of step written (percent)
        self._closed = self._due = False
        self._last_line_n: float | None = None
        self._maybe_write()

    def _percent(self) -> float:
        return 100.0 * self.n / self.total if self.total else 100.0

    def _line(self) -> None:
        tail = f", {self.postfix}" if self.postfix else ""
        self.file.write(
            f"{self.desc}: {self._percent():3.0f}% ({self.n:g}/{self.total:g} {self.unit}){tail}\n"
        )
        self.file.flush()
        self._last_line_n = self.n

    def _maybe_write(self) -> None:
        """Mark a line due when the fraction has crossed the next multiple of step; it is
        written by the next call (so that a postfix set right after `update` is in it)."""
        level = int(self._percent() // self.step) * self.step
        if level > self._written:
            self._written = level
            self._due = True

    def _write_due(self) -> None:
        if self._due:
            self._due = False
            self._line()

    def update(self, k: float = 1) -> None:
        self._write_due()
        self.n += k
        self._maybe_write()

    def set_postfix(self, ordered_dict: Any = None, refresh: bool = True, **kwargs: Any) -> None:
        items = dict(ordered_dict or {}, **kwargs)
        self.postfix = ", ".join(f"{k}={v}" for k, v in items.items())
        self._write_due()

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        self.postfix = s
        self._write_due()

    def close(self) -> None:
        if not self._closed and (self._due or self._last_line_n != self.n):
            self._due = False
            self._line()
        self._closed = True


def is_terminal(stream: IO[str]) -> bool:
    """Is `stream` an interactive terminal (where tqdm's redrawn bar belongs)?"""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # a closed or file-like stream without isatty
        return False


def progress_bar(
    total: float,
    desc: str,
    unit: str,
    file: IO[str] | None = None,
    initial: float = 0,
    **tqdm_options: Any,
) -> Any:
    """A progress bar over `total` `unit`s on `file` (default: stderr): tqdm (with
    `tqdm_options`) on a terminal, else `PlainProgress` (a line every PLAIN_STEP percent)."""
    stream = sys.stderr if file is None else file
    if not is_terminal(stream):
        return PlainProgress(total, desc, unit, stream, initial=initial)
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=stream, initial=initial, **tqdm_options)


__all__ = ["PLAIN_STEP", "PlainProgress", "is_terminal", "progress_bar"]
