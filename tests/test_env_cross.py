"""The batched vector env and the PettingZoo env implement one spec (issue 14,
docs/rl.md): world 0 of `BatchedCoverageEnv` and `CoverageEnv`, reset with the same seed and
given the same actions, give the same observations, rewards, flags and poses, step for step.
Two implementations written apart (a compiled world, and the ordinary loop hosting the
actions), so each is the other's reference."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

from anisocov.env.batched import BatchedCoverageEnv
from anisocov.env.parallel import CoverageEnv

WORLD = ["domain.cell=0.25", "simulation.duration=8"]


@pytest.mark.parametrize("seed", [0, 5])
@pytest.mark.parametrize("credit", [0.0, 0.5])
def test_world_zero_of_the_batch_is_the_single_env(seed: int, credit: float) -> None:
    single = CoverageEnv("paper", WORLD, credit=credit, guard_penalty=0.01)
    batch = BatchedCoverageEnv("paper", 2, overrides=WORLD, credit=credit, guard_penalty=0.01)
    obs1, _ = single.reset(seed=seed)
    obsb, _ = batch.reset(seed=seed)
    names = single.possible_agents
    space = single.action_space(names[0])
    rng = np.random.default_rng(seed)
    centre = np.array([7.5, 7.5])
    steps = 0
    while single.agents:
        for i, a in enumerate(names):
            for key in ("map", "self", "neighbours", "mask"):
                np.testing.assert_array_equal(obs1[a][key], obsb[key][0, i], err_msg=f"{key} {a}")
        poses = batch.poses[0]
        # half the steps drive everyone at the centre (the guard acts), half are random
        act = np.empty((len(names), 2), dtype=np.float32)
        for i in range(len(names)):
            if steps % 2:
                act[i] = rng.uniform(space.low, space.high)
            else:
                d = centre - poses[i, :2]
                heading = np.arctan2(d[1], d[0]) - poses[i, 2]
                w = float(np.clip(2.0 * np.sin(heading), space.low[1], space.high[1]))
                act[i] = [space.high[0], w]
        both = np.stack([act, np.zeros_like(act)])
        obs1, rew1, term1, trunc1, _ = single.step({a: act[i] for i, a in enumerate(names)})
        obsb, rewb, termb, truncb, infob = batch.step(both)
        for i, a in enumerate(names):
            assert rew1[a] == pytest.approx(infob["agent_rewards"][0, i], rel=1e-12, abs=1e-15)
            assert term1[a] == bool(termb[0]) and trunc1[a] == bool(truncb[0])
        assert rewb[0] == pytest.approx(np.mean([rew1[a] for a in names]), rel=1e-12, abs=1e-15)
        sim_poses = single._require().poses
        if single.agents:
            np.testing.assert_array_equal(sim_poses, batch.poses[0])
        steps += 1
    assert steps == 160
