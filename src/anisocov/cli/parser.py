"""The arguments of the `anisocov` command line: one function per command (or group of
commands sharing their options) adds its sub-parser; `build_parser()` puts them together.

Parsing imports nothing of the library beyond its version, so that `anisocov --help` answers
at once (tests/test_cli_fast.py).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import NoReturn, TypeAlias

from .._version import __version__
from .common import UsageError
from .distributed import add_distributed, add_run_distributed_args
from .export import add_export
from .figure_options import add_figure_args

Commands: TypeAlias = "argparse._SubParsersAction[Parser]"
"""What `add_subparsers` returns: the commands' sub-parsers are added to it."""


class Parser(argparse.ArgumentParser):
    """argparse, but a bad argument raises UsageError (one line, status 2) instead of
    printing the usage block and exiting."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see `{self.prog} --help`)")


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command; `args.command` names the one given."""
    ap = Parser(
        prog="anisocov",
        description="Multi-robot dynamic coverage with anisotropic sensing and collision "
        "avoidance (Panagou, Stipanovic & Voulgaris).",
    )
    ap.add_argument("--version", action="version", version=f"anisocov {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    _add_run(sub)
    _add_files(sub)
    _add_sweep(sub)
    _add_compare(sub)
    _add_bound(sub)
    add_export(sub)
    add_distributed(sub, add_scenario_args, add_trust_arg)
    _add_completion(sub)
    for command in sub.choices.values():  # every command, also those added later
        add_verbosity_args(command)
    return ap


# ------------------------------------------------------------------- options of many commands


QUIET_HELP = (
    "no progress bar and no running commentary (a cluster's dashboard line); results, "
    "warnings, errors and one-time notes (the kernels being compiled) still print"
)
VERBOSE_HELP = (
    "more detail: how long each phase of a run took, and the library's log at INFO level "
    "(what it plans and where it runs)"
)
"""The one meaning of -q and -v on every command (applied by `cli.main`)."""


def add_verbosity_args(p: argparse.ArgumentParser) -> None:
    """-q/--quiet and -v/--verbose (one of them), with the same meaning on every command."""
    group = p.add_mutually_exclusive_group()
    group.add_argument("-q", "--quiet", action="store_true", help=QUIET_HELP)
    group.add_argument("-v", "--verbose", action="store_true", help=VERBOSE_HELP)


def add_scenario_args(p: argparse.ArgumentParser, optional: bool = True) -> None:
    builtins = "built-in name (see `anisocov show --list`)"
    if optional:
        p.add_argument(
            "scenario", nargs="?", default="paper",
            help=f"scenario file (.toml) or {builtins}; default: paper",
        )  # fmt: skip
    else:
        p.add_argument("scenario", help=f"scenario file (.toml) or {builtins}; required")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario value, e.g. --set coverage.k_u=1.0 (repeatable)",
    )


def add_trust_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--trust-code",
        action="store_true",
        help="allow the scenario to name Python code to import and run: a 'module:Class' "
        "policy, a learned model's 'module:function' or a saved Stable-Baselines3 file "
        "(refused without this flag; docs/safety.md)",
    )


def _add_cluster_args(p: argparse.ArgumentParser, first: bool) -> None:
    """--scheduler and --workers of a study (first: the sweep's own words; else 'as sweep')."""
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="use the Dask cluster at ADDRESS (e.g. tcp://10.0.0.5:8786) instead of starting a "
        "local one; 'synchronous' runs in this process without Dask"
        if first
        else "as `anisocov sweep`: a Dask scheduler address, or 'synchronous'",
    )
    p.add_argument(
        "--workers", type=int, default=None, help="local cluster size (default: one per CPU)"
    )


def _add_timeout_args(p: argparse.ArgumentParser, first: bool) -> None:
    """--worker-timeout and --run-timeout of a study."""
    p.add_argument(
        "--worker-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="wait this long for a cluster's first worker, and let a cluster go this long "
        "without workers, before the sweep stops (default: 60)"
        if first
        else "as `anisocov sweep` (default: 60)",
    )
    p.add_argument(
        "--run-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="stop a run that takes longer than this (wall time) and record it as failed; "
        "each run is then done in a child process that is killed at the deadline "
        "(default: no limit)"
        if first
        else "as `anisocov sweep`: stop a run that takes longer and record it as failed "
        "(default: no limit)",
    )


# ------------------------------------------------------------------------------- the commands


def _add_run(sub: Commands) -> None:
    run = sub.add_parser("run", help="simulate a scenario and write results and figures")
    add_scenario_args(run)
    run.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output directory (default: out/<scenario>-seed<N>); must be new or empty",
    )
    run.add_argument("--seed", type=int, default=None, help="random seed (default: scenario's)")
    run.add_argument("--animate", action="store_true", help="also write coverage.gif (and .mp4)")
    run.add_argument("--no-figures", action="store_true", help="write data files only")
    add_figure_args(run)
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
    add_trust_arg(run)
    add_run_distributed_args(run)


