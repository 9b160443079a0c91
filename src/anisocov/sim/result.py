"""Results of a run: an xarray Dataset (NetCDF) and a JSON summary (docs/result-format.md).

Files are written atomically (`io.atomic.write_atomic`: a temporary name in the same directory,
fsync, rename), so an interrupted write never leaves a half-written `result.nc` or
`summary.json`.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import xarray as xr

from .._version import __version__
from ..config.scenario import Scenario
from ..config.toml import dump_toml
from ..io.atomic import PROBE, summary_text, write_atomic
from ..model.control import MODE_NAMES
from ..model.neighbours import nearest_each

if TYPE_CHECKING:
    from ..model.geometry import FloatArray
    from ..model.shapes import Shapes
    from ..world.team import Team
    from .recorder import RunRecord


@dataclass
class RunResult:
    """A finished (or interrupted) run: its dataset and summary."""

    dataset: xr.Dataset
    summary: dict[str, Any]

    frames: xr.Dataset | None = None

    @classmethod
    def from_record(cls, rec: RunRecord) -> RunResult:
        """The result of a run's record (`Simulation.record()`)."""
        ds = build_dataset(rec)
        frames = None
        if rec.frames:
            g = rec.setup.grid
            frames = xr.Dataset(
                {
                    "coverage_frames": (
                        ("frame", "y", "x"),
                        np.array(rec.frames).reshape(-1, g.ny, g.nx),
                        {"units": "1"},
                    )
                },
                coords={"frame_time": (("frame",), np.array(rec.frame_times), {"units": "s"})},
            )
        return cls(ds, build_summary(rec, ds), frames)

    def animation_dataset(self) -> xr.Dataset:
        """The dataset with the animation frames merged in (when the run kept them)."""
        return self.dataset if self.frames is None else xr.merge([self.dataset, self.frames])

    def save(self, outdir: str | Path) -> tuple[Path, Path]:
        """Write result.nc and summary.json into outdir (created if needed), atomically."""
        out = Path(outdir)
        out.mkdir(parents=True, exist_ok=True)
        nc = out / "result.nc"
        js = out / "summary.json"
        write_dataset_atomic(self.dataset, nc)
        write_atomic(js, summary_text(self.summary))
        return nc, js


TIME_UNITS = "s"
"""Units of `time`: seconds of simulated time since the start of the run (docs/result-format.md,
"Time"). A duration, not "seconds since <date>": a run has no calendar date, and a reference
date makes a plain `xarray.open_dataset` decode the axis to dates (so `.sel(time=50.0)` fails).
Files before issue 28 said "seconds since 1970-01-01 00:00:00" (the epoch standing for t = 0)
for the same numbers; `load_result` reads both as float seconds."""

LEGACY_TIME_UNITS = "seconds since 1970-01-01 00:00:00"
"""`time`'s units in result files written before issue 28 (the same seconds)."""

CONVENTIONS = "CF-1.10, ACDD-1.3"
"""The conventions result.nc follows (the `Conventions` global attribute)."""

KEYWORDS = (
    "multi-robot coverage, dynamic coverage, anisotropic sensing, camera footprint, "
    "collision avoidance, unicycle, simulation"
)
"""ACDD `keywords` of every result.nc."""

CREATOR = "anisocov developers"
"""ACDD `creator_name` (the package's authors, as pyproject.toml names them)."""

LIBRARY_COMMAND = "written by anisocov.Simulation"
"""What `history` says made the file when no command line is known (a library caller)."""

MAX_PAIRS_AGENTS = 16
"""pair_distance is recorded for teams up to this size; larger teams get nearest_distance only."""


def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    i, j = np.triu_indices(n, k=1)
    return i, j


