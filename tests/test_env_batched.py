"""The batched vector environment (`env_batched.py`, issue 14): one world equals the loop
(`Simulation` hosting a policy that replays the same actions) bit for bit, the observation
kernel equals a NumPy computation written from the spec, Gymnasium's vector semantics
(next-step autoreset, seeding, shapes and dtypes, refused actions), and the shield."""

from __future__ import annotations

import math

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from anisocov.config.loading import load_scenario  # noqa: E402
from anisocov.env.batched import NOT_SUPPORTED, BatchedCoverageEnv  # noqa: E402
from anisocov.policies.base import Observation, Policy  # noqa: E402
from anisocov.sim.simulation import Simulation  # noqa: E402
from anisocov.world.setup import build_setup  # noqa: E402

BENCH = ["domain.cell=0.25"]  # the paper's world at the benchmark's resolution (4 agents, 15 m)


class ReplayPolicy(Policy):
    """Returns plan[step] (set by the test): the actions the batched world was given."""

    plan: np.ndarray = np.zeros((0, 0, 2))

    def nominal(self, obs: Observation) -> np.ndarray:
        return np.array(self.plan[obs.step], dtype=float)


def _towards_centre(env: BatchedCoverageEnv, rng: np.random.Generator) -> np.ndarray:
    """Random actions biased to drive every agent at speed toward the domain's centre, so that
    the agents meet and the guard has to limit them."""
    p = env.poses
    bearing = np.arctan2(7.5 - p[..., 1], 7.5 - p[..., 0])
    err = np.angle(np.exp(1j * (bearing - p[..., 2])))
    u = env.u_max * rng.uniform(0.5, 1.0, err.shape)
    w = np.clip(3.0 * err + rng.normal(0, 0.5, err.shape), -env.w_max, env.w_max)
    return np.stack([u, w], axis=-1).astype(np.float32)


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        ["simulation.dt=0.1"],
        ["safety.guard=false"],
        ["obstacles.circles=[{x = 7.5, y = 7.5, radius = 1.0}]", "occlusion.enabled=false"],
    ],
)
def test_one_world_equals_the_loop_replaying_its_actions(overrides: list[str]) -> None:
    """Same poses, Q and E as `Simulation` step for step (dt = 0.1: two sub-steps a step; an
    obstacle in the middle, where the agents are driven)."""
    over = [*BENCH, "simulation.duration=8.0", *overrides]
    env = BatchedCoverageEnv("paper", 1, overrides=over)
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    plan, poses, qs, errs, limited = [], [env.poses[0]], [env.coverage[0].ravel()], [], []
    errs.append(env.error[0])
    for _ in range(env.n_steps):
        a = _towards_centre(env, rng)
        _, _, _, trunc, info = env.step(a)
        plan.append(a[0])
        poses.append(env.poses[0])
        qs.append(env.coverage[0].ravel())
        errs.append(env.error[0])
        limited.append(info["guard_limited"][0].any())
    assert trunc[0]
    if "safety.guard=false" not in overrides:
        assert sum(limited) >= 10  # the guard limited in many steps
    name = f"{__name__}:ReplayPolicy"
    scn = load_scenario("paper", [*over, f"policy.name={name}"])
    sim = Simulation(scn, seed=5, trust_code=True)
    assert isinstance(sim.policy, ReplayPolicy)
    sim.policy.plan = np.array(plan, dtype=np.float64)
    seen = []

    def check(s: Simulation) -> None:
        k = s.step_index
        if k > env.n_steps or k in seen:
            return
        seen.append(k)
        np.testing.assert_array_equal(s.poses, poses[k])
        np.testing.assert_array_equal(s.q_total, qs[k])
        assert s.error == errs[k]

    check(sim)
    sim.run(progress=check, every=1)
    assert seen == list(range(env.n_steps + 1))  # every step compared


