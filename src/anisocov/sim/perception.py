"""Perception: what each agent senses of the others and of the obstacles (Sec. II, SPEC §2).

An agent perceives the agents whose positions lie inside its detection area S_i (forward and
rear sectors, `sensing.detects`) and the obstacles whose nearest surface point lies inside
it (a polygon obstacle is perceived as its nearest surface point, an obstacle of radius 0
there; docs/shapes.md); with the optional proximity ring, also any agent closer than
`safety.ring_radius` (flagged omni). Poses may be perceived with Gaussian noise (faults).
Every function here is pure given its generator; the loop calls them once per (sub-)step.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from functools import cache
from types import ModuleType

import numpy as np

from ..model.control import Neighbours
from ..model.edges import nearest_points
from ..model.geometry import FloatArray, wrap_angle
from ..model.neighbours import DENSE_MAX, close_pairs
from ..model.sensing import Footprint, detects, detects_each
from ..world.setup import Setup
from ..world.team import Team


def seen_poses(
    poses: FloatArray, noise_xy: float, noise_theta: float, rng: np.random.Generator
) -> FloatArray:
    """(N, 3) poses as the agents perceive them: `poses` itself without noise, else a copy
    with N(0, noise_xy^2) on x, y and N(0, noise_theta^2) on theta (wrapped)."""
    if noise_xy == 0 and noise_theta == 0:
        return poses
    n = poses.shape[0]
    noisy = poses.copy()
    noisy[:, :2] += rng.normal(0.0, noise_xy, (n, 2))
    noisy[:, 2] = wrap_angle(noisy[:, 2] + rng.normal(0.0, noise_theta, n))
    return noisy


def _pairs(poses: FloatArray, radius: float) -> np.ndarray:
    """`neighbours.close_pairs` of the positions of (N, 3) poses: the same (P, 2) pairs,
    compiled for small teams (`perception_kernel.close_pairs_small`, the same arithmetic
    without the NumPy call overhead), and beyond them the grid search in one compiled call
    (`perception_kernel.grid_pairs`) where it can take the positions."""
    if poses.shape[0] <= DENSE_MAX:
        return _compiled_pairs()(poses, radius)
    pairs, ok = _agent_kernels().grid_pairs(poses, radius)  # the grid search, in one call
    return pairs if ok else close_pairs(poses[:, :2], radius)


@cache
def _compiled_pairs() -> Callable[[FloatArray, float], np.ndarray]:
    """`perception_kernel.close_pairs_small`, imported (numba) on first use."""
    from ..kernels.perception import close_pairs_small

    return close_pairs_small


def _detect(su: Setup, poses: FloatArray, points: FloatArray, owners: np.ndarray) -> np.ndarray:
    """`sensing.detects` of (P, 3) poses and (P, 2) points, the agent at poses[k] being
    owners[k]: with the common footprint, or each agent's own in a mixed team."""
    team = su.team
    if team.uniform_sensor:
        return detects(poses, points, su.footprint)
    return detects_each(poses, points, team.radius[owners], team.half_angle[owners])


def perceive(seen: FloatArray, speeds: FloatArray, su: Setup) -> dict[int, Neighbours]:
    """What each agent perceives (agents absent: nothing): the agents and obstacles in its S_i,
    plus, with the optional proximity ring, agents closer than `ring_radius` (flagged omni).

    seen: (N, 3) poses as the agents perceive them (true or noisy); speeds: (N,) the u_j each
    agent applied last (what a neighbour can observe). The same `Neighbours`, field by field
    and bit for bit, as `perceive_reference`, compiled: agents alone with one sensor by
    `_perceive_agents`, every other world (obstacles, polygons, a mixed team) by
    `_perceive_world`; their arrays are read-only slices of one array per field.
    """
    fp = su.footprint
    ring = su.loop.ring_radius
    reach = fp.radius if su.team.uniform_sensor else float(su.team.radius.max())
    pairs = _pairs(seen, max(reach, ring))
    polys = su.shape_arrays.n_polygons
    if not pairs.size and not su.obstacles.size and not polys:
        return {}
    if su.team.uniform_sensor and not su.obstacles.size and not polys:
        return _perceive_agents(seen, speeds, su, pairs)
    return _perceive_world(seen, speeds, su, pairs)


