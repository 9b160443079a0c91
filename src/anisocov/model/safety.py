"""Discrete-time safety guard: the integrator never lets a pair come within r, an agent within
its clearance of an obstacle, or an agent out of D.

The avoidance law of Theorem 2 is a continuous-time argument over the two sensing cones. A
sampled implementation breaks it in two ways (SPEC §7): large steps (k_av dt ~ 1.8 m) and
neighbours approaching from the blind sides, seen by nobody. The guard is the last line: before
each (sub-)step it scales every agent's linear velocity by a factor lambda_i in [0, 1] so that

  - for every pair closer than r + (their displacements): agent i's own move shortens the
    distance by at most half the remaining margin (d_ij - r)/2, so with both moving d stays >= r;
  - the distance to an obstacle surface shortens by at most gap - clearance;
  - the end point stays inside D;

  - with a polygonal domain (docs/shapes.md) the end point stays inside the domain polygon and
    the sub-step's chord crosses no wall (boundary or hole edge); a polygon obstacle is treated
    as a circle is, its gap being the distance to its surface, and the chord may not cross it;

and an agent whose scaled move still violates one of these turns on the spot (u = 0), which
cannot bring anything closer. Moves that increase a distance are never limited. The guard needs
the positions of agents within about r + 2 |u| h of each agent, i.e. a short-range
omnidirectional proximity sense (a bumper or ultrasonic ring), which the paper's cones do not
provide; it is therefore switchable (`safety.guard`), and its interventions are counted.

Where the guard keeps the agents, D with its obstacles, is one value, `GuardDomain`. The
reference is `guard_velocities`; its compiled twins are `kernels.safety.guard` (all pairs, small
teams) and `guard_tree` (the pairs of `close_pairs`, large teams).

Pure functions: arrays in, arrays out.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from types import ModuleType

import numpy as np

from .dynamics import unicycle_step
from .edges import ShapeArrays, first_crossing, inside_edges, polygon_gaps
from .geometry import FloatArray, outside_rectangle
from .neighbours import close_pairs


@dataclass(frozen=True)
class GuardDomain:
    """Where the guard keeps the agents, as one value (jax-md's domain object): the rectangle
    [0, width] x [0, height] [m] of D; obstacles (K, 3) [cx, cy, rho] and the clearance [m]
    kept from every obstacle's surface; walls (W, 4), poly_edges (E, 4), poly_start (P + 1,)
    int64: the polygonal domain and obstacles as `shapes.ShapeArrays` (no walls and
    poly_start = [0]: none, D is the rectangle).

    The compiled twins take it as `packed`, the plain tuple of the seven fields in this order,
    formed once here: numba types a plain tuple of arrays and floats on its dispatcher's fast
    path, about 0.1 us a call more than seven separate arguments (and nothing inside the
    kernels, where the tuple is unpacked), while a NamedTuple goes through Python's typeof,
    about 1 us more, and a tuple formed per call costs another 0.1 us (measured on the
    project's VM; per (sub-)step there are one to three such calls). Build it with `of`.
    Where D is the rectangle alone (no obstacle, no wall, no polygon) `packed` is the pair
    (width, height): the kernels compiled for it leave out the obstacle and polygon code
    (`kernels.safety`'s docstring; issue 27: a cold paper run compiles ~2.6 s less); `full` is
    the seven fields whatever they hold (the same results).
    """

    width: float
    height: float
    obstacles: FloatArray
    clearance: float
    walls: FloatArray
    poly_edges: FloatArray
    poly_start: np.ndarray
    packed: (
        tuple[float, float, FloatArray, float, FloatArray, FloatArray, np.ndarray]
        | tuple[float, float]
    ) = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        plain = not (self.obstacles.shape[0] or self.walls.shape[0] or self.poly_start.size > 1)
        packed = (self.width, self.height) if plain else self.full
        object.__setattr__(self, "packed", packed)

    @property
    def full(self) -> tuple[float, float, FloatArray, float, FloatArray, FloatArray, np.ndarray]:
        """The seven fields as one tuple, in the order of the class (`packed` with obstacles)."""
        return (
            self.width, self.height, self.obstacles, self.clearance, self.walls,
            self.poly_edges, self.poly_start,
        )  # fmt: skip

    @classmethod
    def of(
        cls,
        width: float,
        height: float,
        obstacles: FloatArray,
        clearance: float,
        shapes: ShapeArrays | None = None,
    ) -> GuardDomain:
        """The domain of a rectangle, its circular obstacles (K, 3) and the clearance, with the
        polygonal domain and obstacles of `shapes` (None: none)."""
        arrays = ShapeArrays.empty() if shapes is None else shapes
        return cls(
            float(width), float(height), obstacles, float(clearance), arrays.walls,
            arrays.poly_edges, arrays.poly_start,
        )  # fmt: skip

    @property
    def shapes(self) -> ShapeArrays | None:
        """The polygonal domain and obstacles, or None where there are none."""
        if not (self.walls.size or self.poly_start.size > 1):
            return None
        return ShapeArrays(self.walls, self.poly_edges, self.poly_start)


@functools.cache
def compiled_guard() -> ModuleType:
    """`kernels.safety`, the compiled twin of this module's guard and safety state (numba),
    imported on first use and cached: the loop asks for it in every (sub-)step."""
    from ..kernels import safety as guard_kernel

    return guard_kernel


_EDGE = 1e-9
"""Moves stop this far [m] inside the walls (see `guard_velocities`)."""


def _violations(
    old: FloatArray,
    new: FloatArray,
    pairs: np.ndarray,
    r: float,
    obstacles: FloatArray,
    clearance: float,
    width: float,
    height: float,
    shapes: ShapeArrays | None = None,
) -> np.ndarray:
    """(N,) agents whose move ends in a violation that the move itself made worse."""
    bad = outside_rectangle(new, width, height)
    if pairs.size:
        i, j = pairs[:, 0], pairs[:, 1]
        d_old = np.hypot(*(old[i, :2] - old[j, :2]).T)
        d_new = np.hypot(*(new[i, :2] - new[j, :2]).T)
        # which of the two made it worse: the one whose own move (other fixed) shortens d
        di = d_old - np.hypot(*(new[i, :2] - old[j, :2]).T)
        dj = d_old - np.hypot(*(old[i, :2] - new[j, :2]).T)
        hit = (d_new < r) & (d_new < d_old)
        neither = (di <= 0) & (dj <= 0)  # only the two moves together shorten d: stop both
        bad[i[hit & ((di > 0) | neither)]] = True
        bad[j[hit & ((dj > 0) | neither)]] = True
    if obstacles.size:
        g_old = obstacle_gaps(old, obstacles)
        g_new = obstacle_gaps(new, obstacles)
        bad |= np.any((g_new < clearance) & (g_new < g_old), axis=1)
    if shapes is not None:
        bad |= _shape_violations(old, new, clearance, shapes)
    return bad


def _shape_violations(
    old: FloatArray, new: FloatArray, clearance: float, shapes: ShapeArrays
) -> np.ndarray:
    """(N,) moves that end outside the domain polygon, cross a wall, come within the clearance
    of a polygon obstacle closer than they started, or cross a polygon they started outside."""
    bad = np.zeros(old.shape[0], dtype=bool)
    if shapes.walls.size:
        bad |= ~inside_edges(new, shapes.walls)
        bad |= first_crossing(old, new, shapes.walls) <= 1.0
    if shapes.n_polygons:
        g_old = polygon_gaps(old, shapes)
        g_new = polygon_gaps(new, shapes)
        bad |= np.any((g_new < clearance) & (g_new < g_old), axis=1)
        for k in range(shapes.n_polygons):
            a, b = int(shapes.poly_start[k]), int(shapes.poly_start[k + 1])
            hit = first_crossing(old, new, shapes.poly_edges[a:b]) <= 1.0
            bad |= hit & (g_old[:, k] >= 0.0)
    return bad


def _shape_limits(
    poses: FloatArray, new: FloatArray, clearance: float, shapes: ShapeArrays
) -> FloatArray:
    """(N,) first-order limits on lambda from the polygon obstacles (gap - clearance, as for
    circles) and the walls (stop a hair before the chord's first wall crossing)."""
    lam = np.ones(poses.shape[0])
    if shapes.n_polygons:
        gap = polygon_gaps(poses, shapes)
        dec = gap - polygon_gaps(new, shapes)
        room = np.maximum(0.0, gap - clearance)
        limit = np.where(dec > room, room / np.maximum(dec, 1e-300), 1.0)
        lam = np.minimum(lam, limit.min(axis=1))
    if shapes.walls.size:
        t = first_crossing(poses, new, shapes.walls)
        length = np.hypot(new[:, 0] - poses[:, 0], new[:, 1] - poses[:, 1])
        stop = np.maximum(0.0, t - _EDGE / np.maximum(length, 1e-300))
        lam = np.minimum(lam, np.where(t <= 1.0, stop, 1.0))
    return lam


def obstacle_gaps(poses: FloatArray, obstacles: FloatArray) -> FloatArray:
    """(N, K) distances from agents (poses or positions, (N, >= 2)) to obstacle surfaces."""
    dx = poses[:, None, 0] - obstacles[None, :, 0]
    dy = poses[:, None, 1] - obstacles[None, :, 1]
    return np.hypot(dx, dy) - obstacles[None, :, 2]


def guard_velocities(
    poses: FloatArray, u: FloatArray, omega: FloatArray, h: float, r: float, domain: GuardDomain
) -> tuple[FloatArray, np.ndarray, FloatArray]:
    """Scaled linear velocities (N,) so the (sub-)step of length h is safe (module docstring),
    (N,) bool: which agents were slowed because of another agent (not a wall or obstacle), and
    the (N, 3) poses after the guarded step.

    poses: (N, 3); u, omega: (N,); r: the pairs' safety radius [m]; domain: D, its obstacles
    and the clearance (`GuardDomain`). The returned u is u * lambda with lambda in [0, 1].
    """
    obstacles, clearance = domain.obstacles, domain.clearance
    width, height, shapes = domain.width, domain.height, domain.shapes
    # keep a hair above r and the clearance, so that no rounding of another distance formula
    # (hypot here, sqrt of a sum of squares in the bookkeeping) can read the result as inside
    r = r * (1.0 + 1e-12) + 1e-12
    clearance = clearance * (1.0 + 1e-12) + 1e-12
    new = unicycle_step(poses, u, omega, h)
    if not np.any(u):  # turning on the spot moves nobody
        return u, np.zeros(poses.shape[0], dtype=bool), new
    disp = np.abs(u) * h
    reach = r + 2.0 * float(disp.max(initial=0.0)) + 1e-9
    pairs = close_pairs(poses[:, :2], reach)
    inside = (
        (new[:, 0] >= 0) & (new[:, 0] <= width) & (new[:, 1] >= 0) & (new[:, 1] <= height)
    ).all()
    if not pairs.size and not obstacles.size and inside and shapes is None:  # nothing near
        return u, np.zeros(poses.shape[0], dtype=bool), new
    lam = np.ones(poses.shape[0])
    if pairs.size:
        i, j = pairs[:, 0], pairs[:, 1]
        d = np.hypot(*(poses[i, :2] - poses[j, :2]).T)
        half = np.maximum(0.0, 0.5 * (d - r))
        for a, b in ((i, j), (j, i)):
            dec = d - np.hypot(*(new[a, :2] - poses[b, :2]).T)  # shortening by a's own move
            limit = np.where(dec > half, half / np.maximum(dec, 1e-300), 1.0)
            np.minimum.at(lam, a, limit)
    by_pair = lam < 1.0
    if obstacles.size:
        gap = obstacle_gaps(poses, obstacles)
        dec = gap - obstacle_gaps(new, obstacles)
        room = np.maximum(0.0, gap - clearance)
        limit = np.where(dec > room, room / np.maximum(dec, 1e-300), 1.0)
        lam = np.minimum(lam, limit.min(axis=1))
    if shapes is not None:
        lam = np.minimum(lam, _shape_limits(poses, new, clearance, shapes))
    edge = _EDGE  # stop a hair inside the walls, for the same reason as above
    for k, size in ((0, width), (1, height)):
        step = new[:, k] - poses[:, k]
        room_hi = np.maximum(0.0, size - edge - poses[:, k])
        room_lo = np.maximum(0.0, poses[:, k] - edge)
        over = np.where(step > 0, room_hi / np.where(step > 0, step, 1.0), 1.0)
        under = np.where(step < 0, room_lo / np.where(step < 0, -step, 1.0), 1.0)
        lam = np.minimum(lam, np.clip(np.minimum(over, under), 0.0, 1.0))
    scaled = u * lam
    if np.all(lam == 1.0):
        new_scaled = new
    else:
        new_scaled = unicycle_step(poses, scaled, omega, h)
    # the limits above are first order in the step; verify and stop whoever still violates
    for _ in range(poses.shape[0] + 1):
        bad = _violations(poses, new_scaled, pairs, r, obstacles, clearance, width, height, shapes)
        if not np.any(bad & (scaled != 0)):
            break
        if pairs.size:
            by_pair |= bad & np.isin(np.arange(poses.shape[0]), pairs)
        scaled = np.where(bad, 0.0, scaled)
        new_scaled = unicycle_step(poses, scaled, omega, h)
    return scaled, by_pair, new_scaled


def guard_tree(
    poses: FloatArray, u: FloatArray, omega: FloatArray, h: float, r: float, domain: GuardDomain
) -> tuple[FloatArray, np.ndarray, FloatArray]:
    """`guard_velocities` for large teams, compiled (numba): the pairs within reach from
    `close_pairs` (the compiled grid or the k-d tree, as the reference's), the rest
    `kernels.safety.guard_pairs`; the same results."""
    kern = compiled_guard()
    pairs = close_pairs(poses[:, :2], kern.reach(r, u, h)).astype(np.int64)
    return kern.guard_pairs(
        poses, u, omega, h, r, domain.packed, pairs[:, 0].copy(), pairs[:, 1].copy()
    )


__all__ = ["GuardDomain", "compiled_guard", "guard_tree", "guard_velocities", "obstacle_gaps"]
