"""`anisocov export DIR --format mcap` (issue 28; docs/export.md): the log is read back with the
`mcap` reader, its protobuf messages decoded with mcap-protobuf-support's decoder (from the
schemas stored in the file) and its JSON messages with `json`, and every channel is checked
against result.nc read with netCDF4 (counts, log times, values); the sectors against the closed
form of SF_i and SB_i (Sec. II); the command's refusals. The packages are the `test` extra's
(skipped, with the reason, only where they are not installed)."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
from collections import defaultdict
from pathlib import Path
from typing import Any

import netCDF4
import numpy as np
import pytest
import xarray as xr

from anisocov.cli import main
from anisocov.config.loading import load_scenario
from anisocov.sim.simulation import Simulation
from anisocov.view.drawing import PARULA_ANCHORS

mcap_reader = pytest.importorskip("mcap.reader", reason="pip install '.[export]'")
decoder = pytest.importorskip("mcap_protobuf.decoder", reason="pip install '.[export]'")
pytest.importorskip("foxglove_schemas_protobuf", reason="pip install '.[export]'")

from anisocov.view import mcap_export  # noqa: E402  (after the skips: it needs the packages)

TINY = [
    "domain.cell=0.5",
    "agents.count=3",
    "simulation.duration=3",
    "simulation.snapshot_times=[0, 1, 2.5]",
    "obstacles.circles=[{x=7.5,y=7.5,radius=1.0},{x=3.0,y=11.0,radius=0.5}]",
]
"""A 3 s, 3-agent run on a 0.5 m grid with two known obstacles: 61 instants, 3 pairs."""


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    Simulation(load_scenario("paper", TINY), 3).run().save(out)
    return out


@pytest.fixture(scope="module")
def nc(run_dir: Path) -> dict[str, Any]:
    """result.nc's variables (NumPy arrays, masks off) and attributes, read with netCDF4."""
    with netCDF4.Dataset(run_dir / "result.nc") as f:
        f.set_auto_mask(False)
        out: dict[str, Any] = {name: np.asarray(v[...]) for name, v in f.variables.items()}
        out["attrs"] = {k: f.getncattr(k) for k in f.ncattrs()}
        out["mode_meanings"] = f.variables["mode"].getncattr("flag_meanings").split()
    return out


@pytest.fixture(scope="module")
def log(run_dir: Path) -> dict[str, Any]:
    assert main(["export", str(run_dir), "--format", "mcap"]) == 0
    return read_log(run_dir / "run.mcap")


def read_log(path: Path) -> dict[str, Any]:
    """topic -> [(log_time, publish_time, decoded message)] in file order, plus the channels'
    schemas and encodings and the metadata."""
    factory = decoder.DecoderFactory()
    messages: dict[str, list[tuple[int, int, Any]]] = defaultdict(list)
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        channels = {
            c.topic: (summary.schemas[c.schema_id].name, summary.schemas[c.schema_id].encoding,
                      c.message_encoding)
            for c in summary.channels.values()
        }  # fmt: skip
        order = []
        for schema, channel, msg in reader.iter_messages(log_time_order=False):
            if channel.message_encoding == "json":
                value: Any = json.loads(msg.data)
            else:
                decode = factory.decoder_for(channel.message_encoding, schema)
                assert decode is not None
                value = decode(msg.data)
            messages[channel.topic].append((msg.log_time, msg.publish_time, value))
            order.append(msg.log_time)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    return {"messages": messages, "channels": channels, "metadata": metadata, "order": order}


def ns_of(seconds: Any) -> list[int]:
    """The documented time convention: nanoseconds of simulation time, t = 0 at the epoch."""
    return [round(float(t) * 1e9) for t in np.atleast_1d(seconds)]


# -------------------------------------------------------------------------- the channels


def test_channels_have_the_documented_schemas_and_encodings(log: dict[str, Any]) -> None:
    ch = log["channels"]
    assert set(ch) == set(mcap_export.TOPICS)
    for topic, name in mcap_export.TOPICS.items():
        schema_name, schema_enc, msg_enc = ch[topic]
        assert schema_name == name
        if name.startswith("foxglove."):
            assert (schema_enc, msg_enc) == ("protobuf", "protobuf")
        else:
            assert (schema_enc, msg_enc) == ("jsonschema", "json")
    assert log["order"] == sorted(log["order"])  # written in log-time order


