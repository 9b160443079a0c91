"""Runs that cannot finish, and sweeps that exhaust the machine (issue 24, items 8 and 9): the
per-run time limit of `anisocov sweep` and `anisocov compare` (`--run-timeout`), the bound on
`--workers`, and the lock that keeps a second sweep or compare out of a directory in use.

The stuck run is a user policy (a module in the test's directory, on the PYTHONPATH of the
command) whose `nominal` sleeps for an hour, or spins for ever, in seed 1 only: the step loop
never regains control. Every command runs as a subprocess with a timeout, on the synchronous
scheduler, a local cluster, or a `dask scheduler` + `dask worker` on 127.0.0.1 (stopped by the
test)."""

from __future__ import annotations

import contextlib
import importlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

import anisocov
from anisocov.cli import main
from anisocov.study.sweep import SweepError, run_sweep, sweep

sweep_dask = importlib.import_module("anisocov.study.sweep_dask")

SRC = Path(anisocov.__file__).resolve().parents[1]
SHORT = ["simulation.duration=3", "domain.cell=0.5", "simulation.checkpoints=[1, 3]"]
LIMIT = 10  # [s] --run-timeout of the tests: a run here takes about 1 s (3 in a new process)
WALL = 120  # [s] what a sweep with one stuck run may take at most (the stuck run: 3600 s)

# user code is run only when the caller asks for it (issue 24, item 5): the opt-in that a
# "module:Class" policy needs, if any, goes here, and every command and call below gets it
USER_CODE_FLAGS: list[str] = ["--trust-code"]  # user policies run only when asked
USER_CODE_KW: dict[str, Any] = {"trust_code": True}  # to Simulation, sweep, compare

POLICIES = '''
import os, signal, time
import numpy as np
from anisocov.policies.base import Policy


def _drive(obs):
    n = len(obs.poses)
    return np.column_stack([np.full(n, 0.1), np.zeros(n)])


def _note_pid():
    with open(os.path.join(os.path.dirname(__file__), f"stuck-{os.getpid()}.pid"), "w") as f:
        f.write(str(os.getpid()))


class Sleeps(Policy):
    """Sleeps for an hour in its first step of seed 1."""

    name = "sleeps"

    def nominal(self, obs):
        if self.ctx.setup.seed == 1:
            _note_pid()
            time.sleep(3600)
        return _drive(obs)


class Spins(Policy):
    """Loops for ever (in Python, holding a CPU) in its first step of seed 1."""

    name = "spins"

    def nominal(self, obs):
        if self.ctx.setup.seed == 1:
            _note_pid()
            while True:
                pass
        return _drive(obs)


class Dies(Policy):
    """Kills its own process in its first step of seed 1 (as the kernel's OOM killer would)."""

    name = "dies"

    def nominal(self, obs):
        if self.ctx.setup.seed == 1:
            os.kill(os.getpid(), signal.SIGKILL)
        return _drive(obs)


class Slow(Policy):
    """Takes 8 s over its first step of seed 0 (a run that holds its directory a while)."""

    name = "slow"

    def nominal(self, obs):
        if self.ctx.setup.seed == 0 and not getattr(self, "slept", False):
            self.slept = True
            time.sleep(8)
        return _drive(obs)
'''


@pytest.fixture(scope="module")
def policies(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """The directory of `stuck.py` (the policies above), with numba's kernels of these runs
    compiled (into its disk cache) by one ok run here, so that no run below pays for it."""
    where = tmp_path_factory.mktemp("policies")
    (where / "stuck.py").write_text(POLICIES)
    sys.path.insert(0, str(where))
    try:
        from anisocov.config.loading import load_scenario
        from anisocov.sim.simulation import Simulation

        scn = load_scenario("paper", [*SHORT, 'policy.name="stuck:Sleeps"'])
        Simulation(scn, 0, **USER_CODE_KW).run()
        yield where
    finally:
        sys.path.remove(str(where))
        sys.modules.pop("stuck", None)


def _env(policies: Path) -> dict[str, str]:
    path = [str(policies), str(SRC), *filter(None, [os.environ.get("PYTHONPATH")])]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(path), "MPLBACKEND": "Agg"}


