"""The figures of `anisocov run` drawn by worker processes (`render.FigureWorkers`): the same
pixels as drawn in the calling process, and nothing lost when a worker cannot help."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from anisocov import render
from anisocov.cli import main

FIGURES = ("fig5_coverage.png", "fig6a_distances.png", "fig6b_error.png", "trajectories.png")


def _pixels(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im.convert("RGBA"))


def _run(out: Path, monkeypatch: pytest.MonkeyPatch, workers: bool, *extra: str) -> None:
    # workers for any run length, or never (a run this short would not use them by default)
    monkeypatch.setattr(render, "MIN_STEPS", 0 if workers else 10**9)
    monkeypatch.setattr(render.os, "cpu_count", lambda: 2)
    args = ["run", "paper", "--set", "simulation.duration=20", "--out", str(out), "--quiet"]
    assert main([*args, *extra]) == 0


def test_figures_drawn_by_workers_are_the_figures_drawn_in_process(tmp_path, monkeypatch):
    _run(tmp_path / "workers", monkeypatch, workers=True)
    _run(tmp_path / "here", monkeypatch, workers=False)
    for name in FIGURES:
        a, b = _pixels(tmp_path / "workers" / name), _pixels(tmp_path / "here" / name)
        assert a.shape == b.shape
        assert np.array_equal(a, b), name


def test_a_priority_map_figure_goes_to_a_worker_too(tmp_path, monkeypatch):
    zone = 'priority.presets=[{kind="zone",x0=0.0,y0=0.0,x1=5.0,y1=5.0,level=0.4}]'
    _run(tmp_path / "w", monkeypatch, True, "--set", zone)
    _run(tmp_path / "h", monkeypatch, False, "--set", zone)
    assert np.array_equal(_pixels(tmp_path / "w" / "priority.png"),
                          _pixels(tmp_path / "h" / "priority.png"))  # fmt: skip


def test_a_worker_that_cannot_draw_leaves_its_figures_to_the_caller(tmp_path):
    names = ["montage", "distances", "error", "trajectories"]
    with render.FigureWorkers() as workers:
        here = workers.hand_out(tmp_path / "no-such-result.nc", tmp_path, names)
        drawn, failed = workers.collect()
    assert here == ["distances", "error", "trajectories"]  # not the worker's: drawn meanwhile
    assert drawn == {}
    assert failed == ["montage"]  # handed out, not drawn: the caller draws it after all
    assert not list(tmp_path.glob("*.png"))


def test_the_run_draws_what_the_workers_did_not(tmp_path, monkeypatch):
    class Broken(render.FigureWorkers):
        def __init__(self) -> None:
            super().__init__()
            for proc in self._procs:  # the worker dies before it could draw
                assert proc is not None
                proc.kill()
                proc.wait()

    monkeypatch.setattr(render, "FigureWorkers", Broken)
    _run(tmp_path / "b", monkeypatch, workers=True)
    _run(tmp_path / "h", monkeypatch, workers=False)
    for name in FIGURES:
        assert np.array_equal(_pixels(tmp_path / "b" / name), _pixels(tmp_path / "h" / name))


def test_a_short_run_stops_its_worker_and_draws_in_process(tmp_path, monkeypatch):
    started: list[render.FigureWorkers] = []

    class Seen(render.FigureWorkers):
        def __init__(self) -> None:
            super().__init__()
            started.append(self)

    monkeypatch.setattr(render, "FigureWorkers", Seen)
    _run(tmp_path / "s", monkeypatch, workers=False)  # 400 steps < MIN_STEPS
    assert len(started) == 1 and started[0]._jobs == []
    assert all(p is None for p in started[0]._procs)  # stopped, not left running
    assert all((tmp_path / "s" / name).is_file() for name in FIGURES)


def test_workers_are_used_only_with_a_second_core_and_a_long_enough_run():
    assert render.worth_it(12_000, cpus=2)
    assert not render.worth_it(12_000, cpus=1)
    assert not render.worth_it(render.MIN_STEPS - 1, cpus=16)


def test_closing_ends_workers_that_got_no_job():
    workers = render.FigureWorkers()
    procs = [p for p in workers._procs if p is not None]
    assert procs
    workers.close()
    assert all(p.poll() is not None for p in procs)
