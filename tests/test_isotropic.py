"""The isotropic baseline: the Hussein-Stipanovic disc sensor, its int S matching, its sampling,
its gradient law and the policy (src/anisocov/sensing_disc.py, policies/isotropic.py).

Expected values come from closed forms (int of the polynomial, T S of a stationary agent),
scipy quadrature of the formulas written out here, central finite differences, and a copy of
the sector sampling as it was before the disc was added."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate

from anisocov.config.loading import load_scenario, read_scenario_dict, scenario_from_dict
from anisocov.config.sections import ScenarioError
from anisocov.model.coverage import FootprintSample, Grid, h_prime, sample_footprint
from anisocov.model.sensing import Footprint, sector_terms, sensing_function
from anisocov.model.sensing_disc import (
    DiscFootprint,
    disc_sensing_function,
    disc_sensing_gradient,
    sector_mass,
)
from anisocov.policies import check_options, policy_class
from anisocov.policies.base import Observation, PolicyContext
from anisocov.policies.isotropic import IsotropicPolicy
from anisocov.sim.engine import NumpyEngine, make_engine, numba_available
from anisocov.sim.result import drop_write_attrs
from anisocov.world.setup import build_setup

PAPER_FP = Footprint(6.0, math.pi / 6)
KERNELS = ["numpy", "numba"] if numba_available() else ["numpy"]


def _poly(m: float, r: float, d2: float) -> float:
    """Hussein-Stipanovic's S written out: M / r^4 (r^2 - d^2)^2 inside, 0 outside."""
    return m / r**4 * (r * r - d2) ** 2 if d2 < r * r else 0.0


# ------------------------------------------------------------------------- the disc sensor


@pytest.mark.parametrize(("r", "m"), [(6.0, 0.0847), (2.5, 0.5), (1.0, 3.0)])
def test_disc_mass_is_pi_m_r2_over_3_by_dblquad(r: float, m: float) -> None:
    fp = DiscFootprint(r, m)
    quad, _ = integrate.dblquad(
        lambda y, x: _poly(m, r, x * x + y * y),
        -r, r, lambda x: -math.sqrt(max(0.0, r * r - x * x)),
        lambda x: math.sqrt(max(0.0, r * r - x * x)), epsabs=1e-12, epsrel=1e-11,
    )  # fmt: skip
    assert quad == pytest.approx(math.pi * m * r * r / 3.0, rel=1e-9)
    assert fp.mass == pytest.approx(quad, rel=1e-9)
    assert fp.max_sensing == m


def test_disc_grid_sum_converges_to_the_closed_form() -> None:
    """The midpoint sum of the sampled disc tends to pi M r^2 / 3 (O(cell^2): S is C^1)."""
    fp = DiscFootprint(2.0, 0.7)
    exact = math.pi * 0.7 * 4.0 / 3.0
    errs = []
    for cell in (0.2, 0.1, 0.05):
        g = Grid.rectangle(8.0, 8.0, cell)
        smp = sample_footprint(g, np.array([4.013, 3.971, 1.0]), fp)
        errs.append(abs(smp.s.sum() * g.cell_area - exact) / exact)
    assert errs[2] < 2e-3
    assert errs[2] < errs[0]


def test_disc_values_and_gradient_against_finite_differences() -> None:
    rng = np.random.default_rng(3)
    fp = DiscFootprint(3.0, 0.4)
    pose = np.array([1.0, -2.0, 0.7])
    pts = pose[:2] + rng.uniform(-3.2, 3.2, size=(200, 2))
    s = disc_sensing_function(pts, pose, fp)
    want = [_poly(0.4, 3.0, float(((p - pose[:2]) ** 2).sum())) for p in pts]
    np.testing.assert_allclose(s, want, rtol=1e-13, atol=1e-16)
    grad = disc_sensing_gradient(pts, pose, fp)
    eps = 1e-6
    for k in range(3):
        dq = np.zeros(3)
        dq[k] = eps
        fd = disc_sensing_function(pts, pose + dq, fp) - disc_sensing_function(pts, pose - dq, fp)
        np.testing.assert_allclose(grad[:, k], fd / (2 * eps), atol=1e-8)
    assert np.all(grad[:, 2] == 0.0)  # the heading does not enter a disc sensor