def _add_files(sub: Commands) -> None:
    """validate, show, plot, view, figure: the commands on one scenario or one saved result."""
    val = sub.add_parser("validate", help="check a scenario file without running it")
    add_scenario_args(val, optional=False)

    show = sub.add_parser(
        "show",
        help="print a scenario with every value resolved, keeping its file's comments",
        description="Print a scenario as TOML with every value resolved (defaults included). "
        "The comments of its file (the built-in's, or the .toml given) are kept beside the "
        "keys they describe; a key given with --set is marked '# --set', followed by the "
        "file's comment on the value it replaces.",
    )
    add_scenario_args(show)
    show.add_argument(
        "--list",
        action="store_true",
        help="list the built-in scenarios, one line each with its description",
    )

    plot = sub.add_parser("plot", help="remake the figures from a saved result.nc")
    plot.add_argument("result", type=Path, help="result.nc or the run directory holding it")
    plot.add_argument(
        "--out",
        type=Path,
        default=None,
        help="directory for the figures (default: next to result.nc)",
    )
    plot.add_argument("--animate", action="store_true", help="also write coverage.gif")
    add_figure_args(plot)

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
    fig.add_argument(
        "which",
        choices=["sensing", "avoidance"],
        help="sensing: S_i over the camera sector (Fig. 2); avoidance: A_ij around an agent "
        "(Fig. 4)",
    )
    fig.add_argument(
        "--out",
        type=Path,
        default=None,
        help="the figure's path (default: fig2_sensing or fig4_avoidance in the current "
        "directory, with the suffix of --format)",
    )
    add_figure_args(fig)
    fig.add_argument(
        "--scenario", default="paper", help="scenario giving R, r, alpha, beta (default: paper)"
    )
    fig.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a value of --scenario, as `anisocov run --set` (repeatable)",
    )


def _add_sweep(sub: Commands) -> None:
    """sweep and sweep-report."""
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
    _add_cluster_args(swp, first=True)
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
    _add_timeout_args(swp, first=True)
    add_trust_arg(swp)

    rep = sub.add_parser("sweep-report", help="figures and a markdown table of a sweep's results")
    rep.add_argument("sweep_dir", type=Path, help="the --out directory of `anisocov sweep`")


def _add_compare(sub: Commands) -> None:
    cmp = sub.add_parser(
        "compare",
        help="run policies x seeds of a scenario under the same limits; a table per policy "
        "(docs/compare.md)",
    )
    add_scenario_args(cmp)
    cmp.add_argument(
        "--policies",
        default=None,
        metavar="A,B,...",
        help="comma-separated policy names "
        "(default: paper,printed,lawnmower,cvt,isotropic,random,ours)",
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
        "--memory",
        default=None,
        metavar="own|shared|own,shared",
        help="the coverage memory every policy runs under: own (each agent's own Q_i), shared "
        "(the team's Q, broadcast), or own,shared (one row per policy x mode); default: the "
        "scenario's coverage.memory",
    )
    _add_cluster_args(cmp, first=False)
    cmp.add_argument(
        "--retry-failed", action="store_true", help="run again the runs recorded as failed"
    )
    cmp.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a different compare or sweep found in --out (its records are deleted)",
    )
    _add_timeout_args(cmp, first=False)
    cmp.add_argument(
        "--full-duration",
        action="store_true",
        help="run every run to the scenario's duration (default: a run ends when 99 %% of D "
        "is covered, the largest fraction the table reports)",
    )
    cmp.add_argument("--no-figures", action="store_true", help="the tables only")
    add_figure_args(cmp, default_dpi=110)
    add_trust_arg(cmp)


SHELLS = ("bash", "zsh", "tcsh")
"""The shells `anisocov completion` writes a script for (shtab's)."""


def _add_completion(sub: Commands) -> None:
    comp = sub.add_parser(
        "completion",
        help="print a tab-completion script for bash, zsh or tcsh",
        description="Print the shell's tab-completion script of every anisocov command and "
        "option (made with shtab; nothing runs when you press tab). "
        "bash: `anisocov completion bash > ~/.local/share/bash-completion/completions/"
        "anisocov`; zsh: `anisocov completion zsh > ~/.zfunc/_anisocov` (~/.zfunc on "
        "fpath, then compinit); tcsh: `anisocov completion tcsh > ~/.anisocov.tcsh` and "
        "`source` it.",
    )
    comp.add_argument("shell", choices=SHELLS, help="the shell: " + ", ".join(SHELLS))


def _add_bound(sub: Commands) -> None:
    bnd = sub.add_parser(
        "bound",
        help="print the coverage-time bound T_lb(f) of a scenario and its ingredients, as a "
        "Markdown table (docs/bound.md)",
    )
    add_scenario_args(bnd, optional=False)
    bnd.add_argument(
        "--seed", type=int, default=None, help="seed of the set-up (default: scenario's)"
    )
    bnd.add_argument(
        "--dual",
        action="store_true",
        help="also the weighted (LP-dual) bound B4 of docs/bound.md: an LP and its proof over "
        "all poses, a minute or more for the paper's 22,500 cells",
    )
    bnd.add_argument(
        "--dual-boxes",
        type=int,
        default=16000,
        help="pose boxes the proof of B4 may spend (fewer: faster, a looser but valid bound)",
    )
    add_trust_arg(bnd)


__all__ = [
    "QUIET_HELP",
    "SHELLS",
    "VERBOSE_HELP",
    "Parser",
    "add_scenario_args",
    "add_trust_arg",
    "add_verbosity_args",
    "build_parser",
]
