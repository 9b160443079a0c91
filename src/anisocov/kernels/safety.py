"""Compiled (numba) twin of `model.safety`: the discrete-time guard and the safety state.

`safety.guard_velocities` is the reference: NumPy over the pairs found by `close_pairs`. For a
team of a few agents its cost is the Python and NumPy call overhead of some forty small array
operations per (sub-)step, more than the footprint work of the whole step. `guard` below is the
same algorithm, line for line, as loops over all pairs (O(N^2), used up to
`neighbours.DENSE_MAX` agents); `guard_pairs` is the same given the pairs within `reach` (for
larger teams `safety.guard_tree` finds them), and `safety_state` the same for the per-step
bookkeeping of `recorder.safety_state`. tests/test_safety.py and tests/test_shapes.py check them
against the reference and the guard's guarantees directly.

Every function takes the guard's domain as one value, `domain`: the plain tuple
`safety.GuardDomain.packed`, (width, height, obstacles (K, 3), clearance, walls (W, 4),
poly_edges (E, 4), poly_start (P + 1,) int64): the rectangle [0, width] x [0, height], the
circular obstacles [cx, cy, rho] and the clearance kept from every obstacle, and the polygonal
domain and obstacles (`shapes.ShapeArrays`; no walls and poly_start = [0]: none). A domain that
is the rectangle alone (no obstacle, no polygon: the paper's) comes packed as (width, height)
(`PlainDomain`), and numba compiles every function for it a second time without the obstacle
and polygon parts (issue 27: a paper run never compiles them): the parts that differ are the
`_extra_*` helpers below, chosen by the domain's type when numba types the caller
(`numba.extending.overload`); for the 7-tuple they are the code as it was, for the pair a no-op
(the same numbers: with no obstacle and no polygon those parts change nothing). Importing this
module requires numba.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np
from numba import types
from numba.extending import overload

from . import fastmath  # noqa: F401  (its import runs skip_blas_probe: numba without scipy.linalg)

FullDomain = tuple[float, float, np.ndarray, float, np.ndarray, np.ndarray, np.ndarray]
"""The guard's domain with obstacles or polygons (`safety.GuardDomain.packed`, module docstring)."""

PlainDomain = tuple[float, float]
"""The guard's domain that is the rectangle [0, width] x [0, height] alone (module docstring)."""

Domain = FullDomain | PlainDomain
"""The guard's domain as the kernels take it (`safety.GuardDomain.packed`, module docstring)."""


def _is_plain(domain: Any) -> bool:
    """Is the numba type `domain` a `PlainDomain` (a pair), not the 7-tuple?"""
    return isinstance(domain, types.BaseTuple) and len(domain) == 2


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _wrap(a: float) -> float:
    """`geometry.wrap_angle` for one angle: (-pi, pi]."""
    w = (a + math.pi) % (2.0 * math.pi) - math.pi
    return w + 2.0 * math.pi if w <= -math.pi else w


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _arc(poses: np.ndarray, i: int, u_i: float, w_i: float, h: float, out: np.ndarray) -> None:
    """out[i] = agent i's pose after the exact arc of Eq. (1) over h from poses[i] at speed u_i
    and turn rate w_i (the body of `unicycle`, one agent)."""
    th = poses[i, 2]
    dth = w_i * h
    th1 = th + dth
    if abs(dth) < 1e-9:
        mid = th + 0.5 * dth
        dx = u_i * h * math.cos(mid)
        dy = u_i * h * math.sin(mid)
    else:
        dx = u_i / w_i * (math.sin(th1) - math.sin(th))
        dy = -u_i / w_i * (math.cos(th1) - math.cos(th))
    out[i, 0] = poses[i, 0] + dx
    out[i, 1] = poses[i, 1] + dy
    out[i, 2] = _wrap(th1)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def unicycle(poses: np.ndarray, u: np.ndarray, omega: np.ndarray, h: float) -> np.ndarray:
    """`dynamics.unicycle_step`: the exact arc of Eq. (1) over h; (N, 3) -> (N, 3), N >= 0.
    Raises ValueError, as the reference does, when the shapes do not match."""
    n = poses.shape[0]
    if poses.shape[1] != 3 or u.shape[0] != n or omega.shape[0] != n:
        raise ValueError("poses must have shape (N, 3) [x, y, theta] and u, omega shape (N,)")
    out = np.empty((n, 3))
    for i in range(n):
        _arc(poses, i, u[i], omega[i], h, out)
    return out


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _dist(a: np.ndarray, i: int, b: np.ndarray, j: int) -> float:
    return math.hypot(a[i, 0] - b[j, 0], a[i, 1] - b[j, 1])


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _gap(p: np.ndarray, i: int, obstacles: np.ndarray, k: int) -> float:
    dx = p[i, 0] - obstacles[k, 0]
    dy = p[i, 1] - obstacles[k, 1]
    return math.hypot(dx, dy) - obstacles[k, 2]