def test_disc_refuses_bad_parameters() -> None:
    with pytest.raises(ValueError, match="disc radius"):
        DiscFootprint(0.0, 1.0)
    with pytest.raises(ValueError, match="disc peak"):
        DiscFootprint(1.0, math.nan)
    with pytest.raises(ValueError, match="range, area, peak"):
        DiscFootprint.matching(PAPER_FP, "volume")  # type: ignore[arg-type]


# ------------------------------------------------------------- int S of the sector, matched


def _sector_polar(phi: float, d: float, big_r: float, a: float) -> float:
    """d * S of Eq. (3) in polar coordinates, written out: C1 C2 C3 / (C2 C3 + C1 C3 + C1 C2)."""
    c1, c2, c3 = big_r * big_r - d * d, a - phi, a + phi
    return d * c1 * c2 * c3 / (c2 * c3 + c1 * c3 + c1 * c2)


@pytest.mark.parametrize(("big_r", "a"), [(6.0, math.pi / 6), (2.0, 1.2), (10.0, 0.2)])
def test_sector_mass_matches_dblquad_of_eq3(big_r: float, a: float) -> None:
    quad, _ = integrate.dblquad(
        _sector_polar, 0.0, big_r, -a, a, args=(big_r, a), epsabs=1e-13, epsrel=1e-12
    )
    assert sector_mass(Footprint(big_r, a)) == pytest.approx(quad, rel=1e-9)


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")
def test_sector_mass_matches_cartesian_dblquad_of_sensing_function() -> None:
    """The same integral through anisocov.model.sensing.sensing_function, in Cartesian
    coordinates."""
    fp = PAPER_FP
    pose = np.zeros(3)

    def f(y: float, x: float) -> float:
        return float(sensing_function(np.array([[x, y]]), pose, fp)[0])

    ta = math.tan(fp.half_angle)
    xe = fp.radius * math.cos(fp.half_angle)
    inner, _ = integrate.dblquad(f, 0.0, xe, lambda x: -ta * x, lambda x: ta * x, epsabs=1e-8)
    cap, _ = integrate.dblquad(
        f, xe, fp.radius, lambda x: -math.sqrt(fp.radius**2 - x * x),
        lambda x: math.sqrt(fp.radius**2 - x * x), epsabs=1e-8,
    )  # fmt: skip
    assert sector_mass(fp) == pytest.approx(inner + cap, rel=1e-7)


@pytest.mark.parametrize("rule", ["range", "area", "peak"])
def test_matching_disc_has_the_sectors_mass(rule: str) -> None:
    quad, _ = integrate.dblquad(
        _sector_polar, 0.0, 6.0, -math.pi / 6, math.pi / 6, args=(6.0, math.pi / 6),
        epsabs=1e-13, epsrel=1e-12,
    )  # fmt: skip
    disc = DiscFootprint.matching(PAPER_FP, rule)  # type: ignore[arg-type]
    assert disc.mass == pytest.approx(quad, rel=1e-9)
    if rule == "range":
        assert disc.radius == 6.0
    elif rule == "area":  # pi r^2 = alpha R^2
        assert math.pi * disc.radius**2 == pytest.approx(math.pi / 6 * 36.0, rel=1e-12)
    else:  # the peak of the sector, R^2 alpha / (alpha + 2 R^2) at d -> 0, phi = 0
        a = math.pi / 6
        assert disc.peak == pytest.approx(36.0 * a / (a + 72.0), rel=1e-12)


# ------------------------------------------------------------------------ grid sampling


