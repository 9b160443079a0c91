"""The `anisocov` command line: parsing and printing only. Each command turns its arguments
into calls of the layers below (the run service of `study` for `run`) and their answers into
lines and exit statuses (0 ok, 1 failed after it started, 2 bad input, 130 / 143 signals).

Layer: the top of the package (below only `anisocov/__init__`'s public names). It may import
every layer.

The `anisocov` command line: run, validate, show, plot, figure, sweep, sweep-report,
compare, view.

Exit status: 0 success, 2 bad input (scenario, arguments, output directory; nothing written),
1 a run that failed after it started, 130 / 143 a run stopped by SIGINT / SIGTERM (partial
result and checkpoint written).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from .._version import __version__
from ..io.atomic import PROBE
from ..io.outdir import _IN_USE, OutdirError, _in_use, _lock_outdir

if TYPE_CHECKING:  # the commands import what they need, so that --help answers at once
    from ..config.scenario import Scenario
    from ..config.sections import ScenarioError

log = logging.getLogger("anisocov")

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class UsageError(Exception):
    """Bad command-line input: reported as one message with exit status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad argument raises UsageError (one line, status 2) instead of
    printing the usage block and exiting."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see `{self.prog} --help`)")


def _setup_error(err: Exception) -> ScenarioError:
    """A scenario that validated but cannot be set up (placement, grid size, overflow)."""
    from ..config.sections import ScenarioError

    if isinstance(err, ScenarioError):
        return err
    return ScenarioError(f"the scenario cannot be set up: {type(err).__name__}: {err}")


def _add_scenario_args(p: argparse.ArgumentParser, optional: bool = True) -> None:
    p.add_argument(
        "scenario",
        nargs="?" if optional else None,
        default="paper",
        help="scenario file (.toml) or built-in name (default: paper; see `anisocov show --list`)",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario value, e.g. --set coverage.k_u=1.0 (repeatable)",
    )


