"""The commands of many runs: `sweep` and `compare` (one shared path: the cluster options
checked alike, the account printed alike, the same exit statuses), `sweep-report`, and `bound`
(the coverage-time bound of a scenario, docs/bound.md).

Exit status of a sweep or compare: 0 every run ok, 1 a run failed or was not run (a lost
cluster), 2 bad input (nothing run), 130 / 143 stopped by SIGINT / SIGTERM (the same command
resumes).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .common import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TERMINATED,
    Terminated,
    UsageError,
)
from .figure_options import figure_options

if TYPE_CHECKING:
    from ..study.sweep import SweepOutcome


def _cluster_options(args: argparse.Namespace) -> dict[str, Any]:
    """--scheduler, --workers, --worker-timeout and --run-timeout, checked: the keyword
    arguments of `run_sweep` and `run_compare`."""
    from ..study.sweep import WORKER_TIMEOUT_S, check_run_timeout, check_workers

    check_workers(args.workers)
    if args.workers is not None and args.scheduler is not None:
        raise UsageError("--workers sizes the local cluster; it cannot go with --scheduler")
    timeout = WORKER_TIMEOUT_S if args.worker_timeout is None else args.worker_timeout
    if not 0 < timeout < math.inf:
        raise UsageError(f"--worker-timeout must be a positive number of seconds, got {timeout}")
    return {
        "scheduler": args.scheduler,
        "workers": args.workers,
        "worker_timeout": timeout,
        "run_timeout": check_run_timeout(args.run_timeout),
    }


def _study(
    kind: str,
    out: Path,
    start: Callable[[], tuple[SweepOutcome, list[str]]],
    after_stop: Callable[[SweepOutcome], list[str]],
) -> int:
    """Run a sweep or a compare (`start`: its outcome and the lines to print after its
    account) and print what it did: the account of the runs, the lines, and why runs were not
    run; after Ctrl-C or SIGTERM, the account and `after_stop`'s lines. The exit status."""
    from ..study.sweep import SweepInterrupted

    def account(done: SweepOutcome) -> None:
        print(
            f"{done.account()} ({done.executed} run now, {done.reused} found done in {out}); "
            f"{done.wall_time_s:.1f} s wall, {done.scheduler}"
        )

    try:
        done, lines = start()
    except SweepInterrupted as stop:
        account(stop.outcome)
        for line in after_stop(stop.outcome):
            print(line)
        term = stop.signum == 15 or isinstance(stop.__cause__, Terminated)  # 15: SIGTERM
        print(
            f"anisocov: {'terminated (SIGTERM)' if term else 'interrupted'}: "
            f"{stop.outcome.not_run} of {stop.outcome.total} runs not run; the same command "
            "resumes",
            file=sys.stderr,
        )
        return EXIT_TERMINATED if term else EXIT_INTERRUPTED
    account(done)
    for line in lines:
        print(line)
    if done.not_run:
        print(
            f"anisocov: error: {kind} stopped: {done.stopped}; {done.not_run} of {done.total} "
            "runs not run; the same command resumes",
            file=sys.stderr,
        )
    return EXIT_OK if done.failed == 0 and done.not_run == 0 else EXIT_FAILED


def _wrote(paths: list[Path]) -> list[str]:
    return [f"  wrote {p}" for p in paths]


def cmd_sweep(args: argparse.Namespace) -> int:
    from ..study.sweep import run_sweep

    cluster = _cluster_options(args)
    out = args.out if args.out is not None else Path("out") / f"sweep-{args.sweep_file.stem}"

    def start() -> tuple[SweepOutcome, list[str]]:
        done = run_sweep(
            args.sweep_file,
            out,
            keep_results=args.keep_results,
            retry_failed=args.retry_failed,
            progress=not args.quiet,
            overwrite=args.overwrite,
            trust_code=args.trust_code,
            **cluster,
        )
        return done, _wrote(done.written)

    return _study("sweep", out, start, lambda stopped: _wrote(stopped.written))


def _seeds_arg(text: str) -> int | list[int]:
    try:
        if "," not in text:
            return int(text)
        return [int(x) for x in text.split(",")]
    except ValueError:
        raise UsageError(
            f"--seeds: expected a number of seeds (20) or a list of seeds (0,3,7), got {text!r}"
        ) from None


def cmd_compare(args: argparse.Namespace) -> int:
    from ..study.compare import DEFAULT_POLICIES, run_compare

    cluster = _cluster_options(args)
    fmt, dpi = figure_options(args)
    seeds = _seeds_arg(args.seeds)
    policies = args.policies if args.policies is not None else ",".join(DEFAULT_POLICIES)
    out = args.out if args.out is not None else Path("out") / f"compare-{Path(args.scenario).stem}"

    def start() -> tuple[SweepOutcome, list[str]]:
        outcome = run_compare(
            args.scenario,
            policies,
            seeds,
            out,
            overrides=args.overrides,
            max_speed=args.max_speed,
            max_turn_rate=args.max_turn_rate,
            retry_failed=args.retry_failed,
            progress=not args.quiet,
            overwrite=args.overwrite,
            figures=not args.no_figures,
            trust_code=args.trust_code,
            full_duration=args.full_duration,
            memory=args.memory,
            figure_format=fmt,
            dpi=dpi,
            **cluster,
        )
        lim = outcome.limits
        limits = (
            f"limits for every policy: |u| <= {lim.max_speed:.6g} m/s ({lim.speed_source}), "
            f"|omega| <= {lim.max_turn_rate:.6g} rad/s ({lim.turn_source})"
        )
        return outcome.sweep, [limits, *_wrote(outcome.written)]

    return _study("compare", out, start, lambda stopped: [])


def cmd_sweep_report(args: argparse.Namespace) -> int:
    from ..study.sweep import sweep_report

    if not args.sweep_dir.is_dir():
        raise UsageError(f"no sweep directory at {args.sweep_dir}")
    for p in sweep_report(args.sweep_dir):
        print(f"wrote {p}")
    return EXIT_OK


def cmd_bound(args: argparse.Namespace) -> int:
    """The bound's ingredients and T_lb(f) of one scenario's set-up (docs/bound.md)."""
    from ..config.loading import load_scenario
    from ..policies import resolve
    from ..study.bound import bound_table
    from ..study.run_checks import require_trust, setup_error
    from ..world.setup import build_setup

    if args.dual_boxes < 1:
        from ..config.sections import ScenarioError

        raise ScenarioError(f"--dual-boxes must be an integer >= 1, got {args.dual_boxes}")
    scn = load_scenario(args.scenario, args.overrides)
    require_trust(scn, args.trust_code)
    try:
        setup = build_setup(scn, args.seed, sensor=resolve(scn, args.trust_code).sensor)
    except (ValueError, ArithmeticError, MemoryError) as err:
        raise setup_error(err) from None
    lines = bound_table(setup, args.scenario, dual=args.dual, dual_boxes=args.dual_boxes)
    print("\n".join(lines))
    return EXIT_OK


__all__ = ["cmd_bound", "cmd_compare", "cmd_sweep", "cmd_sweep_report"]
