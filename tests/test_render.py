"""The output of `anisocov run` made by its worker process (`render.OutputWorker`): the same
result.nc, summary.json and pixels as made in the calling process, the run itself free of
xarray and matplotlib, and nothing lost or left behind when the worker cannot help."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from anisocov.cli import main
from anisocov.config.loading import load_scenario
from anisocov.sim.result import (
    RunResult,
    build_dataset,
    drop_write_attrs,
    load_result,
    probe_problem,
)
from anisocov.sim.simulation import Simulation
from anisocov.view import render

FIGURES = ("fig5_coverage.png", "fig6a_distances.png", "fig6b_error.png", "trajectories.png")
SHORT = ["--set", "simulation.duration=20"]


def _pixels(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im.convert("RGBA"))


def _run(out: Path, monkeypatch: pytest.MonkeyPatch, worker: bool, *extra: str) -> int:
    # the worker for any run length, or never (a run this short would not use it by default)
    monkeypatch.setattr(render, "MIN_STEPS", 0 if worker else 10**9)
    monkeypatch.setattr(render.os, "cpu_count", lambda: 2)
    return main(["run", "paper", *SHORT, "--out", str(out), "--quiet", *extra])


def _summary(out: Path) -> dict[str, Any]:
    s = json.loads((out / "summary.json").read_text())
    for timing in ("wall_time_s", "phase_times_s"):  # of this run's machine, not its content
        s.pop(timing)
    return s


def _same_output(a: Path, b: Path) -> None:
    ds_a, ds_b = load_result(a), load_result(b)
    ds_a.attrs.pop("wall_time_s", None)
    ds_b.attrs.pop("wall_time_s", None)
    assert drop_write_attrs(ds_a).identical(drop_write_attrs(ds_b))
    assert _summary(a) == _summary(b)
    for name in FIGURES:
        pa, pb = _pixels(a / name), _pixels(b / name)
        assert pa.shape == pb.shape and np.array_equal(pa, pb), name


def _sim(duration: float = 20) -> Simulation:
    return Simulation(load_scenario("paper", [f"simulation.duration={duration}"]), 0, None)


def test_the_worker_writes_and_draws_what_the_run_writes_and_draws_itself(tmp_path, monkeypatch):
    assert _run(tmp_path / "worker", monkeypatch, worker=True) == 0
    assert _run(tmp_path / "here", monkeypatch, worker=False) == 0
    _same_output(tmp_path / "worker", tmp_path / "here")
    phases = json.loads((tmp_path / "worker" / "summary.json").read_text())["phase_times_s"]
    assert list(phases) == ["setup", "simulation", "writing", "figures"]


def test_a_priority_map_figure_is_drawn_by_the_worker_too(tmp_path, monkeypatch):
    zone = 'priority.presets=[{kind="zone",x0=0.0,y0=0.0,x1=5.0,y1=5.0,level=0.4}]'
    assert _run(tmp_path / "w", monkeypatch, True, "--set", zone) == 0
    assert _run(tmp_path / "h", monkeypatch, False, "--set", zone) == 0
    assert np.array_equal(_pixels(tmp_path / "w" / "priority.png"),
                          _pixels(tmp_path / "h" / "priority.png"))  # fmt: skip


def test_the_run_itself_imports_neither_xarray_nor_matplotlib(tmp_path):
    """A run long enough for the worker (MIN_STEPS) leaves xarray, matplotlib and
    scipy.spatial to it: checked in a fresh interpreter, as `anisocov run` starts."""
    out = tmp_path / "r"
    steps = render.MIN_STEPS * 0.05  # the paper's dt
    code = (
        "import sys; from anisocov.cli import main; "
        f"rc = main(['run', 'paper', '--set', 'simulation.duration={steps:g}', "
        f"'--out', {str(out)!r}, '--quiet']); "
        "print(rc, [m for m in ('xarray', 'matplotlib', 'scipy.spatial', 'pandas') "
        "if m in sys.modules])"
    )
    if (os.cpu_count() or 1) < 2:
        pytest.skip("one core: the run writes and draws itself (render.worth_it)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.split("\n")[-2] == "0 []", done.stdout
    assert all((out / name).is_file() for name in ("result.nc", "summary.json", *FIGURES))
    assert load_result(out).attrs["complete"] == 1


def test_a_worker_that_dies_leaves_writing_and_drawing_to_the_run(tmp_path, monkeypatch):
    class Dead(render.OutputWorker):
        def __init__(self) -> None:
            super().__init__()
            assert self.proc is not None
            self.proc.kill()  # it dies before it could do anything
            self.proc.wait()

    monkeypatch.setattr(render, "OutputWorker", Dead)
    assert _run(tmp_path / "d", monkeypatch, worker=True) == 0
    monkeypatch.undo()
    assert _run(tmp_path / "h", monkeypatch, worker=False) == 0
    _same_output(tmp_path / "d", tmp_path / "h")


def test_figures_the_worker_did_not_draw_are_drawn_by_the_run(tmp_path, monkeypatch):
    real = render.OutputWorker.collect

    def collect_then_lose_two(self: render.OutputWorker) -> tuple[dict[str, Path], list[str]]:
        drawn, failed = real(self)
        for name in ("montage", "error"):
            drawn.pop(name).unlink()
        return drawn, [*failed, "montage", "error"]

    monkeypatch.setattr(render.OutputWorker, "collect", collect_then_lose_two)
    assert _run(tmp_path / "f", monkeypatch, worker=True) == 0
    monkeypatch.undo()
    assert _run(tmp_path / "h", monkeypatch, worker=False) == 0
    _same_output(tmp_path / "f", tmp_path / "h")


def test_a_bad_verdict_on_the_output_directory_stops_the_run_and_writes_nothing(
    tmp_path, monkeypatch, capsys
):
    asked: list[bool] = []

    def bad(self: render.OutputWorker, wait: bool) -> tuple[str, str | None]:
        asked.append(wait)
        return ("bad", "--out somewhere is not writable: Read-only file system")

    monkeypatch.setattr(render.OutputWorker, "probe_problem", bad)
    out = tmp_path / "bad"
    assert _run(out, monkeypatch, worker=True) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["anisocov: error: --out somewhere is not writable: Read-only file system"]
    assert asked[0] is False  # seen while the run goes on, at its first progress check
    assert not out.exists() or not any(out.iterdir())


def test_a_verdict_lost_with_its_worker_is_made_by_the_run(tmp_path, monkeypatch):
    made: list[Path] = []
    real = probe_problem

    def counted(rec: Any, out: Path) -> str | None:
        made.append(out)
        return real(rec, out)

    monkeypatch.setattr(render.OutputWorker, "probe_problem", lambda self, wait: ("lost", None))
    monkeypatch.setattr("anisocov.sim.result.probe_problem", counted)
    out = tmp_path / "lost"
    assert _run(out, monkeypatch, worker=True) == 0
    assert made == [out]  # once, here
    assert load_result(out).attrs["complete"] == 1 and (out / "fig5_coverage.png").is_file()


def test_the_workers_probe_says_what_the_runs_own_probe_says(tmp_path):
    """A directory that cannot hold the result (a file's name, so nothing can be created in
    it): the worker's verdict is the in-process one, word for word; a good one is None."""
    sim = _sim()
    blocked = tmp_path / "file"
    blocked.write_text("not a directory")
    good = tmp_path / "good"
    good.mkdir()
    expected = probe_problem(sim.record(), blocked)
    assert expected is not None and "is not writable" in expected
    for where, verdict in ((blocked, ("bad", expected)), (good, ("ok", None))):
        with render.OutputWorker() as worker:
            assert worker.probe(sim.record(), where)
            assert worker.probe_problem(wait=True) == verdict
    assert list(good.iterdir()) == []  # the probe's files are removed again


