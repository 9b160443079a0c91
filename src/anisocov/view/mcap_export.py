"""A run as an MCAP log for the robotics viewers (issue 28; docs/export.md): Foxglove opens it,
Rerun reads MCAP files directly, and both understand Foxglove's protobuf schemas.

`export_run(where, out, force, fmt)` reads a run's result.nc (docs/result-format.md) and writes
`run.mcap` beside it (or `out`) atomically; `write_mcap(ds, path)` writes the log of a dataset,
`write_rrd(ds, path, rerun)` the same log converted to a Rerun recording by Rerun's own MCAP
importer (`rerun mcap convert`, where rerun-sdk is installed: it is not a dependency).

Time: every message's log and publish time is the simulation time of what it shows, in
nanoseconds, t = 0 at 1970-01-01T00:00:00Z (the Unix epoch, the same convention as result.nc's
`seconds since 1970-01-01` time axis): `log_time = round(t * 1e9)` (`nanoseconds`). The
messages' own `timestamp` fields say the same. Frames: the fixed frame `world` (metres, the
domain's x and y, z up) and one frame `agent_k` per agent (x forward along the heading theta).

The channels (`TOPICS`; shapes: T recorded instants, N agents, P pairs, S snapshots):

- `/tf` (foxglove.FrameTransforms, T): world -> agent_k, translation (x, y, 0), rotation the
  yaw theta about z, quaternion (0, 0, sin theta/2, cos theta/2);
- `/agents/pose` (foxglove.PosesInFrame, T): the N poses in `world`, same values;
- `/agents/sectors` (foxglove.SceneUpdate, 1 at t0): per agent the forward sector SF_i (filled
  triangle fan and outline) and the rear sector SB_i (outline) of Sec. II, radius R_i,
  half-angle alpha_i, in the agent's own frame (`frame_locked`: they follow `/tf`);
- `/agents/trails` (foxglove.SceneUpdate, at most `trail_instants` instants): each agent's
  path so far as LINE_STRIPs in `world`, sampled at the trail instants and broken at the
  supervisor's jumps (Sec. V; `drawing.find_jumps`); each message holds the whole trail, so a
  viewer that seeks shows it whole;
- `/agents/state` (JSON, T): t, x, y, theta, u, omega, mode (and its name), nearest_distance,
  jumped of each agent;
- `/pairs/distance` (JSON, T; teams with pairs): the pair distances d_ij, pair order
  `pair_i`, `pair_j`;
- `/coverage/progress` (JSON, T): E(t)/E(0) (Eq. 6) and the covered fraction;
- `/coverage/grid` (foxglove.Grid, S at `snapshot_time`): the coverage level Q, FLOAT64 cells,
  row 0 the lowest y;
- `/coverage/image` (foxglove.RawImage, S at `snapshot_time`): the same snapshots as rgb8
  images in Fig. 5's colours, row 0 the highest y (for image views; Rerun decodes RawImage);
- `/map/domain` (foxglove.Grid, 1 at t0): `in_domain` (UINT8), with a priority map also its
  C*(p) (FLOAT64 field `c_star`);
- `/map/obstacles` (foxglove.SceneUpdate, 1 at t0): the circular obstacles (flat cylinders),
  the polygon rings (LINE_LOOPs) and the domain's outline;
- `/supervisor/activation` (JSON, one per activation): the instants the supervisor fired.

A metadata record `anisocov` carries the scenario's TOML text, its name, seed, the package's
version and the time convention.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from .._version import __version__
from ..io.atomic import default_mode
from ..model.control import MODE_NAMES
from .drawing import find_jumps, seconds
from .mcap_scene import (
    WORLD_FRAME,
    agent_colour,
    agent_frame,
    coverage_grid,
    coverage_image,
    domain_grid,
    obstacles_update,
    sectors_update,
)

if TYPE_CHECKING:
    import xarray as xr

MCAP_FILE = "run.mcap"
"""The file `anisocov export DIR --format mcap` writes into DIR by default."""
FORMATS = {"mcap": MCAP_FILE, "rrd": "run.rrd"}
"""Format -> the file `anisocov export DIR --format FORMAT` writes into DIR by default."""
TIME_CONVENTION = (
    "log_time = publish_time = simulation time in nanoseconds, t = 0 at 1970-01-01T00:00:00Z "
    "(the Unix epoch, as result.nc's 'seconds since 1970-01-01' time axis)"
)
TRAIL_POINTS = 1_000_000
"""Budget of trail points over all `/agents/trails` messages: with N agents and M trail
instants the messages hold about N M^2 / 2 points, so M = sqrt(2 TRAIL_POINTS / N) at most
(707 instants for 4 agents, 141 for 100; `trail_instants`)."""
PACKAGES = (
    ("mcap", "mcap"),
    ("mcap_protobuf", "mcap-protobuf-support"),
    ("foxglove_schemas_protobuf", "foxglove-schemas-protobuf"),
)
"""(module, PyPI name) of what the export needs: the `export` extra of anisocov."""
REQUIRED = (
    "time", "x", "y", "pos_x", "pos_y", "theta", "mode", "nearest_distance",
    "normalized_error", "covered_fraction", "snapshot_time", "coverage_snapshot",
)  # fmt: skip
"""The variables of result.nc an export reads (the others are used where present)."""

TOPICS: dict[str, str] = {
    "/tf": "foxglove.FrameTransforms",
    "/agents/pose": "foxglove.PosesInFrame",
    "/agents/sectors": "foxglove.SceneUpdate",
    "/agents/trails": "foxglove.SceneUpdate",
    "/agents/state": "anisocov.AgentState",
    "/pairs/distance": "anisocov.PairDistance",
    "/coverage/progress": "anisocov.CoverageProgress",
    "/coverage/grid": "foxglove.Grid",
    "/coverage/image": "foxglove.RawImage",
    "/map/domain": "foxglove.Grid",
    "/map/obstacles": "foxglove.SceneUpdate",
    "/supervisor/activation": "anisocov.Activation",
}
"""Topic -> schema name of every channel a log can have (`/pairs/distance` only for teams
with pairs)."""


class ExportError(ValueError):
    """Bad input to an export (a missing or invalid run directory, a target that exists, a
    missing optional package): one line naming what is wrong and what is allowed."""


@dataclass(frozen=True)
class ExportSummary:
    """What `write_mcap` wrote: the file, its size [bytes], and the message count per topic."""

    path: Path
    size: int
    messages: dict[str, int]


def nanoseconds(t: Any) -> np.ndarray:
    """(n,) int64 log times of simulation times t [s]: round(t * 1e9) (`TIME_CONVENTION`)."""
    return np.asarray(np.rint(np.asarray(t, dtype=float) * 1e9), dtype=np.int64)


def trail_instants(n_times: int, n_agents: int) -> list[int]:
    """Indices into `time` of the `/agents/trails` messages: every stride-th instant and the
    last, at most M = max(2, floor(sqrt(2 TRAIL_POINTS / N))) of them (`TRAIL_POINTS`)."""
    if n_times <= 1:
        return list(range(n_times))
    most = max(2, math.isqrt(2 * TRAIL_POINTS // max(n_agents, 1)))
    stride = max(1, math.ceil((n_times - 1) / (most - 1)))
    picks = list(range(0, n_times, stride))
    if picks[-1] != n_times - 1:
        picks.append(n_times - 1)
    return picks


def missing_packages() -> list[str]:
    """PyPI names of the packages of `PACKAGES` that cannot be imported."""
    import importlib.util

    return [pypi for module, pypi in PACKAGES if importlib.util.find_spec(module) is None]


# ------------------------------------------------------------------------ the command's work


def export_run(
    where: Path, out: Path | None = None, force: bool = False, fmt: str = "mcap"
) -> ExportSummary:
    """Write the log of the run in `where` (its output directory, or its result.nc) to `out`
    (default: `where/run.mcap`, or `where/run.rrd`): fmt "mcap" (`write_mcap`) or "rrd" (that
    log converted by Rerun's own importer, `write_rrd`). ExportError, before anything is
    written, for a missing package or `rerun` command, a missing or unreadable result, or a
    target that exists without `force`."""
    if fmt not in FORMATS:
        raise ExportError(f"unknown format {fmt!r}: choose one of {', '.join(FORMATS)}")
    missing = missing_packages()
    if missing:
        raise ExportError(
            f"the MCAP export needs the optional package(s) {', '.join(missing)}: install them "
            "with `pip install 'anisocov[export]'` (or `pip install mcap mcap-protobuf-support "
            "foxglove-schemas-protobuf`)"
        )
    rerun = shutil.which("rerun") if fmt == "rrd" else None
    if fmt == "rrd" and rerun is None:
        raise ExportError(
            "--format rrd needs Rerun's command line `rerun` (`pip install rerun-sdk`: a 187 MB "
            "wheel, so not a dependency of anisocov); without it, `--format mcap` writes "
            "run.mcap, which Rerun opens directly (`rerun run.mcap`)"
        )
    src = _result_file(Path(where))
    target = _target(out if out is not None else src.parent / FORMATS[fmt], force)
    ds = _read_result(src)
    return write_mcap(ds, target) if rerun is None else write_rrd(ds, target, rerun)


def write_rrd(ds: xr.Dataset, path: Path, rerun: str) -> ExportSummary:
    """Write the run as a Rerun recording: its MCAP log (`write_mcap`, in a temporary
    directory beside `path`) converted by `rerun mcap convert` (the importer Rerun uses when it
    opens an MCAP file), renamed to `path` when the conversion succeeded; the counts are the
    MCAP log's. ExportError with the end of Rerun's message when it fails."""
    path = Path(path)
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=f".{path.name}.") as tmp:
        log = write_mcap(ds, Path(tmp) / MCAP_FILE)
        rrd = Path(tmp) / FORMATS["rrd"]
        cmd = [rerun, "mcap", "convert", str(log.path), "-o", str(rrd)]
        done = subprocess.run(
            [*cmd, "--application-id", "anisocov"], capture_output=True, text=True
        )
        if done.returncode != 0 or not rrd.is_file():
            why = " ".join(done.stderr.strip().splitlines()[-2:]) or "no output"
            raise ExportError(f"`rerun mcap convert` failed (exit {done.returncode}): {why}")
        with open(rrd, "rb") as f:
            os.fsync(f.fileno())
        os.chmod(rrd, default_mode())
        os.replace(rrd, path)
    return ExportSummary(path, path.stat().st_size, log.messages)


def _result_file(where: Path) -> Path:
    if where.is_file() and where.suffix == ".nc":
        return where
    if not where.exists():
        raise ExportError(
            f"no run directory at {where}: give the --out directory of `anisocov run` "
            "(it holds result.nc)"
        )
    if not where.is_dir():
        raise ExportError(f"{where} is neither a run directory nor a result.nc file")
    if not (where / "result.nc").is_file():
        raise ExportError(f"{where} holds no result.nc: give the --out directory of `anisocov run`")
    return where / "result.nc"


def _target(path: Path, force: bool) -> Path:
    if path.is_dir():
        raise ExportError(f"--out {path} is a directory; give the path of the file to write")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ExportError(f"--out {path}: the directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ExportError(f"--out {path} is not writable (no write permission on {parent})")
    if path.exists() and not force:
        raise ExportError(f"{path} exists; pass --force to replace it")
    return path


def _read_result(src: Path) -> xr.Dataset:
    from ..sim.result import load_result

    try:
        ds = load_result(src)
    except Exception as err:  # netCDF4/xarray raise several types for unreadable files
        raise ExportError(f"{src} is not a readable anisocov result: {err}") from None
    missing = [name for name in REQUIRED if name not in ds.variables]
    if "anisocov_version" not in ds.attrs or missing:
        what = f"no {', '.join(missing)}" if missing else "no anisocov_version attribute"
        raise ExportError(f"{src} is not an anisocov result ({what})")
    if int(ds.sizes["time"]) == 0:
        raise ExportError(f"{src} records no instant (its time axis is empty): nothing to export")
    return ds


@contextmanager
def _atomic_binary(path: Path) -> Iterator[IO[bytes]]:
    """A binary file object on a temporary file beside `path`, renamed to `path` (after an
    fsync, with the mode an ordinary open() gives) when the block ends without an error."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, default_mode())  # mkstemp creates files readable by the owner only
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# --------------------------------------------------------------------------- the log itself


class _Log:
    """An mcap Writer with one channel per topic and a count of the messages of each."""

    def __init__(self, stream: IO[bytes]) -> None:
        from mcap.writer import CompressionType, Writer

        self.writer = Writer(stream, compression=CompressionType.ZSTD)
        self.writer.start(profile="", library=f"anisocov {__version__}")
        self.channels: dict[str, int] = {}
        self.count: dict[str, int] = {}

    def protobuf(self, topic: str, cls: Any) -> None:
        from mcap_protobuf.schema import register_schema

        schema = register_schema(self.writer, cls)
        self.channels[topic] = self.writer.register_channel(topic, "protobuf", schema)
        self.count[topic] = 0

    def json(self, topic: str, schema: dict[str, Any]) -> None:
        data = json.dumps(schema).encode()
        sid = self.writer.register_schema(TOPICS[topic], "jsonschema", data)
        self.channels[topic] = self.writer.register_channel(topic, "json", sid)
        self.count[topic] = 0

    def write(self, topic: str, ns: int, data: bytes) -> None:
        self.writer.add_message(
            self.channels[topic],
            log_time=ns,
            data=data,
            publish_time=ns,
            sequence=self.count[topic],
        )
        self.count[topic] += 1

    def write_json(self, topic: str, ns: int, value: dict[str, Any]) -> None:
        self.write(topic, ns, json.dumps(value, allow_nan=False).encode())


def _finite_rows(a: Any) -> list[Any]:
    """a.tolist() (1-D or 2-D) with every non-finite value as None (JSON null)."""
    arr = np.asarray(a, dtype=float)
    rows: list[Any] = arr.tolist()
    if np.isfinite(arr).all():
        return rows
    if arr.ndim == 1:
        return [v if math.isfinite(v) else None for v in rows]
    return [[v if math.isfinite(v) else None for v in row] for row in rows]


def _array(items: str, description: str) -> dict[str, Any]:
    """JSON Schema of an array of `items` ('number': numbers or null, 'integer', 'string')."""
    kind: Any = ["number", "null"] if items == "number" else items
    return {"type": "array", "items": {"type": kind}, "description": description}


def _schema(title: str, description: str, props: dict[str, Any]) -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of an object with `t` [s] and props, all required."""
    props = {"t": {"type": "number", "description": "simulation time [s]"}, **props}
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": props,
        "required": list(props),
    }


def write_mcap(ds: xr.Dataset, path: Path) -> ExportSummary:
    """Write the MCAP log of a result dataset (docs/result-format.md) to `path`, atomically
    (the module's docstring lists the channels); the counts of what it wrote."""
    path = Path(path)
    with _atomic_binary(path) as stream:
        log = _Log(stream)
        _write_run(ds, log)
        log.writer.finish()
    return ExportSummary(path, path.stat().st_size, dict(log.count))


def _write_run(ds: xr.Dataset, log: _Log) -> None:
    """Every channel and message of the run, in log-time order: the static ones at the first
    instant, then instant after instant, each snapshot and activation before the instant's
    messages of its time (or after the last)."""
    from foxglove_schemas_protobuf.Grid_pb2 import Grid
    from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    _metadata(ds, log)
    for topic in ("/map/obstacles", "/agents/sectors", "/agents/trails"):
        log.protobuf(topic, SceneUpdate)
    log.protobuf("/map/domain", Grid)
    log.protobuf("/coverage/grid", Grid)
    log.protobuf("/coverage/image", RawImage)
    instants = _Instants(ds, log)
    t0 = int(instants.ns[0])
    log.write("/map/obstacles", t0, obstacles_update(ds, t0))
    log.write("/map/domain", t0, domain_grid(ds, t0))
    log.write("/agents/sectors", t0, sectors_update(ds, t0))
    events = _events(ds, log)
    e = 0
    for k, ns in enumerate(instants.ns.tolist()):
        while e < len(events) and events[e][0] <= ns:
            events[e][1]()
            e += 1
        instants.write(k, ns)
    for _, write in events[e:]:
        write()


def _metadata(ds: xr.Dataset, log: _Log) -> None:
    attrs = ds.attrs
    log.writer.add_metadata(
        "anisocov",
        {
            "scenario": str(attrs.get("scenario", "")),
            "scenario_name": str(attrs.get("scenario_name", "")),
            "seed": str(attrs.get("seed", "")),
            "anisocov_version": str(attrs.get("anisocov_version", "")),
            "exported_by": f"anisocov {__version__}",
            "time": TIME_CONVENTION,
            "frames": f"{WORLD_FRAME} (fixed, metres, z up); agent_k (x along the heading)",
        },
    )


def _events(ds: xr.Dataset, log: _Log) -> list[tuple[int, Any]]:
    """(log time, writer) of the messages that are not one per instant, registering their
    channels: the coverage snapshots and the supervisor's activations, sorted by time."""
    events: list[tuple[int, Any]] = []
    for s, ns in enumerate(nanoseconds(seconds(ds["snapshot_time"])).tolist()):
        events.append((ns, partial(_write_grid, ds, log, s, ns)))
    log.json(
        "/supervisor/activation",
        _schema("anisocov.Activation", "an instant the supervisor fired (Sec. V)", {}),
    )
    if "activation_time" in ds.variables:
        act = seconds(ds["activation_time"])
        for t, ns in zip(act.tolist(), nanoseconds(act).tolist(), strict=True):
            events.append((ns, partial(log.write_json, "/supervisor/activation", ns, {"t": t})))
    events.sort(key=lambda ev: ev[0])
    return events


def _write_grid(ds: xr.Dataset, log: _Log, s: int, ns: int) -> None:
    log.write("/coverage/grid", ns, coverage_grid(ds, s, ns))
    log.write("/coverage/image", ns, coverage_image(ds, s, ns))


class _Instants:
    """The messages of each recorded instant k: `/tf`, `/agents/pose`, the trail at the trail
    instants, and the JSON channels. The protobuf messages are made once and refilled; each
    trail grows by a point at each trail instant (a new piece after a jump)."""

    def __init__(self, ds: xr.Dataset, log: _Log) -> None:
        from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
        from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

        self.log = log
        self.t = seconds(ds["time"]).tolist()
        self.ns = nanoseconds(self.t)
        th = np.asarray(ds["theta"].values, dtype=float)
        self.x = np.asarray(ds["pos_x"].values, dtype=float).tolist()
        self.y = np.asarray(ds["pos_y"].values, dtype=float).tolist()
        self.qz, self.qw = np.sin(0.5 * th).tolist(), np.cos(0.5 * th).tolist()
        self.n = n = int(th.shape[1])
        log.protobuf("/tf", FrameTransforms)
        log.protobuf("/agents/pose", PosesInFrame)
        self.tf, self.poses = FrameTransforms(), PosesInFrame(frame_id=WORLD_FRAME)
        self.trails = SceneUpdate()
        for k in range(n):
            self.tf.transforms.add(parent_frame_id=WORLD_FRAME, child_frame_id=agent_frame(k))
            self.poses.poses.add()
            ent = self.trails.entities.add(id=f"{agent_frame(k)}/trail", frame_id=WORLD_FRAME)
            self._new_piece(ent, k)
        self.on_trail = set(trail_instants(len(self.t), n))
        self.jumps = find_jumps(ds)  # (T - 1, N): the step k -> k + 1 was a jump
        self.last_trail = 0
        self.state = _state_rows(ds, log, self.x, self.y, th)
        self.pairs = _pair_rows(ds, log)
        self.progress = _progress_rows(ds, log)

    @staticmethod
    def _new_piece(ent: Any, k: int) -> None:
        line = ent.lines.add(type=0, thickness=0.05, color=agent_colour(k))  # LINE_STRIP
        line.pose.orientation.w = 1.0

    def write(self, k: int, ns: int) -> None:
        log, x, y, qz, qw = self.log, self.x[k], self.y[k], self.qz[k], self.qw[k]
        for a, (tr, pose) in enumerate(zip(self.tf.transforms, self.poses.poses, strict=True)):
            tr.timestamp.FromNanoseconds(ns)
            tr.translation.x, tr.translation.y = x[a], y[a]
            tr.rotation.z, tr.rotation.w = qz[a], qw[a]
            pose.position.x, pose.position.y = x[a], y[a]
            pose.orientation.z, pose.orientation.w = qz[a], qw[a]
        self.poses.timestamp.FromNanoseconds(ns)
        log.write("/tf", ns, self.tf.SerializeToString())
        log.write("/agents/pose", ns, self.poses.SerializeToString())
        if k in self.on_trail:
            self._trail(k, ns)
        t = self.t[k]
        log.write_json("/agents/state", ns, {"t": t, **{f: v[k] for f, v in self.state.items()}})
        if self.pairs is not None:
            order, dist = self.pairs
            log.write_json("/pairs/distance", ns, {"t": t, **order, "distance": dist[k]})
        progress = {f: v[k] for f, v in self.progress.items()}
        log.write_json("/coverage/progress", ns, {"t": t, **progress})

    def _trail(self, k: int, ns: int) -> None:
        broke = np.asarray(self.jumps[self.last_trail : k], dtype=bool).reshape(-1, self.n)
        broke_any: list[bool] = np.any(broke, axis=0).tolist()
        for a, ent in enumerate(self.trails.entities):
            ent.timestamp.FromNanoseconds(ns)
            if broke_any[a]:
                self._new_piece(ent, a)
            ent.lines[-1].points.add(x=self.x[k][a], y=self.y[k][a])
        self.last_trail = k
        self.log.write("/agents/trails", ns, self.trails.SerializeToString())


def _state_rows(ds: xr.Dataset, log: _Log, x: Any, y: Any, th: Any) -> dict[str, list[Any]]:
    """Field -> (T,) rows (each N values) of `/agents/state`, registering its channel."""
    names = str(ds["mode"].attrs.get("flag_meanings", " ".join(MODE_NAMES))).split()
    mode = np.asarray(ds["mode"].values, dtype=int).tolist()
    rows: dict[str, list[Any]] = {"x": x, "y": y, "theta": _finite_rows(th)}
    props = {
        "x": _array("number", "positions x_i [m]"),
        "y": _array("number", "positions y_i [m]"),
        "theta": _array("number", "headings theta_i [rad], wrapped to (-pi, pi]"),
    }
    for name, desc in (
        ("u", "linear velocities u_i [m/s] applied over [t, t + dt)"),
        ("omega", "angular velocities omega_i [rad/s] applied over [t, t + dt)"),
    ):
        if name in ds.variables:
            rows[name], props[name] = _finite_rows(ds[name].values), _array("number", desc)
    rows["mode"] = mode
    rows["mode_name"] = [[names[m] if 0 <= m < len(names) else str(m) for m in r] for r in mode]
    modes = ", ".join(f"{i} {name}" for i, name in enumerate(names))
    props["mode"] = _array("integer", f"modes: {modes}")
    props["mode_name"] = _array("string", "the modes' names")
    rows["nearest_distance"] = _finite_rows(ds["nearest_distance"].values)
    props["nearest_distance"] = _array("number", "distance to the nearest other agent [m]")
    if "jumped" in ds.variables:
        rows["jumped"] = np.asarray(ds["jumped"].values, dtype=int).tolist()
        props["jumped"] = _array(
            "integer", "1 where a supervisor activation moved the agent since the last instant"
        )
    log.json("/agents/state", _schema(TOPICS["/agents/state"], "each agent's state", props))
    return rows


def _pair_rows(ds: xr.Dataset, log: _Log) -> tuple[dict[str, list[int]], list[Any]] | None:
    """(the pair order, (T,) rows of the P distances) of `/pairs/distance`, registering its
    channel; None for a team without pairs."""
    if "pair_distance" not in ds.variables or int(ds.sizes.get("pair", 0)) == 0:
        return None
    order = {
        "pair_i": np.asarray(ds["pair_i"].values, dtype=int).tolist(),
        "pair_j": np.asarray(ds["pair_j"].values, dtype=int).tolist(),
    }
    props = {
        "pair_i": _array("integer", "first agent of each pair"),
        "pair_j": _array("integer", "second agent of each pair (pair_i < pair_j)"),
        "distance": _array("number", "pair distances d_ij [m]"),
    }
    log.json("/pairs/distance", _schema(TOPICS["/pairs/distance"], "pair distances", props))
    return order, _finite_rows(ds["pair_distance"].values)


def _progress_rows(ds: xr.Dataset, log: _Log) -> dict[str, list[Any]]:
    """Field -> (T,) values of `/coverage/progress`, registering its channel."""
    number: Any = ["number", "null"]
    props = {
        "normalized_error": {"type": number, "description": "E(t)/E(0), Eq. (6)"},
        "covered_fraction": {"type": number, "description": "fraction of D with Q >= C*"},
    }
    log.json("/coverage/progress", _schema(TOPICS["/coverage/progress"], "progress", props))
    return {name: _finite_rows(ds[name].values) for name in props}


__all__ = [
    "FORMATS",
    "MCAP_FILE",
    "PACKAGES",
    "TIME_CONVENTION",
    "TOPICS",
    "TRAIL_POINTS",
    "ExportError",
    "ExportSummary",
    "export_run",
    "missing_packages",
    "nanoseconds",
    "trail_instants",
    "write_mcap",
    "write_rrd",
]
