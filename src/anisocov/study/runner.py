"""The run service: one run of a scenario into an output directory, with everything that
makes that safe, used by `anisocov run` and by `anisocov.run(..., out=DIR)` alike.

A run is prepared (`prepare_run`, or `prepare_resume` of a checkpoint), then executed
(`execute_run`). Preparing checks every input before anything is written (`run_checks`): the
options, the seed, the trust the scenario needs, the scenario's set-up and run limits, the
output directory (`io.outdir`: not a file, not in use, empty unless overwrite, enough free
space), and then locks the directory and writes the result of the initial state there once
and removes it again (`run_checks.probe_outdir`: a value that netCDF4 refuses, a directory
that is not writable, found in a second instead of after the run). Executing steps
the simulation to its end, with checkpoints every `checkpoint_every` simulated seconds, and
writes the result (result.nc, summary.json), the figures, the animation and the replay page;
where writing into the directory fails, the result goes to a rescue directory instead
(`io.outdir.write_or_rescue`). A run stopped by Ctrl-C or SIGTERM writes its partial result
and a checkpoint to resume from; a run that fails writes its partial result.

The output worker (`view.render.OutputWorker`, a process that imports xarray and matplotlib
while the run sets up, writes the result and draws) is optional: the command line starts one
first thing and hands it to the service, which uses it when it pays (`render.worth_it`) and
otherwise writes and draws in this process, as `anisocov.run()` always does.

Nothing here prints: what the user should be told comes back in `RunOutcome.notes` (the
command line prints each line to stderr, `anisocov.run()` logs them as warnings). Bad input is
a `run_checks.RunRefused` or an `io.outdir.OutdirError` (or the scenario's `ScenarioError`),
raised before anything is written.

Layer: `study`. Its heavy imports (the simulation, xarray, the figures) happen inside the
functions, so that importing it costs the command line nothing.
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from ..io.outdir import (
    Rescued,
    check_outdir,
    lock_outdir,
    remove_leftovers,
    remove_stale,
    write_or_rescue,
)
from .run_checks import (
    RunRefused,
    check_checkpoint_every,
    check_probe,
    check_seed,
    check_view_fits,
    default_out,
    probe_outdir,
    require_trust,
    run_files,
    setup_error,
)

if TYPE_CHECKING:
    from ..config.scenario import Scenario
    from ..sim.result import RunResult
    from ..sim.simulation import Simulation

log = logging.getLogger("anisocov")

Progress = Callable[["Simulation"], None]
"""A progress hook: called with the simulation every 100 steps and at the end."""

Status = Literal["complete", "failed", "interrupted", "not written"]
"""How a run ended (`RunOutcome.status`)."""

LIBRARY_RUN = "written by anisocov.run"
"""result.nc's `history` command of a run the service made for a library caller."""


@dataclass(frozen=True)
class RunOptions:
    """What a run writes besides result.nc and summary.json, and how often it checkpoints
    (kept in its checkpoint: a resumed run writes what the run it continues would have).

    no_figures: no figures (nor animation); animate: also coverage.gif (and .mp4); view: also
    view.html and frames.nc (docs/view.md); checkpoint_every: save a checkpoint every this many
    simulated seconds (None: only when stopped by a signal); figure_format, dpi: the figures'
    file format (png, pdf or svg: `view.drawing.FIGURE_FORMATS`) and resolution."""

    no_figures: bool = False
    animate: bool = False
    view: bool = False
    checkpoint_every: float | None = None
    figure_format: str = "png"
    dpi: float = 150

    def as_dict(self) -> dict[str, Any]:
        """The options as a checkpoint keeps them."""
        return {
            "no_figures": self.no_figures,
            "animate": self.animate,
            "view": self.view,
            "checkpoint_every": self.checkpoint_every,
            "figure_format": self.figure_format,
            "dpi": self.dpi,
        }


