"""The figures of `anisocov run` drawn in worker processes that warm up during the simulation.

Importing matplotlib and drawing the four figures of a run (`plotting.save_figures`) takes about
as long as the paper's 600 s simulation itself, on one core. The simulation of a small team
uses one core too, so `anisocov run` starts `FigureWorkers` first thing, before its own imports:
each worker is a fresh Python process (``python -m anisocov.render``) that imports matplotlib,
xarray and `plotting` on the second core while the first imports, sets up and simulates, then
waits for the saved result.nc.
After the result is written, the worker draws the Fig. 5 montage (half of the drawing) while
the run draws the other figures, reading the file that `anisocov plot` would read
(`result.load_result`), so the PNGs are the ones `plotting.save_figures` draws from that file,
pixel for pixel (tests/test_render.py).

Nothing is lost when a worker cannot help: a worker that failed to start, died, or reported an
error leaves its figures to the calling process, which draws them with `save_figures` as
before (a genuine plotting error then surfaces there, as it always did). A worker ignores Ctrl-C
(the run in the parent decides what an interrupt means) and is stopped when the run ends (or
turns out too short to need it), so it never outlives the run.

Protocol (one JSON line each way): the worker prints {"ready": true} once its imports are done;
it reads {"result": path, "out": dir, "figures": [names], "dpi": dpi} and draws the figures
named (keys of `plotting.FIGURE_FILES`), then prints {"paths": [...]} or {"error": text}.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

#: The figures each worker draws: one worker, the Fig. 5 montage (about half of the drawing);
#: the run draws the others meanwhile. A second worker would import during the simulation too,
#: and on two cores three busy processes slowed the simulation by 75 % (1.3 -> 2.3 s).
GROUPS: tuple[tuple[str, ...], ...] = (("montage",),)
#: Runs shorter than this many steps draw in the calling process: the workers would not finish
#: their imports before the simulation ends, so they would only add processes.
MIN_STEPS = 2000


def worth_it(n_steps: int, cpus: int | None = None) -> bool:
    """Whether a run of `n_steps` should draw its figures in workers: a second core, and a
    simulation long enough (`MIN_STEPS`) to hide the workers' imports."""
    cpus = os.cpu_count() if cpus is None else cpus
    return (cpus or 1) >= 2 and n_steps >= MIN_STEPS


def _package_root() -> str:
    """The directory holding this `anisocov` package (the workers import the same code)."""
    return str(Path(__file__).resolve().parent.parent)


class FigureWorkers:
    """Worker processes, one per group of figures, started now; `hand_out`, then `collect`.

    groups: the figure names of each worker (default `GROUPS`). The workers are started at
    once and import in the background; `close()` (also on exit of a ``with`` block) ends any
    that are still running.
    """

    def __init__(self, groups: Sequence[Sequence[str]] = GROUPS) -> None:
        self.groups = [tuple(g) for g in groups]
        env = dict(os.environ)
        env["MPLBACKEND"] = "Agg"
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (_package_root(), env.get("PYTHONPATH", "")) if p
        )
        self._procs: list[subprocess.Popen[str] | None] = []
        self._jobs: list[tuple[subprocess.Popen[str], list[str]]] = []
        for _ in self.groups:
            try:
                proc: subprocess.Popen[str] | None = subprocess.Popen(
                    [sys.executable, "-m", "anisocov.render"],
                    stdin=subprocess.PIPE,
                    stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE,
                    text=True,
                    env=env,
                )
            except OSError:  # no process could be started: the caller draws everything
                proc = None
            self._procs.append(proc)

    def __enter__(self) -> FigureWorkers:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def hand_out(
        self, result: Path, out: Path, figures: Sequence[str], dpi: float = 150
    ) -> list[str]:
        """Give each worker the figures of its group among `figures`, to draw from the saved
        `result` into `out`; returns the names handed to no worker, for the caller to draw
        meanwhile (then `collect`)."""
        left = list(figures)
        self._jobs = []
        for proc, group in zip(self._procs, self.groups, strict=True):
            mine = [f for f in left if f in group]
            if proc is None or not mine or not _send(proc, result, out, mine, dpi):
                continue
            self._jobs.append((proc, mine))
            left = [f for f in left if f not in mine]
        return left

    def collect(self) -> tuple[dict[str, Path], list[str]]:
        """Wait for the workers: the paths they wrote by figure name, and the names of the
        figures a worker did not draw (it died or failed), for the caller to draw. Ends the
        workers."""
        drawn: dict[str, Path] = {}
        failed: list[str] = []
        for proc, mine in self._jobs:
            paths = _answer(proc)
            if paths is None or len(paths) != len(mine):
                failed += mine
                continue
            drawn.update(zip(mine, paths, strict=True))
        self._jobs = []
        self.close()
        return drawn, failed

    def close(self) -> None:
        """End every worker still running (one that drew its figures has answered already;
        one that got no job is stopped at once, mid-import or waiting)."""
        for proc in self._procs:
            if proc is None or proc.poll() is not None:
                continue
            with contextlib.suppress(OSError):
                proc.kill()
            proc.wait()
        self._procs = [None] * len(self.groups)