def build_dataset(rec: RunRecord) -> xr.Dataset:
    """The labelled Dataset of a run (schema: docs/result-format.md): the trace over time,
    the maps and the obstacles, the team, the axes and the run's attributes."""
    su = rec.setup
    poses = np.array(rec.trace.poses).reshape(-1, rec.n, 3)
    pi, pj, dist, nearest = _distances(rec.n, poses)
    ds = xr.Dataset(
        data_vars={
            **_trace_variables(rec, poses, dist, nearest),
            **_map_variables(rec),
            **_team_variables(su.team),
            **_event_variables(rec),
        },
        coords=_coordinates(rec, pi, pj),
        attrs=_run_attributes(rec, utc_now()),
    )
    if su.c_star_map is not None:  # priorities: the per-cell target (constant C*: the attr)
        ds["c_star"] = (
            ("y", "x"),
            np.asarray(su.c_star_map, dtype=np.float64),
            _attrs("1", "per-cell target coverage level C*(p) (priority map)"),
        )
    if su.shapes is not None:  # only with polygons: datasets without them stay as they were
        ds = ds.assign(polygon_variables(su.shapes))
    describe_variables(ds)
    return ds


STANDARD_NAMES = {
    "pos_x": "projection_x_coordinate",
    "pos_y": "projection_y_coordinate",
    "theta": "platform_yaw_fore_port",
    "u": "platform_surge_rate_fore",
    "omega": "platform_yaw_rate_fore_port",
    "obstacle_x": "projection_x_coordinate",
    "obstacle_y": "projection_y_coordinate",
    "polygon_vertex_x": "projection_x_coordinate",
    "polygon_vertex_y": "projection_y_coordinate",
}
"""CF standard names (CF Standard Name Table v93) of the variables that have one: positions
are coordinates in the plane of the grid's x/y axes (local frame, m); theta is the yaw about
the vertical axis, counter-clockwise (the front moving to the left, "fore_port") from the +x
direction; u is the velocity along the agent's front-to-back axis, positive forward ("surge
rate fore"); omega the yaw rate, counter-clockwise positive. The coverage, error, distance and
parameter variables have no CF standard name and carry none (an invented one is a CF error)."""

CONTENT_TYPES = {
    **dict.fromkeys(("time", "agent", "pair_i", "pair_j", "snapshot_time", "x", "y"),
                    "coordinate"),
    **dict.fromkeys(("mode", "jumped", "in_domain", "polygon_ring_role"),
                    "thematicClassification"),
    **dict.fromkeys(("pos_x", "pos_y", "theta", "u", "omega", "pair_distance",
                     "nearest_distance", "normalized_error", "covered_fraction",
                     "coverage_snapshot", "final_coverage", "activation_time"), "modelResult"),
}  # fmt: skip
"""ACDD `coverage_content_type` (ISO 19115-1 codes) by variable: the simulated quantities are
"modelResult", the classifications (modes, jumps, the domain mask, ring roles)
"thematicClassification", the axes and indices "coordinate"; every other variable (the team's
parameters, obstacles, polygons, C*(p)) is an input of the run, "auxiliaryInformation"."""


def describe_variables(ds: xr.Dataset) -> None:
    """Add each variable's `coverage_content_type` (CONTENT_TYPES) and, where CF has one, its
    `standard_name` (STANDARD_NAMES), in place."""
    for name, var in ds.variables.items():
        var.attrs["coverage_content_type"] = CONTENT_TYPES.get(str(name), "auxiliaryInformation")
        if str(name) in STANDARD_NAMES:
            var.attrs["standard_name"] = STANDARD_NAMES[str(name)]


WRITE_ATTRS = ("date_created", "history")
"""The global attributes that say when (and by which command) a result was made: the only
ones that differ between two makings of the same run."""


def drop_write_attrs(ds: xr.Dataset) -> xr.Dataset:
    """`ds` without WRITE_ATTRS (a shallow copy): what two makings of the same run share, so
    that `xarray.testing.assert_identical` compares the run, not the clock."""
    out = ds.copy()
    out.attrs = {k: v for k, v in ds.attrs.items() if k not in WRITE_ATTRS}
    return out


