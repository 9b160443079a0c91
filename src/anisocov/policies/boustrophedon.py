"""Boustrophedon planning for the `lawnmower` baseline: the swath derived from S, the strips,
the paths, the detours round obstacles, the assignment of agents to strips, path pursuit.

Swath and speed from the sensor (Eq. (3)). An agent moving straight at speed v, heading along
its body x-axis, gives a point at lateral offset y the dose

    Q(y) = (1/v) * L(y),   L(y) = int S(xi, y) dxi  over the line through the sector,

xi in (|y| / tan(alpha), sqrt(R^2 - y^2)) (the sector's chord at offset y, `line_dose`).
One pass covers |y| <= w/2 to C* iff v <= min_{|y| <= w/2} L(y) / C* (L is decreasing in |y|,
so the minimum sits at the swath's edge). The area rate v * w is largest at w* ~ 2.08 m,
v* ~ 0.69 m/s for the paper's sensor (R = 6, alpha = pi/6, C* = 1). A strip of width W_s is
swept by P passes of spacing s = W_s / P at v(s) = (1 - margin) L(s/2) / C*, capped by
`policy.max_speed`; P minimises the strip's sweep time including the U-turns
(`plan_swath`), which for long strips gives a spacing close to w*.

L(y) is the continuous line integral of Eq. (3) (Gauss-Legendre); the simulator deposits the
midpoint rule in space and the trapezoid in time, and leaves out the cells within one cell of
the apex (`coverage.sample_footprint`). These change the dose by < 0.1 % in the swath
(benchmarks/lawnmower_swath.py integrates `sample_footprint` along a straight path), and the
default `margin` = 5 % also absorbs ~3 cm of lateral tracking error (|dL/dy| ~ 0.7 m/m there).

Turns: between passes a U-turn on the semicircle of radius s/2 (camera along the track), at
the pass speed or slower so that |omega| <= 0.8 x the turn-rate limit (the radius is kept,
the speed lowered). Obstacles (the rectangle without polygons, before issue 26): a pass (or
transit) segment that enters a circle inflated by the clearance plus a margin is replaced by an
arc of that inflated circle, on the side that stays in D and out of the other inflated circles
(`detour`). Since issue 26 a world with obstacles or polygons is swept by `free_strip_path`
instead: boustrophedon cells of the free space (`freespace`) in strips of equal free area
(`equal_area_strips`). Strips: `split_strips` cuts D into N
strips of equal area (or an a x b grid of equal cells), `assign_strips` matches agents to strip
starts by least total distance. Pure functions, no run state.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..model.geometry import FloatArray
from ..model.sensing import Footprint, sensing_function
from .freespace import FreeSpace, boustrophedon_cells, cell_passes

GL_NODES = 96
"""Gauss-Legendre nodes of the line integral L(y); S is smooth inside the chord and vanishes
with a kink at both ends, so 96 nodes give L to ~1e-6 relative."""

_GL = np.polynomial.legendre.leggauss(GL_NODES)

DS = 0.02
"""Spacing of the sampled paths [m] (about half a step at the swath speed)."""

TURN_HEADROOM = 0.8
"""Planned turns use at most this fraction of the turn-rate limit (the rest is for tracking)."""


# ------------------------------------------------------------------------------ the swath


def line_dose(offsets: FloatArray, fp: Footprint) -> FloatArray:
    """L(y) = int S(xi, y) dxi over the sector's chord at lateral offset y (body frame).

    offsets: (M,) y [m] -> (M,) L [m * (units of S)]; zero for |y| >= R sin(alpha). The chord
    runs from xi = |y| / tan(alpha) (the sector's side) to sqrt(R^2 - y^2) (its arc); S is
    Eq. (3) from `sensing.sensing_function`. Dividing by the speed gives the dose of one pass.
    """
    y = np.abs(np.asarray(offsets, dtype=float))
    lo = y / math.tan(fp.half_angle)
    hi = np.sqrt(np.maximum(fp.radius**2 - y * y, 0.0))
    ok = hi > lo
    nodes, weights = _GL
    half = 0.5 * (hi - lo)
    xi = (0.5 * (hi + lo))[:, None] + half[:, None] * nodes[None, :]  # (M, G)
    pts = np.stack([xi, np.broadcast_to(y[:, None], xi.shape)], axis=-1).reshape(-1, 2)
    s = sensing_function(pts, np.zeros(3), fp).reshape(xi.shape)
    out: FloatArray = np.where(ok, half * (s @ weights), 0.0)
    return out


@functools.lru_cache(maxsize=16)
def _dose_table(radius: float, half_angle: float) -> tuple[FloatArray, FloatArray]:
    """(ys (1201,), running minimum of L over [0, y]) on a grid of [0, R sin alpha]."""
    fp = Footprint(radius, half_angle)
    ys = np.linspace(0.0, radius * math.sin(half_angle), 1201)
    return ys, np.minimum.accumulate(line_dose(ys, fp))


def edge_dose(half_widths: FloatArray, fp: Footprint) -> FloatArray:
    """min_{|y| <= h} L(y) for (M,) half-widths h: the smaller of L(h) and the minimum of L on a
    1201-point grid of [0, h] (L decreases in |y| for the sector of Eq. (3), so this is L(h);
    the grid keeps the minimum right for a footprint where it would not)."""
    h = np.abs(np.asarray(half_widths, dtype=float))
    ys, run = _dose_table(fp.radius, fp.half_angle)
    k = np.searchsorted(ys, h, side="right") - 1
    out: FloatArray = np.minimum(line_dose(h, fp), run[np.clip(k, 0, ys.size - 1)])
    return out


def swath_speed(half_width: float, fp: Footprint, c_star: float, margin: float) -> float:
    """Largest speed at which one pass gives every |y| <= half_width at least C*:
    (1 - margin) min_{|y| <= half_width} L(y) / C* [m/s] (`edge_dose`)."""
    return (1.0 - margin) * float(edge_dose(np.array([half_width]), fp)[0]) / c_star


def optimal_swath(
    fp: Footprint, c_star: float, margin: float, max_speed: float | None = None
) -> tuple[float, float]:
    """(w, v) maximising the area rate v * w of one pass; with max_speed below the optimum's
    speed, the widest swath whose speed reaches max_speed (v = max_speed).

    Dense search over the half-width in (0, R sin alpha), refined by golden section (rate) or
    bisection (speed = max_speed)."""
    h_lim = fp.radius * math.sin(fp.half_angle)
    hs = np.linspace(h_lim / 400, h_lim * (1 - 1 / 400), 399)
    v = (1.0 - margin) * edge_dose(hs, fp) / c_star
    if max_speed is not None and max_speed < float(np.max(v)):
        ok = v >= max_speed
        k = int(np.flatnonzero(ok).max())
        lo, hi = float(hs[k]), float(hs[min(k + 1, hs.size - 1)])
        for _ in range(50):  # bisection on (1 - m) L(h) / C* = max_speed
            mid = 0.5 * (lo + hi)
            if swath_speed(mid, fp, c_star, margin) >= max_speed:
                lo = mid
            else:
                hi = mid
        return 2.0 * lo, float(max_speed)
    k = int(np.argmax(hs * v))
    a, b = float(hs[max(k - 1, 0)]), float(hs[min(k + 1, hs.size - 1)])
    g = (math.sqrt(5.0) - 1.0) / 2.0

    def rate(h: float) -> float:
        return h * swath_speed(h, fp, c_star, margin)

    for _ in range(40):
        c, d = b - g * (b - a), a + g * (b - a)
        if rate(c) > rate(d):
            b = d
        else:
            a = c
    h = 0.5 * (a + b)
    return 2.0 * h, swath_speed(h, fp, c_star, margin)


@dataclass(frozen=True)
class SwathPlan:
    """The sweep of one strip: passes, their spacing s [m], pass speed [m/s], turn radius s/2
    [m] and turn speed [m/s], the estimated sweep time [s] and the optimum (w*, v*) of
    `optimal_swath` it was chosen near."""

    passes: int
    spacing: float
    speed: float
    turn_radius: float
    turn_speed: float
    sweep_time: float
    w_opt: float
    v_opt: float


def plan_swath(
    strip_width: float,
    pass_length: float,
    fp: Footprint,
    c_star: float,
    margin: float,
    wall_margin: float,
    max_speed: float | None,
    turn_rate: float,
) -> SwathPlan:
    """The number of passes P that minimises the strip's sweep time
    T(P) = P (l - 2 (s/2 + wall_margin)) / v(s) + (P - 1) pi (s/2) / v_turn(s), s = W_s / P,
    v(s) = min(max_speed, (1 - margin) L(s/2) / C*), v_turn = min(v, 0.8 turn_rate s/2).
    strip_width W_s, pass_length l [m]; turn_rate [rad/s]: the limit the turns respect."""
    w_opt, v_opt = optimal_swath(fp, c_star, margin, max_speed)
    h_lim = fp.radius * math.sin(fp.half_angle)
    p_min = max(1, math.ceil(strip_width / (2.0 * h_lim) + 1e-9))
    ps = np.arange(p_min, p_min + 40)
    speeds = (1.0 - margin) * edge_dose(0.5 * strip_width / ps, fp) / c_star
    best: SwathPlan | None = None
    for p, v_edge in zip(ps.tolist(), speeds.tolist(), strict=True):
        s = strip_width / p
        v = v_edge if max_speed is None else min(v_edge, max_speed)
        if v <= 0:
            continue
        rho = 0.5 * s
        vt = min(v, TURN_HEADROOM * turn_rate * rho)
        straight = max(pass_length - 2.0 * (rho + wall_margin), 0.0)
        t = p * straight / v + (p - 1) * math.pi * rho / vt
        if best is None or t < best.sweep_time:
            best = SwathPlan(p, s, v, rho, vt, t, w_opt, v_opt)
    if best is None:
        raise ValueError(f"no swath fits a strip {strip_width} m wide with this sensor")
    return best


# ------------------------------------------------------------------------------ strips


def split_strips(
    width: float, height: float, n: int, cut: str, separation: float = 0.0
) -> FloatArray:
    """(n, 4) [x0, y0, x1, y1] of n rectangles of equal area tiling [0, width] x [0, height],
    in row-major order (by y, then x).

    cut = "x": n vertical strips ordered by x; "y": n horizontal strips; "auto": strips across
    the longer side if they are at least `separation` wide (two agents sweeping side by side in
    lockstep then stay a strip width apart), else the grid a x b = n of equal cells whose
    shorter side is largest (e.g. 2 x 4 cells of 7.5 x 3.75 m for 8 agents in 15 x 15 m)."""
    if cut == "auto":
        cut = "x" if width >= height else "y"
        side = (width if cut == "x" else height) / n
        if side < separation:
            pairs = [(a, n // a) for a in range(1, n + 1) if n % a == 0]
            a, b = max(pairs, key=lambda ab: (min(width / ab[0], height / ab[1]), -ab[1]))
            return _grid(width, height, a, b)
    return _grid(width, height, n, 1) if cut == "x" else _grid(width, height, 1, n)


def equal_area_strips(region: Any, width: float, height: float, n: int, axis: int) -> FloatArray:
    """(n, 4) [x0, y0, x1, y1] strips across the rectangle [0, width] x [0, height], cut at
    right angles to `axis` (0: cuts x = const, strips ordered by x; 1: cuts y = const) so that
    each holds 1/n of the area of the shapely `region` (the free space): the cut positions
    solve A(c_k) = k A / n, A(c) the region's area below c (scipy's brentq)."""
    import shapely
    from scipy.optimize import brentq

    span = width if axis == 0 else height
    total = float(region.area)

    def below(c: float) -> float:
        box = shapely.box(0, 0, c, height) if axis == 0 else shapely.box(0, 0, width, c)
        return float(region.intersection(box).area)

    cuts = [0.0]
    for k in range(1, n):
        goal = k * total / n
        cuts.append(brentq(lambda c, g=goal: below(c) - g, cuts[-1], span, xtol=1e-6))
    cuts.append(span)
    if axis == 0:
        return np.array([[cuts[k], 0.0, cuts[k + 1], height] for k in range(n)])
    return np.array([[0.0, cuts[k], width, cuts[k + 1]] for k in range(n)])


def _grid(width: float, height: float, cols: int, rows: int) -> FloatArray:
    xs = np.linspace(0.0, width, cols + 1)
    ys = np.linspace(0.0, height, rows + 1)
    return np.array(
        [[xs[c], ys[r], xs[c + 1], ys[r + 1]] for r in range(rows) for c in range(cols)]
    )


def strip_frame(rect: FloatArray) -> tuple[FloatArray, FloatArray, float, float]:
    """(e_along (2,), e_cross (2,), pass length l, strip width W_s): passes run along the
    strip's longer side (along y on ties), passes are stacked along e_cross."""
    wx, wy = rect[2] - rect[0], rect[3] - rect[1]
    if wy >= wx:
        return np.array([0.0, 1.0]), np.array([1.0, 0.0]), float(wy), float(wx)
    return np.array([1.0, 0.0]), np.array([0.0, 1.0]), float(wx), float(wy)


