"""anisocov: multi-robot dynamic coverage with anisotropic sensing and collision avoidance.

Implements (and corrects) Panagou, Stipanovic and Voulgaris, "Distributed dynamic coverage and
avoidance control under anisotropic sensing". See docs/ for the model and the errata.

The public names below are imported on first use (PEP 562), so that `import anisocov` and the
command line's `--help`, `validate` and `show` do not pay for xarray, pandas, scipy and the
simulation (issue 15: the CLI answers at once).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__ as __version__

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time these load lazily
    from collections.abc import Callable
    from pathlib import Path

    from .config.loading import load_scenario
    from .config.scenario import Scenario
    from .config.sections import ScenarioError
    from .policies.base import Policy
    from .sim.result import RunResult, load_result
    from .sim.simulation import Simulation, SimulationError
    from .study.compare import compare
    from .study.sweep import sweep, sweep_report

_LAZY: dict[str, tuple[str, str]] = {
    "Policy": ("policies.base", "Policy"),
    "RunResult": ("sim.result", "RunResult"),
    "Scenario": ("config.scenario", "Scenario"),
    "ScenarioError": ("config.sections", "ScenarioError"),
    "Simulation": ("sim.simulation", "Simulation"),
    "SimulationError": ("sim.simulation", "SimulationError"),
    "compare": ("study.compare", "compare"),
    "load_result": ("sim.result", "load_result"),
    "load_scenario": ("config.loading", "load_scenario"),
    "sweep": ("study.sweep", "sweep"),
    "sweep_report": ("study.sweep", "sweep_report"),
}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'anisocov' has no attribute '{name}'")
    module, attr = _LAZY[name]
    value = getattr(importlib.import_module(f".{module}", __name__), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


def run(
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
    progress: Callable[[Simulation], None] | None = None,
) -> RunResult:
    """Run a scenario (file, built-in name or Scenario) and return its result.

    seed: default the scenario's; overrides: "key=value" as `--set` (for a file or name);
    trust_code: allow the scenario to name code to import and run (a "module:Class" policy, a
    learned model); without it such a scenario is refused (docs/safety.md). progress(sim) is
    called every 100 steps with `out` (every 200 without).

    Without `out` nothing is written (`RunResult.save(dir)` writes it later). With `out`, the
    run is done by the run service of `anisocov run --out DIR` (`anisocov.study.runner`), with
    the same checks, lock and files: the directory must be new or empty (or `overwrite`: the
    anisocov files there are replaced) and is locked while the run writes; the options, the
    seed, the scenario's set-up and the directory (free space, a trial write of the result)
    are checked before the run (`RunRefused`, `OutdirError` or `ScenarioError`: nothing
    written); then result.nc and summary.json, and with `figures` (default) the figures,
    `animate` coverage.gif, `view` view.html and frames.nc, are written there, in this process.
    `checkpoint_every` saves a checkpoint every that many simulated seconds. Ctrl-C or SIGTERM
    stops the run at a step boundary: its partial result (complete = False) and a checkpoint
    are written, and the partial result is returned; `resume=DIR` (with no scenario, seed,
    overrides or out) continues such a run in DIR. A run that fails writes its partial result,
    then raises its `SimulationError`. When `out` cannot take the result (a full disk), it is
    kept in a new `anisocov-rescue-*` directory under the system's temporary directory and
    `study.runner.ResultNotWritten` (an OSError with `.result` and `.rescued`) is raised; what
    the run has to say is logged as warnings on the "anisocov" logger.
    """
    from .study.runner import run_scenario

    return run_scenario(
        scenario, seed, overrides, trust_code, out=out, overwrite=overwrite, figures=figures,
        animate=animate, view=view, checkpoint_every=checkpoint_every, resume=resume,
        progress=progress,
    )  # fmt: skip


__all__ = [
    "Policy",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "SimulationError",
    "compare",
    "load_result",
    "load_scenario",
    "run",
    "sweep",
    "sweep_report",
]
