"""Learning environments over any scenario (docs/rl.md): the PettingZoo `ParallelEnv`
`CoverageEnv` and its Gymnasium single-agent view (`parallel`), and the batched twin of many
worlds in one array (`batched`).

Layer: above `sim`, `io` and `view` (it hosts the loop, builds results and renders frames); it
may import every layer below it and nothing above (only `cli` is). The names below load on
first use, so that importing `anisocov.env.batched` does not pay for the PettingZoo view.

Importing this package registers the Gymnasium ids (`registration`): ``gymnasium.make(
"anisocov/Coverage-v0", scenario="paper")`` and ``gymnasium.make_vec(
"anisocov/CoverageBatched-v0", num_envs=64)``; without gymnasium installed nothing is registered.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .batched import BatchedCoverageEnv
    from .parallel import (
        OBS_KEYS,
        CoverageEnv,
        ExpertActions,
        HostedPolicy,
        SingleAgentEnv,
        expert_actions,
    )

from .registration import BATCHED_ID, COVERAGE_ID, PARALLEL_ID, register_envs

register_envs()

_LAZY = {
    "CoverageEnv": "parallel",
    "ExpertActions": "parallel",
    "HostedPolicy": "parallel",
    "SingleAgentEnv": "parallel",
    "expert_actions": "parallel",
    "OBS_KEYS": "parallel",
    "BatchedCoverageEnv": "batched",
}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'anisocov.env' has no attribute '{name}'")
    value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "BATCHED_ID",
    "COVERAGE_ID",
    "OBS_KEYS",
    "PARALLEL_ID",
    "BatchedCoverageEnv",
    "CoverageEnv",
    "ExpertActions",
    "HostedPolicy",
    "SingleAgentEnv",
    "expert_actions",
]
