"""Compiled (numba) move of one (sub-)step for small teams (issue 16, target (a)).

`integrator.Integrator.move` drives the unicycle (1) through the discrete-time guard and keeps
its books: which agents the guard cut (u_safe != u), whether a pair braked one, the [u, omega]
each agent drove, the path length sum |u| h and the largest |u|, |omega| (`recorder.Motion`).
With the compiled guard (`guard_kernel.guard_shapes`, up to `neighbours.DENSE_MAX` agents) that
bookkeeping, a dozen NumPy calls on arrays of four entries, cost more than the guard itself;
`guarded_move` does both in one call, with the same arithmetic element by element (so the same
numbers: tests/test_step_speed.py runs whole scenarios both ways). Importing this module
requires numba."""

from __future__ import annotations

import numba as nb
import numpy as np

from .guard_kernel import guard_shapes


@nb.njit(cache=True, nogil=True, error_model="numpy")
def guarded_move(
    poses: np.ndarray,
    u: np.ndarray,
    omega: np.ndarray,
    h: float,
    r: float,
    obstacles: np.ndarray,
    clearance: float,
    width: float,
    height: float,
    walls: np.ndarray,
    poly_edges: np.ndarray,
    poly_start: np.ndarray,
    guarded: np.ndarray,
    path_length: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, bool, bool, float, float]:
    """`guard_kernel.guard_shapes(poses, u, omega, h, r, obstacles, clearance, width, height,
    walls, poly_edges, poly_start)` and the books of the move.

    Returns (new poses (N, 3), applied (N, 2) = [u_safe, omega], some agent braked by a pair,
    some agent cut (u_safe != u), max |u_safe|, max |omega|) (maxima 0.0 for N = 0); in place,
    guarded (N,) bool |= (u_safe != u) and path_length (N,) += |u_safe| h, as
    `Integrator.move_reference` and `Recorder.drove` do. Two arrays come back, not the guard's three
    and a mask: each array returned to Python costs about as much as the bookkeeping.
    """
    safe, by_pair, new = guard_shapes(
        poses, u, omega, h, r, obstacles, clearance, width, height, walls, poly_edges, poly_start
    )
    n = u.shape[0]
    applied = np.empty((n, 2))
    any_pair = False
    any_cut = False
    speed_max = 0.0
    turn_max = 0.0
    for i in range(n):
        if safe[i] != u[i]:
            guarded[i] = True
            any_cut = True
        any_pair = any_pair or by_pair[i]
        applied[i, 0] = safe[i]
        applied[i, 1] = omega[i]
        speed = abs(safe[i])
        path_length[i] += speed * h
        speed_max = max(speed_max, speed)
        turn_max = max(turn_max, abs(omega[i]))
    return new, applied, any_pair, any_cut, speed_max, turn_max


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


__all__ = ["guarded_move", "moved_agents"]
