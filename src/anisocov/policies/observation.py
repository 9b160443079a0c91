"""What a learning agent observes and may do (docs/rl.md): the one home of the observation of
the learning environment (`env.CoverageEnv`) and of the `learned` policy, so that a policy
trained in the environment sees the same numbers when `anisocov run` hosts it.

Pure math on arrays (no loop, no optional imports). `agent_observations` is the reference the
batched twin (`env_batched`) is tested against.

Observation of agent i (all float32 but the mask):

- "map" (2, W, W), W = 2 half + 1: the egocentric window of the coverage deficit. Window cell
  (a, b), a, b in -half..half, at row b + half and column a + half, lies at
  p = q_i + a res h_i + b res n_i, h_i = (cos th_i, sin th_i) (forward), n_i = (-sin th_i,
  cos th_i) (left). Channel 0: max(C*(p) - Q(p), 0) of the grid cell containing p
  (col = floor((p_x - x0) / cell), row = floor((p_y - y0) / cell)), with the level agent i is
  given (Q, or its own Q_i); channel 1: 1 where that cell is in D, else 0 (outside the grid
  too); channel 0 is 0 where channel 1 is.
- "self" (2,): [u, omega] the agent drove over the last step (after limits and guard)
  [m/s, rad/s].
- "neighbours" (K, 4): the K nearest other agents at distance < R_i, nearest first (ties by
  index): [dx, dy] in the agent's frame [m] (along h_i, n_i) and [cos, sin] of the heading
  difference theta_j - theta_i; zero rows after the last.
- "mask" (K,) int8: 1 for a real neighbour row.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..config.scenario import Scenario
from ..model.coverage import Grid
from ..model.geometry import FloatArray
from ..world.limits import coverage_speed_bound, default_turn_limit

if TYPE_CHECKING:
    from .base import CoverageMemory

OBS_KEYS = ("map", "self", "neighbours", "mask")


@dataclass(frozen=True, slots=True)
class ObsSpec:
    """The observation's shape: window_half (W = 2 window_half + 1 cells a side),
    window_res: side of a window cell [m], max_neighbours: K."""

    window_half: int = 8
    window_res: float = 0.75
    max_neighbours: int = 4

    @property
    def width(self) -> int:
        return 2 * self.window_half + 1

    @classmethod
    def for_scenario(
        cls,
        scn: Scenario,
        window_half: int = 8,
        window_res: float | None = None,
        max_neighbours: int = 4,
    ) -> ObsSpec:
        """The spec with the defaults of docs/rl.md: window_res = R / window_half (the window
        spans +-R); ValueError for a bad value."""
        if isinstance(window_half, bool) or not isinstance(window_half, int) or window_half < 1:
            raise ValueError(f"window_half must be an integer >= 1, got {window_half!r}")
        if isinstance(max_neighbours, bool) or not isinstance(max_neighbours, int):
            raise ValueError(f"max_neighbours must be an integer >= 0, got {max_neighbours!r}")
        if max_neighbours < 0:
            raise ValueError(f"max_neighbours must be an integer >= 0, got {max_neighbours!r}")
        res = scn.sensing.radius / window_half if window_res is None else float(window_res)
        if not (np.isfinite(res) and res > 0):
            raise ValueError(f"window_res must be a finite number > 0 [m], got {window_res!r}")
        return cls(window_half, res, max_neighbours)


def action_bounds(scn: Scenario) -> tuple[float, float]:
    """(u_max [m/s], w_max [rad/s]) of the action space: `policy.max_speed` or the paper law's
    coverage speed bound (`limits.coverage_speed_bound`), `policy.max_turn_rate` or
    `limits.default_turn_limit`."""
    pol = scn.policy
    u_max = pol.max_speed if pol.max_speed is not None else coverage_speed_bound(scn)
    w_max = pol.max_turn_rate if pol.max_turn_rate is not None else default_turn_limit(scn)
    return float(u_max), float(w_max)


def window_points(poses: FloatArray, spec: ObsSpec) -> FloatArray:
    """(N, W, W, 2) world points of every agent's window cells, [row b + half, col a + half]."""
    k = np.arange(-spec.window_half, spec.window_half + 1, dtype=float) * spec.window_res
    bb, aa = np.meshgrid(k, k, indexing="ij")  # row index: b (left), column index: a (forward)
    c = np.cos(poses[:, 2])[:, None, None]
    s = np.sin(poses[:, 2])[:, None, None]
    px = poses[:, 0][:, None, None] + aa * c - bb * s
    py = poses[:, 1][:, None, None] + aa * s + bb * c
    return np.stack([px, py], axis=-1)


