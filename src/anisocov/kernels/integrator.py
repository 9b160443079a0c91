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


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _tree_guard(
    poses: np.ndarray, u: np.ndarray, omega: np.ndarray, h: float, r: float, domain: Domain
) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray]:
    """The guard of `safety.guard_tree` with its pairs from the compiled grid search of
    `neighbours.close_pairs`: (done, u_safe (N,), braked by a pair (N,), new poses (N, 3));
    done False (the rest empty) where the grid cannot take the positions (a non-finite one,
    or spread over too many bins)."""
    radius = reach(r, u, h)
    pi_ = np.zeros(0, dtype=np.int64)
    pj_ = np.zeros(0, dtype=np.int64)
    if poses.shape[0] >= 2 and radius > 0:  # a NaN reach: no pairs
        found, ok = grid_pairs(poses, radius)  # perception's grid search, with this reach
        if not ok:
            return False, np.empty(0), np.empty(0, dtype=np.bool_), poses
        pi_ = found[:, 0].copy()
        pj_ = found[:, 1].copy()
    safe, by_pair, new = guard_pairs(poses, u, omega, h, r, domain, pi_, pj_)
    return True, safe, by_pair, new


@nb.njit(cache=True, nogil=True, error_model="numpy")
def tree_reach(
    poses: np.ndarray, u: np.ndarray, omega: np.ndarray, h: float, r: float, domain: Domain
) -> tuple[bool, float]:
    """`Integrator.reach`'s guard over the whole step for a team beyond `neighbours.DENSE_MAX`
    agents in a rectangle: (done, max |u_safe| (a NaN wins, as np.max)), the guard as in
    `tree_move`; done False: the grid cannot take the positions (the caller runs the guard
    with the k-d tree's pairs)."""
    done, safe, _, _ = _tree_guard(poses, u, omega, h, r, domain)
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
) -> tuple[bool, np.ndarray, np.ndarray, bool, bool, float, float, float, bool, bool]:
    """`guarded_move` for teams beyond `neighbours.DENSE_MAX` agents in a rectangle (no
    polygons): the guard of `safety.guard_tree` (its pairs from the compiled grid search
    of `neighbours.close_pairs`: `_tree_guard`), the books of the move, and the two numbers of
    `recorder.safety_state` that need no obstacles at the new positions, in one call.

    Returns (done, new poses (N, 3), applied (N, 2), some agent braked by a pair, some agent
    cut, max |u_safe|, max |omega|, the smallest pair distance at the new positions, that
    distance is the grid's (else the caller asks `neighbours.nearest_distance`), some agent
    outside [0, width] x [0, height]). done False: the grid cannot take these positions (a
    non-finite one, or spread over too many bins), nothing was changed and the caller runs the
    step by step `Integrator.move_reference` (whose `close_pairs` then asks the k-d tree). In
    place, as `guarded_move`: guarded |= (u_safe != u), path_length += |u_safe| h. The maxima
    are np.max(np.abs(.), initial=0.0) (a NaN wins), as `Recorder.drove` takes them."""
    n = poses.shape[0]
    done, safe, by_pair, new = _tree_guard(poses, u, omega, h, r, domain)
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
        if dmin_ok:
            dmin, dmin_ok = grid_nearest_distance(new[:, :2].copy())
    return (
        True, new, applied, any_pair, any_cut, _abs_max(safe), _abs_max(omega), dmin, dmin_ok,
        out,
    )  # fmt: skip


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