def perceive_reference(seen: FloatArray, speeds: FloatArray, su: Setup) -> dict[int, Neighbours]:
    """`perceive` in NumPy and Python, the reference its compiled paths are tested against
    (tests/test_perceive_fast.py): the pairs' tests by `sensing.detects` (`detects_each` for a
    mixed team), each circle perceived by its surface point nearest to the agent, each polygon
    by `_perceive_polygons`; per observer its agents, then its circles, then its polygons."""
    fp = su.footprint
    lp = su.loop
    ring = lp.ring_radius
    n = seen.shape[0]
    reach = fp.radius if su.team.uniform_sensor else float(su.team.radius.max())
    pairs = _pairs(seen, max(reach, ring))
    polys = su.shape_arrays.n_polygons
    if not pairs.size and not su.obstacles.size and not polys:
        return {}
    rows: defaultdict[int, list[tuple[FloatArray, float, float, float, float, bool, float]]]
    rows = defaultdict(list)  # only agents that perceive something get an entry
    if pairs.size:
        a, b = pairs[:, 0], pairs[:, 1]
        d = np.hypot(*(seen[a, :2] - seen[b, :2]).T)
        near = d < ring
        for obs, tgt in ((a, b), (b, a)):
            sees = _detect(su, seen[obs], seen[tgt, :2], obs)
            for i, j, by_ring in zip(
                obs[sees | near].tolist(), tgt[sees | near].tolist(),
                (~sees & near)[sees | near].tolist(), strict=True,
            ):  # fmt: skip
                rows[i].append(
                    (seen[j, :2], seen[j, 2], speeds[j], 0.0, su.avoidance.safety_radius,
                     bool(by_ring), fp.radius if su.team.uniform_sensor else su.team.radius[i])
                )  # fmt: skip
    if su.obstacles.size:
        obs_det = lp.clearance + lp.avoid_band
        k_obs = su.obstacles.shape[0]
        c = su.obstacles[:, :2]
        off = seen[:, None, :2] - c[None, :, :]  # (N, K, 2)
        dist = np.hypot(off[..., 0], off[..., 1])
        nearest = c[None] + su.obstacles[None, :, 2:3] * off / np.maximum(dist, 1e-12)[..., None]
        owners = np.repeat(np.arange(n), k_obs)
        sees = _detect(su, seen[owners], nearest.reshape(-1, 2), owners).reshape(n, k_obs)
        for i, k in zip(*(x.tolist() for x in np.nonzero(sees)), strict=True):
            rows[i].append((c[k], 0.0, 0.0, su.obstacles[k, 2], lp.clearance, False, obs_det))
    if polys:
        _perceive_polygons(seen, su, rows)
    out: dict[int, Neighbours] = {}
    for i in sorted(rows):
        r = rows[i]
        omni = np.array([x[5] for x in r])
        out[i] = Neighbours(
            np.array([x[0] for x in r]),
            np.array([x[1] for x in r]),
            np.array([x[2] for x in r]),
            np.array([x[3] for x in r]),
            np.array([x[4] for x in r]),
            omni if omni.any() else None,
            np.array([x[6] for x in r]),
        )
    return out


def _perceive_agents(
    seen: FloatArray, speeds: FloatArray, su: Setup, pairs: np.ndarray
) -> dict[int, Neighbours]:
    """`perceive` of agents alone (one sensor for the team, no obstacles, no polygons): the
    same tests and the same `Neighbours` as its rows path, with the pair arithmetic and the
    grouping compiled (`perception_kernel.pair_frames`, `perceived`) and the bearings by
    np.arctan2 as `sensing.detects` takes them. The arrays of the `Neighbours` are read-only
    slices of one array per field."""
    if not pairs.size:
        return {}
    fp = su.footprint
    kern = _agent_kernels()
    ys, xs, d2, d = kern.pair_frames(seen, pairs)
    phi = np.arctan2(ys, xs)
    target, by_ring, agents, starts, ringed = kern.perceived(
        pairs, phi, d2, d, fp.half_angle, fp.radius * fp.radius, su.loop.ring_radius,
        seen.shape[0],
    )  # fmt: skip
    if not agents.size:
        return {}
    m = target.size
    fields = (
        seen[target, :2], seen[target, 2], speeds[target], np.zeros(m),
        np.full(m, su.avoidance.safety_radius), np.full(m, fp.radius), by_ring,
    )  # fmt: skip
    return _grouped(fields, agents, starts, ringed)


def _grouped(
    fields: tuple[np.ndarray, ...] | list[np.ndarray],
    agents: np.ndarray,
    starts: np.ndarray,
    ringed: np.ndarray,
) -> dict[int, Neighbours]:
    """The `Neighbours` of each perceiving agent from the compiled kernels' grouped output:
    `fields` the seven (M,) / (M, 2) arrays (positions, headings, speeds, radii, safety radii,
    detection radii, by-ring flags), made read-only, each agent's rows [starts[g],
    starts[g + 1]) of them; `ringed[g]` whether agent g's group carries the ring flags."""
    for f in fields:
        f.flags.writeable = False
    pos, head, spd, rad, safe, det, ring = fields
    out: dict[int, Neighbours] = {}
    bounds = starts.tolist()
    for g, (i, with_ring) in enumerate(zip(agents.tolist(), ringed.tolist(), strict=True)):
        s, e = bounds[g], bounds[g + 1]
        out[i] = Neighbours(
            pos[s:e], head[s:e], spd[s:e], rad[s:e], safe[s:e], ring[s:e] if with_ring else None,
            det[s:e],
        )  # fmt: skip
    return out