def deficit_windows(
    poses: FloatArray, level: FloatArray, c_star: float | FloatArray, grid: Grid, spec: ObsSpec
) -> FloatArray:
    """(N, 2, W, W) float32 "map" windows. level: (ny*nx,) the broadcast Q, or (N, ny*nx)
    each agent's own Q_i; c_star: the constant C* or the (ny*nx,) / (ny, nx) map C*(p)."""
    pts = window_points(poses, spec)
    col = np.floor((pts[..., 0] - grid.x0) / grid.cell)
    row = np.floor((pts[..., 1] - grid.y0) / grid.cell)
    on_grid = (col >= 0) & (col < grid.nx) & (row >= 0) & (row < grid.ny)
    flat = np.where(on_grid, row * grid.nx + col, 0).astype(np.intp)
    inside = on_grid & grid.in_domain.ravel()[flat]
    lev = np.asarray(level, dtype=float)
    q = lev[flat] if lev.ndim == 1 else np.take_along_axis(lev, flat.reshape(len(poses), -1), 1)
    q = q.reshape(flat.shape)
    target = c_star if np.ndim(c_star) == 0 else np.asarray(c_star, dtype=float).ravel()[flat]
    deficit = np.where(inside, np.maximum(target - q, 0.0), 0.0)
    return np.stack([deficit, inside.astype(float)], axis=1).astype(np.float32)


def neighbour_rows(poses: FloatArray, radii: FloatArray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """((N, K, 4) float32 rows [dx, dy, cos dth, sin dth], (N, K) int8 mask) of the K nearest
    other agents at distance < radii[i] (agent i's R_i), nearest first, ties by index."""
    n = poses.shape[0]
    rows = np.zeros((n, k, 4), dtype=np.float32)
    mask = np.zeros((n, k), dtype=np.int8)
    if k == 0 or n < 2:
        return rows, mask
    d = poses[None, :, :2] - poses[:, None, :2]  # d[i, j] = q_j - q_i
    dist = np.hypot(d[..., 0], d[..., 1])
    for i in range(n):
        near = np.flatnonzero(dist[i] < radii[i])
        near = near[near != i]
        near = near[np.argsort(dist[i, near], kind="stable")][:k]
        c, s = np.cos(poses[i, 2]), np.sin(poses[i, 2])
        dx, dy = d[i, near, 0], d[i, near, 1]
        dth = poses[near, 2] - poses[i, 2]
        m = near.size
        rows[i, :m] = np.column_stack([dx * c + dy * s, -dx * s + dy * c, np.cos(dth), np.sin(dth)])
        mask[i, :m] = 1
    return rows, mask


def agent_observations(
    poses: FloatArray,
    level: FloatArray,
    c_star: float | FloatArray,
    grid: Grid,
    applied: FloatArray,
    radii: FloatArray,
    spec: ObsSpec,
) -> dict[str, np.ndarray]:
    """Every agent's observation, batched over the agents (the module docstring):
    {"map": (N, 2, W, W), "self": (N, 2), "neighbours": (N, K, 4), "mask": (N, K)}.

    poses: (N, 3) [x, y, theta]; level: (ny*nx,) Q or (N, ny*nx) own Q_i; applied: (N, 2)
    [u, omega] of the last step; radii: (N,) R_i [m]."""
    rows, mask = neighbour_rows(poses, radii, spec.max_neighbours)
    return {
        "map": deficit_windows(poses, level, c_star, grid, spec),
        "self": np.asarray(applied, dtype=np.float32).reshape(-1, 2),
        "neighbours": rows,
        "mask": mask,
    }


def agent_levels(memory: CoverageMemory, n: int) -> FloatArray:
    """The coverage levels the agents act on, flattened row-major: (ny*nx,) the broadcast Q
    under "shared" memory (one level for all), else (N, ny*nx) each agent's Q_i (`own`: its
    own deposits; `network`: those plus the deltas the network delivered, docs/network.md)."""
    if memory.kind == "shared":
        return np.asarray(memory.shared()).ravel()
    return np.stack([np.asarray(memory.level(i)).ravel() for i in range(n)])


def split_agents(batched: dict[str, np.ndarray], i: int) -> dict[str, np.ndarray]:
    """Agent i's observation dict from `agent_observations`' batch (copies)."""
    return {key: batched[key][i].copy() for key in OBS_KEYS}


__all__ = [
    "OBS_KEYS",
    "ObsSpec",
    "action_bounds",
    "agent_levels",
    "agent_observations",
    "deficit_windows",
    "neighbour_rows",
    "split_agents",
    "window_points",
]
