"""The output of `anisocov run` (result.nc, summary.json, figures) made by a worker process
that warms up while the run simulates.

A small team's simulation uses one core, and the rest of a run used to follow it on that core:
xarray and matplotlib imported, the result written, four figures drawn: about as long as the
paper's 600 s simulation itself. So `anisocov run` starts an `OutputWorker` first thing, before
its own imports, and keeps only the simulation (numba, NumPy) for itself. The worker is a fresh
Python process (``python -m anisocov.view.render``) that imports xarray, netCDF4, matplotlib and
the run's figures (`run_figures`) on the second core while the run imports and sets up. It first
tries the output directory with the run's initial record (`result.probe_problem`, what the run
itself did before), makes what of the figures needs no result yet (`run_figures.prepare_figures`:
the Fig. 5 montage's figure, panels, ticks and limits, for the scenario's snapshot count), then
waits. Given the final record, it builds the dataset and writes result.nc and summary.json
(`RunResult.save`: the same code as in the run, so the same bytes), answers with the summary,
and draws the figures: a forked copy of itself (`os.fork`: warm already, nothing to import),
made as soon as the dataset is built, draws `FORKED_FIGURES` (the montage in its figure made
ahead, and Fig. 6b) on the other core, which the run, now only waiting, leaves free, while the
worker writes the files and then draws the others. The run itself therefore never
imports xarray or matplotlib (tests/test_render.py checks it).

The PNGs are those `run_figures.save_figures` draws, pixel for pixel, and result.nc and
summary.json are those the run writes itself (tests/test_render.py). Nothing is lost when the
worker cannot help: a worker that failed to start, died or reported an error leaves its part to
the calling process, which then builds the result and draws as before (a genuine error then
surfaces there, as it always did); a forked copy that fails leaves its figures to the worker.
The worker ignores Ctrl-C (the run decides what an interrupt means), runs in a process group of
its own, and is ended with its forked copy when the run ends, so neither outlives it.

Protocol: messages are pickled tuples, each preceded by its length (8 bytes), on two pipes of
their own (not stdin/stdout, which libraries may print to). The worker sends ("ready",) once
warm. It takes ("probe", record, out) and answers ("probe", problem or None), and ("write",
record, out, dpi, fmt) (fmt: the figures' file format, png, pdf or svg), answered by
("written", paths, summary, figure names) or ("error", text),
then by ("paths", paths) or ("error", text) for the figures. A record travels with its
per-step lists stacked into arrays (`pack_record`): 60,000 small arrays pickle 100 times
slower than a few big ones.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..sim.recorder import RunRecord

#: The figures a forked copy of the worker draws: the Fig. 5 montage (about 0.4 s of drawing
#: in its figure made ahead, `run_figures.prepare_figures`) and Fig. 6b (0.12 s), about as
#: long as the worker's writing of result.nc and summary.json (0.1 s) and its drawing of the
#: others (0.37 s) together; the worker draws the others.
FORKED_FIGURES: tuple[str, ...] = ("montage", "error")
#: Runs shorter than this many steps write and draw in the calling process: the worker would
#: not finish its imports before the simulation ends, so it would only add a process.
MIN_STEPS = 2000
#: Modules the worker never imports: xarray loads dask.array on its first Variable and
#: dask.distributed on its first write when they are installed (0.45 s here), though an
#: in-memory dataset needs neither; marked absent in the worker only (`sys.modules[name] =
#: None` makes their import fail), not in the run.
NOT_IMPORTED = ("dask", "distributed")
_HEADER = struct.Struct("<Q")


def worth_it(n_steps: int, cpus: int | None = None) -> bool:
    """Whether a run of `n_steps` should hand its output to a worker: a POSIX system (the
    worker's pipes and process group), a second core, and a simulation long enough
    (`MIN_STEPS`) to hide the worker's imports."""
    cpus = os.cpu_count() if cpus is None else cpus
    return os.name == "posix" and (cpus or 1) >= 2 and n_steps >= MIN_STEPS


def _package_root() -> str:
    """The directory holding this `anisocov` package (the workers import the same code)."""
    return str(Path(__file__).resolve().parent.parent)


# ------------------------------------------------------------------------------ messages


def _put(fd: int, message: tuple[Any, ...]) -> None:
    """Send one message on fd (blocks until the pipe has taken it)."""
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view) :]


