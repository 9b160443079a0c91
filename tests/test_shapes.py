"""Polygonal domains, holes and polygon obstacles (docs/shapes.md).

Expected values come from shapely itself (area, contains, distance, intersects) or by hand
(areas of L-shapes); the guard's guarantees are checked directly on the true shapes, under
hypothesis, for the NumPy reference and its compiled twin."""

from __future__ import annotations

import json
import math
import pickle
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon

from anisocov.cli import main as cli_main
from anisocov.config.geojson import read_geojson
from anisocov.config.loading import load_scenario, scenario_from_dict
from anisocov.config.sections import ScenarioError
from anisocov.kernels import safety as guard_kernel
from anisocov.model.dynamics import unicycle_step
from anisocov.model.edges import first_crossing, inside_edges, polygon_gaps
from anisocov.model.safety import GuardDomain, guard_tree, guard_velocities
from anisocov.model.shapes import (
    ROLE_BOUNDARY,
    ROLE_HOLE,
    ROLE_OBSTACLE,
    ShapeError,
    Shapes,
    build_shapes,
)
from anisocov.model.supervisor import _valid_positions
from anisocov.sim.checkpoint import decode_checkpoint, encode_checkpoint
from anisocov.sim.perception import perceive
from anisocov.sim.simulation import Simulation, build_setup
from anisocov.view.drawing import dataset_rings

L_SHAPE = [[0, 0], [15, 0], [15, 7], [7, 7], [7, 15], [0, 15]]  # area 15*7 + 7*8 = 161 m^2
RACK = [[2, 2], [4, 2], [4, 3], [2, 3]]  # 2 m^2
HOLE = [[2, 9], [5, 9], [5, 12], [2, 12]]  # 9 m^2, inside the L's upper arm


def _scn(**sections):
    """A small paper scenario with the given sections' keys."""
    data = {"simulation": {"duration": 2.0}, "agents": {"start_separation": 3.5}}
    for k, v in sections.items():
        data.setdefault(k, {}).update(v)
    return scenario_from_dict(data)


# ------------------------------------------------------------------------------ raster


def test_l_shape_with_hole_and_rack_rasterises_to_its_hand_computed_area():
    scn = _scn(domain={"boundary": L_SHAPE, "holes": [HOLE]}, obstacles={"polygons": [RACK]})
    grid = build_setup(scn).grid
    # vertices on cell multiples: the raster is exact, 161 - 9 - 2 = 150 m^2
    assert grid.area == pytest.approx(150.0, abs=1e-9)


@pytest.mark.parametrize("cell", [0.1, 0.25, 0.5])
def test_raster_is_shapely_contains_at_every_cell_centre(cell):
    """A rotated, non-convex domain with a hole and a triangle: every cell's membership is
    shapely's answer for its centre (independent: Point-by-Point), and the area converges."""
    boundary = [[1, 0.5], [14, 2.3], [13.1, 14.2], [7.3, 8.1], [1.7, 13.9]]
    hole = [[4, 4], [6.2, 3.7], [5.1, 6.3]]
    tri = [[9, 4], [12, 5.5], [10, 7.7]]
    scn = _scn(
        domain={"cell": cell, "boundary": boundary, "holes": [hole]},
        obstacles={"polygons": [tri]},
        agents={"poses": [[3, 2, 0], [12, 4, 0], [12, 11, 0], [2.5, 11, 0]]},
    )
    grid = build_setup(scn).grid
    free = Polygon(boundary, [hole]).difference(Polygon(tri))
    xs, ys = grid.xs, grid.ys
    rng = np.random.default_rng(0)
    for _ in range(400):
        r, c = int(rng.integers(grid.ny)), int(rng.integers(grid.nx))
        expect = free.covers(Point(xs[c], ys[r])) and not Polygon(tri).contains(Point(xs[c], ys[r]))
        assert grid.in_domain[r, c] == expect
    # midpoint rule: the error is at most the boundary's length times a cell
    assert abs(grid.area - free.area) <= free.boundary.length * cell


