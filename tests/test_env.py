"""The learning environment (issue 14, docs/rl.md): PettingZoo's and Gymnasium's own checkers,
the expert's bit-for-bit reproduction of `anisocov run`, the shield under adversarial actions,
the observation against an independent computation, the reward's telescoping sum, refused
actions, and the `learned` policy equal to the env stepped with the same callable."""

from __future__ import annotations

import math
import sys
import textwrap

import numpy as np
import pytest

pytest.importorskip("pettingzoo")
pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pettingzoo.test import parallel_api_test, parallel_seed_test

from anisocov.config.loading import builtin_names, load_scenario
from anisocov.env.parallel import CoverageEnv, ExpertActions, SingleAgentEnv, expert_actions
from anisocov.policies.observation import ObsSpec, agent_observations
from anisocov.sim.simulation import Simulation


def _short(name: str) -> list[str]:
    return ["simulation.duration=0.5"] if name != "warehouse" else ["simulation.duration=0.2"]


@pytest.mark.parametrize("name", [n for n in builtin_names() if n != "campus"])
def test_pettingzoo_parallel_api_on_the_builtin_scenarios(name: str) -> None:
    env = CoverageEnv(name, _short(name))
    parallel_api_test(env, num_cycles=100)


def test_pettingzoo_parallel_api_on_campus() -> None:
    env = CoverageEnv("campus", ["simulation.duration=0.2"])
    parallel_api_test(env, num_cycles=20)


@pytest.mark.parametrize("name", ["paper", "crowded", "obstacles"])
def test_pettingzoo_parallel_seed_test(name: str) -> None:
    parallel_seed_test(lambda: CoverageEnv(name, _short(name)), num_cycles=20)


def test_gymnasium_check_env_on_the_single_agent_wrapper(small: list[str]) -> None:
    check_env(SingleAgentEnv("paper", small), skip_render_check=True)
    check_env(SingleAgentEnv("paper", small, others=lambda o: np.zeros(2)))


def _run_and_expert(
    name: str, overrides: list[str], seed: int, monkeypatch: pytest.MonkeyPatch
) -> tuple[Simulation, CoverageEnv, int]:
    """`anisocov run`'s simulation and the env stepped with `expert_actions` to the end, and
    how many extra sub-steps the env's world took."""
    ref = Simulation(load_scenario(name, overrides), seed)
    ref.run()
    env = CoverageEnv(name, overrides)
    env.reset(seed=seed)
    moves = [0]
    move = Simulation._move

    def counting(self: Simulation, *args: object) -> None:
        moves[0] += self is env.sim  # not the expert's dry runs on copies
        move(self, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(Simulation, "_move", counting)
    steps = 0
    while env.agents:
        env.step(expert_actions(env))
        steps += 1
    return ref, env, moves[0] - steps


def _same_world(ref: Simulation, env: CoverageEnv) -> None:
    sim = env.sim
    assert sim is not None
    assert sim.step_index == ref.step_index
    assert np.array_equal(sim.poses, ref.poses)
    assert np.array_equal(sim.q_total, ref.q_total)
    ref_tr, env_tr = ref.recorder.trace, sim.recorder.trace
    assert np.array_equal(np.array(ref_tr.poses[:-1]), np.array(env_tr.poses))  # run adds T
    assert ref_tr.activations == env_tr.activations


def test_the_expert_reproduces_anisocov_run_bit_for_bit_on_paper(monkeypatch) -> None:
    """60 s of the paper scenario: the supervisor fires (jumps at 30 s and 50 s)."""
    ref, env, _ = _run_and_expert("paper", ["simulation.duration=60"], 0, monkeypatch)
    _same_world(ref, env)
    assert len(ref.recorder.trace.activations) >= 1


def test_the_expert_reproduces_anisocov_run_with_avoidance_and_substeps(monkeypatch) -> None:
    ref, env, substeps = _run_and_expert("crowded", ["simulation.duration=20"], 1, monkeypatch)
    _same_world(ref, env)
    assert ref.recorder.safety.steps_guard_limited > 0
    assert substeps > 0  # long avoidance moves were sub-stepped


def test_the_expert_reproduces_anisocov_run_among_obstacles(monkeypatch) -> None:
    ref, env, _ = _run_and_expert("obstacles", ["simulation.duration=10"], 1, monkeypatch)
    _same_world(ref, env)


def test_expert_values_as_plain_actions_are_held_and_only_then_mark_the_step() -> None:
    env = CoverageEnv("paper", ["simulation.duration=2"])
    env.reset(seed=0)
    ea = expert_actions(env)
    assert isinstance(ea, ExpertActions) and set(ea) == set(env.agents)
    for a, v in ea.items():
        assert env.action_space(a).contains(v)
    edited = ExpertActions(dict(ea), ea.token, ea.raw)
    edited["agent_0"] = ea["agent_0"] * 0.5
    assert not edited.unchanged()
    stale = expert_actions(env)
    env.step(ea)
    with pytest.raises(ValueError):  # a stale marker is plain actions: validated as such
        env.step({**stale, "agent_0": np.array([1e9, 0.0], dtype=np.float32)})


def test_reset_is_the_world_of_build_setup_and_continues_a_sequence() -> None:
    env = CoverageEnv("obstacles", ["simulation.duration=1"])
    env.reset(seed=5)
    ref = Simulation(load_scenario("obstacles", ["simulation.duration=1"]), 5)
    assert np.array_equal(env.sim.poses, ref.poses)  # type: ignore[union-attr]
    assert np.array_equal(env.sim.setup.obstacles, ref.setup.obstacles)  # type: ignore[union-attr]
    env.reset()
    ref6 = Simulation(load_scenario("obstacles", ["simulation.duration=1"]), 6)
    assert np.array_equal(env.sim.poses, ref6.poses)  # type: ignore[union-attr]


def _drive_to(env: CoverageEnv, pose: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """(2,) full speed at `goal`, turning toward it at the turn limit."""
    hi = env.action_space("agent_0").high
    err = math.remainder(math.atan2(goal[1] - pose[1], goal[0] - pose[0]) - pose[2], 2 * math.pi)
    return np.array([hi[0], np.clip(4 * err, -hi[1], hi[1])], dtype=np.float32)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), mode=st.sampled_from(["each_other", "walls", "random"]))