@dataclass
class PreparedRun:
    """A run ready to execute: the simulation, its locked output directory, its options, the
    output worker when one writes and draws for it (None: this process does), and the wall
    time of its phases so far [s] (`setup`)."""

    sim: Simulation
    out: Path
    options: RunOptions
    worker: Any = None
    phases: dict[str, float] = field(default_factory=dict)


@dataclass
class RunOutcome:
    """What `execute_run` did.

    status: "complete" (the result is in `out`), "failed" (a SimulationError: `error`; the
    partial result written), "interrupted" (Ctrl-C or SIGTERM: `stop_signal`; the partial
    result and, when it can be resumed, a checkpoint written) or "not written" (the run ended
    but its result could not be written into `out`: see `rescued`). written: the files written
    into `out`, in order; summary: the run's summary (with `phase_times_s` when complete);
    result: the RunResult when it was built in this process (None when the worker wrote it);
    rescued: where the result went when `out` could not take it; notes: what the user should
    be told (one line each)."""

    run: PreparedRun
    status: Status
    written: list[Path] = field(default_factory=list)
    summary: dict[str, Any] | None = None
    result: RunResult | None = None
    error: Exception | None = None
    stop_signal: int | None = None
    rescued: Rescued | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def sim(self) -> Simulation:
        return self.run.sim

    @property
    def out(self) -> Path:
        return self.run.out

    @property
    def phases(self) -> dict[str, float]:
        return self.run.phases


# ---------------------------------------------------------------------- what a run writes


def kernel_cache_cold(sim: Simulation) -> bool:
    """True when numba has no fresh on-disk cache of anisocov's compiled kernels, so the first
    steps will compile them (seconds). Reads numba's cache index paths; False when unsure."""
    if getattr(sim.engine, "name", None) != "numba":
        return False
    try:
        from numba.core.dispatcher import Dispatcher

        from ..kernels import coverage as kernels
        from ..kernels import safety as guard_kernel

        for mod in (kernels, guard_kernel):
            source = os.path.getmtime(mod.__file__ or "")
            caches = [getattr(obj, "_cache", None) for obj in vars(mod).values()
                      if isinstance(obj, Dispatcher)]  # fmt: skip
            indexes = [c._cache_file._index_path for c in caches if c is not None]
            if indexes and not any(
                os.path.exists(p) and os.path.getmtime(p) >= source for p in indexes
            ):
                return True
    except Exception:  # numba internals moved: say nothing rather than fail
        return False
    return False


# ----------------------------------------------------------------------------- preparing


def _worker_for(sim: Simulation, worker: Any, out: Path, stack: contextlib.ExitStack) -> Any:
    """The output worker when it pays for this run (`render.worth_it`), else None (closed:
    a short run writes and draws here for less than it would wait for a worker). Called
    with `out` locked: however the run ends, the worker is ended first, then any file it was
    writing is removed (`remove_leftovers`), then the lock is let go."""
    if worker is None:
        return None
    from ..view import render

    if not render.worth_it(sim.n_steps - sim.step_index):
        worker.close()
        return None
    stack.callback(remove_leftovers, out, run_files())
    stack.callback(worker.close)
    return worker


def check_figure_options(options: RunOptions) -> None:
    """RunRefused unless the figures' format and dpi are ones they can be written in
    (`view.drawing.check_figure_format`), before anything is simulated or written."""
    from ..view.drawing import check_figure_format

    try:
        check_figure_format(options.figure_format, options.dpi)
    except ValueError as err:
        raise RunRefused(str(err)) from None