def test_circles_and_rectangle_stay_as_today_without_polygons():
    """No polygon key: Setup has no shapes, and the grid is Grid.rectangle's."""
    from anisocov.model.coverage import Grid

    scn = load_scenario("obstacles")
    su = build_setup(scn)
    assert su.shapes is None and su.rings() == []
    ref = Grid.rectangle(15.0, 15.0, 0.1, su.obstacles)
    np.testing.assert_array_equal(su.grid.in_domain, ref.in_domain)


# ------------------------------------------------------------------ NumPy primitives


def test_edge_primitives_agree_with_shapely():
    boundary = [[0, 0], [10, 0], [10, 4], [4, 4], [4, 10], [0, 10]]
    shapes = build_shapes(12.0, 12.0, boundary, [[[1, 6], [3, 6], [3, 8], [1, 8]]], None, [RACK])
    assert shapes is not None
    dom = shapes.domain
    rng = np.random.default_rng(3)
    pts = rng.uniform(-1, 12, (500, 2))
    inside = inside_edges(pts, shapes.arrays.walls)
    np.testing.assert_array_equal(inside, [dom.contains(Point(p)) for p in pts])
    gaps = polygon_gaps(pts, shapes.arrays)[:, 0]
    rack = Polygon(RACK)
    expect = [
        -rack.exterior.distance(Point(p)) if rack.contains(Point(p)) else rack.distance(Point(p))
        for p in pts
    ]
    np.testing.assert_allclose(gaps, expect, atol=1e-12)
    p1 = pts + rng.normal(0, 2.0, pts.shape)
    t = first_crossing(pts, p1, shapes.arrays.walls)
    hits = [LineString([a, b]).intersects(dom.boundary) for a, b in zip(pts, p1, strict=True)]
    np.testing.assert_array_equal(t <= 1.0, hits)


def test_rings_interface():
    """Setup.rings(): closed rings (n, 2), first vertex not repeated; obstacles, then the
    domain's boundary and holes; the roles say which."""
    scn = _scn(domain={"boundary": L_SHAPE, "holes": [HOLE]}, obstacles={"polygons": [RACK]})
    su = build_setup(scn)
    rings = su.rings()
    assert len(rings) == 3
    assert su.shapes is not None
    assert su.shapes.ring_roles() == [ROLE_OBSTACLE, ROLE_BOUNDARY, ROLE_HOLE]
    for ring, ref in zip(rings, [RACK, L_SHAPE, HOLE], strict=True):
        assert ring.dtype == float and ring.shape == (len(ref), 2)
        assert not np.array_equal(ring[0], ring[-1])
        assert Polygon(ring).equals(Polygon(ref))


# --------------------------------------------------------------------- bad geometry