def test_every_instant_has_its_transforms_poses_and_json(log: dict[str, Any], nc: dict) -> None:
    times = ns_of(nc["time"])
    assert len(times) == 61
    for topic in ("/tf", "/agents/pose", "/agents/state", "/pairs/distance", "/coverage/progress"):
        got = log["messages"][topic]
        assert [m[0] for m in got] == times, topic
        assert [m[1] for m in got] == times, topic  # publish time too


def test_transforms_are_the_recorded_poses(log: dict[str, Any], nc: dict) -> None:
    for k, (ns, _, msg) in enumerate(log["messages"]["/tf"]):
        assert len(msg.transforms) == 3
        for a, tr in enumerate(msg.transforms):
            assert (tr.parent_frame_id, tr.child_frame_id) == ("world", f"agent_{a}")
            assert tr.timestamp.ToNanoseconds() == ns
            assert (tr.translation.x, tr.translation.y, tr.translation.z) == (
                nc["pos_x"][k, a], nc["pos_y"][k, a], 0.0,
            )  # fmt: skip
            q = tr.rotation
            assert q.x == q.y == 0.0
            assert math.hypot(q.z, q.w) == pytest.approx(1.0, abs=1e-15)
            yaw = math.atan2(2 * q.w * q.z, 1 - 2 * q.z * q.z)  # a yaw-only quaternion's angle
            assert yaw == pytest.approx(nc["theta"][k, a], abs=1e-12)


def test_poses_in_frame_are_the_recorded_poses(log: dict[str, Any], nc: dict) -> None:
    for k, (ns, _, msg) in enumerate(log["messages"]["/agents/pose"]):
        assert msg.frame_id == "world" and msg.timestamp.ToNanoseconds() == ns
        xs = [p.position.x for p in msg.poses]
        ys = [p.position.y for p in msg.poses]
        assert xs == nc["pos_x"][k].tolist() and ys == nc["pos_y"][k].tolist()
        heading = [2 * math.atan2(p.orientation.z, p.orientation.w) for p in msg.poses]
        wrapped = np.angle(np.exp(1j * (np.array(heading) - nc["theta"][k])))
        assert np.abs(wrapped).max() < 1e-12


def test_state_distances_and_progress_are_result_nc_bit_for_bit(
    log: dict[str, Any], nc: dict
) -> None:
    names = nc["mode_meanings"]
    for k, (_, _, s) in enumerate(log["messages"]["/agents/state"]):
        assert s["t"] == nc["time"][k]
        for field, var in (("x", "pos_x"), ("y", "pos_y"), ("theta", "theta"), ("u", "u"),
                           ("omega", "omega"), ("nearest_distance", "nearest_distance"),
                           ("mode", "mode"), ("jumped", "jumped")):  # fmt: skip
            assert s[field] == nc[var][k].tolist(), (field, k)
        assert s["mode_name"] == [names[m] for m in nc["mode"][k]]
    for k, (_, _, p) in enumerate(log["messages"]["/pairs/distance"]):
        assert p["pair_i"] == nc["pair_i"].tolist() and p["pair_j"] == nc["pair_j"].tolist()
        assert p["distance"] == nc["pair_distance"][k].tolist()
        i, j = p["pair_i"][0], p["pair_j"][0]  # and the first is the distance of the poses
        d = math.hypot(nc["pos_x"][k, i] - nc["pos_x"][k, j], nc["pos_y"][k, i] - nc["pos_y"][k, j])
        assert p["distance"][0] == pytest.approx(d, rel=1e-12)
    for k, (_, _, g) in enumerate(log["messages"]["/coverage/progress"]):
        assert g == {
            "t": nc["time"][k],
            "normalized_error": nc["normalized_error"][k],
            "covered_fraction": nc["covered_fraction"][k],
        }


