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
3. the footprints of the agents that moved resampled (`sample_flat`: the cells and S of
   `kernels.coverage.sample_one`, bit for bit, without its gradient), and the closing half
   Q += dt/2 S(t + dt).

The observation of the learning-environment spec (docs/rl.md) is `observe_world`:
the egocentric deficit window, the last applied (u, omega), and the K nearest neighbours
inside R in the agent's frame with their mask. Importing this module requires numba.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .coverage import ALPHA_ROWS_MAX, sample_one, sector_frame, sector_lane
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
def prepare_actions(
    given: np.ndarray,
    stepping: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    clip: bool,
    u_lim: float,
    w_lim: float,
    out: np.ndarray,
) -> int:
    """The actions of a step in one pass: out (B, N, 2) float64 = given (B, N, 2), and for the
    worlds with stepping[b] every value finite, then clipped to the box lo, hi (N, 2) (clip)
    or else inside it, then u clipped to +-u_lim and omega to +-w_lim (the loop's limits; inf:
    none). Returns 0, or 1 (a value not finite) or 2 (a value outside the box) for the Python
    side to name. The rows of the other worlds are copied only (their actions are ignored)."""
    nb_, n = given.shape[0], given.shape[1]
    for b in range(nb_):
        for i in range(n):
            for c in range(2):
                out[b, i, c] = given[b, i, c]
    for b in range(nb_):
        if not stepping[b]:
            continue
        for i in range(n):
            for c in range(2):
                if not math.isfinite(out[b, i, c]):
                    return 1
    for b in range(nb_):
        if not stepping[b]:
            continue
        for i in range(n):
            for c in range(2):
                v = out[b, i, c]
                if clip:
                    v = min(max(v, lo[i, c]), hi[i, c])
                elif v < lo[i, c] or v > hi[i, c]:
                    return 2
                lim = u_lim if c == 0 else w_lim
                out[b, i, c] = min(max(v, -lim), lim)
    return 0


@nb.njit(cache=True, nogil=True, error_model="numpy")
def agent_rewards(
    e_before: np.ndarray,
    err: np.ndarray,
    e0: np.ndarray,
    own: np.ndarray,
    cell_area: float,
    credit: float,
    guard_penalty: float,
    limited: np.ndarray,
    resetting: np.ndarray,
    out: np.ndarray,
) -> None:
    """The spec's per-agent reward (docs/rl.md) into out (B, N): the team's (E before - E
    after) / E(0) minus credit x the agent's own dE (own (B, N), per cell area) x cell area /
    E(0), minus guard_penalty where limited (B, N); 0 in the worlds resetting (B,). The
    operations of the NumPy expression it replaces, in its order, so the same bits."""
    for b in range(out.shape[0]):
        team = (e_before[b] - err[b]) / e0[b]
        for i in range(out.shape[1]):
            v = team - credit * own[b, i] * cell_area / e0[b]
            v = v - guard_penalty * (1.0 if limited[b, i] else 0.0)
            out[b, i] = 0.0 if resetting[b] else v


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