def _add_trust_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--trust-code",
        action="store_true",
        help="allow the scenario to name Python code to import and run: a 'module:Class' "
        "policy, a learned model's 'module:function' or a saved Stable-Baselines3 file "
        "(refused without this flag; docs/safety.md)",
    )


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(
        prog="anisocov",
        description="Multi-robot dynamic coverage with anisotropic sensing and collision "
        "avoidance (Panagou, Stipanovic & Voulgaris).",
    )
    ap.add_argument("--version", action="version", version=f"anisocov {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a scenario and write results and figures")
    _add_scenario_args(run)
    run.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output directory (default: out/<scenario>-seed<N>); must be new or empty",
    )
    run.add_argument("--seed", type=int, default=None, help="random seed (default: scenario's)")
    run.add_argument("--animate", action="store_true", help="also write coverage.gif (and .mp4)")
    run.add_argument("--no-figures", action="store_true", help="write data files only")
    run.add_argument(
        "--view",
        action="store_true",
        help="also write view.html, a replay to open in a browser (and its frames.nc; "
        "docs/view.md)",
    )
    run.add_argument(
        "--overwrite",
        action="store_true",
        help="allow replacing anisocov output files in a non-empty --out",
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--verbose",
        action="store_true",
        help="also print how long each phase took (setup, simulation, writing, figures)",
    )
    run.add_argument(
        "--checkpoint-every",
        type=float,
        default=None,
        metavar="T",
        help="save a checkpoint into --out every T simulated seconds (resume with --resume)",
    )
    run.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="DIR",
        help="continue the run whose checkpoint is in DIR; results are written there",
    )
    _add_trust_arg(run)

    val = sub.add_parser("validate", help="check a scenario file without running it")
    _add_scenario_args(val, optional=False)

    show = sub.add_parser("show", help="print a scenario with every value resolved")
    _add_scenario_args(show)
    show.add_argument("--list", action="store_true", help="list the built-in scenarios")

    plot = sub.add_parser("plot", help="remake the figures from a saved result.nc")
    plot.add_argument("result", type=Path, help="result.nc or the run directory holding it")
    plot.add_argument(
        "--out",
        type=Path,
        default=None,
        help="directory for the figures (default: next to result.nc)",
    )
    plot.add_argument("--animate", action="store_true", help="also write coverage.gif")

    view = sub.add_parser(
        "view",
        help="write an HTML replay of a run, or the bands and table of a sweep or compare, "
        "to open in a browser (docs/view.md)",
    )
    view.add_argument(
        "dir", type=Path, help="a run's --out directory (result.nc) or a sweep's/compare's"
    )
    view.add_argument(
        "--html",
        type=Path,
        default=None,
        metavar="FILE",
        help="the page to write (default: DIR/view.html)",
    )

    fig = sub.add_parser(
        "figure", help="draw a model figure: sensing (Fig. 2) or avoidance (Fig. 4)"
    )
    fig.add_argument("which", choices=["sensing", "avoidance"])
    fig.add_argument(
        "--out",
        type=Path,
        default=None,
        help="PNG path (default: fig2_sensing.png or fig4_avoidance.png in the current directory)",
    )
    fig.add_argument("--scenario", default="paper", help="scenario giving R, r, alpha, beta")
    fig.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")

    swp = sub.add_parser(
        "sweep", help="run a parameter sweep on Dask (resumable); one table row per run"
    )
    swp.add_argument("sweep_file", type=Path, help="sweep file (.toml), see docs/sweeps.md")
    swp.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output directory (default: out/sweep-<file stem>); an existing sweep's is resumed",
    )
    swp.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="use the Dask cluster at ADDRESS (e.g. tcp://10.0.0.5:8786) instead of starting a "
        "local one; 'synchronous' runs in this process without Dask",
    )
    swp.add_argument(
        "--workers", type=int, default=None, help="local cluster size (default: one per CPU)"
    )
    swp.add_argument(
        "--keep-results", action="store_true", help="also keep results/<run_id>/result.nc"
    )
    swp.add_argument(
        "--retry-failed", action="store_true", help="run again the runs recorded as failed"
    )
    swp.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a different sweep found in --out (its records are deleted)",
    )
    swp.add_argument(
        "--worker-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="wait this long for a cluster's first worker, and let a cluster go this long "
        "without workers, before the sweep stops (default: 60)",
    )
    swp.add_argument(
        "--run-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="stop a run that takes longer than this (wall time) and record it as failed; "
        "each run is then done in a child process that is killed at the deadline "
        "(default: no limit)",
    )
    swp.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_trust_arg(swp)

    rep = sub.add_parser("sweep-report", help="figures and a markdown table of a sweep's results")
    rep.add_argument("sweep_dir", type=Path, help="the --out directory of `anisocov sweep`")

    cmp = sub.add_parser(
        "compare",
        help="run policies x seeds of a scenario under the same limits; a table per policy "
        "(docs/compare.md)",
    )
    _add_scenario_args(cmp)
    cmp.add_argument(
        "--policies",
        default=None,
        metavar="A,B,...",
        help="comma-separated policy names (default: paper,printed,lawnmower,cvt,isotropic,random)",
    )
    cmp.add_argument(
        "--seeds",
        default="20",
        metavar="N|A,B,...",
        help="N: the seeds 0..N-1 (default 20); or a comma-separated list of seeds",
    )
    cmp.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output directory (default: out/compare-<scenario>); an existing compare's is resumed",
    )
    cmp.add_argument(
        "--max-speed",
        type=float,
        default=None,
        metavar="M/S",
        help="|u| limit of every policy (default: the scenario's policy.max_speed, else the "
        "paper's coverage-mode bound k_u 3 C*^2 int|dS/ds|)",
    )
    cmp.add_argument(
        "--max-turn-rate",
        type=float,
        default=None,
        metavar="RAD/S",
        help="|omega| limit of every policy (default: the scenario's policy.max_turn_rate, else "
        "max(avoidance.omega_max, k_omega 3 C*^2 int|dS/dtheta|))",
    )
    cmp.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="as `anisocov sweep`: a Dask scheduler address, or 'synchronous'",
    )
    cmp.add_argument(
        "--workers", type=int, default=None, help="local cluster size (default: one per CPU)"
    )
    cmp.add_argument(
        "--retry-failed", action="store_true", help="run again the runs recorded as failed"
    )
    cmp.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a different compare or sweep found in --out (its records are deleted)",
    )
    cmp.add_argument(
        "--worker-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="as `anisocov sweep` (default: 60)",
    )
    cmp.add_argument(
        "--run-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="as `anisocov sweep`: stop a run that takes longer and record it as failed "
        "(default: no limit)",
    )
    cmp.add_argument("--no-figures", action="store_true", help="the tables only")
    cmp.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_trust_arg(cmp)
    return ap


# --------------------------------------------------------------------------- commands


