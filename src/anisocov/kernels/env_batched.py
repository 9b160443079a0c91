"""Compiled (numba) twin of `env.batched`: one call steps (or resets) B worlds of the same
scenario and writes their observations, worlds in parallel.

A world's step is `Simulation.step` for a policy that returns the given actions (no supervisor,
no faults, shared memory), built from the loop's own compiled pieces, so that the numbers are
the loop's bit for bit (tests/test_env_batched.py):

1. the opening half of the coverage integral (4), Q += dt/2 S(t), `kernels.engine.deposit_span`
   agent by agent in index order (`kernels.engine.deposit_all`), its change of E committed;
2. the sub-step count of `Simulation._reach` and, per sub-step, the discrete-time guard
   `kernels.safety.guard` (all pairs, N <= `neighbours.DENSE_MAX`; the domain the rectangle
   and the world's obstacles) or, with the guard off, the unicycle (1)
   (`kernels.safety.unicycle`);
3. the footprints of the agents that moved resampled (`kernels.coverage.sample_one`), and the
   closing half Q += dt/2 S(t + dt).

The observation of the learning-environment spec (docs/rl.md) is `observe_world`:
the egocentric deficit window, the last applied (u, omega), and the K nearest neighbours
inside R in the agent's frame with their mask. Importing this module requires numba.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .coverage import sample_one
from .engine import deposit_span, run_scratch
from .fastmath import serial_and_parallel
from .safety import guard, unicycle

OK = 0
NON_FINITE = 1
BUFFER = 2
"""Status of a world after `step_worlds`: fine, a non-finite pose, a footprint buffer too small."""

IDLE = 0
STEP = 1
RESET = 2
"""What `step_worlds` does with a world (`mode[b]`)."""


@nb.njit(cache=True, nogil=True, error_model="numpy")
def observe_world(
    poses: np.ndarray,
    q: np.ndarray,
    dom: np.ndarray,
    c_star: float,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    ny: int,
    half: int,
    res: float,
    radius: float,
    out_map: np.ndarray,
    out_nb: np.ndarray,
    out_mask: np.ndarray,
) -> None:
    """The spec's observation of every agent of one world.

    poses: (N, 3); q: (ny*nx,) the shared Q; dom: (ny*nx,) bool, D.
    out_map: (N, 2, W, W) float32, W = 2 half + 1: window cell (a, b), a, b in -half..half, at
    p = q_i + a res h_i + b res n_i (h_i forward, n_i left), stored at [., b + half, a + half];
    channel 0 max(C* - Q, 0) of the grid cell containing p, channel 1 that cell in D (1/0; 0
    outside the grid). out_nb: (N, K, 4) float32 [dx, dy, cos, sin] of the K nearest others
    closer than R (nearest first, ties by index) in agent i's frame; out_mask: (N, K) int8.
    """
    n = poses.shape[0]
    kmax = out_nb.shape[1]
    order = np.empty(kmax, dtype=np.int64)
    dist = np.empty(kmax)
    wdt = 2 * half + 1
    ac = np.empty(wdt)  # (a res) cos th, ... : the products of every cell, formed once
    as_ = np.empty(wdt)
    for i in range(n):
        c = math.cos(poses[i, 2])
        s = math.sin(poses[i, 2])
        for a in range(-half, half + 1):
            ac[a + half] = (a * res) * c
            as_[a + half] = (a * res) * s
        _window(
            poses[i, 0], poses[i, 1], c, s, ac, as_, q, dom, c_star, x0, y0, cell, nx, ny, half,
            res, out_map[i],
        )  # fmt: skip
        _nearest(poses, i, c, s, radius, order, dist, out_nb[i], out_mask[i])


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _window(
    x: float,
    y: float,
    c: float,
    s: float,
    ac: np.ndarray,
    as_: np.ndarray,
    q: np.ndarray,
    dom: np.ndarray,
    c_star: float,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    ny: int,
    half: int,
    res: float,
    out: np.ndarray,
) -> None:
    """The deficit window of the agent at (x, y) heading (c, s) = (cos, sin) theta into out
    (2, W, W) (`observe_world`); ac, as_ (W,): (a res) cos theta, (a res) sin theta."""
    for bb in range(-half, half + 1):
        bs = (bb * res) * s
        bc = (bb * res) * c
        for a in range(-half, half + 1):
            px = x + ac[a + half] - bs
            py = y + as_[a + half] + bc
            col = math.floor((px - x0) / cell)
            row = math.floor((py - y0) / cell)
            deficit = 0.0
            inside = 0.0
            if 0 <= col < nx and 0 <= row < ny:
                j = row * nx + col
                if dom[j]:
                    inside = 1.0
                    deficit = max(c_star - q[j], 0.0)
            out[0, bb + half, a + half] = deficit
            out[1, bb + half, a + half] = inside


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _nearest(
    poses: np.ndarray,
    i: int,
    c: float,
    s: float,
    radius: float,
    order: np.ndarray,
    dist: np.ndarray,
    out_nb: np.ndarray,
    out_mask: np.ndarray,
) -> None:
    """The K nearest others of agent i closer than R into out_nb (K, 4), out_mask (K,)
    (`observe_world`), (c, s) = (cos, sin) of its heading; order, dist (K,): scratch. An
    insertion into a sorted list (j ascending, so a tie keeps the lower index first)."""
    n = poses.shape[0]
    kmax = out_nb.shape[0]
    x, y, th = poses[i, 0], poses[i, 1], poses[i, 2]
    k = 0
    for j in range(n):
        if j == i:
            continue
        d = math.hypot(poses[j, 0] - x, poses[j, 1] - y)
        if not d < radius:
            continue
        if k == kmax and d >= dist[kmax - 1]:
            continue
        m = k if k < kmax else kmax - 1
        while m > 0 and dist[m - 1] > d:
            dist[m] = dist[m - 1]
            order[m] = order[m - 1]
            m -= 1
        dist[m] = d
        order[m] = j
        if k < kmax:
            k += 1
    for m in range(kmax):
        if m < k:
            j = order[m]
            ddx = poses[j, 0] - x
            ddy = poses[j, 1] - y
            dth = poses[j, 2] - th
            out_nb[m, 0] = c * ddx + s * ddy
            out_nb[m, 1] = c * ddy - s * ddx
            out_nb[m, 2] = math.cos(dth)
            out_nb[m, 3] = math.sin(dth)
            out_mask[m] = 1
        else:
            for t in range(4):
                out_nb[m, t] = 0.0
            out_mask[m] = 0


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _sample_world(
    poses: np.ndarray,
    which: np.ndarray,
    radius: float,
    alpha: float,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    ny: int,
    dom: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    g: np.ndarray,
    counts: np.ndarray,
) -> bool:
    """`kernels.coverage.sample_one` for the agents with which[i]; False if a buffer was too
    small."""
    ok = True
    for i in range(poses.shape[0]):
        if which[i]:
            counts[i] = sample_one(
                poses[i], radius, alpha, x0, y0, cell, nx, ny, dom, idx[i], s[i], g[i]
            )
            ok = ok and counts[i] >= 0
    return ok


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _deposit_world(
    q: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    counts: np.ndarray,
    weight: float,
    c_star: float,
    credit: np.ndarray,
) -> tuple[float, int]:
    """`kernels.engine.deposit_all` (the same sums in the same order); credit[i] += agent i's
    dE."""
    de = 0.0
    dn = 0
    scratch = run_scratch(idx.shape[1])
    for i in range(counts.shape[0]):
        d_e, d_n = deposit_span(q, idx[i], s[i], 0, counts[i], weight, c_star, scratch)
        credit[i] += d_e
        de += d_e
        dn += d_n
    return de, dn


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _step_world(
    poses: np.ndarray,
    q: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    g: np.ndarray,
    counts: np.ndarray,
    dom: np.ndarray,
    obstacles: np.ndarray,
    u: np.ndarray,
    w: np.ndarray,
    geo: np.ndarray,
    dims: np.ndarray,
    flags: np.ndarray,
    err: np.ndarray,
    ncov: np.ndarray,
    b: int,
    applied: np.ndarray,
    limited: np.ndarray,
    credit: np.ndarray,
) -> int:
    """One dt of world b (see the module docstring); returns its status."""
    radius, alpha, x0, y0, cell = geo[0], geo[1], geo[2], geo[3], geo[4]
    c_star, dt, max_substep, r, clearance = geo[5], geo[6], geo[7], geo[8], geo[9]
    width, height, cell_area = geo[10], geo[11], geo[12]
    nx, ny = dims[0], dims[1]
    guard_on = flags[0]
    no_edges = np.zeros((0, 4))  # the guard's domain: the rectangle and the world's obstacles
    domain = (width, height, obstacles, clearance, no_edges, no_edges, np.zeros(1, np.int64))
    n = poses.shape[0]
    for i in range(n):
        credit[i] = 0.0
        limited[i] = False
    # the opening half of the trapezoid, committed (Engine.integrals_then_deposit + commit)
    de, dn = _deposit_world(q, idx, s, counts, 0.5 * dt, c_star, credit)
    err[b] = err[b] + de * cell_area
    ncov[b] = ncov[b] + dn
    start = poses.copy()
    # Simulation._reach: sub-steps from the speed the guard lets each agent use
    fastest = 0.0
    for i in range(n):
        fastest = max(fastest, abs(u[i]))
    if guard_on and fastest * dt > max_substep:
        safe, _, _ = guard(poses, u, w, dt, r, domain)
        fastest = 0.0
        for i in range(n):
            fastest = max(fastest, abs(safe[i]))
    n_sub = max(1, math.ceil(fastest * dt / max_substep))
    h = dt / n_sub
    for _ in range(n_sub):
        if guard_on:
            safe, _, new = guard(poses, u, w, h, r, domain)
        else:
            safe = u.copy()
            new = unicycle(poses, u, w, h)
        for i in range(n):
            limited[i] = limited[i] or safe[i] != u[i]
            applied[i, 0] = safe[i]
            applied[i, 1] = w[i]
            for c in range(3):
                poses[i, c] = new[i, c]
    for i in range(n):
        for c in range(3):
            if not math.isfinite(poses[i, c]):
                return NON_FINITE
    moved = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        moved[i] = poses[i, 0] != start[i, 0] or poses[i, 1] != start[i, 1]
        moved[i] = moved[i] or poses[i, 2] != start[i, 2]
    if not _sample_world(poses, moved, radius, alpha, x0, y0, cell, nx, ny, dom, idx, s, g, counts):
        return BUFFER
    de, dn = _deposit_world(q, idx, s, counts, 0.5 * dt, c_star, credit)
    err[b] = err[b] + de * cell_area
    ncov[b] = ncov[b] + dn
    return OK


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _world(
    b: int,
    mode: np.ndarray,
    poses: np.ndarray,
    q: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    g: np.ndarray,
    counts: np.ndarray,
    dom: np.ndarray,
    obstacles: np.ndarray,
    actions: np.ndarray,
    start_poses: np.ndarray,
    e0: np.ndarray,
    geo: np.ndarray,
    dims: np.ndarray,
    flags: np.ndarray,
    err: np.ndarray,
    ncov: np.ndarray,
    applied: np.ndarray,
    limited: np.ndarray,
    credit: np.ndarray,
    status: np.ndarray,
    out_map: np.ndarray,
    out_nb: np.ndarray,
    out_mask: np.ndarray,
) -> None:
    """World b of `step_worlds`."""
    n = poses.shape[1]
    if mode[b] == STEP:
        u = np.empty(n)
        w = np.empty(n)
        for i in range(n):
            u[i] = actions[b, i, 0]
            w[i] = actions[b, i, 1]
        status[b] = _step_world(
            poses[b], q[b], idx[b], s[b], g[b], counts[b], dom[b], obstacles[b], u, w, geo,
            dims, flags, err, ncov, b, applied[b], limited[b], credit[b],
        )  # fmt: skip
    elif mode[b] == RESET:
        q[b, :] = 0.0
        for i in range(n):
            for c in range(3):
                poses[b, i, c] = start_poses[b, i, c]
            applied[b, i, 0] = 0.0
            applied[b, i, 1] = 0.0
            limited[b, i] = False
            credit[b, i] = 0.0
        err[b] = e0[b]
        ncov[b] = 0
        every = np.ones(n, dtype=np.bool_)
        ok = _sample_world(
            poses[b], every, geo[0], geo[1], geo[2], geo[3], geo[4], dims[0], dims[1],
            dom[b], idx[b], s[b], g[b], counts[b],
        )  # fmt: skip
        status[b] = OK if ok else BUFFER
    else:
        return
    observe_world(
        poses[b], q[b], dom[b], geo[5], geo[2], geo[3], geo[4], dims[0], dims[1], dims[2],
        geo[13], geo[0], out_map[b], out_nb[b], out_mask[b],
    )  # fmt: skip


def _step_worlds(
    mode: np.ndarray,
    poses: np.ndarray,
    q: np.ndarray,
    idx: np.ndarray,
    s: np.ndarray,
    g: np.ndarray,
    counts: np.ndarray,
    dom: np.ndarray,
    obstacles: np.ndarray,
    actions: np.ndarray,
    start_poses: np.ndarray,
    e0: np.ndarray,
    geo: np.ndarray,
    dims: np.ndarray,
    flags: np.ndarray,
    err: np.ndarray,
    ncov: np.ndarray,
    applied: np.ndarray,
    limited: np.ndarray,
    credit: np.ndarray,
    status: np.ndarray,
    out_map: np.ndarray,
    out_nb: np.ndarray,
    out_mask: np.ndarray,
) -> None:
    """Step, reset or leave each of B worlds (mode (B,): STEP, RESET, IDLE), then observe it.

    poses (B, N, 3); q (B, C) with C = ny*nx; idx, s (B, N, M), g (B, N, 3, M), counts (B, N):
    the footprint samples; dom (B, C) bool; obstacles (B, K, 3); actions (B, N, 2) [u, omega]
    with the loop's limits applied; start_poses (B, N, 3) and e0 (B,) of the worlds to reset;
    geo: [R, alpha, x0, y0, cell, C*, dt, max_substep, r, clearance, width, height, cell area,
    window resolution]; dims: [nx, ny, half]; flags: [guard on]; err (B,) running E, ncov (B,)
    covered count; applied (B, N, 2) the (u, omega) applied last; limited (B, N): the guard cut
    u this step; credit (B, N): each agent's dE of this step / cell area; status (B,); out_*
    (B, ...) the observations (`observe_world`). Compiled as `step_worlds` (worlds one after
    another) and `step_worlds_parallel` (worlds spread over all cores): a world writes only its
    own rows, so the numbers do not depend on the threads (`fastmath.serial_and_parallel`).
    """
    for b in nb.prange(mode.shape[0]):
        _world(
            b, mode, poses, q, idx, s, g, counts, dom, obstacles, actions, start_poses, e0, geo,
            dims, flags, err, ncov, applied, limited, credit, status, out_map, out_nb, out_mask,
        )  # fmt: skip


step_worlds, step_worlds_parallel = serial_and_parallel(_step_worlds)


__all__ = [
    "BUFFER",
    "IDLE",
    "NON_FINITE",
    "OK",
    "RESET",
    "STEP",
    "observe_world",
    "step_worlds",
    "step_worlds_parallel",
]