def utc_now() -> str:
    """The current UTC time as ISO 8601 to the second, e.g. "2026-12-22T12:05:00Z"."""
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _distances(n: int, poses: FloatArray) -> tuple[np.ndarray, np.ndarray, FloatArray, FloatArray]:
    """(pair_i, pair_j, (T, P) pair distances, (T, N) nearest distances) of (T, N, 3) poses:
    every pair up to MAX_PAIRS_AGENTS agents, else the nearest distances only."""
    pi, pj = _pairs(n) if n <= MAX_PAIRS_AGENTS else (np.zeros(0, int), np.zeros(0, int))
    dist = (
        np.hypot(poses[:, pi, 0] - poses[:, pj, 0], poses[:, pi, 1] - poses[:, pj, 1])
        if pi.size
        else np.zeros((poses.shape[0], 0))
    )
    if pi.size or n < 2:
        nearest = np.full((poses.shape[0], n), np.inf)
        for k in range(pi.size):
            nearest[:, pi[k]] = np.minimum(nearest[:, pi[k]], dist[:, k])
            nearest[:, pj[k]] = np.minimum(nearest[:, pj[k]], dist[:, k])
    else:
        nearest = np.array([nearest_each(p[:, :2]) for p in poses]).reshape(-1, n)
    return pi, pj, dist, nearest


def _trace_variables(
    rec: RunRecord, poses: FloatArray, dist: FloatArray, nearest: FloatArray
) -> dict[str, Any]:
    """The variables over time: poses, controls, modes, distances, E/E(0) and the covered
    fraction."""
    tr = rec.trace
    m_attr = {
        "units": "1",
        "flag_values": np.arange(len(MODE_NAMES), dtype=np.int8),
        "flag_meanings": " ".join(MODE_NAMES),
        "long_name": "control mode",
    }
    return {
        "pos_x": (("time", "agent"), poses[:, :, 0], _attrs("m", "agent position x")),
        "pos_y": (("time", "agent"), poses[:, :, 1], _attrs("m", "agent position y")),
        "theta": (("time", "agent"), poses[:, :, 2], _attrs("rad", "agent heading")),
        "u": (
            ("time", "agent"),
            np.array(tr.u).reshape(-1, rec.n),
            _attrs("m s-1", "linear velocity over [t, t + dt)"),
        ),
        "omega": (
            ("time", "agent"),
            np.array(tr.omega).reshape(-1, rec.n),
            _attrs("rad s-1", "angular velocity over [t, t + dt)"),
        ),
        "mode": (
            ("time", "agent"),
            np.array(tr.mode, dtype=np.int8).reshape(-1, rec.n),
            m_attr,
        ),
        "pair_distance": (("time", "pair"), dist, _attrs("m", "distance between two agents")),
        "nearest_distance": (
            ("time", "agent"),
            nearest,
            {"units": "m", "long_name": "distance to the nearest other agent"},
        ),
        "normalized_error": (
            ("time",),
            np.array(tr.normalized_error),
            {"units": "1", "long_name": "E(t)/E(0), Eq. (6)"},
        ),
        "covered_fraction": (
            ("time",),
            np.array(tr.covered_fraction),
            {"units": "1", "long_name": "fraction of D with Q >= C*"},
        ),
    }


def _event_variables(rec: RunRecord) -> dict[str, Any]:
    """The supervisor's activations and which agents it moved at once."""
    tr = rec.trace
    return {
        "activation_time": (
            ("activation",),
            np.array(tr.activations, dtype=float),
            _attrs("s", "time of a supervisor activation"),
        ),
        "jumped": (
            ("time", "agent"),
            np.array(tr.jumped, dtype=np.int8).reshape(-1, rec.n),
            {
                "units": "1",
                "flag_values": np.array([0, 1], dtype=np.int8),
                "flag_meanings": "driven jumped",
                "long_name": "1 where a supervisor activation moved the agent at once since "
                "the previous recorded instant",
            },
        ),
    }


