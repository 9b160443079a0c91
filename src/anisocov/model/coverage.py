"""Coverage functionals and errors on a grid of the domain D, Eqs. (4)-(6), (15), (18).

The domain D is represented by the centres of square cells of side `cell`; a cell belongs to D
when its centre is inside the domain rectangle and outside every obstacle. Integrals over D are
midpoint sums (cell area times the integrand at the centre); they converge as O(cell) near the
sector's kinks and O(cell^2) in smooth regions (see tests/test_coverage.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .geometry import FloatArray
from .occlusion import Occlusion, hidden, sector_box, smoothed_visibility
from .sensing import Footprint, sector_terms
from .sensing_disc import DiscFootprint, disc_terms


def h(w: ArrayLike) -> FloatArray:
    """h(w) = max(0, w)^3 (Sec. II)."""
    m: FloatArray = np.maximum(0.0, np.asarray(w, dtype=float))
    return m * m * m


def h_prime(w: ArrayLike) -> FloatArray:
    """h'(w) = 3 max(0, w)^2."""
    m: FloatArray = np.maximum(0.0, np.asarray(w, dtype=float))
    return 3.0 * m * m


def h_second(w: ArrayLike) -> FloatArray:
    """h''(w) = 6 max(0, w)."""
    return 6.0 * np.maximum(0.0, np.asarray(w, dtype=float))


@dataclass(frozen=True)
class Grid:
    """Cell-centred grid over the rectangle [x0, x0 + nx*cell] x [y0, y0 + ny*cell].

    in_domain: (ny, nx) bool, True for cells of D (not inside an obstacle).
    Arrays on the grid are indexed [row = y index, column = x index].
    """

    x0: float
    y0: float
    cell: float
    nx: int
    ny: int
    in_domain: NDArray[np.bool_] = field(repr=False)

    @classmethod
    def rectangle(
        cls,
        width: float,
        height: float,
        cell: float,
        obstacles: ArrayLike | None = None,
        x0: float = 0.0,
        y0: float = 0.0,
    ) -> Grid:
        """Grid of D = [x0, x0 + width] x [y0, y0 + height] minus circular obstacles.

        obstacles: (K, 3) rows [cx, cy, radius]; cells whose centre lies inside a circle
        (distance < radius) are excluded from D.
        """
        if not (cell > 0 and math.isfinite(cell)):
            raise ValueError(f"cell must be a finite number > 0, got {cell}")
        nx = round(width / cell)
        ny = round(height / cell)
        if nx < 1 or ny < 1 or abs(width / cell - nx) > 1e-6 or abs(height / cell - ny) > 1e-6:
            raise ValueError(
                f"domain size {width} x {height} must be a positive multiple of cell {cell}"
            )
        xs = x0 + (np.arange(nx) + 0.5) * cell
        ys = y0 + (np.arange(ny) + 0.5) * cell
        gx, gy = np.meshgrid(xs, ys)
        mask = np.ones((ny, nx), dtype=bool)
        if obstacles is not None:
            for cx, cy, rad in np.asarray(obstacles, dtype=float).reshape(-1, 3):
                mask &= (gx - cx) ** 2 + (gy - cy) ** 2 >= rad * rad
        return cls(float(x0), float(y0), float(cell), int(nx), int(ny), mask)

    @property
    def cell_area(self) -> float:
        return self.cell * self.cell

    @property
    def area(self) -> float:
        """|D|: area of the cells that belong to D [m^2]."""
        return float(self.in_domain.sum()) * self.cell_area

    @property
    def xs(self) -> FloatArray:
        return self.x0 + (np.arange(self.nx, dtype=np.float64) + 0.5) * self.cell

    @property
    def ys(self) -> FloatArray:
        return self.y0 + (np.arange(self.ny, dtype=np.float64) + 0.5) * self.cell

    def centres(self) -> FloatArray:
        """(ny, nx, 2) cell centres."""
        gx, gy = np.meshgrid(self.xs, self.ys)
        return np.stack([gx, gy], axis=-1)

    def sector_window(self, pose: ArrayLike, fp: Footprint | DiscFootprint) -> tuple[slice, slice]:
        """(rows, cols) slices of the grid that contain the bounding box of SF_i.

        The box holds the apex, the two arc ends and every axis extreme of the circle that lies
        within the sector's angle range, so no cell of SF_i falls outside it. For a
        `DiscFootprint` it is the disc's box (`disc_window`).
        """
        if isinstance(fp, DiscFootprint):
            return self.disc_window(pose, fp)
        x, y, th = (float(v) for v in np.asarray(pose, dtype=float))
        a, rad = fp.half_angle, fp.radius
        angs = [th - a, th + a]
        for k in range(4):
            ext = k * math.pi / 2
            if abs(math.remainder(ext - th, 2 * math.pi)) < a:
                angs.append(ext)
        px = [x] + [x + rad * math.cos(t) for t in angs]
        py = [y] + [y + rad * math.sin(t) for t in angs]
        c0 = max(0, math.floor((min(px) - self.x0) / self.cell))
        c1 = min(self.nx, math.floor((max(px) - self.x0) / self.cell) + 1)
        r0 = max(0, math.floor((min(py) - self.y0) / self.cell))
        r1 = min(self.ny, math.floor((max(py) - self.y0) / self.cell) + 1)
        return slice(r0, max(r0, r1)), slice(c0, max(c0, c1))

    def disc_window(self, pose: ArrayLike, fp: DiscFootprint) -> tuple[slice, slice]:
        """(rows, cols) slices of the grid that contain the box [x -+ r] x [y -+ r] of a disc
        footprint centred at the pose's position (the heading is ignored)."""
        q = np.asarray(pose, dtype=float)
        x, y, rad = float(q[0]), float(q[1]), fp.radius
        c0 = max(0, math.floor((x - rad - self.x0) / self.cell))
        c1 = min(self.nx, math.floor((x + rad - self.x0) / self.cell) + 1)
        r0 = max(0, math.floor((y - rad - self.y0) / self.cell))
        r1 = min(self.ny, math.floor((y + rad - self.y0) / self.cell) + 1)
        return slice(r0, max(r0, r1)), slice(c0, max(c0, c1))


