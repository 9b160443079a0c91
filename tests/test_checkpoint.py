"""Data is never lost: checkpoints resume exactly, interrupted runs save a marked partial result,
and result files are written atomically."""

from __future__ import annotations

import json
import os
import signal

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
from anisocov.sim.result import drop_write_attrs, write_dataset_atomic
from anisocov.sim.simulation import Simulation

SHORT = ["domain.cell=0.25", "simulation.duration=12", "supervisor.check_period=4",
         "supervisor.stall_rate=0.5"]  # fmt: skip


def test_resumed_run_equals_uninterrupted(tmp_path):
    scn = load_scenario("paper", SHORT)
    full = Simulation(scn, 4).run()

    sim = Simulation(scn, 4)
    saved: list[int] = []

    def ck(s: Simulation) -> None:
        save_checkpoint(s, tmp_path)
        saved.append(s.step_index)

    # stop the first run right after its first checkpoint, as a crash would
    class Stop(Exception):
        pass

    def ck_then_crash(s: Simulation) -> None:
        ck(s)
        raise Stop

    with pytest.raises(Stop):
        sim.run(checkpoint=ck_then_crash, checkpoint_every=5.0)
    assert saved == [100]
    resumed = load_checkpoint(tmp_path).run()
    xr.testing.assert_identical(drop_write_attrs(resumed.dataset), drop_write_attrs(full.dataset))
    a = {k: v for k, v in resumed.summary.items() if k != "wall_time_s"}
    b = {k: v for k, v in full.summary.items() if k != "wall_time_s"}
    assert a == b
    assert full.summary["supervisor_activations"], "the run should exercise the supervisor"


def test_cli_checkpoint_and_resume(tmp_path):
    out_a, out_b = tmp_path / "a", tmp_path / "b"
    common = [a for kv in SHORT for a in ("--set", kv)] + ["--quiet", "--no-figures"]
    assert main(["run", "paper", "--out", str(out_a), *common]) == 0
    assert main(["run", "paper", "--out", str(out_b), "--checkpoint-every", "3", *common]) == 0
    assert not (out_b / CHECKPOINT_NAME).exists(), "a finished run removes its checkpoint"
    xr.testing.assert_identical(
        drop_write_attrs(load_result(out_a)), drop_write_attrs(load_result(out_b))
    )


def test_interrupted_run_saves_partial_result_and_resumes(tmp_path, monkeypatch):
    """SIGINT during `anisocov run` ends it at a step boundary with a complete = false result
    and a checkpoint; `--resume` then finishes the same run."""
    out = tmp_path / "run"
    args = ["run", "paper", "--out", str(out), "--quiet", "--no-figures",
            "--set", "domain.cell=0.25", "--set", "simulation.duration=60"]  # fmt: skip
    real_step = Simulation.step

    def step_then_ctrl_c(self: Simulation) -> None:
        real_step(self)
        if self.step_index == 300:  # a real SIGINT, delivered in the middle of the run
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(Simulation, "step", step_then_ctrl_c)
    code = main(args)
    monkeypatch.setattr(Simulation, "step", real_step)
    assert code == 130
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False
    assert summary["t_final"] == pytest.approx(15.0)  # stopped right after step 300
    ds = load_result(out)
    assert ds.attrs["complete"] == 0
    assert np.all(np.isfinite(ds["pos_x"].values))
    assert (out / CHECKPOINT_NAME).exists()
    assert main(["run", "--resume", str(out), "--quiet", "--no-figures"]) == 0
    done = json.loads((out / "summary.json").read_text())
    assert done["complete"] is True and done["t_final"] == 60
    full = Simulation(load_scenario("paper", ["domain.cell=0.25", "simulation.duration=60"]),
                      0).run()  # fmt: skip
    xr.testing.assert_identical(drop_write_attrs(load_result(out)), drop_write_attrs(full.dataset))


def test_bad_checkpoint_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path)
    (tmp_path / CHECKPOINT_NAME).write_bytes(b"not a pickle")
    assert main(["run", "--resume", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a readable anisocov checkpoint" in err


def test_atomic_write_leaves_old_file_on_failure(tmp_path):
    """A write that fails half-way leaves the previous complete file and no temporary."""
    path = tmp_path / "result.nc"
    good = xr.Dataset({"a": ("t", np.arange(3.0))})
    write_dataset_atomic(good, path)

    class Boom(xr.Dataset):
        __slots__ = ()

        def to_netcdf(self, *a, **k):  # type: ignore[override]
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_dataset_atomic(Boom({"a": ("t", np.arange(5.0))}), path)
    xr.testing.assert_identical(load_result(path), good)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.nc"]