def _send(
    proc: subprocess.Popen[str], result: Path, out: Path, figures: list[str], dpi: float
) -> bool:
    """Hand a job to a worker; False when it is gone."""
    if proc.poll() is not None or proc.stdin is None:
        return False
    job = {"result": str(result), "out": str(out), "figures": figures, "dpi": dpi}
    try:
        proc.stdin.write(json.dumps(job) + "\n")
        proc.stdin.flush()
    except OSError:
        return False
    return True


def _answer(proc: subprocess.Popen[str]) -> list[Path] | None:
    """The paths a worker reports after its ready line, or None when it failed."""
    if proc.stdout is None:
        return None
    for line in _lines(proc.stdout):
        try:
            msg = json.loads(line)
        except ValueError:
            continue  # a library printed something: not ours
        if not isinstance(msg, dict) or msg.get("ready"):
            continue
        paths = msg.get("paths")
        return [Path(p) for p in paths] if isinstance(paths, list) else None
    return None


def _lines(stream: IO[str]) -> Any:
    yield from iter(stream.readline, "")


def _warm(plotting: Any) -> None:
    """Import what drawing needs (matplotlib's lazily loaded parts, the NetCDF reader) and draw
    a small figure with text and an image into memory, so fonts and Agg are loaded."""
    import io

    import matplotlib.patches
    import matplotlib.patheffects
    import matplotlib.ticker
    import netCDF4  # noqa: F401
    import numpy as np
    import xarray  # noqa: F401
    from matplotlib import colormaps

    fig = plotting._new_figure(1.0, 1.0, layout="none")
    ax = fig.add_subplot()
    ax.imshow(np.zeros((2, 2)), cmap=colormaps["viridis"])
    ax.add_patch(matplotlib.patches.Polygon([[0, 0], [1, 0], [0, 1]]))
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(3))
    ax.set_title("t = 0 s", path_effects=[matplotlib.patheffects.withStroke(linewidth=1)])
    fig.savefig(io.BytesIO(), format="png", dpi=20)


def _serve(stdin: IO[str], stdout: IO[str]) -> int:
    """The worker: import, say ready, draw one job, answer."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent's run handles Ctrl-C
    from . import plotting
    from .result import load_result

    _warm(plotting)
    stdout.write(json.dumps({"ready": True}) + "\n")
    stdout.flush()
    line = stdin.readline()
    if not line:
        return 0  # the run ended without figures
    try:
        job = json.loads(line)
        ds = load_result(job["result"])
        out = Path(job["out"])
        paths = [
            str(plotting.save_figure(ds, name, out, dpi=float(job["dpi"])))
            for name in job["figures"]
        ]
    except Exception as err:  # reported; the parent draws these figures itself
        stdout.write(json.dumps({"error": f"{type(err).__name__}: {err}"}) + "\n")
        stdout.flush()
        return 1
    stdout.write(json.dumps({"paths": paths}) + "\n")
    stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(_serve(sys.stdin, sys.stdout))