def _old_sector_window(grid: Grid, pose: np.ndarray, fp: Footprint) -> tuple[slice, slice]:
    """Grid.sector_window as it was before the disc was added (commit 70267c5)."""
    x, y, th = (float(v) for v in np.asarray(pose, dtype=float))
    a, rad = fp.half_angle, fp.radius
    angs = [th - a, th + a]
    for k in range(4):
        ext = k * math.pi / 2
        if abs(math.remainder(ext - th, 2 * math.pi)) < a:
            angs.append(ext)
    px = [x] + [x + rad * math.cos(t) for t in angs]
    py = [y] + [y + rad * math.sin(t) for t in angs]
    c0 = max(0, math.floor((min(px) - grid.x0) / grid.cell))
    c1 = min(grid.nx, math.floor((max(px) - grid.x0) / grid.cell) + 1)
    r0 = max(0, math.floor((min(py) - grid.y0) / grid.cell))
    r1 = min(grid.ny, math.floor((max(py) - grid.y0) / grid.cell) + 1)
    return slice(r0, max(r0, r1)), slice(c0, max(c0, c1))


def _old_sample(grid: Grid, pose: np.ndarray, fp: Footprint) -> FootprintSample:
    """coverage.sample_footprint as it was before the disc was added (commit 70267c5)."""
    q = np.asarray(pose, dtype=float)
    rs, cs = _old_sector_window(grid, q, fp)
    rows = np.arange(rs.start, rs.stop)
    cols = np.arange(cs.start, cs.stop)
    rr = np.repeat(rows, cols.size)
    cc = np.tile(cols, rows.size)
    dx = grid.x0 + (cc + 0.5) * grid.cell - q[0]
    dy = grid.y0 + (rr + 0.5) * grid.cell - q[1]
    inside, s, grad = sector_terms(dx, dy, float(q[2]), fp, apex=grid.cell)
    rr, cc = rr[inside], cc[inside]
    dom = grid.in_domain[rr, cc]
    if not np.all(dom):
        rr, cc, s, grad = rr[dom], cc[dom], s[dom], grad[dom]
    return FootprintSample(rr, cc, rr * grid.nx + cc, s, grad)


def test_sector_sampling_is_bit_identical_to_the_old_code_path() -> None:
    rng = np.random.default_rng(11)
    grid = Grid.rectangle(15.0, 12.0, 0.1, obstacles=[[7.0, 6.0, 1.5]])
    for _ in range(60):
        pose = np.array([rng.uniform(-2, 17), rng.uniform(-2, 14), rng.uniform(-4, 4)])
        fp = Footprint(rng.uniform(0.5, 7.0), rng.uniform(0.05, 1.5))
        new, old = sample_footprint(grid, pose, fp), _old_sample(grid, pose, fp)
        assert grid.sector_window(pose, fp) == _old_sector_window(grid, pose, fp)
        for a, b in zip(
            (new.rows, new.cols, new.flat, new.s, new.grad),
            (old.rows, old.cols, old.flat, old.s, old.grad),
            strict=True,
        ):
            assert a.dtype == b.dtype
            np.testing.assert_array_equal(a, b)


def test_disc_sample_holds_exactly_the_cells_of_d_inside_the_disc() -> None:
    grid = Grid.rectangle(10.0, 8.0, 0.1, obstacles=[[6.0, 4.0, 1.0]])
    fp = DiscFootprint(2.5, 0.5)
    pose = np.array([5.03, 3.47, 2.0])  # the disc crosses the obstacle
    smp = sample_footprint(grid, pose, fp)
    c = grid.centres()
    d2 = (c[..., 0] - pose[0]) ** 2 + (c[..., 1] - pose[1]) ** 2
    want = (d2 < 2.5**2) & grid.in_domain
    got = np.zeros_like(want)
    got[smp.rows, smp.cols] = True
    np.testing.assert_array_equal(got, want)
    np.testing.assert_allclose(smp.s, 0.5 / 2.5**4 * (2.5**2 - d2[smp.rows, smp.cols]) ** 2)
    edge = sample_footprint(grid, np.array([0.2, 7.9, 0.0]), fp)  # a corner clips the disc
    assert edge.rows.min() >= 0 and edge.cols.min() >= 0 and edge.s.size > 0


