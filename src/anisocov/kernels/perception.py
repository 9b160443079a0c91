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
    n_agents = 0
    for i in range(n):
        if count[i]:
            n_agents += 1
    agents = np.empty(n_agents, dtype=np.intp)
    starts = np.empty(n_agents + 1, dtype=np.intp)
    first = np.empty(n, dtype=np.intp)  # next slot of each observer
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


__all__ = [
    "close_pairs_small",
    "closing_pairs",
    "grid_pairs",
    "pair_frames",
    "perceived",
    "some_unseen",
]