@dataclass
class Path:
    """A sampled path: pts (M, 2) [m], speed (M,) [m/s] to hold there, arclen (M,) [m]."""

    pts: FloatArray
    speed: FloatArray
    arclen: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        step = np.hypot(*np.diff(self.pts, axis=0).T) if len(self.pts) > 1 else np.zeros(0)
        self.arclen = np.concatenate([[0.0], np.cumsum(step)])

    def heading_at(self, k: int) -> float:
        """Tangent direction at sample k [rad]."""
        m = len(self.pts)
        a, b = (k, k + 1) if k + 1 < m else (k - 1, k)
        if m < 2:
            return 0.0
        d = self.pts[b] - self.pts[a]
        return math.atan2(d[1], d[0])


def line_points(p0: FloatArray, p1: FloatArray) -> FloatArray:
    """(n, 2) points from p0 to p1, spaced at most DS apart, both ends included."""
    n = max(2, math.ceil(float(np.hypot(*(p1 - p0))) / DS) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return p0[None, :] * (1 - t) + p1[None, :] * t


def strip_path(
    rect: FloatArray, plan: SwathPlan, first_dir: int, wall_margin: float
) -> tuple[Path, FloatArray]:
    """The boustrophedon path of one strip and its start pose (3,).

    Pass j lies at cross offset (j + 1/2) s and runs in direction first_dir (-1)^j along the
    strip (+1: along e_along). The first pass starts and the last ends `wall_margin` from the
    walls; the others end s/2 + wall_margin from them, joined by semicircles of radius s/2."""
    ea, ec, length, _ = strip_frame(rect)
    origin = rect[:2]
    rho = plan.turn_radius
    chunks: list[FloatArray] = []
    speeds: list[FloatArray] = []
    for j in range(plan.passes):
        d = first_dir * (-1) ** j
        lo = wall_margin if (j == 0 and d > 0) or (j == plan.passes - 1 and d < 0) else None
        hi = wall_margin if (j == 0 and d < 0) or (j == plan.passes - 1 and d > 0) else None
        a_lo = lo if lo is not None else rho + wall_margin
        a_hi = length - (hi if hi is not None else rho + wall_margin)
        a0, a1 = (a_lo, a_hi) if d > 0 else (a_hi, a_lo)
        c = (j + 0.5) * plan.spacing
        seg = line_points(origin + a0 * ea + c * ec, origin + a1 * ea + c * ec)
        if chunks:
            seg = seg[1:]
        chunks.append(seg)
        speeds.append(np.full(len(seg), plan.speed))
        if j + 1 < plan.passes:  # semicircle to the next pass, bulging towards the wall
            centre = origin + a1 * ea + (c + rho) * ec
            k = max(8, math.ceil(math.pi * rho / DS))
            phi = np.linspace(0.0, math.pi, k + 1)[1:]
            arc = (
                centre[None, :]
                - rho * np.cos(phi)[:, None] * ec[None, :]
                + d * rho * np.sin(phi)[:, None] * ea[None, :]
            )
            chunks.append(arc)
            speeds.append(np.full(len(arc), plan.turn_speed))
    pts = np.concatenate(chunks)
    path = Path(pts, np.concatenate(speeds))
    start = np.array([pts[0, 0], pts[0, 1], path.heading_at(0)])
    return path, start


def route_points(corners: FloatArray) -> FloatArray:
    """(n, 2) the polyline through the corner points (K, 2), sampled at most DS apart."""
    if len(corners) < 2:
        return np.asarray(corners, dtype=float).reshape(-1, 2)
    segs = [line_points(corners[k], corners[k + 1]) for k in range(len(corners) - 1)]
    return np.concatenate([segs[0]] + [sg[1:] for sg in segs[1:]])


def _joined(free: FreeSpace, p: tuple[float, float, float], ax: int) -> bool:
    """Do both ends of the pass (offset, lo, hi) reach the planning lattice in C?"""
    c, lo, hi = p
    ends = [np.array([c, a]) if ax == 0 else np.array([a, c]) for a in (lo, hi)]
    return all(free.snap(e, strict=True) >= 0 for e in ends)


def free_strip_path(
    rect: FloatArray, free: FreeSpace, plan: SwathPlan, first_dir: int, link_speed: float
) -> tuple[Path, FloatArray]:
    """The sweep of one strip round obstacles and polygons, and its start pose (3,).

    The strip's part of the drive region C (`freespace`) is cut into boustrophedon cells
    (`boustrophedon_cells`, passes along the strip's longer side); each cell is swept by the
    passes of the strip's pass grid (cross offsets (j + 1/2) s_k, s_k = W_k / P_k <= s the
    strip's width over P_k = ceil(W_k / plan.spacing) passes, so that plan.speed still gives C*
    on the swath's edge) that meet it
    (one at its middle if none does), each pass the chord of the cell, in alternating
    directions. The first cell is the one lowest along the cross axis (then along the passes),
    entered at its first pass in direction first_dir; the next is, greedily, the cell whose
    first pass start (either end, either order of its passes) is nearest to where the last pass
    ended. Passes run at plan.speed; the links between passes and cells follow
    `FreeSpace.path` (in C) at link_speed."""
    import shapely

    ea, _, _, _ = strip_frame(rect)
    along = 1 if ea[1] > 0 else 0
    ax = 1 - along
    key = (*map(float, rect), float(along))
    if key not in free.cells:  # the same strip is planned for both first directions
        free.cells[key] = boustrophedon_cells(free.drive.intersection(shapely.box(*rect)), along)
    cells = free.cells[key]
    ws = float(rect[2 + ax] - rect[ax])  # strips may differ in width: P_k passes, s_k <= s
    p_k = max(1, math.ceil(ws / plan.spacing - 1e-9))
    offsets = rect[ax] + (np.arange(p_k) + 0.5) * (ws / p_k)
    swept = [
        [p for p in cell_passes(c, offsets, along) if _joined(free, p, ax)] for c in cells
    ]  # passes the lattice does not reach (pockets behind narrow necks) are dropped
    swept = [p for p in swept if p]
    if not swept:
        mid = 0.5 * (rect[:2] + rect[2:])
        return Path(mid[None, :], np.full(1, link_speed)), np.array([mid[0], mid[1], 0.0])

    def point(c: float, a: float) -> FloatArray:
        return np.array([c, a]) if ax == 0 else np.array([a, c])

    def order(passes: list[tuple[float, float, float]], rev: bool, d0: int) -> list[FloatArray]:
        seq = passes[::-1] if rev else passes
        out = []
        for k, (c, lo, hi) in enumerate(seq):
            d = d0 * (-1) ** k
            a0, a1 = (lo, hi) if d > 0 else (hi, lo)
            out.append(np.array([point(c, a0), point(c, a1)]))
        return out

    first = min(range(len(swept)), key=lambda k: (swept[k][0][0], min(p[1] for p in swept[k])))
    todo = set(range(len(swept))) - {first}
    seq = order(swept[first], False, first_dir)
    legs: list[tuple[FloatArray, float]] = []
    here: FloatArray | None = None

    def add(passes: list[FloatArray]) -> FloatArray:
        nonlocal here
        for seg in passes:
            if here is not None:
                legs.append((route_points(free.path(here, seg[0])), link_speed))
            legs.append((line_points(seg[0], seg[1]), plan.speed))
            here = seg[1]
        assert here is not None
        return here

    end = add(seq)
    while todo:
        best: tuple[float, int, list[FloatArray]] | None = None
        for k in sorted(todo):
            for rev in (False, True):
                for d0 in (1, -1):
                    cand = order(swept[k], rev, d0)
                    dist = float(np.hypot(*(cand[0][0] - end)))
                    if best is None or dist < best[0] - 1e-9:
                        best = (dist, k, cand)
        assert best is not None
        todo.discard(best[1])
        end = add(best[2])
    pts = np.concatenate([legs[0][0]] + [lg[0][1:] for lg in legs[1:]])
    speed = np.concatenate(
        [np.full(len(legs[0][0]), legs[0][1])] + [np.full(len(lg[0]) - 1, lg[1]) for lg in legs[1:]]
    )
    keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-9])
    path = Path(pts[keep], speed[keep])
    start = np.array([path.pts[0, 0], path.pts[0, 1], path.heading_at(0)])
    return path, start