# ------------------------------------------------------------ engine: the deposit, closed form


@pytest.mark.parametrize("kernel", KERNELS)
def test_stationary_agent_deposits_t_times_s(kernel: str) -> None:
    """A stationary disc for time T deposits Q(p) = T M/r^4 (r^2 - d^2)^2 at the cell centres
    (Eq. (4) with the Hussein-Stipanovic sensor), through make_engine + sample + deposit, on
    both engines."""
    grid = Grid.rectangle(12.0, 10.0, 0.1, obstacles=[[9.0, 5.0, 1.0]])
    fp = DiscFootprint(3.0, 0.2)
    eng = make_engine(kernel, grid, fp, 1, 1.0, own=True)
    assert eng.name == kernel
    pose = np.array([[6.04, 4.93, 0.3]])
    eng.sample(pose)
    dt, steps = 0.05, 100
    for _ in range(steps):
        eng.deposit(dt)
    c = grid.centres()
    d2 = (c[..., 0] - 6.04) ** 2 + (c[..., 1] - 4.93) ** 2
    want = np.where((d2 < 9.0) & grid.in_domain, dt * steps * 0.2 / 81.0 * (9.0 - d2) ** 2, 0.0)
    q = eng.q_total.reshape(grid.ny, grid.nx)
    np.testing.assert_allclose(q, want, rtol=1e-12, atol=1e-15)
    assert eng.q_own is not None
    np.testing.assert_allclose(eng.q_own[0].reshape(grid.ny, grid.nx), want, rtol=1e-12)


def test_make_engine_compiles_the_disc_when_numba_is_installed() -> None:
    grid = Grid.rectangle(5.0, 5.0, 0.1)
    assert isinstance(
        make_engine("numpy", grid, DiscFootprint(1.0, 1.0), 2, 1.0, False), NumpyEngine
    )
    if numba_available():
        assert make_engine("auto", grid, DiscFootprint(1.0, 1.0), 2, 1.0, False).name == "numba"
        assert make_engine("auto", grid, PAPER_FP, 2, 1.0, own=False).name == "numba"


OCC_CIRCLES = np.array([[7.0, 7.0, 1.2], [3.0, 11.0, 0.8]])
OCC_RING = np.array([[10.0, 2.0], [12.5, 2.4], [12.0, 4.5], [10.4, 4.0]])


@pytest.mark.parametrize("w", [None, 0.0, 0.2])
@pytest.mark.parametrize("n", [3, 70])  # 70 >= PARALLEL_MIN_AGENTS: the parallel kernels
def test_compiled_disc_samples_equal_the_numpy_reference(w: float | None, n: int) -> None:
    """The numba disc sampler (`kernels.sensing_disc`, occluded: `kernels.occlusion`) against
    `coverage.sample_footprint` with the disc: the same cells in the same order, S bit for
    bit (the same operations), the gradient bit for bit unoccluded and to 1e-10 occluded (the
    smoothed kernel's products are ordered differently); the coverage rate too."""
    if not numba_available():  # pragma: no cover
        pytest.skip("numba not installed")
    from anisocov.model.occlusion import Occluders, Occlusion
    from anisocov.sim.engine import NumbaEngine

    rng = np.random.default_rng(3)
    grid = Grid.rectangle(15.0, 15.0, 0.1, OCC_CIRCLES)
    occ = None if w is None else Occlusion(Occluders.build(OCC_CIRCLES, [OCC_RING]), w)
    fp = DiscFootprint(2.45, 0.4)
    poses = np.column_stack([rng.uniform(-1, 16, n), rng.uniform(-1, 16, n),
                             rng.uniform(-4, 4, n)])  # fmt: skip
    ref = NumpyEngine(grid, fp, n, 1.0, False, occlusion=occ)
    fast = NumbaEngine(grid, fp, n, 1.0, False, occlusion=occ)
    ref.sample(poses)
    fast.sample(poses)
    for i in range(n):
        a, b = ref.samples[i], fast.sample_of(i)
        assert np.array_equal(a.flat, b.flat), poses[i]
        np.testing.assert_array_equal(b.s, a.s)
        if w is None or w == 0.0:
            np.testing.assert_array_equal(b.grad, a.grad)
        else:
            np.testing.assert_allclose(b.grad, a.grad, rtol=1e-10, atol=1e-13)
    q = 0.8 * rng.random(grid.ny * grid.nx)
    ref.q_total[:] = q
    fast.q_total[:] = q
    for pose in poses[:5]:
        assert fast.coverage_rate(pose) == ref.coverage_rate(pose)


