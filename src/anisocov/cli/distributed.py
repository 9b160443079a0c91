"""`anisocov world`, `anisocov agent` and `anisocov run --distributed`: the agents as
processes over Zenoh (docs/distributed.md). The work is `distributed.launch`'s and
`distributed.transport`'s, imported when a command runs; this module adds the sub-parsers,
checks the arguments, and prints.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import uuid
from collections.abc import Callable
from typing import Any

from .common import EXIT_FAILED, EXIT_OK, UsageError


def _add_network_args(p: argparse.ArgumentParser, world: bool) -> None:
    p.add_argument(
        "--endpoint",
        default=None if world else "tcp/127.0.0.1:7447",
        metavar="tcp/HOST:PORT",
        help="the world's Zenoh endpoint: it listens there"
        + (" (default: tcp/127.0.0.1 on a port the OS picks, printed)" if world else ", the "
           "agent connects to it (default: tcp/127.0.0.1:7447)"),
    )  # fmt: skip
    p.add_argument(
        "--run-id",
        default=None if world else "run",
        help="the run's name in the key expressions anisocov/<run-id>/... "
        + ("(default: a new random one, printed)" if world else "(default: run)"),
    )


def _add_world_mode_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--async",
        dest="asynchronous",
        action="store_true",
        help="asynchronous: the world steps at --rate x real time on each agent's latest "
        "command and never waits (default: lock-step, the same numbers as `anisocov run`)",
    )
    p.add_argument(
        "--rate",
        type=float,
        default=1.0,
        help="with --async: simulated seconds per wall second (default 1.0)",
    )
    p.add_argument(
        "--agent-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="lock-step: freeze a robot whose agent has not answered within this (default 5)",
    )


def add_run_distributed_args(run: argparse.ArgumentParser) -> None:
    """--distributed and its options, on `anisocov run`."""
    run.add_argument(
        "--distributed",
        action="store_true",
        help="run every agent as its own process over Zenoh on this machine "
        "(docs/distributed.md; needs `pip install 'anisocov[distributed]'`)",
    )
    _add_world_mode_args(run)


def add_distributed(
    sub: Any,
    add_scenario_args: Callable[[argparse.ArgumentParser], None],
    add_trust_arg: Callable[[argparse.ArgumentParser], None],
) -> None:
    """The `world` and `agent` sub-parsers (sub: what `add_subparsers` returned; the parser's
    own helpers for the scenario and --trust-code arguments, as `anisocov run` has them)."""
    w = sub.add_parser(
        "world",
        help="run the physical world of a distributed run; agents connect to it",
        description="The world of a distributed run (docs/distributed.md): integrates the "
        "robots, senses for them, keeps the record and writes result.nc and summary.json as "
        "`anisocov run` does; its agents are `anisocov agent` processes.",
    )
    add_scenario_args(w)
    w.add_argument("--seed", type=int, default=None, help="random seed (default: scenario's)")
    w.add_argument("--out", default=None, help="output directory (as `anisocov run`)")
    w.add_argument("--overwrite", action="store_true", help="as `anisocov run`")
    w.add_argument("--no-figures", action="store_true", help="write data files only")
    _add_network_args(w, world=True)
    _add_world_mode_args(w)
    add_trust_arg(w)
    a = sub.add_parser(
        "agent",
        help="run one agent of a distributed run (connects to `anisocov world`)",
        description="One agent of a distributed run (docs/distributed.md): its policy, its "
        "coverage memory, its messages. It stops when the world ends or is gone.",
    )
    a.add_argument("--id", type=int, required=True, help="the agent's index, 0..N-1")
    _add_network_args(a, world=False)
    a.add_argument(
        "--world-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="stop when the world has sent nothing for this long (default 10)",
    )
    add_trust_arg(a)


def _world_options(args: argparse.Namespace, endpoint: str, run_id: str) -> Any:
    from ..distributed import launch, transport

    if args.rate <= 0 or args.rate != args.rate:
        raise UsageError(f"--rate must be a positive number, got {args.rate}")
    if args.rate != 1.0 and not args.asynchronous:
        raise UsageError("--rate needs --async (lock-step runs as fast as the agents answer)")
    timeout = transport.AGENT_TIMEOUT_S if args.agent_timeout is None else args.agent_timeout
    if not timeout > 0:
        raise UsageError(f"--agent-timeout must be positive, got {args.agent_timeout}")
    try:
        transport.check_endpoint(endpoint)
        transport.check_run_id(run_id)
    except ValueError as err:
        raise UsageError(str(err)) from None
    return launch.WorldOptions(
        endpoint, run_id, lockstep=not args.asynchronous, rate=args.rate, agent_timeout=timeout
    )


def _prepare(args: argparse.Namespace, stack: contextlib.ExitStack) -> Any:
    from ..study import runner
    from .figure_options import figure_options

    fmt, dpi = figure_options(args) if hasattr(args, "dpi") else ("png", 150.0)
    options = runner.RunOptions(no_figures=args.no_figures, figure_format=fmt, dpi=dpi)
    return runner.prepare_run(
        args.scenario, args.out, seed=args.seed, overrides=args.overrides,
        overwrite=args.overwrite, trust_code=args.trust_code, options=options, stack=stack,
        command=args.command_line,
    )  # fmt: skip


def _finish(args: argparse.Namespace, outcome: Any, report: Any, problems: list[str]) -> int:
    from .run import report_outcome

    for line in problems:
        print(f"anisocov: {line}", file=sys.stderr)
    for step, i, why in report.frozen:
        print(f"anisocov: robot {i} frozen at step {step}: {why}", file=sys.stderr)
    code = report_outcome(outcome, getattr(args, "verbose", False))
    if code == EXIT_OK and not args.quiet and report.steps and report.loop_s > 0:
        n = max(1, len(report.agent_bytes))
        t = report.steps * outcome.sim.dt
        print(
            f"  distributed: {report.steps / report.loop_s:.1f} steps/s; per agent-second "
            f"{sum(report.agent_bytes) / n / t / 1000:.1f} kB sent by an agent, "
            f"{report.world_bytes / n / t / 1000:.1f} kB by the world to it"
        )
    return code


def cmd_world(args: argparse.Namespace) -> int:
    from ..distributed import launch, transport

    endpoint = args.endpoint or transport.free_endpoint()
    run_id = args.run_id or uuid.uuid4().hex[:12]
    options = _world_options(args, endpoint, run_id)
    with contextlib.ExitStack() as stack:
        run = _prepare(args, stack)

        def listening() -> None:
            print(f"anisocov: world of {run.sim.n} agents listening on {endpoint}, run id "
                  f"{run_id}", file=sys.stderr)  # fmt: skip

        try:
            outcome, report = launch.serve_world(run, options, None, listening)
        except transport.TransportError as err:
            print(f"anisocov: error: {err}", file=sys.stderr)
            return EXIT_FAILED
        return _finish(args, outcome, report, [])


def cmd_run_distributed(args: argparse.Namespace) -> int:
    """`anisocov run --distributed`: the world here, N agent processes beside it."""
    from ..distributed import launch, transport

    if args.resume is not None or args.checkpoint_every is not None:
        raise UsageError("--distributed cannot be used with --resume or --checkpoint-every")
    if args.animate or args.view:
        raise UsageError("--distributed writes result.nc, summary.json and the figures only "
                         "(no --animate, --view)")  # fmt: skip
    endpoint = transport.free_endpoint()
    run_id = uuid.uuid4().hex[:12]
    options = _world_options(args, endpoint, run_id)
    extra = ("--trust-code",) if args.trust_code else ()
    with contextlib.ExitStack() as stack:
        run = _prepare(args, stack)
        agents: list[Any] = []

        def listening() -> None:
            agents.append(launch.start_agents(run.sim.n, endpoint, run_id, extra))

        try:
            outcome, report = launch.serve_world(run, options, None, listening)
        except transport.TransportError as err:
            print(f"anisocov: error: {err}", file=sys.stderr)
            return EXIT_FAILED
        finally:
            problems = launch.stop_agents(agents[0]) if agents else []
        return _finish(args, outcome, report, problems)


def cmd_agent(args: argparse.Namespace) -> int:
    from ..distributed import transport

    timeout = transport.WORLD_TIMEOUT_S if args.world_timeout is None else args.world_timeout
    if not timeout > 0:
        raise UsageError(f"--world-timeout must be positive, got {args.world_timeout}")
    if args.id < 0:
        raise UsageError(f"--id must be an agent index 0..N-1, got {args.id}")
    try:
        transport.check_endpoint(args.endpoint)
        transport.check_run_id(args.run_id)
    except ValueError as err:
        raise UsageError(str(err)) from None
    try:
        transport.run_agent(
            args.endpoint, args.run_id, args.id, timeout, trust_code=args.trust_code
        )
    except (transport.TransportError, transport.WorldGone) as err:
        print(f"anisocov: agent {args.id}: {err}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


__all__ = [
    "add_distributed", "add_run_distributed_args", "cmd_agent", "cmd_run_distributed",
    "cmd_world",
]  # fmt: skip