def test_coverage_grids_are_the_snapshots_at_their_times(log: dict[str, Any], nc: dict) -> None:
    got = log["messages"]["/coverage/grid"]
    assert [m[0] for m in got] == ns_of([0, 1, 2.5]) == ns_of(nc["snapshot_time"])
    cell = float(nc["attrs"]["cell"])
    for s, (_, _, grid) in enumerate(got):
        q = grid_field(grid, "coverage")
        assert np.array_equal(q, nc["coverage_snapshot"][s])
        assert (grid.cell_size.x, grid.cell_size.y) == (cell, cell)
        # cell (row i, column j) is centred at the pose's corner + (j + 1/2, i + 1/2) cells
        cx = grid.pose.position.x + (np.arange(grid.column_count) + 0.5) * cell
        cy = grid.pose.position.y + (np.arange(q.shape[0]) + 0.5) * cell
        assert np.allclose(cx, nc["x"], atol=1e-12) and np.allclose(cy, nc["y"], atol=1e-12)
    (_, _, domain), = log["messages"]["/map/domain"]  # fmt: skip
    assert np.array_equal(grid_field(domain, "in_domain"), nc["in_domain"])
    assert 0 < nc["in_domain"].sum() < nc["in_domain"].size  # the obstacles' cells are out


def test_coverage_images_are_fig5_colours_top_row_first(log: dict[str, Any], nc: dict) -> None:
    got = log["messages"]["/coverage/image"]
    assert [m[0] for m in got] == ns_of(nc["snapshot_time"])
    c_star = float(nc["attrs"]["c_star"])
    for s, (_, _, image) in enumerate(got):
        assert (image.encoding, image.width, image.height) == ("rgb8", 30, 30)
        assert image.step == 3 * image.width
        rgb = np.frombuffer(image.data, dtype=np.uint8).reshape(30, 30, 3)[::-1]  # row 0: y[0]
        q, inside = nc["coverage_snapshot"][s], nc["in_domain"] == 1
        out = rgb[~inside]
        assert (out == out[0]).all() and out[0, 0] == out[0, 1] == out[0, 2]  # one grey
        blue = np.round(np.array(PARULA_ANCHORS[0]) * 255)  # Q = 0: the scale's bottom
        yellow = np.round(np.array(PARULA_ANCHORS[-1]) * 255)  # Q >= C*: its top
        assert np.abs(rgb[inside & (q == 0)] - blue).max() <= 1
        full = inside & (q >= c_star)
        assert np.abs(rgb[full] - yellow).max(initial=0) <= 1
    assert (inside & (q == 0)).any()  # uncovered cells: checked at least once


def grid_field(grid: Any, name: str) -> np.ndarray:
    """(rows, columns) values of a foxglove.Grid field, read by its offset and strides."""
    (field,) = [f for f in grid.fields if f.name == name]
    dtype = {1: "u1", 8: "<f8"}[field.type]
    raw = np.frombuffer(grid.data, dtype=np.uint8)
    rows = len(grid.data) // grid.row_stride
    out = np.empty((rows, grid.column_count), dtype=dtype)
    for i in range(rows):
        for j in range(grid.column_count):
            at = i * grid.row_stride + j * grid.cell_stride + field.offset
            out[i, j] = raw[at : at + np.dtype(dtype).itemsize].view(dtype)[0]
    return out


def test_obstacles_are_static_cylinders_and_the_domain_outline(
    log: dict[str, Any], nc: dict
) -> None:
    ((ns, _, update),) = log["messages"]["/map/obstacles"]
    assert ns == 0
    (ent,) = update.entities
    assert ent.frame_id == "world" and ent.lifetime.ToNanoseconds() == 0  # forever
    got = sorted((c.pose.position.x, c.pose.position.y, c.size.x / 2) for c in ent.cylinders)
    assert got == [(3.0, 11.0, 0.5), (7.5, 7.5, 1.0)]
    (outline,) = ent.lines
    w, h = float(nc["attrs"]["domain_width"]), float(nc["attrs"]["domain_height"])
    corners = np.array([(p.x, p.y) for p in outline.points])
    assert outline.type == 1 and np.allclose(corners, [(0, 0), (w, 0), (w, h), (0, h)])