def test_occluded_disc_deposits_nothing_behind_a_circle_and_s_where_seen() -> None:
    """Hard visibility for the disc (closed-form reasons): a cell straight behind a circle
    from the agent gets 0, one beside the shadow gets exactly M/r^4 (r^2 - d^2)^2, on both
    engines, with the law's default softness 0.2 m."""
    from anisocov.model.occlusion import Occluders, Occlusion

    circle = [6.05, 5.05, 0.5]
    grid = Grid.rectangle(12.0, 10.0, 0.1, obstacles=[circle])
    fp = DiscFootprint(3.0, 0.2)
    occ = Occlusion(Occluders.build([circle]), 0.2)
    for kernel in KERNELS:
        eng = make_engine(kernel, grid, fp, 1, 1.0, own=False, occlusion=occ)
        eng.sample(np.array([[4.05, 5.05, 1.0]]))
        eng.deposit(1.0)
        q = eng.q_total.reshape(grid.ny, grid.nx)
        for x in (6.85, 7.05):  # behind the circle on the agent's row, d < r
            assert q[50, int(x / 0.1)] == 0.0
        # above the shadow (half-angle asin(0.5 / 2) = 14.5 deg): bearing 25 deg, 2 m out
        col, row = int((4.05 + 2 * math.cos(0.436)) / 0.1), int((5.05 + 2 * math.sin(0.436)) / 0.1)
        d2 = ((col + 0.5) * 0.1 - 4.05) ** 2 + ((row + 0.5) * 0.1 - 5.05) ** 2
        assert q[row, col] == pytest.approx(0.2 / 81.0 * (9.0 - d2) ** 2, rel=1e-12)
        assert q[row, col] > 0.0
        # behind the shadow nothing, in it nothing: the deposit misses the hard shadow only
        c = grid.centres()
        d2all = (c[..., 0] - 4.05) ** 2 + (c[..., 1] - 5.05) ** 2
        lit = (q > 0).sum()
        assert lit < ((d2all < 9.0) & grid.in_domain).sum()


# --------------------------------------------------------------------- the policy's gradient


@dataclass
class _Memory:
    """A CoverageMemory over one fixed (ny, nx) level."""

    q: np.ndarray
    kind: str = "shared"

    def level(self, i: int) -> np.ndarray:
        return self.q

    def shared(self) -> np.ndarray:
        return self.q

    def error(self) -> float:
        return 0.0

    def coverage_rate(self, pose: np.ndarray) -> float:
        return 0.0


def _policy(overrides: list[str] | None = None) -> IsotropicPolicy:
    scn = load_scenario("paper", ["policy.name=isotropic", *(overrides or [])])
    su = build_setup(scn)
    ctx = PolicyContext(su, scn.simulation.dt, su.initial_poses.shape[0], np.random.default_rng(0))
    return IsotropicPolicy(ctx)


def _obs(poses: np.ndarray, q: np.ndarray, t: float = 1.0, step: int = 1) -> Observation:
    n = poses.shape[0]
    return Observation(t, step, poses, np.zeros((n, 3)), np.ones(n, dtype=bool), _Memory(q))


def _rate(grid: Grid, fp: DiscFootprint, q: np.ndarray, pose: np.ndarray) -> float:
    """int h'(C* - Q) S dp by coverage.sample_footprint (C* = 1)."""
    smp = sample_footprint(grid, pose, fp)
    return float(h_prime(1.0 - q.ravel()[smp.flat]) @ smp.s) * grid.cell_area


