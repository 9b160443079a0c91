"""Sweeps under faults (issue 11): Ctrl-C in a synchronous sweep, a scheduler lost mid-sweep,
a cluster without workers, a read-only --out, a corrupt results table, and the permissions
of the files written. Signals and clusters are real: SIGINT to an `anisocov sweep`
subprocess, and a `dask scheduler` + `dask worker` spawned on 127.0.0.1 (free ports)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pandas as pd
import pytest

from anisocov.cli import main
from anisocov.study.sweep import sweep

SHORT = ["simulation.duration=3", "domain.cell=0.5", "simulation.checkpoints=[1, 3]"]
# runs of about a second: long enough to be interrupted in the middle
LONGER = [
    "simulation.duration=400",
    "domain.cell=0.5",
    "simulation.checkpoints=[1, 3]",
    "simulation.snapshot_times=[0]",
]
CLUSTER_RUNS = [*LONGER[1:], "simulation.duration=200"]  # half a second: the worker is warm
CLI = [sys.executable, "-m", "anisocov.cli"]


def _sweep_file(path: Path, overrides: list[str], seeds: list[int]) -> Path:
    path.write_text(f"set = {json.dumps(overrides)}\nseeds = {json.dumps(seeds)}\n")
    return path


def _wait_for(predicate: object, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():  # type: ignore[operator]
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _records(out: Path) -> list[dict[str, object]]:
    return [json.loads(p.read_text()) for p in sorted((out / "runs").glob("*.json"))]


def _one_error_line(res: subprocess.CompletedProcess[str]) -> str:
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("anisocov: error: "), res.stderr
    return lines[0]


def _default_sigint() -> None:
    """In the child before exec: SIGINT back to its default, so that Python installs its
    KeyboardInterrupt handler. A test run as a background job (`pytest ... &`, nohup) ignores
    SIGINT, the ignoring survives exec, and the sweep would never see the Ctrl-C it is sent."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _spawn(args: list[str], **kw: object) -> subprocess.Popen[str]:
    return subprocess.Popen(
        args,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # killed as a group at the end, whatever it started
        preexec_fn=_default_sigint,
        **kw,  # type: ignore[call-overload]
    )


def _kill(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=10)


# ------------------------------------------------------------------------------- Ctrl-C


@pytest.mark.parametrize(
    ("signum", "status", "word"),
    [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated (SIGTERM)")],
    ids=["SIGINT", "SIGTERM"],
)
def test_ctrl_c_in_a_synchronous_sweep_stores_no_cut_short_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], signum: int, status: int, word: str
) -> None:
    """SIGINT (or SIGTERM, as batch schedulers send) in the middle of a run: that run is not
    recorded (least of all as ok), the sweep exits 130 (143) saying how many runs remain, and
    the same command runs exactly those."""
    f = _sweep_file(tmp_path / "s.toml", LONGER, [0, 1])
    out = tmp_path / "out"
    argv = [*CLI, "sweep", str(f), "--out", str(out), "--scheduler", "synchronous", "--quiet"]
    proc = _spawn(argv)
    try:
        _wait_for(lambda: len(list((out / "runs").glob("*.json"))) >= 1, 60, "the first record")
        time.sleep(0.1)  # into the second run (a run takes about a second)
        proc.send_signal(signum)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        _kill(proc)
    assert proc.returncode == status, (stdout, stderr)
    recs = _records(out)
    assert len(recs) == 1, [r["status"] for r in recs]
    assert all(r["status"] == "ok" and r["summary"]["complete"] for r in recs)  # type: ignore[index]
    assert "2 runs: 1 ok, 0 failed, 1 not run" in stdout
    assert f"anisocov: {word}: 1 of 2 runs not run; the same command resumes" in stderr
    table = pd.read_parquet(out / "results.parquet")
    assert table["complete"].all() and len(table) == 1

    assert main(argv[len(CLI) :]) == 0  # resumed (in this process)
    assert "2 runs: 2 ok, 0 failed, 0 not run (1 run now, 1 found done" in capsys.readouterr().out
    table = pd.read_parquet(out / "results.parquet")
    assert (table["status"] == "ok").all() and table["complete"].all()
    assert (table["t_final"] == 400.0).all()


