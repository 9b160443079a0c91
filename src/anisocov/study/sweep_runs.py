"""One run of a sweep, where it runs: the task a worker is given (`RunTask`), the run itself
and its record (`execute`: never raises for a failing run), the same run in a child process
killed at its wall-time limit (`execute_limited`, `deadline.call`), and the local runner that
does the tasks one after the other in this process (`run_locally`; the Dask runner is
`sweep_dask.run_on_cluster`).

A record is the row of the sweep's table before flattening: run_id, config, seed, status ("ok"
or "failed"), error (one line), the run's summary and covered-fraction curve (`curve`), and
where and when it ran. A run stopped by Ctrl-C or SIGTERM in this process raises instead (no
record: the sweep stops and resumes it later).
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import socket
import time
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime, timezone
from typing import Any

from ..config.loading import scenario_from_dict
from ..config.sweep_spec import SweepError
from ..io.sweep_store import one_line
from . import deadline

log = logging.getLogger("anisocov.sweep")


@dataclass(frozen=True)
class RunTask:
    """What a worker needs for one run (small, picklable). timeout: the run's wall-time limit
    [s] (`--run-timeout`; None: none), see `execute_limited`; trust_code: the run may import
    code its scenario names (`--trust-code`)."""

    run_id: str
    config: int
    seed: int
    scenario: dict[str, Any]
    curve_step: float
    result_dir: str | None = None
    timeout: float | None = None
    trust_code: bool = False


def curve(ds: Any, step: float) -> dict[str, list[float]]:
    """covered_fraction sampled at the first recorded instant at or after each multiple of
    `step`, plus the final instant."""
    import numpy as np

    t = np.asarray(ds["time"].values, dtype=float)
    f = np.asarray(ds["covered_fraction"].values, dtype=float)
    if t.size == 0:
        return {"time": [], "covered_fraction": []}
    grid = np.arange(0.0, t[-1] + step, step)
    idx = np.unique(np.append(np.searchsorted(t, grid - 1e-9 * step), t.size - 1))
    idx = idx[idx < t.size]
    return {"time": np.round(t[idx], 9).tolist(), "covered_fraction": f[idx].tolist()}


def _plain(x: Any) -> Any:
    """JSON for NumPy scalars and arrays."""
    import numpy as np

    if isinstance(x, np.generic | np.ndarray):
        return x.tolist()
    raise TypeError(f"cannot write {type(x).__name__} to JSON")


def execute(task: RunTask) -> dict[str, Any]:
    """Run one task and return its record; never raises for a failing run."""
    from ..sim.simulation import Simulation

    started = time.perf_counter()
    rec: dict[str, Any] = {
        "run_id": task.run_id,
        "config": task.config,
        "seed": task.seed,
        "status": "failed",
        "error": None,
        "safety_radius": None,
        "summary": None,
        "curve": None,
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "finished_at": None,
    }
    try:
        scn = scenario_from_dict(task.scenario)
        rec["safety_radius"] = scn.avoidance.safety_radius
        sim = Simulation(scn, task.seed, trust_code=task.trust_code)
        result = sim.run()
        if sim.interrupted:  # Ctrl-C (or SIGTERM) in this process: no record, the sweep stops
            raise _RunInterrupted(getattr(sim, "stop_signal", None) or signal.SIGINT)
        if not result.summary.get("complete"):
            t = result.summary.get("t_final")
            raise RuntimeError(f"the run stopped at t = {t} s, before its final time")
        rec["summary"] = json.loads(json.dumps(result.summary, default=_plain))
        rec["curve"] = curve(result.dataset, task.curve_step)
        if task.result_dir is not None:
            result.save(task.result_dir)
        rec["status"] = "ok"
    except Exception as err:  # a failing run becomes a row; the sweep goes on
        rec["error"] = one_line(err)
    rec["elapsed_s"] = time.perf_counter() - started
    rec["finished_at"] = datetime.now(timezone.utc).isoformat(timespec="milliseconds")
    return rec


class _RunInterrupted(KeyboardInterrupt):
    """A run in this process stopped by a signal (SIGINT or SIGTERM) before its final time."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    def __reduce__(self) -> tuple[type[_RunInterrupted], tuple[int]]:  # from a child process
        return type(self), (self.signum,)


def failed_record(task: RunTask, err: BaseException) -> dict[str, Any]:
    """The record of a run whose task itself failed (a worker died, a pickling error, a run
    stopped at its time limit)."""
    return {
        "run_id": task.run_id,
        "config": task.config,
        "seed": task.seed,
        "status": "failed",
        "error": one_line(err),
        "safety_radius": None,
        "summary": None,
        "curve": None,
        "finished_at": datetime.now(timezone.utc).isoformat(timespec="milliseconds"),
    }


class RunTimeoutError(Exception):
    """A run that did not finish within its time limit (`--run-timeout`); it was killed."""


class RunProcessError(Exception):
    """The process of a run under a time limit could not start, or ended without its record."""


CHILD_PRELOAD = ("anisocov.study.sweep_runs", "anisocov.sim.simulation", "anisocov.sim.result")
"""What a run's child process imports before the clock of its first run starts."""


def execute_limited(task: RunTask) -> dict[str, Any]:
    """`execute(task)` in a child process of this thread, killed when it takes longer than
    `task.timeout` seconds (`deadline.call`: a run stuck inside one step cannot be stopped in
    the process that runs it). A run over its limit, or whose process died, is recorded as
    failed with its reason; the record of any other run is the one `execute` gives, bit for
    bit. Never raises for a failing run."""
    assert task.timeout is not None
    started = time.perf_counter()
    try:
        rec: dict[str, Any] = deadline.call(execute, task, task.timeout, CHILD_PRELOAD)
        return rec
    except deadline.DeadlineExceeded as stop:
        err: Exception = RunTimeoutError(f"run timed out after {task.timeout:g} s (--run-timeout)")
        pid = stop.pid
    except deadline.ChildFailed as stop:
        err, pid = RunProcessError(f"the run's process {stop}"), stop.pid
    rec = failed_record(task, err)
    rec.update(host=socket.gethostname(), pid=pid, elapsed_s=time.perf_counter() - started)
    log.info("run %s failed: %s", task.run_id, rec["error"])
    return rec


def check_run_timeout(run_timeout: float | None) -> float | None:
    """None (no limit), or a finite number of seconds > 0 (as a float)."""
    if run_timeout is None:
        return None
    if (
        isinstance(run_timeout, bool)
        or not isinstance(run_timeout, int | float)
        or not 0 < run_timeout < math.inf
    ):
        raise SweepError(
            f"--run-timeout must be a finite number of seconds > 0, got {run_timeout!r}"
        )
    if os.name != "posix":  # pragma: no cover - deadline needs select on pipes, process groups
        raise SweepError("--run-timeout needs a POSIX system (Linux, macOS)")
    return float(run_timeout)


def run_locally(tasks: list[RunTask]) -> Iterator[dict[str, Any]]:
    """The records of `tasks`, run one after the other in this process (each in a child
    process when it has a time limit)."""
    for task in tasks:
        yield execute(task) if task.timeout is None else execute_limited(task)


__all__ = [
    "CHILD_PRELOAD",
    "RunProcessError",
    "RunTask",
    "RunTimeoutError",
    "check_run_timeout",
    "curve",
    "execute",
    "execute_limited",
    "failed_record",
    "run_locally",
]