@nb.njit(cache=True, nogil=True, error_model="numpy")
def outside(p: np.ndarray, i: int, width: float, height: float) -> bool:
    """Compiled twin of `geometry.outside_rectangle` for agent i of p (N, >=2)."""
    return p[i, 0] < 0 or p[i, 0] > width or p[i, 1] < 0 or p[i, 1] > height


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _inside_edges(x: float, y: float, edges: np.ndarray, a: int, b: int) -> bool:
    """`shapes.inside_edges` of one point against edges[a:b] (even-odd crossing number)."""
    c = False
    for e in range(a, b):
        x0, y0, x1, y1 = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
        if (y0 > y) != (y1 > y):
            xc = (x1 - x0) * (y - y0) / (y1 - y0) + x0
            if x < xc:
                c = not c
    return c


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _poly_gap(p: np.ndarray, i: int, edges: np.ndarray, a: int, b: int) -> float:
    """`shapes.polygon_gaps` of agent i of p for the polygon owning edges[a:b]: the distance
    to its surface, negative inside."""
    px, py = p[i, 0], p[i, 1]
    dmin = np.inf
    for e in range(a, b):
        x0, y0 = edges[e, 0], edges[e, 1]
        ex, ey = edges[e, 2] - x0, edges[e, 3] - y0
        ll = ex * ex + ey * ey
        t = ((px - x0) * ex + (py - y0) * ey) / (ll if ll > 0 else 1.0)
        t = min(max(t, 0.0), 1.0)
        dmin = min(dmin, math.hypot(px - (x0 + t * ex), py - (y0 + t * ey)))
    return -dmin if _inside_edges(px, py, edges, a, b) else dmin


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _first_crossing(
    p0: np.ndarray, p1: np.ndarray, i: int, edges: np.ndarray, a: int, b: int
) -> float:
    """`shapes.first_crossing` of agent i's chord p0[i] -> p1[i] against edges[a:b]."""
    dx = p1[i, 0] - p0[i, 0]
    dy = p1[i, 1] - p0[i, 1]
    best = 2.0
    for e in range(a, b):
        ex = edges[e, 2] - edges[e, 0]
        ey = edges[e, 3] - edges[e, 1]
        ax = edges[e, 0] - p0[i, 0]
        ay = edges[e, 1] - p0[i, 1]
        den = dx * ey - dy * ex
        if den != 0.0:
            t = (ax * ey - ay * ex) / den
            s = (ax * dy - ay * dx) / den
            if t >= 0.0 and t <= 1.0 and s >= 0.0 and s <= 1.0:
                best = min(best, t)
    return best


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _shape_bad(old: np.ndarray, new: np.ndarray, i: int, domain: FullDomain) -> bool:
    """`safety._shape_violations` for agent i."""
    _, _, _, clearance, walls, poly_edges, poly_start = domain
    nw = walls.shape[0]
    if nw:  # int(np.intp(0)): an int64, not the literal 0, so the callees compile once
        if not _inside_edges(new[i, 0], new[i, 1], walls, int(np.intp(0)), nw):
            return True
        if _first_crossing(old, new, i, walls, int(np.intp(0)), nw) <= 1.0:
            return True
    for k in range(poly_start.size - 1):
        a, b = poly_start[k], poly_start[k + 1]
        g_old = _poly_gap(old, i, poly_edges, a, b)
        g_new = _poly_gap(new, i, poly_edges, a, b)
        if g_new < clearance and g_new < g_old:
            return True
        if g_old >= 0.0 and _first_crossing(old, new, i, poly_edges, a, b) <= 1.0:
            return True
    return False


def _extra(domain: Domain) -> bool:
    """Has the domain an obstacle or a polygon (walls or polygon obstacles)? (compiled only)"""
    raise NotImplementedError("compiled only (numba overload)")


@overload(_extra, jit_options={"error_model": "numpy", "nogil": True})
def _extra_impl(domain):  # type: ignore[no-untyped-def]
    if _is_plain(domain):
        return lambda domain: False

    def impl(domain):  # type: ignore[no-untyped-def]
        _, _, obstacles, _, walls, _, poly_start = domain
        return obstacles.shape[0] > 0 or walls.shape[0] > 0 or poly_start.size > 1

    return impl