def _map_variables(rec: RunRecord) -> dict[str, Any]:
    """The coverage maps (snapshots, final level), the domain mask and the obstacles."""
    su, g = rec.setup, rec.setup.grid
    snaps = np.array(rec.trace.snapshots).reshape(-1, g.ny, g.nx)
    return {
        "coverage_snapshot": (
            ("snapshot", "y", "x"),
            snaps,
            _attrs("1", "coverage level Q at snapshot_time"),
        ),
        "final_coverage": (
            ("y", "x"),
            rec.q_total.reshape(g.ny, g.nx),
            _attrs("1", "coverage level Q at the final time"),
        ),
        "in_domain": (
            ("y", "x"),
            g.in_domain.astype(np.int8),
            _attrs("1", "1 for cells of D outside every obstacle"),
        ),
        "obstacle_x": (("obstacle",), su.obstacles[:, 0], _attrs("m", "obstacle centre x")),
        "obstacle_y": (("obstacle",), su.obstacles[:, 1], _attrs("m", "obstacle centre y")),
        "obstacle_radius": (("obstacle",), su.obstacles[:, 2], _attrs("m", "obstacle radius")),
        **_team_variables(su.team),
    }


def _coordinates(rec: RunRecord, pi: np.ndarray, pj: np.ndarray) -> dict[str, Any]:
    """time (CF time axis), agent, pair, snapshot and grid coordinates."""
    tr, g = rec.trace, rec.setup.grid
    t_attr = {  # no reference date, no standard_name "time", no axis T: see TIME_UNITS
        "units": TIME_UNITS,
        "long_name": "simulated time since the start of the run",
        "comment": "seconds of simulated time; t = 0 is the run's start (a run has no calendar "
        "date, so none is given)",
    }
    return {
        "time": (("time",), np.array(tr.time), t_attr),
        "agent": (("agent",), np.arange(rec.n, dtype=np.int32), {"long_name": "agent index"}),
        "pair_i": (("pair",), pi.astype(np.int32), {"long_name": "first agent of the pair"}),
        "pair_j": (("pair",), pj.astype(np.int32), {"long_name": "second agent of the pair"}),
        "snapshot_time": (
            ("snapshot",),
            np.array(tr.snapshot_time, dtype=float),
            _attrs("s", "time of the coverage snapshot"),
        ),
        "x": (("x",), g.xs, _axis_attrs("x")),
        "y": (("y",), g.ys, _axis_attrs("y")),
    }