def test_sectors_are_sf_and_sb_of_each_agent_in_its_frame(log: dict[str, Any], nc: dict) -> None:
    ((ns, _, update),) = log["messages"]["/agents/sectors"]
    radius, alpha = float(nc["attrs"]["sensing_radius"]), float(nc["attrs"]["half_angle"])
    assert len(update.entities) == 3
    for a, ent in enumerate(update.entities):
        assert ent.frame_id == f"agent_{a}" and ent.frame_locked and ns == 0
        front, rear = ent.lines
        for line, axis in ((front, 0.0), (rear, math.pi)):
            pts = np.array([(p.x, p.y) for p in line.points])
            assert np.array_equal(pts[0], [0, 0]) and np.array_equal(pts[-1], [0, 0])  # apex
            arc = pts[1:-1]
            assert np.allclose(np.hypot(arc[:, 0], arc[:, 1]), radius, rtol=1e-12)
            off = np.angle(np.exp(1j * (np.arctan2(arc[:, 1], arc[:, 0]) - axis)))
            assert off[0] == pytest.approx(-alpha) and off[-1] == pytest.approx(alpha)
            assert np.all(np.diff(off) > 0) and np.abs(off).max() <= alpha + 1e-12
        (fan,) = ent.triangles
        pts = np.array([(p.x, p.y) for p in fan.points])
        tri = np.array(fan.indices).reshape(-1, 3)
        e1, e2 = pts[tri[:, 1]] - pts[tri[:, 0]], pts[tri[:, 2]] - pts[tri[:, 0]]
        area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
        n = len(pts) - 1  # arc points: the fan's area is that of the inscribed polygon
        assert area == pytest.approx((n - 1) / 2 * radius**2 * math.sin(2 * alpha / (n - 1)))
        assert area == pytest.approx(alpha * radius**2, rel=2e-3)  # about the sector's


def test_trails_hold_the_path_so_far_at_the_trail_instants(log: dict[str, Any], nc: dict) -> None:
    trails = log["messages"]["/agents/trails"]
    times = ns_of(nc["time"])
    index = [times.index(m[0]) for m in trails]  # every trail message is at an instant
    assert index[0] == 0 and index[-1] == len(times) - 1
    assert len(index) == len(times)  # 61 instants: well under the budget, each one a message
    for m, (_, _, update) in enumerate(trails):
        for a, ent in enumerate(update.entities):
            assert ent.id == f"agent_{a}/trail" and ent.frame_id == "world"
            (line,) = ent.lines  # no jump in this run
            pts = [(p.x, p.y) for p in line.points]
            assert pts == [(nc["pos_x"][k, a], nc["pos_y"][k, a]) for k in index[: m + 1]]


def test_metadata_carries_the_scenario_and_the_time_convention(
    log: dict[str, Any], nc: dict
) -> None:
    meta = log["metadata"]["anisocov"]
    assert meta["scenario"] == nc["attrs"]["scenario"] and meta["seed"] == "3"
    assert "1970-01-01T00:00:00Z" in meta["time"] and "nanoseconds" in meta["time"]


# ------------------------------------------- what a short run does not have: jumps, gaps, rings