def _anisocov(*args: str) -> list[str]:
    """The command line `anisocov ARGS` (with the opt-in for user code)."""
    return [sys.executable, "-m", "anisocov.cli", *args, *USER_CODE_FLAGS]


def _run(policies: Path, args: list[str], timeout: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        _anisocov(*args), env=_env(policies), capture_output=True, text=True, timeout=timeout
    )


def _spawn(policies: Path, args: list[str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        _anisocov(*args),
        env=_env(policies),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # killed as a group at the end, whatever it started
    )


def _kill(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=10)


def _wait_for(predicate: Any, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _sweep_file(path: Path, policy: str, seeds: list[int]) -> Path:
    overrides = [*SHORT, f'policy.name="{policy}"']
    path.write_text(f"set = {json.dumps(overrides)}\nseeds = {json.dumps(seeds)}\n")
    return path


def _records(out: Path) -> dict[int, dict[str, Any]]:
    """seed -> its run record."""
    recs = [json.loads(p.read_text()) for p in (out / "runs").glob("*.json")]
    return {r["seed"]: r for r in recs}


def _one_error_line(res: subprocess.CompletedProcess[str]) -> str:
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("anisocov: error: "), res.stderr
    return lines[0]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with contextlib.suppress(OSError):  # a zombie is dead: its parent has not reaped it yet
        return "zombie" not in Path(f"/proc/{pid}/status").read_text().lower()
    return True


def _stuck_pids(policies: Path) -> list[int]:
    pids = [int(p.read_text()) for p in policies.glob("stuck-*.pid")]
    for p in policies.glob("stuck-*.pid"):
        p.unlink()
    return pids


TIMED_OUT = f"RunTimeoutError: run timed out after {LIMIT} s (--run-timeout)"


def _assert_seed_1_timed_out(out: Path, policies: Path) -> None:
    recs = _records(out)
    assert sorted(recs) == [0, 1, 2]
    assert recs[1]["status"] == "failed" and recs[1]["error"] == TIMED_OUT
    assert LIMIT <= recs[1]["elapsed_s"] < LIMIT + 30
    for seed in (0, 2):
        assert recs[seed]["status"] == "ok", recs[seed]["error"]
        assert recs[seed]["summary"]["complete"] and recs[seed]["summary"]["t_final"] == 3.0
    table = pd.read_parquet(out / "results.parquet").set_index("seed")
    assert table.loc[1, "status"] == "failed" and table.loc[1, "error"] == TIMED_OUT
    assert (table.loc[[0, 2], "status"] == "ok").all()
    pids = _stuck_pids(policies)
    assert pids and not any(_alive(pid) for pid in pids)  # the stuck process is gone


# --------------------------------------------------------------------- the time limit


class Cluster:
    """A `dask scheduler` and one `dask worker` as subprocesses on 127.0.0.1 (free ports)."""

    def __init__(self, root: Path, env: dict[str, str]) -> None:
        self.procs: list[subprocess.Popen[str]] = []
        self.env = {**env, "NUMBA_NUM_THREADS": "1", "DASK_LOGGING__DISTRIBUTED": "error"}
        file = root / "scheduler.json"
        self._start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                    "--scheduler-file", str(file))  # fmt: skip
        _wait_for(lambda: file.is_file() and "address" in file.read_text(), 60, "the scheduler")
        self.address: str = json.loads(file.read_text())["address"]
        self._start("worker", self.address, "--host", "127.0.0.1", "--nthreads", "1",
                    "--no-nanny", "--no-dashboard")  # fmt: skip

    def _start(self, *args: str) -> None:
        self.procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "dask", *args],  # = `dask scheduler`, `dask worker`
                env=self.env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                text=True,
                start_new_session=True,
            )
        )

    def close(self) -> None:
        for proc in reversed(self.procs):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