def prepare_run(
    scenario: str | Path | Scenario,
    out: str | Path | None = None,
    *,
    seed: int | None = None,
    overrides: Sequence[str] = (),
    overwrite: bool = False,
    trust_code: bool = False,
    options: RunOptions | None = None,
    stack: contextlib.ExitStack,
    worker: Any = None,
    command: str | None = None,
) -> PreparedRun:
    """A new run of `scenario` (a file, a built-in name or a Scenario, with `overrides`) and
    `seed` (default: the scenario's) into `out` (default `default_out`), locked until `stack`
    closes. Raises before the simulation starts when input, output directory or result values
    are bad (or, with an output worker, while it runs: `check_probe`). command: what made the
    run, for result.nc's `history` (the CLI's command line; default "written by
    anisocov.run")."""
    from ..config.loading import load_scenario
    from ..config.scenario import Scenario, check_run_limits
    from ..sim.simulation import Simulation

    started = time.perf_counter()
    options = options if options is not None else RunOptions()
    check_figure_options(options)
    every = options.checkpoint_every
    check_checkpoint_every(every)
    if isinstance(scenario, Scenario):
        scn = scenario
    else:
        scn = load_scenario(scenario, list(overrides))
    require_trust(scn, trust_code)
    run_seed = scn.seed if seed is None else seed
    check_seed(run_seed, given=seed is not None)
    where = Path(out) if out is not None else default_out(scn, run_seed)
    check_outdir(where, overwrite)
    frame_interval = scn.simulation.duration / 200 if options.animate or options.view else None
    try:  # every input error surfaces here, before anything is written
        check_run_limits(scn, frame_interval)  # the animation's frames count too
        sim = Simulation(scn, run_seed, frame_interval, trust_code=trust_code)
    except (ValueError, ArithmeticError, MemoryError) as err:
        raise setup_error(err) from None
    sim.command = command or LIBRARY_RUN
    if options.view:
        check_view_fits(sim)
    if every is not None:
        from ..sim.checkpoint import checkpointable

        why_not = checkpointable(sim)
        if why_not is not None:
            raise RunRefused(f"--checkpoint-every: {why_not}")
    lock_outdir(where, stack)
    check_outdir(where, overwrite, locked=True)  # again, now that no other run can write
    remove_leftovers(where, run_files())
    run = PreparedRun(sim, where, options, _worker_for(sim, worker, where, stack))
    probe_outdir(run.sim, run.out, bool(run.options.checkpoint_every), run.worker)
    run.phases["setup"] = time.perf_counter() - started
    return run


def prepare_resume(
    directory: str | Path,
    options: RunOptions | None = None,
    *,
    stack: contextlib.ExitStack,
    worker: Any = None,
    command: str | None = None,
) -> PreparedRun:
    """The run whose checkpoint is in `directory`, to continue there (locked until `stack`
    closes). Its options are those it was started with, plus those given (figures are drawn
    only if both want them; checkpoint_every, when given, replaces the saved one). command:
    as `prepare_run`'s (the resuming command replaces the one the run started with)."""
    from ..sim.checkpoint import CheckpointError, read_checkpoint

    started = time.perf_counter()
    options = options if options is not None else RunOptions()
    every = options.checkpoint_every
    check_checkpoint_every(every)
    where = Path(directory)
    if not where.is_dir():
        raise RunRefused(f"--resume {where} is not a directory")
    lock_outdir(where, stack)
    try:
        ck = read_checkpoint(where)
    except CheckpointError as err:
        raise RunRefused(str(err)) from None
    saved = ck.options
    merged = RunOptions(
        no_figures=bool(options.no_figures or saved.get("no_figures", False)),
        animate=bool(options.animate or saved.get("animate", False)),
        view=bool(options.view or saved.get("view", False)),
        checkpoint_every=every if every is not None else saved.get("checkpoint_every"),
        figure_format=str(saved.get("figure_format", options.figure_format)),
        dpi=float(saved.get("dpi", options.dpi)),
    )
    ck.simulation.command = command or LIBRARY_RUN
    remove_leftovers(where, run_files())
    if merged.no_figures and worker is not None:
        worker.close()  # the resumed run draws no figures
        worker = None
    run = PreparedRun(
        ck.simulation, where, merged, _worker_for(ck.simulation, worker, where, stack)
    )
    probe_outdir(run.sim, run.out, bool(run.options.checkpoint_every), run.worker)
    run.phases["setup"] = time.perf_counter() - started
    return run


