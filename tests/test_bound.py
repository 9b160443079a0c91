"""The coverage-time lower bound (anisocov.study.bound, docs/bound.md).

Expected values come from elsewhere: scipy's dblquad of Eq. (3) in polar coordinates, the
footprint masses `coverage.sample_footprint` gives at independently drawn poses, hand
arithmetic, cell counts of the obstacle geometry, and the simulator's own runs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from anisocov import load_scenario
from anisocov.model.coverage import Grid, sample_footprint
from anisocov.model.sensing import Footprint
from anisocov.model.sensing_disc import DiscFootprint, sector_mass
from anisocov.sim.simulation import Simulation
from anisocov.study.bound import (
    CoverageBound,
    bound_curve,
    bound_for,
    deposit_profile,
    deposit_rate,
    footprint_mass,
)
from anisocov.study.bound_certificate import box_bounds, certify_sector_rate
from anisocov.world.setup import build_setup

PAPER_FP = Footprint(6.0, math.pi / 6)
WIDE_FP = Footprint(2.0, 1.2)
N_POSES = 1024  # fewer than the default, to keep the file fast; still a seeded Halton set


def _polar_mass(fp: Footprint, d_min: float = 0.0) -> float:
    """int S dp over the sector minus the disc d < d_min, dblquad of Eq. (3) in polar form."""
    r2, a = fp.radius**2, fp.half_angle

    def integrand(d: float, phi: float) -> float:
        c1, c2, c3 = r2 - d * d, a - phi, a + phi
        return d / (1.0 / c1 + 1.0 / c2 + 1.0 / c3) if min(c1, c2, c3) > 0 else 0.0

    val, _ = integrate.dblquad(integrand, -a, a, d_min, fp.radius, epsabs=1e-13, epsrel=1e-12)
    return float(val)


def _masses(grid: Grid, fp: Footprint, poses: np.ndarray) -> np.ndarray:
    """Discrete footprint masses sum S a_cell at (P, 3) poses, straight from sample_footprint."""
    return np.array([sample_footprint(grid, q, fp).s.sum() * grid.cell_area for q in poses])


def _random_poses(rng: np.random.Generator, n: int, lo: float, hi: float) -> np.ndarray:
    return np.column_stack([rng.uniform(lo, hi, (n, 2)), rng.uniform(-math.pi, math.pi, n)])


@pytest.mark.parametrize("fp", [PAPER_FP, WIDE_FP, Footprint(0.5, 0.1)])
def test_footprint_mass_matches_polar_dblquad(fp: Footprint) -> None:
    assert footprint_mass(fp) == pytest.approx(_polar_mass(fp), rel=1e-9)


def test_footprint_mass_of_other_sensors_and_refusal() -> None:
    class Stated:
        mass = 2.5

    assert footprint_mass(Stated()) == 2.5
    # the disc states pi M r^2 / 3; the isotropic module integrates the sector its own way
    disc = DiscFootprint(3.0, 0.2)
    assert footprint_mass(disc) == pytest.approx(math.pi * 0.2 * 9.0 / 3.0, rel=1e-15)
    assert footprint_mass(PAPER_FP) == pytest.approx(sector_mass(PAPER_FP), rel=1e-10)
    with pytest.raises(TypeError, match="finite positive `mass`"):
        footprint_mass(object())


def test_mean_discrete_mass_is_the_mass_outside_the_apex_disc() -> None:
    """Averaged over uniform sub-cell offsets, a lattice sum of f is exactly int f; the
    simulator's f is S without the apex disc d < h. So the mean of independently drawn poses'
    masses must match dblquad over h <= d < R within its Monte-Carlo error, and differ from the
    full int S (the apex disc holds 9e-4 m^2/s on the paper's sector, ~20 standard errors)."""
    grid = Grid.rectangle(15.0, 15.0, 0.1)
    rng = np.random.default_rng(7)
    m = _masses(grid, PAPER_FP, _random_poses(rng, 600, 7.0, 7.1))
    sem = m.std(ddof=1) / math.sqrt(m.size)
    expect = _polar_mass(PAPER_FP, d_min=grid.cell)
    assert abs(m.mean() - expect) < 5 * sem
    assert footprint_mass(PAPER_FP) - m.mean() > 5 * sem


@pytest.mark.parametrize(("fp", "cell"), [(PAPER_FP, 0.1), (WIDE_FP, 0.1), (PAPER_FP, 0.25)])
def test_deposit_rate_bounds_every_sampled_pose_and_is_near_the_mass(
    fp: Footprint, cell: float
) -> None:
    side = 2 * fp.radius + 4.0
    grid = Grid.rectangle(side, side, cell)
    rate = deposit_rate(grid, fp, N_POSES)
    rng = np.random.default_rng(11)
    # anywhere in the domain, walls included (clipped samples hold less), any heading
    m = _masses(grid, fp, _random_poses(rng, 400, 0.0, side))
    assert m.max() <= rate
    mass = footprint_mass(fp)
    assert 1.0 < rate / mass < 1.03  # a few per cent above the continuum: the margin, no more
    # the domain of the grid does not matter, only its cell: obstacles lower samples
    holes = Grid.rectangle(side, side, cell, [[side / 2, side / 2, 2.0]])
    assert deposit_rate(holes, fp, N_POSES) == rate


def test_box_bounds_hold_for_every_pose_in_the_box() -> None:
    """The interval bound of a pose box is >= the sampled mass at poses drawn inside it, and
    tends to the mass at the box centre as the box shrinks (it is the same sum)."""
    h = 0.1
    grid = Grid.rectangle(8.0, 8.0, h)
    centre = np.array([grid.xs[40], grid.ys[40]])  # a cell centre: the origin of the box frame
    n = math.ceil(WIDE_FP.radius / h) + 3
    ii, jj = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1))
    cx, cy = (ii * h).ravel(), (jj * h).ravel()
    rng = np.random.default_rng(3)
    for _ in range(20):
        lo = rng.uniform(0, h, 2)
        wid = rng.uniform(0, 0.03, 2)
        t0, tw = rng.uniform(-math.pi, math.pi), rng.uniform(0, 0.05)
        box = np.array([[lo[0], lo[0] + wid[0], lo[1], lo[1] + wid[1], t0, t0 + tw]])
        u = box_bounds(box, cx, cy, h, WIDE_FP)[0]
        o = rng.uniform(box[0, [0, 2, 4]], box[0, [1, 3, 5]], (30, 3))
        m = _masses(grid, WIDE_FP, np.column_stack([centre + o[:, :2], o[:, 2]]))
        assert m.max() <= u
    pt = np.array([[0.031, 0.031, 0.047, 0.047, 0.4, 0.4]])
    px = centre + np.array([0.031, 0.047])
    exact = _masses(grid, WIDE_FP, np.array([[px[0], px[1], 0.4]]))[0]
    assert box_bounds(pt, cx, cy, h, WIDE_FP)[0] == pytest.approx(exact, rel=1e-12)