def _perceive_world(
    seen: FloatArray, speeds: FloatArray, su: Setup, pairs: np.ndarray
) -> dict[int, Neighbours]:
    """`perceive` of any world (circles, polygons, a mixed team, the ring): the same tests and
    the same `Neighbours` as `perceive_reference`, with the nearest surface points, the body
    frames (`perception_kernel.world_frames`) and the grouping (`world_perceived`) compiled
    and the bearings by one np.arctan2, as `sensing.detects` takes them."""
    fp = su.footprint
    lp = su.loop
    team = su.team
    n = seen.shape[0]
    kern = _agent_kernels()
    arrays = su.shape_arrays
    circles = np.ascontiguousarray(su.obstacles, dtype=float).reshape(-1, 3)
    ys, xs, d2, d, near = kern.world_frames(
        seen, pairs, circles, arrays.poly_edges, arrays.poly_start
    )
    if team.uniform_sensor:  # each agent's R_i, alpha_i: the footprint's, or its own
        radius, half_angle = np.full(n, fp.radius), np.full(n, fp.half_angle)
    else:
        radius, half_angle = team.radius, team.half_angle
    *fields, agents, starts, ringed = kern.world_perceived(
        seen, np.asarray(speeds, dtype=float), pairs, np.arctan2(ys, xs), d2, d, near, circles,
        arrays.n_polygons, radius, half_angle, lp.ring_radius, su.avoidance.safety_radius,
        lp.clearance, lp.clearance + lp.avoid_band,
    )  # fmt: skip
    if not agents.size:
        return {}
    return _grouped(fields, agents, starts, ringed)


@cache
def _agent_kernels() -> ModuleType:
    """`perception_kernel` (numba), imported on first use."""
    from ..kernels import perception as perception_kernel

    return perception_kernel


def _perceive_polygons(
    seen: FloatArray,
    su: Setup,
    rows: defaultdict[int, list[tuple[FloatArray, float, float, float, float, bool, float]]],
) -> None:
    """Polygon obstacles (docs/shapes.md): each is perceived by its surface point nearest to
    the agent, as an obstacle of radius 0 at that point, when that point lies inside S_i
    (the rule of circles, whose nearest surface point decides too)."""
    lp = su.loop
    near, _ = nearest_points(seen[:, :2], su.shape_arrays)  # (N, P, 2)
    n, k_poly = near.shape[0], near.shape[1]
    owners = np.repeat(np.arange(n), k_poly)  # each agent with its own sector (a mixed team)
    sees = _detect(su, seen[owners], near.reshape(-1, 2), owners).reshape(n, k_poly)
    obs_det = lp.clearance + lp.avoid_band
    for i, k in zip(*(x.tolist() for x in np.nonzero(sees)), strict=True):
        rows[i].append((near[i, k].copy(), 0.0, 0.0, 0.0, lp.clearance, False, obs_det))


def blind_closing(
    before: FloatArray, after: FloatArray, fp: Footprint, team: Team | None = None
) -> bool:
    """Did some pair within R get closer from `before` to `after` (N, 3) while neither saw
    the other at `before`? With a mixed `team`, each agent sees with its own sector and R is
    the largest of the team."""
    pairs = _pairs(before, fp.radius if team is None else float(team.radius.max()))
    if not pairs.size:
        return False
    if team is None:  # the same tests, compiled around one np.arctan2 (`perception_kernel`)
        kern = _agent_kernels()
        closing_pairs = kern.closing_pairs(before, after, pairs)
        if not closing_pairs.size:
            return False
        ys, xs, d2, _ = kern.pair_frames(before, closing_pairs)
        return bool(kern.some_unseen(np.arctan2(ys, xs), d2, fp.half_angle, fp.radius * fp.radius))
    i, j = pairs[:, 0], pairs[:, 1]
    d0 = np.hypot(*(before[i, :2] - before[j, :2]).T)
    d1 = np.hypot(*(after[i, :2] - after[j, :2]).T)
    closing = d1 < d0 - 1e-12
    if not np.any(closing):
        return False
    i, j = i[closing], j[closing]
    rad, ha = team.radius, team.half_angle
    seen = detects_each(before[i], before[j, :2], rad[i], ha[i]) | detects_each(
        before[j], before[i, :2], rad[j], ha[j]
    )
    return bool(np.any(~seen))


__all__ = ["blind_closing", "perceive", "perceive_reference", "seen_poses"]