# ----------------------------------------------------------------------------- executing


def execute_run(run: PreparedRun, progress: Progress | None = None) -> RunOutcome:
    """Step the prepared run to its end (or on from its checkpoint), then write its result,
    figures, animation and replay (as its options say) into its directory; see `RunOutcome`.
    progress(sim) is called every 100 steps. An OutdirError from the output worker's probe
    (`check_probe`) stops the run before anything is written."""
    from ..sim.simulation import SimulationError

    sim, out, every = run.sim, run.out, run.options.checkpoint_every
    clock = time.perf_counter()
    try:
        sim.advance(
            progress=_with_probe(progress, run),
            every=100,
            checkpoint=(lambda s: _save_checkpoint(s, out, run.options)) if every else None,
            checkpoint_every=every,
        )
    except SimulationError as err:
        return _failed(run, err)
    if not sim.complete:
        return _interrupted(run)
    run.phases["simulation"] = time.perf_counter() - clock
    outcome = _write_result(run)
    if outcome.status != "complete":
        return outcome
    if not run.options.no_figures:
        clock = time.perf_counter()
        outcome.written += _draw_figures(outcome, progress is not None)
        run.phases["figures"] = time.perf_counter() - clock
    if run.options.view:
        clock = time.perf_counter()
        outcome.written += write_view(_result_of(outcome), out)
        run.phases["view"] = time.perf_counter() - clock
    assert outcome.summary is not None
    record_phases(outcome.summary, out, run.phases)
    remove_stale(out, outcome.written, run_files())
    return outcome


def _with_probe(progress: Progress | None, run: PreparedRun) -> Progress | None:
    """The simulation's progress hook: `progress`, and the output worker's verdict on the
    output directory (`check_probe`) as soon as it comes."""
    worker = run.worker

    def update(s: Simulation) -> None:
        if progress is not None:
            progress(s)
        if worker is not None and worker.alive:
            check_probe(worker, run.sim, run.out, wait=False)

    return update if progress is not None or worker is not None else None


def _save_checkpoint(sim: Simulation, out: Path, options: RunOptions) -> None:
    from ..sim.checkpoint import save_checkpoint

    save_checkpoint(sim, out, options.as_dict())


def _save_or_rescue(outcome: RunOutcome, result: RunResult, checkpoint: bool) -> bool:
    """Write the result (and a checkpoint) into the run's directory, adding the paths to
    `outcome.written`; when that fails, into a rescue directory (`write_or_rescue`), with a
    note saying where. True when the result is in the run's directory."""
    run = outcome.run

    def write(where: Path) -> list[Path]:
        from ..sim.checkpoint import save_checkpoint

        written = list(result.save(where))
        if checkpoint:
            written.append(save_checkpoint(run.sim, where, run.options.as_dict()))
        return written

    saved = write_or_rescue(run.out, write)
    if not isinstance(saved, Rescued):
        outcome.written += saved
        return True
    outcome.rescued = saved
    if saved.where is None:
        outcome.notes.append(
            f"could not write the result to {run.out} ({saved.reason}) nor to a temporary "
            "directory; the result is lost"
        )
        return False
    then = f"; continue with: anisocov run --resume {saved.where}" if checkpoint else ""
    outcome.notes.append(
        f"could not write to {run.out} ({saved.reason}); the result (complete = "
        f"{str(run.sim.complete).lower()}) is kept in {saved.where}{then}"
    )
    return False


def _failed(run: PreparedRun, err: Exception) -> RunOutcome:
    """A run stopped by a SimulationError: its partial result written."""
    outcome = RunOutcome(run, "failed", error=err)
    outcome.result = run.sim.partial_result()
    if _save_or_rescue(outcome, outcome.result, checkpoint=False):
        remove_stale(run.out, outcome.written, run_files())
        outcome.notes.append(f"run failed: {err}; partial results (complete = false) in {run.out}")
    return outcome