BAD = [
    (
        {"domain": {"boundary": [[0, 0], [10, 10], [10, 0], [0, 10]]}},
        "domain.boundary: not a simple polygon (Self-intersection",
    ),
    ({"obstacles": {"polygons": [[[1, 1], [2, 2]]]}}, "at least 3 distinct vertices"),
    (
        {"obstacles": {"polygons": [[[1, 1], [3, 3], [3, 1], [1, 3]]]}},
        "obstacles.polygons[0]: not a simple polygon",
    ),
    ({"domain": {"boundary": [[0, 0], [20, 0], [0, 10]]}}, "must lie inside the grid rectangle"),
    (
        {"domain": {"boundary": L_SHAPE, "holes": [[[10, 10], [12, 10], [12, 12]]]}},
        "domain.holes[0] must lie strictly inside the domain",
    ),
    (
        {
            "domain": {"boundary": L_SHAPE},
            "obstacles": {"polygons": [[[10, 10], [12, 10], [11, 12]]]},
        },
        "obstacles.polygons[0] lies entirely outside the domain",
    ),
    (
        {
            "domain": {"boundary": L_SHAPE},
            "obstacles": {"circles": [{"x": 12, "y": 12, "radius": 1}]},
        },
        "obstacles.circles[0] = (x 12.0, y 12.0, radius 1.0) lies entirely outside the domain",
    ),
    (
        {"domain": {"boundary": L_SHAPE}, "agents": {"count": 1, "poses": [[12, 12, 0]]}},
        "agents.poses[0] = (12.0, 12.0) is outside the domain polygon",
    ),
    (
        {
            "domain": {"boundary": L_SHAPE, "holes": [HOLE]},
            "agents": {"count": 1, "poses": [[3, 10, 0]]},
        },
        "agents.poses[0] = (3.0, 10.0) is in a hole of the domain polygon",
    ),
    (
        {"obstacles": {"polygons": [RACK]}, "agents": {"count": 1, "poses": [[3, 2.5, 0]]}},
        "agents.poses[0] = (3.0, 2.5) is inside polygon obstacle 0",
    ),
    (
        {
            "obstacles": {"polygons": [RACK], "clearance": 1.0},
            "agents": {"count": 1, "poses": [[3, 3.5, 0]]},
        },
        "is within obstacles.clearance = 1.0 of polygon obstacle 0",
    ),
]


@pytest.mark.parametrize(("data", "message"), BAD, ids=[m[:40] for _, m in BAD])
def test_bad_geometry_is_refused_with_one_message(data, message):
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(data)
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def _write_geojson(path: Path, obj) -> Path:
    path.write_text(json.dumps(obj))
    return path


@pytest.mark.parametrize(
    ("obj", "message"),
    [
        ({"type": "LineString", "coordinates": [[0, 0], [5, 5]]}, "geometry is a LineString"),
        ({"type": "Point", "coordinates": [1, 1]}, "geometry is a Point"),
        (
            {"type": "Feature", "properties": {"role": "road"}, "geometry": None},
            "properties.role = 'road'",
        ),
        ({"features": []}, "not a GeoJSON object"),
        (
            {
                "type": "FeatureCollection",
                "features": [
                    {
                        "type": "Feature",
                        "properties": {"role": "domain"},
                        "geometry": {
                            "type": "Polygon",
                            "coordinates": [[[0, 0], [5, 0], [5, 5], [0, 5]]],
                        },
                    },
                    {
                        "type": "Feature",
                        "properties": {"role": "domain"},
                        "geometry": {
                            "type": "Polygon",
                            "coordinates": [[[0, 0], [5, 0], [5, 5], [0, 5]]],
                        },
                    },
                ],
            },
            "a second 'domain' feature",
        ),
    ],
)
def test_bad_geojson_is_refused(tmp_path, obj, message):
    path = _write_geojson(tmp_path / "site.geojson", obj)
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict({"domain": {"geojson": str(path)}})
    assert message in str(err.value)


def test_unreadable_or_missing_geojson_is_refused(tmp_path):
    bad = tmp_path / "bad.geojson"
    bad.write_text("{ not json")
    with pytest.raises(ScenarioError, match="cannot be read as GeoJSON"):
        scenario_from_dict({"domain": {"geojson": str(bad)}})
    with pytest.raises(ScenarioError, match="file does not exist"):
        scenario_from_dict({"domain": {"geojson": str(tmp_path / "none.geojson")}})
    with pytest.raises(ScenarioError, match="use one of them"):
        scenario_from_dict({"domain": {"geojson": str(bad), "boundary": L_SHAPE}})


def test_cli_exits_2_on_a_self_intersecting_polygon(tmp_path, capsys):
    f = tmp_path / "bow.toml"
    f.write_text("[obstacles]\npolygons = [[[1, 1], [3, 3], [3, 1], [1, 3]]]\n")
    assert cli_main(["validate", str(f)]) == 2
    err = capsys.readouterr().err
    assert "obstacles.polygons[0]: not a simple polygon (Self-intersection" in err