def first_directions(n: int, passes: int, flip: int, pattern: str) -> list[int]:
    """The first pass direction of each rectangle: "translate": all flip, so that every
    agent's path is a translate of the others' (in lockstep they stay as far apart as the
    rectangles' offsets); "alternate": d_k = flip (-1)^(k (P - 1)), so that the last pass of
    strip k and the first of strip k + 1 run the same way (neighbours out of step then follow
    each other instead of meeting head on)."""
    if pattern == "translate":
        return [flip] * n
    return [flip * (-1) ** (k * (passes - 1)) for k in range(n)]


def detour(
    pts: FloatArray,
    circles: FloatArray,
    width: float,
    height: float,
    margin: float,
    box: FloatArray | None = None,
) -> FloatArray:
    """(M', 2) the path with every run of samples inside an (inflated) circle (K, 3)
    [cx, cy, radius] replaced by the arc of that circle from entry to exit, on the side whose
    arc leaves [margin, width - margin] x [margin, height - margin] least, then enters the other
    circles least, then leaves `box` (4,) [x0, y0, x1, y1] (the agent's strip) least, the
    shorter one on ties; repeated (up to 6 rounds) until no sample is inside a
    circle, so overlapping circles are passed around as one. A path that starts (ends) inside
    a circle first leaves it radially (last enters it radially); ends inside the inflated
    circle are outside the guard's clearance when the inflation margin is > 0. A path wholly
    inside one circle is kept."""
    # after the first round, a circle that holds an end is tested only deeper than that end,
    # so that the radial exit (entry) laid there is not detoured again
    ends = np.hypot(*(pts[[0, -1]][:, None, :] - circles[None, :, :2]).T)  # (K, 2)
    deep = np.where(ends < circles[:, 2:3], ends * (1 - 1e-6), np.inf).min(axis=1)
    for rnd in range(6):
        clean = True
        for ci, (cx, cy, rad) in enumerate(circles):
            lim = rad if rnd == 0 else min(rad, float(deep[ci]))
            inside = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) < lim
            if not inside.any():
                continue
            clean = False
            pts = _detour_one(pts, inside, circles, ci, width, height, margin, box)
        if clean:
            break
    return pts


