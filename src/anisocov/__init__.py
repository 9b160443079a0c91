"""anisocov: multi-robot dynamic coverage with anisotropic sensing and collision avoidance.

Implements (and corrects) Panagou, Stipanovic and Voulgaris, "Distributed dynamic coverage and
avoidance control under anisotropic sensing". See docs/ for the model and the errata.

The public names below are imported on first use (PEP 562), so that `import anisocov` and the
command line's `--help`, `validate` and `show` do not pay for xarray, pandas, scipy and the
simulation (issue 15: the CLI answers at once).
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

from ._version import __version__ as __version__

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time these load lazily
    from .compare import compare
    from .policies.base import Policy
    from .result import RunResult, load_result
    from .scenario import Scenario, ScenarioError, load_scenario
    from .simulation import Simulation, SimulationError
    from .sweep import sweep, sweep_report

_LAZY: dict[str, tuple[str, str]] = {
    "Policy": ("policies.base", "Policy"),
    "RunResult": ("result", "RunResult"),
    "Scenario": ("scenario", "Scenario"),
    "ScenarioError": ("scenario", "ScenarioError"),
    "Simulation": ("simulation", "Simulation"),
    "SimulationError": ("simulation", "SimulationError"),
    "compare": ("compare", "compare"),
    "load_result": ("result", "load_result"),
    "load_scenario": ("scenario", "load_scenario"),
    "sweep": ("sweep", "sweep"),
    "sweep_report": ("sweep", "sweep_report"),
}

_FUNCTIONS_NAMED_LIKE_MODULES = frozenset({"compare", "sweep", "sweep_report"})
"""`anisocov.compare`, `.sweep` and `.sweep_report` are functions, although submodules of the
same names exist (sys.modules["anisocov.compare"] and so on)."""


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'anisocov' has no attribute '{name}'")
    module, attr = _LAZY[name]
    value = getattr(importlib.import_module(f".{module}", __name__), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


class _Package(types.ModuleType):
    """The package module: importing the submodule `anisocov.compare` (or `.sweep`,
    `.sweep_report`) would bind the package attribute of that name to the module, once; this
    keeps it the function of that name (resolved by `__getattr__`)."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _FUNCTIONS_NAMED_LIKE_MODULES and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def run(
    scenario: str | Scenario = "paper",
    seed: int | None = None,
    overrides: list[str] | None = None,
    trust_code: bool = False,
) -> RunResult:
    """Run a scenario (file, built-in name or Scenario) and return its result (not saved).

    trust_code: allow the scenario to name code to import and run (a "module:Class" policy, a
    learned model); without it such a scenario is refused (docs/safety.md)."""
    from .scenario import Scenario, load_scenario
    from .simulation import Simulation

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