def _read_exactly(fd: int, n: int) -> bytes | None:
    chunks, left = [], n
    while left:
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            return None  # the other end is gone
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _get(fd: int) -> tuple[Any, ...] | None:
    """The next message on fd (waiting for it); None at end of file."""
    head = _read_exactly(fd, _HEADER.size)
    if head is None:
        return None
    body = _read_exactly(fd, _HEADER.unpack(head)[0])
    return None if body is None else pickle.loads(body)


def pack_record(rec: RunRecord) -> RunRecord:
    """The record as it travels to the worker: each per-step list of the trace (of
    equal-shaped arrays, or of floats) stacked into one array (`unpack_record` undoes it), and
    no animation frames (result.nc and summary.json do not hold them; the run draws the
    animation and the replay from its own result)."""
    return dataclasses.replace(_map_trace(rec, _stack), frames=[], frame_times=[])


def unpack_record(rec: RunRecord) -> RunRecord:
    """`pack_record` undone: the trace's lists again, of the same arrays (rows) and floats."""
    return _map_trace(rec, _unstack)


def _map_trace(rec: RunRecord, fn: Any) -> RunRecord:
    """The record with fn applied to each field of its trace."""
    fields = {f.name: fn(getattr(rec.trace, f.name)) for f in dataclasses.fields(rec.trace)}
    return dataclasses.replace(rec, trace=dataclasses.replace(rec.trace, **fields))


class _Stacked:
    """A list stacked into one array: rows (a list of arrays) or scalars (a list of floats)."""

    def __init__(self, array: np.ndarray, rows: bool) -> None:
        self.array, self.rows = array, rows


def _stack(items: Any) -> Any:
    if not isinstance(items, list) or not items:
        return items
    if all(type(x) is float for x in items):
        return _Stacked(np.array(items, dtype=np.float64), rows=False)
    first = items[0]
    if all(
        isinstance(x, np.ndarray) and x.shape == first.shape and x.dtype == first.dtype
        for x in items
    ):
        return _Stacked(np.stack(items), rows=True)
    return items


def _unstack(items: Any) -> Any:
    if not isinstance(items, _Stacked):
        return items
    return list(items.array) if items.rows else items.array.tolist()


# ------------------------------------------------------------------------------ the run's side


