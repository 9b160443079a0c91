"""`anisocov run` under faults (issue 11): output that cannot be written is found before the run,
a result that cannot be written at the end is kept elsewhere, damaged checkpoints are refused,
SIGTERM stops a run like Ctrl-C, two runs cannot share a directory, and nothing stale or
mismatched is left beside a result."""

from __future__ import annotations

import contextlib
import json
import os
import pickle
import shlex
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from anisocov import load_result, load_scenario
from anisocov.cli import main
from anisocov.sim.checkpoint import (
    CHECKPOINT_NAME,
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
)
from anisocov.sim.result import drop_write_attrs
from anisocov.sim.simulation import Simulation

TINY = ["domain.cell=0.5", "simulation.duration=3"]
TINY_ARGS = [a for kv in TINY for a in ("--set", kv)] + ["--quiet"]


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("anisocov: error: "), err
    return lines[0]


@pytest.fixture
def no_simulation(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make any attempt to simulate fail the test: the refusal must come before the run."""

    def run(self: Simulation, *a: object, **k: object) -> None:
        raise AssertionError("the run started")

    monkeypatch.setattr(Simulation, "run", run)
    monkeypatch.setattr(Simulation, "advance", run)  # what `anisocov run` calls


@contextlib.contextmanager
def _tmpfs(path: Path, options: str) -> Iterator[Path]:
    """A real tmpfs mounted at path (root only); skips the test where mounting is not allowed."""
    path.mkdir()
    try:
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)],
            capture_output=True,
            check=False,
        )
    except FileNotFoundError:
        pytest.skip("no mount command here")
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


# ------------------------------------------------------------ fail before computing


def test_unstorable_seed_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_simulation: None
) -> None:
    out = tmp_path / "run"
    rc = main(["run", "paper", *TINY_ARGS, "--seed", "99999999999999999999999", "--out", str(out)])
    assert rc == 2
    line = _one_error_line(capsys)
    assert "--seed must be at most 2**63 - 1" in line and "99999999999999999999999" in line
    assert not out.exists()


def test_largest_storable_seed_is_stored(tmp_path: Path) -> None:
    out = tmp_path / "run"
    seed = 2**63 - 1
    assert main(["run", "paper", *TINY_ARGS, "--no-figures", "--seed", str(seed),
                 "--out", str(out)]) == 0  # fmt: skip
    assert load_result(out).attrs["seed"] == seed


def test_read_only_out_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_simulation: None
) -> None:
    if os.geteuid() == 0:
        ro = _tmpfs(tmp_path / "ro", "ro,size=1m")
    else:
        ro = contextlib.nullcontext(tmp_path / "ro")
        (tmp_path / "ro").mkdir()
        (tmp_path / "ro").chmod(0o555)
    with ro as mount:
        for out in (mount, mount / "new"):
            assert main(["run", "paper", *TINY_ARGS, "--out", str(out)]) == 2
            line = _one_error_line(capsys)
            assert f"--out {out} is not writable" in line, line


def test_full_out_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_simulation: None
) -> None:
    with _tmpfs(tmp_path / "small", "size=1m") as mount:
        out = mount / "run"
        assert main(["run", "paper", *TINY_ARGS, "--out", str(out)]) == 2
        line = _one_error_line(capsys)
        assert "MB free; this run may write up to" in line, line
        assert not out.exists(), "the probe leaves nothing"


def test_too_little_free_space_is_refused_before_the_run(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    no_simulation: None,
) -> None:
    """The same check where no tmpfs can be mounted: the free space reported is too small."""
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(2**30, 2**30 - 2**20, 2**20))
    out = tmp_path / "run"
    assert main(["run", "paper", *TINY_ARGS, "--out", str(out)]) == 2
    assert "has 1.0 MB free; this run may write up to" in _one_error_line(capsys)
    assert not out.exists()


def test_write_failure_at_the_end_keeps_the_result(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The disk fills up during the run (a real ENOSPC): the finished result goes to a rescue
    directory, the message says where, and it equals the result of an undisturbed run."""
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    monkeypatch.setattr("anisocov.study.run_checks.SPACE_MARGIN", 0)  # let it start on a small disk
    real_step = Simulation.step
    with _tmpfs(tmp_path / "small", "size=2m") as mount:

        def step_then_fill(self: Simulation) -> None:
            real_step(self)
            if self.step_index == 10:
                with open(mount / "filler", "wb") as f, contextlib.suppress(OSError):
                    while True:
                        f.write(b"x" * 65536)
                        f.flush()

        monkeypatch.setattr(Simulation, "step", step_then_fill)
        out = mount / "run"
        rc = main(["run", "paper", *TINY_ARGS, "--no-figures", "--out", str(out)])
        monkeypatch.setattr(Simulation, "step", real_step)
        err = capsys.readouterr().err
        assert rc == 1, err
        assert f"could not write to {out}" in err and "; 0.0 MB free there" in err
        rescue = Path(err.split("is kept in ")[1].split()[0].rstrip(";"))
        assert rescue.parent == tmp_path and rescue.name.startswith("anisocov-rescue-")
        assert not list(out.glob(".*.tmp")), "a failed write leaves no temporary file"
    full = Simulation(load_scenario("paper", TINY), 0).run()
    xr.testing.assert_identical(
        drop_write_attrs(load_result(rescue)), drop_write_attrs(full.dataset)
    )
    assert json.loads((rescue / "summary.json").read_text())["complete"] is True


def test_interrupted_run_that_cannot_write_keeps_a_resumable_checkpoint(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from anisocov.sim.result import RunResult

    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    out = tmp_path / "run"
    real_save = RunResult.save

    def save_not_into_out(self: RunResult, outdir: str | Path) -> tuple[Path, Path]:
        if Path(outdir) == out:
            raise OSError(28, "No space left on device")
        return real_save(self, outdir)

    monkeypatch.setattr(RunResult, "save", save_not_into_out)
    _interrupt_at(monkeypatch, 20, ["run", "paper", *TINY_ARGS, "--no-figures", "--out", str(out)])
    err = capsys.readouterr().err
    assert "No space left on device" in err and "(complete = false) is kept in" in err
    rescue = Path(err.split("continue with: anisocov run --resume ")[1].split()[0])
    assert main(["run", "--resume", str(rescue), "--quiet"]) == 0
    full = Simulation(load_scenario("paper", TINY), 0).run()
    xr.testing.assert_identical(
        drop_write_attrs(load_result(rescue)), drop_write_attrs(full.dataset)
    )
    resumed_by = shlex.join(["anisocov", "run", "--resume", str(rescue), "--quiet"])
    assert load_result(rescue).attrs["history"].split(": ", 1)[1].startswith(resumed_by + " (")


# ------------------------------------------------------------ checkpoints


def _checkpoint_bytes(tmp_path: Path) -> bytes:
    sim = Simulation(load_scenario("paper", [*TINY, "simulation.duration=1"]), 3)
    sim.run()  # some record, Q and generator state
    save_checkpoint(sim, tmp_path / "good")
    return (tmp_path / "good" / CHECKPOINT_NAME).read_bytes()


def test_every_bit_flipped_checkpoint_is_refused(tmp_path: Path) -> None:
    """200 seeded single-bit flips anywhere in the file: each load raises CheckpointError (the
    old format loaded in 171 of 200 trials); none resumes."""
    good = _checkpoint_bytes(tmp_path)
    load_checkpoint(tmp_path / "good")  # the intact file loads
    rng = np.random.default_rng(11)
    bad = tmp_path / "bad"
    bad.mkdir()
    flips = rng.integers(0, 8 * len(good), 200)
    flips[:3] = [0, 8 * len(good) - 1, 8 * 30]  # first and last bit, inside the header
    for bit in flips:
        data = bytearray(good)
        data[bit // 8] ^= 1 << (bit % 8)
        (bad / CHECKPOINT_NAME).write_bytes(bytes(data))
        with pytest.raises(CheckpointError, match="not a readable anisocov checkpoint"):
            load_checkpoint(bad)
    for cut in (0, 10, len(good) // 2, len(good) - 1):
        (bad / CHECKPOINT_NAME).write_bytes(good[:cut])
        with pytest.raises(CheckpointError):
            load_checkpoint(bad)


def test_bit_flipped_checkpoint_exits_2_and_resumes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], request: pytest.FixtureRequest
) -> None:
    good = _checkpoint_bytes(tmp_path)
    request.getfixturevalue("no_simulation")
    rng = np.random.default_rng(12)
    run = tmp_path / "run"
    run.mkdir()
    for bit in rng.integers(0, 8 * len(good), 20):
        data = bytearray(good)
        data[bit // 8] ^= 1 << (bit % 8)
        (run / CHECKPOINT_NAME).write_bytes(bytes(data))
        assert main(["run", "--resume", str(run), "--quiet"]) == 2
        assert "not a readable anisocov checkpoint" in _one_error_line(capsys)
        assert sorted(p.name for p in run.iterdir()) == [CHECKPOINT_NAME]


class _Evil:
    def __reduce__(self) -> tuple[object, tuple[str]]:
        return (os.system, ("touch pwned",))


def test_checkpoint_with_valid_checksum_may_not_name_other_code(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A file with a correct digest (written on purpose) still cannot run arbitrary code, and a
    scenario that does not match the header's scenario hash is refused."""
    import anisocov.sim.checkpoint as ck

    monkeypatch.chdir(tmp_path)
    sim = Simulation(load_scenario("paper", TINY), 3)
    real_dumps = pickle.dumps
    monkeypatch.setattr(ck.pickle, "dumps", lambda obj, protocol: real_dumps(_Evil(), protocol))
    data = ck.encode_checkpoint(sim)
    monkeypatch.setattr(ck.pickle, "dumps", real_dumps)
    with pytest.raises(CheckpointError, match=r"may not name (posix|os)\.system"):
        ck.decode_checkpoint(data)
    assert not (tmp_path / "pwned").exists()

    other = Simulation(load_scenario("paper", [*TINY, "coverage.k_u=2.0"]), 3)
    monkeypatch.setattr(ck, "scenario_digest", lambda s: "0" * 64)
    forged = ck.encode_checkpoint(other)
    monkeypatch.undo()
    with pytest.raises(CheckpointError, match="scenario hash"):
        ck.decode_checkpoint(forged)


def _spawn(*argv: str, **env: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "anisocov.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "MPLBACKEND": "Agg", **env},
    )


def _wait_for(path: Path, proc: subprocess.Popen[str], timeout: float = 60) -> None:
    end = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < end, f"{path} did not appear"
        time.sleep(0.01)


def test_sigterm_stops_a_run_like_ctrl_c(tmp_path: Path) -> None:
    """A real SIGTERM to a real `anisocov run`: partial result (complete = false), a checkpoint
    of the state it stopped at, exit 143."""
    out = tmp_path / "run"
    long = ["--set", "domain.cell=0.5", "--set", "simulation.duration=150"]
    proc = _spawn("run", "paper", *long, "--quiet", "--no-figures", "--checkpoint-every", "1",
                  "--out", str(out))  # fmt: skip
    _wait_for(out / CHECKPOINT_NAME, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "interrupted at t = " in err and f"anisocov run --resume {out}" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and 0 < summary["t_final"] < 150
    sim = load_checkpoint(out)
    assert sim.step_index * sim.dt == pytest.approx(summary["t_final"])
    assert not (out / ".anisocov.lock").exists()
    # resuming it is what test_resume_keeps_the_runs_no_figures and test_checkpoint.py do


def test_two_runs_into_one_new_out_one_is_refused(tmp_path: Path) -> None:
    """Two real processes start into the same new --out at once: one takes the directory, the
    other exits 2 with one line, and the winner's files are its own."""
    out = tmp_path / "run"
    argv = ["run", "paper", "--set", "domain.cell=0.5", "--set", "simulation.duration=400",
            "--quiet", "--no-figures", "--checkpoint-every", "1", "--out", str(out)]  # fmt: skip
    a, b = _spawn(*argv, "--seed", "1"), _spawn(*argv, "--seed", "2")
    end = time.monotonic() + 120
    while a.poll() is None and b.poll() is None:
        assert time.monotonic() < end
        time.sleep(0.02)
    loser, winner = (a, b) if a.poll() is not None else (b, a)
    _, err = loser.communicate()
    assert loser.returncode == 2, err
    lines = err.splitlines()
    assert len(lines) == 1 and f"--out {out} is in use by another anisocov run" in lines[0]
    _wait_for(out / CHECKPOINT_NAME, winner)  # the winner is running
    winner.send_signal(signal.SIGTERM)  # no need to wait for the whole run
    _, err = winner.communicate(timeout=60)
    assert winner.returncode == 143, err
    seed = 1 if winner is a else 2
    assert json.loads((out / "summary.json").read_text())["seed"] == seed


def test_a_locked_out_is_refused_for_runs_and_resumes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """While another process holds the directory's lock, neither a new run nor a resume may
    write there; once it is released (the holder ended), the resume goes ahead."""
    import fcntl

    out = tmp_path / "run"
    _interrupt_at(monkeypatch, 20, ["run", "paper", *TINY_ARGS, "--no-figures", "--out", str(out)])
    capsys.readouterr()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, sys, time; f = open(sys.argv[1], 'w'); "
         "fcntl.flock(f, fcntl.LOCK_EX); print('locked', flush=True); time.sleep(60)",
         str(out / ".anisocov.lock")],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "locked\n"
        for argv in (["run", "--resume", str(out)], ["run", "paper", "--overwrite", "--out",
                                                     str(out)]):  # fmt: skip
            assert main([*argv, "--quiet"]) == 2
            assert "is in use by another anisocov run" in _one_error_line(capsys)
    finally:
        holder.kill()
        holder.communicate()
    with open(out / ".anisocov.lock") as f:  # a dead holder's lock is free
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    assert main(["run", "--resume", str(out), "--quiet"]) == 0
    assert not (out / ".anisocov.lock").exists()


def test_sigterm_before_the_step_loop_exits_143_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """SIGTERM while the run is being set up unwinds like Ctrl-C: exit 143, no --out."""
    real_init = Simulation.__init__

    def init_then_sigterm(self: Simulation, *a: object, **k: object) -> None:
        real_init(self, *a, **k)  # type: ignore[arg-type]
        os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(Simulation, "__init__", init_then_sigterm)
    out = tmp_path / "run"
    assert main(["run", "paper", *TINY_ARGS, "--out", str(out)]) == 143
    assert capsys.readouterr().err == "anisocov: terminated (SIGTERM)\n"
    assert not out.exists()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL, "main restores the handler"


def test_resume_removes_leftover_temporary_files(tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "run"
    _interrupt_at(monkeypatch, 20, ["run", "paper", *TINY_ARGS, "--no-figures", "--out", str(out)])
    leftovers = [".result.nc.abc123.tmp", ".summary.json.x.tmp", f".{CHECKPOINT_NAME}.q.tmp"]
    for name in [*leftovers, ".mine.tmp"]:
        (out / name).write_bytes(b"half written")
    assert main(["run", "--resume", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [".mine.tmp", "result.nc", "summary.json"]


# ------------------------------------------------------------ stale or mismatched output


def _interrupt_at(monkeypatch: pytest.MonkeyPatch, step: int, argv: list[str]) -> None:
    """Run main(argv) with a real SIGINT delivered after `step` steps; expect exit 130."""
    real_step = Simulation.step

    def step_then_ctrl_c(self: Simulation) -> None:
        real_step(self)
        if self.step_index == step:
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(Simulation, "step", step_then_ctrl_c)
    try:
        assert main(argv) == 130
    finally:
        monkeypatch.setattr(Simulation, "step", real_step)


def test_overwrite_removes_the_previous_runs_outputs(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["run", "paper", *TINY_ARGS, "--out", str(out)]) == 0
    assert len(list(out.glob("*.png"))) == 4
    (out / "notes.txt").write_text("mine")
    argv = ["run", "paper", *TINY_ARGS, "--no-figures", "--overwrite", "--seed", "5"]
    assert main([*argv, "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "result.nc", "summary.json"]
    assert load_result(out).attrs["seed"] == 5


def test_resume_keeps_the_runs_no_figures(tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "run"
    _interrupt_at(monkeypatch, 20, ["run", "paper", *TINY_ARGS, "--no-figures", "--out", str(out)])
    assert main(["run", "--resume", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["result.nc", "summary.json"]


def test_wall_time_counts_every_segment(tmp_path: Path, monkeypatch) -> None:
    """A run killed after a periodic checkpoint and resumed reports the wall time of both
    segments (the checkpoint used to hold 0 s for the first)."""
    real_step = Simulation.step

    def slow_step(self: Simulation) -> None:
        real_step(self)
        time.sleep(0.005)

    class Crash(Exception):
        pass

    def crash(s: Simulation) -> None:
        save_checkpoint(s, tmp_path)
        raise Crash

    monkeypatch.setattr(Simulation, "step", slow_step)
    sim = Simulation(load_scenario("paper", TINY), 0)
    with pytest.raises(Crash):
        sim.run(checkpoint=crash, checkpoint_every=1.0)  # 20 steps, >= 0.1 s
    resumed = load_checkpoint(tmp_path)
    assert resumed.wall_time >= 0.1
    result = resumed.run()  # 40 more steps, >= 0.2 s
    assert result.summary["wall_time_s"] >= 0.3


# ------------------------------------------------------------ one-line refusals


def test_plot_of_a_netcdf_that_is_no_anisocov_result_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    nc = tmp_path / "other.nc"
    xr.Dataset({"a": ("t", np.arange(3.0))}).to_netcdf(nc)
    assert main(["plot", str(nc)]) == 2
    assert f"{nc} is not an anisocov result" in _one_error_line(capsys)


def test_plot_out_that_is_a_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    out = tmp_path / "run"
    assert main(["run", "paper", *TINY_ARGS, "--no-figures", "--out", str(out)]) == 0
    capsys.readouterr()
    target = tmp_path / "figure.png"
    target.write_bytes(b"")
    assert main(["plot", str(out), "--out", str(target)]) == 2
    assert "is not a directory" in _one_error_line(capsys)


@pytest.mark.parametrize("value", ["inf", "-inf", "nan", "0", "-1"])
def test_checkpoint_every_must_be_finite_and_positive(
    value: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert main(["run", "paper", *TINY_ARGS, f"--checkpoint-every={value}", "--out", str(out)]) == 2
    assert "--checkpoint-every must be a finite number > 0" in _one_error_line(capsys)
    assert not out.exists()


@pytest.mark.parametrize("command", ["run", "validate", "show"])
def test_a_directory_is_not_a_scenario_file(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main([command, "."]) == 2
    assert "'.' is a directory, not a scenario file" in _one_error_line(capsys)


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    from anisocov import __version__

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"anisocov {__version__}"


def test_a_cold_kernel_cache_is_announced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """With an empty numba cache the run says it compiles before the first compiled call (the
    bar used to sit at 0 % for seconds); once the kernels are cached it says nothing."""
    proc = _spawn("run", "paper", *TINY_ARGS, "--no-figures", "--out", str(tmp_path / "a"),
                  NUMBA_CACHE_DIR=str(tmp_path / "cache"))  # fmt: skip
    assert proc.stderr is not None
    line = proc.stderr.readline()
    proc.kill()  # no need to wait for the compilation
    proc.communicate()
    assert line.startswith("anisocov: compiling kernels (once"), line
    for name in ("b", "c"):  # the first may compile (and cache), the second must not
        capsys.readouterr()
        assert (
            main(["run", "paper", *TINY_ARGS, "--no-figures", "--out", str(tmp_path / name)]) == 0
        )
    assert "compiling" not in capsys.readouterr().err


def test_animation_frames_count_against_the_snapshot_limit(tmp_path: Path) -> None:
    """--animate keeps ~200 coverage frames: they are checked against limits.max_snapshot_cells
    before the run (15 snapshots of the 22,500-cell grid fit in 10^6 cells, 201 frames do not)."""
    base = ["run", "paper", "--set", "limits.max_snapshot_cells=1000000", "--no-figures"]
    code = main([*base, "--animate", "--out", str(tmp_path / "a")])
    assert code == 2
    assert not (tmp_path / "a").exists()
    assert main([*base, "--set", "simulation.duration=1", "--out", str(tmp_path / "b")]) == 0
