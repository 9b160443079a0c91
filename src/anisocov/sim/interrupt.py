"""Stopping a run on a signal: at a step boundary, or, when a step cannot end, inside it.

`Simulation.advance` runs its step loop inside `stop_on_signals()`. The first SIGINT (Ctrl-C) or
SIGTERM (what batch schedulers, `timeout` and containers send) only sets a flag, which the loop
reads between steps, so the state stays consistent and the run can be checkpointed and resumed.
A step that has not ended `STOP_GRACE_S` after that signal (a policy that never returns, a
step with more sub-steps than a run should have) is abandoned: `StepAbandoned` is raised in the
main thread wherever it is, and the loop keeps the state inside that step as its partial result
(docs/safety.md). A second signal interrupts at once (KeyboardInterrupt).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

STOP_GRACE_S = 5.0
"""After the first stop signal, the step in progress has this long [s] to reach its end."""


class StopFlag:
    requested = False
    signum: int | None = None
    in_step = False  # the loop is inside `step()` (set by `advance`)


class StepAbandoned(KeyboardInterrupt):
    """Raised in the main thread when the step in progress has not ended STOP_GRACE_S after a
    stop signal (a KeyboardInterrupt, so that a policy's `except Exception` cannot catch it)."""


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def stop_on_signals(grace: float = STOP_GRACE_S) -> Iterator[StopFlag]:
    """While active, the first SIGINT or SIGTERM sets a flag instead of raising or ending the
    process (main thread only), and arms a timer: if the loop is still inside a step `grace`
    seconds later, `StepAbandoned` is raised there. A second signal raises KeyboardInterrupt."""
    flag = StopFlag()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum: int, frame: object) -> None:
        if flag.requested:
            raise KeyboardInterrupt
        flag.requested = True
        flag.signum = signum
        signal.setitimer(signal.ITIMER_REAL, grace)

    def overdue(signum: int, frame: object) -> None:
        if flag.in_step:
            raise StepAbandoned

    previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    previous[signal.SIGALRM] = signal.signal(signal.SIGALRM, overdue)
    try:
        yield flag
    finally:
        if flag.requested:
            signal.setitimer(signal.ITIMER_REAL, 0)
        for s, h in previous.items():
            signal.signal(s, h)


__all__ = ["STOP_GRACE_S", "STOP_SIGNALS", "StepAbandoned", "StopFlag", "stop_on_signals"]