def test_certify_sector_rate() -> None:
    """Branch and bound proves a target a few per cent above the sampled sup, and cannot prove
    one below a mass some pose attains."""
    grid = Grid.rectangle(6.0, 6.0, 0.25)
    rate = deposit_rate(grid, WIDE_FP, N_POSES, margin=0.05)
    cert = certify_sector_rate(0.25, WIDE_FP, rate)
    assert cert.proven and cert.bound <= rate
    attained = _masses(grid, WIDE_FP, np.array([[3.0, 3.0, 0.3]]))[0]
    assert not certify_sector_rate(0.25, WIDE_FP, 0.999 * attained, max_boxes=3000).proven


def test_deposit_rate_of_the_disc_sensor() -> None:
    """Generic over the sensor: the isotropic baseline's disc (same int S as the sector)."""
    disc = DiscFootprint.matching(PAPER_FP, "area")
    grid = Grid.rectangle(15.0, 15.0, 0.1)
    rate = deposit_rate(grid, disc, N_POSES)
    rng = np.random.default_rng(13)
    m = np.array(
        [sample_footprint(grid, q, disc).s.sum() * 0.01 for q in _random_poses(rng, 200, 3, 12)]
    )
    assert m.max() <= rate
    assert 1.0 < rate / disc.mass < 1.03