def _run_attributes(rec: RunRecord, created: str) -> dict[str, Any]:
    """The run's global attributes: the discovery attributes (ACDD-1.3: title, summary,
    keywords, id, date_created, creator, source, history with the command and the time
    `created`), scenario text and name, seed, completeness and the numbers a reader needs
    without the scenario (C*, R, r, alpha, beta, dt, ...)."""
    su = rec.setup
    scn = su.scenario
    seed = int(su.seed)
    toml = resolved_scenario_toml(scn, seed)
    digest = hashlib.sha256(f"{__version__}\n{toml}".encode()).hexdigest()[:16]
    return {
        "title": f"anisocov run of scenario '{scn.name}'",
        "summary": (
            f"Simulated dynamic coverage of a {scn.domain.width:g} m x {scn.domain.height:g} m "
            f"domain by {rec.n} unicycle agents with anisotropic (camera-like) sensing and "
            f"collision avoidance (Panagou, Stipanovic, Voulgaris), policy '{su.policy}', "
            f"seed {seed}: agent poses, controls and modes, distances, the normalised coverage "
            f"error E(t)/E(0) and the covered fraction over {rec.steps * rec.dt:g} s of "
            "simulated time, and coverage maps."
        ),
        "keywords": KEYWORDS,
        "Conventions": CONVENTIONS,
        "id": f"anisocov-{digest}",
        "date_created": created,
        "creator_name": CREATOR,
        "creator_type": "group",
        "source": f"anisocov {__version__} simulation",
        "processing_level": "model output",
        "product_version": __version__,
        "standard_name_vocabulary": "CF Standard Name Table v93",
        "time_coverage_duration": f"PT{rec.steps * rec.dt:g}S",
        "time_coverage_resolution": f"PT{scn.simulation.dt:g}S",
        "history": f"{created}: {rec.command or LIBRARY_COMMAND} (anisocov {__version__}, "
        f"scenario '{scn.name}', seed {seed})",
        "scenario": toml,
        "scenario_name": scn.name,
        "seed": int(su.seed),
        "complete": int(rec.complete),
        # where and why a finished run ended ("" while unfinished; -1: the full duration)
        "stop_reason": rec.stop_reason or "",
        "stop_at_covered": -1.0
        if scn.simulation.stop_at_covered is None
        else float(scn.simulation.stop_at_covered),
        "c_star": scn.coverage.c_star,
        "sensing_radius": scn.sensing.radius,
        "safety_radius": scn.avoidance.safety_radius,
        "half_angle": scn.sensing.half_angle,
        "beta": scn.beta,
        "dt": scn.simulation.dt,
        "cell": scn.domain.cell,
        "domain_width": scn.domain.width,
        "domain_height": scn.domain.height,
        "k_av": su.gains.k_av,
        "coverage_law": scn.coverage.law,
        "coverage_memory": su.loop.memory,
        "policy": su.policy,
        "anisocov_version": __version__,
    }


def _team_variables(team: Team) -> dict[str, Any]:
    """Each agent's sensor, gains and limits on the agent dimension (docs/result-format.md):
    the same for every agent unless the scenario has `[[agents.group]]` (docs/mixed.md)."""

    def limit(x: FloatArray) -> FloatArray:
        return np.where(np.isfinite(x), x, np.nan)  # NaN: no limit

    a = ("agent",)
    return {
        "agent_group": (a, team.group.astype(np.int32), _attrs("1", "group of the agent")),
        "agent_sensing_radius": (a, team.radius, _attrs("m", "sensing radius R_i")),
        "agent_half_angle": (a, team.half_angle, _attrs("rad", "half-angle alpha_i")),
        "agent_beta": (a, team.beta, _attrs("rad", "inner cone beta_i of (9), (12)")),
        "agent_k_u": (a, team.k_u, _attrs("1", "k_u of (19a): u_i = k_u a_i1")),
        "agent_k_omega": (a, team.k_omega, _attrs("1", "k_omega of (19b): w_i = k_omega a_i2")),
        "agent_max_speed": (a, limit(team.max_speed), _attrs("m s-1", "|u_i| limit, NaN: none")),
        "agent_max_turn_rate": (
            a,
            limit(team.max_turn_rate),
            _attrs("rad s-1", "|omega_i| limit, NaN: none"),
        ),
    }