# --------------------------------------------------------------------------- GeoJSON


def test_geojson_relative_to_the_scenario_file(tmp_path):
    """Domain (with an interior ring: a hole), buildings as Polygon and MultiPolygon, read
    relative to the scenario file's directory."""
    site = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {"role": "domain"},
                "geometry": {
                    "type": "Polygon",
                    "coordinates": [
                        [[0, 0], [20, 0], [20, 10], [0, 10]],
                        [[1, 1], [2, 1], [2, 2], [1, 2]],
                    ],
                },
            },
            {
                "type": "Feature",
                "properties": {"role": "building"},
                "geometry": {
                    "type": "MultiPolygon",
                    "coordinates": [
                        [[[5, 5], [7, 5], [7, 7], [5, 7]]],
                        [[[10, 5], [12, 5], [12, 6], [10, 6]]],
                    ],
                },
            },
            {
                "type": "Feature",
                "properties": {"role": "obstacle"},
                "geometry": {
                    "type": "Polygon",
                    "coordinates": [[[15, 2], [16, 2], [16, 3], [15, 3]]],
                },
            },
        ],
    }
    (tmp_path / "maps").mkdir()
    _write_geojson(tmp_path / "maps" / "site.geojson", site)
    f = tmp_path / "site.toml"
    f.write_text(
        '[domain]\nwidth = 20.0\nheight = 10.0\ngeojson = "maps/site.geojson"\n'
        "[agents]\nstart_separation = 3.5\n[simulation]\nduration = 1.0\n"
    )
    scn = load_scenario(f)
    su = build_setup(scn)
    assert su.shapes is not None and len(su.shapes.obstacles) == 3
    # 200 - 1 (hole) - 4 - 2 - 1 = 192 m^2
    assert su.grid.area == pytest.approx(192.0, abs=1e-9)
    # the resolved scenario runs again from its own TOML text
    again = scenario_from_dict(__import__("tomllib").loads(scn.to_toml()))
    assert again.domain.geojson == scn.domain.geojson


def test_builtin_campus_reads_its_geojson_from_the_package():
    dom, obstacles = read_geojson(load_scenario("campus").domain.geojson)
    assert dom is not None and len(dom.interiors) == 1 and len(obstacles) == 5


# -------------------------------------------------------------------------- the guard

WALLS = [[0, 0], [15, 0], [15, 6], [6, 6], [6, 15], [0, 15]]  # an L: the corner (6, 6) is reflex
G_HOLE = [[1.5, 9], [3.5, 9], [3.5, 11], [1.5, 11]]
G_POLYS = [[[9, 1.5], [12, 1.5], [12, 2.5], [9, 2.5]], [[2, 2], [4, 2], [3, 4]]]
CLEARANCE = 0.4
R_SAFE = 1.0
G_SHAPES = build_shapes(15.0, 15.0, WALLS, [G_HOLE], None, G_POLYS)
assert G_SHAPES is not None
G_ARR = G_SHAPES.arrays


def _domain(obs):
    return GuardDomain.of(15.0, 15.0, obs, CLEARANCE, G_ARR)


def _numpy(poses, u, w, h, obs):
    return guard_velocities(poses, u, w, h, R_SAFE, _domain(obs))


def _compiled(poses, u, w, h, obs):
    return guard_kernel.guard(poses, u, w, h, R_SAFE, _domain(obs).packed)


def _compiled_tree(poses, u, w, h, obs):
    return guard_tree(poses, u, w, h, R_SAFE, _domain(obs))


SHAPE_GUARDS = pytest.mark.parametrize(
    "guard", [_numpy, _compiled, _compiled_tree], ids=["numpy", "compiled", "compiled-tree"]
)
G_CIRCLE = np.array([[11.0, 4.5, 0.6]])


