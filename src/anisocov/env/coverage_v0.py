"""The coverage env under PettingZoo's naming habit: a versioned module with `parallel_env()`
and `env()` (as `pettingzoo.mpe.simple_spread_v3`), since PettingZoo has no registry.

    from anisocov.env import coverage_v0
    penv = coverage_v0.parallel_env(scenario="paper", overrides=["simulation.duration=60"])
    aec = coverage_v0.env(scenario="paper")      # the AEC view (pettingzoo's parallel_to_aec)

Keyword arguments are `parallel.CoverageEnv`'s. The version (v0) changes when an observation,
action or reward of the env changes meaning, as Gymnasium's ids do (`registration`).
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec

from .parallel import CoverageEnv


def parallel_env(**kwargs: Any) -> CoverageEnv:
    """The PettingZoo `ParallelEnv` (`CoverageEnv(**kwargs)`)."""
    return CoverageEnv(**kwargs)


def raw_env(**kwargs: Any) -> Any:
    """The AEC view of `parallel_env(**kwargs)`, unwrapped."""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs: Any) -> Any:
    """The AEC view (`pettingzoo.utils.conversions.parallel_to_aec`, which already checks the
    order of calls)."""
    return raw_env(**kwargs)


__all__ = ["env", "parallel_env", "raw_env"]