def test_ctrl_c_on_a_local_cluster_stops_cleanly(tmp_path: Path) -> None:
    """SIGINT to the whole process group, as a terminal sends it: the workers leave it to the
    sweep, which tables the runs done, cancels the rest and exits 130 without tracebacks."""
    # 12 runs of ~2 s: on a loaded machine the 6 half-second runs this test used to start
    # could all finish between the first record and the signal (CI saw exit 0)
    runs = [*LONGER[1:], "simulation.duration=800"]
    f = _sweep_file(tmp_path / "s.toml", runs, list(range(12)))
    out = tmp_path / "out"
    proc = _spawn([*CLI, "sweep", str(f), "--out", str(out), "--workers", "1", "--quiet"])
    try:
        _wait_for(lambda: len(list((out / "runs").glob("*.json"))) >= 1, 60, "the first record")
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=40)
    finally:
        _kill(proc)
    assert proc.returncode == 130, (stdout, stderr)
    done = len(_records(out))
    assert f"12 runs: {done} ok, 0 failed, {12 - done} not run" in stdout, stdout
    assert f"interrupted: {12 - done} of 12 runs not run" in stderr
    assert "Traceback" not in stderr, stderr
    assert all(r["summary"]["complete"] for r in _records(out))  # type: ignore[index]


def test_a_record_of_a_cut_short_ok_run_is_redone(tmp_path: Path) -> None:
    """Records written by versions that stored an interrupted run as ok are run again."""
    spec = {"set": SHORT, "seeds": [0, 1]}
    out = tmp_path / "out"
    sweep(spec, out, scheduler="synchronous")
    rec_path = sorted((out / "runs").glob("*.json"))[0]
    rec = json.loads(rec_path.read_text())
    rec["summary"]["complete"] = False
    rec["summary"]["t_final"] = 1.5
    rec_path.write_text(json.dumps(rec))
    table = sweep(spec, out, scheduler="synchronous")
    assert table.attrs["sweep"]["executed"] == 1 and table.attrs["sweep"]["reused"] == 1
    assert table["complete"].all() and (table["t_final"] == 3.0).all()


# ----------------------------------------------------------------------- a real dask cluster