def test_the_shield_holds_under_adversarial_and_random_actions(seed: int, mode: str) -> None:
    env = CoverageEnv("crowded", ["simulation.duration=6"])
    env.reset(seed=seed)
    sim = env.sim
    assert sim is not None
    r = sim.setup.avoidance.safety_radius
    w, hgt = sim.setup.grid.nx * sim.setup.grid.cell, sim.setup.grid.ny * sim.setup.grid.cell
    rng = np.random.default_rng(seed)
    while env.agents:
        poses = sim.poses
        acts = {}
        for i, a in enumerate(env.agents):
            if mode == "each_other":
                goal = poses[(i + 1) % len(poses), :2]
            elif mode == "walls":
                goal = np.array([-5.0 if i % 2 else w + 5, -5.0 if i % 3 else hgt + 5])
            else:
                acts[a] = env.action_space(a).low + rng.random(2).astype(np.float32) * (
                    env.action_space(a).high - env.action_space(a).low
                )
                continue
            acts[a] = _drive_to(env, poses[i], goal)
        obs, *_ = env.step(acts)
        sim = env.sim
        assert sim is not None
        d = np.hypot(*(sim.poses[:, None, :2] - sim.poses[None, :, :2]).transpose(2, 0, 1))
        d[np.diag_indices_from(d)] = np.inf
        assert d.min() > r
        assert np.all((sim.poses[:, 0] > 0) & (sim.poses[:, 0] < w))
        assert np.all((sim.poses[:, 1] > 0) & (sim.poses[:, 1] < hgt))
        for a, o in obs.items():
            assert env.observation_space(a).contains(o)
            assert all(np.all(np.isfinite(v)) for v in o.values())
    safety = sim.recorder.safety
    assert safety.steps_below_safety_radius == 0 and safety.steps_outside_domain == 0