class OutputWorker:
    """The worker process (see the module docstring), started now, and its two message pipes:
    `probe` and `probe_problem` before and during the simulation, `write` and `collect` after
    it. `close()` (also on exit of a ``with`` block) ends it if still running."""

    def __init__(self) -> None:
        env = dict(os.environ)
        env["MPLBACKEND"] = "Agg"
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (_package_root(), env.get("PYTHONPATH", "")) if p
        )
        to_r, to_w = os.pipe()
        from_r, from_w = os.pipe()
        self.proc: subprocess.Popen[bytes] | None
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "anisocov.view.render", str(to_r), str(from_w)],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                env=env,
                pass_fds=(to_r, from_w),
                start_new_session=True,  # its own process group: ended with its forked copy
            )
        except OSError:  # no process could be started: the caller does its part
            self.proc = None
        os.close(to_r)
        os.close(from_w)
        self.send_fd: int | None = to_w
        self.recv_fd: int | None = from_r
        self._sender: threading.Thread | None = None
        self.figures: list[str] = []
        self._probe: tuple[str, str | None] | None = None
        if self.proc is None:
            self.close()

    def __enter__(self) -> OutputWorker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.send_fd is not None

    def probe(self, record: RunRecord, out: Path) -> bool:
        """Ask the worker to try `out` with the run's initial record (`result.probe_problem`)
        as soon as it is warm; the run goes on meanwhile (the record is sent from a thread,
        as the worker reads it only when warm). False when the worker is gone."""
        if not self.alive or self.send_fd is None:
            return False
        job = ("probe", pack_record(record), str(out))
        self._sender = threading.Thread(target=self._send_quietly, args=(self.send_fd, job))
        self._sender.start()
        return True

    def probe_problem(self, wait: bool) -> tuple[str, str | None]:
        """The worker's verdict on `probe`: ("ok", None), ("bad", the problem), ("pending",
        None) when it has not answered yet (only when not `wait`), or ("lost", None) when the
        worker is gone (the caller then tries the directory itself)."""
        if self._probe is None:
            msg = self._answer("probe", timeout=None if wait else 0.0)
            if msg is not None and msg[0] == "pending":
                return ("pending", None)
            if msg is None or msg[0] != "probe":
                self.close()
                return ("lost", None)
            self._probe = ("ok", None) if msg[1] is None else ("bad", str(msg[1]))
        return self._probe

    def write(
        self, record: RunRecord, out: Path, dpi: float = 150, fmt: str = "png"
    ) -> dict[str, Any] | None:
        """The worker builds the result of the final `record`, writes result.nc and
        summary.json into `out` and starts on the figures; returns the summary (and sets
        `figures`, the names of the run's figures), or None when the worker could not (the
        caller then writes the result itself). After `probe_problem`, if `probe` was asked."""
        if not self._send(("write", pack_record(record), str(out), dpi, fmt)):
            return None
        msg = self._answer("written")
        if msg is None or msg[0] != "written":
            self.close()
            return None
        self.figures = list(msg[3])
        return dict(msg[2])

    def collect(self) -> tuple[dict[str, Path], list[str]]:
        """After `write`: wait for the figures; the paths by figure name, and the names of
        those the worker did not draw (it died or failed), for the caller to draw. Ends the
        worker."""
        msg = self._answer("paths") if self.alive else None
        self.close()
        if msg is None or msg[0] != "paths" or len(msg[1]) != len(self.figures):
            return {}, list(self.figures)
        return dict(zip(self.figures, (Path(p) for p in msg[1]), strict=True)), []

    def _send(self, message: tuple[Any, ...]) -> bool:
        self._join()
        if not self.alive or self.send_fd is None:
            return False
        try:
            _put(self.send_fd, message)
        except OSError:  # BrokenPipeError: it died
            self.close()
            return False
        return True

    @staticmethod
    def _send_quietly(fd: int, message: tuple[Any, ...]) -> None:
        with contextlib.suppress(OSError):  # a dead worker shows when its answer is awaited
            _put(fd, message)

    def _join(self) -> None:
        if self._sender is not None:
            self._sender.join()
            self._sender = None

    def _answer(self, kind: str, timeout: float | None = None) -> tuple[Any, ...] | None:
        """The worker's next message other than ("ready",): ("pending",) when none came
        within `timeout` seconds, None when the worker is gone or said something else than
        `kind` or "error"."""
        while self.recv_fd is not None:
            if timeout is not None and not select.select([self.recv_fd], [], [], timeout)[0]:
                return ("pending",)
            msg = _get(self.recv_fd)
            if msg is None or msg[0] not in ("ready", kind, "error"):
                return None
            if msg[0] != "ready":
                return msg
        return None

    def close(self) -> None:
        """End the worker (if running) and its forked copy, then the pipes: the processes
        first, so that a sender blocked on a pipe fails and ends before it is closed."""
        if self.proc is not None and self.proc.poll() is None:
            with contextlib.suppress(OSError):
                os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        self._join()
        for fd in (self.send_fd, self.recv_fd):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.send_fd = self.recv_fd = None


# ------------------------------------------------------------------------------ the worker's side