class Cluster:
    """A `dask scheduler` (and workers) as subprocesses on 127.0.0.1, on free ports."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.procs: list[subprocess.Popen[str]] = []
        file = root / "scheduler.json"
        self.scheduler = self._start(
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(file),
        )
        _wait_for(lambda: file.is_file() and file.stat().st_size > 0, 30, "the scheduler")
        _wait_for(lambda: "address" in file.read_text(), 5, "the scheduler file")
        self.address: str = json.loads(file.read_text())["address"]

    def _start(self, *args: str) -> subprocess.Popen[str]:
        env = {**os.environ, "NUMBA_NUM_THREADS": "1", "DASK_LOGGING__DISTRIBUTED": "error"}
        proc = _spawn([sys.executable, "-m", "dask", *args], env=env)  # = `dask scheduler` ...
        self.procs.append(proc)
        return proc

    def add_worker(self) -> subprocess.Popen[str]:
        return self._start(
            "worker", self.address, "--nthreads", "1", "--no-nanny", "--no-dashboard"
        )

    def wait_for_workers(self, n: int) -> None:
        from distributed import Client

        with Client(self.address, timeout="20s") as client:
            client.wait_for_workers(n, timeout=60)

    def close(self) -> None:
        for proc in reversed(self.procs):
            _kill(proc)


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[Cluster]:
    c = Cluster(tmp_path)
    try:
        yield c
    finally:
        c.close()


def test_losing_the_scheduler_mid_sweep_gives_an_exact_account(
    tmp_path: Path, cluster: Cluster
) -> None:
    cluster.add_worker()
    f = _sweep_file(tmp_path / "s.toml", CLUSTER_RUNS, [0, 1, 2, 3, 4, 5])
    out = tmp_path / "out"
    argv = [*CLI, "sweep", str(f), "--out", str(out), "--scheduler", cluster.address, "--quiet"]
    proc = _spawn(argv)
    try:
        _wait_for(lambda: len(list((out / "runs").glob("*.json"))) >= 1, 60, "the first record")
        os.killpg(cluster.scheduler.pid, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=40)
    finally:
        _kill(proc)
    assert proc.returncode == 1, (stdout, stderr)
    done = len(_records(out))
    assert f"6 runs: {done} ok, 0 failed, {6 - done} not run" in stdout, stdout
    assert "sweep stopped: lost the connection to the scheduler" in stderr, stderr
    assert f"{6 - done} of 6 runs not run; the same command resumes" in stderr
    assert "Traceback" not in stderr
    assert len(pd.read_parquet(out / "results.parquet")) == done


def test_a_cluster_without_workers_stops_the_sweep_after_the_timeout(
    tmp_path: Path, cluster: Cluster
) -> None:
    """No worker at the start: one line, exit 2, nothing written, after --worker-timeout (it
    used to wait silently for ever). The last worker lost mid-sweep: the account, exit 1."""
    f = _sweep_file(tmp_path / "s.toml", CLUSTER_RUNS, [0, 1, 2, 3])
    out = tmp_path / "out"
    argv = [*CLI, "sweep", str(f), "--out", str(out), "--scheduler", cluster.address, "--quiet"]
    started = time.monotonic()
    res = subprocess.run(
        [*argv, "--worker-timeout", "1"], capture_output=True, text=True, timeout=30
    )
    assert res.returncode == 2, res
    assert time.monotonic() - started < 20
    line = _one_error_line(res)
    assert "no worker joined the cluster within 1 s" in line and "--worker-timeout" in line
    assert not out.exists()  # nothing written

    worker = cluster.add_worker()
    cluster.wait_for_workers(1)  # joined: the 1 s below is for its loss only
    proc = _spawn([*argv, "--worker-timeout", "1"])
    try:
        _wait_for(lambda: len(list((out / "runs").glob("*.json"))) >= 1, 60, "the first record")
        os.killpg(worker.pid, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=40)
    finally:
        _kill(proc)
    assert proc.returncode == 1, (stdout, stderr)
    done = len(_records(out))
    assert f"4 runs: {done} ok, 0 failed, {4 - done} not run" in stdout, stdout
    assert "sweep stopped: the cluster has had no workers for 1 s" in stderr, stderr
    assert "Traceback" not in stderr


# ------------------------------------------------------------------------ unwritable --out


def _can_mount_read_only(tmp: Path) -> bool:
    if shutil.which("unshare") is None:
        return False
    probe = tmp / "probe"
    probe.mkdir()
    res = subprocess.run(
        [
            "unshare",
            "-rm",
            "sh",
            "-c",
            f"mount --bind {probe} {probe} && "
            f"mount -o remount,bind,ro {probe} {probe} && ! touch {probe}/x",
        ],
        capture_output=True,
        timeout=10,
    )
    return res.returncode == 0


def test_sweep_into_a_read_only_mount_fails_before_computing(tmp_path: Path) -> None:
    """In a private mount namespace, --out on a read-only bind mount: exit 2, one line, before
    any run (the runs here would take minutes)."""
    if not _can_mount_read_only(tmp_path):
        pytest.skip("no unprivileged mount namespace (unshare -rm) here")
    ro = tmp_path / "ro"
    ro.mkdir()
    f = _sweep_file(tmp_path / "s.toml", ["simulation.duration=600"], list(range(50)))
    for out in (ro, ro / "new"):
        sweep_cmd = " ".join(
            [*CLI, "sweep", str(f), "--out", str(out), "--scheduler", "synchronous"]
        )
        script = f"mount --bind {ro} {ro} && mount -o remount,bind,ro {ro} {ro} && exec {sweep_cmd}"
        started = time.monotonic()
        res = subprocess.run(
            ["unshare", "-rm", "sh", "-c", script], capture_output=True, text=True, timeout=60
        )
        assert res.returncode == 2, res
        assert time.monotonic() - started < 30
        line = _one_error_line(res)
        assert f"--out {out} is not writable: Read-only file system" in line, line
        assert res.stdout == ""
    # a finished sweep on a read-only mount: its report cannot be written, one line
    sweep({"set": SHORT, "seeds": [0]}, ro / "done", scheduler="synchronous")
    report = " ".join([*CLI, "sweep-report", str(ro / "done")])
    script = f"mount --bind {ro} {ro} && mount -o remount,bind,ro {ro} {ro} && exec {report}"
    res = subprocess.run(
        ["unshare", "-rm", "sh", "-c", script], capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 2, res
    line = _one_error_line(res)
    assert f"cannot write the report into {ro / 'done' / 'report'}: Read-only" in line, line


def test_sweep_into_an_unwritable_directory_fails_before_computing(tmp_path: Path) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    # root (CAP_DAC_OVERRIDE) writes there all the same: run the sweep without that capability
    prefix: list[str] = []
    if os.access(locked, os.W_OK):
        assert shutil.which("setpriv"), "root needs util-linux's setpriv to drop CAP_DAC_OVERRIDE"
        prefix = ["setpriv", "--bounding-set", "-dac_override,-dac_read_search"]
    f = _sweep_file(tmp_path / "s.toml", ["simulation.duration=600"], list(range(50)))
    try:
        for out in (locked, locked / "new"):
            res = subprocess.run(
                [*prefix, *CLI, "sweep", str(f), "--out", str(out), "--scheduler", "synchronous"],
                capture_output=True,
                text=True,
                timeout=60,
            )
            assert res.returncode == 2, res
            assert "is not writable: Permission denied" in _one_error_line(res)
    finally:
        locked.chmod(0o700)


# ---------------------------------------------------------------------- corrupt table, modes


@pytest.fixture
def small_sweep(tmp_path: Path) -> Path:
    out = tmp_path / "out"
    spec = {"set": SHORT, "seeds": [0, 1], "vary": {"avoidance.beta": [0.1, 0.9]}}
    sweep(spec, out, scheduler="synchronous")
    return out


@pytest.mark.parametrize("damage", ["garbage", "truncated", "empty"])
@pytest.mark.parametrize("name", ["results.parquet", "curves.parquet"])
def test_report_rebuilds_a_corrupt_table_from_the_records(
    small_sweep: Path,
    name: str,
    damage: str,
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    path = small_sweep / name
    data = path.read_bytes()
    path.write_bytes(
        {"garbage": b"not parquet" * 10, "truncated": data[: len(data) // 2], "empty": b""}[damage]
    )
    assert main(["sweep-report", str(small_sweep)]) == 0
    assert "cannot be read" in caplog.text and "rebuilt from runs/" in caplog.text
    assert capsys.readouterr().out.count("wrote ") == 4
    md = (small_sweep / "report" / "report.md").read_text()
    assert "| beta=0.1 | 2 | 0 |" in md and "| beta=0.9 | 2 | 2 |" in md
    assert (small_sweep / "report" / "covered_fraction_bands.png").is_file()


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_sweep_files_respect_the_umask(tmp_path: Path, umask: int) -> None:
    """One policy for runs and sweeps: 0o666 minus the umask (mkstemp alone gives 0o600). The
    package reads the umask once per process, so the sweep runs in a fresh one that sets it
    before anything is written."""
    out = tmp_path / "out"
    code = (
        f"import os; os.umask({umask:#o}); from anisocov.study.sweep import sweep; "
        f"sweep({{'set': {SHORT!r}, 'seeds': [0]}}, {str(out)!r}, scheduler='synchronous', "
        "keep_results=True)"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)
    files = [p for p in out.rglob("*") if p.is_file()]
    names = {p.name for p in files}
    assert {"sweep.json", "results.parquet", "results.csv", "curves.parquet"} <= names
    assert any(p.parent.name == "runs" for p in files) and any(p.name == "result.nc" for p in files)
    modes = {p.relative_to(out).as_posix(): stat.S_IMODE(p.stat().st_mode) for p in files}
    assert set(modes.values()) == {0o666 & ~umask}, modes