def test_the_window_against_an_independent_computation(small: list[str]) -> None:
    """A hand-placed agent at 45 degrees; each window cell looked up by hand."""
    scn = load_scenario("paper", [*small, "agents.poses=[[3.0, 2.0, 0.7853981633974483], "
                                  "[6.5, 6.5, 3.0]]"])  # fmt: skip
    env = CoverageEnv(scn, window_half=3, window_res=0.5)
    obs, _ = env.reset(seed=0)
    sim = env.sim
    assert sim is not None
    grid = sim.setup.grid
    q = np.arange(grid.nx * grid.ny, dtype=float) / (grid.nx * grid.ny)  # a field that varies
    sim.engine.q_total[:] = q
    got = env.observe_all()["map"][0]
    x, y, th = 3.0, 2.0, math.pi / 4
    for b in range(-3, 4):
        for a in range(-3, 4):
            px = x + a * 0.5 * math.cos(th) - b * 0.5 * math.sin(th)
            py = y + a * 0.5 * math.sin(th) + b * 0.5 * math.cos(th)
            col, row = math.floor(px / 0.25), math.floor(py / 0.25)
            inside = 0 <= col < 32 and 0 <= row < 32 and bool(grid.in_domain[row, col])
            want = max(1.0 - q[row * 32 + col], 0.0) if inside else 0.0
            assert got[1, b + 3, a + 3] == float(inside)
            assert got[0, b + 3, a + 3] == pytest.approx(want, abs=1e-6)
    # straight ahead (a > 0, b = 0) is up-right at 45 degrees; left (b > 0) is up-left
    assert got[1, 3, 6] == 1.0  # (3 + 1.06, 2 + 1.06) is inside
    assert got[1, 0, 3] == 1.0 and got[1, 3, 0] == 1.0
    assert got[1, 0, 6] == 1.0
    # the cell behind-right at (3 + 1.5 * (-cos - -sin)...): off the grid below y = 0
    assert got[1, 0, 0] == 0.0  # p = (3, 2) - 1.5 (h + n) = (3, -0.12): outside
    # neighbour: agent 1 at distance 5.7 < R = 6, in agent 0's frame
    d = np.array([3.5, 4.5])
    h_, n_ = np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])
    row0 = obs["agent_0"]["neighbours"][0]
    assert row0[:2] == pytest.approx([d @ h_, d @ n_], abs=1e-5)
    assert row0[2:] == pytest.approx([math.cos(3.0 - th), math.sin(3.0 - th)], abs=1e-6)
    assert obs["agent_0"]["mask"].tolist() == [1, 0, 0, 0]


def test_neighbours_are_nearest_first_and_padded() -> None:
    poses = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 1.0], [9.0, 0.0, 0.0]])
    from anisocov.model.coverage import Grid

    grid = Grid.rectangle(10.0, 10.0, 1.0)
    out = agent_observations(
        poses, np.zeros(100), 1.0, grid, np.zeros((4, 2)), np.full(4, 6.0), ObsSpec(1, 1.0, 3)
    )
    assert out["mask"][0].tolist() == [1, 1, 0]
    assert out["neighbours"][0, 0, :2].tolist() == [0.0, 1.0]  # agent 2 (1 m) first
    assert out["neighbours"][0, 1, :2].tolist() == [2.0, 0.0]
    assert out["neighbours"][0, 2].tolist() == [0.0, 0.0, 0.0, 0.0]


def test_rewards_sum_to_the_normalised_decrease_of_the_error() -> None:
    env = CoverageEnv("paper", ["simulation.duration=40"])
    env.reset(seed=2)
    e0 = env.sim.error  # type: ignore[union-attr]
    total = 0.0
    while env.agents:
        _, rew, *_ = env.step(expert_actions(env))
        total += rew["agent_0"]
    e_t = env.sim.error  # type: ignore[union-attr]
    assert total == pytest.approx((e0 - e_t) / e0, abs=1e-12)
    assert 0.0 < total < 1.0


def test_credit_and_guard_penalty_shape_each_agents_reward() -> None:
    env = CoverageEnv("crowded", ["simulation.duration=2"], credit=1.0, guard_penalty=0.5)
    plain = CoverageEnv("crowded", ["simulation.duration=2"])
    env.reset(seed=0)
    plain.reset(seed=0)
    hit = False
    while env.agents:
        acts = {a: env.action_space(a).high.copy() for a in env.agents}
        _, rew, _, _, info = env.step(acts)
        _, base, *_ = plain.step(acts)
        for a in rew:
            extra = rew[a] - base[a]
            if info[a]["guarded"]:
                hit = True
            assert extra > -0.5 - 1e-12 if info[a]["guarded"] else extra >= -1e-15
    assert hit


