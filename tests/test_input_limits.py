"""Every input that can allocate is sized before it is read, and only regular files are read
(issue 24, items 2, 7 and the input items of 9): the scenario file, priority maps (PNG, .npy,
NetCDF) sized by their headers against `limits.max_map_cells`, GeoJSON bounded by bytes,
vertices, features and depth, start sampling among many polygons in bounded time, holes that
touch the boundary, and the batched environment's sizes, seeds and actions.

Cases that would take the machine's memory on a regression run `anisocov validate` in a child
interpreter under an address-space limit (RLIMIT_AS) and a timeout; the bombs are tiny on disk
(a genuine 1-bit PNG of 30000 x 30000 pixels is 109 kB)."""

from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import sys
import time
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest

import anisocov
from anisocov.config.geojson import GEOJSON_MAX_DEPTH, scenario_shapes
from anisocov.config.loading import load_scenario, read_scenario_dict, scenario_from_dict
from anisocov.config.sections import MAX_SCENARIO_BYTES, LimitsConfig, ScenarioError
from anisocov.model.shapes import DEFAULT_LIMITS
from anisocov.world.setup import build_setup

SRC = Path(anisocov.__file__).resolve().parents[1]
CHILD_MEMORY = 1536 * 2**20
"""Address space of a child `anisocov validate` [bytes]: plenty for a refusal, far less than
any of the bombs below would take (3 GiB and more)."""

CHILD = """\
import resource, sys
limit = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
from anisocov.cli import main
sys.exit(main(sys.argv[2:]))
"""


def _cli(args: list[str], cwd: Path, timeout: float = 60.0) -> tuple[int, str, str, float]:
    """(exit status, stdout, stderr, seconds) of `anisocov ARGS` in a child interpreter that
    runs this checkout's code under CHILD_MEMORY bytes of address space; a hang is killed
    after `timeout` s (and fails the test)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")])
    env.update(MPLBACKEND="Agg", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(CHILD_MEMORY), *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return proc.returncode, proc.stdout, proc.stderr, time.monotonic() - t0


def _one_line_error(rc: int, out: str, err: str) -> str:
    """The error line of a refused `anisocov validate`: exit 2, nothing on stdout, one line."""
    assert rc == 2, (rc, out, err)
    assert out == ""
    assert "Traceback" not in err and "Warning" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("anisocov: error: "), err
    return lines[0]


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


# --------------------------------------------------------------------------- bomb files


def png_bomb(path: Path, width: int, height: int) -> Path:
    """A genuine 1-bit greyscale PNG of zeros, `width` x `height` pixels, written row by row
    through zlib (a few kB per 10^8 pixels)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data) & 0xFFFFFFFF
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    row = b"\x00" * (1 + (width + 7) // 8)  # filter byte + packed bits
    z = zlib.compressobj(9)
    idat = b"".join(z.compress(row) for _ in range(height)) + z.flush()
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 1, 0, 0, 0, 0))
        + chunk(b"IDAT", idat)
        + chunk(b"IEND", b"")
    )
    return path


def npy_header_only(path: Path, shape: tuple[int, ...]) -> Path:
    """A .npy file whose header declares `shape` float64 and which holds no data."""
    with path.open("wb") as f:
        np.lib.format.write_array_header_1_0(
            f, {"descr": "<f8", "fortran_order": False, "shape": shape}
        )
    return path


def _map_scenario(tmp_path: Path, map_file: str, *extra: str) -> Path:
    """A scenario in tmp_path with the map tmp_path / map_file (priority.file is taken from
    the current directory: the path is written absolute)."""
    path = json.dumps(str(tmp_path / map_file))
    lines = ["[simulation]", "duration = 2.0", "[priority]", f"file = {path}", *extra]
    return _write(tmp_path / "map.toml", "\n".join(lines) + "\n")