def _random_team(rng, n):
    pts: list[np.ndarray] = []
    for _ in range(20_000):
        if len(pts) == n:
            break
        p = rng.uniform(0.0, 15.0, 2)
        if not G_SHAPES.admits(p[None], 0.0, CLEARANCE)[0]:
            continue
        if np.hypot(p[0] - 11.0, p[1] - 4.5) - 0.6 <= CLEARANCE:
            continue
        if all(np.hypot(*(p - q)) > R_SAFE for q in pts):
            pts.append(p)
    xy = np.array(pts, dtype=float).reshape(-1, 2)
    return np.column_stack([xy, rng.uniform(-math.pi, math.pi, len(pts))])


def _true_state_ok(poses):
    """Every agent in the true domain (not in the hole, not past a wall), clear of every
    polygon and the circle by the clearance, pairs apart by r (shapely as the reference)."""
    free = G_SHAPES.domain
    for x, y, _ in poses:
        assert free.covers(Point(x, y)), (x, y)
        for p in G_POLYS:
            assert Polygon(p).distance(Point(x, y)) >= CLEARANCE - 1e-9
        assert math.hypot(x - 11.0, y - 4.5) - 0.6 >= CLEARANCE - 1e-9
    if len(poses) > 1:
        d = np.hypot(*(poses[:, None, :2] - poses[None, :, :2]).transpose(2, 0, 1))
        d[np.diag_indices(len(poses))] = np.inf
        assert d.min() >= R_SAFE - 1e-9


@SHAPE_GUARDS
@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 8),
    speed=st.floats(0.1, 60.0),
    h=st.floats(1e-3, 0.2),
)
def test_guard_property_with_polygons_and_a_non_convex_domain(guard, seed, n, speed, h):
    """Random feasible teams, arbitrary commands, ten steps: no agent ever enters the hole,
    crosses a wall (the segment between consecutive poses misses every wall and polygon) or
    comes within the clearance of a polygon."""
    rng = np.random.default_rng(seed)
    poses = _random_team(rng, n)
    for _ in range(10):
        u = rng.uniform(-speed, speed, len(poses))
        w = rng.uniform(-3, 3, len(poses))
        safe, _, new = guard(poses, u, w, h, G_CIRCLE)
        assert np.all(np.abs(safe) <= np.abs(u) + 1e-12)
        np.testing.assert_allclose(new, unicycle_step(poses, safe, w, h), atol=1e-12)
        for a, b in zip(poses, new, strict=True):
            seg = LineString([a[:2], b[:2]])
            if seg.length > 0:
                assert not seg.intersects(G_SHAPES.domain.boundary)
                assert not any(seg.intersects(Polygon(p)) for p in G_POLYS)
        poses = new
        _true_state_ok(poses)


def test_guard_stops_before_a_reflex_corner_and_a_rack():
    """Driving straight across the L's reflex corner, and into a rack: both are held."""
    poses = np.array([[7.0, 5.0, 3 * math.pi / 4], [10.5, 0.5, math.pi / 2]])
    u = np.array([30.0, 30.0])
    for guard in (_numpy, _compiled):
        safe, _, new = guard(poses, u, np.zeros(2), 0.1, np.zeros((0, 3)))
        assert np.all(safe < 30.0)
        _true_state_ok(new)
        assert not LineString([poses[0, :2], new[0, :2]]).intersects(G_SHAPES.domain.boundary)