def _replay(scn_over: list[str], seed: int, plan: list[np.ndarray]) -> list[tuple]:
    """(poses, Q, E) of `Simulation(seed)` at steps 0..len(plan) with a policy that replays
    plan[step] (N, 2): the single-world reference."""
    scn = load_scenario("paper", [*scn_over, f"policy.name={__name__}:ReplayPolicy"])
    sim = Simulation(scn, seed=seed, trust_code=True)
    assert isinstance(sim.policy, ReplayPolicy)
    sim.policy.plan = np.array(plan, dtype=np.float64)
    states: dict[int, tuple] = {}

    def record(s: Simulation) -> None:
        if s.step_index <= len(plan) and s.step_index not in states:
            states[s.step_index] = (s.poses.copy(), s.q_total.copy(), s.error)

    record(sim)
    sim.run(progress=record, every=1)
    return [states[k] for k in range(len(plan) + 1)]


@pytest.mark.parametrize("parallel", [False, True])
def test_a_batch_on_random_actions_equals_the_loop_world_by_world(parallel: bool) -> None:
    """Four worlds stepped together (one compiled call a step, serial or over the cores) on
    random actions from the action space: each world's poses, Q and E are those of the loop
    replaying its actions from `build_setup(seed + k)`, bit for bit, and its reward is the
    loop's (E(t) - E(t + dt)) / E(0)."""
    over = [*BENCH, "obstacles.circles=[{x = 4.0, y = 9.0, radius = 1.5}]"]
    over += ["occlusion.enabled=false", "simulation.duration=1.25"]  # 25 steps
    env = BatchedCoverageEnv("paper", 4, overrides=over, parallel=parallel)
    env.reset(seed=21)
    env.action_space.seed(3)
    steps = env.n_steps
    assert steps == 25
    plans: list[list[np.ndarray]] = [[] for _ in range(4)]
    got = [[(env.poses[k], env.coverage[k].ravel(), env.error[k])] for k in range(4)]
    rewards = []
    for _ in range(steps):
        a = env.action_space.sample()
        _, rew, term, trunc, _ = env.step(a)
        assert not term.any() and trunc.all() == (len(rewards) == steps - 1)
        rewards.append(rew)
        for k in range(4):
            plans[k].append(a[k])
            got[k].append((env.poses[k], env.coverage[k].ravel(), env.error[k]))
    for k in range(4):
        ref = _replay(over, 21 + k, plans[k])
        for t, ((p, q, e), (rp, rq, re_)) in enumerate(zip(got[k], ref, strict=True)):
            np.testing.assert_array_equal(p, rp, err_msg=f"world {k} step {t}")
            np.testing.assert_array_equal(q, rq, err_msg=f"world {k} step {t}")
            assert e == re_, (k, t)
        e0 = ref[0][2]
        loop_rewards = [(ref[t][2] - ref[t + 1][2]) / e0 for t in range(steps)]
        np.testing.assert_allclose([r[k] for r in rewards], loop_rewards, rtol=1e-12)


