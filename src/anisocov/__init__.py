"""anisocov: multi-robot dynamic coverage with anisotropic sensing and collision avoidance.

Implements (and corrects) Panagou, Stipanovic and Voulgaris, "Distributed dynamic coverage and
avoidance control under anisotropic sensing". See docs/ for the model and the errata.
"""

__version__ = "0.1.0"

from .result import RunResult, load_result
from .scenario import Scenario, ScenarioError, load_scenario
from .simulation import Simulation, SimulationError


def run(
    scenario: str | Scenario = "paper", seed: int | None = None, overrides: list[str] | None = None
) -> RunResult:
    """Run a scenario (file, built-in name or Scenario) and return its result (not saved)."""
    scn = scenario if isinstance(scenario, Scenario) else load_scenario(scenario, overrides)
    return Simulation(scn, seed).run()


__all__ = [
    "RunResult",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "SimulationError",
    "load_result",
    "load_scenario",
    "run",
]