@pytest.mark.parametrize(
    ("where", "policy"),
    [("synchronous", "Sleeps"), ("local", "Sleeps"), ("dask", "Spins")],
    ids=["synchronous", "local-cluster", "dask-worker"],
)
def test_a_run_stuck_in_its_step_is_stopped_at_the_limit_and_the_others_run(
    tmp_path: Path, policies: Path, where: str, policy: str
) -> None:
    """Seed 1 sleeps (or spins) inside its first step: with --run-timeout it is killed at the
    limit and recorded as failed with the reason, seeds 0 and 2 run ok, the account counts
    it, and the process that was stuck is gone. Without the limit the sweep took an hour."""
    f = _sweep_file(tmp_path / "s.toml", f"stuck:{policy}", [0, 1, 2])
    out = tmp_path / "out"
    args = ["sweep", str(f), "--out", str(out), "--run-timeout", str(LIMIT), "--quiet"]
    cluster = None
    try:
        if where == "synchronous":
            args += ["--scheduler", "synchronous"]
        elif where == "local":
            args += ["--workers", "1"]
        else:
            cluster = Cluster(tmp_path, _env(policies))
            args += ["--scheduler", cluster.address, "--worker-timeout", "60"]
        started = time.monotonic()
        res = _run(policies, args)
        wall = time.monotonic() - started
    finally:
        if cluster is not None:
            cluster.close()
    assert res.returncode == 1, res  # a failed run: exit status 1
    assert wall < WALL, wall
    assert "3 runs: 2 ok, 1 failed, 0 not run" in res.stdout, res.stdout
    assert "Traceback" not in res.stderr, res.stderr
    _assert_seed_1_timed_out(out, policies)


def test_a_compare_with_a_stuck_policy_finishes_and_counts_the_failure(
    tmp_path: Path, policies: Path
) -> None:
    """The case of the issue: a sleeping policy held a compare for 10+ minutes."""
    out = tmp_path / "cmp"
    args = ["compare", "paper", "--policies", "stuck:Sleeps", "--seeds", "3"]
    args += [f"--set={s}" for s in SHORT]
    args += ["--out", str(out), "--scheduler", "synchronous", "--quiet", "--no-figures"]
    started = time.monotonic()
    res = _run(policies, [*args, "--run-timeout", str(LIMIT)])
    assert time.monotonic() - started < WALL
    assert res.returncode == 1, res
    assert "3 runs: 2 ok, 1 failed, 0 not run" in res.stdout, res.stdout
    _assert_seed_1_timed_out(out, policies)
    row = pd.read_parquet(out / "compare.parquet").set_index("policy").loc["stuck:Sleeps"]
    assert (row["runs"], row["ok"], row["failed"]) == (3, 2, 1)
    assert f"1 run(s): {TIMED_OUT}" in (out / "compare.md").read_text()
    assert json.loads((out / "compare.json").read_text())["run_timeout"] == LIMIT


def test_the_python_api_takes_the_limit(tmp_path: Path, policies: Path) -> None:
    """anisocov.sweep(..., run_timeout=): the same, from Python (the child process imports the
    user's module through this process's sys.path)."""
    spec = {"set": [*SHORT, 'policy.name="stuck:Spins"'], "seeds": [0, 1, 2]}
    started = time.monotonic()
    table = sweep(
        spec, tmp_path / "out", scheduler="synchronous", run_timeout=LIMIT, **USER_CODE_KW
    )
    assert time.monotonic() - started < WALL
    assert table.attrs["sweep"]["failed"] == 1 and table.attrs["sweep"]["not_run"] == 0
    _assert_seed_1_timed_out(tmp_path / "out", policies)


def test_a_run_whose_process_dies_is_a_failed_row_and_the_sweep_goes_on(
    tmp_path: Path, policies: Path
) -> None:
    """Under a limit a run that kills its own process (a crash, the OOM killer) takes only its
    child with it: a failed row saying so, and the next run in a new child."""
    spec = {"set": [*SHORT, 'policy.name="stuck:Dies"'], "seeds": [0, 1, 2]}
    table = sweep(
        spec, tmp_path / "out", scheduler="synchronous", run_timeout=LIMIT, **USER_CODE_KW
    )
    recs = _records(tmp_path / "out")
    assert recs[1]["status"] == "failed"
    assert recs[1]["error"] == (
        "RunProcessError: the run's process ended before its answer (killed by SIGKILL)"
    )
    assert recs[0]["status"] == recs[2]["status"] == "ok"
    assert recs[0]["pid"] != recs[2]["pid"]  # the one that died was replaced
    assert table.attrs["sweep"]["failed"] == 1