@pytest.mark.parametrize("rule", ["range", "area"])
def test_policy_gradient_matches_finite_differences_of_the_rate(rule: str) -> None:
    pol = _policy([f"policy.isotropic.radius_rule={rule}"])
    grid, fp = pol.grid, pol.disc
    rng = np.random.default_rng(5)
    c = grid.centres()
    q = 0.6 * (1 + np.sin(c[..., 0] * 0.9) * np.cos(c[..., 1] * 0.5)) + 0.05 * rng.random(
        (grid.ny, grid.nx)
    )
    for pose in ([7.31, 6.87, 0.4], [1.3, 13.9, -2.0], [10.2, 3.05, 3.0]):
        p = np.array(pose)
        rate, grad = pol.rate_and_gradient(q, p)
        assert rate == pytest.approx(_rate(grid, fp, q, p), rel=1e-11)
        eps = 1e-5
        fd = [
            (_rate(grid, fp, q, p + e) - _rate(grid, fp, q, p - e)) / (2 * eps)
            for e in (np.array([eps, 0, 0]), np.array([0, eps, 0]))
        ]
        np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-8)
        assert np.linalg.norm(grad) > 1e-3  # a non-trivial case


def test_policy_heads_to_the_uncovered_half_plane() -> None:
    """Covered for x < 7.5, uncovered beyond: v = k int h' dS/dp_i points along +x, so an
    agent facing +y turns right (omega < 0) and one facing +x drives forward."""
    pol = _policy(["policy.isotropic.radius_rule=area"])
    grid = pol.grid
    q = np.where(grid.centres()[..., 0] < 7.5, 1.0, 0.0)
    poses = np.array([[7.5, 7.5, math.pi / 2], [7.5, 4.0, 0.0], [7.5, 11.0, math.pi]])
    out = pol.nominal(_obs(poses, q))
    _, grad = pol.rate_and_gradient(q, poses[0])
    assert grad[0] > 0 and abs(grad[1]) < 1e-9 * grad[0]
    # Closed form of the gradient at a straight edge through the centre: int over the uncovered
    # half of -dS/dp_x = int S(0, y) dy = 16 M r / 15, times h'(C*) = 3
    disc = pol.disc
    assert grad[0] == pytest.approx(3 * 16 * disc.peak * disc.radius / 15, rel=0.05)
    assert out[0, 0] == pytest.approx(0.0, abs=1e-9) and out[0, 1] < 0  # turns towards +x
    assert out[1, 0] == pytest.approx(pol.gain * grad[0], rel=1e-9)
    assert out[1, 1] == pytest.approx(0.0, abs=1e-12)
    assert out[2, 0] < 0  # facing away: the projection drives it backwards, and it turns
    assert abs(out[2, 1]) == pytest.approx(pol.opt.k_omega * math.pi, rel=1e-9)


def test_unicycle_mapping_and_limits() -> None:
    pol = _policy(["policy.max_speed=0.3", "policy.max_turn_rate=0.5"])
    u, w = pol.unicycle(np.array([1.0, 1.0]), 0.0)
    assert u == 0.3 and w == 0.5  # 1.0 and k_omega pi/4 = 1.57, both saturated
    u, w = pol.unicycle(np.array([0.1, 0.0]), math.pi / 3)
    assert u == pytest.approx(0.05) and w == pytest.approx(-0.5)
    assert pol.unicycle(np.zeros(2), 1.0) == (0.0, 0.0)