def test_compiled_shape_guard_equals_reference():
    rng = np.random.default_rng(5)
    acted = 0
    for trial in range(200):
        poses = _random_team(rng, int(rng.integers(1, 8)))
        n = len(poses)
        u = rng.uniform(-40, 40, n) * (rng.random(n) < 0.9)
        w = rng.uniform(-3, 3, n) * (rng.random(n) < 0.8)
        obs = G_CIRCLE if trial % 2 else np.zeros((0, 3))
        ref = _numpy(poses, u, w, 0.05, obs)
        for fast in (_compiled, _compiled_tree):
            got = fast(poses, u, w, 0.05, obs)
            np.testing.assert_allclose(got[0], ref[0], rtol=1e-12, atol=1e-12)
            np.testing.assert_array_equal(got[1], ref[1])
            np.testing.assert_allclose(got[2], ref[2], rtol=1e-12, atol=1e-12)
        acted += int(np.any(ref[0] != u))
        dmin, gmin, out = guard_kernel.safety_state(poses[:, :2], _domain(obs).packed)
        from anisocov.sim.recorder import safety_state

        r_dmin, r_gmin, r_out = safety_state(poses[:, :2], _domain(obs), False)
        assert (dmin == pytest.approx(r_dmin, rel=1e-12)) or (dmin == r_dmin == math.inf)
        assert gmin == pytest.approx(r_gmin, rel=1e-12, abs=1e-12)
        assert not out and not r_out
    assert acted > 50


def test_safety_state_counts_a_point_in_the_hole_as_outside():
    from anisocov.sim.recorder import safety_state

    pos = np.array([[2.5, 10.0]])  # in the hole
    for compiled in (False, True):
        _, gap, out = safety_state(pos, _domain(np.zeros((0, 3))), compiled)
        assert out
        assert gap == pytest.approx(Polygon(G_POLYS[1]).distance(Point(2.5, 10.0)))


# ------------------------------------------------------- supervisor, perception, run


def test_waypoints_keep_the_wall_margin_and_the_polygon_clearance():
    scn = _scn(domain={"boundary": L_SHAPE, "holes": [HOLE]}, obstacles={"polygons": [RACK]})
    su = build_setup(scn)
    rules = su.rules
    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 15, (3000, 2))
    ok = _valid_positions(pts, su.grid, np.zeros((0, 2)), su.obstacles, rules)
    dom = Polygon(L_SHAPE, [HOLE])
    rack = Polygon(RACK)
    for p, good in zip(pts, ok, strict=True):
        expect = (
            dom.contains(Point(p))
            and dom.boundary.distance(Point(p)) > rules.wall_margin
            and rack.distance(Point(p)) > rules.clearance
        )
        assert good == expect


def test_a_polygon_is_perceived_by_its_nearest_surface_point():
    scn = _scn(
        obstacles={"polygons": [[[8, 6], [9, 6], [9, 9], [8, 9]]]},
        agents={"count": 1, "poses": [[5.0, 7.0, 0.0]]},
    )
    su = build_setup(scn)
    seen = perceive(su.initial_poses, np.zeros(1), su)
    nb = seen[0]
    np.testing.assert_allclose(nb.positions, [[8.0, 7.0]])
    assert nb.radius.tolist() == [0.0]
    assert nb.safety.tolist() == [su.loop.clearance]


def test_random_starts_and_obstacles_lie_in_the_true_domain():
    scn = _scn(
        domain={"boundary": L_SHAPE, "holes": [HOLE]},
        obstacles={"polygons": [RACK], "random_count": 2, "random_radius": 0.5, "clearance": 0.5},
        agents={"count": 4, "start_separation": 3.0},
    )
    dom = Polygon(L_SHAPE, [HOLE])
    for seed in range(5):
        su = build_setup(scn, seed)
        for x, y, rad in su.obstacles:
            assert dom.contains(Point(x, y).buffer(rad + 1.0))  # + 2 clearance from walls
            assert Polygon(RACK).distance(Point(x, y)) > rad + 1.0
        for x, y, _ in su.initial_poses:
            assert dom.contains(Point(x, y))
            assert dom.boundary.distance(Point(x, y)) > scn.agents.start_margin
            assert Polygon(RACK).distance(Point(x, y)) > 0.5 + scn.avoidance.safety_radius / 2