def test_sigterm_stops_a_sweep_whose_run_is_stuck(tmp_path: Path, policies: Path) -> None:
    """SIGTERM (as `timeout`, systemd or Kubernetes send) while a run sleeps inside its step:
    the sweep answers within seconds with exit status 143, the stuck run is not recorded and
    its process is gone; the run done before it is kept."""
    _stuck_pids(policies)  # none left by an earlier test
    f = _sweep_file(tmp_path / "s.toml", "stuck:Sleeps", [0, 1, 2])
    out = tmp_path / "out"
    args = ["sweep", str(f), "--out", str(out), "--scheduler", "synchronous", "--quiet"]
    proc = _spawn(policies, [*args, "--run-timeout", "600"])
    try:
        _wait_for(lambda: list(policies.glob("stuck-*.pid")), 60, "the stuck run")
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        sent = time.monotonic()
        stdout, stderr = proc.communicate(timeout=30)
        answered = time.monotonic() - sent
    finally:
        _kill(proc)
    assert proc.returncode == 143, (stdout, stderr)
    assert answered < 10, answered
    assert "3 runs: 1 ok, 0 failed, 2 not run" in stdout, stdout
    assert sorted(_records(out)) == [0]
    pids = _stuck_pids(policies)
    assert pids and not any(_alive(pid) for pid in pids)


def _comparable(rec: dict[str, Any]) -> dict[str, Any]:
    summary = {k: v for k, v in rec["summary"].items() if k != "wall_time_s"}
    return {"summary": summary, "curve": rec["curve"], "safety_radius": rec["safety_radius"]}


def test_a_run_under_a_limit_gives_the_same_result_bit_for_bit(tmp_path: Path) -> None:
    """In its child process a run computes exactly what it computes in the sweep's process:
    the same records (but the wall time) and the same result.nc, variable by variable."""
    from anisocov.sim.result import load_result

    spec = {"set": SHORT, "seeds": [0, 3]}
    here = sweep(spec, tmp_path / "here", scheduler="synchronous", keep_results=True)
    child = sweep(
        spec, tmp_path / "child", scheduler="synchronous", keep_results=True, run_timeout=300
    )
    assert (here["status"] == "ok").all() and (child["status"] == "ok").all()
    for rid in here["run_id"]:
        a = json.loads((tmp_path / "here" / "runs" / f"{rid}.json").read_text())
        b = json.loads((tmp_path / "child" / "runs" / f"{rid}.json").read_text())
        assert b["pid"] != os.getpid() and a["pid"] == os.getpid()  # it did run elsewhere
        assert _comparable(a) == _comparable(b)
        da = load_result(tmp_path / "here" / "results" / rid)
        db = load_result(tmp_path / "child" / "results" / rid)
        assert set(da.data_vars) == set(db.data_vars)
        for v in da.data_vars:
            assert np.array_equal(da[v].values, db[v].values, equal_nan=da[v].dtype.kind == "f")
    pd.testing.assert_frame_equal(
        here.drop(columns=["wall_time_s"]), child.drop(columns=["wall_time_s"])
    )


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "1e999", "-inf"])
def test_a_bad_run_timeout_is_refused_before_anything_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], value: str
) -> None:
    f = tmp_path / "s.toml"
    f.write_text(f"set = {json.dumps(SHORT)}\n")
    out = tmp_path / "out"
    for args in (
        ["sweep", str(f), "--out", str(out), "--scheduler", "synchronous"],
        ["compare", "paper", "--policies", "paper", "--seeds", "1", "--out", str(out)],
    ):
        assert main([*args, f"--run-timeout={value}"]) == 2
        cap = capsys.readouterr()
        lines = cap.err.splitlines()
        assert cap.out == "" and len(lines) == 1, cap.err
        assert lines[0].startswith("anisocov: error: --run-timeout must be a finite number")
        assert f"> 0, got {float(value)!r}" in lines[0]
        assert not out.exists()
    for bad in (0, -1.0, math.nan, math.inf, True, "10"):
        with pytest.raises(SweepError, match="run-timeout must be a finite number of seconds"):
            run_sweep({"set": SHORT}, out, scheduler="synchronous", run_timeout=bad)  # type: ignore[arg-type]
        assert not out.exists()


# ------------------------------------------------------------------------------ --workers


class _ClusterStarted(Exception):
    pass