def _extra_raised(domain: Domain) -> Domain:
    """The domain with its clearance raised (`_raised`); a plain domain as it is."""
    raise NotImplementedError("compiled only (numba overload)")


@overload(_extra_raised, jit_options={"error_model": "numpy", "nogil": True})
def _extra_raised_impl(domain):  # type: ignore[no-untyped-def]
    if _is_plain(domain):
        return lambda domain: domain

    def impl(domain):  # type: ignore[no-untyped-def]
        width, height, obstacles, clearance, walls, poly_edges, poly_start = domain
        return (width, height, obstacles, _raised(clearance), walls, poly_edges, poly_start)

    return impl


def _extra_bad(old: np.ndarray, new: np.ndarray, domain: Domain, bad: np.ndarray) -> None:
    """`_violations`' obstacle and polygon part: bad[i] = True for each agent whose move ends
    within an obstacle's clearance, or against a polygon, worse than it started."""
    raise NotImplementedError("compiled only (numba overload)")


@overload(_extra_bad, jit_options={"error_model": "numpy", "nogil": True})
def _extra_bad_impl(old, new, domain, bad):  # type: ignore[no-untyped-def]
    if _is_plain(domain):
        return lambda old, new, domain, bad: None

    def impl(old, new, domain, bad):  # type: ignore[no-untyped-def]
        _, _, obstacles, clearance, walls, _, poly_start = domain
        n = old.shape[0]
        for i in range(n):
            for k in range(obstacles.shape[0]):
                g_new = _gap(new, i, obstacles, k)
                if g_new < clearance and g_new < _gap(old, i, obstacles, k):
                    bad[i] = True
        if walls.shape[0] or poly_start.size > 1:
            for i in range(n):
                if _shape_bad(old, new, i, domain):
                    bad[i] = True

    return impl


def _extra_limit(poses: np.ndarray, new: np.ndarray, i: int, domain: Domain, lam_i: float) -> float:
    """`_limits`' obstacle and polygon part for agent i: lam_i lowered by each obstacle's room,
    then by the polygons' and the walls' (`_shape_limit`)."""
    raise NotImplementedError("compiled only (numba overload)")


@overload(_extra_limit, jit_options={"error_model": "numpy", "nogil": True})
def _extra_limit_impl(poses, new, i, domain, lam_i):  # type: ignore[no-untyped-def]
    if _is_plain(domain):
        return lambda poses, new, i, domain, lam_i: lam_i

    def impl(poses, new, i, domain, lam_i):  # type: ignore[no-untyped-def]
        _, _, obstacles, clearance, walls, _, poly_start = domain
        for k in range(obstacles.shape[0]):
            gap = _gap(poses, i, obstacles, k)
            dec = gap - _gap(new, i, obstacles, k)
            room = max(0.0, gap - clearance)
            if dec > room:
                lam_i = min(lam_i, room / max(dec, 1e-300))
        if walls.shape[0] > 0 or poly_start.size > 1:
            lam_i = min(lam_i, _shape_limit(poses, new, i, domain))
        return lam_i

    return impl


def _extra_state(
    pos: np.ndarray, i: int, domain: Domain, gmin: float, out: bool
) -> tuple[float, bool]:
    """`safety_state`'s obstacle and polygon part for agent i: (gmin lowered by its obstacle
    and polygon gaps, out or agent i outside the walls)."""
    raise NotImplementedError("compiled only (numba overload)")


@overload(_extra_state, jit_options={"error_model": "numpy", "nogil": True})
def _extra_state_impl(pos, i, domain, gmin, out):  # type: ignore[no-untyped-def]
    if _is_plain(domain):
        return lambda pos, i, domain, gmin, out: (gmin, out)

    def impl(pos, i, domain, gmin, out):  # type: ignore[no-untyped-def]
        _, _, obstacles, _, walls, poly_edges, poly_start = domain
        for k in range(obstacles.shape[0]):
            gmin = min(gmin, _gap(pos, i, obstacles, k))
        first = int(np.intp(0))  # an int64, not the literal 0 (`_shape_bad`)
        if walls.shape[0] and not _inside_edges(pos[i, 0], pos[i, 1], walls, first, walls.shape[0]):
            out = True
        for k in range(poly_start.size - 1):
            gmin = min(gmin, _poly_gap(pos, i, poly_edges, poly_start[k], poly_start[k + 1]))
        return gmin, out

    return impl


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _violations(
    old: np.ndarray,
    new: np.ndarray,
    pi_: np.ndarray,
    pj_: np.ndarray,
    r: float,
    domain: Domain,
) -> np.ndarray:
    """`safety._violations`: (N,) agents whose move ends in a violation it made worse."""
    width, height = domain[0], domain[1]
    n = old.shape[0]
    bad = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        bad[i] = outside(new, i, width, height)
    for p in range(pi_.size):
        i, j = pi_[p], pj_[p]
        d_old = _dist(old, i, old, j)
        d_new = _dist(new, i, new, j)
        di = d_old - _dist(new, i, old, j)
        dj = d_old - _dist(old, i, new, j)
        if d_new < r and d_new < d_old:
            neither = di <= 0 and dj <= 0
            if di > 0 or neither:
                bad[i] = True
            if dj > 0 or neither:
                bad[j] = True
    _extra_bad(old, new, domain, bad)
    return bad


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _raised(x: float) -> float:
    """A hair above r or the clearance, so that no rounding of another distance formula
    (hypot here, sqrt of a sum of squares in the bookkeeping) reads a guarded end as inside."""
    return x * (1.0 + 1e-12) + 1e-12


