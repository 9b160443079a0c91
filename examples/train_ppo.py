"""Train a coverage policy with PPO on a small scenario and compare it with the baselines.

    pip install torch --index-url https://download.pytorch.org/whl/cpu   # CPU-only torch
    pip install 'anisocov[sb3]'        # stable-baselines3 (and torch, already there)
    python examples/train_ppo.py --minutes 10 --out out/rl

(torch's default wheel from PyPI brings the CUDA libraries, several GB; the CPU-only index
above gives a ~200 MB wheel, which is all this example needs.) `--help` works without them;
a run without them says what to install and exits with status 2.

One network drives every agent (parameter sharing): each agent of each world is one entry of
a Stable-Baselines3 `VecEnv` (`SharedAgentsVecEnv` below, a few lines, so no SuperSuit),
stepped together through `anisocov.env.parallel.CoverageEnv`. Sharing is what the deployed `learned`
policy does (every agent runs the same model on its own observation), so it trains on the
team it will be measured in, unlike a single-agent view among paper agents.

Writes <out>/model.zip, <out>/curve.csv and <out>/curve.png (the learning curve: the covered
fraction at the end of each training episode), then runs `anisocov compare` of `learned`
(the saved model) next to `paper`, `random` and `lawnmower` and prints its table.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

CPU_TORCH = "pip install torch --index-url https://download.pytorch.org/whl/cpu"
NEEDED = {"torch": CPU_TORCH, "stable_baselines3": "pip install 'stable-baselines3>=2.3'"}

SMALL = [
    "domain.width=8",
    "domain.height=8",
    "domain.cell=0.25",
    "agents.count=2",
    "agents.start_separation=4",
    "simulation.duration=60",
    "simulation.dt=0.1",
]


REWARD_SCALE = 100.0  # an episode's rewards sum to the fraction of E(0) removed, <= 1: scaled
# so that PPO's value targets are O(1)

COLUMNS = [
    "policy", "runs", "coverage_at_50_median", "time_to_0.5_median", "time_to_0.9_median",
    "never_0.9", "path_length_per_agent_median", "steps_guard_limited_median",
    "min_pair_distance_min",
]  # fmt: skip


def missing_packages() -> list[str]:
    """The packages of NEEDED this Python cannot import (found without importing them)."""
    return [name for name in NEEDED if importlib.util.find_spec(name) is None]


def install_hint(missing: list[str]) -> str:
    """What to run for the `missing` packages: the CPU-only torch first (the default wheel
    pulls the CUDA libraries, several GB), then the rest."""
    lines = [f"examples/train_ppo.py needs {', '.join(missing)} (not installed). Install:"]
    lines += [f"    {NEEDED[name]}" for name in NEEDED if name in missing]
    lines.append("or everything at once: pip install 'anisocov[sb3]' (after the CPU torch line, so")
    lines.append("that pip does not fetch torch's default CUDA wheel)")
    return "\n".join(lines)


def training_classes() -> tuple[type, type]:
    """(SharedAgentsVecEnv, WallClock), defined here so that importing this file (and --help)
    needs neither Stable-Baselines3 nor torch."""
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecEnv

    from anisocov.env.parallel import CoverageEnv

    return _shared_agents(VecEnv, CoverageEnv), _wall_clock(BaseCallback)


def _shared_agents(vec_env: type, coverage_env: type) -> type:
    """The `SharedAgentsVecEnv` class over SB3's `VecEnv` base and anisocov's `CoverageEnv`."""
    VecEnv, CoverageEnv = vec_env, coverage_env

    class SharedAgentsVecEnv(VecEnv):  # type: ignore[misc,valid-type]
        """`worlds` CoverageEnvs, every agent one VecEnv entry (num_envs = worlds * N), with
        autoreset: a finished world is reset (seed + episode) and its last observation goes into
        each of its entries' info["terminal_observation"]."""

        def __init__(self, worlds: int, overrides: list[str], seed: int = 0) -> None:
            self.envs = [CoverageEnv("paper", overrides) for _ in range(worlds)]
            self.agents = self.envs[0].possible_agents
            agent = self.agents[0]
            super().__init__(
                worlds * len(self.agents),
                self.envs[0].observation_space(agent),
                self.envs[0].action_space(agent),
            )
            self.seed0 = seed
            self.finished: list[float] = []  # covered fraction at the end of each episode
            self._actions: np.ndarray | None = None

        def _stack(
            self, per_world: list[dict[str, dict[str, np.ndarray]]]
        ) -> dict[str, np.ndarray]:
            keys = per_world[0][self.agents[0]].keys()
            return {
                k: np.stack([obs[a][k] for obs in per_world for a in self.agents]) for k in keys
            }

        def reset(self) -> dict[str, np.ndarray]:
            self._obs = [
                env.reset(seed=self.seed0 + 1000 * w)[0] for w, env in enumerate(self.envs)
            ]
            return self._stack(self._obs)

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = np.asarray(actions)

        def step_wait(self) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, list[dict]]:
            assert self._actions is not None
            n = len(self.agents)
            rewards = np.zeros(self.num_envs, dtype=np.float32)
            dones = np.zeros(self.num_envs, dtype=bool)
            infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
            for w, env in enumerate(self.envs):
                acts = {a: self._actions[w * n + i] for i, a in enumerate(self.agents)}
                obs, rew, term, trunc, _ = env.step(acts)
                for i, a in enumerate(self.agents):
                    rewards[w * n + i] = REWARD_SCALE * rew[a]
                if not env.agents:  # the world's episode is over: autoreset
                    assert env.sim is not None
                    self.finished.append(env.sim.covered_fraction)
                    for i, a in enumerate(self.agents):
                        dones[w * n + i] = True
                        infos[w * n + i]["terminal_observation"] = obs[a]
                        infos[w * n + i]["TimeLimit.truncated"] = bool(trunc[a] and not term[a])
                    obs, _ = env.reset()
                self._obs[w] = obs
            return self._stack(self._obs), rewards, dones, infos

        def close(self) -> None:
            for env in self.envs:
                env.close()

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            return [getattr(self, attr_name)] * self.num_envs

        def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
            setattr(self, attr_name, value)

        def env_method(self, method_name: str, *args: Any, indices: Any = None, **kw: Any) -> list:
            return []

        def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
            return [False] * self.num_envs

        def seed(self, seed: int | None = None) -> list[int | None]:
            self.seed0 = 0 if seed is None else seed
            return [seed] * self.num_envs

    return SharedAgentsVecEnv