# ------------------------------------------------------------------- the scenario file


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
def test_a_device_as_scenario_is_not_a_regular_file(device: str) -> None:
    if not Path(device).exists():
        pytest.skip(f"no {device}")
    with pytest.raises(ScenarioError) as err:
        read_scenario_dict(device)
    msg = str(err.value)
    assert "is a character device, not a regular file" in msg and device in msg
    assert "does not exist" not in msg


def test_a_fifo_as_scenario_is_refused_at_once_by_the_cli(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    rc, out, err, took = _cli(["validate", str(fifo)], tmp_path, timeout=30)
    line = _one_line_error(rc, out, err)
    assert "scenario file" in line and "is a FIFO (named pipe), not a regular file" in line
    assert took < 30


def test_a_scenario_file_over_the_byte_limit_is_refused_unread(tmp_path: Path) -> None:
    big = tmp_path / "big.toml"
    with big.open("wb") as f:
        f.truncate(MAX_SCENARIO_BYTES + 1)  # sparse: nothing written
    with pytest.raises(ScenarioError) as err:
        read_scenario_dict(big)
    assert f"has {MAX_SCENARIO_BYTES + 1:,} bytes" in str(err.value)
    assert f"at most {MAX_SCENARIO_BYTES:,}" in str(err.value)


def test_a_scenario_nested_too_deeply_is_one_error(tmp_path: Path) -> None:
    deep = _write(tmp_path / "deep.toml", "a = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ScenarioError, match="nested too deeply"):
        read_scenario_dict(deep)


# ------------------------------------------------------------------------ priority maps


def test_a_png_bomb_is_refused_from_its_header_by_the_cli(tmp_path: Path) -> None:
    """A 109 kB 1-bit 30000 x 30000 PNG took `validate` to 15 GB: now its header is read
    and it is refused, in a child that could not have decoded it."""
    png_bomb(tmp_path / "bomb.png", 30_000, 30_000)
    assert (tmp_path / "bomb.png").stat().st_size < 200_000
    rc, out, err, _ = _cli(["validate", str(_map_scenario(tmp_path, "bomb.png"))], tmp_path)
    line = _one_line_error(rc, out, err)
    assert f"priority.file = '{tmp_path / 'bomb.png'}'" in line
    assert "30,000 x 30,000 pixel image" in line and f"{30_000**2:,} cells" in line
    assert "limits.max_map_cells = 25,000,000" in line and "raise limits.max_map_cells" in line


def test_map_cells_are_counted_against_the_scenario_limit(tmp_path: Path) -> None:
    """A modest 30 x 30 PNG: refused under limits.max_map_cells = 899, read at 900; the
    limit holds for .npy arrays alike."""
    from PIL import Image

    Image.fromarray(np.full((30, 30), 200, dtype=np.uint8)).save(tmp_path / "m.png")
    np.save(tmp_path / "m.npy", np.ones((30, 30)))
    for name in ("m.png", "m.npy"):
        path = _map_scenario(tmp_path, name, "[limits]", "max_map_cells = 899")
        with pytest.raises(ScenarioError) as err:
            build_setup(load_scenario(path))  # map contents are read with the world
        assert "(900 cells)" in str(err.value) and "limits.max_map_cells = 899" in str(err.value)
        build_setup(load_scenario(path, ["limits.max_map_cells=900"]))  # at the limit: read


def test_a_npy_map_is_sized_by_its_header(tmp_path: Path) -> None:
    npy_header_only(tmp_path / "huge.npy", (30_000, 30_000))  # 6.7 GB declared, 128 B
    rc, out, err, _ = _cli(["validate", str(_map_scenario(tmp_path, "huge.npy"))], tmp_path)
    line = _one_line_error(rc, out, err)
    assert "an array of shape (30000, 30000)" in line and "limits.max_map_cells" in line


def test_a_netcdf_map_is_sized_by_its_declared_shape(tmp_path: Path) -> None:
    netcdf4 = pytest.importorskip("netCDF4")
    with netcdf4.Dataset(tmp_path / "huge.nc", "w") as ds:  # 20000 x 20000, nothing written
        ds.createDimension("y", 20_000)
        ds.createDimension("x", 20_000)
        ds.createVariable("c_star", "f8", ("y", "x"), zlib=True, chunksizes=(1000, 1000))
    assert (tmp_path / "huge.nc").stat().st_size < 100_000
    rc, out, err, _ = _cli(["validate", str(_map_scenario(tmp_path, "huge.nc"))], tmp_path)
    line = _one_line_error(rc, out, err)
    assert "variable 'c_star' has shape (20000, 20000)" in line
    assert "limits.max_map_cells = 25,000,000" in line


@pytest.mark.parametrize("value", [1e300, 2e6])
def test_map_values_above_the_c_star_bound_are_refused(tmp_path: Path, value: float) -> None:
    """1e300 gave an OverflowError; every C*(p) is bounded as coverage.c_star is."""
    arr = np.ones((150, 150))
    arr[3, 4] = value
    np.save(tmp_path / "hot.npy", arr)
    with pytest.raises(ScenarioError) as err:
        build_setup(load_scenario(_map_scenario(tmp_path, "hot.npy")))
    msg = str(err.value)
    assert f"values up to {value:.6g}" in msg and "row 3, column 4" in msg
    le = next(m.le for m in LimitsConfig.model_fields["max_map_cells"].metadata if hasattr(m, "le"))
    assert le >= 25_000_000  # the map limit's own bound admits the default
    from anisocov.config.sections import CoverageConfig

    c_le = next(m.le for m in CoverageConfig.model_fields["c_star"].metadata if hasattr(m, "le"))
    assert f"at most {c_le:g}" in msg


def test_a_preset_peak_that_overflows_is_refused() -> None:
    with pytest.raises(ScenarioError, match=r"values up to 1e\+300"):
        build_setup(
            load_scenario(
                "paper", ['priority.presets=[{kind="zone",x=7,y=7,radius=2,level=1e300}]']
            )
        )


def test_a_fifo_map_is_refused_without_blocking(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "pipe.npy")
    with pytest.raises(ScenarioError, match=r"is a FIFO \(named pipe\), not a regular file"):
        build_setup(load_scenario(_map_scenario(tmp_path, "pipe.npy")))


# ------------------------------------------------------------------------------ GeoJSON


def _geojson_scenario(tmp_path: Path, geojson: str, *extra: str) -> Path:
    lines = ["[simulation]", "duration = 2.0", "[domain]", f'geojson = "{geojson}"', *extra]
    return _write(tmp_path / "site.toml", "\n".join(lines) + "\n")


def test_a_device_as_geojson_is_refused_unread_by_the_cli(tmp_path: Path) -> None:
    """/dev/zero was read until memory ran out."""
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    rc, out, err, _ = _cli(["validate", str(_geojson_scenario(tmp_path, "/dev/zero"))], tmp_path)
    line = _one_line_error(rc, out, err)
    assert "domain.geojson '/dev/zero'" in line and "is a character device" in line


def test_a_fifo_as_geojson_is_refused_at_once_by_the_cli(tmp_path: Path) -> None:
    """A FIFO hung `validate`."""
    os.mkfifo(tmp_path / "pipe.geojson")
    path = _geojson_scenario(tmp_path, "pipe.geojson")
    rc, out, err, took = _cli(["validate", str(path)], tmp_path, timeout=30)
    line = _one_line_error(rc, out, err)
    assert "is a FIFO (named pipe), not a regular file" in line
    assert took < 30


def test_geojson_limits_admit_campus_and_refuse_beyond_each(tmp_path: Path) -> None:
    campus = load_scenario("campus").domain.geojson
    size = Path(campus).stat().st_size
    data = json.loads(Path(campus).read_text())
    n_feat = len(data["features"])
    n_polys = sum(
        1 if f["geometry"]["type"] == "Polygon" else len(f["geometry"]["coordinates"])
        for f in data["features"]
    )
    n_vert = sum(
        len(ring)
        for f in data["features"]
        for poly in (
            [f["geometry"]["coordinates"]]
            if f["geometry"]["type"] == "Polygon"
            else f["geometry"]["coordinates"]
        )
        for ring in poly
    )
    # the defaults admit it many times over
    assert size * 1000 < DEFAULT_LIMITS.max_geojson_bytes
    assert (
        n_vert * 1000 < DEFAULT_LIMITS.max_vertices and n_feat * 100 < DEFAULT_LIMITS.max_features
    )
    base = ["domain.geojson=" + json.dumps(campus)]
    for key, at, shown in [
        ("max_geojson_bytes", size, "bytes"),
        ("max_features", n_polys, "polygons"),
        ("max_vertices", n_vert, "vertices"),
    ]:
        load_scenario("campus", [*base, f"limits.{key}={at}"])  # at the limit: accepted
        with pytest.raises(ScenarioError) as err:
            load_scenario("campus", [*base, f"limits.{key}={at - 1}"])
        msg = str(err.value)
        assert f"has {at:,} {shown}" in msg and f"limits.{key} = {at - 1:,}" in msg, msg
    with pytest.raises(ScenarioError, match=f"has {n_feat} features; allowed: at most limits"):
        load_scenario("campus", [*base, f"limits.max_features={n_feat - 1}"])


def test_inline_polygons_count_against_the_vertex_limit() -> None:
    rack = [[2, 2], [4, 2], [4, 3], [2, 3]]
    data = {"simulation": {"duration": 2.0}, "obstacles": {"polygons": [rack, rack]}}
    with pytest.raises(ScenarioError, match=r"have 8 vertices; allowed: at most limits"):
        scenario_from_dict({**data, "limits": {"max_vertices": 7}})


@pytest.mark.parametrize("levels", [100_000, GEOJSON_MAX_DEPTH + 1])
def test_deeply_nested_geojson_is_one_error(tmp_path: Path, levels: int) -> None:
    """100,000 levels gave a RecursionError traceback."""
    path = _write(tmp_path / "deep.geojson", "[" * levels + "]" * levels)
    with pytest.raises(ScenarioError) as err:
        load_scenario(_geojson_scenario(tmp_path, "deep.geojson"))
    assert f"nest deeper than {GEOJSON_MAX_DEPTH} levels" in str(err.value)
    assert path.exists()


def _circle_domain(path: Path, n: int) -> Path:
    t = 2 * np.pi * np.arange(n) / n
    ring = np.column_stack([7.5 + 7 * np.cos(t), 7.5 + 7 * np.sin(t)]).round(9).tolist()
    path.write_text(json.dumps({"type": "Polygon", "coordinates": [ring + ring[:1]]}))
    return path


def test_a_domain_over_the_vertex_limit_is_refused_quickly(tmp_path: Path) -> None:
    """A 1-million-vertex domain did not validate in 180 s; the default limit refuses one
    just over it before shapely is called."""
    _circle_domain(tmp_path / "fine.geojson", DEFAULT_LIMITS.max_vertices)  # + closing vertex
    t0 = time.monotonic()
    with pytest.raises(ScenarioError) as err:
        load_scenario(_geojson_scenario(tmp_path, "fine.geojson"))
    assert time.monotonic() - t0 < 20
    assert f"has {DEFAULT_LIMITS.max_vertices + 1:,} vertices" in str(err.value)


def _band_domain(path: Path, n: int) -> Path:
    """A 14 x 3 m band whose top edge is split into n - 3 collinear pieces (n vertices)."""
    top = [[round(14.5 - 14.0 * k / (n - 3), 9), 9.0] for k in range(n - 2)]
    ring = [[0.5, 6.0], [14.5, 6.0], *top, [0.5, 6.0]]
    path.write_text(json.dumps({"type": "Polygon", "coordinates": [ring]}))
    return path


def test_a_domain_just_under_the_vertex_limit_validates_in_bounded_time(tmp_path: Path) -> None:
    """A domain of max_vertices - 1 vertices sets up in seconds; and when the team does not
    fit in it (a 3 m band leaves a 1 m strip for starts 6 m apart: all 200,000 start draws
    are tried, most against the long boundary), `validate` still answers within a minute
    (each draw cost a distance to every edge: 67 s before, 4.6 s now)."""
    _circle_domain(tmp_path / "fine.geojson", DEFAULT_LIMITS.max_vertices - 1)
    t0 = time.monotonic()
    build_setup(load_scenario(_geojson_scenario(tmp_path, "fine.geojson")))
    assert time.monotonic() - t0 < 30
    _band_domain(tmp_path / "band.geojson", DEFAULT_LIMITS.max_vertices - 1)
    path = _geojson_scenario(tmp_path, "band.geojson")
    rc, out, err, took = _cli(["validate", str(path)], tmp_path, timeout=30)
    line = _one_line_error(rc, out, err)
    assert "cannot place agents.count = 4 agents" in line
    assert took < 30


def _tiny_obstacles(path: Path, count: int, seed: int = 1) -> Path:
    rng = np.random.default_rng(seed)
    feats = [
        {
            "type": "Feature",
            "properties": {"role": "obstacle"},
            "geometry": {
                "type": "Polygon",
                "coordinates": [[[x, y], [x + 0.02, y], [x + 0.02, y + 0.02], [x, y + 0.02]]],
            },
        }
        for x, y in rng.uniform(0.5, 14.5, (count, 2)).round(6).tolist()
    ]
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return path


def test_thousands_of_tiny_obstacles_validate_in_bounded_time(tmp_path: Path) -> None:
    """5,000 tiny obstacles did not validate in 120 s (start sampling tested every candidate
    against every polygon, one polygon at a time): now the 200,000 draws are refused in
    seconds (each obstacle's clearance leaves no room for the team)."""
    _tiny_obstacles(tmp_path / "dust.geojson", 5000)
    path = _geojson_scenario(tmp_path, "dust.geojson")
    rc, out, err, took = _cli(["validate", str(path)], tmp_path, timeout=90)
    line = _one_line_error(rc, out, err)
    assert "cannot place agents.count = 4 agents" in line
    assert took < 90


def test_indexed_admits_answers_as_admits_point_for_point(tmp_path: Path) -> None:
    """The R-tree test equals the edge-array reference everywhere, on random points and on
    points placed at the thresholds themselves (the nearest surface point pushed out by
    exactly the clearance)."""
    _tiny_obstacles(tmp_path / "dust.geojson", 300)
    cases = [
        scenario_shapes(load_scenario("campus")),
        scenario_shapes(load_scenario("warehouse")),
        scenario_shapes(load_scenario(_geojson_scenario(tmp_path, "dust.geojson"))),
    ]
    rng = np.random.default_rng(7)
    for shapes in cases:
        assert shapes is not None
        w, h = shapes.width, shapes.height
        pts = rng.uniform(-0.5, max(w, h) + 0.5, (4000, 2))
        for margin, clear in [(1.0, 2.5), (0.0, 0.3), (0.5, 1e-12)]:
            # points at distance exactly `clear` from an obstacle edge, and `margin` from walls
            from anisocov.model.edges import edge_distances

            on = []
            for edges, d in [(shapes.arrays.poly_edges, clear), (shapes.arrays.walls, margin)]:
                if edges.shape[0]:
                    k = rng.integers(0, edges.shape[0], 500)
                    e = edges[k]
                    t = rng.uniform(0.05, 0.95, 500)[:, None]
                    mid = e[:, :2] + t * (e[:, 2:] - e[:, :2])
                    nrm = np.column_stack([e[:, 3] - e[:, 1], e[:, 0] - e[:, 2]])
                    nrm /= np.hypot(nrm[:, 0], nrm[:, 1])[:, None]
                    sign = rng.choice([-1.0, 1.0], 500)[:, None]
                    on.append(mid + sign * d * nrm)
            probe = np.vstack([pts, *on])
            ref = shapes.admits(probe, margin, clear)
            assert np.array_equal(shapes.admits_indexed(probe, margin, clear), ref)
            assert 0 < ref.sum() < ref.size  # both answers occur
            assert edge_distances(probe[:2], shapes.arrays.poly_edges)[0].shape[0] == 2


def _starts_by_one_candidate(scn, obstacles, rng, shapes):
    """The start sampling of `setup.initial_poses` before it drew candidates in blocks (the
    reference: one candidate, one `admits` call at a time)."""
    a = scn.agents
    w, hgt, m = scn.domain.width, scn.domain.height, a.start_margin
    clear = scn.obstacles.clearance + scn.avoidance.safety_radius / 2
    pts: list[tuple[float, float]] = []
    for _ in range(200_000):
        x, y = rng.uniform(m, w - m), rng.uniform(m, hgt - m)
        if any(math.hypot(x - px, y - py) < a.start_separation for px, py in pts):
            continue
        if any(math.hypot(x - cx, y - cy) < r + clear for cx, cy, r in obstacles):
            continue
        if not shapes.admits(np.array([[x, y]]), m, clear)[0]:
            continue
        pts.append((x, y))
        if len(pts) == a.count:
            break
    th = rng.uniform(-math.pi, math.pi, a.count)
    return np.column_stack([np.array(pts), th])


@pytest.mark.parametrize(
    ("name", "sets"),
    [
        ("campus", []),
        ("campus", ["agents.count=7", "agents.start_separation=2.5"]),
        ("warehouse", []),
        ("warehouse", ["obstacles.random_count=2"]),
    ],
)
def test_block_start_sampling_equals_the_one_candidate_loop(name: str, sets: list[str]) -> None:
    """Same starts bit for bit, and the generator left in the same state (the headings and
    everything drawn after them are unchanged)."""
    from anisocov.model.geometry import wrap_angle
    from anisocov.world.setup import initial_poses, place_obstacles

    scn = load_scenario(name, sets)
    shapes = scenario_shapes(scn)
    for seed in range(5):
        rng_a, rng_b = np.random.default_rng(seed), np.random.default_rng(seed)
        obs_a, obs_b = place_obstacles(scn, rng_a, shapes), place_obstacles(scn, rng_b, shapes)
        assert np.array_equal(obs_a, obs_b)
        new = initial_poses(scn, obs_a, rng_a, shapes)
        ref = _starts_by_one_candidate(scn, obs_b, rng_b, shapes)
        ref[:, 2] = wrap_angle(ref[:, 2])
        assert np.array_equal(new, ref)
        assert rng_a.bit_generator.state == rng_b.bit_generator.state


def test_rasterise_by_bounding_boxes_equals_every_cell_tested(tmp_path: Path) -> None:
    import shapely

    _tiny_obstacles(tmp_path / "dust.geojson", 300)
    for shapes in (
        scenario_shapes(load_scenario("campus")),
        scenario_shapes(load_scenario(_geojson_scenario(tmp_path, "dust.geojson"))),
    ):
        assert shapes is not None
        xs = (np.arange(150) + 0.5) * shapes.width / 150
        ys = (np.arange(150) + 0.5) * shapes.height / 150
        gx, gy = np.meshgrid(xs, ys)
        ref = np.ones(gx.shape, dtype=bool)
        if shapes.custom_domain:
            ref &= shapely.intersects_xy(shapes.domain, gx, gy)
        for p in shapes.obstacles:
            ref &= ~shapely.contains_xy(p, gx, gy)
        assert np.array_equal(shapes.rasterise(xs, ys), ref)
        assert 0 < ref.sum() < ref.size


def test_the_shapes_defaults_are_the_schema_defaults() -> None:
    """shapes.DEFAULT_LIMITS (for callers without a scenario) are `[limits]`' defaults."""
    for key in ("max_geojson_bytes", "max_vertices", "max_features"):
        assert getattr(DEFAULT_LIMITS, key) == LimitsConfig.model_fields[key].default


@pytest.mark.parametrize(
    "key", ["max_map_cells", "max_geojson_bytes", "max_vertices", "max_features"]
)
def test_the_new_limits_are_documented_with_their_defaults(key: str) -> None:
    from importlib import resources

    default = LimitsConfig.model_fields[key].default
    guide = (SRC.parent / "docs" / "guide.md").read_text(encoding="utf-8")
    assert f"`{key}` (default {default:,}:" in guide
    toml = (resources.files("anisocov") / "scenarios" / "paper.toml").read_text()
    assert any(ln.startswith(f"{key} = {default} ") for ln in toml.splitlines())


# ----------------------------------------------------------------- holes and warnings

SQUARE = [[0, 0], [15, 0], [15, 15], [0, 15]]


@pytest.mark.parametrize(
    "hole",
    [
        [[0, 5], [3, 5], [3, 8], [0, 8]],  # an edge on the boundary
        [[0, 5], [3, 4], [3, 6]],  # a vertex on it
    ],
)
def test_a_hole_touching_the_boundary_is_refused(hole: list[list[float]]) -> None:
    """docs/shapes.md says so; `contains` admitted it."""
    data = {"simulation": {"duration": 2.0}, "domain": {"boundary": SQUARE, "holes": [hole]}}
    with pytest.raises(ScenarioError, match=r"domain.holes\[0\] must lie strictly inside"):
        scenario_from_dict(data)
    inside = [[c[0] + 0.5, c[1]] for c in hole]  # moved off the boundary: accepted
    scenario_from_dict({**data, "domain": {"boundary": SQUARE, "holes": [inside]}})


@pytest.mark.parametrize(
    "data",
    [
        {"obstacles": {"polygons": [[[1, 1], [1e308, 1], [1e308, 1e308], [1, 1e308]]]}},
        {"domain": {"geojson": "HOLE"}},
    ],
    ids=["inline", "geojson-hole"],
)
def test_huge_coordinates_are_one_error_without_warnings(tmp_path: Path, data: dict) -> None:
    """Shapely's and NumPy's overflow warnings were printed before the error (or before a
    failed placement)."""
    if data.get("domain", {}).get("geojson") == "HOLE":
        ring = [[0, 0], [15, 0], [15, 15], [0, 15], [0, 0]]
        hole = [[1e308, 1], [2, 1], [2, 2], [1, 1e308], [1e308, 1]]
        path = tmp_path / "h.geojson"
        path.write_text(json.dumps({"type": "Polygon", "coordinates": [ring, hole]}))
        data = {"domain": {"geojson": str(path)}}
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        with pytest.raises(ScenarioError, match=r"finite numbers of at most 1e\+09 m"):
            scn = scenario_from_dict({"simulation": {"duration": 2.0}, **data})
            build_setup(scn)
    assert not seen, [str(w.message) for w in seen]


# ------------------------------------------------------------------- batched environment


def _batched():
    pytest.importorskip("gymnasium")
    from anisocov.env.batched import BatchedCoverageEnv

    return BatchedCoverageEnv


ENV = ["domain.cell=0.25", "simulation.duration=1.0"]

CHILD_ENV = """\
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (4 * 2**30, 4 * 2**30))
from anisocov.env.batched import BatchedCoverageEnv
try:
    BatchedCoverageEnv("paper", overrides=["domain.cell=0.25"], **eval(sys.argv[1]))
except ValueError as err:
    print(err)
    sys.exit(3)
"""


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"num_envs": 10**6}, "num_envs = 1,000,000"),
        ({"num_envs": 1, "window_half": 10**6}, "window_half = 1,000,000"),
        ({"num_envs": 1, "max_neighbours": 10**8}, "max_neighbours = 100,000,000"),
    ],
)
def test_batched_env_sizes_are_estimated_before_allocating(kwargs: dict, named: str) -> None:
    """A raw MemoryError before; now one ValueError naming the argument, the estimate and the
    allowed size (in a child under 4 GiB of address space, so a regression cannot take the
    machine)."""
    _batched()
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")])
    proc = subprocess.run(
        [sys.executable, "-c", CHILD_ENV, repr(kwargs)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 3, (proc.stdout, proc.stderr)
    msg = proc.stdout.strip()
    assert msg.startswith(named) and "would need about" in msg and "GiB" in msg
    assert "allowed: memory_limit = 8 GiB" in msg


def test_batched_env_estimate_tracks_what_it_allocates() -> None:
    """The estimate is within a factor of two of what construction, a reset and a step
    allocate (numpy reports its buffers to tracemalloc), and its limit is a real bound."""
    import tracemalloc

    cls = _batched()
    from anisocov.env.batched import memory_estimate

    warm = cls("paper", 1, overrides=ENV)  # compiled and cached beforehand: reset and step
    warm.reset(seed=0)
    warm.step(np.zeros((1, 4, 2)))
    tracemalloc.start()
    try:
        env = cls("paper", 32, overrides=ENV, window_half=20)
        env.reset(seed=0)
        env.step(np.zeros((32, 4, 2)))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    cells, cap = _sizes(env)
    from anisocov.kernels.env_batched import candidate_count

    g, fp = env.setup.grid, env.setup.footprint
    lc = candidate_count(fp.radius, g.cell, g.nx, g.ny, cap)  # the sampler's candidate list
    est = sum(memory_estimate(32, 4, cells, cap, 0, 41, 4, candidates=lc).values())
    assert est / 2 < peak < 2 * est
    with pytest.raises(ValueError, match="num_envs = 32 would need"):
        cls("paper", 32, overrides=ENV, window_half=20, memory_limit=int(est) - 1)
    cls("paper", 32, overrides=ENV, window_half=20, memory_limit=int(est))


def _sizes(env) -> tuple[int, int]:
    from anisocov.sim.engine import sector_capacity

    g = env.setup.grid
    return g.nx * g.ny, sector_capacity(g, env.setup.footprint)


@pytest.mark.parametrize("name", ["num_envs", "window_half", "max_neighbours"])
def test_batched_env_refuses_booleans_as_counts(name: str) -> None:
    cls = _batched()
    kwargs = {"num_envs": 1, name: True}
    with pytest.raises(ValueError, match=rf"{name} must be an integer >= \d, got True"):
        cls("paper", overrides=ENV, **kwargs)


def test_batched_env_takes_any_seed_the_single_env_takes() -> None:
    """reset(seed=2**70) failed (int64 overflow) where CoverageEnv accepts it."""
    cls = _batched()
    env = cls("paper", 2, overrides=ENV)
    big = 2**70
    _, info = env.reset(seed=big)
    assert [int(s) for s in info["seed"]] == [big, big + 1]
    assert env.world_seed(1) == big + 1
    scn = load_scenario("paper", ENV)
    assert np.array_equal(env.poses[1], build_setup(scn, seed=big + 1).initial_poses)
    _, info = env.reset(seed=5)  # small seeds: int64 as before
    assert info["seed"].dtype == np.int64 and info["seed"].tolist() == [5, 6]
    with pytest.raises(ValueError, match="seed must be an integer >= 0, got True"):
        env.reset(seed=True)


def test_batched_env_refuses_complex_actions() -> None:
    """The imaginary part was dropped silently."""
    cls = _batched()
    env = cls("paper", 2, overrides=ENV)
    env.reset(seed=0)
    a = np.zeros((2, 4, 2), dtype=complex)
    a[0, 1, 0] = 0.1 + 0.5j
    with pytest.raises(ValueError, match=r"complex values \(complex128\) are not real numbers"):
        env.step(a)
    before = env.poses
    env.step(a.real)  # the real part alone is an ordinary action
    assert not np.array_equal(env.poses, before)