def test_a_packed_record_makes_the_same_result_files(tmp_path):
    """What travels to the worker (`pack_record`, pickled, `unpack_record`) builds the same
    dataset and summary as the record itself, its trace's lists the same lists; the animation
    frames stay behind (result.nc and summary.json do not hold them)."""
    sim = Simulation(load_scenario("paper", ["simulation.duration=5"]), 0, 0.5)  # with frames
    sim.advance()
    rec = sim.record()
    assert len(rec.frames) > 5
    back = render.unpack_record(pickle.loads(pickle.dumps(render.pack_record(rec))))
    assert drop_write_attrs(build_dataset(back)).identical(drop_write_attrs(build_dataset(rec)))
    assert RunResult.from_record(back).summary == RunResult.from_record(rec).summary
    assert back.trace.time == rec.trace.time and type(back.trace.time[0]) is float
    assert all(np.array_equal(a, b) and a.dtype == b.dtype
               for a, b in zip(back.trace.poses, rec.trace.poses, strict=True))  # fmt: skip
    assert back.frames == [] and back.frame_times == []


def test_a_forked_copy_that_fails_leaves_its_figures_to_the_worker(tmp_path):
    """`render._draw` with a plotting stand-in that fails in the forked copy only: the worker
    draws those figures itself, and the order of the paths is that of the names."""
    parent = os.getpid()

    class Plotting:
        @staticmethod
        def save_figure(ds: Any, name: str, out: Path, dpi: float, fmt: str = "png") -> Path:
            if os.getpid() != parent:
                raise RuntimeError("the copy fails")
            path = out / f"{name}.txt"
            path.write_text(name)
            return path

    names = ["montage", "distances", "error"]
    if not render._can_fork():
        pytest.skip("no fork here (Linux only): the worker draws everything itself")
    paths = render._draw(Plotting, None, tmp_path, names, 150)
    assert paths == [str(tmp_path / f"{n}.txt") for n in names]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{n}.txt" for n in names)