def _interrupted(run: PreparedRun) -> RunOutcome:
    """A run stopped by a signal: its partial result, and a checkpoint when it can be resumed."""
    from ..sim.checkpoint import checkpointable
    from ..sim.simulation import STOP_GRACE_S

    sim = run.sim
    outcome = RunOutcome(run, "interrupted", stop_signal=sim.stop_signal)
    why_not = checkpointable(sim)
    if sim.abandoned_step:
        why_not = (
            f"step {sim.step_index} had not ended {STOP_GRACE_S:g} s after the signal and "
            "was abandoned, so the state is the one inside it"
        )
    outcome.result = sim.partial_result()
    if _save_or_rescue(outcome, outcome.result, checkpoint=why_not is None):
        remove_stale(run.out, outcome.written, run_files())
        then = (
            f"continue with: anisocov run --resume {run.out}"
            if why_not is None
            else f"it cannot be resumed: {why_not}"
        )
        outcome.notes.append(
            f"interrupted at t = {sim.step_index * sim.dt:g} s; partial results "
            f"(complete = false) in {run.out}; {then}"
        )
    return outcome


def _write_result(run: PreparedRun) -> RunOutcome:
    """result.nc and summary.json of the finished run: by the output worker when it is there
    and able, else here (then `outcome.result` holds the result)."""
    sim, out, worker = run.sim, run.out, run.worker
    clock = time.perf_counter()
    outcome = RunOutcome(run, "complete")
    if worker is not None and worker.alive:
        check_probe(worker, sim, out, wait=True)
        opts = run.options
        outcome.summary = worker.write(sim.record(), out, opts.dpi, opts.figure_format)
    if outcome.summary is not None:
        outcome.written = [out / "result.nc", out / "summary.json"]
    else:  # no worker, or it could not write: here, as it always was
        run.worker = None
        outcome.result = sim.partial_result()
        outcome.summary = outcome.result.summary
        if not _save_or_rescue(outcome, outcome.result, checkpoint=False):
            outcome.status = "not written"
    run.phases["writing"] = time.perf_counter() - clock
    return outcome


def _result_of(outcome: RunOutcome) -> RunResult:
    """The run's result, built here if the worker wrote it."""
    if outcome.result is None:
        outcome.result = outcome.sim.partial_result()
    return outcome.result


def _draw_figures(outcome: RunOutcome, show_progress: bool = False) -> list[Path]:
    """The run's figures (by the output worker when it wrote the result) and its animation
    (show_progress: with a bar of its frames on stderr, as the run had one)."""
    from ..view.animation import animate, tqdm_progress
    from ..view.run_figures import save_figures

    run = outcome.run
    fmt, dpi = run.options.figure_format, run.options.dpi
    if run.worker is not None:
        written = collect_figures(run.worker, run.out, dpi, fmt)
    else:
        assert outcome.result is not None
        written = save_figures(outcome.result.dataset, run.out, dpi, fmt)
    if run.options.animate:  # drawn here, from a result built in this process
        gif = run.out / "coverage.gif"
        bar = tqdm_progress(gif.name) if show_progress else None
        written += animate(_result_of(outcome).animation_dataset(), gif, progress=bar)
    return written


def collect_figures(worker: Any, out: Path, dpi: float = 150, fmt: str = "png") -> list[Path]:
    """The run's figures from the output worker (`render.OutputWorker`, which has written
    result.nc and summary.json and draws meanwhile); what it could not draw is drawn here from
    result.nc. The paths in `run_figures.save_figures`' order."""
    names = list(worker.figures)
    drawn, failed = worker.collect()
    if failed:
        from ..sim.result import load_result
        from ..view.run_figures import save_figure

        ds = load_result(out / "result.nc")
        drawn |= {name: save_figure(ds, name, out, dpi, fmt) for name in failed}
    return [drawn[name] for name in names]


