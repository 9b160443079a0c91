"""Gymnasium and PettingZoo habits of the learning environments (issue 28, item 4; docs/rl.md):
the registered ids through `gymnasium.make` / `make_vec` and their `EnvSpec`s, PettingZoo's
API tests on `coverage_v0`, `normalize_actions` mapped exactly, the derived observation bounds
held over random rollouts, the batched env's reset mask and render, and `train_ppo.py` without
torch."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test

import anisocov.env
from anisocov.env import BATCHED_ID, COVERAGE_ID, coverage_v0
from anisocov.env.batched import BatchedCoverageEnv
from anisocov.env.parallel import CoverageEnv, SingleAgentEnv, expert_actions
from anisocov.world.setup import build_setup

ROOT = Path(__file__).resolve().parents[1]
PAPER_BOX = (3.20207, 2.0)  # docs/rl.md: the coverage speed bound (errata sec. 8), 2 rad/s
BATCH = ["domain.cell=0.25", "simulation.duration=2"]
OBSTACLES = [
    "domain.cell=0.25", "simulation.duration=2", "obstacles.random_count=2",
    "occlusion.enabled=false",
]  # fmt: skip


# ------------------------------------------------------------------------ registry and spec


def test_gymnasium_make_builds_the_single_agent_view_and_passes_check_env(small: list[str]) -> None:
    env = gym.make(COVERAGE_ID, scenario="paper", overrides=small)
    assert COVERAGE_ID == "anisocov/Coverage-v0"
    assert isinstance(env.unwrapped, SingleAgentEnv)
    assert isinstance(env.spec, EnvSpec) and env.spec.id == COVERAGE_ID
    assert env.spec.kwargs == {"scenario": "paper", "overrides": small}
    check_env(env.unwrapped, skip_render_check=True)
    drawn = gym.make(COVERAGE_ID, scenario="paper", overrides=small, render_mode="rgb_array")
    check_env(drawn.unwrapped)  # with its render check
    normalised = gym.make(COVERAGE_ID, scenario="paper", overrides=small, normalize_actions=True)
    check_env(normalised.unwrapped, skip_render_check=True)
    check_env(gym.make(COVERAGE_ID, scenario="crowded", overrides=["simulation.duration=1"]))


def test_a_directly_built_env_has_an_env_spec_that_rebuilds_it(small: list[str]) -> None:
    env = SingleAgentEnv("paper", small, learner=1, target=0.9)
    assert isinstance(env.spec, EnvSpec) and env.spec.id == COVERAGE_ID
    again = gym.make(env.spec)  # the spec alone says how to build the same env
    a, _ = env.reset(seed=3)
    b, _ = again.reset(seed=3)
    assert again.unwrapped.learner == 1 and again.unwrapped.env.target == 0.9
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    penv = CoverageEnv("crowded", ["simulation.duration=1"])
    assert isinstance(penv.spec, EnvSpec) and penv.spec.id == "anisocov/CoverageParallel-v0"
    rebuilt = gym.envs.registration.load_env_creator(penv.spec.entry_point)(**penv.spec.kwargs)
    assert rebuilt.possible_agents == penv.possible_agents


def test_make_vec_gives_sync_copies_and_the_batched_worlds(small: list[str]) -> None:
    sync = gym.make_vec(COVERAGE_ID, num_envs=2, scenario="paper", overrides=small)
    assert isinstance(sync, gym.vector.SyncVectorEnv)
    obs, _ = sync.reset(seed=0)
    assert obs["map"].shape[0] == 2
    vec = gym.make_vec(BATCHED_ID, num_envs=3, scenario="paper", overrides=BATCH)
    assert isinstance(vec, BatchedCoverageEnv) and vec.num_envs == 3
    assert vec.spec.id == BATCHED_ID and vec.spec.kwargs["overrides"] == BATCH
    assert isinstance(BatchedCoverageEnv("paper", 2, overrides=BATCH).spec, EnvSpec)
    with pytest.raises(gym.error.Error, match="entry_point is not specified"):
        gym.make(BATCHED_ID)  # a world of N agents is no single Gymnasium Env


def test_the_module_form_registers_without_importing_anisocov_env() -> None:
    code = (
        "import gymnasium\n"
        "try:\n"
        "    gymnasium.make('anisocov/Coverage-v0')\n"
        "except gymnasium.error.NamespaceNotFound:\n"
        "    print('not yet')\n"
        "env = gymnasium.make('anisocov.env:anisocov/Coverage-v0', scenario='paper',\n"
        "                     overrides=['simulation.duration=1'])\n"
        "print(env.spec.id)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    ).stdout.split()
    assert out == ["not", "yet", "anisocov/Coverage-v0"]


def test_pettingzoo_api_tests_on_coverage_v0() -> None:
    penv = coverage_v0.parallel_env(scenario="crowded", overrides=["simulation.duration=2"])
    parallel_api_test(penv, num_cycles=50)
    api_test(
        coverage_v0.env(scenario="crowded", overrides=["simulation.duration=1"]), num_cycles=20
    )


# ------------------------------------------------------------------------ normalised actions


def test_normalised_actions_map_exactly_to_the_physical_box(small: list[str]) -> None:
    norm = CoverageEnv("paper", small, normalize_actions=True)
    np.testing.assert_array_equal(norm.action_space("agent_0").low, [-1, -1])
    np.testing.assert_array_equal(norm.action_space("agent_0").high, [1, 1])
    np.testing.assert_allclose(
        CoverageEnv("paper", small).action_space("agent_0").high, PAPER_BOX, rtol=1e-6
    )
    rng = np.random.default_rng(5)
    norm.reset(seed=2)
    scale = np.array(PAPER_BOX)
    for step in range(10):
        a = rng.uniform(-1, 1, (2, 2)).astype(np.float32)
        if step == 0:
            a[0] = [1.0, -1.0]  # the ends map to the box's ends, exactly
        norm.step({f"agent_{i}": a[i] for i in range(2)})
        held = norm.sim.policy.actions  # what the loop is given for the step
        np.testing.assert_array_equal(held, a.astype(float) * scale)
        if step == 0:
            assert held[0].tolist() == [PAPER_BOX[0], -PAPER_BOX[1]]
    with pytest.raises(ValueError, match=r"Box\(low=\[-1, -1\], high=\[1, 1\]\) of normalised"):
        norm.step({"agent_0": np.array([1.5, 0.0]), "agent_1": np.zeros(2)})


def test_normalised_and_physical_runs_are_the_same_world(small: list[str]) -> None:
    rng = np.random.default_rng(11)
    acts = rng.uniform(-0.999, 0.999, (30, 2, 2)).astype(np.float32)
    scale = np.array(PAPER_BOX)
    norm = CoverageEnv("paper", small, normalize_actions=True)
    phys = CoverageEnv("paper", small)
    norm.reset(seed=4)
    phys.reset(seed=4)
    for a in acts:
        norm.step({f"agent_{i}": a[i] for i in range(2)})
        phys.step({f"agent_{i}": a[i].astype(float) * scale for i in range(2)})
    np.testing.assert_array_equal(norm.sim.poses, phys.sim.poses)
    np.testing.assert_array_equal(norm.sim.q_total, phys.sim.q_total)
    # the expert's values are in the env's action space: physical / (u_max, w_max)
    ex_n, ex_p = expert_actions(norm), expert_actions(phys)
    for agent in ex_n:
        np.testing.assert_allclose(ex_n[agent] * scale, ex_p[agent], rtol=1e-6)
        assert np.all(np.abs(ex_n[agent]) <= 1.0)


def test_batched_normalised_actions_are_the_physical_ones_scaled() -> None:
    rng = np.random.default_rng(7)
    norm = BatchedCoverageEnv("paper", 2, overrides=BATCH, normalize_actions=True)
    phys = BatchedCoverageEnv("paper", 2, overrides=BATCH)
    assert norm.single_action_space.low.min() == -1.0 and norm.single_action_space.high.max() == 1
    norm.reset(seed=1)
    phys.reset(seed=1)
    scale = np.array(PAPER_BOX)
    for _ in range(20):
        a = rng.uniform(-0.999, 0.999, (2, 4, 2)).astype(np.float32)
        on = norm.step(a)[0]
        op = phys.step(a.astype(float) * scale)[0]
        np.testing.assert_array_equal(on["self"], op["self"])
    np.testing.assert_array_equal(norm.poses, phys.poses)
    np.testing.assert_array_equal(norm.coverage, phys.coverage)
    with pytest.raises(ValueError, match=r"normalised u / u_max .* in \[-1, 1\]"):
        norm.step(np.full((2, 4, 2), 1.5, dtype=np.float32))
    ends = np.ones((2, 4, 2), dtype=np.float32)
    assert np.array_equal(norm._actions(ends, np.ones(2, bool))[..., 0], np.full((2, 4), 3.20207))


# ------------------------------------------------------------------------ observation bounds


def test_observation_bounds_are_the_derived_ones(small: list[str]) -> None:
    env = SingleAgentEnv("paper", small)
    space = env.observation_space
    assert space["map"].high[0].max() == space["map"].high[0].min() == 1.0  # C* = 1
    assert np.all(space["map"].high[1] == 1.0) and np.all(space["map"].low == 0.0)
    np.testing.assert_allclose(space["self"].high, PAPER_BOX, rtol=1e-6)
    r = space["neighbours"].high[0]
    assert 6.0 <= r[0] < 6.0 + 1e-5 and r[1] == r[0] and r[2] == r[3] == 1.0  # R = 6 m
    state = CoverageEnv("paper", small).state_space
    assert state.high[0] >= 8.0 > state.high[0] - 1e-5 and state.low[0] <= 0.0  # width 8 m
    assert np.isclose(state.high[2], np.pi) and state.high[-1] == 1.0
    off = CoverageEnv("paper", [*small, "safety.guard=false"]).state_space
    assert np.isinf(off.high[0])  # without the guard an agent can leave D
    # an expert step applies the paper law, not held to the box without the loop's limits
    assert np.isinf(CoverageEnv("paper", small).observation_space("agent_0")["self"].high).all()


@pytest.mark.parametrize("name", ["paper", "crowded"])
def test_observations_stay_inside_the_bounds_over_random_rollouts(name: str) -> None:
    over = ["simulation.duration=4", "policy.max_speed=3", "policy.max_turn_rate=2"]
    env = CoverageEnv(name, over)
    rng = np.random.default_rng(0)
    seen_full = False
    for seed in range(2):
        obs, _ = env.reset(seed=seed)
        while env.agents:
            for a in env.agents:
                assert env.observation_space(a).contains(obs[a]), (name, seed, a)
                seen_full |= bool(obs[a]["map"][0].max() == 1.0)  # the bound is reached
            assert env.state_space.contains(env.state())
            if rng.random() < 0.3:
                acts = expert_actions(env)
            else:
                acts = {a: env.action_space(a).sample() for a in env.agents}
            obs, *_ = env.step(acts)
    assert seen_full
    single = SingleAgentEnv(name, ["simulation.duration=3"], normalize_actions=True)
    o, _ = single.reset(seed=1)
    done = False
    while not done:
        assert single.observation_space.contains(o)
        o, _, term, trunc, _ = single.step(rng.uniform(-1, 1, 2).astype(np.float32))
        done = term or trunc


def test_batched_observations_stay_inside_the_bounds() -> None:
    env = BatchedCoverageEnv("paper", 3, overrides=OBSTACLES, clip_actions=True)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(45):  # past the end of an episode: autoreset included
        assert env.observation_space.contains(obs)
        a = rng.uniform(-4, 4, (3, 4, 2))  # outside the box too: clipped
        obs, *_ = env.step(a)


# ------------------------------------------------------------------------ reset mask, render


def test_reset_mask_resets_only_the_masked_worlds() -> None:
    rng = np.random.default_rng(3)
    acts = rng.uniform(-1, 1, (30, 3, 4, 2)) * np.array(PAPER_BOX)
    env = BatchedCoverageEnv("paper", 3, overrides=OBSTACLES)
    twin = BatchedCoverageEnv("paper", 3, overrides=OBSTACLES)
    env.reset(seed=10)
    twin.reset(seed=10)
    for a in acts[:10]:
        last, *_ = env.step(a)
        twin.step(a)
    poses, q, err = env.poses, env.coverage, env.error
    mask = np.array([True, False, True])
    obs, info = env.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(env.poses[1], poses[1])  # kept, bit for bit
    np.testing.assert_array_equal(env.coverage[1], q[1])
    assert env.error[1] == err[1]
    for key in obs:
        np.testing.assert_array_equal(obs[key][1], last[key][1])
    for k in (0, 2):  # the next episode's start: build_setup(seed + k + B)
        start = build_setup(env.scenario, seed=10 + k + 3).initial_poses
        np.testing.assert_array_equal(env.poses[k], start)
        assert not env.coverage[k].any()
    assert info["seed"].tolist() == [13, 11, 15]
    for a in acts[10:]:  # world 1 goes on as in the batch that was never masked
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = twin.step(a)
        assert r1[1] == r2[1]
        np.testing.assert_array_equal(o1["map"][1], o2["map"][1])
    np.testing.assert_array_equal(env.poses[1], twin.poses[1])


def test_reset_mask_refusals_say_what_is_allowed() -> None:
    env = BatchedCoverageEnv("paper", 2, overrides=BATCH)
    with pytest.raises(RuntimeError, match="call reset"):
        env.reset(options={"reset_mask": np.array([True, False])})
    env.reset(seed=0)
    with pytest.raises(TypeError, match=r"numpy bool array of shape \(2,\)"):
        env.reset(options={"reset_mask": [True, False]})
    with pytest.raises(TypeError, match=r"numpy bool array of shape \(2,\)"):
        env.reset(options={"reset_mask": np.array([1, 0])})
    with pytest.raises(ValueError, match="at least one True"):
        env.reset(options={"reset_mask": np.zeros(2, bool)})
    with pytest.raises(ValueError, match="re-seed"):
        env.reset(seed=1, options={"reset_mask": np.ones(2, bool)})
    with pytest.raises(ValueError, match="only the option 'reset_mask'"):
        env.reset(options={"other": 1})


def test_batched_render_draws_each_world_as_the_single_env_does() -> None:
    over = [*OBSTACLES[:-1], "occlusion.enabled=false"]
    env = BatchedCoverageEnv("paper", 2, overrides=over, render_mode="rgb_array")
    env.reset(seed=20)
    frames = env.render()
    assert isinstance(frames, tuple) and len(frames) == 2
    assert frames[0].dtype == np.uint8 and frames[0].ndim == 3 and frames[0].shape[2] == 3
    for k in range(2):  # world k is build_setup(seed + k): the single env's world
        single = CoverageEnv("paper", over, render_mode="rgb_array")
        single.reset(seed=20 + k)
        np.testing.assert_array_equal(frames[k], single.render())
    assert not np.array_equal(frames[0], frames[1])
    assert BatchedCoverageEnv("paper", 1, overrides=BATCH).render() is None


# ------------------------------------------------------------------------ train_ppo.py


def _example() -> object:
    spec = importlib.util.spec_from_file_location("train_ppo", ROOT / "examples" / "train_ppo.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_train_ppo_help_works_and_a_run_without_torch_says_what_to_install(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    script = str(ROOT / "examples" / "train_ppo.py")
    done = subprocess.run([sys.executable, script, "--help"], capture_output=True, text=True)
    assert done.returncode == 0 and "--minutes" in done.stdout
    assert "download.pytorch.org/whl/cpu" in done.stdout
    mod = _example()  # importing it needs neither torch nor stable-baselines3
    real = importlib.util.find_spec
    hidden = {"torch", "stable_baselines3"}
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda n, *a: None if n in hidden else real(n, *a)
    )
    monkeypatch.setattr(sys, "argv", ["train_ppo.py", "--out", str(tmp_path / "rl")])
    with pytest.raises(SystemExit) as stop:
        mod.main()  # type: ignore[attr-defined]
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "needs torch, stable_baselines3" in err
    assert "pip install torch --index-url https://download.pytorch.org/whl/cpu" in err
    assert not (tmp_path / "rl").exists()  # nothing written before the refusal


def test_registration_is_idempotent() -> None:
    assert anisocov.env.register_envs() is True
    assert anisocov.env.register_envs() is True
    assert gym.spec(COVERAGE_ID).entry_point == "anisocov.env.parallel:SingleAgentEnv"


def test_train_ppos_adapter_steps_every_agent_and_autoresets(
    monkeypatch: pytest.MonkeyPatch, small: list[str]
) -> None:
    """The example's `SharedAgentsVecEnv` (defined inside a function since torch is optional)
    over stand-in SB3 base classes: worlds x agents entries, done after duration / dt steps."""
    import types

    class VecEnv:  # SB3's VecEnv.__init__(num_envs, observation_space, action_space)
        def __init__(self, num_envs: int, observation_space: object, action_space: object):
            self.num_envs = num_envs
            self.observation_space = observation_space
            self.action_space = action_space

        def step(self, actions: np.ndarray) -> tuple:
            self.step_async(actions)  # type: ignore[attr-defined]
            return self.step_wait()  # type: ignore[attr-defined]

    fakes = {
        "stable_baselines3": types.ModuleType("stable_baselines3"),
        "stable_baselines3.common": types.ModuleType("stable_baselines3.common"),
        "stable_baselines3.common.vec_env": types.ModuleType("stable_baselines3.common.vec_env"),
        "stable_baselines3.common.callbacks": types.ModuleType("x"),
    }
    fakes["stable_baselines3.common.vec_env"].VecEnv = VecEnv  # type: ignore[attr-defined]
    fakes["stable_baselines3.common.callbacks"].BaseCallback = object  # type: ignore[attr-defined]
    for name, mod in fakes.items():
        monkeypatch.setitem(sys.modules, name, mod)
    shared, clock = _example().training_classes()  # type: ignore[attr-defined]
    over = [*small[:5], "simulation.duration=1", "simulation.dt=0.1"]  # 10 steps, 2 agents
    venv = shared(3, over, seed=7)
    assert venv.num_envs == 6 and hasattr(clock, "_on_step")
    obs = venv.reset()
    assert obs["map"].shape == (6, 2, 17, 17)
    for step in range(1, 11):
        obs, rewards, dones, infos = venv.step(np.zeros((6, 2), dtype=np.float32))
        assert rewards.shape == (6,) and dones.all() == (step == 10)
    assert all("terminal_observation" in info for info in infos)
    assert all(info["TimeLimit.truncated"] for info in infos)
    assert len(venv.finished) == 3 and all(0 <= f <= 1 for f in venv.finished)  # one a world
