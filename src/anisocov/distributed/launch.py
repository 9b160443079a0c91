"""A distributed run on this machine: the world in this process, N agent processes beside it.

`serve_world` is `anisocov world`: the run service's prepared run (`study.runner`, the same
output directory, result.nc, summary.json and figures as `anisocov run`) with its policy
replaced by the agents' (`world.attach`), over a `transport.ZenohExchange`. `start_agents`
starts `python -m anisocov agent --id I ...` for every agent; `stop_agents` waits for them
(bounded) and kills what is left. `anisocov run --distributed` is the two together.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..study.run_checks import RunRefused
from . import transport
from .agent import DistributedRefused, check_distributable
from .world import attach

AGENT_EXIT_S = 15.0
"""How long the launcher waits for the agents to exit after END before killing them [s]."""


class LaunchRefused(RunRefused):
    """Bad input to a distributed run (one line, exit status 2)."""


@dataclass
class WorldOptions:
    """How the world runs: lockstep (wait for every command) or asynchronous at `rate` x real
    time; the timeouts of `transport`."""

    endpoint: str
    run_id: str
    lockstep: bool = True
    rate: float = 1.0
    agent_timeout: float = transport.AGENT_TIMEOUT_S
    start_timeout: float = transport.START_TIMEOUT_S


@dataclass
class WorldReport:
    """What the world measured: the step loop's wall time [s], the steps, the bytes each agent
    published (N,), the bytes the world published, the robots it froze (step, agent, why),
    how long the agents took to say HELLO from when the router listened [s], and the steps
    per second from step 1 on (the first step waits for the agents' kernels to load)."""

    loop_s: float = 0.0
    start_s: float = 0.0
    steady_sps: float = float("nan")
    steps: int = 0
    agent_bytes: list[int] = field(default_factory=list)
    world_bytes: int = 0
    frozen: list[tuple[int, int, str]] = field(default_factory=list)


def setup_json(sim: Any, lockstep: bool) -> str:
    """The setup reply: the scenario's validated fields, the seed, the mode (JSON, no code)."""
    scn = sim.setup.scenario
    return json.dumps(
        {"scenario": scn.model_dump(mode="json"), "seed": int(sim.setup.seed), "lockstep": lockstep}
    )


def serve_world(
    run: Any,
    options: WorldOptions,
    progress: Callable[[Any], None] | None = None,
    on_listening: Callable[[], None] | None = None,
) -> tuple[Any, WorldReport]:
    """Run the prepared run (`runner.prepare_run`) as the world of a distributed run: open the
    router, wait for every agent's HELLO, step, write, tell the agents the run has ended.
    on_listening(): called once the router listens (the launcher starts the agents then).
    Returns (the run service's outcome, the world's report)."""
    from ..study import runner

    sim = run.sim
    try:
        check_distributable(sim.setup.scenario)
    except DistributedRefused as err:
        raise LaunchRefused(str(err)) from None
    if run.options.checkpoint_every is not None:
        raise LaunchRefused("--checkpoint-every cannot be used with a distributed run")
    ex = transport.ZenohExchange(
        options.endpoint, options.run_id, setup_json(sim, options.lockstep), sim.n, sim.dt,
        options.lockstep, options.rate, options.agent_timeout, options.start_timeout,
    )  # fmt: skip
    report = WorldReport()
    try:
        remote = attach(sim, ex)
        began = time.perf_counter()
        if on_listening is not None:
            on_listening()
        ex.wait_for_agents()
        report.start_s = time.perf_counter() - began
        clock: list[float] = [time.perf_counter()]

        def hook(s: Any) -> None:
            if progress is not None:
                progress(s)
            if s.complete and len(clock) == 1:  # the loop is done: the agents may go
                clock.append(time.perf_counter())
                ex.end(s.step_index)

        outcome = runner.execute_run(run, hook)
        end = clock[1] if len(clock) > 1 else time.perf_counter()
        report.loop_s = end - clock[0]
        report.steps = sim.step_index
        if remote.step1_at is not None and sim.step_index > 1:
            report.steady_sps = (sim.step_index - 1) / (end - remote.step1_at)
        if len(clock) == 1:  # failed or interrupted: the agents go too
            ex.end(sim.step_index)
        time.sleep(0.1)  # END on its way before the router closes
    finally:
        ex.close()
    report.agent_bytes = [int(b) for b in ex.per_agent_bytes]
    report.world_bytes = ex.bytes_sent
    report.frozen = list(ex.frozen_events)
    del remote
    return outcome, report


def agent_command(i: int, endpoint: str, run_id: str, extra: tuple[str, ...] = ()) -> list[str]:
    """The command line of agent i's process."""
    return [
        sys.executable, "-m", "anisocov", "agent", "--id", str(i), "--endpoint", endpoint,
        "--run-id", run_id, "-q", *extra,
    ]  # fmt: skip


@dataclass
class Agents:
    """The agent processes of a run and the files their stderr goes to."""

    procs: list[subprocess.Popen[bytes]]
    logs: list[Path]
    folder: tempfile.TemporaryDirectory[str]


def start_agents(n: int, endpoint: str, run_id: str, extra: tuple[str, ...] = ()) -> Agents:
    """Start agents 0..n-1 (`python -m anisocov agent`), stderr to a file each."""
    folder = tempfile.TemporaryDirectory(prefix="anisocov-agents-")
    env = dict(os.environ)
    procs, logs = [], []
    for i in range(n):
        log = Path(folder.name) / f"agent-{i}.log"
        with open(log, "wb") as fh:
            procs.append(
                subprocess.Popen(
                    agent_command(i, endpoint, run_id, extra),
                    stdout=subprocess.DEVNULL,
                    stderr=fh,
                    stdin=subprocess.DEVNULL,
                    env=env,
                )
            )
        logs.append(log)
    return Agents(procs, logs, folder)


def stop_agents(agents: Agents, timeout: float = AGENT_EXIT_S) -> list[str]:
    """Wait up to `timeout` s for every agent to exit, kill what is left; one line for each
    agent that failed (its exit status and the last line of its stderr)."""
    limit = time.monotonic() + timeout
    problems = []
    for i, p in enumerate(agents.procs):
        try:
            p.wait(timeout=max(0.0, limit - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=5)
            problems.append(f"agent {i} did not exit within {timeout:g} s and was killed")
            continue
        if p.returncode != 0:
            text = agents.logs[i].read_text(errors="replace").strip().splitlines()
            last = text[-1] if text else "(no output)"
            problems.append(f"agent {i} exited with status {p.returncode}: {last}")
    with contextlib.suppress(OSError):
        agents.folder.cleanup()
    return problems


__all__ = [
    "AGENT_EXIT_S", "Agents", "LaunchRefused", "WorldOptions", "WorldReport", "agent_command",
    "serve_world", "setup_json", "start_agents", "stop_agents",
]  # fmt: skip