@pytest.mark.parametrize("alpha", [math.pi / 6, 0.7])
def test_sample_flat_equals_the_loops_sampler(alpha: float) -> None:
    """`sample_flat` (the env's sampler: S only, candidates listed flat) gives the cells and
    the S of `kernels.coverage.sample_one` (the loop's) bit for bit: random poses on and off
    a 15 m grid with holes in D (headings with an edge vertical among them: where the rows
    are narrowed), alpha = 30 deg (the vectorised path) and 0.7 rad (past ALPHA_ROWS_MAX: the
    exact path), a candidate list too short (the fallback) and a sample buffer too small (-1
    from both)."""
    from anisocov.kernels.coverage import sample_one
    from anisocov.kernels.env_batched import candidate_count, sample_flat

    rng = np.random.default_rng(7)
    nx = ny = 60
    cell, radius = 0.25, 6.0
    dom = rng.random(nx * ny) < 0.85
    cap = 900
    lc = candidate_count(radius, cell, nx, ny, cap)
    # headings whose sector edge is vertical (where the sector's rows are decided) first
    edges = [sign * math.pi / 2 + side * alpha for sign in (1, -1) for side in (1, -1)]
    for trial in range(600):
        pose = np.array([rng.uniform(-3, 18), rng.uniform(-3, 18), rng.uniform(-4, 4)])
        if trial < 40:
            pose[2] = edges[trial % 4] + (trial // 4 - 5) * 1e-12
        size = cap if trial % 10 else int(rng.integers(1, 200))  # some buffers too small
        short = lc if trial % 7 else int(rng.integers(1, 60))  # some lists too short
        idx, s, g = np.zeros(size, np.int32), np.zeros(size), np.zeros((3, size))
        k_ref = sample_one(pose, radius, alpha, 0.0, 0.0, cell, nx, ny, dom, idx, s, g)
        idx2, s2 = np.zeros(size, np.int32), np.zeros(size)
        cand = np.zeros((3, short))
        k = sample_flat(
            pose, radius, alpha, 0.0, 0.0, cell, nx, ny, dom, idx2, s2, cand[0], cand[1],
            np.zeros(short, np.int64), cand[2], np.zeros(short, np.bool_),
        )  # fmt: skip
        assert k == k_ref, (trial, pose)
        if k > 0:
            np.testing.assert_array_equal(idx2[:k], idx[:k])
            np.testing.assert_array_equal(s2[:k].view(np.int64), s[:k].view(np.int64))


def test_row_spans_are_the_loops_row_columns() -> None:
    """`row_spans` (every row of a sector in one branch-free loop) gives, row by row, the
    columns of `kernels.coverage.row_columns` (the loop's scan): random sectors, and sectors
    with an edge exactly horizontal (sin = 0: the branch that tests dy's sign)."""
    from anisocov.kernels.coverage import row_columns, sector_frame
    from anisocov.kernels.env_batched import row_spans

    rng = np.random.default_rng(11)
    alpha, radius, cell, nx, ny = math.pi / 6, 6.0, 0.25, 60, 60
    flat = [alpha, -alpha, math.pi + alpha, math.pi - alpha]  # th - alpha or th + alpha = 0, pi
    for trial in range(400):
        th = flat[trial % 4] if trial < 40 else rng.uniform(-4, 4)
        px, py = rng.uniform(-3, 18), rng.uniform(-3, 18)
        frame = sector_frame(py, th, radius, alpha, 0.0, cell, ny)
        e1x, e1y, e2x, e2y, r2, _, lo, hi = frame[2:]
        spans = np.zeros((2, max(hi - lo + 1, 0)), dtype=np.int64)
        row_spans(px, py, r2, e1x, e1y, e2x, e2y, 0.0, 0.0, cell, nx, lo, spans)
        for row in range(lo, hi + 1):
            dy = (row + 0.5) * cell - py
            want = row_columns(px, dy, r2, e1x, e1y, e2x, e2y, 0.0, cell, nx)
            assert tuple(spans[:, row - lo]) == want, (trial, row)


def test_seeded_worlds_are_build_setups_worlds_and_episodes_move_on() -> None:
    over = [*BENCH, "obstacles.random_count=2", "occlusion.enabled=false"]
    env = BatchedCoverageEnv("paper", 3, overrides=over)
    env.reset(seed=11)
    scn = env.scenario
    for k in range(3):
        su = build_setup(scn, seed=11 + k)
        np.testing.assert_array_equal(env.poses[k], su.initial_poses)
        np.testing.assert_array_equal(env._obstacles[k], su.obstacles)
        np.testing.assert_array_equal(env._dom[k], su.grid.in_domain.ravel())
    env.reset()  # the next episode of world k: 11 + k + 3
    for k in range(3):
        np.testing.assert_array_equal(env.poses[k], build_setup(scn, 11 + k + 3).initial_poses)
    fresh = BatchedCoverageEnv("paper", 2, overrides=BENCH)
    fresh.reset()  # no seed at all: the scenario's seed
    np.testing.assert_array_equal(fresh.poses[1], build_setup(fresh.scenario, 1).initial_poses)


def _run(env: BatchedCoverageEnv, steps: int, seed: int) -> list:
    out = [env.reset(seed=seed)]
    env.action_space.seed(seed)
    for _ in range(steps):
        out.append(env.step(env.action_space.sample()))
    return out


def _equal(a: object, b: object) -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys()
        for k in a:
            _equal(a[k], b[k])
    elif isinstance(a, tuple | list):
        assert isinstance(b, tuple | list) and len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _equal(x, y)
    else:
        np.testing.assert_array_equal(a, b)


def test_determinism_shapes_dtypes_and_spaces() -> None:
    env = BatchedCoverageEnv("paper", 3, overrides=BENCH)
    first = _run(env, 6, seed=2)
    _equal(first, _run(BatchedCoverageEnv("paper", 3, overrides=BENCH), 6, seed=2))
    threads = BatchedCoverageEnv("paper", 3, overrides=BENCH, parallel=True)  # over the cores
    _equal(first, _run(threads, 6, seed=2))
    obs, info = first[0]
    assert env.observation_space.contains(obs) and env.single_observation_space.contains(
        {k: v[0] for k, v in obs.items()}
    )
    assert env.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    n, w = 4, 17
    assert env.single_action_space.shape == (n, 2) and env.action_space.shape == (3, n, 2)
    assert env.single_action_space.dtype == np.float32
    np.testing.assert_allclose(env.single_action_space.high[0], [3.20207, 2.0], rtol=1e-6)
    for obs, rew, term, trunc, info in first[1:]:
        assert env.observation_space.contains(obs)
        assert obs["map"].shape == (3, n, 2, w, w) and obs["map"].dtype == np.float32
        assert obs["self"].shape == (3, n, 2) and obs["self"].dtype == np.float32
        assert obs["neighbours"].shape == (3, n, 4, 4) and obs["mask"].dtype == np.int8
        assert rew.shape == (3,) and rew.dtype == np.float64 and np.all(np.isfinite(rew))
        assert term.shape == trunc.shape == (3,) and term.dtype == trunc.dtype == np.bool_
        assert info["agent_rewards"].shape == (3, n)
        np.testing.assert_allclose(rew, info["agent_rewards"].mean(axis=1))
        assert all(np.all(np.isfinite(v)) for v in obs.values())
    # the reward is the team's decrease of E over E(0): it sums to 1 - E(t) / E(0)
    total = sum(step[1] for step in first[1:])
    np.testing.assert_allclose(total, 1.0 - env.error / env._e0, rtol=1e-9)


def test_next_step_autoreset_at_truncation() -> None:
    over = [*BENCH, "simulation.duration=0.5"]  # 10 steps
    env = BatchedCoverageEnv("paper", 2, overrides=over)
    env.reset(seed=4)
    a = np.zeros((2, 4, 2), dtype=np.float32)
    a[..., 0] = 1.0
    for t in range(10):
        _, rew, term, trunc, _ = env.step(a)
        assert not term.any() and trunc.all() == (t == 9)
    a_nan = np.full_like(a, np.nan)  # the ended worlds' actions are ignored, not checked
    obs, rew, term, trunc, info = env.step(a_nan)
    assert not term.any() and not trunc.any() and np.all(rew == 0.0)
    fresh = BatchedCoverageEnv("paper", 2, overrides=over)
    obs0, _ = fresh.reset(seed=4 + 2)  # episode 1 of world k is seed 4 + k + 2
    _equal(obs, obs0)
    np.testing.assert_array_equal(env.poses, fresh.poses)
    assert np.all(env.coverage == 0.0)
    assert list(info["seed"]) == [6, 7]


def test_next_step_autoreset_at_termination_resets_only_that_world() -> None:
    env = BatchedCoverageEnv("paper", 2, overrides=BENCH, target=2e-3)
    env.reset(seed=0)
    a = np.zeros((2, 4, 2), dtype=np.float32)
    a[1, :, 1] = 1.0  # world 1 turns on the spot, world 0 stands still
    for _ in range(400):
        _, _, term, trunc, info = env.step(a)
        if term.any():
            break
    assert term.any() and not trunc.any()
    ended = int(np.flatnonzero(term)[0])
    assert info["covered_fraction"][ended] >= 2e-3
    other = 1 - ended
    before = env.poses[other]
    steps_other = env._steps[other]
    obs, rew, term2, _, _ = env.step(a)
    assert rew[ended] == 0.0 and not term2[ended]
    restart = build_setup(env.scenario, ended + 2).initial_poses  # seed 0 + k + B
    np.testing.assert_array_equal(env.poses[ended], restart)
    assert np.all(obs["self"][ended] == 0.0) and np.all(env.coverage[ended] == 0.0)
    if not term[other]:  # the other world stepped on
        assert env._steps[other] == steps_other + 1
        assert not np.array_equal(env.poses[other], before) or np.all(a[other] == 0)


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ("shape", r"must have shape \(2, 4, 2\)"),
        ("nan", r"world 1, agent_2: action \[nan, 0.0\] .* is not finite: allowed u in"),
        ("box", r"world 0, agent_3: action \[0.0, 2.5\] .* outside the space: allowed .*omega"),
    ],
)
def test_bad_actions_are_refused_and_change_nothing(bad: str, match: str) -> None:
    env = BatchedCoverageEnv("paper", 2, overrides=BENCH)
    env.reset(seed=1)
    env.step(np.zeros((2, 4, 2), dtype=np.float32))
    state = (env.poses, env.coverage, env.error, env._steps.copy(), env._applied.copy())
    a = np.zeros((2, 4, 2), dtype=np.float32)
    if bad == "shape":
        a = a[:, :3]
    elif bad == "nan":
        a[1, 2, 0] = np.nan
    else:
        a[0, 3, 1] = 2.5
    with pytest.raises(ValueError, match=match):
        env.step(a)
    _equal(state, (env.poses, env.coverage, env.error, env._steps, env._applied))
    if bad == "box":  # asked for: clipped into the box instead
        clipped = BatchedCoverageEnv("paper", 2, overrides=BENCH, clip_actions=True)
        clipped.reset(seed=1)
        clipped.step(np.zeros((2, 4, 2), dtype=np.float32))
        clipped.step(a)
        assert clipped._applied[0, 3, 1] == pytest.approx(2.0)