@dataclass(frozen=True)
class FootprintSample:
    """Sensing values on the cells of D_i = D n SF_i for one agent at one instant.

    rows, cols: (K,) grid indices; flat: (K,) row-major flat indices rows * nx + cols;
    s: (K,) S_i values; grad: (K, 3) dS_i/dq_i.
    """

    rows: NDArray[np.intp]
    cols: NDArray[np.intp]
    flat: NDArray[np.intp]
    s: FloatArray
    grad: FloatArray


def sample_footprint(
    grid: Grid,
    pose: ArrayLike,
    fp: Footprint | DiscFootprint,
    occlusion: Occlusion | None = None,
    smoothed: bool = False,
) -> FootprintSample:
    """Evaluate S_i and dS_i/dq_i on the cells of D_i = D n SF_i (Eq. (3), Sec. III).

    Only the cells of the sector's bounding box are visited; those inside the open sector and
    in D are kept, except the cells whose centre lies within one cell side of the apex (the
    apex disc). There the midpoint value of dS/dp_i grows like 1/d (S is discontinuous at the
    apex), so one cell centre at a distance eps from the apex would add ~cell^2/eps to a_i1 of
    (18) while the continuous integral stays bounded (docs/errata.md, "the apex cell"). The
    disc is left out of the deposit too, so that the integrals stay the exact gradient of the
    discrete objective; it holds at most pi/2 cells of the sector's ~alpha R^2 / cell^2.

    For a `DiscFootprint` (the isotropic baseline, `sensing_disc`) the cells are those of D
    whose centre lies in the open disc |p - p_i| < r, with S and dS/dq_i of `disc_terms`
    (dS/dtheta_i = 0); the disc has no apex, so no cell is left out.

    occlusion: only the cells the camera sees (the sight segment from p_i to the cell centre
    misses every occluder, `occlusion.hidden`) are kept, each with its unoccluded S_i: the
    hard truth the world deposits. The gradient is the law's model, that of S_i vis_w with the
    smoothed kernel (`occlusion.visibility`, docs/occlusion.md): vis_w dS/dq + S dvis_w/dq
    (vis_w does not depend on the heading). occlusion None: no occlusion (the path is then
    exactly the unoccluded one). smoothed (with occlusion): s = S_i vis_w instead of S_i, the
    smoothed objective whose gradient `grad` is (for tests and measurements of the model).
    """
    q = np.asarray(pose, dtype=float)
    if isinstance(fp, DiscFootprint):
        smp = _sample_disc(grid, q, fp)
    else:
        rr, cc, dx, dy = _window_cells(grid, q, grid.sector_window(q, fp))
        inside, s, grad = sector_terms(dx, dy, float(q[2]), fp, apex=grid.cell)
        smp = _domain_sample(grid, rr[inside], cc[inside], s, grad)
    if occlusion is None:
        return smp
    return _occlude(grid, q, fp, smp, occlusion, smoothed)


