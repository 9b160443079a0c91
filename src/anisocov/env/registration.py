"""The learning environments' ids in Gymnasium's registry (docs/rl.md).

- `COVERAGE_ID` "anisocov/Coverage-v0": the single-agent view (`parallel.SingleAgentEnv`),
  ``gymnasium.make(COVERAGE_ID, scenario="paper", overrides=[...], **options)``;
  ``gymnasium.make_vec(COVERAGE_ID, num_envs)`` steps copies of it in a `SyncVectorEnv`.
- `BATCHED_ID` "anisocov/CoverageBatched-v0": the batched worlds (`batched.BatchedCoverageEnv`)
  as its `vector_entry_point`: ``gymnasium.make_vec(BATCHED_ID, num_envs=64, scenario=...)``.
  It has no single-env entry point: one of its sub-environments is a world of N agents, which
  no single Gymnasium `Env` here is (`gymnasium.make` on it says so).
- `PARALLEL_ID` "anisocov/CoverageParallel-v0": the id in the `EnvSpec` of the PettingZoo env
  (`parallel.CoverageEnv`, built by `coverage_v0.parallel_env`). It is not in Gymnasium's
  registry, since `gymnasium.make` builds only Gymnasium `Env`s (it wraps them in its
  checkers); PettingZoo has no registry of its own, its habit is a module per env with
  `parallel_env()` and `env()` (`anisocov.env.coverage_v0`).

`register_envs()` runs when `anisocov.env` is imported. Without that import, Gymnasium's own
"module:id" form imports the module first: ``gymnasium.make("anisocov.env:anisocov/Coverage-v0")``.
(Gymnasium 1.0 removed the plugin entry points that earlier versions read from installed
packages' metadata, so there is no pyproject entry point to declare: the import is the hook.)
"""

from __future__ import annotations

from typing import Any

COVERAGE_ID = "anisocov/Coverage-v0"
BATCHED_ID = "anisocov/CoverageBatched-v0"
PARALLEL_ID = "anisocov/CoverageParallel-v0"

COVERAGE_ENTRY = "anisocov.env.parallel:SingleAgentEnv"
BATCHED_ENTRY = "anisocov.env.batched:BatchedCoverageEnv"
PARALLEL_ENTRY = "anisocov.env.coverage_v0:parallel_env"


def register_envs() -> bool:
    """Put `COVERAGE_ID` and `BATCHED_ID` into Gymnasium's registry (once; False when
    gymnasium is not installed, True otherwise)."""
    try:
        import gymnasium
    except ImportError:
        return False
    if COVERAGE_ID not in gymnasium.registry:
        gymnasium.register(id=COVERAGE_ID, entry_point=COVERAGE_ENTRY)
    if BATCHED_ID not in gymnasium.registry:
        gymnasium.register(id=BATCHED_ID, vector_entry_point=BATCHED_ENTRY)
    return True


def env_spec(env_id: str, kwargs: dict[str, Any]) -> Any:
    """A `gymnasium.envs.registration.EnvSpec` for one of the ids above with the constructor's
    `kwargs` (what `gymnasium.make` records when it builds the env; an env built directly gets
    the same, so ``env.spec.id`` and ``env.spec.kwargs`` say how to build it again)."""
    from gymnasium.envs.registration import EnvSpec

    if env_id == COVERAGE_ID:
        return EnvSpec(env_id, entry_point=COVERAGE_ENTRY, kwargs=dict(kwargs))
    if env_id == BATCHED_ID:
        return EnvSpec(env_id, vector_entry_point=BATCHED_ENTRY, kwargs=dict(kwargs))
    if env_id == PARALLEL_ID:
        return EnvSpec(env_id, entry_point=PARALLEL_ENTRY, kwargs=dict(kwargs))
    raise ValueError(
        f"unknown env id {env_id!r}; known: {COVERAGE_ID}, {BATCHED_ID}, {PARALLEL_ID}"
    )


__all__ = [
    "BATCHED_ID",
    "COVERAGE_ID",
    "PARALLEL_ID",
    "env_spec",
    "register_envs",
]