@pytest.mark.parametrize(
    "over",
    [
        ["coverage.memory=own"],
        ["obstacles.random_count=1"],  # occlusion on by default with obstacles
        ["faults.pose_noise_xy=0.1"],
        ["domain.holes=[[[5, 5], [8, 5], [8, 8], [5, 8]]]"],
        ["agents.count=49"],
    ],
)
def test_unsupported_scenarios_are_refused_with_one_message(over: list[str]) -> None:
    with pytest.raises(ValueError, match="the batched environment supports"):
        BatchedCoverageEnv("paper", 2, overrides=[*BENCH, *over])
    assert NOT_SUPPORTED.startswith("the batched environment supports")


# ------------------------------------------------------------------------ observations


def _reference_observation(
    pose: np.ndarray, others: np.ndarray, q: np.ndarray, dom: np.ndarray, cell: float,
    half: int, res: float, radius: float, kmax: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """The spec, in NumPy: window map (2, W, W), neighbours (K, 4), mask (K,)."""
    x, y, th = pose
    hv = np.array([math.cos(th), math.sin(th)])
    nv = np.array([-math.sin(th), math.cos(th)])
    ny, nx = q.shape
    w = 2 * half + 1
    out = np.zeros((2, w, w), dtype=np.float32)
    for b in range(-half, half + 1):
        for a in range(-half, half + 1):
            p = np.array([x, y]) + a * res * hv + b * res * nv
            col, row = math.floor(p[0] / cell), math.floor(p[1] / cell)
            if 0 <= col < nx and 0 <= row < ny and dom[row, col]:
                out[0, b + half, a + half] = max(1.0 - q[row, col], 0.0)
                out[1, b + half, a + half] = 1.0
    d = np.hypot(others[:, 0] - x, others[:, 1] - y)
    keep = [j for j in np.lexsort((np.arange(len(d)), d)) if d[j] < radius][:kmax]
    nb = np.zeros((kmax, 4), dtype=np.float32)
    mask = np.zeros(kmax, dtype=np.int8)
    for m, j in enumerate(keep):
        rel = others[j, :2] - pose[:2]
        nb[m] = [rel @ hv, rel @ nv, math.cos(others[j, 2] - th), math.sin(others[j, 2] - th)]
        mask[m] = 1
    return out, nb, mask


def test_observation_kernel_equals_the_spec_in_numpy() -> None:
    poses = "[[5.13, 6.07, 0.7], [7.41, 8.23, 2.5], [2.33, 11.91, -2.0], [1.07, 7.52, 3.1]]"
    over = [*BENCH, f"agents.poses={poses}", "safety.guard=false"]
    env = BatchedCoverageEnv("paper", 1, overrides=over, max_neighbours=2)
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(30):
        obs, *_ = env.step((rng.uniform(-1, 1, (1, 4, 2)) * [0.5, 0.5]).astype(np.float32))
    p, q = env.poses[0], env.coverage[0]
    dom = env._dom[0].reshape(q.shape)
    assert 0.0 < q.max() and np.any(obs["mask"][0] == 1) and np.any(obs["map"][0, :, 1] == 0)
    for i in range(4):
        others = np.delete(p, i, axis=0)
        m, nbr, mask = _reference_observation(p[i], others, q, dom, 0.25, 8, 0.75, 6.0, 2)
        np.testing.assert_array_equal(obs["map"][0, i], m)
        np.testing.assert_array_equal(obs["mask"][0, i], mask)
        np.testing.assert_allclose(obs["neighbours"][0, i], nbr, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(obs["self"][0], env._applied[0].astype(np.float32))


def test_observation_frame_convention_by_hand() -> None:
    """Agent 0 at (7.5, 7.5) facing +y: a neighbour 4 m ahead is (dx, dy) = (4, 0); one 4.5 m
    to the west is on its left, (0, 4.5); its window's forward column ends past y = 15 only
    beyond 7.5 m, and its left rows leave D past x = 0 only beyond 7.5 m."""
    poses = "[[7.5, 7.5, 1.5707963267948966], [7.5, 11.5, 0.0], [3.0, 7.5, 3.14159], [14, 1, 0]]"
    over = [*BENCH, f"agents.poses={poses}"]
    env = BatchedCoverageEnv("paper", 1, overrides=over, window_half=4, window_res=2.0)
    obs, _ = env.reset(seed=0)
    nbr, mask = obs["neighbours"][0, 0], obs["mask"][0, 0]
    assert list(mask) == [1, 1, 0, 0]
    np.testing.assert_allclose(nbr[0], [4.0, 0.0, 0.0, -1.0], atol=1e-6)  # heading 0 - pi/2
    np.testing.assert_allclose(nbr[1], [0.0, 4.5, 0.0, 1.0], atol=1e-5)  # pi - pi/2
    inside = obs["map"][0, 0, 1]  # [b + half, a + half]: rows left-right, columns forward
    assert inside[4, 8] == 0.0 and inside[4, 7] == 1.0  # ahead: y = 15.5 out, 13.5 in
    assert inside[8, 4] == 0.0 and inside[7, 4] == 1.0  # left (west): x = -0.5 out, 1.5 in
    assert np.all(obs["map"][0, 0, 0] == inside)  # Q = 0: the deficit is C* = 1 on D


# ------------------------------------------------------------------------------ shield


@settings(max_examples=8, deadline=None)
@given(
    seed=st.integers(0, 1000),
    dt=st.sampled_from([0.05, 0.1]),
    style=st.sampled_from(["charge", "walls", "random"]),
)
def test_shield_holds_under_adversarial_actions(seed: int, dt: float, style: str) -> None:
    env = BatchedCoverageEnv("paper", 3, overrides=[*BENCH, f"simulation.dt={dt}"])
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    r = env.setup.avoidance.safety_radius
    for _ in range(120):
        p = env.poses
        if style == "charge":  # every agent at full speed toward its nearest other
            d = p[:, None, :, :2] - p[:, :, None, :2]
            dist = np.hypot(d[..., 0], d[..., 1]) + np.eye(4) * 1e9
            j = dist.argmin(axis=-1)
            tgt = np.take_along_axis(p[..., :2], j[..., None], axis=1)
            bearing = np.arctan2(tgt[..., 1] - p[..., 1], tgt[..., 0] - p[..., 0])
        elif style == "walls":  # toward the nearest wall
            bearing = np.where(p[..., 0] < 7.5, math.pi, 0.0)
        else:
            bearing = p[..., 2] + rng.uniform(-1, 1, p.shape[:2])
        err = np.angle(np.exp(1j * (bearing - p[..., 2])))
        a = np.stack([np.full(err.shape, env.u_max), np.clip(5 * err, -2, 2)], -1)
        env.step(a.astype(np.float32))
        p = env.poses
        d = np.hypot(*(p[:, :, None, :2] - p[:, None, :, :2]).transpose(3, 0, 1, 2))
        d += np.eye(4) * 1e9
        assert d.min() >= r
        assert np.all(p[..., :2] >= 0.0) and np.all(p[..., 0] <= 15.0) and np.all(p[..., 1] <= 15)