def _occlude(
    grid: Grid,
    q: FloatArray,
    fp: Footprint | DiscFootprint,
    smp: FootprintSample,
    occlusion: Occlusion,
    smoothed: bool,
) -> FootprintSample:
    """The seen cells of the sample (hard visibility) with their S (or S vis_w when
    `smoothed`), the gradient of S vis_w by the product rule."""
    alpha = fp.half_angle if isinstance(fp, Footprint) else math.pi
    box = sector_box(q, fp.radius, alpha)
    px = grid.x0 + (smp.cols + 0.5) * grid.cell
    py = grid.y0 + (smp.rows + 0.5) * grid.cell
    seen = ~hidden(q, px, py, occlusion.occluders, box)
    vis, dvis = smoothed_visibility(q, px, py, occlusion, box, fp.radius, seen)
    s = smp.s[seen]
    v = vis[seen]
    grad = smp.grad[seen] * v[:, None]
    grad[:, :2] += s[:, None] * dvis[seen]
    rr, cc = smp.rows[seen], smp.cols[seen]
    return FootprintSample(rr, cc, smp.flat[seen], s * v if smoothed else s, grad)


def _sample_disc(grid: Grid, q: FloatArray, fp: DiscFootprint) -> FootprintSample:
    """`sample_footprint` for a disc footprint: cells of D with centre inside |p - p_i| < r."""
    rr, cc, dx, dy = _window_cells(grid, q, grid.disc_window(q, fp))
    inside, s, grad = disc_terms(dx, dy, fp)
    return _domain_sample(grid, rr[inside], cc[inside], s, grad)


def _window_cells(
    grid: Grid, q: FloatArray, window: tuple[slice, slice]
) -> tuple[np.ndarray, np.ndarray, FloatArray, FloatArray]:
    """(rows, cols, dx, dy): every cell of a (rows, cols) window, its centre's offset from q."""
    rs, cs = window
    rows = np.arange(rs.start, rs.stop)
    cols = np.arange(cs.start, cs.stop)
    rr = np.repeat(rows, cols.size)
    cc = np.tile(cols, rows.size)
    dx = grid.x0 + (cc + 0.5) * grid.cell - q[0]
    dy = grid.y0 + (rr + 0.5) * grid.cell - q[1]
    return rr, cc, dx, dy


def _domain_sample(
    grid: Grid, rr: np.ndarray, cc: np.ndarray, s: FloatArray, grad: FloatArray
) -> FootprintSample:
    """The footprint's cells that lie in D (outside every obstacle)."""
    dom = grid.in_domain[rr, cc]
    if not np.all(dom):
        rr, cc, s, grad = rr[dom], cc[dom], s[dom], grad[dom]
    return FootprintSample(rr, cc, rr * grid.nx + cc, s, grad)