def _detour_one(
    pts: FloatArray,
    inside: np.ndarray,
    circles: FloatArray,
    ci: int,
    width: float,
    height: float,
    margin: float,
    box: FloatArray | None,
) -> FloatArray:
    cx, cy, rad = circles[ci]
    c = np.array([cx, cy])
    others = np.delete(circles, ci, axis=0)
    out: list[FloatArray] = []
    k, m = 0, len(pts)
    while k < m:
        j = k
        while j < m and inside[j] == inside[k]:
            j += 1
        if not inside[k]:
            out.append(pts[k:j])
        elif k == 0 and j == m:  # wholly inside: leave it (the guard's clearance is smaller)
            out.append(pts)
        else:  # a run inside: the arc from entry to exit (radially out from / in to an end)
            p0 = pts[k - 1] if k > 0 else pts[0]
            p1 = pts[j] if j < m else pts[-1]
            a0 = math.atan2(p0[1] - cy, p0[0] - cx)
            a1 = math.atan2(p1[1] - cy, p1[0] - cx)
            ccw = (a1 - a0) % (2 * math.pi)
            options = []
            for sweep in (ccw, ccw - 2 * math.pi):
                n = max(4, math.ceil(abs(sweep) * rad / DS))
                ang = a0 + sweep * np.linspace(0.0, 1.0, n + 1)[1:-1]
                arc = c[None, :] + rad * 1.0005 * np.column_stack([np.cos(ang), np.sin(ang)])
                bad = np.count_nonzero(
                    (arc[:, 0] < margin)
                    | (arc[:, 0] > width - margin)
                    | (arc[:, 1] < margin)
                    | (arc[:, 1] > height - margin)
                )
                enter = sum(
                    np.count_nonzero(np.hypot(arc[:, 0] - ox, arc[:, 1] - oy) < orad)
                    for ox, oy, orad in others
                )
                out_box = 0.0
                if box is not None:  # how far the arc strays out of the strip, summed [m]
                    dx = np.maximum(box[0] - arc[:, 0], 0) + np.maximum(arc[:, 0] - box[2], 0)
                    dy = np.maximum(box[1] - arc[:, 1], 0) + np.maximum(arc[:, 1] - box[3], 0)
                    out_box = float(np.sum(dx + dy))
                options.append((bad, enter, out_box, abs(sweep), arc))
            options.sort(key=lambda o: o[:4])
            arc = options[0][4]
            rim = c + rad * 1.0005 * np.array([math.cos(a0), math.sin(a0)])
            if k == 0:
                out.append(line_points(pts[0], rim))
            out.append(arc)
            if j == m:
                rim = c + rad * 1.0005 * np.array([math.cos(a1), math.sin(a1)])
                out.append(line_points(rim, pts[-1]))
        k = j
    return np.concatenate(out) if out else pts[:1]


