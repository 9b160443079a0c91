"""Compiled (numba) neighbour pairs for small teams (issue 16, target (a)).

`neighbours.close_pairs` is the reference: for up to `neighbours.DENSE_MAX` agents it forms
the N (N - 1) / 2 squared distances with a handful of NumPy calls, which for the four agents
of the paper costs some ten microseconds per call, twice a step (perception and the blind-
closing check), more than the footprint deposit of one agent. `close_pairs_small` is the same
test, d^2 = (x_i - x_j)^2 + (y_i - y_j)^2 < radius^2 in the same floating-point operations, as
a loop over the pairs i < j in the order of `numpy.triu_indices`, so it returns the same
(P, 2) array (tests/test_step_speed.py checks it against the reference bit for bit).

`pair_frames` and `perceived` are the agent-to-agent part of `perception.perceive` for a team
with one sensor (issue 16, case (b)): the offsets of each pair in the body frame of either
agent, and, from their bearings, who perceives whom, in the order in which the loop of
`perception.perceive` appends them (its rows path, which the other cases take). The bearing
itself, np.arctan2 of those offsets, stays with NumPy, whose arctan2 rounds differently from
the C library's that numba would call (np.cos, np.sin and np.hypot round as the C library
does). `closing_pairs` and `some_unseen` are, with `pair_frames`, the same for
`perception.blind_closing` of such a team.

`world_frames` and `world_perceived` are the rest of `perception.perceive` (issue 26): the
circular obstacles, each perceived by its surface point nearest to the agent,
c + rho (q - c) / max(|q - c|, 1e-12); the polygon obstacles, by the nearest point of their
edges (`edges.nearest_points`: the clamped projection on each edge, the first nearest edge);
a mixed team, each observer with its own R_i, alpha_i; and the ring, all as its rows path
(`perception.perceive_reference`) computes and orders them: per observer its agents, then its
circles, then its polygons, with the same floats. The bearings again by np.arctan2, between
the two calls.
Importing this module requires numba.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .neighbours import grid_close_pairs


@nb.njit(cache=True, nogil=True, error_model="numpy")
def close_pairs_small(pos: np.ndarray, radius: float) -> np.ndarray:
    """(P, 2) intp index pairs i < j with |p_i - p_j| < radius, in row-major (i, then j)
    order; pos: (N, 2) or (N, >= 2) (columns 0 and 1 are read). Empty for N < 2 or
    radius <= 0, as `neighbours.close_pairs`."""
    n = pos.shape[0]
    if n < 2 or radius <= 0:
        return np.zeros((0, 2), dtype=np.intp)
    r2 = radius * radius
    out = np.empty((n * (n - 1) // 2, 2), dtype=np.intp)
    p = 0
    for i in range(n - 1):
        xi = pos[i, 0]
        yi = pos[i, 1]
        for j in range(i + 1, n):
            dx = xi - pos[j, 0]
            dy = yi - pos[j, 1]
            if dx * dx + dy * dy < r2:
                out[p, 0] = i
                out[p, 1] = j
                p += 1
    return out[:p].copy()


@nb.njit(cache=True, nogil=True, error_model="numpy")
def grid_pairs(poses: np.ndarray, radius: float) -> tuple[np.ndarray, bool]:
    """`neighbours.close_pairs(poses[:, :2], radius)` for more than `neighbours.DENSE_MAX`
    agents, as one call: ((P, 2) intp pairs of the compiled grid search, True), or (no pairs,
    False) where `close_pairs` would ask the k-d tree instead (a non-finite position, or the
    points spread over too many bins): then the caller asks `close_pairs`."""
    n = poses.shape[0]
    if n < 2 or radius <= 0:
        return np.zeros((0, 2), dtype=np.intp), True
    pos = np.empty((n, 2))
    for i in range(n):
        if not (np.isfinite(poses[i, 0]) and np.isfinite(poses[i, 1])):
            return np.zeros((0, 2), dtype=np.intp), False
        pos[i, 0] = poses[i, 0]
        pos[i, 1] = poses[i, 1]
    return grid_close_pairs(pos, radius)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def pair_frames(
    seen: np.ndarray, pairs: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The arithmetic of `perception.perceive` (its rows path) on (P, 2) pairs (a, b) of (N, 3)
    poses.

    Returns (ys, xs, d2, d): ys, xs, d2 (2P,) for the P observers a seeing b, then the P
    observers b seeing a, with (dx, dy) = target - observer, ys = cos(theta) dy - sin(theta) dx,
    xs = cos(theta) dx + sin(theta) dy, d2 = dx^2 + dy^2 (`sensing.detects`, whose bearing is
    arctan2(ys, xs)); d (P,) = hypot(x_a - x_b, y_a - y_b)."""
    p = pairs.shape[0]
    ys = np.empty(2 * p)
    xs = np.empty(2 * p)
    d2 = np.empty(2 * p)
    d = np.empty(p)
    for k in range(p):
        a = pairs[k, 0]
        b = pairs[k, 1]
        d[k] = math.hypot(seen[a, 0] - seen[b, 0], seen[a, 1] - seen[b, 1])
        for q, o, t in ((k, a, b), (k + p, b, a)):
            dx = seen[t, 0] - seen[o, 0]
            dy = seen[t, 1] - seen[o, 1]
            c = math.cos(seen[o, 2])
            sn = math.sin(seen[o, 2])
            d2[q] = dx * dx + dy * dy
            ys[q] = c * dy - sn * dx
            xs[q] = c * dx + sn * dy
    return ys, xs, d2, d


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _detects(phi: float, d2: float, half_angle: float, lim: float, r2: float) -> bool:
    """`sensing.detects` of one target at bearing phi and squared distance d2: in the forward
    or the rear sector (|phi| < alpha or |phi| > lim = pi - alpha) and 0 < d2 < r2 = R^2."""
    ph = abs(phi)
    return (ph < half_angle or ph > lim) and d2 < r2 and d2 > 0


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _groups(count: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The observers' groups from their (N,) counts of perceived rows: `agents` (G,) the
    observers with at least one, in index order; `starts` (G + 1,) each group's first row
    (the last entry the rows' total M); `first` (N,) each observer's first row (set only for
    the observers in `agents`)."""
    n = count.size
    n_agents = 0
    for i in range(n):
        if count[i]:
            n_agents += 1
    agents = np.empty(n_agents, dtype=np.intp)
    starts = np.empty(n_agents + 1, dtype=np.intp)
    first = np.empty(n, dtype=np.intp)
    g = 0
    m = 0
    for i in range(n):
        if count[i]:
            agents[g] = i
            starts[g] = m
            first[i] = m
            m += count[i]
            g += 1
    starts[n_agents] = m
    return agents, starts, first


@nb.njit(cache=True, nogil=True, error_model="numpy")
def perceived(
    pairs: np.ndarray,
    phi: np.ndarray,
    d2: np.ndarray,
    d: np.ndarray,
    half_angle: float,
    r2: float,
    ring: float,
    n: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Who perceives whom, from `pair_frames` and phi = np.arctan2(ys, xs) (2P,): observer o
    perceives target t when t is in S_o (|phi| < alpha or |phi| > pi - alpha, 0 < d2 < r2 =
    R^2: `sensing.detects`) or closer than `ring` (d < ring: by the ring alone when not in S_o).

    Returns (target (M,) intp, by_ring (M,) bool, agents (A,) intp, starts (A + 1,) intp,
    ringed (A,) bool): the M perceptions grouped by observer, the observers in increasing
    order (agents), observer agents[g]'s targets being target[starts[g]:starts[g + 1]] in the
    order of `perception.perceive`'s rows path (the pairs as observer a, then as observer b,
    each in pair order); ringed[g]: some of them by the ring alone."""
    p = pairs.shape[0]
    lim = np.pi - half_angle
    keep = np.zeros(2 * p, dtype=np.bool_)
    ringq = np.zeros(2 * p, dtype=np.bool_)
    count = np.zeros(n + 1, dtype=np.intp)
    for q in range(2 * p):
        k = q if q < p else q - p
        sees = _detects(phi[q], d2[q], half_angle, lim, r2)
        near = d[k] < ring
        if sees or near:
            keep[q] = True
            ringq[q] = not sees
            count[pairs[k, 0] if q < p else pairs[k, 1]] += 1
    agents, starts, first = _groups(count[:n])
    n_agents = agents.size
    m = starts[n_agents]
    target = np.empty(m, dtype=np.intp)
    by_ring = np.empty(m, dtype=np.bool_)
    ringed = np.zeros(n_agents, dtype=np.bool_)
    for q in range(2 * p):
        if keep[q]:
            k = q if q < p else q - p
            o = pairs[k, 0] if q < p else pairs[k, 1]
            t = pairs[k, 1] if q < p else pairs[k, 0]
            target[first[o]] = t
            by_ring[first[o]] = ringq[q]
            first[o] += 1
    for g in range(n_agents):
        for e in range(starts[g], starts[g + 1]):
            ringed[g] = ringed[g] or by_ring[e]
    return target, by_ring, agents, starts, ringed


@nb.njit(cache=True, nogil=True, error_model="numpy")
def closing_pairs(before: np.ndarray, after: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """The (C, 2) rows of (P, 2) pairs that got closer from (N, 3) `before` to `after`:
    hypot(after) < hypot(before) - 1e-12, as `perception.blind_closing` tests them."""
    keep = np.zeros(pairs.shape[0], dtype=np.bool_)
    c = 0
    for k in range(pairs.shape[0]):
        i = pairs[k, 0]
        j = pairs[k, 1]
        d0 = math.hypot(before[i, 0] - before[j, 0], before[i, 1] - before[j, 1])
        d1 = math.hypot(after[i, 0] - after[j, 0], after[i, 1] - after[j, 1])
        if d1 < d0 - 1e-12:
            keep[k] = True
            c += 1
    out = np.empty((c, 2), dtype=pairs.dtype)
    c = 0
    for k in range(pairs.shape[0]):
        if keep[k]:
            out[c, 0] = pairs[k, 0]
            out[c, 1] = pairs[k, 1]
            c += 1
    return out


@nb.njit(cache=True, nogil=True, error_model="numpy")
def some_unseen(phi: np.ndarray, d2: np.ndarray, half_angle: float, r2: float) -> bool:
    """Is there a pair k of C (`pair_frames` of C pairs, phi = np.arctan2(ys, xs), (2C,))
    where neither agent has the other in its S_i (`sensing.detects` both ways)?"""
    c = phi.shape[0] // 2
    lim = np.pi - half_angle
    for k in range(c):
        seen = False
        for q in (k, k + c):
            if _detects(phi[q], d2[q], half_angle, lim, r2):
                seen = True
        if not seen:
            return True
    return False


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _body_frame(
    seen: np.ndarray, o: int, tx: float, ty: float, ys: np.ndarray, xs: np.ndarray,
    d2: np.ndarray, q: int,
) -> None:  # fmt: skip
    """Slot q of ys, xs, d2: the point (tx, ty) in the body frame of the agent at seen[o], as
    `sensing.detects` forms it ((dx, dy) = point - agent; its bearing is arctan2(ys, xs))."""
    dx = tx - seen[o, 0]
    dy = ty - seen[o, 1]
    c = math.cos(seen[o, 2])
    sn = math.sin(seen[o, 2])
    d2[q] = dx * dx + dy * dy
    ys[q] = c * dy - sn * dx
    xs[q] = c * dx + sn * dy


@nb.njit(cache=True, nogil=True, error_model="numpy")
def world_frames(
    seen: np.ndarray,
    pairs: np.ndarray,
    circles: np.ndarray,
    poly_edges: np.ndarray,
    poly_start: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The arithmetic of `perception.perceive_reference` for agents, circles and polygons.

    seen (N, 3) poses, pairs (P, 2) from the pair search, circles (K, 3) [cx, cy, rho],
    poly_edges (F, 4) and poly_start (Pp + 1,) (`edges.ShapeArrays`). Returns (ys, xs, d2,
    d, near): ys, xs, d2 (2P + N K + N Pp,) the body-frame offsets and squared distances of
    the targets as `sensing.detects` forms them: first the 2P of `pair_frames`, then agent i's
    nearest point of circle k at 2P + i K + k, then of polygon k at 2P + N K + i Pp + k;
    d (P,) the pairs' distances; near (N K + N Pp, 2) those nearest points, in the same order.
    A circle's nearest point is c + (rho (q - c)) / max(hypot(q - c), 1e-12); a polygon's is
    that of its first nearest edge, a + clip(((q - a) . e) / |e|^2, 0, 1) e (`edges.
    edge_distances`, `nearest_points`)."""
    n = seen.shape[0]
    p = pairs.shape[0]
    kc = circles.shape[0]
    kp = poly_start.shape[0] - 1
    m = 2 * p + n * kc + n * kp
    ys = np.empty(m)
    xs = np.empty(m)
    d2 = np.empty(m)
    d = np.empty(p)
    near = np.empty((n * kc + n * kp, 2))
    for k in range(p):
        a = pairs[k, 0]
        b = pairs[k, 1]
        d[k] = math.hypot(seen[a, 0] - seen[b, 0], seen[a, 1] - seen[b, 1])
        _body_frame(seen, a, seen[b, 0], seen[b, 1], ys, xs, d2, k)
        _body_frame(seen, b, seen[a, 0], seen[a, 1], ys, xs, d2, k + p)
    for i in range(n):
        for k in range(kc):
            cx = circles[k, 0]
            cy = circles[k, 1]
            rho = circles[k, 2]
            ox = seen[i, 0] - cx
            oy = seen[i, 1] - cy
            dist = math.hypot(ox, oy)
            den = 1e-12 if dist < 1e-12 else dist  # np.maximum(dist, 1e-12): NaN stays NaN
            r = i * kc + k
            near[r, 0] = cx + rho * ox / den
            near[r, 1] = cy + rho * oy / den
            _body_frame(seen, i, near[r, 0], near[r, 1], ys, xs, d2, 2 * p + r)
    for i in range(n):
        px = seen[i, 0]
        py = seen[i, 1]
        for k in range(kp):
            best = -1.0
            bx = 0.0
            by = 0.0
            for e in range(poly_start[k], poly_start[k + 1]):
                x0 = poly_edges[e, 0]
                y0 = poly_edges[e, 1]
                ex = poly_edges[e, 2] - x0
                ey = poly_edges[e, 3] - y0
                ll = ex * ex + ey * ey
                t = ((px - x0) * ex + (py - y0) * ey) / (ll if ll > 0 else 1.0)
                if not math.isnan(t):  # np.clip(t, 0, 1), NaN kept
                    t = t if t > 0.0 else 0.0
                    t = t if t < 1.0 else 1.0
                nx_ = x0 + t * ex
                ny_ = y0 + t * ey
                dist = math.hypot(px - nx_, py - ny_)
                # np.argmin: the first smallest, or the first NaN
                if e == poly_start[k] or (
                    not math.isnan(best) and (math.isnan(dist) or dist < best)
                ):
                    best = dist
                    bx = nx_
                    by = ny_
            r = n * kc + i * kp + k
            near[r, 0] = bx
            near[r, 1] = by
            _body_frame(seen, i, bx, by, ys, xs, d2, 2 * p + r)
    return ys, xs, d2, d, near


@nb.njit(cache=True, nogil=True, error_model="numpy")
def world_perceived(
    seen: np.ndarray,
    speeds: np.ndarray,
    pairs: np.ndarray,
    phi: np.ndarray,
    d2: np.ndarray,
    d: np.ndarray,
    near: np.ndarray,
    circles: np.ndarray,
    n_polygons: int,
    radius: np.ndarray,
    half_angle: np.ndarray,
    ring: float,
    safety_radius: float,
    clearance: float,
    obstacle_detection: float,
) -> tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
    np.ndarray, np.ndarray, np.ndarray,
]:  # fmt: skip
    """Who perceives what, from `world_frames` and phi = np.arctan2(ys, xs), as the fields of
    each observer's `Neighbours` (`perception.perceive_reference`): observer i perceives a
    target whose offset lies in its S_i (|phi| < alpha_i or |phi| > pi - alpha_i, 0 < d2 <
    R_i^2: `sensing.detects_each`), and an agent closer than `ring` (by the ring alone when
    not in S_i). radius, half_angle (N,): each observer's R_i, alpha_i.

    Returns (positions (M, 2), headings, speeds, radius, safety, detection, by_ring (M,),
    agents (A,), starts (A + 1,), ringed (A,)): the M perceptions grouped by observer, the
    observers in increasing order, agents[g]'s being rows starts[g]:starts[g + 1] in the
    order of the reference (its agents, then circles, then polygons); an agent target has
    its pose, speed, radius 0, safety r and detection R_i; circle k has its centre, 0, 0,
    rho_k, the clearance and `obstacle_detection`; a polygon its nearest point, 0, 0, 0, the
    clearance and `obstacle_detection`; ringed[g]: some of them by the ring alone."""
    n = seen.shape[0]
    p = pairs.shape[0]
    kc = circles.shape[0]
    m_all = phi.shape[0]
    keep = np.zeros(m_all, dtype=np.bool_)
    ringq = np.zeros(m_all, dtype=np.bool_)
    owner = np.empty(m_all, dtype=np.intp)
    count = np.zeros(n, dtype=np.intp)
    for q in range(m_all):
        if q < 2 * p:
            k = q if q < p else q - p
            o = pairs[k, 0] if q < p else pairs[k, 1]
        elif q < 2 * p + n * kc:
            o = (q - 2 * p) // kc
        else:
            o = (q - 2 * p - n * kc) // n_polygons
        owner[q] = o
        sees = _detects(phi[q], d2[q], half_angle[o], np.pi - half_angle[o], radius[o] * radius[o])
        by_ring = False
        if q < 2 * p and not sees:
            by_ring = d[q if q < p else q - p] < ring
        if sees or by_ring:
            keep[q] = True
            ringq[q] = by_ring
            count[o] += 1
    agents, starts, nxt = _groups(count)
    n_agents = agents.size
    m = starts[n_agents]
    pos = np.empty((m, 2))
    head = np.empty(m)
    spd = np.empty(m)
    rad = np.empty(m)
    safe = np.empty(m)
    det = np.empty(m)
    by_ring_out = np.empty(m, dtype=np.bool_)
    for q in range(m_all):
        if not keep[q]:
            continue
        o = owner[q]
        s = nxt[o]
        nxt[o] += 1
        by_ring_out[s] = ringq[q]
        if q < 2 * p:
            k = q if q < p else q - p
            t = pairs[k, 1] if q < p else pairs[k, 0]
            pos[s, 0] = seen[t, 0]
            pos[s, 1] = seen[t, 1]
            head[s] = seen[t, 2]
            spd[s] = speeds[t]
            rad[s] = 0.0
            safe[s] = safety_radius
            det[s] = radius[o]
            continue
        r = q - 2 * p
        if r < n * kc:
            k = r - o * kc
            pos[s, 0] = circles[k, 0]
            pos[s, 1] = circles[k, 1]
            rad[s] = circles[k, 2]
        else:
            pos[s, 0] = near[r, 0]
            pos[s, 1] = near[r, 1]
            rad[s] = 0.0
        head[s] = 0.0
        spd[s] = 0.0
        safe[s] = clearance
        det[s] = obstacle_detection
    ringed = np.zeros(n_agents, dtype=np.bool_)
    for g in range(n_agents):
        for e in range(starts[g], starts[g + 1]):
            ringed[g] = ringed[g] or by_ring_out[e]
    return pos, head, spd, rad, safe, det, by_ring_out, agents, starts, ringed


__all__ = [
    "close_pairs_small",
    "closing_pairs",
    "grid_pairs",
    "pair_frames",
    "perceived",
    "some_unseen",
    "world_frames",
    "world_perceived",
]
