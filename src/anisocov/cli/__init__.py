"""The `anisocov` command line: parsing and printing only. Each command turns its arguments
into calls of the layers below (the run service `study.runner` for `run`, the studies for
`sweep`, `compare` and `bound`) and their answers into lines and exit statuses.

    parser.py   the arguments: one function per command, `build_parser()`
    run.py      run
    files.py    validate, show, plot, view, figure
    studies.py  sweep, compare (one shared path), sweep-report, bound
    export.py   export (its sub-parser too)
    completion.py  completion (shtab's scripts)
    comments.py the comments of a scenario file kept in `show`'s resolved TOML
    common.py   exit statuses, UsageError, Terminated

Exit status: 0 success, 2 bad input (scenario, arguments, output directory; nothing written),
1 a run that failed after it started, 130 / 143 a run stopped by SIGINT / SIGTERM (partial
result and checkpoint written).

Layer: the top of the package (below only `anisocov/__init__`'s public names). It may import
every layer. The commands import what they need when they run, so that `--help`, `validate`
and `show` answer at once (tests/test_cli_fast.py).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
from collections.abc import Callable, Iterator, Sequence

from ..io.outdir import OutdirError
from . import completion, distributed, export, files, run, studies
from .common import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    EXIT_TERMINATED,
    Terminated,
    UsageError,
    command_line,
)
from .parser import build_parser


def _run(args: argparse.Namespace) -> int:
    """`anisocov run`, or with --distributed the agents as processes (cli/distributed.py)."""
    if args.distributed:
        return distributed.cmd_run_distributed(args)
    return run.cmd_run(args)


COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "run": _run,
    "validate": files.cmd_validate,
    "show": files.cmd_show,
    "plot": files.cmd_plot,
    "figure": files.cmd_figure,
    "sweep": studies.cmd_sweep,
    "sweep-report": studies.cmd_sweep_report,
    "compare": studies.cmd_compare,
    "view": files.cmd_view,
    "bound": studies.cmd_bound,
    "export": export.cmd_export,
    "completion": completion.cmd_completion,
    "world": distributed.cmd_world,
    "agent": distributed.cmd_agent,
}

INPUT_ERRORS = (
    ("anisocov.config.sections", "ScenarioError"),  # and SweepError, CompareError, ...
    ("anisocov.study.run_checks", "RunRefused"),
)
"""Errors of bad input beyond UsageError and OutdirError: (module, class), one line and exit
status 2."""


@contextlib.contextmanager
def _sigterm_like_ctrl_c() -> Iterator[None]:
    """While active, SIGTERM raises Terminated (a KeyboardInterrupt) in the main thread, so
    batch schedulers and containers stop anisocov as Ctrl-C would (a run's step loop stops at
    a step boundary instead, see Simulation.run)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        raise Terminated

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _is_input_error(err: Exception) -> bool:
    """Is err one of INPUT_ERRORS? Without importing their modules: where one was never
    loaded, nothing could raise its error."""
    if isinstance(err, UsageError | OutdirError):
        return True
    for module, name in INPUT_ERRORS:
        loaded = sys.modules.get(module)
        if loaded is not None and isinstance(err, getattr(loaded, name)):
            return True
    return False


def _log_level(args: argparse.Namespace) -> None:
    """The library's log: INFO and above with -v, else warnings and above (also with -q:
    a warning, such as a saved model's code about to run, is never silenced)."""
    verbose = getattr(args, "verbose", False)
    logging.getLogger("anisocov").setLevel(logging.INFO if verbose else logging.WARNING)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `anisocov` console script."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(message)s")
    try:
        with _sigterm_like_ctrl_c():
            args = build_parser().parse_args(argv)
            args.command_line = command_line(argv)  # result.nc's `history`
            _log_level(args)
            return COMMANDS[args.command](args)
    except Exception as err:
        if not _is_input_error(err):
            raise
        one_line = " ".join(str(err).splitlines())
        print(f"anisocov: error: {one_line}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Terminated:
        print("anisocov: terminated (SIGTERM)", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        print("anisocov: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def console() -> None:
    """The `anisocov` console script: `main()`, then a prompt exit.

    Python's own shutdown takes the modules a run imports (numba's compiled kernels, xarray,
    pandas, scipy, matplotlib) apart one by one, 0.3-0.9 s on the project's machine after
    everything is written. When `main()` has returned and no other (non-daemon) thread is
    alive, the exit handlers registered with `atexit` run as they would, the standard streams
    are flushed, and the process ends with `os._exit` instead, with the same exit status. Any
    other case (a thread still running, an exception) exits the ordinary way. `main()` itself,
    as called from Python, is unaffected."""
    import atexit
    import threading

    code = main()
    if any(t.is_alive() and not t.daemon for t in threading.enumerate()
           if t is not threading.main_thread()):  # fmt: skip
        sys.exit(code)
    atexit._run_exitfuncs()  # what the interpreter would run at exit, in its order
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: the ordinary exit would report it
            sys.exit(code)
    os._exit(code)


__all__ = ["COMMANDS", "console", "main"]
