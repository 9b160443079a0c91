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
    scenario: str | Scenario = "paper",
    seed: int | None = None,
    overrides: list[str] | None = None,
    trust_code: bool = False,
) -> RunResult:
    """Run a scenario (file, built-in name or Scenario) and return its result (not saved).

    trust_code: allow the scenario to name code to import and run (a "module:Class" policy, a
    learned model); without it such a scenario is refused (docs/safety.md)."""
    from .config.loading import load_scenario
    from .config.scenario import Scenario
    from .sim.simulation import Simulation

    scn = scenario if isinstance(scenario, Scenario) else load_scenario(scenario, overrides)
    return Simulation(scn, seed, trust_code=trust_code).run()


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