@nb.njit(cache=True, nogil=True, error_model="numpy")
def reach(r: float, u: np.ndarray, h: float) -> float:
    """Distance within which two agents can meet in this (sub-)step: raised r + 2 max |u| h."""
    dmax = 0.0
    for i in range(u.shape[0]):
        dmax = max(dmax, abs(u[i]) * h)
    return _raised(r) + 2.0 * dmax + 1e-9


@nb.njit(cache=True, nogil=True, error_model="numpy")
def guard(
    poses: np.ndarray,
    u: np.ndarray,
    omega: np.ndarray,
    h: float,
    r: float,
    domain: Domain,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`safety.guard_velocities` (same arguments, the domain packed; same results): (scaled u
    (N,), braked by a pair (N,) bool, guarded poses (N, 3)). The pairs within reach from all
    pairs."""
    n = poses.shape[0]
    reach2 = reach(r, u, h) ** 2
    npairs = 0
    pi_ = np.empty(n * (n - 1) // 2, dtype=np.int64)
    pj_ = np.empty(n * (n - 1) // 2, dtype=np.int64)
    for i in range(n):
        for j in range(i + 1, n):
            dx = poses[i, 0] - poses[j, 0]
            dy = poses[i, 1] - poses[j, 1]
            if dx * dx + dy * dy < reach2:
                pi_[npairs] = i
                pj_[npairs] = j
                npairs += 1
    return guard_pairs(poses, u, omega, h, r, domain, pi_[:npairs], pj_[:npairs])


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _shape_limit(poses: np.ndarray, new: np.ndarray, i: int, domain: FullDomain) -> float:
    """`safety._shape_limits` for agent i."""
    _, _, _, clearance, walls, poly_edges, poly_start = domain
    lam = 1.0
    for k in range(poly_start.size - 1):
        a, b = poly_start[k], poly_start[k + 1]
        gap = _poly_gap(poses, i, poly_edges, a, b)
        dec = gap - _poly_gap(new, i, poly_edges, a, b)
        room = max(0.0, gap - clearance)
        if dec > room:
            lam = min(lam, room / max(dec, 1e-300))
    if walls.shape[0]:
        t = _first_crossing(poses, new, i, walls, int(np.intp(0)), walls.shape[0])
        if t <= 1.0:
            length = math.hypot(new[i, 0] - poses[i, 0], new[i, 1] - poses[i, 1])
            lam = min(lam, max(0.0, t - 1e-9 / max(length, 1e-300)))
    return lam


@nb.njit(cache=True, nogil=True, error_model="numpy")
def guard_pairs(
    poses: np.ndarray,
    u: np.ndarray,
    omega: np.ndarray,
    h: float,
    r: float,
    domain: Domain,
    pi_: np.ndarray,
    pj_: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The guard given the pairs (pi_, pj_) within `reach`: the first-order limits lambda
    (`_limits`), then the verification of u lambda (`_verified`). r and the domain's
    clearance as given (they are raised by a hair here)."""
    width, height = domain[0], domain[1]
    r = _raised(r)
    domain = _extra_raised(domain)
    new = unicycle(poses, u, omega, h)
    n = poses.shape[0]
    by_pair = np.zeros(n, dtype=np.bool_)
    if not np.any(u != 0.0):  # turning on the spot moves nobody
        return u.copy(), by_pair, new
    inside = True
    for i in range(n):
        if outside(new, i, width, height):
            inside = False
    if pi_.size == 0 and inside and not _extra(domain):
        return u.copy(), by_pair, new
    lam = _limits(poses, new, pi_, pj_, r, domain, by_pair)
    return _verified(poses, u, omega, h, lam, pi_, pj_, r, domain, by_pair, new)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _limits(
    poses: np.ndarray,
    new: np.ndarray,
    pi_: np.ndarray,
    pj_: np.ndarray,
    r: float,
    domain: Domain,
    by_pair: np.ndarray,
) -> np.ndarray:
    """The first-order limits lambda (N,) of the guard (`safety`'s docstring) for the move
    poses -> new: each pair's half margin, then per agent the obstacles' room, the polygons'
    and the walls' (`_shape_limit`) and the rectangle's; by_pair[i] = a pair limits agent i."""
    width, height = domain[0], domain[1]
    n = poses.shape[0]
    lam = np.ones(n)
    for p in range(pi_.size):
        i, j = pi_[p], pj_[p]
        d = _dist(poses, i, poses, j)
        half = max(0.0, 0.5 * (d - r))
        for a, b in ((i, j), (j, i)):
            dec = d - _dist(new, a, poses, b)  # shortening by a's own move
            if dec > half:
                lam[a] = min(lam[a], half / max(dec, 1e-300))
    for i in range(n):
        by_pair[i] = lam[i] < 1.0
        lam[i] = _extra_limit(poses, new, i, domain, lam[i])
        edge = 1e-9  # stop a hair inside the walls
        for c, size in ((0, width), (1, height)):
            step = new[i, c] - poses[i, c]
            over = max(0.0, size - edge - poses[i, c]) / step if step > 0 else 1.0
            under = max(0.0, poses[i, c] - edge) / -step if step < 0 else 1.0
            lam[i] = min(lam[i], min(max(min(over, under), 0.0), 1.0))
    return lam


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _verified(
    poses: np.ndarray,
    u: np.ndarray,
    omega: np.ndarray,
    h: float,
    lam: np.ndarray,
    pi_: np.ndarray,
    pj_: np.ndarray,
    r: float,
    domain: Domain,
    by_pair: np.ndarray,
    new: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u lambda, by_pair, the poses after it), checked: the limits are first order in the
    step, so whoever still violates (`_violations`) stops (u = 0), up to N + 1 rounds; new is
    the unguarded move (the result where lambda = 1 for all), overwritten: each round redoes
    the arcs (`_arc`) of the agents whose speed it changed only, not the whole team's (the
    same numbers: an agent's arc depends on its own pose, u and omega alone)."""
    n = poses.shape[0]
    scaled = u * lam
    new_scaled = new  # the unguarded move, redone (in place) for the agents whose u changes:
    for i in range(n):  # where lambda = 1, u lambda is u itself and its arc new's row
        if lam[i] != 1.0:
            _arc(poses, i, scaled[i], omega[i], h, new_scaled)
    in_pair = np.zeros(n, dtype=np.bool_)
    for p in range(pi_.size):
        in_pair[pi_[p]] = True
        in_pair[pj_[p]] = True
    for _ in range(n + 1):
        bad = _violations(poses, new_scaled, pi_, pj_, r, domain)
        moving_bad = False
        for i in range(n):
            moving_bad = moving_bad or (bad[i] and scaled[i] != 0)
        if not moving_bad:
            break
        for i in range(n):
            if bad[i]:
                by_pair[i] = by_pair[i] or in_pair[i]
                scaled[i] = 0.0
                _arc(poses, i, 0.0, omega[i], h, new_scaled)  # the others' arcs are unchanged
    return scaled, by_pair, new_scaled


@nb.njit(cache=True, nogil=True, error_model="numpy")
def safety_state(pos: np.ndarray, domain: Domain) -> tuple[float, float, bool]:
    """(smallest pair distance, smallest obstacle gap, some agent outside D) at (N, >= 2)
    positions: the quantities of `recorder.safety_state` (inf where there is no pair or no
    obstacle). With a polygonal domain, outside its polygon or in a hole counts as outside D,
    and the gaps of the polygon obstacles count with the circles'."""
    width, height = domain[0], domain[1]
    n = pos.shape[0]
    d2min = np.inf
    for i in range(n):
        for j in range(i + 1, n):
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            d2min = min(d2min, dx * dx + dy * dy)
    gmin = np.inf
    out = False
    for i in range(n):
        out = out or outside(pos, i, width, height)
        gmin, out = _extra_state(pos, i, domain, gmin, out)
    return math.sqrt(d2min), gmin, out


__all__ = [
    "Domain",
    "FullDomain",
    "PlainDomain",
    "guard",
    "guard_pairs",
    "outside",
    "reach",
    "safety_state",
    "unicycle",
]