def assign_strips(starts: FloatArray, strip_starts: FloatArray) -> np.ndarray:
    """(N,) strip index of each agent: the matching of agents (N, 2) to strip start points
    (N, 2) of least total distance (scipy.optimize.linear_sum_assignment)."""
    from scipy.optimize import linear_sum_assignment

    cost = np.hypot(
        starts[:, None, 0] - strip_starts[None, :, 0], starts[:, None, 1] - strip_starts[None, :, 1]
    )
    rows, cols = linear_sum_assignment(cost)
    out = np.empty(len(starts), dtype=int)
    out[rows] = cols
    return out


# ------------------------------------------------------------------------------ tracking


def pursuit(
    pose: FloatArray, path: Path, idx: int, lookahead: float, w_cap: float, dt: float
) -> tuple[float, float, int, bool]:
    """Pure pursuit of a sampled path: (u, omega, new progress index, done).

    The progress index moves to the closest sample within 1 m ahead; the goal is the sample
    `lookahead` further along the path; omega = u 2 sin(eta) / d (the arc through the goal,
    eta its bearing, d its distance), clipped to w_cap; u = v cos(eta), and a turn on the spot
    when the goal is behind (|eta| > pi/2). Near the end u slows to reach the last sample in a
    step; done when within 2 cm of it."""
    pts = path.pts
    m = len(pts)
    win = min(m, idx + math.ceil(1.0 / DS) + 1)
    d = np.hypot(pts[idx:win, 0] - pose[0], pts[idx:win, 1] - pose[1])
    idx = idx + int(np.argmin(d))
    end = pts[-1]
    d_end = math.hypot(end[0] - pose[0], end[1] - pose[1])
    if path.arclen[-1] - path.arclen[idx] < lookahead and d_end < 0.02:
        return 0.0, 0.0, m - 1, True
    j = int(np.searchsorted(path.arclen, path.arclen[idx] + lookahead))
    j = min(j, m - 1)
    goal = pts[j]
    gx, gy = goal[0] - pose[0], goal[1] - pose[1]
    dist = math.hypot(gx, gy)
    eta = math.remainder(math.atan2(gy, gx) - pose[2], 2 * math.pi)
    v = float(path.speed[idx])
    if j == m - 1:
        v = min(v, d_end / dt)
    if abs(eta) > math.pi / 2:
        return 0.0, math.copysign(w_cap, eta), idx, False
    u = v * math.cos(eta)
    w = 2.0 * u * math.sin(eta) / max(dist, 1e-9)
    if abs(w) > w_cap:  # too sharp: keep the curvature, lower the speed
        u *= w_cap / abs(w)
        w = math.copysign(w_cap, w)
    return u, w, idx, False


def turn_to(theta: float, target: float, w_cap: float, dt: float) -> tuple[float, bool]:
    """(omega, aligned): a turn on the spot towards heading `target` (within 0.02 rad)."""
    err = math.remainder(target - theta, 2 * math.pi)
    if abs(err) < 0.02:
        return 0.0, True
    return float(np.clip(err / dt, -w_cap, w_cap)), False


__all__ = [
    "Path",
    "SwathPlan",
    "assign_strips",
    "detour",
    "edge_dose",
    "equal_area_strips",
    "first_directions",
    "free_strip_path",
    "line_dose",
    "optimal_swath",
    "plan_swath",
    "pursuit",
    "route_points",
    "split_strips",
    "strip_frame",
    "strip_path",
    "swath_speed",
    "turn_to",
]