def polygon_variables(shapes: Shapes) -> dict[str, tuple[tuple[str, ...], Any, dict[str, Any]]]:
    """The rings of the polygonal domain and obstacles as flat vertex arrays with a ring index
    (docs/result-format.md): polygon_vertex_x/_y/_ring on `polygon_vertex`, and per ring on
    `polygon_ring` its role (0 domain boundary, 1 hole, 2 obstacle) and obstacle index (-1 for
    the domain's rings)."""
    rings = shapes.rings()
    roles = shapes.ring_roles()
    owner: list[int] = []
    for k, p in enumerate(shapes.obstacles):
        owner += [k] * (1 + len(p.interiors))
    owner += [-1] * (len(rings) - len(owner))
    xy = np.vstack(rings) if rings else np.zeros((0, 2))
    ring_of = np.concatenate(
        [np.full(r.shape[0], k, dtype=np.int32) for k, r in enumerate(rings)]
    ) if rings else np.zeros(0, dtype=np.int32)  # fmt: skip
    return {
        "polygon_vertex_x": (("polygon_vertex",), xy[:, 0], _attrs("m", "polygon vertex x")),
        "polygon_vertex_y": (("polygon_vertex",), xy[:, 1], _attrs("m", "polygon vertex y")),
        "polygon_vertex_ring": (
            ("polygon_vertex",),
            ring_of,
            _attrs("1", "ring (index on polygon_ring) of each vertex; a ring closes on itself"),
        ),
        "polygon_ring_role": (
            ("polygon_ring",),
            np.array(roles, dtype=np.int8),
            {
                "units": "1",
                "flag_values": np.array([0, 1, 2], dtype=np.int8),
                "flag_meanings": "domain_boundary hole obstacle",
                "long_name": "what each ring bounds",
            },
        ),
        "polygon_ring_obstacle": (
            ("polygon_ring",),
            np.array(owner, dtype=np.int32),
            _attrs("1", "polygon obstacle a ring belongs to (-1: the domain's rings)"),
        ),
    }


def _attrs(units: str, long_name: str) -> dict[str, str]:
    return {"units": units, "long_name": long_name}


def _axis_attrs(axis: str) -> dict[str, str]:
    """CF attributes of a grid axis: cell-centre coordinates of D in a local frame [m]."""
    return {
        "units": "m",
        "long_name": f"{axis} of the cell centre",
        "standard_name": f"projection_{axis}_coordinate",
        "axis": axis.upper(),
    }


def resolved_scenario_toml(scn: Scenario, seed: int) -> str:
    """The scenario as run: every value, with the seed actually used (`--seed` included)."""
    return dump_toml({**scn.model_dump(mode="json", exclude_none=True), "seed": seed})


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _first_time(ds: xr.Dataset, level: float) -> float | None:
    """First recorded time at which the covered fraction reaches `level` (None if never)."""
    frac = ds["covered_fraction"].values
    hit = np.flatnonzero(frac >= level)
    return float(ds["time"].values[hit[0]]) if hit.size else None


TIME_TO_LEVELS = (0.5, 0.9, 0.99, 0.996)
"""The covered fractions of `time_to_fraction` (with `simulation.stop_at_covered` when set)."""


def _levels(sim: Any) -> list[float]:
    f = sim.stop_at_covered
    return list(TIME_TO_LEVELS) if f is None else sorted({*TIME_TO_LEVELS, float(f)})