def _wall_clock(base_callback: type) -> type:
    """The `WallClock` callback class over SB3's `BaseCallback`."""
    BaseCallback = base_callback

    class WallClock(BaseCallback):  # type: ignore[misc,valid-type]
        """Stop after `seconds` of training; log (timesteps, mean covered fraction) per rollout."""

        def __init__(self, seconds: float, venv: Any) -> None:
            super().__init__()
            self.deadline = time.perf_counter() + seconds
            self.venv = venv
            self.curve: list[tuple[int, int, float]] = []

        def _on_step(self) -> bool:
            return time.perf_counter() < self.deadline

        def _on_rollout_end(self) -> None:
            done = self.venv.finished
            if done:
                self.curve.append((self.num_timesteps, len(done), float(np.mean(done[-8:]))))
                print(
                    f"  {self.num_timesteps:>8} agent-steps, {len(done):>4} episodes, "
                    f"covered at the end (last 8): {self.curve[-1][2]:.3f}",
                    flush=True,
                )

    return WallClock


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="Needs Stable-Baselines3, torch: " + CPU_TORCH + " && pip install 'anisocov[sb3]'",
    )
    ap.add_argument("--minutes", type=float, default=10.0, help="training wall time")
    ap.add_argument("--worlds", type=int, default=4, help="worlds stepped together")
    ap.add_argument("--seeds", type=int, default=10, help="seeds of the compare")
    ap.add_argument("--out", default="out/rl")
    args = ap.parse_args()
    missing = missing_packages()
    if missing:
        print(install_hint(missing), file=sys.stderr)
        raise SystemExit(2)
    import torch
    from stable_baselines3 import PPO

    SharedAgentsVecEnv, WallClock = training_classes()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    torch.set_num_threads(1)
    venv = SharedAgentsVecEnv(args.worlds, SMALL, seed=100)
    model = PPO(
        "MultiInputPolicy", venv, n_steps=256, batch_size=512, n_epochs=5, gamma=0.99,
        learning_rate=3e-4, ent_coef=0.0, seed=0, device="cpu", verbose=0,
        policy_kwargs={"net_arch": [128, 128]},
    )  # fmt: skip
    clock = WallClock(60.0 * args.minutes, venv)
    t0 = time.perf_counter()
    model.learn(total_timesteps=10**9, callback=clock)
    print(f"trained {model.num_timesteps} agent-steps in {time.perf_counter() - t0:.0f} s")
    model.save(out / "model.zip")
    with open(out / "curve.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["agent_steps", "episodes", "covered_fraction_last8"])
        w.writerows(clock.curve)
    _plot_curve(clock.curve, out / "curve.png")

    from anisocov import compare

    table = compare(
        "paper", ["learned", "paper", "random", "lawnmower"], seeds=args.seeds,
        out=out / "compare", overrides=[*SMALL, f"policy.learned.model={out / 'model.zip'}"],
        workers=1, overwrite=True,
    )  # fmt: skip
    print(table[COLUMNS].to_string(index=False))
    table.to_csv(out / "compare.csv", index=False)


def _plot_curve(curve: list[tuple[int, int, float]], path: Path) -> None:
    from anisocov.view.drawing import Offscreen

    fig, ax = Offscreen.subplots(figsize=(6, 3.5))
    if curve:
        steps, _, cov = zip(*curve, strict=True)
        ax.plot(np.array(steps) / 1e3, cov, marker=".")
    ax.set_xlabel("training agent-steps [thousands]")
    ax.set_ylabel("covered fraction at the end")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
