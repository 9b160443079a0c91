"""The `anisocov` command line: run, validate, show, plot, figure, sweep, sweep-report.

Exit status: 0 success, 2 bad input (scenario, arguments, output directory; nothing written),
1 a run that failed after it started.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from .scenario import Scenario, ScenarioError, builtin_names, load_scenario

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


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(
        prog="anisocov",
        description="Multi-robot dynamic coverage with anisotropic sensing and collision "
        "avoidance (Panagou, Stipanovic & Voulgaris).",
    )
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
        "--overwrite",
        action="store_true",
        help="allow replacing anisocov output files in a non-empty --out",
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")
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
    swp.add_argument("--quiet", action="store_true", help="no progress bar")

    rep = sub.add_parser("sweep-report", help="figures and a markdown table of a sweep's results")
    rep.add_argument("sweep_dir", type=Path, help="the --out directory of `anisocov sweep`")
    return ap


# --------------------------------------------------------------------------- commands


def _check_outdir(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a directory")
    try:
        non_empty = out.is_dir() and any(out.iterdir())
    except OSError as err:
        raise UsageError(f"--out {out} cannot be read: {err.strerror or err}") from None
    if non_empty and not overwrite:
        raise UsageError(
            f"--out {out} is not empty; choose a new directory or pass --overwrite "
            "(files not written by anisocov are never removed)"
        )


def _prepare_run(args: argparse.Namespace) -> tuple[Any, Path]:
    """The Simulation to run and its output directory; raises before writing anything."""
    from .checkpoint import CheckpointError, load_checkpoint
    from .simulation import Simulation

    if args.checkpoint_every is not None and not args.checkpoint_every > 0:
        raise UsageError(f"--checkpoint-every must be > 0 seconds, got {args.checkpoint_every}")
    if args.resume is not None:
        if args.scenario != "paper" or args.overrides or args.seed is not None or args.out:
            raise UsageError(
                "--resume takes no scenario, --set, --seed or --out: they come from the checkpoint"
            )
        try:
            return load_checkpoint(args.resume), args.resume
        except CheckpointError as err:
            raise UsageError(str(err)) from None
    scn = load_scenario(args.scenario, args.overrides)
    if args.seed is not None and args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    seed = scn.seed if args.seed is None else args.seed
    safe_name = "".join(c if c.isalnum() or c in "-_." else "_" for c in scn.name) or "run"
    out = args.out if args.out is not None else Path("out") / f"{safe_name}-seed{seed}"
    _check_outdir(out, args.overwrite)
    frame_interval = scn.simulation.duration / 200 if args.animate else None
    try:  # every input error surfaces here, before anything is written
        sim = Simulation(scn, seed, frame_interval)
    except (ValueError, ArithmeticError, MemoryError) as err:
        raise _setup_error(err) from None
    return sim, out


def cmd_run(args: argparse.Namespace) -> int:
    from .checkpoint import CHECKPOINT_NAME, save_checkpoint
    from .simulation import SimulationError

    sim, out = _prepare_run(args)
    scn = sim.setup.scenario
    ck = (lambda s: save_checkpoint(s, out)) if args.checkpoint_every else None
    try:
        result = sim.run(
            progress=None if args.quiet else _progress_bar(sim),
            every=100,
            checkpoint=ck,
            checkpoint_every=args.checkpoint_every,
        )
    except SimulationError as err:
        sim.partial_result().save(out)
        print(f"anisocov: run failed: {err}; partial results (complete = false) in {out}",
              file=sys.stderr)  # fmt: skip
        return EXIT_FAILED
    if not sim.complete:
        save_checkpoint(sim, out)
        result.save(out)
        print(
            f"anisocov: interrupted at t = {sim.step_index * sim.dt:g} s; partial results "
            f"(complete = false) in {out}; continue with: anisocov run --resume {out}",
            file=sys.stderr,
        )
        return 130
    nc, js = result.save(out)
    (out / CHECKPOINT_NAME).unlink(missing_ok=True)
    written = [nc, js]
    if not args.no_figures:
        from . import plotting

        written += plotting.save_figures(result.dataset, out)
        if args.animate:
            written += plotting.animate(result.animation_dataset(), out / "coverage.gif")
    s = result.summary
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


def cmd_validate(args: argparse.Namespace) -> int:
    from .simulation import build_setup

    scn = load_scenario(args.scenario, args.overrides)
    try:
        build_setup(scn)  # also checks that seeded placements are possible
        described = _describe(scn)
    except (ValueError, ArithmeticError, MemoryError) as err:
        raise _setup_error(err) from None
    print(f"{args.scenario}: OK ({described})")
    return EXIT_OK


def _describe(scn: Scenario) -> str:
    return (
        f"scenario '{scn.name}', {scn.agents.count} agents, "
        f"{scn.domain.width:g} x {scn.domain.height:g} m at {scn.domain.cell:g} m, "
        f"{scn.simulation.duration:g} s at dt = {scn.simulation.dt:g} s, "
        f"k_av = {scn.k_av:.2f}, law = {scn.coverage.law}, memory = {scn.coverage.memory}"
    )


def cmd_show(args: argparse.Namespace) -> int:
    if args.list:
        for name in builtin_names():
            print(name)
        return EXIT_OK
    scn = load_scenario(args.scenario, args.overrides)
    print(scn.to_toml(), end="")
    return EXIT_OK


def cmd_plot(args: argparse.Namespace) -> int:
    from . import plotting
    from .result import load_result

    src = args.result / "result.nc" if args.result.is_dir() else args.result
    if not src.is_file():
        raise UsageError(f"no result file at {src}")
    try:
        ds = load_result(src)
    except Exception as err:  # netCDF4/xarray raise several types for unreadable files
        raise UsageError(f"{src} is not a readable anisocov result: {err}") from None
    out = args.out if args.out is not None else src.parent
    out.mkdir(parents=True, exist_ok=True)
    written = plotting.save_figures(ds, out)
    if args.animate:
        written += plotting.animate(ds, out / "coverage.gif")
    for p in written:
        print(f"wrote {p}")
    return EXIT_OK


def cmd_figure(args: argparse.Namespace) -> int:
    from . import plotting
    from .avoidance import AvoidanceParams
    from .sensing import Footprint

    scn = load_scenario(args.scenario, args.overrides)
    fp = Footprint(scn.sensing.radius, scn.sensing.half_angle)
    if args.which == "sensing":
        out = args.out or Path("fig2_sensing.png")
        written = plotting.plot_sensing(fp, out)
    else:
        out = args.out or Path("fig4_avoidance.png")
        params = AvoidanceParams(
            scn.sensing.radius, scn.avoidance.safety_radius, scn.sensing.half_angle, scn.beta
        )
        written = plotting.plot_avoidance(params, out)
    print(f"wrote {written}")
    return EXIT_OK


def cmd_sweep(args: argparse.Namespace) -> int:
    import math

    from .sweep import WORKER_TIMEOUT_S, SweepInterrupted, SweepOutcome, run_sweep

    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise UsageError("--workers sizes the local cluster; it cannot go with --scheduler")
    timeout = WORKER_TIMEOUT_S if args.worker_timeout is None else args.worker_timeout
    if not 0 < timeout < math.inf:
        raise UsageError(f"--worker-timeout must be a positive number of seconds, got {timeout}")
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
        )
    except SweepInterrupted as stop:
        report(stop.outcome)
        print(
            f"anisocov: interrupted: {stop.outcome.not_run} of {stop.outcome.total} runs not "
            "run; the same command resumes",
            file=sys.stderr,
        )
        return 130
    report(done)
    if done.not_run:
        print(
            f"anisocov: error: sweep stopped: {done.stopped}; {done.not_run} of {done.total} "
            "runs not run; the same command resumes",
            file=sys.stderr,
        )
    return EXIT_OK if done.failed == 0 and done.not_run == 0 else EXIT_FAILED


def cmd_sweep_report(args: argparse.Namespace) -> int:
    from .sweep import sweep_report

    if not args.sweep_dir.is_dir():
        raise UsageError(f"no sweep directory at {args.sweep_dir}")
    for p in sweep_report(args.sweep_dir):
        print(f"wrote {p}")
    return EXIT_OK


COMMANDS = {
    "run": cmd_run,
    "validate": cmd_validate,
    "show": cmd_show,
    "plot": cmd_plot,
    "figure": cmd_figure,
    "sweep": cmd_sweep,
    "sweep-report": cmd_sweep_report,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `anisocov` console script."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(message)s")
    try:
        args = _parser().parse_args(argv)
        return COMMANDS[args.command](args)
    except (ScenarioError, UsageError) as err:
        one_line = " ".join(str(err).splitlines())
        print(f"anisocov: error: {one_line}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("anisocov: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


__all__ = ["main"]