def _warm() -> None:
    """Import what writing and drawing need (matplotlib's lazily loaded parts, netCDF4 and
    xarray's NetCDF backend: a tiny file written and read), and draw a small figure with text
    and an image into memory, so fonts and Agg are loaded."""
    import io
    import tempfile

    import matplotlib.patches
    import matplotlib.patheffects
    import matplotlib.ticker
    import netCDF4  # noqa: F401
    import xarray as xr
    from matplotlib import colormaps

    from .drawing import new_figure

    with tempfile.TemporaryDirectory(prefix="anisocov-warm-") as tmp:
        path = Path(tmp) / "warm.nc"
        xr.Dataset({"q": (("x",), np.zeros(2))}).to_netcdf(path, engine="netcdf4")
        with xr.open_dataset(path, engine="netcdf4") as ds:
            ds.load()
    fig = new_figure(1.0, 1.0, layout="none")
    ax = fig.add_subplot()
    ax.imshow(np.zeros((2, 2)), cmap=colormaps["viridis"])
    ax.add_patch(matplotlib.patches.Polygon([[0, 0], [1, 0], [0, 1]]))
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(3))
    ax.set_title("t = 0 s", path_effects=[matplotlib.patheffects.withStroke(linewidth=1)])
    fig.savefig(io.BytesIO(), format="png", dpi=20)


def _draw(
    figures: Any, ds: Any, out: Path, names: list[str], dpi: float, fmt: str = "png"
) -> list[str]:
    """Draw the figures `names` of `ds` into `out` with `figures.save_figure` (the module
    `run_figures`, or a stand-in) in format `fmt`: `start_forked`, then `finish_drawing`. The
    paths in the order of `names`."""
    forked = start_forked(figures, ds, out, names, dpi, fmt)
    return finish_drawing(figures, ds, out, names, dpi, forked, fmt)


Forked = tuple[int, int, list[str]] | None
"""A forked copy drawing figures: (its pid, the pipe it answers on, the names it draws); None:
none (this process draws them all)."""


def start_forked(
    figures: Any,
    ds: Any,
    out: Path,
    names: list[str],
    dpi: float,
    fmt: str = "png",
    prepared: dict[str, Any] | None = None,
) -> Forked:
    """A forked copy of this process drawing those of `names` in `FORKED_FIGURES` (on Linux,
    `_can_fork`), or None when there are none or no copy could be made. Whatever this process
    does meanwhile, `finish_drawing` (or `stop_forked`) must follow. prepared: what
    `figures.prepare_figures` made ahead, by figure name, for the copy to use (once)."""
    theirs = [f for f in names if f in FORKED_FIGURES] if _can_fork() else []
    child = _fork(figures, ds, out, theirs, dpi, fmt, prepared or {}) if theirs else None
    return None if child is None else (*child, theirs)


def finish_drawing(
    figures: Any,
    ds: Any,
    out: Path,
    names: list[str],
    dpi: float,
    forked: Forked,
    fmt: str = "png",
) -> list[str]:
    """Draw those of `names` the forked copy does not draw, then wait for it; what it could
    not draw is drawn here after all. The paths in the order of `names`. Should one fail here,
    the copy is ended first."""
    theirs = [] if forked is None else forked[2]
    try:
        paths = {f: str(figures.save_figure(ds, f, out, dpi=dpi, fmt=fmt)) for f in names
                 if f not in theirs}  # fmt: skip
    except BaseException:
        stop_forked(forked)  # the run draws them all itself: no copy writes meanwhile
        raise
    if forked is not None:
        drawn = _reap(forked[0], forked[1])
        if drawn is None or len(drawn) != len(theirs):
            drawn = [str(figures.save_figure(ds, f, out, dpi=dpi, fmt=fmt)) for f in theirs]
        paths |= dict(zip(theirs, drawn, strict=True))
    return [paths[f] for f in names]


def stop_forked(forked: Forked) -> None:
    """End a forked copy that is no longer wanted (the files it was to go with failed)."""
    if forked is not None:
        with contextlib.suppress(OSError):
            os.kill(forked[0], signal.SIGKILL)
        _reap(forked[0], forked[1])


def _can_fork() -> bool:
    """Linux: fork without exec is safe there with matplotlib's Agg (macOS's system libraries
    are not fork-safe; Windows has no fork)."""
    return sys.platform.startswith("linux") and hasattr(os, "fork")


