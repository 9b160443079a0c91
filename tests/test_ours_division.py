"""`ours` under shared memory (issue 26, item 7): the division of the uncovered mass against a
k-d tree's nearest neighbours, its effect on a choice between two mirrored patches, and the
boundary weight against the closed-form distance to the walls and to an obstacle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from anisocov import load_scenario
from anisocov.policies.base import Observation, PolicyContext
from anisocov.policies.ours import OursPolicy
from anisocov.world.setup import build_setup

LIMITS = ["policy.max_speed=3.2", "policy.max_turn_rate=2.0"]


class SharedMemory:
    """One level for every agent (the team's broadcast Q)."""

    kind = "shared"

    def __init__(self, level: np.ndarray) -> None:
        self.q = level

    def level(self, i: int) -> np.ndarray:
        return self.q

    def shared(self) -> np.ndarray:
        return self.q

    def error(self) -> float:
        return 0.0

    def coverage_rate(self, pose: np.ndarray) -> float:
        return 0.0


def make_policy(extra: list[str], scenario: str = "paper") -> OursPolicy:
    scn = load_scenario(scenario, ["policy.name=ours", *LIMITS, *extra])
    su = build_setup(scn, 0)
    n = su.initial_poses.shape[0]
    return OursPolicy(PolicyContext(su, scn.simulation.dt, n, np.random.default_rng(0)))


def cell_centres(pol: OursPolicy, pad: int) -> tuple[np.ndarray, np.ndarray]:
    grid = pol.ctx.setup.grid
    xs = grid.x0 + (np.arange(-pad, grid.nx + pad) + 0.5) * grid.cell
    ys = grid.y0 + (np.arange(-pad, grid.ny + pad) + 0.5) * grid.cell
    return np.meshgrid(xs, ys)


def test_division_is_the_voronoi_partition_of_the_points_ahead():
    """Each (padded) cell goes to the active agent whose point `lead` ahead of it is nearest:
    the labels equal a k-d tree's nearest neighbour among those points; an inactive agent
    gets no cell."""
    pol = make_policy(["policy.ours.lead=1.5"])
    rng = np.random.default_rng(7)
    poses = np.column_stack([rng.uniform(1, 14, (4, 2)), rng.uniform(-math.pi, math.pi, 4)])
    active = np.array([True, True, False, True])
    label = pol.division(poses, active)
    ahead = poses[:, :2] + 1.5 * np.column_stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])])
    idx = np.flatnonzero(active)
    gx, gy = cell_centres(pol, 1)
    _, nearest = cKDTree(ahead[idx]).query(np.column_stack([gx.ravel(), gy.ravel()]))
    expect = idx[nearest].reshape(gx.shape)
    # a cell equidistant from two points may go either way: compare the others
    d = np.hypot(gx[..., None] - ahead[idx, 0], gy[..., None] - ahead[idx, 1])
    d.sort(axis=-1)
    clear = d[..., 1] - d[..., 0] > 1e-9
    np.testing.assert_array_equal(label[clear], expect[clear])
    assert not np.any(label == 2)


def patches(pol: OursPolicy, left: float, right: float) -> np.ndarray:
    """A level covered everywhere except two discs, of radius `left` at (10.5, 10.5) and of
    radius `right` at (10.5, 4.5): mirror images about the line y = 7.5."""
    gx, gy = cell_centres(pol, 0)
    level = np.ones(gx.shape)
    level[np.hypot(gx - 10.5, gy - 10.5) < left] = 0.0
    level[np.hypot(gx - 10.5, gy - 4.5) < right] = 0.0
    return level


@pytest.mark.parametrize("share", [0.5, 1.0])
def test_division_turns_an_agent_away_from_the_other_agents_region(share):
    """Agent 0 at (7.5, 7.5) heading east between two uncovered discs, the one on its right
    slightly larger: alone, it turns right (omega < 0). With agent 1 parked by the right disc
    (its point ahead is nearer to that disc than agent 0's), the right disc lies in agent 1's
    region and weighs `share`: at share = 0.5 agent 0 turns left, towards its own disc; at
    share = 1 (no division) it still turns right."""
    opts = [f"policy.ours.share={share}", "policy.ours.edge=0"]
    level = patches(make_policy(opts), 1.5, 1.6)
    poses = np.array([[7.5, 7.5, 0.0], [13.5, 3.0, math.pi], [2.0, 13.0, 0.0], [2.0, 2.0, 0.0]])
    far = poses.copy()
    far[1] = [13.0, 13.5, 0.0]  # north-east: the right disc is nearest to agent 0's point ahead
    n = poses.shape[0]

    def omega(p: np.ndarray) -> float:
        obs = Observation(0.0, 0, p, np.zeros((n, 3)), np.ones(n, bool), SharedMemory(level))
        return float(make_policy(opts).nominal(obs)[0, 1])  # a fresh policy: not blocked

    assert omega(far) < 0
    if share < 1:
        assert omega(poses) > 0
    else:
        assert omega(poses) < 0


def test_division_needs_shared_memory():
    """Under own memory the division is off (the law stays local): `divides` is False."""
    assert make_policy([]).divides
    assert not make_policy(['coverage.memory="own"']).divides
    assert not make_policy(["policy.ours.share=1"]).divides


def test_edge_weight_is_one_plus_edge_times_the_exponential_of_the_wall_distance():
    """In the 15 m square, w(p) = 1 + edge exp(-b / band) with b = min(x, 15 - x, y, 15 - y)
    the exact distance from the cell centre to the nearest wall."""
    pol = make_policy(["policy.ours.edge=8", "policy.ours.band=1"])
    w = pol.edge_weight()[1:-1, 1:-1]
    gx, gy = cell_centres(pol, 0)
    b = np.minimum.reduce([gx, 15.0 - gx, gy, 15.0 - gy])
    np.testing.assert_allclose(w, 1.0 + 8.0 * np.exp(-b / 1.0), rtol=1e-9)


def test_edge_weight_counts_an_obstacle_as_boundary():
    """Around a circular obstacle (centre c, radius 1 m) far from the walls, the distance the
    weight encodes, -band log((w - 1) / edge), is |p - c| - 1 to within a cell."""
    pol = make_policy(["obstacles.circles=[{x = 7.5, y = 7.5, radius = 1.0}]",
                       "policy.ours.edge=8", "policy.ours.band=0.5"])  # fmt: skip
    w = pol.edge_weight()[1:-1, 1:-1]
    gx, gy = cell_centres(pol, 0)
    r = np.hypot(gx - 7.5, gy - 7.5)
    ring = (r > 1.2) & (r < 3.0)
    b = -0.5 * np.log((w[ring] - 1.0) / 8.0)
    np.testing.assert_allclose(b, r[ring] - 1.0, atol=pol.ctx.setup.grid.cell)
