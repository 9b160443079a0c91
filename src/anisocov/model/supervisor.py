"""Global coverage strategy (supervisor), Sec. V and Eq. (23).

(i) At check instants t_k the supervisor compares E(t_k) with E(t_(k-1)); if E != 0 and the
normalised rate |E(t_k) - E(t_(k-1))| / ((t_k - t_(k-1)) E(0)) is below `stall_rate`, it fires.
(ii) Each agent in turn picks the uncovered cell p* minimising (23),
mu1 |p_i - p| + mu2 / (C* - Q(p))^2, among cells of D that keep `exclusion` from the other agents
and from the waypoints already given out. (iii) The agent is then
placed `standoff` behind p*, looking at it, with the heading (among `headings` candidates) whose
footprint would cover fastest, i.e. maximises -e~ = int h'(C* - Q) S (Eq. (15)); the pose keeps
`exclusion` from the others, `clearance` from obstacles and `wall_margin` from walls (a cell next
to an obstacle can be a target: it is seen from a distance). With standoff = 0
the agent sits on p* itself, as in the paper (whose camera apex then does not see p*).

Priorities (`priority.py`): with a per-cell target C*(p) every C* above is C*(p) — a cell is
uncovered while Q(p) < C*(p), and the deficit in (23) is C*(p) - Q(p), so a cell of high
priority (large C*(p)) is cheaper by mu2 (1 / (C*_lo - Q)^2 - 1 / (C*_hi - Q)^2) than a cell of
low priority at the same level and distance. A constant C* gives the paper's (23) unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from .coverage import Grid, rate_sum, sample_footprint
from .geometry import FloatArray
from .sensing import Footprint

if TYPE_CHECKING:  # scipy.spatial loads when a jump is planned, not with the scenario checks
    from scipy.spatial import cKDTree

    from .shapes import Shapes

MAX_TARGETS = 64
"""How many of the cheapest cells of (23) an agent tries before it gets no waypoint."""
MAX_CANDIDATES = 60_000
"""Above this many uncovered cells, candidates are the least covered cell of each block."""
TREE_MIN = 64
"""Above this many other agents' points, exclusion is tested with a k-d tree (scipy.spatial,
which `anisocov run` would otherwise not import), below by brute force: the same test
(`_clear`)."""


def is_stalled(
    e_now: float, e_prev: float, period: float, e0: float, stall_rate: float, tol: float = 0.0
) -> bool:
    """Step (i): E(t_k) != 0 (above tol) and |dE/dt| / E(0) below stall_rate."""
    if e_now <= tol * e0:
        return False
    return abs(e_now - e_prev) / (period * e0) < stall_rate


@dataclass(frozen=True, slots=True)
class WaypointRules:
    """Parameters of steps (ii)-(iii).

    mu1 [1/m], mu2: weights of (23); exclusion: distance from other agents and waypoints [m];
    fallback_exclusion: the smaller distance tried when no cell keeps `exclusion` [m];
    clearance: distance from obstacle surfaces [m]; standoff: distance of the agent behind p*
    [m]; headings: number of candidate headings; wall_margin: distance from the walls [m];
    shapes: the polygonal domain and obstacles (`shapes.Shapes`), None without them: a
    waypoint then also lies inside the domain polygon farther than wall_margin from its walls
    and farther than `clearance` from every polygon obstacle (docs/shapes.md).
    """

    mu1: float
    mu2: float
    exclusion: float
    fallback_exclusion: float
    clearance: float
    standoff: float
    headings: int
    wall_margin: float
    shapes: Shapes | None = None


def waypoint_cost(
    positions: FloatArray,
    p_i: FloatArray,
    q_vals: FloatArray,
    c_star: float | FloatArray,
    rules: WaypointRules,
) -> FloatArray:
    """Eq. (23a): mu1 |p_i - p| + mu2 / (C* - Q(p))^2 for (M, 2) candidate points, Q < C*
    (c_star: C*, or (M,) C*(p) at the candidates: the deficit weighed by priority)."""
    dist = np.hypot(positions[:, 0] - p_i[0], positions[:, 1] - p_i[1])
    gap = c_star - q_vals
    return rules.mu1 * dist + rules.mu2 / (gap * gap)


def _far_from(points: FloatArray, centres: FloatArray, radius: float) -> np.ndarray:
    if centres.size == 0 or radius <= 0:
        return np.ones(points.shape[0], dtype=bool)
    d2 = ((points[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)
    return np.all(d2 >= radius * radius, axis=1)


def _valid_positions(
    pts: FloatArray,
    grid: Grid,
    others: FloatArray,
    obstacles: FloatArray,
    rules: WaypointRules,
) -> np.ndarray:
    m = rules.wall_margin
    w = grid.x0 + grid.nx * grid.cell
    h = grid.y0 + grid.ny * grid.cell
    ok = (
        (pts[:, 0] > grid.x0 + m)
        & (pts[:, 0] < w - m)
        & (pts[:, 1] > grid.y0 + m)
        & (pts[:, 1] < h - m)
    )
    ok &= _far_from(pts, others, rules.exclusion)
    for cx, cy, rad in obstacles.reshape(-1, 3):
        ok &= np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) > rad + rules.clearance
    if rules.shapes is not None and np.any(ok):
        ok[ok] = rules.shapes.admits(pts[ok], m, rules.clearance)
    return ok


def _clear(
    cand: FloatArray, others: FloatArray, tree: cKDTree | None, distance: float
) -> np.ndarray:
    """(K,) bool: the candidates (K, 2) with no point of `others` (M, 2) strictly closer than
    `distance`: with the k-d tree over `others` when there is one, else by brute force
    (`_far_from`). The same test: the tree's distance_upper_bound leaves out ties too, and
    compares squared distances as `_far_from` does (tests/test_supervisor.py)."""
    if tree is None:
        return _far_from(cand, others, distance)
    near, _ = tree.query(cand, k=1, distance_upper_bound=distance)
    return ~np.isfinite(near)


Scorer = Callable[[FloatArray], float]
"""score(pose) = int h'(C* - Q) S over the footprint at `pose` (the coverage rate, -e~)."""


