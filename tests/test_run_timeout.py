"""Sweeps that exhaust the machine or run twice at once (issue 24, item 9): the bound on
`--workers`, and the lock that keeps a second sweep or compare out of a directory in use, as
`anisocov run` keeps its --out.

The first command holds its directory for a while through a user policy (a module in the
test's directory, on the PYTHONPATH of the command) whose `nominal` sleeps 8 s in seed 0.
Every command runs as a subprocess with a timeout."""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

import anisocov
from anisocov.cli import main
from anisocov.sweep import SweepError, sweep

sweep_mod = importlib.import_module("anisocov.sweep")  # `anisocov.sweep` is the function

SRC = Path(anisocov.__file__).resolve().parents[1]
SHORT = ["simulation.duration=3", "domain.cell=0.5", "simulation.checkpoints=[1, 3]"]
LIMIT = 10  # [s] --run-timeout of the tests: a run here takes about 1 s (3 in a new process)
WALL = 120  # [s] what a sweep with one stuck run may take at most (the stuck run: 3600 s)

# user code is run only when the command line asks for it (issue 24, item 5): the opt-in that
# a "module:Class" policy needs, if any, goes here, and every command below gets it
USER_CODE_FLAGS: list[str] = []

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
        from anisocov.scenario import load_scenario
        from anisocov.simulation import Simulation

        Simulation(load_scenario("paper", [*SHORT, 'policy.name="stuck:Sleeps"']), 0).run()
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

    monkeypatch.setattr(sweep_mod, "_connect", no_cluster)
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
        assert first.poll() is None, "the first ended before the second was checked"
        stdout, stderr = first.communicate(timeout=120)
    finally:
        _kill(first)
    assert second.returncode == 2, second
    line = _one_error_line(second)
    assert f"--out {out} is in use by another anisocov run" in line, line
    assert second.stdout == ""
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
            sweep(f, out, scheduler="synchronous")
        assert first.poll() is None, "the first ended before the second was checked"
        first.communicate(timeout=120)
    finally:
        _kill(first)
    assert first.returncode == 0
    assert _records(out)[0]["pid"] == first.pid  # the record is the first one's