def candidate_count(radius: float, cell: float, nx: int, ny: int, capacity: int) -> int:
    """The candidate buffer `sample_flat` lists a sector's cells in: its rows (`sector_frame`:
    at most 2R / cell + 5) times a row's widest run of candidates (the width of
    `kernels.coverage._sample_one_rows`), or fewer: `capacity` (the sector's cells, with a band
    around its perimeter: `sim.engine.sector_capacity`) plus 8 a row, since a row's candidates
    are its cells inside the sector plus at most 5 (`kernels.coverage.row_columns` widens by a
    cell or two, and a row's chord exceeds its cells by at most one). A sector that lists
    more is sampled by `sample_one` (the same numbers)."""
    rows = min(ny, math.ceil(2.0 * radius / cell) + 5)
    return min(rows * min(nx, math.ceil(2.0 * radius / cell) + 8), capacity + 8 * rows)


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def row_spans(
    px: float,
    py: float,
    r2: float,
    e1x: float,
    e1y: float,
    e2x: float,
    e2y: float,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    row_lo: int,
    spans: np.ndarray,
) -> None:
    """`kernels.coverage.row_columns` of the rows row_lo, row_lo + 1, ... into spans (2, rows)
    int64 (c_lo, c_hi; (1, 0) for an empty row), with the same operations on the same values
    (so the same columns), in one loop without branches that the compiler vectorises: the
    sign tests of the edges' sines are the same for every row of a sector, so each branch of
    `_row_interval` becomes a select, and a row's square root and four divisions no longer
    wait for the row before (a scalar row cost as much as the cells it lists)."""
    up1, dn1, flat1 = e1y > 0.0, e1y < 0.0, e1y == 0.0
    up2, dn2, flat2 = e2y > 0.0, e2y < 0.0, e2y == 0.0
    for r in range(spans.shape[1]):
        yc = y0 + (row_lo + r + 0.5) * cell
        dy = yc - py
        rem = r2 - dy * dy
        sq = math.sqrt(rem) if rem >= 0.0 else 0.0
        lo = px - sq
        hi = px + sq
        t1 = px + e1x * dy / e1y
        t2 = px + dy * e2x / e2y
        hi = min(hi, t1) if up1 else hi
        lo = max(lo, t1) if dn1 else lo
        lo = max(lo, t2) if up2 else lo
        hi = min(hi, t2) if dn2 else hi
        empty = (rem < 0.0) | (flat1 & (e1x * dy < 0.0)) | (flat2 & (dy * e2x > 0.0))
        empty = empty | (lo > hi)
        c_lo = max(0, math.floor((lo - x0) / cell - 0.5) - 1)
        c_hi = min(nx - 1, math.floor((hi - x0) / cell - 0.5) + 2)
        spans[0, r] = 1 if empty else c_lo
        spans[1, r] = 0 if empty else c_hi


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sector_rows(
    py: float,
    s: float,
    s1: float,
    s2: float,
    radius: float,
    alpha: float,
    y0: float,
    cell: float,
    row_lo: int,
    row_hi: int,
) -> tuple[int, int]:
    """The rows row_lo..row_hi (`sector_frame`: the disc's) narrowed to those whose centre
    line can meet the sector, with a row to spare on each side: the sector's heights above the
    apex span R min(0, sin(th - alpha), sin(th + alpha), -1 if it holds -y) to R max(0, sin(th
    - alpha), sin(th + alpha), 1 if it holds +y) (s = sin th, s1, s2 those of its edges; it
    holds +y when cos of the angle to it, s, >= cos alpha, decided with 1e-9 to spare).
    `kernels.coverage.row_columns` finds the other rows empty, so skipping them changes no
    cell; about half the disc's rows at alpha = 30 deg."""
    ca = math.cos(alpha) - 1e-9
    top = max(0.0, s1, s2)
    bottom = min(0.0, s1, s2)
    if s >= ca:
        top = 1.0
    if -s >= ca:
        bottom = -1.0
    lo = math.floor((py + radius * bottom - y0) / cell - 0.5) - 1
    hi = math.floor((py + radius * top - y0) / cell - 0.5) + 2
    return max(row_lo, lo), min(row_hi, hi)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def sample_flat(
    pose: np.ndarray,
    radius: float,
    alpha: float,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    ny: int,
    in_domain: np.ndarray,
    out_idx: np.ndarray,
    out_s: np.ndarray,
    c_dx: np.ndarray,
    c_dy: np.ndarray,
    c_cell: np.ndarray,
    c_sv: np.ndarray,
    c_in: np.ndarray,
) -> int:
    """`kernels.coverage.sample_one` without the gradient: the cells of D n SF_i and S_i of
    Eq. (3) on them, the same cells in the same order and the same values bit for bit (the
    env deposits S; only a policy needs dS/dq_i). Returns the cell count, -1 if out_idx (M,)
    is too small.

    `_sample_one_rows`' scan in three flat passes instead of two per row: (1) the candidate
    cells of every row (`row_spans`: the columns of `kernels.coverage.row_columns`, the rows
    narrowed by `_sector_rows`) listed with their offsets (dx, dy) from the apex and their
    flat index into c_dx, c_dy, c_cell; (2) one branch-free pass over all of them (a
    single long loop the compiler vectorises, where a row of ~14 candidates left most of its
    vectors to loop set-up and scalar remainders) computing S and the sector test of
    `kernels.coverage.sector_lane` (the row path's own cell arithmetic; the gradient's parts
    it forms are unused, and the compiler drops them) into c_sv, c_in; (3)
    the members in D kept in list order, which is row then column: the order of
    `_sample_one_rows`. Buffers (L,), L = `candidate_count` (allocated once by the caller).
    Outside the row path's domain (alpha > ALPHA_ROWS_MAX, cell^2 <= 1e-200) and if a row or
    the list would not fit, `sample_one` itself."""
    width = min(nx, math.ceil(2.0 * radius / cell) + 8)
    if not (alpha <= ALPHA_ROWS_MAX and cell * cell > 1e-200):
        return _sample_exact(pose, radius, alpha, x0, y0, cell, nx, ny, in_domain, out_idx, out_s)
    px, py, th = pose[0], pose[1], pose[2]
    c, s_, e1x, e1y, e2x, e2y, r2, apex2, row_lo, row_hi = sector_frame(
        py, th, radius, alpha, y0, cell, ny
    )
    row_lo, row_hi = _sector_rows(py, s_, e1y, e2y, radius, alpha, y0, cell, row_lo, row_hi)
    size = c_dx.shape[0]
    nc = 0
    spans = np.empty((2, max(row_hi - row_lo + 1, 0)), dtype=np.int64)
    row_spans(px, py, r2, e1x, e1y, e2x, e2y, x0, y0, cell, nx, row_lo, spans)
    for row in range(row_lo, row_hi + 1):
        yc = y0 + (row + 0.5) * cell
        dy = yc - py
        c_lo, c_hi = spans[0, row - row_lo], spans[1, row - row_lo]
        if c_lo > c_hi:
            continue
        m = c_hi - c_lo + 1
        if m > width or nc + m > size:  # cannot happen for a sector on the grid
            return _sample_exact(
                pose, radius, alpha, x0, y0, cell, nx, ny, in_domain, out_idx, out_s
            )
        base = row * nx
        for t in range(m):
            col = c_lo + t
            c_dx[nc + t] = x0 + (col + 0.5) * cell - px
            c_dy[nc + t] = dy
            c_cell[nc + t] = base + col
        nc += m
    for t in range(nc):  # branch-free: vectorised; the gradient's parts are left unformed
        sv, _, _, _, inside = sector_lane(c_dx[t], c_dy[t], c, s_, r2, apex2, alpha, True)
        c_sv[t] = sv
        c_in[t] = inside
    k = 0
    cap = out_idx.shape[0]
    for t in range(nc):
        if c_in[t] and in_domain[c_cell[t]]:
            if k >= cap:
                return -1
            out_idx[k] = c_cell[t]
            out_s[k] = c_sv[t]
            k += 1
    return k


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _sample_exact(
    pose: np.ndarray,
    radius: float,
    alpha: float,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    ny: int,
    in_domain: np.ndarray,
    out_idx: np.ndarray,
    out_s: np.ndarray,
) -> int:
    """`sample_one` with a gradient buffer of its own (the paths `sample_flat` does not
    vectorise)."""
    g = np.empty((3, out_idx.shape[0]))
    return sample_one(pose, radius, alpha, x0, y0, cell, nx, ny, in_domain, out_idx, out_s, g)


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
    counts: np.ndarray,
    cand: np.ndarray,
    cand_cell: np.ndarray,
    cand_in: np.ndarray,
) -> bool:
    """`sample_flat` for the agents with which[i], with the candidate buffers cand (3, L)
    float64 (dx, dy, S), cand_cell (L,) int64, cand_in (L,) bool; False if a footprint buffer
    was too small."""
    ok = True
    for i in range(poses.shape[0]):
        if which[i]:
            counts[i] = sample_flat(
                poses[i], radius, alpha, x0, y0, cell, nx, ny, dom, idx[i], s[i], cand[0],
                cand[1], cand_cell, cand[2], cand_in,
            )  # fmt: skip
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
    scratch: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> tuple[float, int]:
    """`kernels.engine.deposit_all` (the same sums in the same order) with the run buffers
    `scratch` (`run_scratch` of M cells) given; credit[i] += agent i's dE."""
    de = 0.0
    dn = 0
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
    cand: np.ndarray,
    cand_cell: np.ndarray,
    cand_in: np.ndarray,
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
    scratch = run_scratch(idx.shape[1])  # the two half-deposits' run buffers
    for i in range(n):
        credit[i] = 0.0
        limited[i] = False
    # the opening half of the trapezoid, committed (Engine.integrals_then_deposit + commit)
    de, dn = _deposit_world(q, idx, s, counts, 0.5 * dt, c_star, credit, scratch)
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
    if not _sample_world(
        poses,
        moved,
        radius,
        alpha,
        x0,
        y0,
        cell,
        nx,
        ny,
        dom,
        idx,
        s,
        counts,
        cand,
        cand_cell,
        cand_in,
    ):
        return BUFFER
    de, dn = _deposit_world(q, idx, s, counts, 0.5 * dt, c_star, credit, scratch)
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
    cand: np.ndarray,
    cand_cell: np.ndarray,
    cand_in: np.ndarray,
    out_map: np.ndarray,
    out_self: np.ndarray,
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
            poses[b], q[b], idx[b], s[b], counts[b], dom[b], obstacles[b], u, w, geo, dims,
            flags, err, ncov, b, applied[b], limited[b], credit[b], cand[b], cand_cell[b],
            cand_in[b],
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
            dom[b], idx[b], s[b], counts[b], cand[b], cand_cell[b], cand_in[b],
        )  # fmt: skip
        status[b] = OK if ok else BUFFER
    else:
        return
    for i in range(n):
        out_self[b, i, 0] = applied[b, i, 0]
        out_self[b, i, 1] = applied[b, i, 1]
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
    cand: np.ndarray,
    cand_cell: np.ndarray,
    cand_in: np.ndarray,
    out_map: np.ndarray,
    out_self: np.ndarray,
    out_nb: np.ndarray,
    out_mask: np.ndarray,
) -> None:
    """Step, reset or leave each of B worlds (mode (B,): STEP, RESET, IDLE), then observe it.

    poses (B, N, 3); q (B, C) with C = ny*nx; idx, s (B, N, M), counts (B, N): the footprint
    samples (`sample_flat`); dom (B, C) bool; obstacles (B, K, 3); actions (B, N, 2)
    [u, omega] with the loop's limits applied; start_poses (B, N, 3) and e0 (B,) of the worlds
    to reset; geo: [R, alpha, x0, y0, cell, C*, dt, max_substep, r, clearance, width, height,
    cell area, window resolution]; dims: [nx, ny, half]; flags: [guard on]; err (B,) running
    E, ncov (B,) covered count; applied (B, N, 2) the (u, omega) applied last; limited (B, N):
    the guard cut u this step; credit (B, N): each agent's dE of this step / cell area; status
    (B,); cand (B, 3, L) float64, cand_cell (B, L) int64, cand_in (B, L) bool: each world's
    candidate buffers of `sample_flat` (L = `candidate_count`); out_* (B, ...) the
    observations: out_self (B, N, 2) float32 the applied (u, omega), the rest
    `observe_world`'s. Compiled as `step_worlds` (worlds one after
    another) and `step_worlds_parallel` (worlds spread over all cores): a world writes only
    its own rows, so the numbers do not depend on the threads (`fastmath.serial_and_parallel`).
    """
    for b in nb.prange(mode.shape[0]):
        _world(
            b, mode, poses, q, idx, s, counts, dom, obstacles, actions, start_poses, e0, geo,
            dims, flags, err, ncov, applied, limited, credit, status, cand, cand_cell, cand_in,
            out_map, out_self, out_nb, out_mask,
        )  # fmt: skip


step_worlds, step_worlds_parallel = serial_and_parallel(_step_worlds)


__all__ = [
    "BUFFER",
    "IDLE",
    "NON_FINITE",
    "OK",
    "RESET",
    "STEP",
    "agent_rewards",
    "candidate_count",
    "observe_world",
    "prepare_actions",
    "row_spans",
    "sample_flat",
    "step_worlds",
    "step_worlds_parallel",
]
