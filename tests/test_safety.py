"""The discrete-time guard: no step ever ends with a pair within r, an agent within an
obstacle's clearance, or outside D (whatever u, omega and h), and it never limits moves away."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from anisocov.kernels import integrator as move_kernel
from anisocov.kernels import safety as guard_kernel
from anisocov.model.dynamics import unicycle_step
from anisocov.model.neighbours import nearest_distance
from anisocov.model.safety import GuardDomain, guard_tree, guard_velocities, obstacle_gaps


def _compiled(poses, u, w, h, r, domain):  # type: ignore[no-untyped-def]
    return guard_kernel.guard(poses, u, w, h, r, domain.packed)


GUARDS = pytest.mark.parametrize(
    "guard",
    [guard_velocities, _compiled, guard_tree],
    ids=["numpy", "compiled", "compiled-tree"],
)

R_SAFE = 3.0
W = H = 15.0
NO_OBS = np.zeros((0, 3))


def min_pair(poses: np.ndarray) -> float:
    d = np.hypot(poses[:, None, 0] - poses[None, :, 0], poses[:, None, 1] - poses[None, :, 1])
    d[np.diag_indices(len(poses))] = np.inf
    return float(d.min())


@GUARDS
def test_head_on_pair_stops_at_r(guard):
    poses = np.array([[5.0, 7.0, 0.0], [8.5, 7.0, math.pi]])  # 3.5 m apart, facing
    u = np.array([35.0, 35.0])
    w = np.zeros(2)
    safe, _, _ = guard(poses, u, w, 0.05, R_SAFE, GuardDomain.of(W, H, NO_OBS, 1.0))
    new = unicycle_step(poses, safe, w, 0.05)
    assert min_pair(new) >= R_SAFE - 1e-9
    assert np.all(np.abs(safe) < 35.0)  # both were slowed
    assert min_pair(unicycle_step(poses, u, w, 0.05)) < R_SAFE  # unguarded they would collide


@GUARDS
def test_moving_away_is_not_limited(guard):
    poses = np.array([[5.0, 7.0, math.pi], [8.1, 7.0, 0.0]])  # 3.1 m apart, back to back
    u = np.array([2.0, 2.0])
    safe, _, _ = guard(poses, u, np.zeros(2), 0.05, R_SAFE, GuardDomain.of(W, H, NO_OBS, 1.0))
    np.testing.assert_array_equal(safe, u)


@GUARDS
def test_walls_and_obstacles(guard):
    obstacles = np.array([[7.5, 7.5, 1.0]])
    poses = np.array([[14.9, 3.0, 0.0], [5.6, 7.5, 0.0], [1.0, 12.0, math.pi / 2]])
    u = np.array([5.0, 5.0, 1.0])
    safe, _, _ = guard(poses, u, np.zeros(3), 0.1, R_SAFE, GuardDomain.of(W, H, obstacles, 0.5))
    new = unicycle_step(poses, safe, np.zeros(3), 0.1)
    assert new[0, 0] <= W  # stopped at the wall
    gap = math.hypot(new[1, 0] - 7.5, new[1, 1] - 7.5) - 1.0
    assert gap >= 0.5 - 1e-9  # stopped at the clearance
    assert safe[2] == 1.0  # free agent untouched


@GUARDS
@settings(max_examples=300, deadline=None)
@example(seed=11588, n=2, speed=1.0, h=0.05)  # the placement loop ends with no agent (was flaky)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 12),
    speed=st.floats(0.1, 80.0),
    h=st.floats(1e-3, 0.2),
)
def test_guard_property(guard, seed, n, speed, h):
    """Random feasible configurations and arbitrary commands: every guarded step is safe."""
    rng = np.random.default_rng(seed)
    obstacles = np.array([[4.0, 4.0, 1.0], [11.0, 10.0, 1.5]])
    clearance = 0.5
    pts: list[np.ndarray] = []
    while len(pts) < n:
        p = rng.uniform(0.0, 15.0, 2)
        if all(np.hypot(*(p - q)) > R_SAFE for q in pts) and np.all(
            np.hypot(p[0] - obstacles[:, 0], p[1] - obstacles[:, 1]) - obstacles[:, 2] > clearance
        ):
            pts.append(p)
        if len(pts) < n and rng.random() < 0.001:
            break
    # reshape: the placement loop may stop early with fewer agents, even none (N = 0 is valid)
    xy = np.array(pts, dtype=float).reshape(-1, 2)
    poses = np.column_stack([xy, rng.uniform(-math.pi, math.pi, len(pts))])
    for _ in range(5):
        u = rng.uniform(-speed, speed, len(pts))
        w = rng.uniform(-3, 3, len(pts))
        safe, _, _ = guard(poses, u, w, h, R_SAFE, GuardDomain.of(W, H, obstacles, clearance))
        assert np.all(np.abs(safe) <= np.abs(u) + 1e-12)
        assert np.all(np.sign(safe) * np.sign(u) >= 0)
        poses = unicycle_step(poses, safe, w, h)
        if len(pts) > 1:
            assert min_pair(poses) >= R_SAFE - 1e-9
        gaps = (
            np.hypot(
                poses[:, None, 0] - obstacles[None, :, 0], poses[:, None, 1] - obstacles[None, :, 1]
            )
            - obstacles[None, :, 2]
        )
        assert gaps.min(initial=math.inf) >= clearance - 1e-9
        assert np.all((poses[:, :2] >= 0) & (poses[:, :2] <= 15.0))


def test_compiled_guard_equals_reference():
    """kernels.safety.guard (all pairs) and safety.guard_tree (pairs from the k-d tree) are
    safety.guard_velocities compiled: the same scaled speeds, the same
    braked-by-a-pair flags and the same poses, on crowded random teams with obstacles, walls
    and speeds large enough that the verification loop has to stop agents."""
    rng = np.random.default_rng(11)
    obstacles = np.array([[4.0, 4.0, 1.0], [11.0, 10.0, 1.5]])
    acted = 0
    for trial in range(300):
        n = int(rng.integers(1, 10))
        poses = np.column_stack([rng.uniform(0, 15, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
        u = rng.uniform(-40, 40, n) * (rng.random(n) < 0.9)
        w = rng.uniform(-3, 3, n) * (rng.random(n) < 0.8)
        obs = obstacles if trial % 2 else NO_OBS
        ref = guard_velocities(poses, u, w, 0.05, R_SAFE, GuardDomain.of(W, H, obs, 0.5))
        for fast in (_compiled, guard_tree):
            got = fast(poses, u, w, 0.05, R_SAFE, GuardDomain.of(W, H, obs, 0.5))
            np.testing.assert_allclose(got[0], ref[0], rtol=1e-12, atol=1e-12)
            np.testing.assert_array_equal(got[1], ref[1])
            np.testing.assert_allclose(got[2], ref[2], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            guard_kernel.unicycle(poses, u, w, 0.05), unicycle_step(poses, u, w, 0.05),
            rtol=1e-12, atol=1e-12,
        )  # fmt: skip
        acted += int(np.any(ref[0] != u))
        dmin, gmin, out = guard_kernel.safety_state(poses, GuardDomain.of(W, H, obs, 0.5).packed)
        assert dmin == pytest.approx(nearest_distance(poses[:, :2]), rel=1e-12)
        assert gmin == (obstacle_gaps(poses, obs).min() if obs.size else math.inf)
        assert not out  # all start inside D
    assert acted > 100  # the comparison exercised the limiting, not only free moves


def test_guarded_poses_are_the_arcs_of_the_guarded_speeds():
    """The compiled guard redoes only the arcs of the agents whose speed it changed (issue 27):
    its poses must still be, bit for bit, the whole team's unicycle at its scaled speeds (what
    it computed before, by construction), here where the limits and the verification rounds
    stop agents (crowds at up to 40 m/s, walls, obstacles)."""
    rng = np.random.default_rng(27)
    obstacles = np.array([[4.0, 4.0, 1.0], [11.0, 10.0, 1.5]])
    cut = 0
    for trial in range(300):
        n = int(rng.integers(2, 60))
        poses = np.column_stack([rng.uniform(0, 15, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
        u = rng.uniform(-40, 40, n) * (rng.random(n) < 0.9)
        w = rng.uniform(-3, 3, n) * (rng.random(n) < 0.8)
        domain = GuardDomain.of(W, H, obstacles if trial % 2 else NO_OBS, 0.5)
        for fast in (_compiled, guard_tree):
            safe, _, new = fast(poses, u, w, 0.05, R_SAFE, domain)
            assert np.array_equal(new, guard_kernel.unicycle(poses, safe, w, 0.05))
        cut += int(np.count_nonzero(safe != u) > 1)
    assert cut > 100


def test_plain_domain_path_gives_the_bits_of_the_full_one():
    """A rectangle without obstacles or polygons is packed as (width, height), and numba
    compiles the guard without its obstacle and polygon code for it (issue 27). On random
    crowded teams (speeds that make the limits and the verification rounds act, agents near
    and past the walls) the plain kernels must give exactly the bits of the 7-tuple kernels
    (the code as it was) for the guard, the guard given pairs, the guarded move with its
    books, the tree move and the safety state."""
    domain = GuardDomain.of(W, H, NO_OBS, 0.5)
    assert len(domain.packed) == 2 and len(domain.full) == 7
    assert len(GuardDomain.of(W, H, np.array([[4.0, 4.0, 1.0]]), 0.5).packed) == 7
    rng = np.random.default_rng(2027)
    cut = 0
    for _ in range(200):
        n = int(rng.integers(0, 12))
        poses = np.column_stack([rng.uniform(-1, 16, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
        u = rng.uniform(-40, 40, n) * (rng.random(n) < 0.9)
        w = rng.uniform(-3, 3, n) * (rng.random(n) < 0.8)
        results = []
        for packed in (domain.packed, domain.full):
            guarded = np.zeros(n, dtype=bool)
            length = np.zeros(n)
            pi_, pj_ = np.triu_indices(n, 1)
            results.append(
                (
                    guard_kernel.guard(poses, u, w, 0.05, R_SAFE, packed),
                    guard_kernel.guard_pairs(poses, u, w, 0.05, R_SAFE, packed, pi_, pj_),
                    move_kernel.guarded_move(poses, u, w, 0.05, R_SAFE, packed, guarded, length),
                    (guarded, length),
                    move_kernel.tree_move(
                        poses, u, w, 0.05, R_SAFE, packed, guarded.copy(), length.copy(), 4.0
                    ),
                    guard_kernel.safety_state(poses, packed),
                )
            )
        plain, full = results
        for a, b in zip(plain, full, strict=True):
            for x, y in zip(a, b, strict=True):
                assert np.array_equal(np.asarray(x), np.asarray(y))  # bit for bit (no NaN)
        cut += int(np.any(full[0][0] != u))
    assert cut > 80  # the limits acted, not only free moves


def test_compiled_tree_guard_equals_reference_for_large_teams():
    """Beyond DENSE_MAX both take their pairs from the k-d tree: still the same results."""
    rng = np.random.default_rng(12)
    n = 150
    poses = np.column_stack([rng.uniform(0, 60, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
    u = rng.uniform(-40, 40, n)
    w = rng.uniform(-3, 3, n)
    ref = guard_velocities(poses, u, w, 0.05, R_SAFE, GuardDomain.of(60.0, 60.0, NO_OBS, 0.5))
    got = guard_tree(poses, u, w, 0.05, R_SAFE, GuardDomain.of(60.0, 60.0, NO_OBS, 0.5))
    assert np.count_nonzero(ref[0] != u) > 20
    np.testing.assert_allclose(got[0], ref[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(got[1], ref[1])
    np.testing.assert_allclose(got[2], ref[2], rtol=1e-12, atol=1e-12)


@GUARDS
@pytest.mark.parametrize("n", [0, 1])
def test_guard_accepts_an_empty_or_single_agent_team(guard, n):
    """N = 0 and N = 1 are valid teams: the guard returns (N,) speeds, (N,) flags and (N, 3)
    poses (the property test's placement loop can end with either)."""
    poses = np.array([[7.0, 7.0, 0.3]])[:n]
    u = np.full(n, 2.0)
    w = np.full(n, 0.5)
    safe, braked, new = guard(
        poses, u, w, 0.05, R_SAFE, GuardDomain.of(W, H, np.array([[4.0, 4.0, 1.0]]), 0.5)
    )
    assert safe.shape == braked.shape == (n,)
    assert new.shape == (n, 3)
    np.testing.assert_array_equal(safe, u)  # a lone free agent is not limited
    np.testing.assert_allclose(new, unicycle_step(poses, u, w, 0.05))


@pytest.mark.parametrize("step", [unicycle_step, guard_kernel.unicycle], ids=["numpy", "compiled"])
def test_unicycle_refuses_poses_without_a_heading(step):
    """(0, 2) poses (what np.array([]) stacked with headings gives) raise a clear ValueError
    instead of an IndexError deep in the arc formula."""
    with pytest.raises(ValueError, match=r"poses must have shape \(N, 3\)"):
        step(np.zeros((0, 2)), np.zeros(0), np.zeros(0), 0.1)
    with pytest.raises(ValueError, match=r"poses must have shape \(N, 3\)"):
        step(np.zeros((2, 3)), np.zeros(3), np.zeros(2), 0.1)