def _fork(
    figures: Any,
    ds: Any,
    out: Path,
    names: list[str],
    dpi: float,
    fmt: str,
    prepared: dict[str, Any],
) -> tuple[int, int] | None:
    """A forked copy of this process drawing `names`: (its pid, the pipe it answers on), or
    None when it could not be forked."""
    r, w = os.pipe()
    try:
        pid = os.fork()
    except OSError:
        os.close(r)
        os.close(w)
        return None
    if pid == 0:  # the copy: draw, answer, and leave without running the parent's exit code
        code = 1
        try:
            os.close(r)
            ahead = [{"prepared": prepared[f]} if f in prepared else {} for f in names]
            paths = [str(figures.save_figure(ds, f, out, dpi=dpi, fmt=fmt, **kw))
                     for f, kw in zip(names, ahead, strict=True)]  # fmt: skip
            _put(w, ("paths", paths))
            code = 0
        finally:
            os._exit(code)
    os.close(w)
    return pid, r


def _reap(pid: int, fd: int) -> list[str] | None:
    """The paths a forked copy drew (None when it failed), once it has ended."""
    try:
        msg = _get(fd)
    finally:
        os.close(fd)
        _, status = os.waitpid(pid, 0)
    if msg is None or status != 0 or msg[0] != "paths":
        return None
    return list(msg[1])


def _prepare(figures: Any, rec: RunRecord) -> dict[str, Any]:
    """What `figures.prepare_figures` can make of the run's initial record `rec` before the
    run ends (the montage's empty figure, for the scenario's snapshots); nothing when it
    fails (the figures are then made from scratch, as before)."""
    from ..sim.result import build_dataset

    try:
        n = len(rec.setup.loop.snapshot_steps)
        return dict(figures.prepare_figures(build_dataset(rec), n))
    except Exception:  # only a head start: the drawing itself reports any real problem
        return {}


def _serve(recv: int, send: int) -> int:
    """The worker: import and warm up, say ready, then answer messages until the run closes
    the pipe."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent's run handles Ctrl-C
    for name in NOT_IMPORTED:  # None in sys.modules makes `import dask` raise ImportError
        if name not in sys.modules:  # (the import system's documented rule; typeshed's
            sys.modules[name] = None  # type: ignore[assignment]  # mapping holds modules)
    from ..sim.result import RunResult, probe_problem
    from . import run_figures

    _warm()
    _put(send, ("ready",))
    prepared: dict[str, Any] = {}
    while (msg := _get(recv)) is not None:
        try:
            if msg[0] == "probe":
                rec = unpack_record(msg[1])
                _put(send, ("probe", probe_problem(rec, Path(msg[2]))))
                prepared = _prepare(run_figures, rec)  # while the run simulates
                continue
            out, dpi, fmt = Path(msg[2]), float(msg[3]), str(msg[4])
            result = RunResult.from_record(unpack_record(msg[1]))
            names = run_figures.figure_names(result.dataset)
            ahead, prepared = prepared, {}  # each made-ahead figure is filled once
            forked = start_forked(run_figures, result.dataset, out, names, dpi, fmt, ahead)
            del ahead  # the copy has its own; a redraw here makes a new one
            try:
                paths = result.save(out)
            except Exception:
                stop_forked(forked)  # the run writes and draws everything itself
                raise
            _put(send, ("written", [str(p) for p in paths], result.summary, names))
            drawn = finish_drawing(run_figures, result.dataset, out, names, dpi, forked, fmt)
        except Exception as err:  # reported; the run does this part itself
            _put(send, ("error", f"{type(err).__name__}: {err}"))
            continue
        _put(send, ("paths", drawn))
    return 0


if __name__ == "__main__":  # run as `anisocov.view.render`: the unpickled records' classes are
    from anisocov.view import render  # this module's, and isinstance needs the same module

    sys.exit(render._serve(int(sys.argv[1]), int(sys.argv[2])))
