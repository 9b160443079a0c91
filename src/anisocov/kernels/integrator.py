"""Compiled (numba) twin of `sim.integrator`: the guarded move of one (sub-)step in one call.

`integrator.Integrator.move` drives the unicycle (1) through the discrete-time guard and keeps
its books: which agents the guard cut (u_safe != u), whether a pair braked one, the [u, omega]
each agent drove, the path length sum |u| h and the largest |u|, |omega| (`recorder.Motion`).
With the compiled guard (`kernels.safety.guard`, up to `neighbours.DENSE_MAX` agents) that
bookkeeping, a dozen NumPy calls on arrays of four entries, cost more than the guard itself;
`guarded_move` does both in one call, with the same arithmetic element by element (so the same
numbers: tests/test_step_speed.py runs whole scenarios both ways); `tree_move` is the same for
larger teams in a rectangle, its pairs from the compiled grid search (tests/test_tree_move.py).
The domain is the guard's, one tuple (`kernels.safety`). Importing this module requires
numba."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .neighbours import grid_nearest_distance
from .perception import grid_pairs
from .safety import Domain, guard, guard_pairs, outside, reach


@nb.njit(cache=True, nogil=True, error_model="numpy")
def guarded_move(
    poses: np.ndarray,
    u: np.ndarray,
    omega: np.ndarray,
    h: float,
    r: float,
    domain: Domain,
    guarded: np.ndarray,
    path_length: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, bool, bool, float, float]:
    """`kernels.safety.guard(poses, u, omega, h, r, domain)` and the books of the move.

    Returns (new poses (N, 3), applied (N, 2) = [u_safe, omega], some agent braked by a pair,
    some agent cut (u_safe != u), max |u_safe|, max |omega|) (`_abs_max`); in place,
    guarded (N,) bool |= (u_safe != u) and path_length (N,) += |u_safe| h, as
    `Integrator.move_reference` and `Recorder.drove` do. Two arrays come back, not the guard's three
    and a mask: each array returned to Python costs about as much as the bookkeeping.
    """
    safe, by_pair, new = guard(poses, u, omega, h, r, domain)
    applied, any_pair, any_cut = _books(safe, by_pair, u, omega, h, guarded, path_length)
    return new, applied, any_pair, any_cut, _abs_max(safe), _abs_max(omega)


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _books(
    safe: np.ndarray,
    by_pair: np.ndarray,
    u: np.ndarray,
    omega: np.ndarray,
    h: float,
    guarded: np.ndarray,
    path_length: np.ndarray,
) -> tuple[np.ndarray, bool, bool]:
    """The books of a guarded move of length h: (applied (N, 2) = [u_safe, omega], some agent
    braked by a pair, some agent cut (u_safe != u)); in place, guarded |= (u_safe != u) and
    path_length += |u_safe| h."""
    n = u.shape[0]
    applied = np.empty((n, 2))
    any_pair = False
    any_cut = False
    for i in range(n):
        if safe[i] != u[i]:
            guarded[i] = True
            any_cut = True
        any_pair = any_pair or by_pair[i]
        applied[i, 0] = safe[i]
        applied[i, 1] = omega[i]
        path_length[i] += abs(safe[i]) * h
    return applied, any_pair, any_cut


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _finite_xy(pos: np.ndarray) -> bool:
    """Are columns 0 and 1 of (N, >= 2) pos all finite (`neighbours._gridded`'s test)?"""
    for i in range(pos.shape[0]):
        if not (np.isfinite(pos[i, 0]) and np.isfinite(pos[i, 1])):
            return False
    return True


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _abs_max(x: np.ndarray) -> float:
    """np.max(np.abs(x), initial=0.0): a NaN wins, as in NumPy."""
    m = 0.0
    for i in range(x.shape[0]):
        a = abs(x[i])
        if np.isnan(a):
            return a
        m = max(m, a)
    return m


WIDE_MAX = 2.0
"""`tree_move` widens its pair search to find the candidates of the smallest pair distance as
well (`_wide_radius`) only up to this many times the guard's reach; beyond it (a sparse team,
whose smallest distance so far is far above r) it runs the separate nearest-distance search."""

WIDE_MARGIN = 1e-5
"""[m] Slack of the widened search over floor + 2 max |u| h: a unicycle arc's chord exceeds
|u| h by rounding alone (u / omega (sin th1 - sin th) for |omega h| >= 1e-9: at most ~5e-7
|u| h), and a distance by an ulp; 1e-5 m is far above both."""


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _wide_radius(radius: float, u: np.ndarray, h: float, floor: float) -> float:
    """The radius of `tree_move`'s one pair search: floor + 2 max |u| h + WIDE_MARGIN where that
    is finite and at most WIDE_MAX * radius (the guard's reach), else 0.0 (no widening).

    Why it is enough: an agent's chord over the (sub-)step is at most |u_safe| h <= |u| h (the
    guard only scales u down), so a pair at distance d < floor after the move was within
    d + 2 max |u| h < floor + 2 max |u| h before it: every pair closer than `floor` at the new
    positions is among the pairs within this radius at the old ones."""
    dmax = 0.0
    for i in range(u.shape[0]):
        dmax = max(dmax, abs(u[i]) * h)
    wide = floor + 2.0 * dmax + WIDE_MARGIN
    if math.isfinite(radius) and math.isfinite(wide) and wide <= WIDE_MAX * radius:
        return max(wide, radius)
    return 0.0


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _within(poses: np.ndarray, found: np.ndarray, r2: float) -> tuple[np.ndarray, np.ndarray]:
    """(pi_, pj_) of the pairs of `found` (P, 2), sorted, with dx^2 + dy^2 <= r2 at poses: the
    pairs `grid_pairs(poses, sqrt(r2))` gives, in its order, from a search of a larger radius
    (the same d^2: (x_i - x_j)^2 is (x_j - x_i)^2 bit for bit, whichever point the grid took
    first)."""
    m = found.shape[0]
    pi_ = np.empty(m, dtype=np.int64)
    pj_ = np.empty(m, dtype=np.int64)
    k = 0
    for p in range(m):
        a = found[p, 0]
        b = found[p, 1]
        dx = poses[a, 0] - poses[b, 0]
        dy = poses[a, 1] - poses[b, 1]
        if dx * dx + dy * dy <= r2:
            pi_[k] = a
            pj_[k] = b
            k += 1
    return pi_[:k], pj_[:k]


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _tree_guard(
    poses: np.ndarray,
    u: np.ndarray,
    omega: np.ndarray,
    h: float,
    r: float,
    domain: Domain,
    floor: float,
) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """The guard of `safety.guard_tree` with its pairs from the compiled grid search of
    `neighbours.close_pairs`: (done, u_safe (N,), braked by a pair (N,), new poses (N, 3),
    the (P, 2) pairs of the widened search, it was made); done False (the rest empty) where the grid
    cannot take the positions (a non-finite one, or spread over too many bins).

    floor: inf, or where `_wide_radius` allows, the one search is made at that wider radius
    and the guard's pairs (those within its reach) are filtered from it (`_within`: the same
    pairs in the same order); the wide pairs come back for the smallest distance after the
    move (`tree_move`)."""
    radius = reach(r, u, h)
    pi_ = np.zeros(0, dtype=np.int64)
    pj_ = np.zeros(0, dtype=np.int64)
    wide_pairs = np.zeros((0, 2), dtype=np.intp)
    widened = False
    if poses.shape[0] >= 2 and radius > 0:  # a NaN reach: no pairs
        wide = _wide_radius(radius, u, h, floor) if math.isfinite(floor) else 0.0
        found, ok = grid_pairs(poses, wide if wide > 0.0 else radius)  # perception's search
        if not ok:
            return False, np.empty(0), np.empty(0, dtype=np.bool_), poses, wide_pairs, False
        if wide > 0.0:
            pi_, pj_ = _within(poses, found, radius * radius)
            wide_pairs = found
            widened = True
        else:
            pi_ = found[:, 0].copy()
            pj_ = found[:, 1].copy()
    safe, by_pair, new = guard_pairs(poses, u, omega, h, r, domain, pi_, pj_)
    return True, safe, by_pair, new, wide_pairs, widened


@nb.njit(cache=True, nogil=True, error_model="numpy")
def tree_reach(
    poses: np.ndarray, u: np.ndarray, omega: np.ndarray, h: float, r: float, domain: Domain
) -> tuple[bool, float]:
    """`Integrator.reach`'s guard over the whole step for a team beyond `neighbours.DENSE_MAX`
    agents in a rectangle: (done, max |u_safe| (a NaN wins, as np.max)), the guard as in
    `tree_move`; done False: the grid cannot take the positions (the caller runs the guard
    with the k-d tree's pairs)."""
    done, safe, _, _, _, _ = _tree_guard(poses, u, omega, h, r, domain, np.inf)
    return done, (_abs_max(safe) if done else 0.0)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def tree_move(
    poses: np.ndarray,
    u: np.ndarray,
    omega: np.ndarray,
    h: float,
    r: float,
    domain: Domain,
    guarded: np.ndarray,
    path_length: np.ndarray,
    floor: float = np.inf,
) -> tuple[bool, np.ndarray, np.ndarray, bool, bool, float, float, float, bool, bool]:
    """`guarded_move` for teams beyond `neighbours.DENSE_MAX` agents in a rectangle (no
    polygons): the guard of `safety.guard_tree` (its pairs from the compiled grid search
    of `neighbours.close_pairs`: `_tree_guard`), the books of the move, and the two numbers of
    `recorder.safety_state` that need no obstacles at the new positions, in one call.

    Returns (done, new poses (N, 3), applied (N, 2), some agent braked by a pair, some agent
    cut, max |u_safe|, max |omega|, dmin, dmin is usable (else the caller asks
    `neighbours.nearest_distance`), some agent outside [0, width] x [0, height]). done False:
    the grid cannot take these positions (a non-finite one, or spread over too many bins),
    nothing was changed and the caller runs the step by step `Integrator.move_reference`
    (whose `close_pairs` then asks the k-d tree). In place, as `guarded_move`: guarded |=
    (u_safe != u), path_length += |u_safe| h. The maxima are np.max(np.abs(.), initial=0.0)
    (a NaN wins), as `Recorder.drove` takes them.

    dmin and floor. floor = inf (the default): dmin is the smallest pair distance at the new
    positions, sqrt(dx^2 + dy^2) as `grid_nearest_distance` forms it. A finite floor (the
    recorder's max(smallest distance so far, r): below it a distance changes its books, at or
    above it none does): dmin is that smallest distance where it is below floor, else some
    value >= floor (inf where no pair is near), found among the pairs of the guard's one
    widened search (`_wide_radius`: every pair closer than floor after the move is there) in
    place of a second search over the whole team at the new positions."""
    n = poses.shape[0]
    done, safe, by_pair, new, near, widened = _tree_guard(poses, u, omega, h, r, domain, floor)
    if not done:
        return False, poses, np.empty((0, 2)), False, False, 0.0, 0.0, np.inf, False, False
    applied, any_pair, any_cut = _books(safe, by_pair, u, omega, h, guarded, path_length)
    out = False
    for i in range(n):
        out = out or outside(new, i, domain[0], domain[1])
    dmin = np.inf
    dmin_ok = True
    if n >= 2:
        dmin_ok = _finite_xy(new)
        if dmin_ok and widened:
            dmin = _pairs_min_distance(new, near)
        elif dmin_ok:
            dmin, dmin_ok = grid_nearest_distance(new[:, :2].copy())
    return (
        True, new, applied, any_pair, any_cut, _abs_max(safe), _abs_max(omega), dmin, dmin_ok,
        out,
    )  # fmt: skip


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _pairs_min_distance(pos: np.ndarray, pairs: np.ndarray) -> float:
    """sqrt of the smallest dx^2 + dy^2 over the (P, 2) pairs at (N, >= 2) pos (inf: P = 0),
    each d^2 formed as `grid_nearest_distance` forms it (a minimum does not depend on the order,
    and (x_i - x_j)^2 is (x_j - x_i)^2 bit for bit)."""
    best = np.inf
    for p in range(pairs.shape[0]):
        a = pairs[p, 0]
        b = pairs[p, 1]
        dx = pos[a, 0] - pos[b, 0]
        dy = pos[a, 1] - pos[b, 1]
        best = min(best, dx * dx + dy * dy)
    return math.sqrt(best)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def moved_agents(before: np.ndarray, after: np.ndarray) -> tuple[bool, bool, np.ndarray]:
    """The end-of-step checks of `Simulation.step` on (N, 3) poses before and after the move:
    (every entry of `after` finite, some position changed (x or y), the agents whose pose
    changed, in order (intp)), i.e. np.all(np.isfinite(after)), np.any(after[:, :2] !=
    before[:, :2]) and np.flatnonzero(np.any(after != before, axis=1))."""
    n = before.shape[0]
    finite = True
    moved_xy = False
    idx = np.empty(n, dtype=np.intp)
    m = 0
    for i in range(n):
        changed = False
        for c in range(3):
            a = after[i, c]
            if not np.isfinite(a):
                finite = False
            if a != before[i, c]:
                changed = True
                if c < 2:
                    moved_xy = True
        if changed:
            idx[m] = i
            m += 1
    return finite, moved_xy, idx[:m].copy()


__all__ = ["guarded_move", "moved_agents", "tree_move", "tree_reach"]
