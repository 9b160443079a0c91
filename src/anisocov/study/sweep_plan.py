"""The plan of a sweep: every run it holds, named before anything runs (docs/sweeps.md).

`make_plan` resolves the sweep's base scenario (a file relative to the sweep file, else a
built-in name), applies its fixed overrides, then each configuration's values (the grid or the
zip of `vary`), and names every (configuration, seed) pair by `run_id`: a hash of the full
scenario mapping and the seed, so that a run recorded in a sweep directory is found again by
the same sweep, or by a larger one, and never confused with a run of other values. The plan is
written as DIR/sweep.json (`Plan.to_json`) before the first run.

`check_trust` refuses a plan whose configurations name code to run without the caller's trust.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..config.loading import apply_overrides, read_scenario_dict, set_dotted, split_key
from ..config.sections import ScenarioError
from ..config.sweep_spec import SweepError, SweepSpec


@dataclass(frozen=True)
class Plan:
    """Every run of a sweep: configurations (values and raw scenario mapping) x seeds."""

    spec: SweepSpec
    base: str
    configs: list[dict[str, Any]]
    scenarios: list[dict[str, Any]]
    runs: list[tuple[str, int, int]]  # (run_id, config index, seed), in table order

    def to_json(self) -> dict[str, Any]:
        return {
            "spec": self.spec.model_dump(mode="json", by_alias=True),
            "base": self.base,
            "keys": self.spec.keys,
            "configurations": self.configs,
            "runs": [{"run_id": r, "config": c, "seed": s} for r, c, s in self.runs],
        }


def _set_key(data: dict[str, Any], dotted: str, value: Any) -> None:
    keys = split_key(dotted)
    try:
        set_dotted(data, keys, value, f"vary '{dotted}'", " in the base scenario")
    except ScenarioError as err:
        raise SweepError(str(err)) from None


def run_id(scenario: dict[str, Any], seed: int) -> str:
    """A run's identity: a hash of its full scenario mapping and its seed (16 hex digits)."""
    text = json.dumps({"scenario": scenario, "seed": seed}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def make_plan(spec: SweepSpec, root: Path | None = None) -> Plan:
    """Resolve the base scenario (a path relative to `root`, else a built-in name), apply the
    fixed overrides and each configuration; name every run."""
    base = spec.base
    if root is not None and (root / base).is_file():
        base = str(root / base)
    try:
        data = apply_overrides(read_scenario_dict(base), list(spec.fixed))
    except ScenarioError as err:
        raise SweepError(f"base scenario: {err}") from None
    configs = spec.configurations()
    scenarios = []
    for cfg in configs:
        scn = json.loads(json.dumps(data))  # a deep copy that is plain JSON
        for k, v in cfg.items():
            _set_key(scn, k, v)
        scenarios.append(scn)
    runs = [(run_id(scn, seed), c, seed) for c, scn in enumerate(scenarios) for seed in spec.seeds]
    return Plan(spec, base, configs, scenarios, runs)


def check_trust(plan: Plan, trust_code: bool) -> None:
    """SweepError (one line) when a configuration names code to run and the user did not pass
    `trust_code` (`--trust-code`): nothing is imported or written."""
    from ..policies import TRUST_HINT, named_code

    if trust_code:
        return
    for c, data in enumerate(plan.scenarios):
        code = named_code(data)
        if code:
            raise SweepError(f"configuration {c}: {'; '.join(code)}: {TRUST_HINT}")


__all__ = ["Plan", "check_trust", "make_plan", "run_id"]