def test_covered_disc_perturbs_towards_the_nearest_uncovered_cell() -> None:
    """All covered except a block far away: the rate is zero, so the agent pursues the nearest
    uncovered cell (the block's nearest corner cell) at the pursuit speed."""
    pol = _policy(["policy.isotropic.radius_rule=area", "policy.isotropic.pursuit_speed=0.8"])
    grid = pol.grid
    q = np.ones((grid.ny, grid.nx))
    q[120:130, 110:140] = 0.0  # y in [12, 13], x in [11, 14]
    pose = np.array([[3.0, 3.0, math.atan2(12.05 - 3.0, 11.05 - 3.0)]])
    out = pol.nominal(_obs(pose, q))
    assert 0 in pol.pursuit
    assert pol.pursuit[0].cell == (120, 110)
    np.testing.assert_allclose(pol.pursuit[0].point, [11.05, 12.05])
    assert out[0, 0] == pytest.approx(0.8, rel=1e-9) and out[0, 1] == pytest.approx(0.0, abs=1e-9)


def test_stalled_agent_leaves_its_disc() -> None:
    """Q = 0 and a symmetric disc: the gradient law gives ~0, the agent does not move, and at
    the stall check it pursues an uncovered cell outside its disc, among the nearer ones (no
    farther than the nearest such cell + r; brute force here)."""
    pol = _policy(["policy.isotropic.radius_rule=area"])
    grid, r = pol.grid, pol.disc.radius
    q = np.zeros((grid.ny, grid.nx))
    pose = np.array([[7.52, 7.47, 0.0]])
    pol.nominal(_obs(pose, q, t=0.0, step=0))
    assert not pol.pursuit
    pol.nominal(_obs(pose, q, t=5.0, step=pol.stall_every))
    d = np.hypot(grid.xs[None, :] - 7.52, grid.ys[:, None] - 7.47)
    nearest = d[d >= r].min()
    row, col = pol.pursuit[0].cell
    np.testing.assert_allclose(pol.pursuit[0].point, [grid.xs[col], grid.ys[row]])
    assert r <= d[row, col] <= nearest + r
    assert r <= nearest < r + grid.cell


def test_targets_near_obstacles_use_standpoints_and_agents_slide_round() -> None:
    """A cell next to an obstacle is aimed at from the point on the same ray at radius +
    clearance + 0.25 m; a velocity into the obstacle keeps only its tangential part."""
    pol = _policy(
        [
            "policy.isotropic.radius_rule=range",
            "obstacles.circles=[{x = 7.5, y = 7.5, radius = 1.0}]",
        ]
    )
    grid = pol.grid
    clearance = pol.ctx.setup.scenario.obstacles.clearance
    col, row = 86, 75  # centre (8.65, 7.55): 1.151 m from the obstacle's centre
    cx, cy = grid.xs[col], grid.ys[row]
    ko = 1.0 + clearance + 0.25
    k = row * grid.nx + col
    dist = math.hypot(cx - 7.5, cy - 7.5)
    want = (7.5 + (cx - 7.5) / dist * ko, 7.5 + (cy - 7.5) / dist * ko)
    assert (pol.stand_x[k], pol.stand_y[k]) == pytest.approx(want, abs=1e-12)
    assert pol.target_ok[row, col]
    p = np.array([7.5 + ko + 0.1, 7.5])  # east of the obstacle, inside the slide band
    v = pol.slide(p, np.array([-1.0, 1.0]))  # half into the obstacle
    np.testing.assert_allclose(v, [0.0, math.sqrt(2.0)], atol=1e-12)
    np.testing.assert_allclose(pol.slide(p, np.array([1.0, 1.0])), [1.0, 1.0])  # moving away
    far = np.array([1.0, 1.0])
    np.testing.assert_allclose(pol.slide(far, np.array([1.0, 1.0])), [1.0, 1.0])


# ------------------------------------------------------------------ scenario, setup, the loop


def test_bad_options_are_refused() -> None:
    with pytest.raises(ScenarioError, match=r"unknown option 'bad'.*allowed: radius_rule"):
        load_scenario("paper", ["policy.name=isotropic", "policy.isotropic.bad=1"])
    with pytest.raises(ScenarioError, match="radius_rule"):
        load_scenario("paper", ["policy.name=isotropic", "policy.isotropic.radius_rule=cube"])
    with pytest.raises(ScenarioError, match="k_omega"):
        load_scenario("paper", ["policy.name=isotropic", "policy.isotropic.k_omega=-1"])
    assert check_options("isotropic", {})["radius_rule"] == "area"