@pytest.mark.parametrize("kernel", ["numba", "numpy"])
def test_a_warehouse_run_never_leaves_the_hall_and_never_covers_a_rack(kernel, tmp_path):
    scn = load_scenario(
        "warehouse", ["simulation.duration=40", f"simulation.kernel={kernel}", "simulation.dt=0.1"]
    )
    sim = Simulation(scn)
    result = sim.run()
    s = result.summary
    assert s["steps_outside_domain"] == 0
    assert s["steps_inside_obstacle_clearance"] == 0
    assert s["steps_below_safety_radius"] == 0
    su = sim.setup
    assert su.shapes is not None
    ds = result.dataset
    xy = np.column_stack([ds["pos_x"].values.ravel(), ds["pos_y"].values.ravel()])
    assert np.all(shapely.intersects_xy(su.shapes.domain, xy[:, 0], xy[:, 1]))
    for p in su.shapes.obstacles:
        assert np.all(shapely.distance(p, shapely.points(xy)) >= scn.obstacles.clearance - 1e-9)
    # coverage never accumulates outside D (past the walls, inside a rack), on every cell
    q = ds["final_coverage"].values
    assert np.all(q[ds["in_domain"].values == 0] == 0.0)
    assert s["coverage_fraction"] > 0.05
    # the dataset holds the rings, and plotting reads them back
    result.save(tmp_path / "run")
    from anisocov.sim.result import load_result

    back = dataset_rings(load_result(tmp_path / "run" / "result.nc"))
    assert [role for _, role in back] == su.shapes.ring_roles()
    for (ring, _), ref in zip(back, su.rings(), strict=True):
        np.testing.assert_array_equal(ring, ref)


def test_a_checkpoint_of_a_polygon_run_resumes_identically():
    scn = load_scenario("warehouse", ["simulation.duration=6", "simulation.dt=0.1"])
    whole = Simulation(scn).run()
    sim = Simulation(scn)
    sim._start()
    for _ in range(30):
        sim.step()
    back = decode_checkpoint(encode_checkpoint(sim)).simulation
    assert isinstance(back.setup.shapes, Shapes)
    resumed = back.run()
    np.testing.assert_array_equal(
        resumed.dataset["final_coverage"].values, whole.dataset["final_coverage"].values
    )


def test_shapes_pickle_without_shapely_classes():
    shapes = G_SHAPES
    data = pickle.dumps(shapes)
    assert b"shapely" not in data
    back = pickle.loads(data)
    assert back.domain.equals(shapes.domain)
    np.testing.assert_array_equal(back.arrays.walls, shapes.arrays.walls)


def test_shapes_error_is_a_value_error():
    with pytest.raises(ShapeError):
        build_shapes(10.0, 10.0, [[0, 0], [1, 1]], [], None, [])
    assert issubclass(ShapeError, ValueError)


def test_geojson_of_buildings_only_keeps_the_rectangle(tmp_path):
    site = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {"role": "building"},
                "geometry": {"type": "Polygon", "coordinates": [[[5, 5], [7, 5], [7, 7], [5, 7]]]},
            }
        ],
    }
    path = _write_geojson(tmp_path / "b.geojson", site)
    su = build_setup(_scn(domain={"geojson": str(path)}))
    assert su.shapes is not None and not su.shapes.custom_domain
    assert su.shape_arrays.walls.shape == (0, 4)  # the rectangle's own tests apply
    assert su.grid.area == pytest.approx(225.0 - 4.0, abs=1e-9)


def test_holes_in_the_rectangle_make_its_sides_and_the_hole_walls():
    su = build_setup(_scn(domain={"holes": [[[5, 5], [8, 5], [8, 8], [5, 8]]]}))
    assert su.shapes is not None and su.shapes.custom_domain
    assert su.shape_arrays.walls.shape == (8, 4)  # 4 sides + 4 hole edges
    assert su.grid.area == pytest.approx(225.0 - 9.0, abs=1e-9)
    assert [r.shape for r in su.rings()] == [(4, 2), (4, 2)]