@pytest.fixture(scope="module")
def altered(run_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[xr.Dataset, Any]:
    """The run with a jump of agent 1 at instant 30, two activations, a missing nearest
    distance, a cell above C* in the last snapshot (row y[10], column x[12]) and a polygon
    obstacle (a square ring), written with `write_mcap`."""
    ds = xr.open_dataset(run_dir / "result.nc", decode_times=False).load()
    ds["jumped"][30, 1] = 1
    ds["nearest_distance"][5, 0] = np.inf
    ds["coverage_snapshot"][-1, 10, 12] = 1.5  # above C* = 1
    ds = ds.drop_vars("activation_time").assign(
        activation_time=("activation", np.array([1.0, 2.25]))
    )
    ring = np.array([[10.0, 2.0], [12.0, 2.0], [12.0, 4.0], [10.0, 4.0]])
    ds = ds.assign(
        polygon_vertex_x=("polygon_vertex", ring[:, 0]),
        polygon_vertex_y=("polygon_vertex", ring[:, 1]),
        polygon_vertex_ring=("polygon_vertex", np.zeros(4, dtype=np.int32)),
        polygon_ring_role=("polygon_ring", np.array([2], dtype=np.int8)),
    )
    path = tmp_path_factory.mktemp("altered") / "x.mcap"
    done = mcap_export.write_mcap(ds, path)
    return ds, (done, read_log(path))


def test_a_jump_breaks_the_trail_where_it_happened(altered: tuple[xr.Dataset, Any]) -> None:
    ds, (_, log) = altered
    *_, (_, _, last) = log["messages"]["/agents/trails"]
    before, after = last.entities[1].lines
    assert len(before.points) == 30 and len(after.points) == 31  # instants 0-29 and 30-60
    assert (after.points[0].x, after.points[0].y) == (ds.pos_x[30, 1], ds.pos_y[30, 1])
    assert len(last.entities[0].lines) == len(last.entities[2].lines) == 1


def test_activations_are_messages_at_their_instants(altered: tuple[xr.Dataset, Any]) -> None:
    _, (done, log) = altered
    got = log["messages"]["/supervisor/activation"]
    assert [(m[0], m[2]) for m in got] == [(10**9, {"t": 1.0}), (2_250_000_000, {"t": 2.25})]
    assert done.messages["/supervisor/activation"] == 2


def test_a_non_finite_distance_is_json_null(altered: tuple[xr.Dataset, Any]) -> None:
    ds, (_, log) = altered
    state = log["messages"]["/agents/state"][5][2]
    assert state["nearest_distance"][0] is None
    assert state["nearest_distance"][1] == float(ds.nearest_distance[5, 1])


def test_a_cell_above_c_star_is_yellow_in_its_image_row(altered: tuple[xr.Dataset, Any]) -> None:
    ds, (_, log) = altered
    *_, (_, _, image) = log["messages"]["/coverage/image"]
    rgb = np.frombuffer(image.data, dtype=np.uint8).reshape(30, 30, 3)
    yellow = np.round(np.array(PARULA_ANCHORS[-1]) * 255)
    assert np.abs(rgb[29 - 10, 12] - yellow).max() <= 1  # image rows run from the top (y max)
    assert float(ds.coverage_snapshot[-1].max()) == 1.5  # the only cell at or above C*


def test_a_priority_map_is_in_the_domain_grid_and_scales_the_image(
    run_dir: Path, tmp_path: Path
) -> None:
    ds = xr.open_dataset(run_dir / "result.nc", decode_times=False).load()
    target = np.full((30, 30), 2.0)
    target[3, 4] = 0.0  # nothing needed there: drawn as covered
    ds = ds.assign(c_star=(("y", "x"), target))
    ds["coverage_snapshot"][-1, 20, 10] = 2.0  # Q = C*(p) = 2: covered, though above 1
    ds["coverage_snapshot"][-1, 21, 10] = 1.0  # half of C*(p): not yellow
    assert ds.in_domain[20, 10] == ds.in_domain[21, 10] == ds.in_domain[3, 4] == 1
    log = read_log(mcap_export.write_mcap(ds, tmp_path / "p.mcap").path)
    ((_, _, domain),) = log["messages"]["/map/domain"]
    assert np.array_equal(grid_field(domain, "c_star"), target)
    assert np.array_equal(grid_field(domain, "in_domain"), ds.in_domain.values)
    *_, (_, _, image) = log["messages"]["/coverage/image"]
    rgb = np.frombuffer(image.data, dtype=np.uint8).reshape(30, 30, 3)[::-1].astype(int)
    yellow = np.round(np.array(PARULA_ANCHORS[-1]) * 255)
    assert np.abs(rgb[20, 10] - yellow).max() <= 1 and np.abs(rgb[3, 4] - yellow).max() <= 1
    assert np.abs(rgb[21, 10] - yellow).max() > 50 and len(set(rgb[21, 10])) > 1  # not grey


def test_a_polygon_ring_is_a_line_loop_and_replaces_the_outline(
    altered: tuple[xr.Dataset, Any],
) -> None:
    _, (_, log) = altered
    ((_, _, update),) = log["messages"]["/map/obstacles"]
    lines = update.entities[0].lines
    assert [ln.type for ln in lines] == [1, 1]  # the ring, then the grid's outline (no wall)
    assert [(p.x, p.y) for p in lines[0].points] == [(10, 2), (12, 2), (12, 4), (10, 4)]


def test_the_trail_budget_bounds_the_trail_instants() -> None:
    for n_times, n_agents in ((12001, 4), (12001, 100), (3, 2), (1, 5), (2, 1)):
        picks = mcap_export.trail_instants(n_times, n_agents)
        assert picks[0] == 0 and picks[-1] == n_times - 1 and picks == sorted(set(picks))
        bound = math.sqrt(2 * mcap_export.TRAIL_POINTS / n_agents)  # N M^2 / 2 <= budget
        assert len(picks) <= bound + 1
        gaps = np.diff(picks)
        if gaps.size:  # evenly spaced, the last gap no longer than the others
            assert np.all(gaps[:-1] == gaps[0]) and gaps[-1] <= gaps[0]
    assert len(mcap_export.trail_instants(12001, 4)) >= 700  # a point every ~0.85 s of 600 s


# ----------------------------------------------------------------------------- the command


def test_export_refuses_to_overwrite_without_force(run_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "a.mcap"
    out.write_bytes(b"keep")
    assert main(["export", str(run_dir), "--out", str(out)]) == 2
    assert out.read_bytes() == b"keep"
    assert main(["export", str(run_dir / "result.nc"), "--out", str(out), "--force"]) == 0
    assert out.read_bytes()[:8] == b"\x89MCAP0\r\n"  # the format's magic
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mcap"]  # no temporary left


def test_a_failed_export_leaves_nothing(
    run_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(ds: Any, log: Any) -> None:
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(mcap_export, "_write_run", broken)
    with pytest.raises(RuntimeError, match="disk on fire"):
        main(["export", str(run_dir), "--out", str(tmp_path / "b.mcap")])
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: d / "nothing", "no run directory at"),
        (lambda d: d, "holds no result.nc"),
        (lambda d: (d / "result.nc").write_text("not netcdf") and d, "not a readable anisocov"),
        (lambda d: (d / "notes.txt").write_text("x") and d / "notes.txt", "neither a run"),
    ],
)
def test_bad_directories_get_one_clear_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], make: Any, message: str
) -> None:
    where = make(tmp_path)
    assert main(["export", str(where)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("anisocov: error:") and message in err and "\n" not in err
    assert not any(p.suffix == ".mcap" or p.name.endswith(".tmp") for p in tmp_path.iterdir())


def test_a_netcdf_that_is_not_a_result_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    xr.Dataset({"a": ("t", [1.0])}).to_netcdf(tmp_path / "result.nc")
    assert main(["export", str(tmp_path)]) == 2
    assert "is not an anisocov result (no time, x, y, pos_x" in capsys.readouterr().err


def test_out_in_a_missing_directory_and_an_unknown_format_are_refused(
    run_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["export", str(run_dir), "--out", "/no/such/dir/x.mcap"]) == 2
    assert "the directory /no/such/dir does not exist" in capsys.readouterr().err
    assert main(["export", str(run_dir), "--format", "csv"]) == 2
    assert "invalid choice: 'csv'" in capsys.readouterr().err


def test_rrd_without_rerun_says_why_and_what_to_do(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    monkeypatch.setattr(mcap_export.shutil, "which", lambda name: None)
    assert main(["export", str(run_dir), "--format", "rrd", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "pip install rerun-sdk" in err and "187 MB" in err and "--format mcap" in err
    assert not os.listdir(tmp_path)


@pytest.mark.skipif(
    shutil.which("rerun") is None, reason="pip install rerun-sdk (187 MB; not in the test extra)"
)
def test_rrd_is_rerun_s_own_reading_of_the_log(run_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.rrd"
    assert main(["export", str(run_dir), "--format", "rrd", "--out", str(out)]) == 0
    assert out.read_bytes()[:4] == b"RRF2"  # a Rerun recording
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]  # the MCAP step is gone
    shown = subprocess.run(
        ["rerun", "rrd", "print", str(out)], capture_output=True, text=True, check=True
    ).stdout
    # Rerun's importer made the transforms, poses and images its own archetypes
    assert re.search(r"- /tf - data columns: \[Transform3D:", shown)
    assert re.search(r"- /agents/pose - data columns: \[.*InstancePoses3D:", shown)
    assert re.search(r"- /coverage/image - data columns: \[.*Image", shown)


def test_a_missing_package_says_how_to_install_it(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "mcap" else real(name, *a)
    )
    assert main(["export", str(run_dir), "--out", str(tmp_path / "c.mcap")]) == 2
    err = capsys.readouterr().err
    assert "optional package(s) mcap:" in err and "pip install 'anisocov[export]'" in err
    assert not os.listdir(tmp_path)