Target = float | FloatArray
"""C*: a constant, or per-cell targets C*(p) (`priority.py`). The footprint functions take
C* at the sample's cells, (K,); the grid functions the (ny, nx) map."""


def _on_domain(c_star: Target, grid: Grid) -> Target:
    """C* at the cells of D, in the order of q[grid.in_domain]: the constant, or the map's."""
    return (
        c_star
        if np.ndim(c_star) == 0
        else np.asarray(c_star).reshape(grid.ny, grid.nx)[grid.in_domain]
    )


def footprint_integrals(
    q_level: FloatArray, sample: FootprintSample, theta: float, c_star: Target, cell_area: float
) -> tuple[float, float, float]:
    """a_i0, a_i1, a_i2 of Eq. (18) over D_i, midpoint rule.

    q_level: (K,) coverage level seen by the agent at the sample's cells (Q_i or Q); c_star:
    C*, or (K,) C*(p) at those cells (a priority map: C* - Q becomes C*(p) - Q throughout).
    a0 = int h''(C* - Q) S^2,  a1 = int h'(C* - Q) (dS/dx_i cos th + dS/dy_i sin th),
    a2 = int h'(C* - Q) dS/dtheta_i.
    """
    w = c_star - q_level
    hp = h_prime(w)
    hpp = h_second(w)
    a0 = float(np.dot(hpp, sample.s * sample.s)) * cell_area
    along = sample.grad[:, 0] * math.cos(theta) + sample.grad[:, 1] * math.sin(theta)
    a1 = float(np.dot(hp, along)) * cell_area
    a2 = float(np.dot(hp, sample.grad[:, 2])) * cell_area
    return a0, a1, a2


def global_error(q_total: FloatArray, grid: Grid, c_star: Target) -> float:
    """E = int_D h(C* - Q) dp, Eq. (6). q_total: (ny, nx); c_star: C* or the (ny, nx) map."""
    return float(h(_on_domain(c_star, grid) - q_total[grid.in_domain]).sum()) * grid.cell_area


def initial_error(grid: Grid, c_star: Target) -> float:
    """E(0) = C*^3 |D| (Q = 0 everywhere); with a (ny, nx) map sum_D C*(p)^3 a_cell."""
    if np.ndim(c_star) == 0:
        return float(c_star) ** 3 * grid.area
    return float(h(_on_domain(c_star, grid)).sum()) * grid.cell_area


def local_error(
    q_level: FloatArray, sample: FootprintSample, c_star: Target, cell_area: float
) -> float:
    """e_i = int_{D_i} h(C* - Q_i) dp, Eq. (5). q_level: (K,) at the sample's cells."""
    return float(h(c_star - q_level).sum()) * cell_area


def rate_sum(q_level: FloatArray, s: FloatArray, c_star: Target) -> float:
    """sum_k h'(C* - Q_k) S_k over footprint cells: the coverage rate -e~ of Eq. (15) divided
    by the cell area (its one home: the integrals, the supervisor and the engines use it).
    q_level, s: (K,) level and S at the footprint's cells."""
    return float(np.dot(h_prime(c_star - q_level), s))


def rate_error(
    q_level: FloatArray, sample: FootprintSample, c_star: Target, cell_area: float
) -> float:
    """e~_i = -int_{D_i} h'(C* - Q_i) S_i dp, Eq. (15)."""
    return -rate_sum(q_level, sample.s, c_star) * cell_area


def covered_fraction(q_total: FloatArray, grid: Grid, c_star: Target) -> float:
    """Fraction of D with Q >= C* (the plain covered fraction); C*(p) with a (ny, nx) map."""
    inside = q_total[grid.in_domain]
    return float(np.count_nonzero(inside >= _on_domain(c_star, grid))) / max(1, inside.size)