def test_absurd_worker_counts_are_refused_before_a_cluster_starts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """--workers 100000 started 100000 processes; now it is refused with one line naming the
    bound (4 per CPU), exit 2, nothing written. The bound itself is accepted (it gets as far
    as starting the cluster, stubbed here)."""

    def no_cluster(*args: Any) -> Any:
        raise _ClusterStarted

    monkeypatch.setattr(sweep_dask, "connect", no_cluster)
    most = 4 * len(os.sched_getaffinity(0))
    f = tmp_path / "s.toml"
    f.write_text(f"set = {json.dumps(SHORT)}\n")
    out = tmp_path / "out"
    for args in (
        ["sweep", str(f), "--out", str(out)],
        ["compare", "paper", "--policies", "paper", "--seeds", "1", "--out", str(out)],
    ):
        for n in (most + 1, 100000, 10**12):
            assert main([*args, "--workers", str(n), "--quiet"]) == 2
            cap = capsys.readouterr()
            lines = cap.err.splitlines()
            assert cap.out == "" and len(lines) == 1, cap.err
            assert f"--workers must be an integer from 1 to {most}" in lines[0]
            assert f"got {n}" in lines[0]
            assert not out.exists()
        with pytest.raises(_ClusterStarted):
            main([*args, "--workers", str(most), "--quiet"])
    with pytest.raises(SweepError, match=f"from 1 to {most}"):
        sweep({"set": SHORT}, tmp_path / "api", workers=most + 1)
    assert not (tmp_path / "api").exists()


# ------------------------------------------------------------------ one process per --out


@pytest.mark.parametrize("command", ["sweep", "compare"])
def test_a_second_sweep_or_compare_into_the_same_out_is_refused_while_the_first_runs(
    tmp_path: Path, policies: Path, command: str
) -> None:
    """Two identical commands into one --out at once: the second is refused with one line
    and exit 2 while the first holds the directory (as `anisocov run` does), and leaves the
    first's files alone; the first finishes ok, and afterwards the same command resumes."""
    out = tmp_path / "out"
    if command == "sweep":
        f = _sweep_file(tmp_path / "s.toml", "stuck:Slow", [0, 1])
        args = ["sweep", str(f), "--out", str(out)]
    else:
        args = ["compare", "paper", "--policies", "stuck:Slow", "--seeds", "2", "--no-figures"]
        args += [*(f"--set={s}" for s in SHORT), "--out", str(out)]
    args += ["--scheduler", "synchronous", "--quiet"]
    first = _spawn(policies, args)
    try:
        _wait_for(lambda: (out / "sweep.json").is_file(), 60, "the first to start")
        second = _run(policies, args, timeout=60)
        assert second.returncode == 2, second  # (it ran the same runs beside the first)
        line = _one_error_line(second)
        assert f"--out {out} is in use by another anisocov run" in line, line
        assert second.stdout == ""
        assert first.poll() is None, "the first ended before the second was checked"
        stdout, stderr = first.communicate(timeout=120)
    finally:
        _kill(first)
    assert first.returncode == 0, (stdout, stderr)
    assert "2 runs: 2 ok, 0 failed, 0 not run (2 run now, 0 found done" in stdout
    recs = _records(out)
    assert sorted(recs) == [0, 1] and all(r["pid"] == first.pid for r in recs.values())
    again = _run(policies, args, timeout=120)  # the lock went with the first
    assert again.returncode == 0, again
    assert "(0 run now, 2 found done" in again.stdout
    assert not (out / ".anisocov.lock").exists()


def test_the_python_api_is_refused_while_a_sweep_holds_the_directory(
    tmp_path: Path, policies: Path
) -> None:
    out = tmp_path / "out"
    f = _sweep_file(tmp_path / "s.toml", "stuck:Slow", [0])
    first = _spawn(policies, ["sweep", str(f), "--out", str(out), "--scheduler", "synchronous"])
    try:
        _wait_for(lambda: (out / "sweep.json").is_file(), 60, "the first to start")
        with pytest.raises(SweepError, match="is in use by another anisocov run"):
            sweep(f, out, scheduler="synchronous", **USER_CODE_KW)
        assert first.poll() is None, "the first ended before the second was checked"
        first.communicate(timeout=120)
    finally:
        _kill(first)
    assert first.returncode == 0
    assert _records(out)[0]["pid"] == first.pid  # the record is the first one's
