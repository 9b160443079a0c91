"""The run service (`anisocov.study.runner`, issue 25): `anisocov.run(..., out=DIR)` writes
what `anisocov run --out DIR` writes, with the same checks, lock, rescue and checkpoints, and
the command line only parses and prints."""

from __future__ import annotations

import ast
import contextlib
import json
import os
import signal
from pathlib import Path

import pytest
import xarray as xr

import anisocov
from anisocov.cli import main
from anisocov.config.sections import ScenarioError
from anisocov.io.outdir import LOCK_NAME, OutdirError, lock_outdir
from anisocov.sim.checkpoint import CHECKPOINT_NAME
from anisocov.sim.result import RunResult
from anisocov.sim.simulation import Simulation, SimulationError
from anisocov.study.run_checks import RunRefused
from anisocov.study.runner import ResultNotWritten

TINY = ["domain.cell=0.5", "simulation.duration=3"]
TINY_ARGS = [a for kv in TINY for a in ("--set", kv)] + ["--quiet"]
CLI = Path(anisocov.__file__).parent / "cli"


def _same(a: xr.Dataset, b: xr.Dataset) -> None:
    """The same variables and values (NaN equal to NaN); the attributes hold the wall time."""
    xr.testing.assert_equal(a, b)


def test_run_with_out_writes_what_the_command_writes(tmp_path: Path) -> None:
    api, cli = tmp_path / "api", tmp_path / "cli"
    res = anisocov.run("paper", seed=3, overrides=TINY, out=api)
    assert main(["run", "paper", *TINY_ARGS, "--seed", "3", "--out", str(cli)]) == 0
    assert isinstance(res, RunResult) and res.summary["complete"] is True
    assert sorted(p.name for p in api.iterdir()) == sorted(p.name for p in cli.iterdir())
    assert len(list(api.glob("*.png"))) == 4
    written = anisocov.load_result(api)
    _same(written, anisocov.load_result(cli))
    _same(written, anisocov.run("paper", 3, TINY).dataset)
    summary = json.loads((api / "summary.json").read_text())
    assert list(summary["phase_times_s"]) == ["setup", "simulation", "writing", "figures"]
    assert not (api / LOCK_NAME).exists()  # the lock goes with the run


def test_run_with_out_and_no_figures_writes_the_data_files_only(tmp_path: Path) -> None:
    anisocov.run("paper", overrides=TINY, out=tmp_path / "r", figures=False)
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == ["result.nc", "summary.json"]


def test_run_with_out_refuses_what_the_command_refuses(tmp_path: Path) -> None:
    out = tmp_path / "r"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutdirError, match="is not empty; choose a new directory"):
        anisocov.run("paper", overrides=TINY, out=out)
    anisocov.run("paper", overrides=TINY, out=out, overwrite=True, figures=False)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "result.nc", "summary.json"]
    with pytest.raises(RunRefused, match="--seed must be >= 0, got -1"):
        anisocov.run("paper", seed=-1, overrides=TINY, out=tmp_path / "s")
    with pytest.raises(RunRefused, match="checkpoint_every write into a directory"):
        anisocov.run("paper", overrides=TINY, checkpoint_every=1.0)
    with pytest.raises(ScenarioError):
        anisocov.run("paper", overrides=["no.such=1"], out=tmp_path / "t")
    assert not (tmp_path / "s").exists() and not (tmp_path / "t").exists()


def test_run_with_out_is_refused_while_another_holds_the_directory(tmp_path: Path) -> None:
    out = tmp_path / "r"
    with contextlib.ExitStack() as stack:
        lock_outdir(out, stack)
        with pytest.raises(OutdirError, match="is in use by another anisocov run"):
            anisocov.run("paper", overrides=TINY, out=out)
    anisocov.run("paper", overrides=TINY, out=out, figures=False)  # free again


def _ctrl_c_at(monkeypatch: pytest.MonkeyPatch, step: int) -> None:
    real_step = Simulation.step

    def step_then_ctrl_c(self: Simulation) -> None:
        real_step(self)
        if self.step_index == step:
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(Simulation, "step", step_then_ctrl_c)


def test_an_interrupted_run_writes_a_checkpoint_and_resumes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "r"
    _ctrl_c_at(monkeypatch, 20)
    partial = anisocov.run("paper", overrides=TINY, out=out, figures=False)
    monkeypatch.undo()
    assert partial.summary["complete"] is False and (out / CHECKPOINT_NAME).is_file()
    with pytest.raises(RunRefused, match="resume takes no scenario"):
        anisocov.run("crowded", resume=out)
    done = anisocov.run(resume=out)
    assert done.summary["complete"] is True and not (out / CHECKPOINT_NAME).exists()
    full = anisocov.run("paper", overrides=TINY)
    _same(anisocov.load_result(out), full.dataset)


def test_a_result_that_cannot_be_written_is_rescued_and_raised(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    out = tmp_path / "r"
    real_save = RunResult.save

    def save_not_into_out(self: RunResult, outdir: str | Path) -> tuple[Path, Path]:
        if Path(outdir) == out:
            raise OSError(28, "No space left on device")
        return real_save(self, outdir)

    monkeypatch.setattr(RunResult, "save", save_not_into_out)
    with pytest.raises(ResultNotWritten, match="No space left on device") as info:
        anisocov.run("paper", overrides=TINY, out=out, figures=False)
    rescued = info.value.rescued
    assert rescued is not None and rescued.where is not None
    assert rescued.where.name.startswith("anisocov-rescue-")
    _same(anisocov.load_result(rescued.where), info.value.result.dataset)


def test_a_failing_run_writes_its_partial_result_then_raises(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_step = Simulation.step

    def step_then_fail(self: Simulation) -> None:
        real_step(self)
        if self.step_index == 10:
            raise SimulationError("the state is not finite")

    monkeypatch.setattr(Simulation, "step", step_then_fail)
    out = tmp_path / "r"
    with pytest.raises(SimulationError, match="not finite"):
        anisocov.run("paper", overrides=TINY, out=out)
    assert json.loads((out / "summary.json").read_text())["complete"] is False


def test_the_command_line_holds_no_run_service() -> None:
    """Locking, probing, rescue, checkpoints and disk estimates live in the library: no module
    of the command line calls them (it parses and prints)."""
    service = {"lock_outdir", "probe_problem", "save_checkpoint", "read_checkpoint", "mkdtemp",
               "disk_usage", "write_or_rescue", "check_outdir", "Simulation"}  # fmt: skip
    called = set()
    for path in CLI.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call):
                called.add(ast.unparse(node.func).rpartition(".")[2])
    assert "execute_run" in called and "prepare_run" in called
    assert called & service == set()