def test_a_forked_copy_draws_its_figures_in_another_process(tmp_path):
    class Plotting:
        @staticmethod
        def save_figure(ds: Any, name: str, out: Path, dpi: float, fmt: str = "png") -> Path:
            path = out / f"{name}.pid"
            path.write_text(str(os.getpid()))
            return path

    if not render._can_fork():
        pytest.skip("no fork here (Linux only): the worker draws everything itself")
    render._draw(Plotting, None, tmp_path, ["montage", "distances", "error"], 150)
    pids = {p.stem: int(p.read_text()) for p in tmp_path.iterdir()}
    assert pids["distances"] == os.getpid()  # the worker draws this
    assert pids["montage"] == pids["error"] != os.getpid()  # while its copy draws these


def test_a_forked_copy_starts_before_the_files_are_written_and_is_ended_when_they_fail(tmp_path):
    """`start_forked` returns at once with the montage drawing in a copy (which waits here on a
    file this process writes later, so it cannot have finished); `stop_forked` ends it before
    it draws anything."""
    gate = tmp_path / "gate"

    class Plotting:
        @staticmethod
        def save_figure(ds: Any, name: str, out: Path, dpi: float, fmt: str = "png") -> Path:
            while not gate.exists():
                time.sleep(0.01)
            path = out / f"{name}.pid"
            path.write_text(str(os.getpid()))
            return path

    if not render._can_fork():
        pytest.skip("no fork here (Linux only): the worker draws everything itself")
    forked = render.start_forked(Plotting, None, tmp_path, ["montage", "distances", "error"], 150)
    assert forked is not None and forked[2] == ["montage", "error"]
    render.stop_forked(forked)
    gate.write_text("")
    with pytest.raises(ProcessLookupError):
        os.kill(forked[0], 0)  # ended and reaped
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gate"]


def test_a_short_run_stops_its_worker_and_writes_in_process(tmp_path, monkeypatch):
    started: list[render.OutputWorker] = []

    class Seen(render.OutputWorker):
        def __init__(self) -> None:
            super().__init__()
            started.append(self)

    monkeypatch.setattr(render, "OutputWorker", Seen)
    assert _run(tmp_path / "s", monkeypatch, worker=False) == 0  # 400 steps < MIN_STEPS
    assert len(started) == 1 and not started[0].alive  # stopped, not left running
    assert started[0].proc is not None and started[0].proc.poll() is not None
    assert all((tmp_path / "s" / name).is_file() for name in FIGURES)


def test_the_worker_is_used_only_with_a_second_core_and_a_long_enough_run():
    assert render.worth_it(12_000, cpus=2)
    assert not render.worth_it(12_000, cpus=1)
    assert not render.worth_it(render.MIN_STEPS - 1, cpus=16)


def test_closing_ends_a_worker_that_got_no_job():
    worker = render.OutputWorker()
    assert worker.proc is not None and worker.alive
    worker.close()
    assert worker.proc.poll() is not None and not worker.alive


def test_the_montage_made_ahead_from_the_initial_record_fits_the_final_result():
    """Issue 27: the worker makes the montage's figure from the run's initial record
    (`_prepare`, while the run simulates); its key (panels, grid extent, panel size) must be
    the finished run's, as read off its dataset (the snapshots recorded, the grid's cells),
    or the montage would be drawn from scratch after all."""
    from anisocov.view import run_figures
    from anisocov.view.drawing import grid_extent

    sim = _sim(duration=20)
    ahead = render._prepare(run_figures, sim.record())
    sim.advance()
    ds = build_dataset(sim.record())
    assert ahead["montage"].key == (ds.sizes["snapshot"], grid_extent(ds), 2.5)
    assert ds.sizes["snapshot"] > 1  # the scenario's snapshots, not the initial record's one