def _check_outdir(out: Path, overwrite: bool, locked: bool = False) -> None:
    """Refuse an --out that is a file, in use, or not empty (unless overwrite). locked: this
    process holds its lock."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a directory")
    if not locked and _in_use(out):
        raise UsageError(_IN_USE.format(out=out))
    try:  # the lock and probe files of a run are not results
        non_empty = out.is_dir() and any(not p.name.startswith(".anisocov") for p in out.iterdir())
    except OSError as err:
        raise UsageError(f"--out {out} cannot be read: {err.strerror or err}") from None
    if non_empty and not overwrite:
        raise UsageError(
            f"--out {out} is not empty; choose a new directory or pass --overwrite "
            "(files not written by anisocov are never removed)"
        )


MAX_SEED = 2**63 - 1  # the NetCDF `seed` attribute is a signed 64-bit integer
_MARGIN = 4 * 2**20  # bytes for figures and file overheads in the free-space check


def _run_files() -> list[str]:
    """Every file name `anisocov run` may write into --out (what --overwrite replaces)."""
    from ..sim.checkpoint import CHECKPOINT_NAME
    from ..view.frame_store import FRAMES_FILE
    from ..view.replay import VIEW_FILE
    from ..view.run_figures import FIGURE_FILES

    names = ["result.nc", "summary.json", CHECKPOINT_NAME, "coverage.gif", "coverage.mp4"]
    names += [VIEW_FILE, FRAMES_FILE]
    return names + list(FIGURE_FILES.values())


def _remove_leftovers(out: Path) -> None:
    """Delete temporary files that interrupted writes of earlier runs left in `out`."""
    prefixes = tuple(f".{name}." for name in [*_run_files(), f"{PROBE}.nc", f"{PROBE}.json"])
    for p in out.glob(".*.tmp"):
        if p.name.startswith(prefixes):
            p.unlink(missing_ok=True)


def _remove_stale(out: Path, written: Sequence[Path]) -> None:
    """Delete the anisocov outputs in `out` that this run did not write (an earlier run's)."""
    keep = {p.name for p in written if p.parent == out}
    for name in _run_files():
        if name not in keep:
            (out / name).unlink(missing_ok=True)


def _estimated_bytes(sim: Any, checkpoints: bool) -> int:
    """An upper bound of the bytes the run writes (uncompressed NetCDF, checkpoints)."""
    scn = sim.setup.scenario
    cells = sim.setup.grid.nx * sim.setup.grid.ny
    records = sim.n_steps // scn.simulation.record_every + 2
    pairs = sim.n * (sim.n - 1) // 2 if sim.n <= 16 else 0
    per_record = 49 * sim.n + 8 * pairs + 24  # 6 float64 + 1 int8 per agent, pairs, time
    nc = records * per_record + (len(scn.simulation.snapshot_times) + 2) * cells * 8
    state = cells * 8 * (sim.n + 1 if scn.coverage.memory == "own" else 1)
    return nc + (nc + state if checkpoints else 0) + _MARGIN


def _probe_outdir(out: Path, sim: Any, checkpoints: bool, worker: Any = None) -> None:
    """Refuse (UsageError) before the run when its result could not be stored in `out`: check
    free space, and write the result of the state at hand (`result.probe_problem`), or have
    the output worker try it while the run goes on (`_check_probe`)."""
    _check_space(out, sim, checkpoints)
    if worker is not None and worker.probe(sim.record(), out):
        return
    from ..sim.result import probe_problem

    problem = probe_problem(sim.record(), out)
    if problem is not None:
        raise UsageError(problem)


def _check_probe(worker: Any, run: _Run, wait: bool) -> None:
    """The output worker's verdict on the output directory (`_probe_outdir`): UsageError when
    the result could not be stored there (the run stops: nothing is written), and the check
    made here when the worker is gone. Nothing when the verdict is still to come (not wait)."""
    state, problem = worker.probe_problem(wait)
    if state == "lost":
        from ..sim.result import probe_problem

        problem = probe_problem(run.sim.record(), run.out)
        worker.close()
    if problem is not None:
        raise UsageError(problem)


def _check_space(out: Path, sim: Any, checkpoints: bool) -> None:
    """Refuse (UsageError) an `out` without the free space the run may write."""
    need = _estimated_bytes(sim, checkpoints)
    free = shutil.disk_usage(out).free
    if free < need:
        raise UsageError(
            f"--out {out} has {free / 1e6:.1f} MB free; this run may write up to "
            f"{need / 1e6:.1f} MB: free space or choose another directory"
        )


def _kernel_cache_cold(sim: Any) -> bool:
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


class _Run:
    """What `anisocov run` needs: the simulation, where it writes, the run's options, and the
    output worker that writes and draws (`render.OutputWorker`; None: this process does)."""

    def __init__(self, sim: Any, out: Path, options: dict[str, Any], worker: Any) -> None:
        self.sim, self.out, self.options, self.worker = sim, out, options, worker


def _worker_for(sim: Any, worker: Any, out: Path, stack: contextlib.ExitStack) -> Any:
    """The output worker when it pays for this run (`render.worth_it`), else None (closed:
    a short run writes and draws here for less than it would wait for a worker). Called
    with `out` locked: however the run ends, the worker is ended first, then any file it was
    writing is removed (`_remove_leftovers`), then the lock is let go."""
    if worker is None:
        return None
    from ..view import render

    if not render.worth_it(sim.n_steps - sim.step_index):
        worker.close()
        return None
    stack.callback(_remove_leftovers, out)
    stack.callback(worker.close)
    return worker


def _prepare_run(args: argparse.Namespace, stack: contextlib.ExitStack, worker: Any) -> _Run:
    """The run and its (locked) output directory; raises before the simulation starts when
    input, output directory or result values are bad (or, with an output worker, while it runs:
    `_check_probe`)."""
    from ..config.loading import load_scenario
    from ..config.scenario import check_run_limits
    from ..sim.checkpoint import CheckpointError, read_checkpoint
    from ..sim.simulation import Simulation

    every = args.checkpoint_every
    if every is not None and not (every > 0 and math.isfinite(every)):
        raise UsageError(f"--checkpoint-every must be a finite number > 0 seconds, got {every}")
    if args.resume is not None:
        if args.scenario != "paper" or args.overrides or args.seed is not None or args.out:
            raise UsageError(
                "--resume takes no scenario, --set, --seed or --out: they come from the checkpoint"
            )
        if not args.resume.is_dir():
            raise UsageError(f"--resume {args.resume} is not a directory")
        _lock_outdir(args.resume, stack)
        try:
            ck = read_checkpoint(args.resume)
        except CheckpointError as err:
            raise UsageError(str(err)) from None
        saved = ck.options
        options = {
            "no_figures": bool(args.no_figures or saved.get("no_figures", False)),
            "animate": bool(args.animate or saved.get("animate", False)),
            "view": bool(args.view or saved.get("view", False)),
            "checkpoint_every": every if every is not None else saved.get("checkpoint_every"),
        }
        _remove_leftovers(args.resume)
        if options["no_figures"] and worker is not None:
            worker.close()  # the resumed run draws no figures
            worker = None
        worker = _worker_for(ck.simulation, worker, args.resume, stack)
        _probe_outdir(args.resume, ck.simulation, bool(options["checkpoint_every"]), worker)
        return _Run(ck.simulation, args.resume, options, worker)
    scn = load_scenario(args.scenario, args.overrides)
    _require_trust(scn, args.trust_code)
    seed = scn.seed if args.seed is None else args.seed
    what = "the scenario's seed" if args.seed is None else "--seed"
    if seed < 0:
        raise UsageError(f"{what} must be >= 0, got {seed}")
    if seed > MAX_SEED:
        raise UsageError(
            f"{what} must be at most 2**63 - 1 = {MAX_SEED} (result.nc stores it as a 64-bit "
            f"integer), got {seed}"
        )
    safe_name = "".join(c if c.isalnum() or c in "-_." else "_" for c in scn.name) or "run"
    out = args.out if args.out is not None else Path("out") / f"{safe_name}-seed{seed}"
    _check_outdir(out, args.overwrite)
    frame_interval = scn.simulation.duration / 200 if args.animate or args.view else None
    try:  # every input error surfaces here, before anything is written
        check_run_limits(scn, frame_interval)  # the --animate frames count too
        sim = Simulation(scn, seed, frame_interval, trust_code=args.trust_code)
    except (ValueError, ArithmeticError, MemoryError) as err:
        raise _setup_error(err) from None
    if args.view:
        _check_view_fits(sim)
    if every is not None:
        from ..sim.checkpoint import checkpointable

        why_not = checkpointable(sim)
        if why_not is not None:
            raise UsageError(f"--checkpoint-every: {why_not}")
    _lock_outdir(out, stack)
    _check_outdir(out, args.overwrite, locked=True)  # again, now that no other run can write
    _remove_leftovers(out)
    worker = _worker_for(sim, worker, out, stack)
    _probe_outdir(out, sim, every is not None, worker)
    options = {
        "no_figures": args.no_figures,
        "animate": args.animate,
        "view": args.view,
        "checkpoint_every": every,
    }
    return _Run(sim, out, options, worker)


def _check_view_fits(sim: Any) -> None:
    """`run --view`: UsageError before the run when even the smallest replay of this team and
    grid (two instants, no frames: `replay_size.page_bytes`) is over
    `replay_size.MAX_PAGE_BYTES`."""
    from ..sim.result import MAX_PAIRS_AGENTS
    from ..view.replay_size import MAX_PAGE_BYTES, page_bytes

    n, cells = sim.n, sim.setup.grid.in_domain.size
    pairs = n * (n - 1) // 2 if n <= MAX_PAIRS_AGENTS else 0
    least = page_bytes(n, 2, pairs, 0, cells)
    if least > MAX_PAGE_BYTES:
        raise UsageError(
            f"--view: the replay of {n} agents on {cells} cells would be at least "
            f"{least / 1e6:.0f} MB, over the page limit of {MAX_PAGE_BYTES / 1e6:.0f} MB "
            "(anisocov.view.replay_size.MAX_PAGE_BYTES); run without --view, or with fewer "
            "agents or coarser cells (domain.cell)"
        )


def _save_or_rescue(run: _Run, result: Any, checkpoint: bool) -> list[Path] | None:
    """Write the result (and a checkpoint) into --out; when that fails, into a new directory
    under the system's temporary directory (or the current one), saying where. Returns the
    paths written into --out, or None when the result went elsewhere."""
    from ..sim.checkpoint import save_checkpoint

    try:
        written = list(result.save(run.out))
        if checkpoint:
            written.append(save_checkpoint(run.sim, run.out, run.options))
        return written
    except Exception as err:
        reason = f"{type(err).__name__}: {getattr(err, 'strerror', None) or err}"
        with contextlib.suppress(OSError):  # HDF5 reports a full disk as EACCES
            reason += f"; {shutil.disk_usage(run.out).free / 1e6:.1f} MB free there"
    for parent in (None, "."):
        try:
            rescue = Path(tempfile.mkdtemp(prefix="anisocov-rescue-", dir=parent))
            result.save(rescue)
            if checkpoint:
                save_checkpoint(run.sim, rescue, run.options)
        except Exception:
            continue
        then = f"; continue with: anisocov run --resume {rescue}" if checkpoint else ""
        print(f"anisocov: could not write to {run.out} ({reason}); the result "
              f"(complete = {str(run.sim.complete).lower()}) is kept in {rescue}{then}",
              file=sys.stderr)  # fmt: skip
        return None
    print(f"anisocov: could not write the result to {run.out} ({reason}) nor to a temporary "
          "directory; the result is lost", file=sys.stderr)  # fmt: skip
    return None


def cmd_run(args: argparse.Namespace) -> int:
    with contextlib.ExitStack() as stack:
        return _run(args, stack)


def _run(args: argparse.Namespace, stack: contextlib.ExitStack) -> int:
    worker = None
    if not args.no_figures:  # first: they import xarray and matplotlib while this process sets up
        from ..view import render

        worker = stack.enter_context(render.OutputWorker())
    from ..sim.simulation import SimulationError

    clock = time.perf_counter()
    run = _prepare_run(args, stack, worker)
    phases = {"setup": time.perf_counter() - clock}
    sim, out, opts, worker = run.sim, run.out, run.options, run.worker
    scn = sim.setup.scenario
    every = opts["checkpoint_every"]
    if _kernel_cache_cold(sim):
        print("anisocov: compiling kernels (once; later runs use the cache)...", file=sys.stderr)
    clock = time.perf_counter()
    try:
        sim.advance(
            progress=_progress(None if args.quiet else _progress_bar(sim), run),
            every=100,
            checkpoint=(lambda s: _save_checkpoint(s, out, opts)) if every else None,
            checkpoint_every=every,
        )
    except SimulationError as err:
        result = sim.partial_result()
        written = _save_or_rescue(run, result, checkpoint=False)
        if written is not None:
            _remove_stale(out, written)
            print(f"anisocov: run failed: {err}; partial results (complete = false) in {out}",
                  file=sys.stderr)  # fmt: skip
        return EXIT_FAILED
    if not sim.complete:
        from ..sim.checkpoint import checkpointable
        from ..sim.simulation import STOP_GRACE_S

        why_not = checkpointable(sim)
        if sim.abandoned_step:
            why_not = (
                f"step {sim.step_index} had not ended {STOP_GRACE_S:g} s after the signal and "
                "was abandoned, so the state is the one inside it"
            )
        written = _save_or_rescue(run, sim.partial_result(), checkpoint=why_not is None)
        if written is not None:
            _remove_stale(out, written)
            then = (
                f"continue with: anisocov run --resume {out}"
                if why_not is None
                else f"it cannot be resumed: {why_not}"
            )
            print(
                f"anisocov: interrupted at t = {sim.step_index * sim.dt:g} s; partial results "
                f"(complete = false) in {out}; {then}",
                file=sys.stderr,
            )
        return 128 + (sim.stop_signal or 2)
    phases["simulation"] = time.perf_counter() - clock
    clock = time.perf_counter()
    result, summary = None, None
    if worker is not None and worker.alive:
        _check_probe(worker, run, wait=True)
        summary = worker.write(sim.record(), out)
    if summary is not None:
        written = [out / "result.nc", out / "summary.json"]
    else:  # no worker, or it could not write: here, as it always was
        worker = None
        result = sim.partial_result()
        summary = result.summary
        maybe = _save_or_rescue(run, result, checkpoint=False)
        if maybe is None:
            return EXIT_FAILED
        written = maybe
    phases["writing"] = time.perf_counter() - clock
    if not opts["no_figures"]:
        from ..view import animation, run_figures

        clock = time.perf_counter()
        if worker is not None:
            written += _collect_figures(worker, out)
        else:
            assert result is not None
            written += run_figures.save_figures(result.dataset, out)
        if opts["animate"]:  # drawn here, from a result built in this process
            result = result if result is not None else sim.partial_result()
            written += animation.animate(result.animation_dataset(), out / "coverage.gif")
        phases["figures"] = time.perf_counter() - clock
    if opts.get("view"):
        clock = time.perf_counter()
        result = result if result is not None else sim.partial_result()
        written += _write_view(result, out)
        phases["view"] = time.perf_counter() - clock
    _record_phases(summary, out, phases, args.verbose)
    _remove_stale(out, written)
    s = summary
    print(
        f"{scn.name} seed {sim.setup.seed}: covered {100 * s['coverage_fraction']:.2f}% of D "
        f"at t = {s['t_final']:g} s (E/E0 = {s['normalized_error']:.6f}), min pair distance "
        f"{_fmt(s['min_pair_distance'])} m (r = {scn.avoidance.safety_radius:g}), "
        f"{len(s['supervisor_activations'])} supervisor activations, "
        f"{s['wall_time_s']:.1f} s wall"
    )
    for p in written:
        print(f"  wrote {p}")
    return EXIT_OK


def _save_checkpoint(sim: Any, out: Path, options: dict[str, Any]) -> None:
    from ..sim.checkpoint import save_checkpoint

    save_checkpoint(sim, out, options)


def _progress(bar: Any, run: _Run) -> Any:
    """The simulation's progress hook: the progress bar, and the output worker's verdict on
    the output directory (`_check_probe`) as soon as it comes."""
    worker = run.worker

    def update(s: Any) -> None:
        if bar is not None:
            bar(s)
        if worker is not None and worker.alive:
            _check_probe(worker, run, wait=False)

    return update if bar is not None or worker is not None else None


def _collect_figures(worker: Any, out: Path) -> list[Path]:
    """The run's figures from the output worker (`render.OutputWorker`, which has written
    result.nc and summary.json and draws meanwhile); what it could not draw is drawn here from
    result.nc. The paths in `run_figures.save_figures`' order."""
    names = list(worker.figures)
    drawn, failed = worker.collect()
    if failed:
        from ..sim.result import load_result
        from ..view import run_figures

        ds = load_result(out / "result.nc")
        drawn |= {name: run_figures.save_figure(ds, name, out) for name in failed}
    return [drawn[name] for name in names]


def _write_view(result: Any, out: Path) -> list[Path]:
    """`run --view`: the frame store (frames.nc) and the replay page (view.html)."""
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


def _record_phases(
    summary: dict[str, Any], out: Path, phases: dict[str, float], verbose: bool
) -> None:
    """Add the wall time of each phase [s] to summary.json (`phase_times_s`; rewritten after
    the figures, which come last) and print them with --verbose."""
    from ..io.atomic import summary_text, write_text_atomic

    summary["phase_times_s"] = {k: round(v, 3) for k, v in phases.items()}
    write_text_atomic(out / "summary.json", summary_text(summary))
    if verbose:
        print("phases: " + ", ".join(f"{k} {v:.2f} s" for k, v in phases.items()))


def _fmt(x: Any) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def _progress_bar(sim: Any) -> Any:
    from tqdm import tqdm

    bar = tqdm(
        total=round(sim.n_steps * sim.dt),
        unit="sim s",
        desc=sim.setup.scenario.name,
        file=sys.stderr,
        dynamic_ncols=True,
        leave=True,
    )

    def update(s: Any) -> None:
        t = s.step_index * s.dt
        bar.update(round(t) - bar.n)
        modes = s.mode
        bar.set_postfix(
            covered=f"{100 * s.n_covered / s.n_domain:.1f}%",
            cov=int((modes == 0).sum()),
            avoid=int(((modes == 1) | (modes == 2)).sum()),
            transit=int((modes == 3).sum()),
            refresh=False,
        )
        if s.complete:
            bar.close()

    return update


def _require_trust(scn: Scenario, trust_code: bool) -> None:
    """UsageError (one line, exit 2) when the scenario names code and --trust-code is absent."""
    from ..policies import UntrustedCode, require_trust

    try:
        require_trust(scn, trust_code)
    except UntrustedCode as err:
        raise UsageError(str(err)) from None


def cmd_validate(args: argparse.Namespace) -> int:
    """Check a scenario and its set-up; code it names is never imported (only its name's
    form is checked), and the answer says so."""
    from ..config.loading import load_scenario
    from ..policies import named_code
    from ..world.setup import build_setup

    scn = load_scenario(args.scenario, args.overrides)
    code = named_code(scn)
    try:  # also checks that seeded placements are possible
        build_setup(scn, sensor="sector" if code else None)
        described = _describe(scn)
    except (ValueError, ArithmeticError, MemoryError) as err:
        raise _setup_error(err) from None
    print(f"{args.scenario}: OK ({described})")
    for what in code:
        print(
            f"  not checked: {what}; validate imports and runs no such code (`anisocov run "
            "--trust-code` checks it before the run)"
        )
    return EXIT_OK


def _describe(scn: Scenario) -> str:
    from ..world.gains import k_av

    return (
        f"scenario '{scn.name}', {scn.agents.count} agents, "
        f"{scn.domain.width:g} x {scn.domain.height:g} m at {scn.domain.cell:g} m, "
        f"{scn.simulation.duration:g} s at dt = {scn.simulation.dt:g} s, "
        f"k_av = {k_av(scn):.2f}, law = {scn.coverage.law}, memory = {scn.coverage.memory}"
    )


def cmd_show(args: argparse.Namespace) -> int:
    from ..config.loading import builtin_names, load_scenario

    if args.list:
        for name in builtin_names():
            print(name)
        return EXIT_OK
    scn = load_scenario(args.scenario, args.overrides)
    print(scn.to_toml(), end="")
    return EXIT_OK


RESULT_VARIABLES = (
    "time", "pos_x", "pos_y", "theta", "mode", "pair_distance", "nearest_distance",
    "normalized_error", "covered_fraction", "coverage_snapshot", "snapshot_time",
    "final_coverage", "in_domain", "x", "y",
)  # fmt: skip
"""What `plot` reads from a result.nc (docs/result-format.md)."""


def cmd_plot(args: argparse.Namespace) -> int:
    from ..sim.result import load_result
    from ..view import animation, run_figures

    src = args.result / "result.nc" if args.result.is_dir() else args.result
    if not src.is_file():
        raise UsageError(f"no result file at {src}")
    try:
        ds = load_result(src)
    except Exception as err:  # netCDF4/xarray raise several types for unreadable files
        raise UsageError(f"{src} is not a readable anisocov result: {err}") from None
    missing = sorted(set(RESULT_VARIABLES) - set(ds.variables))
    if "anisocov_version" not in ds.attrs or missing:
        what = f"no {', '.join(missing)}" if missing else "no anisocov_version attribute"
        raise UsageError(f"{src} is not an anisocov result ({what})")
    out = args.out if args.out is not None else src.parent
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a directory (it takes a directory)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(f"--out {out} cannot be created: {err.strerror or err}") from None
    written = run_figures.save_figures(ds, out)
    if args.animate:
        written += animation.animate(ds, out / "coverage.gif")
    for p in written:
        print(f"wrote {p}")
    return EXIT_OK


def _html_target(path: Path) -> Path:
    """Refuse (UsageError) a --html path the page cannot be written to, before any work."""
    if path.is_dir():
        raise UsageError(f"--html {path} is a directory; give the path of the page to write")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"--html {path}: the directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise UsageError(f"--html {path} is not writable (no write permission)")
    return path


def cmd_view(args: argparse.Namespace) -> int:
    from ..view.frame_store import FRAMES_FILE
    from ..view.replay import VIEW_FILE

    where: Path = args.dir
    if where.is_file() and where.suffix == ".nc":
        where = where.parent
    if not where.is_dir():
        raise UsageError(f"no run or sweep directory at {where}")
    is_run = (where / "result.nc").is_file()
    if not is_run and not (where / "sweep.json").is_file():
        raise UsageError(
            f"{where} is neither a run directory (no result.nc, see `anisocov run`) nor a sweep "
            "or compare directory (no sweep.json): nothing to view"
        )
    html = _html_target(args.html if args.html is not None else where / VIEW_FILE)
    if is_run:
        from ..sim.result import load_result
        from ..view.frame_store import load_frames
        from ..view.replay import write_replay

        src = where / "result.nc"
        try:
            ds = load_result(src)
        except Exception as err:  # netCDF4/xarray raise several types for unreadable files
            raise UsageError(f"{src} is not a readable anisocov result: {err}") from None
        missing = sorted({*RESULT_VARIABLES, "sensing_radius", "half_angle", "safety_radius"}
                         - set(ds.variables) - set(ds.attrs))  # fmt: skip
        if "anisocov_version" not in ds.attrs or missing:
            what = f"no {', '.join(missing)}" if missing else "no anisocov_version attribute"
            raise UsageError(f"{src} is not an anisocov result ({what})")

        def write() -> Path:
            return write_replay(ds, html, load_frames(where / FRAMES_FILE))
    else:
        from ..study.sweep_view import write_sweep_view

        def write() -> Path:
            return write_sweep_view(where, html)

    try:
        path = write()
    except OSError as err:
        raise UsageError(f"--html {html} is not writable: {err.strerror or err}") from None
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")
    return EXIT_OK


def cmd_figure(args: argparse.Namespace) -> int:
    from ..config.loading import load_scenario
    from ..model.avoidance import AvoidanceParams
    from ..model.sensing import Footprint
    from ..view import model_figures

    scn = load_scenario(args.scenario, args.overrides)
    fp = Footprint(scn.sensing.radius, scn.sensing.half_angle)
    if args.which == "sensing":
        out = args.out or Path("fig2_sensing.png")
        written = model_figures.plot_sensing(fp, out)
    else:
        out = args.out or Path("fig4_avoidance.png")
        params = AvoidanceParams(
            scn.sensing.radius, scn.avoidance.safety_radius, scn.sensing.half_angle, scn.beta
        )
        written = model_figures.plot_avoidance(params, out)
    print(f"wrote {written}")
    return EXIT_OK


def cmd_sweep(args: argparse.Namespace) -> int:
    import math

    from ..study.sweep import (
        WORKER_TIMEOUT_S,
        SweepInterrupted,
        SweepOutcome,
        check_run_timeout,
        check_workers,
        run_sweep,
    )

    check_workers(args.workers)
    if args.workers is not None and args.scheduler is not None:
        raise UsageError("--workers sizes the local cluster; it cannot go with --scheduler")
    timeout = WORKER_TIMEOUT_S if args.worker_timeout is None else args.worker_timeout
    if not 0 < timeout < math.inf:
        raise UsageError(f"--worker-timeout must be a positive number of seconds, got {timeout}")
    run_timeout = check_run_timeout(args.run_timeout)
    out = args.out if args.out is not None else Path("out") / f"sweep-{args.sweep_file.stem}"

    def report(done: SweepOutcome) -> None:
        print(
            f"{done.account()} ({done.executed} run now, {done.reused} found done in {out}); "
            f"{done.wall_time_s:.1f} s wall, {done.scheduler}"
        )
        for p in done.written:
            print(f"  wrote {p}")

    try:
        done = run_sweep(
            args.sweep_file,
            out,
            scheduler=args.scheduler,
            workers=args.workers,
            keep_results=args.keep_results,
            retry_failed=args.retry_failed,
            progress=not args.quiet,
            overwrite=args.overwrite,
            worker_timeout=timeout,
            run_timeout=run_timeout,
            trust_code=args.trust_code,
        )
    except SweepInterrupted as stop:
        report(stop.outcome)
        term = stop.signum == 15 or isinstance(stop.__cause__, _Terminated)  # 15: SIGTERM
        print(
            f"anisocov: {'terminated (SIGTERM)' if term else 'interrupted'}: "
            f"{stop.outcome.not_run} of {stop.outcome.total} runs not run; the same command "
            "resumes",
            file=sys.stderr,
        )
        return 143 if term else 130
    report(done)
    if done.not_run:
        print(
            f"anisocov: error: sweep stopped: {done.stopped}; {done.not_run} of {done.total} "
            "runs not run; the same command resumes",
            file=sys.stderr,
        )
    return EXIT_OK if done.failed == 0 and done.not_run == 0 else EXIT_FAILED


def cmd_sweep_report(args: argparse.Namespace) -> int:
    from ..study.sweep import sweep_report

    if not args.sweep_dir.is_dir():
        raise UsageError(f"no sweep directory at {args.sweep_dir}")
    for p in sweep_report(args.sweep_dir):
        print(f"wrote {p}")
    return EXIT_OK


def _seeds_arg(text: str) -> int | list[int]:
    try:
        if "," not in text:
            return int(text)
        return [int(x) for x in text.split(",")]
    except ValueError:
        raise UsageError(
            f"--seeds: expected a number of seeds (20) or a list of seeds (0,3,7), got {text!r}"
        ) from None


def cmd_compare(args: argparse.Namespace) -> int:
    from ..study.compare import DEFAULT_POLICIES, run_compare
    from ..study.sweep import (
        WORKER_TIMEOUT_S,
        SweepInterrupted,
        SweepOutcome,
        check_run_timeout,
        check_workers,
    )

    check_workers(args.workers)
    if args.workers is not None and args.scheduler is not None:
        raise UsageError("--workers sizes the local cluster; it cannot go with --scheduler")
    timeout = WORKER_TIMEOUT_S if args.worker_timeout is None else args.worker_timeout
    if not 0 < timeout < math.inf:
        raise UsageError(f"--worker-timeout must be a positive number of seconds, got {timeout}")
    run_timeout = check_run_timeout(args.run_timeout)
    seeds = _seeds_arg(args.seeds)
    policies = args.policies if args.policies is not None else ",".join(DEFAULT_POLICIES)
    out = args.out if args.out is not None else Path("out") / f"compare-{Path(args.scenario).stem}"

    def report(done: SweepOutcome) -> None:
        print(
            f"{done.account()} ({done.executed} run now, {done.reused} found done in {out}); "
            f"{done.wall_time_s:.1f} s wall, {done.scheduler}"
        )

    try:
        outcome = run_compare(
            args.scenario,
            policies,
            seeds,
            out,
            overrides=args.overrides,
            max_speed=args.max_speed,
            max_turn_rate=args.max_turn_rate,
            scheduler=args.scheduler,
            workers=args.workers,
            retry_failed=args.retry_failed,
            progress=not args.quiet,
            overwrite=args.overwrite,
            worker_timeout=timeout,
            figures=not args.no_figures,
            run_timeout=run_timeout,
            trust_code=args.trust_code,
        )
    except SweepInterrupted as stop:
        report(stop.outcome)
        term = stop.signum == 15 or isinstance(stop.__cause__, _Terminated)  # 15: SIGTERM
        print(
            f"anisocov: {'terminated (SIGTERM)' if term else 'interrupted'}: "
            f"{stop.outcome.not_run} of {stop.outcome.total} runs not run; the same command "
            "resumes",
            file=sys.stderr,
        )
        return 143 if term else 130
    done = outcome.sweep
    report(done)
    lim = outcome.limits
    print(
        f"limits for every policy: |u| <= {lim.max_speed:.6g} m/s ({lim.speed_source}), "
        f"|omega| <= {lim.max_turn_rate:.6g} rad/s ({lim.turn_source})"
    )
    for p in outcome.written:
        print(f"  wrote {p}")
    if done.not_run:
        print(
            f"anisocov: error: compare stopped: {done.stopped}; {done.not_run} of {done.total} "
            "runs not run; the same command resumes",
            file=sys.stderr,
        )
    return EXIT_OK if done.failed == 0 and done.not_run == 0 else EXIT_FAILED


COMMANDS = {
    "run": cmd_run,
    "validate": cmd_validate,
    "show": cmd_show,
    "plot": cmd_plot,
    "figure": cmd_figure,
    "sweep": cmd_sweep,
    "sweep-report": cmd_sweep_report,
    "compare": cmd_compare,
    "view": cmd_view,
}


class _Terminated(KeyboardInterrupt):
    """SIGTERM outside a run's step loop: unwinds like Ctrl-C, exit status 143."""


@contextlib.contextmanager
def _sigterm_like_ctrl_c() -> Iterator[None]:
    """While active, SIGTERM raises _Terminated (a KeyboardInterrupt) in the main thread, so
    batch schedulers and containers stop anisocov as Ctrl-C would (a run's step loop stops at
    a step boundary instead, see Simulation.run)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        raise _Terminated

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _is_scenario_error(err: Exception) -> bool:
    """Is err a ScenarioError (or a SweepError, CompareError, ...)? Without importing the
    scenario module: where it was never loaded, nothing could raise one."""
    module = sys.modules.get("anisocov.config.sections")
    return module is not None and isinstance(err, module.ScenarioError)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `anisocov` console script."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(message)s")
    try:
        with _sigterm_like_ctrl_c():
            args = _parser().parse_args(argv)
            return COMMANDS[args.command](args)
    except Exception as err:
        if not (isinstance(err, UsageError | OutdirError) or _is_scenario_error(err)):
            raise
        one_line = " ".join(str(err).splitlines())
        print(f"anisocov: error: {one_line}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except _Terminated:
        print("anisocov: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("anisocov: interrupted", file=sys.stderr)
        return 130


def console() -> None:
    """The `anisocov` console script: `main()`, then a prompt exit.

    Python's own shutdown takes the modules a run imports (numba's compiled kernels, xarray,
    pandas, scipy, matplotlib) apart one by one, 0.3-0.9 s on the project's machine after
    everything is written. When `main()` has returned and no other (non-daemon) thread is
    alive, the exit handlers registered with `atexit` run as they would, the standard streams
    are flushed, and the process ends with `os._exit` instead, with the same exit status. Any
    other case (a thread still running, an exception) exits the ordinary way. `main()` itself,
    as called from Python, is unaffected."""
    import atexit
    import threading

    code = main()
    if any(t.is_alive() and not t.daemon for t in threading.enumerate()
           if t is not threading.main_thread()):  # fmt: skip
        sys.exit(code)
    atexit._run_exitfuncs()  # what the interpreter would run at exit, in its order
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: the ordinary exit would report it
            sys.exit(code)
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    console()


__all__ = ["console", "main"]