def _uncovered(
    q_total: FloatArray, grid: Grid, c_star: float | FloatArray, max_cells: int
) -> np.ndarray:
    """Flat indices of the candidate cells of `candidate_cells`."""
    flat = q_total.ravel()
    target: float | FloatArray = (
        float(c_star) if np.ndim(c_star) == 0 else np.asarray(c_star).ravel()
    )
    mask = grid.in_domain.ravel() & (flat < target)
    uncovered = np.flatnonzero(mask)
    if uncovered.size > max_cells:
        b = max(2, math.ceil(math.sqrt(uncovered.size / max_cells)))
        rows, cols = np.divmod(uncovered, grid.nx)
        block = (rows // b) * (grid.nx // b + 1) + cols // b
        key = flat[uncovered]
        if isinstance(target, np.ndarray):
            key = key - target[uncovered]
        order = np.lexsort((key, block))  # by block, then by level (by deficit with a map)
        first = np.ones(order.size, dtype=bool)
        first[1:] = block[order[1:]] != block[order[:-1]]
        uncovered = uncovered[order[first]]
    return uncovered


def candidate_cells(
    q_total: FloatArray, grid: Grid, c_star: float | FloatArray, max_cells: int = MAX_CANDIDATES
) -> tuple[FloatArray, FloatArray]:
    """Uncovered cells of D (Q < C*, or Q < C*(p) for a (ny, nx) map) as (M, 2) centres and
    (M,) levels.

    When more than `max_cells` cells are uncovered (large domains), each square block of b x b
    cells is represented by its least covered uncovered cell (largest deficit C*(p) - Q with a
    map), with b the smallest block size that brings the count under `max_cells`; a target is
    then exact to within b cells.
    """
    uncovered = _uncovered(q_total, grid, c_star, max_cells)
    return _centres(grid, uncovered), q_total.ravel()[uncovered]


def _centres(grid: Grid, flat: np.ndarray) -> FloatArray:
    rows, cols = np.divmod(flat, grid.nx)
    return np.column_stack([grid.x0 + (cols + 0.5) * grid.cell, grid.y0 + (rows + 0.5) * grid.cell])


def select_waypoints(
    q_total: FloatArray,
    grid: Grid,
    poses: FloatArray,
    agents: list[int],
    obstacles: FloatArray,
    fp: Footprint,
    c_star: float | FloatArray,
    rules: WaypointRules,
    rng: np.random.Generator,
    scorer: Scorer | None = None,
    sees: Callable[[FloatArray, FloatArray], bool] | None = None,
) -> dict[int, FloatArray]:
    """Steps (ii)-(iii): a new pose (3,) for each listed agent that can get one.

    q_total: (ny, nx) global level; c_star: C* or the (ny, nx) map C*(p) (the deficit of (23)
    is then C*(p) - Q(p)); poses: (N, 3) current poses; agents: who gets a waypoint,
    in order (each later agent also avoids earlier agents' new waypoints); obstacles: (K, 3);
    scorer: coverage rate of a candidate pose (default: NumPy footprint sampling); sees(pose,
    target): whether the target cell is visible from a candidate pose (occlusion: a waypoint
    must see its target, or the agent would stall there and get the same target again);
    None: every pose sees it.
    Agents for which no admissible cell exists are left out of the returned mapping.

    Cost: (23) is evaluated on every candidate cell (O(M) per agent); exclusion is then checked
    only for the cheapest cells, in order, against the other agents' positions (`_clear`).
    """
    uncovered = _uncovered(q_total, grid, c_star, MAX_CANDIDATES)
    pts, q_vals = _centres(grid, uncovered), q_total.ravel()[uncovered]
    if pts.shape[0] == 0:
        return {}
    per_cell = np.ndim(c_star) != 0
    c_vals = np.asarray(c_star).ravel()[uncovered] if per_cell else c_star
    if scorer is None:

        def scorer(pose: FloatArray) -> float:
            smp = sample_footprint(grid, pose, fp)
            c = np.asarray(c_star).ravel()[smp.flat] if per_cell else c_star
            return rate_sum(q_total[smp.rows, smp.cols], smp.s, c)

    chosen: dict[int, FloatArray] = {}
    offset = rng.uniform(0.0, 2.0 * math.pi)
    for i in agents:
        fixed = [poses[j, :2] for j in range(poses.shape[0]) if j != i and j not in chosen]
        fixed += [p[:2] for p in chosen.values()]
        others = np.array(fixed).reshape(-1, 2)
        tree = None
        if others.shape[0] > TREE_MIN:
            from scipy.spatial import cKDTree

            tree = cKDTree(others)
        cost = waypoint_cost(pts, poses[i, :2], q_vals, c_vals, rules)
        for excl in dict.fromkeys((rules.exclusion, rules.fallback_exclusion)):
            used = replace(rules, exclusion=excl)
            pose = _first_admissible(pts, cost, tree, others, grid, obstacles, c_star, used,
                                     offset, scorer, sees)  # fmt: skip
            if pose is not None:
                chosen[i] = pose
                break
    return chosen


def _first_admissible(
    pts: FloatArray,
    cost: FloatArray,
    tree: cKDTree | None,
    others: FloatArray,
    grid: Grid,
    obstacles: FloatArray,
    c_star: float | FloatArray,
    rules: WaypointRules,
    offset: float,
    scorer: Scorer,
    sees: Callable[[FloatArray, FloatArray], bool] | None = None,
) -> FloatArray | None:
    """The pose for the cheapest target of (23) that keeps `exclusion` from the others and
    that an admissible pose can see (trying up to MAX_TARGETS targets in order of cost)."""
    tried = 0
    start = 0
    order = np.argsort(cost, kind="stable")
    while start < order.size and tried < MAX_TARGETS:
        chunk = order[start : start + 4 * MAX_TARGETS]
        start += chunk.size
        cand = pts[chunk]
        if others.shape[0]:  # no other agent within the exclusion distance
            cand = cand[_clear(cand, others, tree, rules.exclusion)]
        cand = cand[: MAX_TARGETS - tried]
        if cand.shape[0] == 0:
            continue
        # targets: any uncovered cell of D away from the others; the pose keeps clearances.
        # Admissibility of every (target, heading, standoff) is checked in one vectorised call.
        thetas, positions = _pose_candidates(cand, rules, offset)
        valid = _valid_positions(positions.reshape(-1, 2), grid, others, obstacles, rules)
        valid = valid.reshape(positions.shape[:2])
        for t in range(cand.shape[0]):
            ok = valid[t]
            if sees is not None:
                ok = ok & np.array(
                    [bool(v) and sees(np.array([*xy, 0.0]), cand[t]) for xy, v in
                     zip(positions[t], ok, strict=True)]
                )  # fmt: skip
            pose = _best_pose(positions[t], ok, thetas, rules.headings, scorer)
            tried += 1
            if pose is not None:
                return pose
    return None


def _pose_candidates(
    targets: FloatArray, rules: WaypointRules, offset: float
) -> tuple[list[float], FloatArray]:
    """Headings (2H,) and positions (T, 2H, 2) of the poses looking at each of the (T, 2)
    targets: H headings at the standoff, then the same H at half of it."""
    thetas = [
        math.remainder(offset + 2.0 * math.pi * k / rules.headings, 2.0 * math.pi)
        for k in range(rules.headings)
    ] * 2
    standoffs = np.repeat([rules.standoff, 0.5 * rules.standoff], rules.headings)
    direction = np.array([[math.cos(th), math.sin(th)] for th in thetas])  # (2H, 2)
    positions = targets[:, None, :] - standoffs[None, :, None] * direction[None, :, :]
    return thetas, positions


def _best_pose(
    positions: FloatArray,
    valid: np.ndarray,
    thetas: list[float],
    headings: int,
    scorer: Scorer,
) -> FloatArray | None:
    """The admissible candidate pose (of `positions`, (2H, 2), with `valid`, (2H,)) whose
    footprint covers fastest (max -e~): tried at the standoff and, if none is admissible
    there, at half of it."""
    for ks in (range(headings), range(headings, 2 * headings)):
        best: FloatArray | None = None
        best_score = -1.0
        for k in ks:
            if not valid[k]:
                continue
            pose = np.array([positions[k, 0], positions[k, 1], thetas[k]])
            score = scorer(pose)
            if score > best_score:
                best, best_score = pose, score
        if best is not None:
            return best
    return None
