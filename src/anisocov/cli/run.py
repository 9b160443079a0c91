"""`anisocov run`: the arguments handed to the run service (`study.runner`), its answer
printed: the progress bar, the summary line and the files written, or what went wrong, with
the exit status (0 complete; 1 failed or not written; 128 + the signal when stopped).

The output worker (`view.render.OutputWorker`) is started first thing, before anything else is
imported, so that it imports xarray and matplotlib on a second core while this process sets the
run up; the service decides whether to use it.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from typing import TYPE_CHECKING, Any

from .common import EXIT_FAILED, EXIT_OK, UsageError
from .figure_options import figure_options

if TYPE_CHECKING:
    from ..study.runner import RunOutcome


def cmd_run(args: argparse.Namespace) -> int:
    with contextlib.ExitStack() as stack:
        worker = None
        if not args.no_figures:  # first: it imports xarray and matplotlib while this sets up
            from ..view import render

            worker = stack.enter_context(render.OutputWorker())
        from ..study import runner

        run = _prepare(args, stack, worker)
        if runner.kernel_cache_cold(run.sim):
            from ..sim.cores import usable_cores
            from ..sim.warmup import warm_kernels

            about = "about 10 s" if usable_cores() >= 2 else "about 18 s"  # benchmarks/first_run.py
            print(f"anisocov: compiling kernels (once, {about}; later runs use the cache)...",
                  file=sys.stderr)  # fmt: skip
            warm_kernels(run.sim)  # on two cores at once; the run then loads them
        outcome = runner.execute_run(run, None if args.quiet else progress_bar(run.sim))
        return report_outcome(outcome, args.verbose)


def _prepare(args: argparse.Namespace, stack: contextlib.ExitStack, worker: Any) -> Any:
    """The service's prepared run (`runner.prepare_run` / `prepare_resume`) of the arguments."""
    from ..study import runner
    from ..study.run_checks import check_checkpoint_every

    fmt, dpi = figure_options(args)
    options = runner.RunOptions(
        no_figures=args.no_figures,
        animate=args.animate,
        view=args.view,
        checkpoint_every=args.checkpoint_every,
        figure_format=fmt,
        dpi=dpi,
    )
    if args.resume is None:
        return runner.prepare_run(
            args.scenario, args.out, seed=args.seed, overrides=args.overrides,
            overwrite=args.overwrite, trust_code=args.trust_code, options=options,
            stack=stack, worker=worker, command=args.command_line,
        )  # fmt: skip
    check_checkpoint_every(args.checkpoint_every)
    if args.scenario != "paper" or args.overrides or args.seed is not None or args.out:
        raise UsageError(
            "--resume takes no scenario, --set, --seed or --out: they come from the checkpoint"
        )
    return runner.prepare_resume(
        args.resume, options, stack=stack, worker=worker, command=args.command_line
    )


def report_outcome(outcome: RunOutcome, verbose: bool) -> int:
    """Print what the run did; its exit status."""
    for note in outcome.notes:
        print(f"anisocov: {note}", file=sys.stderr)
    if outcome.status == "interrupted":
        return 128 + (outcome.stop_signal or 2)
    if outcome.status != "complete":
        return EXIT_FAILED
    sim, s = outcome.sim, outcome.summary
    assert s is not None
    if verbose:
        print("phases: " + ", ".join(f"{k} {v:.2f} s" for k, v in outcome.phases.items()))
    scn = sim.setup.scenario
    print(
        f"{scn.name} seed {sim.setup.seed}: covered {100 * s['coverage_fraction']:.2f}% of D "
        f"at t = {s['t_final']:g} s (E/E0 = {s['normalized_error']:.6f}), min pair distance "
        f"{_fmt(s['min_pair_distance'])} m (r = {scn.avoidance.safety_radius:g}), "
        f"{len(s['supervisor_activations'])} supervisor activations, "
        f"{s['wall_time_s']:.1f} s wall"
    )
    for p in outcome.written:
        print(f"  wrote {p}")
    return EXIT_OK


def _fmt(x: Any) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def progress_bar(sim: Any) -> Any:
    """A progress bar on stderr over the simulated seconds, with the covered fraction and the
    agents in each mode; closed when the run completes. tqdm's bar on a terminal, else a plain
    line every few percent (`study.progress`)."""
    from ..study.progress import progress_bar as bar_for

    bar = bar_for(
        round(sim.n_steps * sim.dt),
        sim.setup.scenario.name,
        "sim s",
        sys.stderr,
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


__all__ = ["cmd_run", "progress_bar", "report_outcome"]
