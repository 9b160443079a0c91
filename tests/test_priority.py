"""Per-cell targets C*(p) (priority.py, issue 13): the maps, the errors and the law with a map,
the engines, the dataset and figure, bad input, and the bound (B3) generalised to priorities
and to teams of different footprints."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from anisocov import load_scenario
from anisocov.cli import main
from anisocov.config.sections import ScenarioError
from anisocov.model.avoidance import gain_bound
from anisocov.model.coverage import (
    Grid,
    covered_fraction,
    footprint_integrals,
    global_error,
    initial_error,
    rate_sum,
    sample_footprint,
)
from anisocov.model.sensing import Footprint
from anisocov.sim.engine import NumbaEngine, NumpyEngine
from anisocov.sim.simulation import Simulation
from anisocov.study.bound import CoverageBound, bound_for, deposit_profile, deposit_rate, team_bound
from anisocov.view.drawing import seconds
from anisocov.world.priority import preset_map, resample, target_map
from anisocov.world.setup import build_setup

FP = Footprint(6.0, math.pi / 6)
W = H = 15.0
CELL = 0.1


def _scn(*sets: str, name: str = "paper"):
    return load_scenario(name, list(sets))


def _presets(text: str) -> str:
    return f"priority.presets=[{text}]"


def _grid() -> Grid:
    return Grid.rectangle(W, H, CELL)


# -------------------------------------------------------------------- presets, closed forms


def test_zone_and_band_presets_give_exact_initial_error():
    # cell edges at multiples of 0.1: a zone [3, 7) x [2, 5) holds exactly 40 x 30 cells
    scn = _scn(
        _presets(
            '{kind="zone",x0=3.0,y0=2.0,x1=7.0,y1=5.0,level=2.0},'
            '{kind="band",axis="y",start=10.0,end=12.0,level=0.5}'
        )
    )
    grid = _grid()
    cmap = target_map(scn, grid)
    zone, band = 4.0 * 3.0, 15.0 * 2.0
    expect = 2.0**3 * zone + 0.5**3 * band + 1.0**3 * (W * H - zone - band)
    assert initial_error(grid, cmap) == pytest.approx(expect, rel=1e-12)
    assert cmap[25, 35] == 2.0 and cmap[110, 3] == 0.5 and cmap[0, 0] == 1.0


def test_gaussian_hot_spot_initial_error_closed_form():
    # C* = b + P g, g = exp(-r^2 / (2 s^2)): int C*^3 = b^3 A + 3 b^2 P (2 pi s^2)
    # + 3 b P^2 (pi s^2) + P^3 (2 pi s^2 / 3) when the spot lies well inside D (tails < 1e-30)
    b, peak, s = 0.5, 2.0, 1.0
    scn = _scn(
        _presets(f'{{kind="gaussian",x=7.5,y=7.5,sigma={s},peak={peak}}}'), f"priority.base={b}"
    )
    grid = _grid()
    e0 = initial_error(grid, target_map(scn, grid))
    ps2 = math.pi * s * s
    expect = b**3 * W * H + 3 * b * b * peak * 2 * ps2 + 3 * b * peak**2 * ps2
    expect += peak**3 * 2 * ps2 / 3
    assert e0 == pytest.approx(expect, rel=1e-9)  # midpoint rule: spectral for a Gaussian


def test_ramp_initial_error_closed_form():
    # C*(x) = b + r clip((x - s) / (e - s), 0, 1): int over [s, e] of (b + r t)^3 dx
    # = (e - s) ((b + r)^4 - b^4) / (4 r); midpoint rule O(cell^2) at the two kinks
    b, r, s, e = 1.0, 2.0, 3.0, 12.0
    scn = _scn(_presets(f'{{kind="ramp",axis="x",start={s},end={e},rise={r}}}'))
    grid = _grid()
    cmap = target_map(scn, grid)
    expect = H * (b**3 * s + (e - s) * ((b + r) ** 4 - b**4) / (4 * r) + (b + r) ** 3 * (W - e))
    assert initial_error(grid, cmap) == pytest.approx(expect, rel=1e-4)
    np.testing.assert_allclose(cmap[:, 0], 1.0)  # the ramp varies along x only
    np.testing.assert_allclose(cmap[7], cmap[140])


def test_presets_apply_in_order_setting_overwrites_adding():
    grid = _grid()
    scn = _scn(
        _presets(
            '{kind="gaussian",x=5.0,y=5.0,sigma=1.0,peak=1.0},'
            '{kind="zone",x=5.0,y=5.0,radius=2.0,level=0.0}'
        )
    )
    cmap = preset_map(scn.priority.presets, grid, 1.0)
    assert cmap[50, 50] == 0.0  # the zone set after the spot wins
    gx, gy = np.meshgrid(grid.xs, grid.ys)
    far = (gx - 5.0) ** 2 + (gy - 5.0) ** 2 >= 4.0
    expect = 1.0 + np.exp(-((gx - 5.0) ** 2 + (gy - 5.0) ** 2) / 2.0)
    np.testing.assert_allclose(cmap[far], expect[far], rtol=1e-15)


# ------------------------------------------------------------------------------ resampling


def _bilinear(x, y):
    return 1.0 + 0.2 * x + 0.1 * y + 0.01 * x * y


def test_resample_is_exact_on_bilinear_functions_and_clamps_at_the_edges():
    grid = _grid()
    my, mx = 6, 6  # cell-centred samples over the domain: x = (c + 1/2) W / mx
    xs = (np.arange(mx) + 0.5) * W / mx
    ys = (np.arange(my) + 0.5) * H / my
    arr = _bilinear(xs[None, :], ys[:, None])
    out = resample(arr, grid)
    cx = np.clip(grid.xs, xs[0], xs[-1])  # beyond the outermost samples: the edge value
    cy = np.clip(grid.ys, ys[0], ys[-1])
    np.testing.assert_allclose(out, _bilinear(cx[None, :], cy[:, None]), rtol=1e-13)
    same = np.random.default_rng(0).uniform(0, 3, (grid.ny, grid.nx))
    assert np.array_equal(resample(same, grid), same)  # the grid's shape: used as it is


def test_npy_png_and_netcdf_files(tmp_path: Path):
    import matplotlib.image as mpimg
    import xarray as xr

    grid = _grid()
    xs = (np.arange(30) + 0.5) * W / 30
    ys = (np.arange(30) + 0.5) * H / 30
    arr = _bilinear(xs[None, :], ys[:, None])
    np.save(tmp_path / "m.npy", arr)
    scn = _scn(f"priority.file='{tmp_path / 'm.npy'}'")
    np.testing.assert_allclose(target_map(scn, grid), resample(arr, grid), rtol=0)
    # NetCDF on (y, x) with coordinates in metres: placed by them (here the grid's centres)
    ref = np.random.default_rng(1).uniform(0.0, 2.0, (grid.ny, grid.nx))
    xr.Dataset({"c_star": (("y", "x"), ref)}, coords={"x": grid.xs, "y": grid.ys}).to_netcdf(
        tmp_path / "m.nc"
    )
    scn = _scn(f"priority.file='{tmp_path / 'm.nc'}'")
    np.testing.assert_allclose(target_map(scn, grid), ref, rtol=1e-12)
    # a (x, y) variable is transposed; a named variable is read
    xr.Dataset(
        {"other": (("x", "y"), ref.T), "w": (("x", "y"), ref.T)},
        coords={"x": grid.xs, "y": grid.ys},
    ).to_netcdf(tmp_path / "t.nc")
    scn = _scn(f"priority.file='{tmp_path / 't.nc'}'", "priority.variable=w")
    np.testing.assert_allclose(target_map(scn, grid), ref, rtol=1e-12)
    # PNG greyscale: row 0 of the picture is the top (y = H); g in [0, 1] -> low + g (high - low)
    img = np.zeros((grid.ny, grid.nx))
    img[:10, :] = 1.0  # the top 10 rows of the picture are white
    img[:, :5] = 0.5
    mpimg.imsave(tmp_path / "m.png", img, cmap="gray", vmin=0.0, vmax=1.0)
    scn = _scn(f"priority.file='{tmp_path / 'm.png'}'", "priority.low=0.2", "priority.high=3.0")
    cmap = target_map(scn, grid)
    assert cmap[-1, 50] == pytest.approx(3.0, abs=1e-6)  # y = H: white
    assert cmap[0, 50] == pytest.approx(0.2, abs=1e-6)  # y = 0: black
    assert cmap[70, 2] == pytest.approx(0.2 + 0.5 * 2.8, abs=2.8 / 255)


# ------------------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    ("sets", "fragments"),
    [
        ([_presets('{kind="gausian",x=1.0,y=1.0,sigma=1.0,peak=1.0}')], ["kind", "gaussian"]),
        ([_presets('{kind="gaussian",x=1.0,y=1.0,peak=1.0}')], ["missing sigma"]),
        ([_presets('{kind="gaussian",x=1.0,y=1.0,sigma=1.0,peak=-3.0}')], ["negative values"]),
        ([_presets('{kind="zone",x0=1.0,y0=1.0,x1=2.0,y1=2.0,level=-1.0}')], ["level"]),
        ([_presets('{kind="band",axis="x",start=5.0,end=2.0,level=1.0}')], ["start < end"]),
        ([_presets('{kind="zone",x0=0.0,y0=0.0,x1=15.0,y1=15.0,level=0.0}')], ["zero everywhere"]),
        (["priority.base=2.0"], ["priority.base", "presets"]),
        (["priority.file='nope.npy'"], ["priority.file", "does not exist"]),
        (["priority.file='map.tif'"], ["unknown kind of file"]),
        (["priority.high=2.0"], ["priority.high", "file"]),
    ],
)
def test_bad_priority_input_is_refused_with_one_message(sets, fragments):
    """Refused when the scenario is loaded, or, for what a map's values are (negative, zero
    everywhere), when its world is built (the map is rasterised there)."""
    with pytest.raises(ScenarioError) as err:
        build_setup(_scn(*sets))
    for f in fragments:
        assert f in str(err.value), str(err.value)


@pytest.mark.parametrize(
    ("content", "fragments"),
    [
        (np.ones(50), ["shape (50,)", "cannot be resampled"]),
        (np.ones((2, 3, 4)), ["cannot be resampled"]),
        (np.ones((30, 60)), ["aspect", "distort"]),
        (np.full((30, 30), np.nan), ["NaN"]),
        (-np.ones((30, 30)), ["negative values"]),
        (np.array([["a", "b"], ["c", "d"]]), ["numbers are needed"]),
        (b"not a numpy file", ["cannot be read"]),
    ],
)
def test_bad_map_files_are_refused_and_the_cli_exits_2(tmp_path, capsys, content, fragments):
    path = tmp_path / "bad.npy"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        np.save(path, content)
    with pytest.raises(ScenarioError) as err:
        build_setup(_scn(f"priority.file='{path}'"))  # the map is read with the world
    for f in fragments:
        assert f in str(err.value), str(err.value)
    rc = main(["validate", "paper", "--set", f"priority.file='{path}'"])
    cap = capsys.readouterr()
    assert rc == 2 and cap.out == ""
    assert len(cap.err.splitlines()) == 1 and fragments[0] in cap.err


def test_broken_png_is_refused(tmp_path):
    path = tmp_path / "bad.png"
    path.write_bytes(b"\x89PNG broken")
    with pytest.raises(ScenarioError, match="cannot be read"):
        build_setup(_scn(f"priority.file='{path}'"))


# --------------------------------------------------------- errors, integrals, FD with C*(p)


def _smooth_level(grid: Grid) -> np.ndarray:
    gx, gy = np.meshgrid(grid.xs, grid.ys)
    return 0.6 + 0.3 * np.sin(0.4 * gx + 0.2) * np.cos(0.3 * gy)


def _smooth_target(grid: Grid) -> np.ndarray:
    gx, gy = np.meshgrid(grid.xs, grid.ys)
    return 1.0 + 0.8 * np.exp(-((gx - 8.0) ** 2 + (gy - 9.0) ** 2) / 8.0)


def test_errors_with_a_map_against_direct_sums():
    grid = Grid.rectangle(W, H, CELL, obstacles=[[7.5, 7.5, 1.0]])
    q, c = _smooth_level(grid), _smooth_target(grid)
    dom = grid.in_domain
    assert global_error(q, grid, c) == pytest.approx(
        sum(max(0.0, a - b) ** 3 for a, b in zip(c[dom], q[dom], strict=True)) * CELL**2,
        rel=1e-12,
    )
    assert covered_fraction(q, grid, c) == np.count_nonzero(q[dom] >= c[dom]) / dom.sum()
    assert initial_error(grid, c) == pytest.approx(float((c[dom] ** 3).sum()) * CELL**2)
    # a uniform map is the constant
    assert global_error(q, grid, np.ones_like(q)) == global_error(q, grid, 1.0)


@pytest.mark.parametrize("pose", [(7.3, 6.1, 0.4), (4.12, 9.37, -2.2), (10.0, 3.3, 1.9)])
def test_integrals_are_the_gradient_of_the_rate_with_a_priority_map(pose):
    # rate(q) = sum_c h'(C*(c) - Q_c) S(q, c) a: a1 = d rate / ds along the heading, a2 =
    # d rate / d theta, and a0 = -d rate / d tau for the deposit Q += tau S (central FD)
    grid = _grid()
    q_grid, c_grid = _smooth_level(grid).ravel(), _smooth_target(grid).ravel()
    x, y, th = pose

    def rate(p, tau=0.0):
        smp = sample_footprint(grid, np.array(p), FP)
        base = sample_footprint(grid, np.array(pose), FP)
        q = q_grid.copy()
        q[base.flat] += tau * base.s
        return rate_sum(q[smp.flat], smp.s, c_grid[smp.flat]) * grid.cell_area

    smp = sample_footprint(grid, np.array(pose), FP)
    a0, a1, a2 = footprint_integrals(q_grid[smp.flat], smp, th, c_grid[smp.flat], grid.cell_area)
    e = 1e-6
    c, s = math.cos(th), math.sin(th)
    fd1 = (rate((x + e * c, y + e * s, th)) - rate((x - e * c, y - e * s, th))) / (2 * e)
    fd2 = (rate((x, y, th + e)) - rate((x, y, th - e))) / (2 * e)
    fd0 = -(rate(pose, e) - rate(pose, -e)) / (2 * e)
    assert fd1 == pytest.approx(a1, rel=1e-5, abs=1e-9)
    assert fd2 == pytest.approx(a2, rel=1e-5, abs=1e-9)
    assert fd0 == pytest.approx(a0, rel=1e-5)
    assert abs(a1) > 1e-3 and abs(a2) > 1e-3  # the map and the level are not flat here


# --------------------------------------------------------------------------------- engines


@pytest.mark.parametrize("own", [False, True])
def test_numpy_and_numba_engines_agree_with_a_map(own):
    rng = np.random.default_rng(3)
    grid = Grid.rectangle(W, H, CELL, obstacles=[[7.0, 7.0, 1.0]])
    cmap = _smooth_target(grid)
    cmap[:20, :20] = 0.0  # cells that need nothing: covered from the start
    n = 5
    ref = NumpyEngine(grid, FP, n, 1.0, own=own, c_star_map=cmap)
    fast = NumbaEngine(grid, FP, n, 1.0, own=own, c_star_map=cmap)
    dom = grid.in_domain
    for eng in (ref, fast):
        assert eng.error == pytest.approx(float((cmap[dom] ** 3).sum()) * CELL**2, rel=1e-12)
        assert eng.n_covered == np.count_nonzero(cmap[dom] == 0.0) > 0
    poses = np.column_stack([rng.uniform(2, 13, (n, 2)), rng.uniform(-3, 3, n)])
    for _ in range(30):
        for eng in (ref, fast):
            eng.sample(poses)
            eng.deposit(0.9)
        poses[:, :2] += rng.normal(0, 0.3, (n, 2))
        poses[:, 2] += rng.normal(0, 0.2, n)
    np.testing.assert_allclose(fast.q_total, ref.q_total, rtol=1e-10, atol=0)
    assert fast.error == pytest.approx(ref.error, rel=1e-10)
    assert fast.n_covered == ref.n_covered
    exact_e, exact_n = ref.exact()
    assert ref.error == pytest.approx(exact_e, rel=1e-9) and ref.n_covered == exact_n
    q = ref.q_total.reshape(grid.ny, grid.nx)
    assert exact_e == pytest.approx(global_error(q, grid, cmap), rel=1e-12)
    assert exact_n == np.count_nonzero(q[dom] >= cmap[dom])
    for eng in (ref, fast):
        eng.sample(poses)
    np.testing.assert_allclose(
        fast.integrals(poses[:, 2]), ref.integrals(poses[:, 2]), rtol=1e-10, atol=1e-13
    )
    pose = np.array([6.0, 9.0, 0.3])
    assert fast.coverage_rate(pose) == pytest.approx(ref.coverage_rate(pose), rel=1e-10)
    level = ref.q_total[sample_footprint(grid, pose, FP).flat]
    smp = sample_footprint(grid, pose, FP)
    expect = float(np.dot(3 * np.maximum(cmap.ravel()[smp.flat] - level, 0) ** 2, smp.s))
    assert ref.coverage_rate(pose) == pytest.approx(expect, rel=1e-12)


def test_compiled_parallel_kernels_and_resync_with_a_map():
    from anisocov.kernels import engine as kernels

    rng = np.random.default_rng(5)
    grid = _grid()
    cmap = _smooth_target(grid).ravel()
    n = 70  # >= PARALLEL_MIN_AGENTS: banded deposit, fused gather + integrals
    fast = NumbaEngine(grid, FP, n, 1.0, own=False, c_star_map=cmap)
    ref = NumpyEngine(grid, FP, n, 1.0, own=False, c_star_map=cmap)
    poses = np.column_stack([rng.uniform(1, 14, (n, 2)), rng.uniform(-3, 3, n)])
    for eng in (fast, ref):
        eng.sample(poses)
    a_fast, after_fast = fast.integrals_then_deposit(poses[:, 2], 0.7)
    a_ref, after_ref = ref.integrals_then_deposit(poses[:, 2], 0.7)
    np.testing.assert_allclose(a_fast, a_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(fast.q_total, ref.q_total, rtol=1e-10, atol=0)
    assert after_fast[0] == pytest.approx(after_ref[0], rel=1e-10)
    assert after_fast[1] == after_ref[1]
    total, covered = kernels.error_and_covered(fast.q_total, fast._dom, cmap, 4096)
    e_ref, n_ref = ref.exact()
    assert total * grid.cell_area == pytest.approx(e_ref, rel=1e-12) and covered == n_ref


# ------------------------------------------------------------------------- runs, datasets

HOT = _presets('{kind="gaussian",x=4.0,y=11.0,sigma=1.5,peak=2.0}')


def test_uniform_map_runs_exactly_like_no_map():
    # a map equal to C* everywhere takes the map path through every kernel and the supervisor
    # and must give the same run (the same values, the same order of operations per cell)
    base = ["simulation.duration=40", "supervisor.check_period=5"]
    plain = Simulation(_scn(*base)).run()
    zone = _presets('{kind="zone",x0=0.0,y0=0.0,x1=15.0,y1=15.0,level=1.0}')
    mapped_sim = Simulation(_scn(*base, zone))
    assert mapped_sim.engine.c_star_map is not None
    mapped = mapped_sim.run()
    for var in ("pos_x", "pos_y", "theta", "final_coverage", "covered_fraction"):
        assert np.array_equal(plain.dataset[var].values, mapped.dataset[var].values), var
    np.testing.assert_allclose(
        plain.dataset["normalized_error"].values, mapped.dataset["normalized_error"].values,
        rtol=1e-13,
    )  # fmt: skip


def test_run_with_a_map_records_it_and_draws_it(tmp_path):
    from anisocov.view.run_figures import save_figures

    scn = _scn(HOT, "simulation.duration=30")
    sim = Simulation(scn)
    res = sim.run()
    ds = res.dataset
    su = sim.setup
    assert ds["c_star"].dims == ("y", "x") and ds["c_star"].attrs["units"] == "1"
    np.testing.assert_array_equal(ds["c_star"].values, su.c_star_map)
    assert ds["normalized_error"].values[0] == 1.0
    q = ds["final_coverage"].values
    dom = su.grid.in_domain
    assert res.summary["coverage_fraction"] == pytest.approx(
        np.count_nonzero(q[dom] >= su.c_star_map[dom]) / dom.sum(), abs=1e-12
    )
    assert res.summary["normalized_error"] == pytest.approx(
        global_error(q, su.grid, su.c_star_map) / initial_error(su.grid, su.c_star_map),
        rel=1e-9,
    )
    # k_av of Theorem 2 with max C*(p); the run's gains use it
    k_av = scn.avoidance.k_av_margin * gain_bound(
        scn.coverage.k_u, float(su.c_star_map.max()), FP.radius, FP.half_angle
    )
    assert su.gains.k_av == pytest.approx(k_av, rel=1e-12) and ds.attrs["k_av"] == su.gains.k_av
    paths = save_figures(ds, tmp_path)
    assert paths[-1].name == "priority.png" and paths[-1].stat().st_size > 10_000
    assert "c_star" not in Simulation(_scn("simulation.duration=1")).run().dataset


def test_supervisor_cost_weighs_the_deficit_by_priority():
    from anisocov.model.supervisor import WaypointRules, select_waypoints, waypoint_cost

    grid = _grid()
    rules = WaypointRules(0.1, 1.0, 4.5, 3.5, 1.0, 3.0, 8, 0.5)
    pts = np.array([[3.0, 3.0], [12.0, 12.0]])
    q = np.zeros(2)
    cost = waypoint_cost(pts, np.array([7.5, 7.5]), q, np.array([1.0, 3.0]), rules)
    assert cost[1] == pytest.approx(0.1 * math.hypot(4.5, 4.5) + 1.0 / 9.0)
    assert cost[1] < cost[0]  # the same distance: the higher target is cheaper
    # one agent in the middle of an empty D: it goes to the high-priority corner
    cmap = np.ones((grid.ny, grid.nx))
    cmap[110:140, 110:140] = 3.0
    poses = np.array([[7.5, 7.5, 0.0]])
    chosen = select_waypoints(
        np.zeros((grid.ny, grid.nx)), grid, poses, [0], np.zeros((0, 3)), FP, cmap, rules,
        np.random.default_rng(0),
    )  # fmt: skip
    target = chosen[0][:2] + 3.0 * np.array([math.cos(chosen[0][2]), math.sin(chosen[0][2])])
    assert 11.0 <= target[0] <= 14.0 and 11.0 <= target[1] <= 14.0


# ------------------------------------------------------------------------------ the bound


def test_team_bound_reduces_to_the_constant_bound():
    grid = Grid.rectangle(W, H, CELL, obstacles=[[7.5, 7.5, 1.0]])
    n_cells = int(grid.in_domain.sum())
    rate = deposit_rate(grid, FP)
    prof = tuple(float(p) for p in deposit_profile(grid, FP))
    old = CoverageBound(1.3, n_cells * grid.cell_area, 4, rate, n_cells, prof)
    f = np.linspace(0.0, 1.0, 2001)
    for new in (
        team_bound(grid, np.full((grid.ny, grid.nx), 1.3), rates=[rate] * 4, profiles=[prof] * 4),
        team_bound(grid, 1.3, [FP] * 4),
    ):
        np.testing.assert_allclose(new.t_lb(f), old.t_lb(f), rtol=1e-12, atol=0)
        np.testing.assert_allclose(new.t_lb_mass(f), old.t_lb_mass(f), rtol=1e-12, atol=0)
    assert team_bound(grid, 1.3, [FP] * 4).t_lb(0.99) == old.t_lb(0.99)  # bit for bit
    su = build_setup(_scn())
    b = bound_for(su)
    assert b.targets == () and b.t_lb(0.9) == team_bound(su.grid, 1.0, [FP] * 4).t_lb(0.9)


def test_team_bound_formula_cheapest_cells_first():
    grid = Grid.rectangle(2.0, 1.0, 0.5)  # 8 cells of area 0.25
    cmap = np.array([[4.0, 1.0, 2.0, 0.0], [3.0, 1.0, 5.0, 2.0]])
    b = team_bound(grid, cmap, rates=[0.5, 1.5])
    # f = 3/8: the three cheapest targets 0 + 1 + 1 = 2; a = 0.25; sum of rates 2
    assert b.t_lb(3 / 8) == pytest.approx(2.0 * 0.25 / 2.0, rel=1e-15)
    assert b.t_lb(1 / 8) == 0.0  # the C* = 0 cell is covered at t = 0
    assert b.t_lb(1.0) == pytest.approx(18.0 * 0.25 / 2.0, rel=1e-15)
    # per-agent profiles: agent 0 puts at most 0.1 on any one cell per second
    b2 = team_bound(grid, cmap, rates=[0.5, 1.5], profiles=[(0.1,), (0.2, 0.3)])
    assert b2.t_lb(2 / 8) == pytest.approx(1.0 * 0.25 / (0.5 + 0.3), rel=1e-15)
    assert b2.t_lb(3 / 8) == pytest.approx(2.0 * 0.25 / 2.0, rel=1e-15)


def _first_times(times, frac, bound):
    """(t_k, T_lb(f(t_k))) at every recorded instant with f > 0."""
    ok = frac > 0
    return np.asarray(times)[ok], np.asarray(bound.t_lb(np.asarray(frac)[ok]))


def test_bound_is_never_beaten_by_runs_with_a_priority_map():
    for sets in (
        [HOT, "simulation.duration=60"],
        [
            _presets(
                '{kind="zone",x0=0.0,y0=0.0,x1=6.0,y1=15.0,level=0.3},'
                '{kind="gaussian",x=11.0,y=4.0,sigma=1.0,peak=3.0}'
            ),
            "simulation.duration=60",
            "agents.count=6",
            "agents.start_separation=4.0",
        ],
    ):
        sim = Simulation(_scn(*sets))
        ds = sim.run().dataset
        b = bound_for(sim.setup)
        assert b.targets and b.c_star == pytest.approx(float(sim.setup.c_star_map.max()))
        t = seconds(ds["time"])
        tk, lb = _first_times(t, ds["covered_fraction"].values, b)
        assert tk.size > 10
        assert np.all(tk >= lb), (tk[tk < lb], lb[tk < lb])
        assert (tk / np.maximum(lb, 1e-300)).min() < 50  # the bound is not vacuous


def test_bound_is_never_beaten_by_a_team_of_two_sector_sizes():
    # the simulator's deposit rule (trapezoid in time, sample_footprint in space) by hand for
    # a wide-short and a narrow-long camera, with C*(p) low on the left; two strategies: stare
    # at the cheapest cells (what comes closest to the bound at small f) and sweep
    grid = Grid.rectangle(12.0, 8.0, CELL)
    gx, gy = np.meshgrid(grid.xs, grid.ys)
    cmap = np.where(gx < 4.0, 0.4, 1.0) + 0.5 * np.exp(-((gx - 9) ** 2 + (gy - 4) ** 2) / 2.0)
    fps = [Footprint(3.0, 1.2), Footprint(6.0, 0.3)]
    rates = [deposit_rate(grid, fp) for fp in fps]
    profiles = [tuple(float(p) for p in deposit_profile(grid, fp)) for fp in fps]
    b = team_bound(grid, cmap, rates=rates, profiles=profiles)
    b_sampled = team_bound(grid, cmap, fps)
    assert b_sampled.agent_rates == b.agent_rates
    dom = grid.in_domain.ravel()
    c = cmap.ravel()[dom]
    dt = 0.05
    for strategy in ("stare", "sweep"):
        q = np.zeros(grid.ny * grid.nx)
        poses = np.array([[0.5, 4.0, 0.0], [0.2, 1.0, 0.4]])
        prev = [sample_footprint(grid, p, fp) for p, fp in zip(poses, fps, strict=True)]
        worst = np.inf
        for k in range(1, 1201):
            if strategy == "sweep":
                poses = poses + np.array([[0.02, 0.0, 0.01], [0.015, 0.01, -0.02]])
            cur = [sample_footprint(grid, p, fp) for p, fp in zip(poses, fps, strict=True)]
            for a_, b_ in zip(prev, cur, strict=True):
                q[a_.flat] += 0.5 * dt * a_.s
                q[b_.flat] += 0.5 * dt * b_.s
            prev = cur
            f = np.count_nonzero(q[dom] >= c) / c.size
            if f > 0:
                lb = b.t_lb(f)
                assert k * dt >= lb, (strategy, k * dt, f, lb)
                worst = min(worst, k * dt / lb)
        assert worst < 10, (strategy, worst)  # close enough that the test could fail
    # a constant-C* single-footprint bound would be wrong here (it ignores the cheap cells)
    naive = CoverageBound(1.0, b.area, 2, max(rates), b.n_cells)
    assert naive.t_lb(0.2) > b.t_lb(0.2)


def test_a_run_with_a_map_resumes_from_a_checkpoint_exactly(tmp_path):
    from anisocov.sim.checkpoint import load_checkpoint, save_checkpoint

    scn = _scn(HOT, "simulation.duration=12")
    full = Simulation(scn).run()

    class Stop(Exception):
        pass

    def ck_then_crash(s: Simulation) -> None:
        save_checkpoint(s, tmp_path)
        raise Stop

    with pytest.raises(Stop):
        Simulation(scn).run(checkpoint=ck_then_crash, checkpoint_every=5.0)
    resumed = load_checkpoint(tmp_path).run()
    for var in ("pos_x", "final_coverage", "covered_fraction", "normalized_error", "c_star"):
        assert np.array_equal(resumed.dataset[var].values, full.dataset[var].values), var