def build_summary(rec: RunRecord, ds: xr.Dataset) -> dict[str, Any]:
    """summary.json content (keys listed in docs/result-format.md)."""
    scn = rec.setup.scenario
    s = rec.safety
    mode_counts = np.bincount(
        np.array(rec.trace.mode).ravel().astype(int), minlength=len(MODE_NAMES)
    )
    return {
        "scenario": scn.name,
        "seed": int(rec.setup.seed),
        "complete": bool(rec.complete),
        "t_final": rec.steps * rec.dt,
        "duration_s": scn.simulation.duration,
        "stop_reason": rec.stop_reason,
        "stopped_at_s": rec.steps * rec.dt if rec.complete else None,
        "stop_at_covered": scn.simulation.stop_at_covered,
        "coverage_fraction": rec.n_covered / rec.n_domain,
        "normalized_error": rec.error / rec.e0,
        "coverage_at": {f"{t:g}": v for t, v in sorted(rec.trace.coverage_at.items())},
        "error_at": {f"{t:g}": v for t, v in sorted(rec.trace.error_at.items())},
        "time_to_fraction": {
            f"{level:g}": _first_time(ds, level) for level in _levels(scn.simulation)
        },
        "min_pair_distance": _finite_or_none(s.min_pair_distance),
        "min_obstacle_clearance": _finite_or_none(s.min_obstacle_clearance),
        "steps_below_safety_radius": s.steps_below_safety_radius,
        "steps_inside_obstacle_clearance": s.steps_inside_clearance,
        "steps_outside_domain": s.steps_outside_domain,
        "steps_guard_braked": s.steps_guard_braked,
        "steps_guard_limited": s.steps_guard_limited,
        "steps_speed_limited": s.steps_speed_limited,
        "steps_turn_limited": s.steps_turn_limited,
        "steps_blind_closing": s.steps_blind_closing,
        "avoidance_sign_flips": s.avoidance_sign_flips,
        "supervisor_activations": [float(t) for t in rec.trace.activations],
        "mode_fractions": {
            name: float(c) / max(1, mode_counts.sum())
            for name, c in zip(MODE_NAMES, mode_counts, strict=True)
        },
        "k_av": rec.setup.gains.k_av,
        "coverage_law": scn.coverage.law,
        "coverage_memory": rec.setup.loop.memory,
        "policy": rec.setup.policy,
        "max_speed": scn.policy.max_speed,
        "max_turn_rate": scn.policy.max_turn_rate,
        "path_length_per_agent": float(np.mean(rec.motion.path_length)),
        "jump_length_per_agent": float(np.mean(rec.motion.jump_length)),
        "speed_max": rec.motion.speed_max,
        "speed_mean": float(np.mean(rec.motion.path_length)) / max(rec.steps * rec.dt, 1e-300),
        "turn_rate_max": rec.motion.turn_rate_max,
        "wall_time_s": rec.wall_time,
        "steps": rec.steps,
        "kernel": rec.kernel,
        "anisocov_version": __version__,
        **({} if rec.network is None else {"network": _network_summary(rec)}),
    }


def _network_summary(rec: RunRecord) -> dict[str, float]:
    """Under `[network]` (docs/network.md): the memory's counters and bytes_per_agent_second,
    the bytes sent (a message counted once, a broadcast) per agent and simulated second."""
    assert rec.network is not None
    span = max(rec.steps * rec.dt, 1e-300)
    return {**rec.network, "bytes_per_agent_second": rec.network["bytes_sent"] / rec.n / span}


def write_dataset_atomic(ds: xr.Dataset, path: Path) -> None:
    """Write a Dataset as NetCDF-4 (zlib-compressed), atomically (`io.atomic.write_atomic`)."""
    # no variable has missing data: no _FillValue (CF forbids one on coordinate variables)
    enc: dict[str, dict[str, Any]] = {str(name): {"_FillValue": None} for name in ds.variables}
    for name, var in ds.data_vars.items():
        if var.size > 0 and var.dtype.kind in "fi":
            enc[str(name)].update(zlib=True, complevel=4)
    write_atomic(
        path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=enc)
    )


def probe_problem(rec: RunRecord, out: Path) -> str | None:
    """Why the result of a run could not be stored in the directory `out`, or None when it can:
    writes the result of the record at hand (every attribute of the final file) under the
    name `PROBE` and removes it again. The message says what to change."""
    nc, js = out / f"{PROBE}.nc", out / f"{PROBE}.json"
    try:
        ds = build_dataset(rec)
        write_dataset_atomic(ds, nc)
        write_atomic(js, summary_text(build_summary(rec, ds)))
    except OSError as err:
        return f"--out {out} is not writable: {err.strerror or err}"
    except Exception as err:  # netCDF4 raises TypeError/ValueError/RuntimeError on values
        return f"the result of this run could not be stored: {type(err).__name__}: {err}"
    finally:
        for p in (nc, js):
            with contextlib.suppress(OSError):  # none there, or no directory at all
                p.unlink()
    return None


def load_result(path: str | Path) -> xr.Dataset:
    """Read a result.nc (or the directory holding it) fully into memory."""
    p = Path(path)
    if p.is_dir():
        p = p / "result.nc"
    with xr.open_dataset(p, engine="netcdf4", decode_times=False) as ds:
        return ds.load()
