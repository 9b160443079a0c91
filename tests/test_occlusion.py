"""Occlusion (issue 13, docs/occlusion.md): S^vis = S vis, vis = 0 behind every occluder.

Independent references: the shadow of a circle in polar coordinates about the apex (scipy
quad of the blocked length of each ray), central finite differences of the discrete occluded
objective, shapely's segment geometry, the pre-occlusion commit's results.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from anisocov import load_scenario
from anisocov.model.coverage import Grid, footprint_integrals, rate_sum, sample_footprint
from anisocov.model.occlusion import Occluders, Occlusion, sector_box, sees, visibility
from anisocov.model.sensing import Footprint, forward_sector_mask, sensing_function
from anisocov.sim.engine import NumbaEngine, NumpyEngine, make_engine
from anisocov.sim.result import drop_write_attrs
from anisocov.sim.simulation import Simulation
from anisocov.world.setup import build_setup

R = 6.0
ALPHA = math.pi / 6
FP = Footprint(R, ALPHA)
C_STAR = 1.0

SQUARE = np.array([[8.0, 6.6], [9.3, 6.8], [9.1, 8.1], [7.9, 7.9]])  # a polygon obstacle
# the boundary ring of an L-shaped domain inside [0, 15]^2 (the upper right quarter cut out)
L_RING = np.array([[0.02, 0.02], [14.98, 0.02], [14.98, 7.03], [9.03, 7.03], [9.03, 14.98],
                   [0.02, 14.98]])  # fmt: skip


def engines():
    out = [NumpyEngine]
    try:
        import numba  # noqa: F401

        out.append(NumbaEngine)
    except ImportError:  # pragma: no cover
        pass
    return out


# --------------------------------------------------------------- 1. closed form: the shadow


def blocked_area(q, c, rho):
    """Area of the sector (R, ALPHA, heading 0 at q) hidden behind or inside the circle (c, rho):
    each ray at bearing psi with |psi - psi_c| < asin(rho / d) is blocked from its entry
    distance d cos - sqrt(rho^2 - d^2 sin^2) on; the area is int (R^2 - r_in^2) / 2 dpsi."""
    dx, dy = c[0] - q[0], c[1] - q[1]
    d = math.hypot(dx, dy)
    psi_c = math.atan2(dy, dx)
    beta = math.asin(rho / d)

    def half(psi):
        s = math.sin(psi - psi_c)
        r_in = d * math.cos(psi - psi_c) - math.sqrt(max(0.0, rho * rho - d * d * s * s))
        return 0.5 * (R * R - min(R, r_in) ** 2)

    lo, hi = max(-ALPHA, psi_c - beta), min(ALPHA, psi_c + beta)
    return integrate.quad(half, lo, hi, epsabs=1e-12, limit=200)[0]


@pytest.mark.parametrize(("centre", "rho"), [((3.0, 0.2), 0.8), ((2.5, -0.9), 0.6)])
def test_visible_area_behind_one_circle_closed_form(centre, rho):
    cell = 0.05
    q = np.array([1.0, 7.0, 0.0])
    c = (q[0] + centre[0], q[1] + centre[1])
    grid = Grid.rectangle(15.0, 15.0, cell, [[c[0], c[1], rho]])
    free = Grid.rectangle(15.0, 15.0, cell)
    exact_blocked = blocked_area(q, c, rho)
    # the grid's sector without obstacle (apex disc left out) against alpha R^2 calibrates the
    # boundary error; the visible cells of D must then miss exactly the blocked area
    n_free = sample_footprint(free, q, FP).s.size
    occ = Occlusion(Occluders.build([[c[0], c[1], rho]]), 0.0)
    smp = sample_footprint(grid, q, FP, occ)
    area_vis = smp.s.size * grid.cell_area
    perimeter = 2 * R + 2 * ALPHA * R + 2 * R + 2 * math.pi * rho  # sector + shadow edges
    tol = 0.25 * perimeter * cell
    assert abs(n_free * cell * cell - ALPHA * R * R) < tol
    assert area_vis == pytest.approx(n_free * cell * cell - exact_blocked, abs=tol)
    assert exact_blocked > 10 * tol  # the shadow is large against the tolerance: this can fail
    # with softness w the law's model (vis_w-weighted area) converges to the hard one,
    # linearly in w
    gaps = []
    for w in (0.4, 0.2, 0.1):
        soft = sample_footprint(grid, q, FP, Occlusion(occ.occluders, w), smoothed=True)
        unocc = sample_footprint(grid, q, FP)
        s_of = dict(zip(unocc.flat.tolist(), unocc.s.tolist(), strict=True))
        vis_area = sum(
            v / s_of[f] for f, v in zip(soft.flat.tolist(), soft.s.tolist(), strict=True)
        )
        gaps.append(area_vis - vis_area * grid.cell_area)
    assert all(g > 0 for g in gaps)  # the penumbra only removes area (on the lit side)
    assert gaps[0] > gaps[1] > gaps[2]
    assert gaps[2] / gaps[0] == pytest.approx(0.25, abs=0.08)


@pytest.mark.parametrize("engine_cls", engines())
@pytest.mark.parametrize("w", [0.0, 0.2, 0.5])
def test_hard_deposit_is_zero_behind_a_circle_and_s_where_seen(engine_cls, w):
    """The deposit is the hard truth, whatever the law's softness w: a cell straight behind a
    circle (on the sector's axis, beyond it) receives exactly 0, a visible cell exactly the
    unoccluded S of Eq. (3), also the cells just beside the shadow edge, inside the
    penumbra of width w the smoothed model vis_w < 1 puts on the lit side."""
    cell = 0.1
    q = np.array([1.05, 7.05, 0.0])  # on cell centres' lines: the axis row passes centres
    circle = [4.05, 7.05, 0.8]
    grid = Grid.rectangle(15.0, 15.0, cell, [circle])
    occ = Occlusion(Occluders.build([circle]), w)
    eng = engine_cls(grid, FP, 1, C_STAR, False, occlusion=occ)
    eng.sample(q[None])
    smp = eng.samples[0] if isinstance(eng, NumpyEngine) else eng.sample_of(0)
    eng.deposit(1.0)
    got = eng.q_total.reshape(grid.ny, grid.nx)
    row = int((q[1] - grid.y0) / cell)  # the axis row
    behind = [int((x - grid.x0) / cell) for x in (5.25, 6.0, 6.85)]  # past the circle, < R
    for col in behind:
        assert grid.in_domain[row, col]
        assert got[row, col] == 0.0
    # the shadow's half-angle is asin(0.8 / 3) = 15.47 deg; the cell at bearing 17.5 deg,
    # 3.5 m out, is seen, and about 0.12 m beside the shadow edge (in the penumbra of w)
    psi, dist = math.radians(17.5), 3.5
    col = int((q[0] + dist * math.cos(psi) - grid.x0) / cell)
    r = int((q[1] + dist * math.sin(psi) - grid.y0) / cell)
    pc = np.array([grid.x0 + (col + 0.5) * cell, grid.y0 + (r + 0.5) * cell])
    edge = math.atan2(pc[1] - q[1], pc[0] - q[0]) - math.asin(0.8 / 3.0)
    beside = math.hypot(*(pc - q[:2])) * math.sin(edge)  # distance from the edge's line
    assert 0.0 < beside < 0.19
    s_exact = float(sensing_function(pc[None], q, FP)[0])  # Eq. (3) at the cell centre
    assert s_exact > 0.0
    assert got[r, col] == pytest.approx(s_exact, rel=1e-9)
    # every deposited value is the unoccluded S of its cell, to the bit (the same engine
    # without occluders), and the deposit is exactly the sample
    plain = engine_cls(grid, FP, 1, C_STAR, False)
    plain.sample(q[None])
    ps = plain.samples[0] if isinstance(plain, NumpyEngine) else plain.sample_of(0)
    s_of = dict(zip(ps.flat.tolist(), ps.s.tolist(), strict=True))
    assert smp.flat.size < ps.flat.size  # the shadow is left out
    assert all(v == s_of[f] for f, v in zip(smp.flat.tolist(), smp.s.tolist(), strict=True))
    assert got.ravel()[r * grid.nx + col] == s_of[r * grid.nx + col]
    if w >= 0.2:  # the law's model credits that cell with less than the camera sees:
        # vis_w = 1 - S(1 - l / w) there (l: its distance from the edge's line; it lies more
        # than w beyond the tangent point, so the second factor of the penumbra is 1)
        soft = sample_footprint(grid, q, FP, occ, smoothed=True)
        k = int(np.flatnonzero(soft.flat == r * grid.nx + col)[0])
        x = 1.0 - beside / w
        assert soft.s[k] / s_of[r * grid.nx + col] == pytest.approx(1 - x * x * (3 - 2 * x))
        assert soft.s[k] < 0.99 * s_exact


# ------------------------------------------------------------- 2. finite differences of (18)


def q_field(grid):
    c = grid.centres()
    return (0.5 + 0.3 * np.sin(0.4 * c[..., 0] + 0.2) * np.cos(0.3 * c[..., 1])).ravel()


OCCLUDER_SETS = {
    "circles": (np.array([[7.0, 7.5, 1.0], [5.5, 11.0, 0.7]]), []),
    "polygons": (np.zeros((0, 3)), [SQUARE, L_RING]),
}
FD_POSES = [
    (3.0, 7.3, 0.05),
    (4.0, 9.5, -0.4),
    (3.3, 6.1, 0.45),
    (5.2, 3.1, 0.9),
    (3.1, 11.6, -0.35),
]


@pytest.mark.parametrize("kind", sorted(OCCLUDER_SETS))
@pytest.mark.parametrize("engine_cls", engines())
def test_occluded_integrals_are_the_gradient_of_the_discrete_objective(kind, engine_cls):
    """a1, a2 of (18) against central differences of the law's smoothed coverage rate
    J_w(q) = sum_k h'(C* - Q_k) S(q, p_k) vis_w(q, p_k) cell^2 (the model of -e~ of (15)
    whose derivative along the heading / the turn they are); a0 against the second
    derivative in delta of the discrete error sum_k h(C* - Q_k - delta S_k) cell^2 at
    delta = 0 over the seen cells (the hard deposit). Fixed smooth Q < C*."""
    circles, rings = OCCLUDER_SETS[kind]
    grid = Grid.rectangle(15.0, 15.0, 0.1, circles)
    occ = Occlusion(Occluders.build(circles, rings), 0.2)
    eng = engine_cls(grid, FP, 1, C_STAR, False, occlusion=occ)
    eng.q_total[:] = q_field(grid)
    ca = grid.cell_area

    def rate(p):
        smp = sample_footprint(grid, np.asarray(p, dtype=float), FP, occ, smoothed=True)
        return rate_sum(eng.q_total[smp.flat], smp.s, C_STAR) * ca

    hh = 1e-5
    checked_penumbra = 0
    for pose in FD_POSES:
        q = np.array(pose)
        eng.sample(q[None])
        a0, a1, a2 = eng.integrals(q[2:3])[0]
        th = q[2]
        fd = []
        for k in range(3):
            e = np.zeros(3)
            e[k] = hh
            fd.append((rate(q + e) - rate(q - e)) / (2 * hh))
        fd1 = fd[0] * math.cos(th) + fd[1] * math.sin(th)
        assert a1 == pytest.approx(fd1, rel=1e-6, abs=1e-7)
        assert a2 == pytest.approx(fd[2], rel=1e-6, abs=1e-7)
        # a0 = d^2/d delta^2 sum h(C* - Q - delta S^vis)
        smp = sample_footprint(grid, q, FP, occ)
        lv = eng.q_total[smp.flat]

        def err(dl, lv=lv, smp=smp):
            return float(np.sum(np.maximum(0.0, C_STAR - lv - dl * smp.s) ** 3)) * ca

        dd = 1e-3
        fd0 = (err(dd) - 2 * err(0.0) + err(-dd)) / dd**2
        assert a0 == pytest.approx(fd0, rel=1e-6)
        # the penumbra's own term S dvis/dq matters: without it a1 misses the FD by far more
        # than the tolerance at poses whose sector holds a shadow edge
        plain = sample_footprint(grid, q, FP)
        s_of = dict(zip(plain.flat.tolist(), range(plain.flat.size), strict=True))
        rows = np.array([s_of[f] for f in smp.flat.tolist()])
        vis = sample_footprint(grid, q, FP, occ, smoothed=True).s / plain.s[rows]
        no_dvis = plain.grad[rows] * vis[:, None]
        cut = type(smp)(smp.rows, smp.cols, smp.flat, smp.s, no_dvis)
        _, b1, _ = footprint_integrals(lv, cut, th, C_STAR, ca)
        if abs(b1 - fd1) > 1e-3 * max(1.0, abs(fd1)):
            checked_penumbra += 1
    assert checked_penumbra >= 3


# ------------------------------------------------ 3. no coverage in a shadow or outside D


def _hard_hidden(q, px, py, circles):
    """Independent reference: the segment q -> p meets a circle (distance from the centre to
    the segment <= rho), written from scratch."""
    out = np.zeros(px.shape, dtype=bool)
    ex, ey = px - q[0], py - q[1]
    ee = ex * ex + ey * ey
    for cx, cy, rho in circles:
        t = np.clip(((cx - q[0]) * ex + (cy - q[1]) * ey) / np.where(ee > 0, ee, 1.0), 0, 1)
        out |= np.hypot(q[0] + t * ex - cx, q[1] + t * ey - cy) <= rho
    return out


def test_coverage_never_accumulates_in_a_shadow():
    scn = load_scenario("obstacles", ["simulation.duration=20", "simulation.record_every=20"])
    sim = Simulation(scn)
    assert sim.engine.occlusion is not None
    seen_poses: list[np.ndarray] = []
    sample = sim.engine.sample

    def logging_sample(poses, agents=None):
        who = range(sim.n) if agents is None else agents
        seen_poses.extend(np.array(poses[i]) for i in who)
        sample(poses, agents)

    sim.engine.sample = logging_sample  # type: ignore[method-assign]
    sim.run()
    grid, circles = sim.setup.grid, sim.setup.obstacles
    c = grid.centres().reshape(-1, 2)
    ever_seen = np.zeros(c.shape[0], dtype=bool)
    ever_in_sector = np.zeros(c.shape[0], dtype=bool)
    for q in seen_poses:
        sect = forward_sector_mask(c, q, FP) & (np.hypot(*(c - q[:2]).T) >= grid.cell)
        ever_in_sector |= sect
        idx = np.flatnonzero(sect)
        ever_seen[idx] |= ~_hard_hidden(q, c[idx, 0], c[idx, 1], circles)
    q_tot = sim.engine.q_total
    dom = grid.in_domain.ravel()
    shadow_only = ever_in_sector & ~ever_seen & dom
    assert shadow_only.sum() > 100  # cells the cameras would have covered without occlusion
    assert np.all(q_tot[shadow_only] == 0.0)
    assert np.all(q_tot[~dom] == 0.0)
    assert np.all(q_tot[~ever_seen] == 0.0)
    assert np.count_nonzero(q_tot[ever_seen]) > 0.9 * ever_seen.sum()


# ------------------------------------------------------------- 4. off = the old code path


# sha256 of Q after 15 s of `obstacles` at commit 27ab70c (before occlusion existed), default
# kernel; like docs/results.md's row this is exact for one build on one kind of CPU.
OLD_Q_SHA = "600e960a01eeaeaf267d7a06e777e86ea15fd2d35af388e19bff7c258f5f0849"


def test_occlusion_off_is_the_unoccluded_path(monkeypatch):
    from anisocov.kernels import occlusion as kernels
    from anisocov.model import coverage

    def boom(*a, **k):
        raise AssertionError("occluded path taken")

    monkeypatch.setattr(coverage, "_occlude", boom)
    monkeypatch.setattr(kernels, "sample_all_occluded", boom)
    monkeypatch.setattr(kernels, "sample_one_occluded", boom)
    scn = load_scenario("obstacles", ["simulation.duration=15", "occlusion.enabled=false"])
    sim = Simulation(scn)
    assert sim.setup.occlusion is None and sim.engine.occlusion is None
    sim.run()
    digest = hashlib.sha256(np.ascontiguousarray(sim.engine.q_total).tobytes()).hexdigest()
    if sim.engine.name == "numba" and digest != OLD_Q_SHA:  # pragma: no cover
        pytest.skip("another build/CPU: the pinned digest does not apply (see the comment)")
    assert digest == OLD_Q_SHA
    # no obstacles: on or off, nothing to occlude, the same (unoccluded) engine
    for flag in ("true", "false"):
        su = build_setup(load_scenario("paper", [f"occlusion.enabled={flag}"]))
        assert su.occlusion is None
    # on by default with obstacles; off on request
    assert build_setup(load_scenario("obstacles")).occlusion is not None
    assert make_engine("numpy", Grid.rectangle(2, 2, 0.5), FP, 1, 1.0, False,
                       occlusion=Occlusion(Occluders.build(), 0.2)).occlusion is None  # fmt: skip


def test_occluded_run_differs_and_engines_agree_over_a_short_run():
    """The first steps (as tests/test_engine.py: later, rounding grows in the closed loop)."""
    base = ["simulation.duration=0.25"]
    runs = {}
    for kern in ("numpy", "numba") if NumbaEngine in engines() else ("numpy",):
        sim = Simulation(load_scenario("obstacles", [*base, f"simulation.kernel={kern}"]))
        sim.run()
        runs[kern] = sim.engine.q_total.copy()
    off = Simulation(load_scenario("obstacles", [*base, "occlusion.enabled=false"]))
    off.run()
    assert not np.array_equal(runs["numpy"], off.engine.q_total)
    if "numba" in runs:
        np.testing.assert_allclose(runs["numba"], runs["numpy"], rtol=1e-9, atol=1e-12)


# ------------------------------------------------- 5. properties against shapely, both paths


coord = st.floats(0.0, 10.0, allow_nan=False)


@st.composite
def worlds(draw):
    circles = [
        (draw(coord), draw(coord), draw(st.floats(0.2, 2.0)))
        for _ in range(draw(st.integers(0, 3)))
    ]
    rings = []
    for _ in range(draw(st.integers(0, 2))):
        cx, cy = draw(coord), draw(coord)
        n = draw(st.integers(3, 7))
        rad = draw(st.lists(st.floats(0.3, 2.0), min_size=n, max_size=n))
        ang = np.sort(draw(st.lists(st.floats(0.0, 2 * math.pi), min_size=n, max_size=n,
                                    unique=True)))  # fmt: skip
        ring = np.column_stack([cx + np.array(rad) * np.cos(ang), cy + np.array(rad) * np.sin(ang)])
        if shapely.Polygon(ring).is_valid and shapely.Polygon(ring).area > 1e-3:
            rings.append(ring)
    q = (draw(coord), draw(coord))
    pts = np.array([(draw(coord), draw(coord)) for _ in range(12)])
    w = draw(st.sampled_from([0.0, 0.05, 0.2, 0.5]))
    return np.array(circles).reshape(-1, 3), rings, np.array(q), pts, w


@settings(max_examples=150, deadline=None)
@given(worlds())
def test_visibility_properties_against_shapely(world):
    circles, rings, q, pts, w = world
    occ = Occlusion(Occluders.build(circles, rings), w)
    box = (-1e9, -1e9, 1e9, 1e9)
    vis, grad = visibility(q, pts[:, 0], pts[:, 1], occ, box, 1e9)
    assert np.all((vis >= 0.0) & (vis <= 1.0)) and np.all(np.isfinite(grad))
    seg = [shapely.LineString([q, p]) for p in pts]
    blocked = np.array(
        [
            any(s.distance(shapely.Point(cx, cy)) <= rho for cx, cy, rho in circles)
            or any(s.intersects(shapely.LinearRing(r)) for r in rings)
            for s in seg
        ]
    )
    # exact ties (a sight line grazing a circle to the last bit) are measure zero
    assert np.all(vis[blocked] == 0.0)
    assert np.all(vis[~blocked] > 0.0) or w > 0.0
    if w == 0.0:
        assert np.all(vis[~blocked] == 1.0)
    if NumbaEngine in engines():
        from anisocov.kernels import occlusion as kernels

        oc = occ.occluders
        csel, ssel, vsel = kernels._select_occluders(
            q[0], q[1], box, 1e9, w, oc.circles, oc.segs, oc.verts, oc.nbrs
        )
        for k, (x, y) in enumerate(pts):
            seen, v, gx, gy = kernels._cell_visibility(
                q[0], q[1], x, y, x - q[0], y - q[1], csel, ssel, vsel, w
            )
            assert seen == (not blocked[k]) or vis[k] == 0.0  # a tie on the last bit
            assert v == pytest.approx(vis[k], rel=1e-12, abs=1e-15)
            assert gx == pytest.approx(grad[k, 0], rel=1e-10, abs=1e-12)
            assert gy == pytest.approx(grad[k, 1], rel=1e-10, abs=1e-12)


@pytest.mark.parametrize("cell", [0.1, 0.25])
def test_occluded_samples_agree_between_engines(cell):
    """The compiled occluded kernel equals the NumPy reference (cells, S^vis, gradient)."""
    if NumbaEngine not in engines():  # pragma: no cover
        pytest.skip("numba not installed")
    rng = np.random.default_rng(7)
    circles = np.array([[7.0, 7.0, 1.5], [3.0, 12.0, 1.0]])
    grid = Grid.rectangle(15.0, 15.0, cell, circles)
    for w in (0.0, 0.2):
        occ = Occlusion(Occluders.build(circles, [SQUARE + np.array([2.0, -3.0]), L_RING]), w)
        poses = np.column_stack([rng.uniform(0, 15, 70), rng.uniform(0, 15, 70),
                                 rng.uniform(-math.pi, math.pi, 70)])  # fmt: skip
        poses[:3, 2] = [0.0, math.pi / 2, -math.pi]
        ref = NumpyEngine(grid, FP, 70, 1.0, False, occlusion=occ)
        # >= 64 agents: the parallel kernel
        fast = NumbaEngine(grid, FP, 70, 1.0, False, occlusion=occ)
        ref.sample(poses)
        fast.sample(poses)
        for i in range(70):
            a, b = ref.samples[i], fast.sample_of(i)
            assert np.array_equal(a.flat, b.flat), poses[i]
            np.testing.assert_allclose(b.s, a.s, rtol=1e-10, atol=0)
            np.testing.assert_allclose(b.grad, a.grad, rtol=1e-10, atol=1e-13)
        for pose in poses[:5]:
            assert fast.coverage_rate(pose) == pytest.approx(ref.coverage_rate(pose), rel=1e-10)


def test_occluders_build_validates_and_flattens():
    occ = Occluders.build([[1.0, 2.0, 0.5]], [SQUARE])
    assert occ.circles.shape == (1, 3) and occ.segs.shape == (4, 4)
    np.testing.assert_array_equal(occ.segs[-1], [*SQUARE[-1], *SQUARE[0]])
    np.testing.assert_array_equal(occ.nbrs[0], [*SQUARE[-1], *SQUARE[1]])
    with pytest.raises(ValueError, match="not be repeated"):
        Occluders.build(None, [np.vstack([SQUARE, SQUARE[:1]])])
    with pytest.raises(ValueError, match="at least 3"):
        Occluders.build(None, [SQUARE[:2]])
    with pytest.raises(ValueError, match="radius > 0"):
        Occluders.build([[0.0, 0.0, -1.0]])
    with pytest.raises(ValueError, match=">= 0"):
        Occlusion(occ, -0.1)
    assert sector_box((0.0, 0.0, 0.0), 1.0, 0.5)[2] == pytest.approx(1.0)


def test_scenario_keys_validated():
    from anisocov.config.sections import ScenarioError

    with pytest.raises((ScenarioError, ValueError), match="softness"):
        load_scenario("obstacles", ["occlusion.softness=-1"])
    su = build_setup(load_scenario("obstacles", ["occlusion.softness=0.05"]))
    assert su.occlusion is not None and su.occlusion.softness == 0.05


def test_supervisor_waypoints_see_their_target():
    """With occlusion a waypoint must see its target: the `obstacles` seed-0 run used to keep
    two cells under its obstacle at (11.5, 3.0) uncovered to the end (every 10 s the same
    target, from a pose whose sight line grazed the obstacle). A scorer that prefers blind
    poses picks one unless `sees` rules them out."""
    from anisocov.model.supervisor import select_waypoints

    su = build_setup(load_scenario("obstacles"), 0)
    grid = su.grid
    eng = make_engine("numpy", grid, su.sensor, 4, 1.0, False, occlusion=su.occlusion)
    q = np.where(grid.in_domain, 1.0, 0.0)
    target = np.array([11.85, 2.05])
    row, col = int(target[1] / grid.cell), int(target[0] / grid.cell)
    assert grid.in_domain[row, col]
    q[row, col] = 0.0  # the only uncovered cell: the target

    def blind_first(pose):
        return 0.0 if eng.sees(pose, target) else 1.0

    poses = np.array([[2.0, 12.0, 0.0], [13.0, 13.0, 0.0], [2.0, 7.0, 0.0], [8.0, 13.0, 0.0]])
    seen = {}
    for with_sees in (False, True):
        chosen = select_waypoints(
            q, grid, poses, [0], su.obstacles, su.footprint, 1.0, su.rules,
            np.random.default_rng(3), blind_first, eng.sees if with_sees else None,
        )  # fmt: skip
        aim = chosen[0][:2] - target
        assert (
            min(abs(np.hypot(*aim) - d) for d in (su.rules.standoff, su.rules.standoff / 2)) < 1e-9
        )
        seen[with_sees] = eng.sees(chosen[0], target)
    assert seen == {False: False, True: True}


def test_occluded_run_resumes_from_a_checkpoint(tmp_path):
    """The engine's occlusion travels in the checkpoint: a resumed occluded run equals the
    uninterrupted one."""
    import xarray as xr

    from anisocov.sim.checkpoint import load_checkpoint, save_checkpoint

    scn = load_scenario("obstacles", ["simulation.duration=4"])
    full = Simulation(scn, 1).run()

    class Stop(Exception):
        pass

    def ck_then_crash(s):
        save_checkpoint(s, tmp_path)
        raise Stop

    with pytest.raises(Stop):
        Simulation(scn, 1).run(checkpoint=ck_then_crash, checkpoint_every=2.0)
    resumed = load_checkpoint(tmp_path)
    assert resumed.engine.occlusion is not None
    xr.testing.assert_identical(
        drop_write_attrs(resumed.run().dataset), drop_write_attrs(full.dataset)
    )


@pytest.mark.parametrize("n", [6, 70])  # serial and parallel occluded kernels
def test_a_mixed_team_is_occluded_with_each_agents_own_sector(n):
    """Occlusion and a mixed team together (issue 13): the compiled engine samples each agent's
    own sector with visibility, cell for cell as the NumPy reference with that agent's
    footprint; cells hidden from an agent carry none of its S."""
    if NumbaEngine not in engines():  # pragma: no cover
        pytest.skip("numba not installed")
    rng = np.random.default_rng(3)
    circles = np.array([[7.0, 7.0, 1.5], [3.0, 12.0, 1.0]])
    grid = Grid.rectangle(15.0, 15.0, 0.1, circles)
    occ = Occlusion(Occluders.build(circles, [SQUARE + np.array([2.0, -3.0])]), 0.2)
    fps = tuple(Footprint(4.0, 0.87) if i % 2 else Footprint(9.0, 0.26) for i in range(n))
    poses = np.column_stack([rng.uniform(1, 14, n), rng.uniform(1, 14, n),
                             rng.uniform(-math.pi, math.pi, n)])  # fmt: skip
    ref = NumpyEngine(grid, FP, n, 1.0, False, footprints=fps, occlusion=occ)
    fast = NumbaEngine(grid, FP, n, 1.0, False, footprints=fps, occlusion=occ)
    ref.sample(poses)
    fast.sample(poses)
    for i in range(n):
        own = sample_footprint(grid, poses[i], fps[i], occ)  # agent i's own sector, occluded
        a, b = ref.samples[i], fast.sample_of(i)
        assert np.array_equal(a.flat, own.flat) and np.array_equal(b.flat, own.flat)
        np.testing.assert_allclose(b.s, own.s, rtol=1e-10, atol=0)
        np.testing.assert_allclose(b.grad, own.grad, rtol=1e-10, atol=1e-13)
        centres = grid.centres().reshape(-1, 2)[own.flat]
        for c in centres[:: max(1, len(centres) // 25)]:  # only visible cells are kept
            assert sees(occ, poses[i], c)


def test_a_cell_centred_on_an_obstacle_face_is_seen_from_the_front_only():
    """A rack face on a half-cell coordinate puts cell centres exactly on it (they are in D).
    Seen from the front they are visible (else no pose could ever cover them); from behind,
    through the rack, hidden. Both engines."""
    grid = Grid.rectangle(15.0, 15.0, 0.1)
    row, col = 50, 70
    face_y, cell_x = float(grid.ys[row]), float(grid.xs[col])  # the cell centre, to the bit
    rack = np.array([[5.0, face_y], [9.0, face_y], [9.0, face_y + 1.0], [5.0, face_y + 1.0]])
    occ = Occlusion(Occluders.build(None, [rack]), 0.2)
    front = np.array([cell_x, face_y - 3.0, math.pi / 2])
    behind = np.array([cell_x, face_y + 4.0, -math.pi / 2])
    assert sees(occ, front, [cell_x, face_y]) and not sees(occ, behind, [cell_x, face_y])
    flat = row * grid.nx + col
    for cls in engines():
        eng = cls(grid, FP, 2, 1.0, False, occlusion=occ)
        eng.sample(np.array([front, behind]))
        smp = [eng.samples[i] if hasattr(eng, "samples") else eng.sample_of(i) for i in (0, 1)]
        assert flat in set(smp[0].flat.tolist())  # the front camera deposits on the face cell
        assert flat not in set(smp[1].flat.tolist())  # the camera behind the rack does not


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a).view(np.int64)


@pytest.mark.parametrize("w", [0.0, 0.2])
def test_row_vectorised_occluded_sampling_is_bit_identical_to_cell_by_cell(w):
    """`_sample_one_occluded_rows` (issue 26: the sector terms in one branch-free pass per row,
    then the visibility of the members) == `_sample_one_occluded_cells` (each cell's exact
    test, then its visibility) on random sectors, grids, domains and occluders (circles,
    polygon edges and silhouettes), headings on the axes included: the same cells, the same
    bits; and `sample_one_occluded` takes the cell path beyond ALPHA_ROWS_MAX."""
    if NumbaEngine not in engines():  # pragma: no cover
        pytest.skip("numba not installed")
    from anisocov.kernels import coverage as cov_kernels
    from anisocov.kernels import occlusion as kernels

    rng = np.random.default_rng(26)
    nx, ny, cap = 160, 120, 8000
    dom = rng.random(nx * ny) > 0.05
    cells = hidden = 0
    for trial in range(300):
        cell = (0.1, 0.05, 0.25, 1.0)[trial % 4]
        side = np.array([nx, ny]) * cell
        circles = np.column_stack([rng.uniform(0, 1, (4, 2)) * side, rng.uniform(0.1, 2.0, 4)])[
            : int(rng.integers(0, 5))
        ]
        rings = [SQUARE + rng.uniform(0, 1, 2) * side - 1.0, L_RING + rng.uniform(-2, 8, 2)]
        oc = Occluders.build(circles, rings[: int(rng.integers(0, 3))])
        radius, alpha = rng.uniform(0.3, 6.0), rng.uniform(0.05, cov_kernels.ALPHA_ROWS_MAX)
        heading = rng.uniform(-7, 7) if trial % 5 else (0.0, np.pi / 2, np.pi, -alpha)[trial % 4]
        pose = np.array([rng.uniform(-1, side[0] + 1), rng.uniform(-1, side[1] + 1), heading])
        out = []
        for fn in (kernels._sample_one_occluded_rows, kernels._sample_one_occluded_cells):
            idx, s, g = np.zeros(cap, np.int32), np.zeros(cap), np.zeros((3, cap))
            k = fn(pose, radius, alpha, -0.3, 0.2, cell, nx, ny, dom, oc.circles, oc.segs,
                   oc.verts, oc.nbrs, w, idx, s, g)  # fmt: skip
            assert k >= 0
            out.append((k, idx[:k].copy(), _bits(s[:k]).copy(), _bits(g[:, :k]).copy()))
        (ka, ia, sa, ga), (kb, ib, sb, gb) = out
        assert ka == kb
        assert np.array_equal(ia, ib) and np.array_equal(sa, sb) and np.array_equal(ga, gb)
        idx, s, g = np.zeros(cap, np.int32), np.zeros(cap), np.zeros((3, cap))
        plain = cov_kernels._sample_one_cells(pose, radius, alpha, -0.3, 0.2, cell, nx, ny,
                                              dom, idx, s, g)  # fmt: skip
        cells += ka
        hidden += plain - ka  # the cells occlusion took away
    assert cells > 10_000 and hidden > 1_000  # the sectors met the grid and the occluders
    pose = np.array([7.0, 7.0, 0.4])  # a wide sector: the cell path
    oc = Occluders.build(np.array([[9.0, 7.5, 0.5]]), [])
    res = []
    for fn in (kernels.sample_one_occluded, kernels._sample_one_occluded_cells):
        idx, s, g = np.zeros(cap, np.int32), np.zeros(cap), np.zeros((3, cap))
        k = fn(pose, 4.0, 1.2, 0.0, 0.0, 0.1, nx, ny, dom, oc.circles, oc.segs, oc.verts,
               oc.nbrs, w, idx, s, g)  # fmt: skip
        res.append((k, _bits(s[:k]).copy(), _bits(g[:, :k]).copy()))
    assert res[0][0] == res[1][0] > 0
    assert np.array_equal(res[0][1], res[1][1]) and np.array_equal(res[0][2], res[1][2])
