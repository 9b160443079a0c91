"""The commands on one scenario or one saved result: `validate` and `show` (a scenario),
`figure` (a model figure of a scenario), `plot` and `view` (the figures and the replay of a
saved run, or the page of a sweep or compare).

`validate` and `show` import no heavy library (tests/test_cli_fast.py): the scenario schema
and, for validate, NumPy for the seeded placements.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .common import EXIT_OK, UsageError
from .figure_options import figure_options

if TYPE_CHECKING:
    from ..config.scenario import Scenario

RESULT_VARIABLES = (
    "time", "pos_x", "pos_y", "theta", "mode", "pair_distance", "nearest_distance",
    "normalized_error", "covered_fraction", "coverage_snapshot", "snapshot_time",
    "final_coverage", "in_domain", "x", "y",
)  # fmt: skip
"""What `plot` reads from a result.nc (docs/result-format.md)."""


def cmd_validate(args: argparse.Namespace) -> int:
    """Check a scenario and its set-up; code it names is never imported (only its name's
    form is checked), and the answer says so."""
    from ..config.loading import load_scenario
    from ..policies import named_code
    from ..study.run_checks import setup_error
    from ..world.setup import build_setup

    scn = load_scenario(args.scenario, args.overrides)
    code = named_code(scn)
    try:  # also checks that seeded placements are possible
        build_setup(scn, sensor="sector" if code else None)  # a user policy is not imported
        described = _describe(scn)
    except (ValueError, ArithmeticError, MemoryError) as err:
        raise setup_error(err) from None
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


def _builtin_text(name: str) -> str:
    from importlib import resources

    return (resources.files("anisocov") / "scenarios" / f"{name}.toml").read_text()


def _description(text: str) -> str:
    """A scenario file's one-line description: its `description` key, else the first line of
    its first comment, else ''."""
    import tomllib

    try:
        described = tomllib.loads(text).get("description")
    except tomllib.TOMLDecodeError:
        described = None
    if isinstance(described, str) and described.strip():
        return " ".join(described.split())
    for line in text.splitlines():
        if line.strip().startswith("#"):
            return line.strip().lstrip("#").strip()
    return ""


def cmd_show(args: argparse.Namespace) -> int:
    """The scenario's resolved TOML with its file's comments (cli.comments), or --list: each
    built-in scenario's name and description."""
    from ..config.loading import builtin_names, load_scenario
    from .comments import with_comments

    if args.list:
        names = builtin_names()
        width = max(map(len, names))
        for name in names:
            print(f"{name:<{width}}  {_description(_builtin_text(name))}".rstrip())
        return EXIT_OK
    scn = load_scenario(args.scenario, args.overrides)
    path = Path(args.scenario)
    source = path.read_text() if path.is_file() else _builtin_text(args.scenario)
    overrides = {item.split("=", 1)[0].strip(): item.strip() for item in args.overrides}
    print(with_comments(scn.to_toml(), source, overrides), end="")
    return EXIT_OK


def _load_result(src: Path, also: frozenset[str] = frozenset()) -> Any:
    """The dataset of a result.nc, with RESULT_VARIABLES (and the variables or attributes
    `also`); UsageError naming what is missing or why it cannot be read."""
    from ..sim.result import load_result

    try:
        ds = load_result(src)
    except Exception as err:  # netCDF4/xarray raise several types for unreadable files
        raise UsageError(f"{src} is not a readable anisocov result: {err}") from None
    may_be_attrs = set(ds.attrs) if also else set()  # the replay's extra names may be either
    missing = sorted({*RESULT_VARIABLES, *also} - set(ds.variables) - may_be_attrs)
    if "anisocov_version" not in ds.attrs or missing:
        what = f"no {', '.join(missing)}" if missing else "no anisocov_version attribute"
        raise UsageError(f"{src} is not an anisocov result ({what})")
    return ds


def cmd_plot(args: argparse.Namespace) -> int:
    from ..view.animation import animate, tqdm_progress
    from ..view.run_figures import save_figures

    src = args.result / "result.nc" if args.result.is_dir() else args.result
    if not src.is_file():
        raise UsageError(f"no result file at {src}")
    ds = _load_result(src)
    out = args.out if args.out is not None else src.parent
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a directory (it takes a directory)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(f"--out {out} cannot be created: {err.strerror or err}") from None
    fmt, dpi = figure_options(args)
    written = save_figures(ds, out, dpi, fmt)
    if args.animate:
        written += animate(ds, out / "coverage.gif", progress=tqdm_progress("coverage.gif"))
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
    write: Callable[[], Path]
    if is_run:
        from ..view.frame_store import load_frames
        from ..view.replay import write_replay

        ds = _load_result(
            where / "result.nc", frozenset({"sensing_radius", "half_angle", "safety_radius"})
        )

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
    from ..view.model_figures import plot_avoidance, plot_sensing
    from ..world.gains import avoidance_params
    from ..world.sensors import sector

    fmt, dpi = figure_options(args, args.out)
    scn = load_scenario(args.scenario, args.overrides)
    fp = sector(scn)
    default = "fig2_sensing" if args.which == "sensing" else "fig4_avoidance"
    out = args.out or Path(f"{default}.{fmt}")
    if not out.suffix:
        out = out.with_suffix(f".{fmt}")
    if args.which == "sensing":
        written = plot_sensing(fp, out, dpi=dpi)
    else:
        written = plot_avoidance(avoidance_params(scn, fp), out, dpi=dpi)
    print(f"wrote {written}")
    return EXIT_OK


__all__ = ["RESULT_VARIABLES", "cmd_figure", "cmd_plot", "cmd_show", "cmd_validate", "cmd_view"]