def test_deposit_rate_refuses_bad_arguments() -> None:
    grid = Grid.rectangle(4.0, 4.0, 0.1)
    with pytest.raises(ValueError, match="n_poses must be an integer >= 16"):
        deposit_rate(grid, WIDE_FP, 3)
    with pytest.raises(ValueError, match=r"margin must be in \[0, 1\)"):
        deposit_rate(grid, WIDE_FP, 64, margin=-0.1)


def test_deposit_profile_bounds_partial_sums() -> None:
    """P(m) >= the m largest cell deposits of any pose, <= m sup S a_cell, nondecreasing, and
    the whole rate once m exceeds the cells of a footprint."""
    grid = Grid.rectangle(8.0, 8.0, 0.1)
    prof = deposit_profile(grid, WIDE_FP, N_POSES)
    rate = deposit_rate(grid, WIDE_FP, N_POSES)
    rng = np.random.default_rng(5)
    for q in _random_poses(rng, 100, 3.0, 5.0):
        top = np.cumsum(np.sort(sample_footprint(grid, q, WIDE_FP).s)[::-1]) * grid.cell_area
        assert top.size <= prof.size
        assert np.all(top <= prof[: top.size])
    m = np.arange(1, prof.size + 1)
    assert np.all(prof <= m * WIDE_FP.max_sensing * grid.cell_area * (1 + 1e-12))
    assert np.all(np.diff(prof) >= 0)
    assert prof[-1] <= rate
    # the sector holds about alpha R^2 / cell^2 cells: 480 for R = 2, alpha = 1.2
    assert abs(prof.size - WIDE_FP.half_angle * WIDE_FP.radius**2 / 0.01) < 0.05 * prof.size


def test_t_lb_by_hand() -> None:
    # 10 cells of 0.04 m^2, C* = 2, 2 agents depositing at most 0.5 m^2/s each
    b = CoverageBound(c_star=2.0, area=0.4, n_agents=2, rate=0.5, n_cells=10)
    assert b.cell_area == pytest.approx(0.04)
    # f = 0.25 needs ceil(2.5) = 3 cells: 3 * 2 * 0.04 / (2 * 0.5) = 0.24 s
    assert b.t_lb(0.25) == pytest.approx(0.24)
    # f = 3/10 as the simulator computes it (a float) needs 3 cells, not 4
    assert b.t_lb(3 / 10) == pytest.approx(0.24)
    assert b.t_lb(0.0) == 0.0
    assert b.t_lb(1.0) == pytest.approx(10 * 2 * 0.04 / 1.0)
    np.testing.assert_allclose(b.t_lb(np.array([[0.05, 1.0]])), [[0.08, 0.8]])
    assert b.t_lb_mass(0.7) == b.t_lb(0.7)  # no profile: (B2) is (B1)
    # with a profile: one cell takes at most 0.1 m^2/s per agent, two 0.15, three the rate
    p = CoverageBound(2.0, 0.4, 2, 0.5, 10, profile=(0.1, 0.15))
    assert p.t_lb(0.1) == pytest.approx(1 * 2 * 0.04 / (2 * 0.1))  # 0.4 s
    assert p.t_lb(0.2) == pytest.approx(2 * 2 * 0.04 / (2 * 0.15))
    assert p.t_lb(0.3) == pytest.approx(0.24)
    assert p.t_lb_mass(0.1) == pytest.approx(0.08)
    np.testing.assert_allclose(bound_curve(p, [0.0, 0.1, 0.3]), [0.0, 0.4, 0.24])


def test_efficiency_and_refusals() -> None:
    b = CoverageBound(c_star=2.0, area=0.4, n_agents=2, rate=0.5, n_cells=10)
    assert b.efficiency(0.25, 0.48) == pytest.approx(0.5)
    assert b.efficiency(0.25, None) is None
    assert math.isnan(b.efficiency(0.25, math.nan))
    np.testing.assert_allclose(b.efficiency([0.25, 0.25], [0.24, None]), [1.0, np.nan])
    assert math.isnan(b.efficiency(0.0, 0.0))
    with pytest.raises(ValueError, match=r"f must be in \[0, 1\], got 1.5"):
        b.t_lb(1.5)
    with pytest.raises(ValueError, match=r"f must be in \[0, 1\], got nan"):
        b.t_lb([0.5, math.nan])
    with pytest.raises(ValueError, match="rate must be a finite number > 0"):
        CoverageBound(1.0, 1.0, 1, 0.0, 1)
    with pytest.raises(ValueError, match="n_cells must be an integer >= 1"):
        CoverageBound(1.0, 1.0, 1, 1.0, 0)