def test_setup_deposits_with_the_disc_and_perceives_with_the_sector() -> None:
    assert policy_class("isotropic") is IsotropicPolicy
    for rule in ("range", "area", "peak"):
        scn = load_scenario(
            "paper", ["policy.name=isotropic", f"policy.isotropic.radius_rule={rule}"]
        )
        su = build_setup(scn)
        assert isinstance(su.sensor, DiscFootprint) and isinstance(su.footprint, Footprint)
        assert su.sensor == DiscFootprint.matching(su.footprint, rule)  # type: ignore[arg-type]


def _one_frozen_agent(duration: float) -> dict:
    data = read_scenario_dict("paper")
    data.setdefault("agents", {}).update({"count": 1, "poses": [[7.53, 7.46, 0.5]]})
    data.setdefault("faults", {})["freeze"] = [{"agent": 0, "time": 0.0}]
    data.setdefault("simulation", {}).update({"duration": duration})
    data.setdefault("policy", {}).update(
        {"name": "isotropic", "isotropic": {"radius_rule": "area"}}
    )
    return data


def test_end_to_end_frozen_agent_matches_the_closed_form_footprint() -> None:
    """Through the loop: one agent that cannot move deposits T S(p) (Eq. (4)) with the disc."""
    from anisocov.sim.simulation import Simulation

    scn = scenario_from_dict(_one_frozen_agent(2.0))
    sim = Simulation(scn)
    sim.run()
    disc = DiscFootprint.matching(PAPER_FP, "area")
    grid = sim.setup.grid
    c = grid.centres()
    d2 = (c[..., 0] - 7.53) ** 2 + (c[..., 1] - 7.46) ** 2
    r2 = disc.radius**2
    want = np.where(d2 < r2, 2.0 * disc.peak / r2**2 * (r2 - d2) ** 2, 0.0)
    np.testing.assert_allclose(sim.engine.q_total.reshape(grid.ny, grid.nx), want, atol=1e-12)


def test_end_to_end_run_covers_the_paper_domain() -> None:
    """A 40 s run on `paper`: coverage progresses well beyond what a stationary team could
    deposit (4 discs of area alpha R^2 each cover at most 4 x 18.85 m^2 = 34 % of D), the
    team stays safe."""
    from anisocov.sim.simulation import Simulation

    scn = load_scenario("paper", ["policy.name=isotropic", "simulation.duration=40"])
    a = Simulation(scn).run().summary
    assert a["coverage_fraction"] > 0.5
    assert a["steps_below_safety_radius"] == 0 and a["steps_outside_domain"] == 0


def test_resumed_isotropic_run_equals_uninterrupted(tmp_path: Path) -> None:
    """The policy's state (pursuits, stall anchors, its generator) travels in the checkpoint:
    a run stopped at 12 s, with perturbations under way, and resumed equals the uninterrupted
    one, value for value."""
    import xarray as xr

    from anisocov.sim.checkpoint import load_checkpoint, save_checkpoint
    from anisocov.sim.simulation import Simulation

    scn = load_scenario(
        "obstacles",
        ["policy.name=isotropic", "domain.cell=0.25", "simulation.duration=18"],
    )
    full = Simulation(scn).run()

    class Stop(Exception):
        pass

    pursuing: list[int] = []

    def ck_then_crash(s: Simulation) -> None:
        save_checkpoint(s, tmp_path)
        pursuing.extend(s.policy.pursuit)  # type: ignore[attr-defined]
        raise Stop

    with pytest.raises(Stop):
        Simulation(scn).run(checkpoint=ck_then_crash, checkpoint_every=12.0)
    assert pursuing, "the checkpoint should catch a perturbation under way"
    resumed = load_checkpoint(tmp_path).run()
    xr.testing.assert_identical(drop_write_attrs(resumed.dataset), drop_write_attrs(full.dataset))