def write_view(result: RunResult, out: Path) -> list[Path]:
    """The replay of a run: its frame store (frames.nc, when it kept frames) and its page
    (view.html)."""
    from ..view.frame_store import FRAMES_FILE, frames_dataset, save_frames
    from ..view.replay import VIEW_FILE, write_replay

    ds = result.dataset
    written = []
    frames = None
    if result.frames is not None:
        fr = result.frames
        in_domain = ds["in_domain"].values if "in_domain" in ds else None
        frames = frames_dataset(fr["frame_time"].values, fr["coverage_frames"].values,
                                float(ds.attrs["c_star"]), in_domain)  # fmt: skip
        written.append(save_frames(frames, out / FRAMES_FILE))
    written.append(write_replay(ds, out / VIEW_FILE, frames))
    return written


def record_phases(summary: dict[str, Any], out: Path, phases: dict[str, float]) -> None:
    """Add the wall time of each phase [s] to summary.json (`phase_times_s`; rewritten after
    the figures, which come last)."""
    from ..io.atomic import summary_text, write_text_atomic

    summary["phase_times_s"] = {k: round(v, 3) for k, v in phases.items()}
    write_text_atomic(out / "summary.json", summary_text(summary))


# ------------------------------------------------------------------------- the Python API


class ResultNotWritten(OSError):
    """`run_scenario(out=...)`: the run ended but its result could not be written into `out`.
    `result` holds it; `rescued.where` is the directory it went to instead (None: none)."""

    def __init__(self, message: str, result: RunResult | None, rescued: Rescued | None) -> None:
        super().__init__(message)
        self.result = result
        self.rescued = rescued


def run_scenario(
    scenario: str | Path | Scenario = "paper",
    seed: int | None = None,
    overrides: list[str] | None = None,
    trust_code: bool = False,
    *,
    out: str | Path | None = None,
    overwrite: bool = False,
    figures: bool = True,
    animate: bool = False,
    view: bool = False,
    checkpoint_every: float | None = None,
    resume: str | Path | None = None,
    progress: Progress | None = None,
) -> RunResult:
    """`anisocov.run`: run a scenario and return its result; with `out`, also write it there
    as `anisocov run --out` does (see `anisocov.run` for the arguments)."""
    from ..config.loading import load_scenario
    from ..config.scenario import Scenario

    if resume is None and out is None:
        wants = [k for k, v in (("animate", animate), ("view", view),
                                ("checkpoint_every", checkpoint_every)) if v]  # fmt: skip
        if wants:
            raise RunRefused(f"{', '.join(wants)} write into a directory: give out=")
        from ..sim.simulation import Simulation

        scn = scenario if isinstance(scenario, Scenario) else load_scenario(scenario, overrides)
        return Simulation(scn, seed, trust_code=trust_code).run(progress)
    options = RunOptions(not figures, animate, view, checkpoint_every)
    with contextlib.ExitStack() as stack:
        if resume is not None:
            if out is not None or seed is not None or overrides or scenario != "paper":
                raise RunRefused(
                    "resume takes no scenario, seed, overrides or out: they come from the "
                    "checkpoint"
                )
            run = prepare_resume(resume, options, stack=stack)
        else:
            run = prepare_run(
                scenario, out, seed=seed, overrides=overrides or (), overwrite=overwrite,
                trust_code=trust_code, options=options, stack=stack,
            )  # fmt: skip
        outcome = execute_run(run, progress)
    for note in outcome.notes:
        log.warning("%s", note)
    if outcome.status == "failed":
        assert outcome.error is not None
        raise outcome.error
    result = outcome.result if outcome.result is not None else outcome.sim.partial_result()
    if outcome.rescued is not None:
        raise ResultNotWritten("; ".join(outcome.notes), result, outcome.rescued)
    return result


__all__ = [
    "PreparedRun",
    "ResultNotWritten",
    "RunOptions",
    "RunOutcome",
    "RunRefused",
    "collect_figures",
    "execute_run",
    "kernel_cache_cold",
    "prepare_resume",
    "prepare_run",
    "record_phases",
    "run_scenario",
    "write_view",
]