def test_bound_for_counts_cells_as_the_simulator() -> None:
    su = build_setup(load_scenario("paper"))
    b = bound_for(su, n_poses=N_POSES)
    assert (b.n_cells, b.n_agents, b.c_star) == (150 * 150, 4, 1.0)
    assert b.area == pytest.approx(225.0)
    assert b.rate == deposit_rate(su.grid, su.footprint, N_POSES)
    # obstacles: cells whose centre is outside every circle, counted here from the circles
    so = build_setup(load_scenario("obstacles"))
    xs = (np.arange(150) + 0.5) * 0.1
    gx, gy = np.meshgrid(xs, xs)
    free = np.ones_like(gx, dtype=bool)
    for cx, cy, rad in so.obstacles:
        free &= np.hypot(gx - cx, gy - cy) >= rad
    bo = bound_for(so, n_poses=N_POSES)
    assert bo.n_cells == int(free.sum()) < 22500
    assert bo.area == pytest.approx(free.sum() * 0.01)
    # the paper's bound to 99 %: 22275 cells x 0.01 m^2 / (4 x ~int S), int S = 3.1921
    assert b.t_lb(0.99) == pytest.approx(22275 * 0.01 / (4 * 3.1921), rel=0.02)


@pytest.mark.parametrize(
    ("scenario", "policy", "duration"),
    [
        ("paper", "paper", 40),
        ("crowded", "paper", 40),
        ("obstacles", "paper", 40),
        ("paper", "isotropic", 12),
        ("paper", "cvt", 20),
        ("paper", "random", 20),
    ],
)
def test_no_run_beats_the_bound(scenario: str, policy: str, duration: float) -> None:
    """At every recorded t the covered fraction f(t) satisfies t_lb(f(t)) <= t, and the total
    deposit sum_D Q a_cell at the end is at most N rate T (the deposit-rate bound itself).
    The isotropic policy deposits with its disc (setup.sensor), the others with the sector."""
    scn = load_scenario(scenario, [f"simulation.duration={duration}", f"policy.name={policy}"])
    ds = Simulation(scn).run().dataset
    su = build_setup(scn)
    b = bound_for(su, n_poses=N_POSES)
    assert b.rate == deposit_rate(su.grid, su.sensor, N_POSES)
    t = ds["time"].values
    f = ds["covered_fraction"].values
    assert f[-1] > 0.1  # the check has teeth: cells were covered
    assert np.all(b.t_lb(f) <= t)
    q = ds["final_coverage"].values
    dom = ds["in_domain"].values.astype(bool)
    deposit = float(q[dom].sum()) * b.cell_area
    assert 0.3 * b.n_agents * b.rate * t[-1] < deposit <= b.n_agents * b.rate * t[-1]
    assert np.all(b.efficiency(f[f > 0], t[f > 0]) <= 1.0)


def test_the_bound_command_prints_the_table_of_the_set_up(capsys: pytest.CaptureFixture) -> None:
    """`anisocov bound SCENARIO` (once `python -m anisocov.bound`): the Markdown table of the
    set-up's bound, T_lb(f) as `bound_for` gives it; bad input is one line, exit 2."""
    from anisocov.cli import main

    sets = ["--set", "agents.count=2", "--set", "domain.cell=0.25"]
    assert main(["bound", "paper", *sets, "--seed", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[:2] == ["| paper | value |", "|---|---|"] and len(lines) == 14
    b = bound_for(build_setup(load_scenario("paper", ["agents.count=2", "domain.cell=0.25"]), 1))
    assert lines[2] == "| N agents | 2 |"
    assert f"| T_lb(0.99) | {b.t_lb(0.99):.3f} s (B1: {b.t_lb_mass(0.99):.3f} s) |" in lines
    assert main(["bound", "paper", "--set", "agents.count=0"]) == 2
    assert capsys.readouterr().err.startswith("anisocov: error: ")