def test_bad_actions_are_refused_with_the_world_unchanged() -> None:
    env = CoverageEnv("paper", ["simulation.duration=1"])
    env.reset(seed=0)
    sim = env.sim
    assert sim is not None
    poses, q, k = sim.poses.copy(), sim.q_total.copy(), sim.step_index
    good = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    for bad, match in [
        ({**good, "agent_0": np.array([np.nan, 0.0])}, "agent_0.*not finite.*Box"),
        ({**good, "agent_1": np.array([99.0, 0.0])}, "agent_1.*outside Box"),
        ({**good, "agent_2": np.zeros(3)}, r"agent_2.*shape \(3,\)"),
        ({**good, "agent_9": np.zeros(2)}, "unknown agent 'agent_9'"),
        ({k_: v for k_, v in good.items() if k_ != "agent_3"}, "no action for agent_3"),
        ({**good, "agent_0": "fast"}, "agent_0.*not numeric"),
    ]:
        with pytest.raises(ValueError, match=match):
            env.step(bad)
        assert env.sim is sim and sim.step_index == k
        assert np.array_equal(sim.poses, poses) and np.array_equal(sim.q_total, q)
    clipped = CoverageEnv("paper", ["simulation.duration=1"], clip_actions=True)
    clipped.reset(seed=0)
    clipped.step({**good, "agent_1": np.array([99.0, 0.0])})


def test_bad_options_are_refused(small: list[str]) -> None:
    for kwargs, match in [
        ({"window_half": 0}, "window_half"),
        ({"window_res": -1.0}, "window_res"),
        ({"max_neighbours": -1}, "max_neighbours"),
        ({"target": 1.5}, "target"),
        ({"render_mode": "human"}, "render_mode"),
    ]:
        with pytest.raises(ValueError, match=match):
            CoverageEnv("paper", ["simulation.duration=1"], **kwargs)
    with pytest.raises(ValueError, match="learner"):
        SingleAgentEnv("paper", small, learner=5)


def test_residual_mode_with_zero_residual_follows_the_paper_law_in_coverage(
    small: list[str],
) -> None:
    """Away from others (no avoidance), zero residual is the paper's own step."""
    ov = [*small, "simulation.duration=1", "supervisor.enabled=false"]
    ref = Simulation(load_scenario("paper", ov), 0)
    ref.run()
    env = CoverageEnv("paper", ov, residual=True)
    env.reset(seed=0)
    while env.agents:
        env.step({a: np.zeros(2, dtype=np.float32) for a in env.agents})
    assert np.array_equal(env.sim.poses, ref.poses)  # type: ignore[union-attr]


