"""Running the tasks of a sweep on a dask.distributed cluster: a local one sized to the
machine (`check_workers`: at most WORKERS_PER_CPU worker processes per CPU), an existing one at
a scheduler address, or a given Client (`connect`); the tasks streamed to it, at most IN_FLIGHT
at a time, and their records yielded as they finish (`run_on_cluster`). A lost scheduler, runs
cancelled by the cluster, or a cluster without workers for `worker_timeout` seconds raise
`Stopped`: the runs left are not run (the same sweep resumes them).

dask.distributed is imported only here and only when a cluster is used; its INFO lines are
kept off the terminal while a sweep runs (`quiet_distributed`).
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import time
from collections.abc import Iterator
from concurrent.futures import CancelledError
from typing import Any

from ..config.sweep_spec import SweepError
from ..sim.cores import usable_cores
from . import sweep_runs
from .sweep_runs import RunTask, failed_record

log = logging.getLogger("anisocov.sweep")

WORKER_TIMEOUT_S = 60.0  # a cluster without workers for this long stops the sweep
IN_FLIGHT = 1024  # runs submitted to a cluster at a time (the rest wait in the plan)
POLL_S = 1.0  # how often a waiting sweep checks on its cluster
CLOSE_TIMEOUT_S = 10.0
WORKERS_PER_CPU = 4  # the largest local cluster: this many worker processes per CPU


class Stopped(Exception):
    """The cluster cannot go on (scheduler lost, no workers): the runs left are not run."""


def check_workers(workers: int | None) -> None:
    """Refuse a local cluster size that is not 1 ... WORKERS_PER_CPU x the CPUs this process
    may use: every worker is a process that runs one run at a time, so more than a few per
    CPU only divides the same CPUs (and adds a process's memory each)."""
    if workers is None:
        return
    cpus = usable_cores()
    most = WORKERS_PER_CPU * cpus
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= most:
        raise SweepError(
            f"--workers must be an integer from 1 to {most} ({WORKERS_PER_CPU} per CPU; "
            f"{cpus} CPUs here), got {workers!r}"
        )


def _n_workers(client: Any) -> int:
    return len(client.nthreads())


def run_on_cluster(
    client: Any, tasks: list[RunTask], worker_timeout: float
) -> Iterator[dict[str, Any]]:
    """Records of `tasks` run on the cluster, as they finish. At most IN_FLIGHT tasks are
    submitted at a time (a long plan streams). Raises Stopped when the scheduler is lost or
    the cluster has had no worker for `worker_timeout` seconds."""
    from distributed import wait

    queue = iter(tasks)
    pending: dict[Any, RunTask] = {}
    idle_since: float | None = None

    def submit() -> None:
        for task in itertools.islice(queue, max(0, IN_FLIGHT - len(pending))):
            run = sweep_runs.execute if task.timeout is None else sweep_runs.execute_limited
            pending[client.submit(run, task, pure=False)] = task

    try:
        submit()
        while pending:
            try:
                done, _ = wait(list(pending), timeout=POLL_S, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            except CancelledError:  # FuturesCancelledError: the scheduler is gone
                done = {f for f in pending if f.done()}
            lost = False
            for fut in done:
                task = pending.pop(fut)
                if fut.cancelled():  # not the run's fault: left undone, redone on resume
                    log.info("run %s was cancelled by the cluster", task.run_id)
                    lost = True
                    continue
                try:
                    rec = fut.result()
                except Exception as err:  # the worker died (KilledWorker) or similar
                    rec = failed_record(task, err)
                fut.release()
                yield rec
            if client.status != "running":
                raise Stopped("lost the connection to the scheduler")
            if lost:
                raise Stopped("the cluster cancelled runs (scheduler restarted or lost?)")
            if not done:
                now = time.monotonic()
                if _n_workers(client):
                    idle_since = None
                elif idle_since is None:
                    idle_since = now
                elif now - idle_since > worker_timeout:
                    raise Stopped(
                        f"the cluster has had no workers for {worker_timeout:g} s "
                        "(--worker-timeout)"
                    )
            submit()
    finally:
        if pending and client.status == "running":
            with contextlib.suppress(Exception):
                client.cancel(list(pending))


def _wait_for_workers(client: Any, where: str, worker_timeout: float) -> int:
    try:
        client.wait_for_workers(1, timeout=worker_timeout)
    except TimeoutError:
        raise SweepError(
            f"{where}: no worker joined the cluster within {worker_timeout:g} s; start workers "
            "(`dask worker ADDRESS`) or wait longer with --worker-timeout"
        ) from None
    return _n_workers(client)


# Ctrl-C in a terminal reaches the local workers too: they leave it to this process, which
# records what is done and closes the cluster (a worker would die with a traceback).
_WORKER_IGNORES_SIGINT = """
import signal, threading
if threading.current_thread() is threading.main_thread():
    signal.signal(signal.SIGINT, signal.SIG_IGN)
"""


def connect(
    scheduler: Any, workers: int | None, worker_timeout: float
) -> tuple[Any, list[Any], str]:
    """A dask Client with at least one worker, the objects to close afterwards, and a
    description."""
    from dask.distributed import Client, LocalCluster

    if scheduler is None:
        n = workers if workers is not None else usable_cores()
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # a free port: never "8787 already in use"
            silence_logs=logging.ERROR,
            env={"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"},
            preload=[_WORKER_IGNORES_SIGINT],
        )
        client = Client(cluster)
        return client, [client, cluster], f"local cluster, {n} worker processes"
    if isinstance(scheduler, str):
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as err:
            raise SweepError(f"--scheduler {scheduler}: cannot connect: {err}") from None
        try:
            n = _wait_for_workers(client, f"--scheduler {scheduler}", worker_timeout)
        except BaseException:
            close_all([client])
            raise
        return client, [client], f"cluster at {scheduler}, {n} workers"
    _wait_for_workers(scheduler, "the given client", worker_timeout)  # a dask Client
    return scheduler, [], f"given client {scheduler}"


def dashboard_link(client: Any) -> str | None:
    """The address of the Dask dashboard of `client`'s scheduler (the task stream, worker
    memory and progress pages), or None when the scheduler serves none."""
    try:
        link = client.dashboard_link
    except (AttributeError, KeyError, ValueError):  # a scheduler without the dashboard
        return None
    return str(link) if link else None


@contextlib.contextmanager
def quiet_distributed() -> Iterator[None]:
    """Keep dask.distributed's INFO lines (cluster start and stop, every worker) and its
    load warnings off the terminal while a sweep runs; errors still show."""
    import distributed  # noqa: F401  (it configures its loggers when first imported)

    dlog = logging.getLogger("distributed")
    level = dlog.level
    dlog.setLevel(logging.ERROR)
    try:
        yield
    finally:
        if dlog.level == logging.ERROR:  # not silenced by close_all: a lost client may
            dlog.setLevel(level)  # still log its failed reconnection after this


def _silence_distributed() -> None:
    """After the scheduler is lost: the client's failed reconnection and close log tracebacks
    from its own thread, also after close() returns; the sweep has said what happened."""
    names = [n for n in logging.root.manager.loggerDict if n.split(".")[0] == "distributed"]
    for name in ["distributed", *names]:
        logging.getLogger(name).setLevel(logging.CRITICAL)


def close_all(closers: list[Any]) -> None:
    from dask.distributed import Client

    for obj in closers:
        try:
            if isinstance(obj, Client) and obj.status != "running":
                # a client that lost its scheduler: no waiting, no reconnection tracebacks
                _silence_distributed()
                obj.close(timeout=1)
            else:
                obj.close(timeout=CLOSE_TIMEOUT_S)
        except Exception:  # pragma: no cover - shutdown noise
            log.debug("error while closing %s", obj, exc_info=True)


__all__ = [
    "IN_FLIGHT",
    "WORKERS_PER_CPU",
    "WORKER_TIMEOUT_S",
    "Stopped",
    "check_workers",
    "close_all",
    "connect",
    "dashboard_link",
    "quiet_distributed",
    "run_on_cluster",
]