def test_render_is_an_rgb_array() -> None:
    env = CoverageEnv("obstacles", ["simulation.duration=1"], render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img is not None and img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    assert CoverageEnv("paper", ["simulation.duration=1"]).render() is None
    assert env.state().shape == env.state_space.shape


POLICY_MODULE = textwrap.dedent(
    """
    import numpy as np

    def act(obs):
        m = obs["map"][0]
        half = m.shape[0] // 2
        ahead = float(m[:, half + 1:].sum() - m[:, :half].sum())
        left = float(m[half + 1:, :].sum() - m[:half, :].sum())
        return np.array([0.05 * ahead, 0.02 * left - 0.3 * obs["mask"].sum()])
    """
)


@pytest.fixture
def tiny_policy(tmp_path, monkeypatch):  # type: ignore[no-untyped-def]
    (tmp_path / "tiny_learned.py").write_text(POLICY_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "tiny_learned:act"
    sys.modules.pop("tiny_learned", None)


@pytest.mark.parametrize("memory", ["shared", "own"])
def test_the_learned_policy_in_anisocov_run_equals_the_env(tiny_policy, tmp_path, memory) -> None:
    import tiny_learned  # type: ignore[import-not-found]

    from anisocov.cli import main
    from anisocov.sim.result import load_result

    ov = ["simulation.duration=8", f"coverage.memory={memory}"]
    out = tmp_path / "run"
    args = ["run", "crowded", "--out", str(out), "--no-figures", "--quiet", "--seed", "3"]
    sets = ["--set", "policy.name=learned", "--set", f"policy.learned.model={tiny_policy}"]
    assert main([*args, *sets, "--set", ov[0], "--set", ov[1], "--trust-code"]) == 0
    ds = load_result(out / "result.nc")
    env = CoverageEnv("crowded", ov, clip_actions=True)
    obs, _ = env.reset(seed=3)
    while env.agents:
        obs, *_ = env.step({a: tiny_learned.act(obs[a]) for a in env.agents})
    sim = env.sim
    assert sim is not None
    assert np.abs(sim.poses[:, :2] - sim.setup.initial_poses[:, :2]).max() > 1.0  # it drove
    assert np.array_equal(np.asarray(ds["pos_x"].values[-1]), sim.poses[:, 0])
    assert np.array_equal(np.asarray(ds["pos_y"].values[-1]), sim.poses[:, 1])
    ny, nx = sim.setup.grid.ny, sim.setup.grid.nx
    q_final = np.asarray(ds["final_coverage"].values)
    assert np.array_equal(q_final.reshape(ny, nx), sim.q_total.reshape(ny, nx))


def test_a_normalised_learned_policy_in_anisocov_run_equals_the_normalised_env(
    tiny_policy, tmp_path
) -> None:
    """`[policy.learned] normalized_actions = true` deploys a model of an env made with
    normalize_actions=True: the same callable gives the same world in both, bit for bit (the
    callable's outputs exceed [-1, 1] at times, so the clipping is exercised too)."""
    import tiny_learned  # type: ignore[import-not-found]

    from anisocov.cli import main
    from anisocov.sim.result import load_result

    ov = ["simulation.duration=8"]
    out = tmp_path / "run"
    args = ["run", "crowded", "--out", str(out), "--no-figures", "--quiet", "--seed", "3"]
    sets = ["--set", "policy.name=learned", "--set", f"policy.learned.model={tiny_policy}",
            "--set", "policy.learned.normalized_actions=true"]  # fmt: skip
    assert main([*args, *sets, "--set", ov[0], "--trust-code"]) == 0
    ds = load_result(out / "result.nc")
    env = CoverageEnv("crowded", ov, clip_actions=True, normalize_actions=True)
    obs, _ = env.reset(seed=3)
    clipped = 0
    while env.agents:
        acts = {a: tiny_learned.act(obs[a]) for a in env.agents}
        clipped += sum(int(np.any(np.abs(v) > 1.0)) for v in acts.values())
        obs, *_ = env.step(acts)
    sim = env.sim
    assert sim is not None and clipped > 0
    assert np.array_equal(np.asarray(ds["pos_x"].values[-1]), sim.poses[:, 0])
    assert np.array_equal(np.asarray(ds["pos_y"].values[-1]), sim.poses[:, 1])
    plain = tmp_path / "plain"
    assert main([*args[:2], "--out", str(plain), *args[4:], *sets[:4], "--set", ov[0],
                 "--trust-code"]) == 0  # fmt: skip
    # physical units: the same callable drives differently (its numbers are m/s, rad/s there)
    assert not np.array_equal(load_result(plain / "result.nc")["pos_x"].values[-1], sim.poses[:, 0])


def test_the_learned_policy_without_a_model_is_the_shipped_network() -> None:
    """Issue 30: no model means the shipped weights (data, no --trust-code); a model that
    names nothing is still refused."""
    from anisocov.config.sections import ScenarioError

    scn = load_scenario("paper", ["policy.name=learned", "simulation.duration=1"])
    assert Simulation(scn, 0).policy.net is not None  # type: ignore[attr-defined]
    with pytest.raises(ScenarioError, match="neither 'module:function' nor an existing file"):
        load_scenario("paper", ["policy.name=learned", "policy.learned.model=nothing"])
    with pytest.raises(ScenarioError, match="did you mean 'model'"):
        load_scenario("paper", ["policy.name=learned", "policy.learned.modle=x:y"])


def test_with_own_memory_the_window_reads_the_agents_own_level() -> None:
    from anisocov.policies.observation import deficit_windows

    env = CoverageEnv("crowded", ["simulation.duration=3", "coverage.memory=own"])
    env.reset(seed=0)
    while env.agents:
        env.step(expert_actions(env))
    sim = env.sim
    assert sim is not None and sim.q_own is not None
    got = env.observe_all()["map"]
    su = sim.setup
    own = deficit_windows(sim.poses, sim.q_own, su.c_star_field, su.grid, env.obs_spec)
    shared = deficit_windows(sim.poses, sim.q_total, su.c_star_field, su.grid, env.obs_spec)
    assert np.array_equal(got, own)
    assert not np.array_equal(got[:, 0], shared[:, 0])  # the others' deposits are not seen
