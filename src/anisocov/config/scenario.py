"""Scenario files: a validated description of one experiment (TOML).

A scenario holds every number of a run. The built-in `paper` scenario carries the values of the
paper's Sec. VI and documented choices for those the paper leaves open (see
`scenarios/paper.toml`, which explains every key). Files are validated at load time: unknown keys
are rejected with a "did you mean" suggestion, and out-of-range values name the field, the value
and the allowed range. `--set key=value` overrides use dotted keys (``coverage.k_u=1.0``).
The planned work of a run (time steps, recorded values, coverage maps kept) is checked against
the scenario's `[limits]` (`check_run_limits`), so a typo cannot start a run that never ends.
"""

from __future__ import annotations

import copy
import difflib
import json
import math
import os
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .registry import SensorKind, sensor_kind

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


MAX_CELLS = 400_000_000
"""Largest grid accepted (Q alone then takes 3.2 GB; sample indices are int32)."""

MAX_SCENARIO_BYTES = 16 * 2**20
"""Largest scenario file read (16 MiB; the built-in ones have a few kB): a bound on what the
TOML parser is given, which holds before any `[limits]` of the file is known."""

_STEP_TOL = 1e-9
"""duration / dt may differ from a whole number by this fraction of it (float noise)."""


KernelChoice = Literal["auto", "numpy", "numba"]
"""`simulation.kernel`: the coverage engine (`sim.engine.make_engine`); auto: numba when it is
installed."""


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message says what is wrong and what is allowed."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


Vertices = tuple[tuple[float, float], ...]
"""A polygon as a vertex list [[x, y], ...] in order around it (closing vertex optional)."""


class DomainConfig(_Section):
    """The grid rectangle [0, width] x [0, height]; D is the rectangle, or the polygon of
    `boundary` / `geojson` inside it, minus `holes` (docs/shapes.md)."""

    width: float = Field(15.0, gt=0, le=1e5, description="domain width [m]")
    height: float = Field(15.0, gt=0, le=1e5, description="domain height [m]")
    cell: float = Field(0.1, gt=0, description="grid cell side [m]")
    boundary: Vertices | None = Field(
        None, description="polygonal domain boundary [[x, y], ...]; none: the rectangle"
    )
    holes: tuple[Vertices, ...] = Field((), description="holes in D (vertex lists) [m]")
    geojson: str | None = Field(
        None,
        description="GeoJSON file of the domain polygon and obstacle/building footprints "
        "(relative to the scenario file)",
    )

    @model_validator(mode="after")
    def _cells_fit(self) -> DomainConfig:
        for name, size in (("width", self.width), ("height", self.height)):
            n = size / self.cell
            if abs(n - round(n)) > 1e-6 or round(n) < 1:
                raise ValueError(
                    f"domain.{name} = {size} must be a whole multiple of domain.cell = {self.cell}"
                )
        cells = (self.width / self.cell) * (self.height / self.cell)
        if cells > MAX_CELLS:
            raise ValueError(
                f"domain.cell = {self.cell} gives {cells:.3g} grid cells; at most "
                f"{MAX_CELLS:,} are allowed (use a larger domain.cell)"
            )
        return self


class Obstacle(_Section):
    """A known circular obstacle."""

    x: float
    y: float
    radius: float = Field(gt=0)


class ObstaclesConfig(_Section):
    """Known static circular obstacles, avoided like neighbours with u_j = 0 (SPEC §4)."""

    clearance: float = Field(1.0, gt=0, description="safety distance to an obstacle surface [m]")
    avoid_band: float = Field(
        1.5,
        gt=0,
        description="obstacles enter the avoidance law (7) within clearance + this of their "
        "surface (their 'R') [m]",
    )
    circles: tuple[Obstacle, ...] = ()
    polygons: tuple[Vertices, ...] = Field(
        (), description="polygonal obstacles, each a vertex list [[x, y], ...] [m]"
    )
    random_count: int = Field(0, ge=0, description="extra obstacles placed by the seed")
    random_radius: float = Field(1.0, gt=0, description="radius of seeded obstacles [m]")


class AgentGroup(_Section):
    """One group of a mixed team (`[[agents.group]]`, docs/mixed.md): `count` agents whose
    sensor, gains and limits differ from the scenario-wide ones; an absent key takes the
    scenario-wide value ([sensing], [coverage], [policy])."""

    count: int = Field(ge=1, le=100_000, description="agents in this group")
    radius: float | None = Field(None, gt=0, le=1e4, description="R_i [m]; default sensing.radius")
    half_angle: float | None = Field(
        None, description="alpha_i [rad] in (0, pi/2); default sensing.half_angle"
    )
    k_u: float | None = Field(None, gt=0, le=1e6, description="k_u of (19a); default coverage.k_u")
    k_omega: float | None = Field(
        None, gt=0, le=1e6, description="k_omega of (19b); default coverage.k_omega"
    )
    max_speed: float | None = Field(
        None, gt=0, description="|u_i| limit [m/s]; default policy.max_speed"
    )
    max_turn_rate: float | None = Field(
        None, gt=0, description="|omega_i| limit [rad/s]; default policy.max_turn_rate"
    )

    @field_validator("half_angle")
    @classmethod
    def _alpha(cls, v: float | None) -> float | None:
        if v is not None and not 0 < v < math.pi / 2:
            raise ValueError(f"must be in (0, pi/2) = (0, {math.pi / 2:.6f}), got {v}")
        return v


class OcclusionConfig(_Section):
    """Occlusion of the cameras by obstacles (issue 13, docs/occlusion.md): S^vis = S vis."""

    enabled: bool | None = Field(
        None,
        description="occlusion on/off; unset: on when the scenario has obstacles",
    )
    softness: float = Field(
        0.2,
        ge=0,
        le=1e3,
        description="width w of the visibility kernel's penumbra [m]; 0: hard visibility",
    )


class AgentsConfig(_Section):
    """The team: how many agents and where they start."""

    count: int = Field(4, ge=1, le=100_000)
    group: tuple[AgentGroup, ...] = Field(
        (), description="mixed team: groups of agents with their own sensor, gains and limits "
        "(numbered group by group; the counts add up to agents.count); empty: all alike"
    )  # fmt: skip
    poses: tuple[tuple[float, float, float], ...] = Field(
        (), description="explicit initial poses [x, y, theta]; empty = random from the seed"
    )
    start_margin: float = Field(1.0, ge=0, description="random starts keep this far from walls [m]")
    start_separation: float = Field(
        6.0, gt=0, description="random starts are at least this far apart [m]"
    )


class SensingConfig(_Section):
    """Forward sector SF_i (Sec. II)."""

    radius: float = Field(6.0, gt=0, le=1e4, description="R: sensing and detection radius [m]")
    half_angle: float = Field(math.pi / 6, description="alpha [rad], in (0, pi/2)")

    @field_validator("half_angle")
    @classmethod
    def _alpha(cls, v: float) -> float:
        if not 0 < v < math.pi / 2:
            raise ValueError(f"must be in (0, pi/2) = (0, {math.pi / 2:.6f}), got {v}")
        return v


class CoverageConfig(_Section):
    """Coverage functional and local coverage law (Sec. III)."""

    c_star: float = Field(1.0, gt=0, le=1e6, description="C*: satisfactory coverage level")
    k_u: float = Field(0.535, gt=0, le=1e6, description="k_u^cov of (19a)")
    k_omega: float = Field(0.05, gt=0, le=1e6, description="k_omega^cov of (19b)")
    law: Literal["ascent", "printed"] = "ascent"
    memory: Literal["shared", "own"] = "shared"


class PriorityPreset(_Section):
    """One named preset of a priority map (`priority.py`): what it adds to or sets in C*(p).

    gaussian: x, y, sigma, peak; ramp: axis, start, end, rise; band: axis, start, end, level;
    zone: level and a rectangle x0, y0, x1, y1 or a circle x, y, radius.
    """

    kind: Literal["gaussian", "ramp", "band", "zone"]
    x: float | None = None
    y: float | None = None
    sigma: float | None = Field(None, gt=0)
    peak: float | None = None
    axis: Literal["x", "y"] | None = None
    start: float | None = None
    end: float | None = None
    rise: float | None = None
    level: float | None = Field(None, ge=0)
    x0: float | None = None
    y0: float | None = None
    x1: float | None = None
    y1: float | None = None
    radius: float | None = Field(None, gt=0)

    @model_validator(mode="after")
    def _keys_of_kind(self) -> PriorityPreset:
        rect = ("x0", "y0", "x1", "y1")
        need = {
            "gaussian": ("x", "y", "sigma", "peak"),
            "ramp": ("axis", "start", "end", "rise"),
            "band": ("axis", "start", "end", "level"),
            "zone": ("level",) + (("x", "y", "radius") if self.radius is not None else rect),
        }[self.kind]
        given = {k for k in type(self).model_fields if k != "kind" and getattr(self, k) is not None}
        missing = [k for k in need if k not in given]
        extra = sorted(given - set(need))
        if missing or extra:
            what = f"needs {', '.join(need)}"
            if self.kind == "zone":
                what = "needs level and either x0, y0, x1, y1 (a rectangle) or x, y, radius"
            wrong = f"; missing {', '.join(missing)}" if missing else ""
            wrong += f"; {', '.join(extra)} not allowed here" if extra else ""
            raise ValueError(f"a '{self.kind}' priority preset {what}{wrong}")
        if self.kind in ("ramp", "band") and not self.start < self.end:  # type: ignore[operator]
            raise ValueError(
                f"a '{self.kind}' priority preset needs start < end, got {self.start}, {self.end}"
            )
        if (
            self.kind == "zone"
            and self.radius is None
            and not (
                self.x0 < self.x1 and self.y0 < self.y1  # type: ignore[operator]
            )
        ):
            raise ValueError(
                f"a 'zone' rectangle needs x0 < x1 and y0 < y1, got ({self.x0}, {self.y0}, "
                f"{self.x1}, {self.y1})"
            )
        return self


MAP_SUFFIXES = (".png", ".npy", ".nc", ".nc4", ".netcdf")
"""The kinds of priority map file: an image, a NumPy array, NetCDF (docs/priority.md)."""


class PriorityConfig(_Section):
    """Per-cell targets C*(p) (`priority.py`, docs/priority.md): presets or an array file.
    Neither given: the constant coverage.c_star (the paper)."""

    presets: tuple[PriorityPreset, ...] = Field(
        (), description="named presets applied in order to `base`"
    )
    base: float | None = Field(
        None, ge=0, description="background level of the presets; default coverage.c_star"
    )
    file: str | None = Field(None, description="a .png, .npy or .nc map resampled to the grid")
    variable: str | None = Field(
        None, description="NetCDF variable; default c_star or the only 2-D one"
    )
    low: float = Field(0.0, ge=0, description="C* of a black image pixel")
    high: float | None = Field(
        None, ge=0, description="C* of a white image pixel; default coverage.c_star"
    )

    @model_validator(mode="after")
    def _one_source(self) -> PriorityConfig:
        if self.file is not None and self.presets:
            raise ValueError("give priority.file or priority.presets, not both")
        if self.base is not None and not self.presets:
            raise ValueError("priority.base is the background of priority.presets; give presets")
        if self.file is None:
            for k in ("variable", "high"):
                if getattr(self, k) is not None:
                    raise ValueError(f"priority.{k} applies to priority.file; give a file")
        else:  # the kind and the file's presence; its contents are read by world.priority
            suffix = Path(self.file).suffix.lower()
            if suffix not in MAP_SUFFIXES:
                raise ValueError(
                    f"priority.file = '{self.file}': unknown kind of file '{suffix}'; allowed: "
                    f"{', '.join(MAP_SUFFIXES)}"
                )
            if not os.path.exists(self.file):
                raise ValueError(f"priority.file = '{self.file}' does not exist")
        return self


MIN_SUBSTEP = 1e-3
"""Smallest `avoidance.max_substep` [m]: an agent at k_av = 35 m/s with dt = 0.05 s then takes
at most 1,750 sub-steps a step (a smaller value let one step take longer than any run:
1e-300 m hung step 1)."""


class AvoidanceConfig(_Section):
    """Conical avoidance and the avoidance law (Sec. IV)."""

    safety_radius: float = Field(3.0, gt=0, description="r: safety radius [m], r < R")
    beta: float | None = Field(None, description="beta [rad] in (0, alpha); default alpha/2")
    k_av: float | None = Field(
        None, gt=0, description="k_av; default = k_av_margin x the bound of Theorem 2"
    )
    k_av_margin: float = Field(1.01, gt=1.0, description="factor above the Theorem 2 bound")
    omega_max: float = Field(
        2.0, gt=0, description="saturation of omega_av (32) where its denominator is ~0 [rad/s]"
    )
    inside_safety: Literal["printed", "saturate"] = Field(
        "saturate",
        description="d <= r: 'saturate' = maximal danger (push away), 'printed' = v = 0 (Eq. (7))",
    )
    sign: Literal["sgn", "smooth"] = Field(
        "sgn", description="sign function of (22): 'sgn' (paper) or 'smooth' (tanh, no chatter)"
    )
    sign_width: float = Field(
        0.1, gt=0, le=1, description="width of the smooth sign on the normalised sum"
    )
    max_substep: float = Field(
        0.25,
        ge=MIN_SUBSTEP,
        description="largest displacement per integration sub-step [m], at least 1 mm",
    )


class SupervisorConfig(_Section):
    """Global coverage strategy (Sec. V)."""

    enabled: bool = True
    check_period: float = Field(10.0, gt=0, description="t_k - t_(k-1) [s]")
    stall_rate: float = Field(
        2.5e-3, ge=0, description="fire when |d(E/E0)/dt| < this [1/s] and E != 0"
    )
    mu1: float = Field(1.0, gt=0, description="weight of distance in (23) [1/m]")
    mu2: float = Field(1.0, gt=0, description="weight of uncoveredness in (23)")
    exclusion: float | None = Field(
        None,
        gt=0,
        description="waypoints keep this far from other agents/waypoints; default (r + R)/2",
    )
    standoff: float | None = Field(
        None, ge=0, description="agent is placed this far behind the target cell [m]; default R/2"
    )
    wall_margin: float = Field(0.5, ge=0, description="waypoints keep this far from walls [m]")
    transit: Literal["jump", "simulate"] = "jump"
    transit_speed: float = Field(1.0, gt=0, description="speed of simulated transit [m/s]")
    headings: int = Field(16, ge=1, description="candidate headings tried at a waypoint")


class SafetyConfig(_Section):
    """Safety beyond the paper's continuous-time argument (docs/safety.md)."""

    guard: bool = Field(
        True,
        description="discrete-time guard: scale u so no pair gets within r, no agent within an "
        "obstacle's clearance or out of D (needs short-range omnidirectional proximity)",
    )
    ring_radius: float = Field(
        0.0,
        ge=0,
        description="optional proximity ring [m]: agents closer than this are avoided even "
        "outside S_i, as if in the central cone; 0 = off (the paper's sensing)",
    )


class FreezeFault(_Section):
    """Actuator failure: agent `agent` stops (u = omega = 0) from time `time` on."""

    agent: int = Field(ge=0)
    time: float = Field(ge=0, description="[s]")


class FaultsConfig(_Section):
    """Faults a deployment meets: stopped agents and noisy pose estimates."""

    freeze: tuple[FreezeFault, ...] = ()
    pose_noise_xy: float = Field(
        0.0, ge=0, le=10, description="std of Gaussian noise on perceived positions [m]"
    )
    pose_noise_theta: float = Field(
        0.0, ge=0, le=3.2, description="std of Gaussian noise on perceived headings [rad]"
    )


class SimulationConfig(_Section):
    """Time integration and recording."""

    duration: float = Field(600.0, gt=0, description="final time [s]")
    dt: float = Field(0.05, gt=0, description="time step [s]")
    record_every: int = Field(1, ge=1, description="record the state every this many steps")
    snapshot_times: tuple[float, ...] = Field(
        (0, 5, 10, 15, 20, 25, 30, 50, 70, 90, 100, 150, 200, 400, 600),
        description="instants of coverage snapshots (Fig. 5) [s]",
    )
    kernel: KernelChoice = Field(
        "auto", description="footprint kernels: compiled (numba) when installed, or NumPy"
    )
    checkpoints: tuple[float, ...] = Field(
        (50, 100, 200, 300, 400, 500, 600), description="instants reported in coverage_at [s]"
    )

    @model_validator(mode="after")
    def _times(self) -> SimulationConfig:
        if self.dt > self.duration:
            raise ValueError(f"simulation.dt = {self.dt} must not exceed duration {self.duration}")
        n = self.duration / self.dt
        if math.isfinite(n) and n < 2**53 and abs(n - round(n)) > _STEP_TOL * n:
            lo, hi = math.floor(n) * self.dt, math.ceil(n) * self.dt
            raise ValueError(
                f"simulation.duration = {self.duration} is not a whole number of steps of "
                f"simulation.dt = {self.dt} ({n:.6g} steps); use a multiple of dt, "
                f"e.g. {lo:.10g} or {hi:.10g}"
            )
        for name in ("snapshot_times", "checkpoints"):
            for t in getattr(self, name):
                if t < 0:
                    raise ValueError(f"simulation.{name} must be >= 0, got {t}")
        return self


class LimitsConfig(_Section):
    """Bounds on the planned work of one run, checked when the scenario is validated
    (`check_run_limits`). They catch typos such as `dt = 1e-300` before a run that would never
    end or fill the memory; raise them deliberately for a long study."""

    max_steps: int = Field(
        10_000_000, ge=1, le=10**12, description="time steps per run: duration / dt"
    )
    max_records: int = Field(
        50_000_000,
        ge=1,
        le=10**12,
        description="recorded values per run: recorded instants (steps / record_every) x agents",
    )
    max_snapshot_cells: int = Field(
        500_000_000,
        ge=1,
        le=10**12,
        description="coverage maps kept per run: snapshots (and --animate frames) x grid cells",
    )
    max_map_cells: int = Field(
        25_000_000,
        ge=1,
        le=MAX_CELLS,
        description="cells of a priority.file map (image pixels, array or NetCDF variable "
        "elements), read from its header before the map is read",
    )
    max_geojson_bytes: int = Field(
        50_000_000, ge=1, le=10**10, description="size of the domain.geojson file [bytes]"
    )
    max_vertices: int = Field(
        250_000,
        ge=3,
        le=10**8,
        description="vertices of all polygons: domain.boundary, holes, obstacles.polygons and "
        "the GeoJSON's",
    )
    max_features: int = Field(
        10_000,
        ge=1,
        le=10**7,
        description="polygons of the domain.geojson file (each part of a MultiPolygon counts)",
    )


class PolicyConfig(_Section):
    """The controller the loop hosts (src/anisocov/policies) and the limits every policy obeys.

    `[policy.<name>]` tables hold each policy's options (e.g. `[policy.lawnmower]`); a
    scenario may carry several, and only the chosen policy's table is used, so one file can be
    compared across policies (`anisocov compare`)."""

    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False)

    name: str = Field(
        "paper", description="policy: paper, printed, lawnmower, cvt, isotropic, random, ours, "
        "learned, or 'module:Class'"
    )  # fmt: skip
    max_speed: float | None = Field(
        None, gt=0, description="|u| limit applied to every policy's output [m/s]; none: no limit"
    )
    max_turn_rate: float | None = Field(
        None, gt=0, description="|omega| limit applied to every policy's output [rad/s]"
    )

    @model_validator(mode="after")
    def _known(self) -> PolicyConfig:
        from .registry import BUILTIN, PolicyError, check_model, check_name, check_options

        try:
            check_name(self.name)
        except PolicyError as err:
            raise ValueError(f"policy.name: {err}") from None
        fixed = sorted(type(self).model_fields)
        for key, table in (self.model_extra or {}).items():
            if key not in BUILTIN and key != self.name:
                guess = difflib.get_close_matches(key, [*fixed, *BUILTIN], n=1)
                hint = f"; did you mean '{guess[0]}'?" if guess else ""
                raise ValueError(
                    f"unknown key 'policy.{key}'{hint} (allowed here: {', '.join(fixed)}, or an "
                    f"options table named after a policy: {', '.join(BUILTIN)})"
                )
            if not isinstance(table, dict):
                raise ValueError(f"policy.{key} must be a table of options (got {_short(table)})")
            try:
                check_options(key, table)
            except PolicyError as err:
                raise ValueError(str(err)) from None
        if self.name == "learned":  # the model must be named, and a file must exist
            try:
                check_model(str(self.options_for("learned").get("model", "")))
            except PolicyError as err:
                raise ValueError(str(err)) from None
        return self

    def options_for(self, name: str) -> dict[str, Any]:
        """The `[policy.<name>]` table as written ({} when absent)."""
        table = (self.model_extra or {}).get(name, {})
        return dict(table)


def check_kernel_for_sensor(scn: Scenario, sensor: SensorKind) -> None:
    """ValueError when `simulation.kernel = 'numba'` meets a coverage sensor it cannot compile
    (anything but the sector: the disc runs on the NumPy engine)."""
    if scn.simulation.kernel == "numba" and sensor != "sector":
        raise ValueError(
            f"simulation.kernel = 'numba' compiles the sector footprint only; policy "
            f"'{scn.policy.name}' deposits coverage with a {SENSOR_CLASS[sensor]}, "
            "which runs on the NumPy engine: use simulation.kernel = 'auto' or 'numpy'"
        )


SENSOR_CLASS = {"sector": "Footprint", "disc": "DiscFootprint"}
"""The class of each sensor kind (model.sensing, model.sensing_disc), as messages name it."""


class Scenario(_Section):
    """One experiment. Every section has defaults: the paper's Sec. VI set-up."""

    name: str = "paper"
    description: str = ""
    seed: int = Field(0, ge=0)
    domain: DomainConfig = DomainConfig()
    agents: AgentsConfig = AgentsConfig()
    sensing: SensingConfig = SensingConfig()
    coverage: CoverageConfig = CoverageConfig()
    priority: PriorityConfig = PriorityConfig()
    avoidance: AvoidanceConfig = AvoidanceConfig()
    supervisor: SupervisorConfig = SupervisorConfig()
    obstacles: ObstaclesConfig = ObstaclesConfig()
    occlusion: OcclusionConfig = OcclusionConfig()
    safety: SafetyConfig = SafetyConfig()
    faults: FaultsConfig = FaultsConfig()
    simulation: SimulationConfig = SimulationConfig()
    limits: LimitsConfig = LimitsConfig()
    policy: PolicyConfig = PolicyConfig()

    @model_validator(mode="after")
    def _cross(self) -> Scenario:
        big_r, r = self.sensing.radius, self.avoidance.safety_radius
        if not r < big_r:
            raise ValueError(
                f"avoidance.safety_radius r = {r} must be smaller than sensing.radius R = {big_r}"
            )
        b = self.avoidance.beta
        if b is not None and not 0 < b < self.sensing.half_angle:
            raise ValueError(
                f"avoidance.beta = {b} must be in (0, sensing.half_angle = "
                f"{self.sensing.half_angle:.6f})"
            )
        self._check_groups()
        for k, fault in enumerate(self.faults.freeze):
            if fault.agent >= self.agents.count:
                raise ValueError(
                    f"faults.freeze[{k}].agent = {fault.agent} does not exist: agents are "
                    f"0..{self.agents.count - 1}"
                )
        w, h = self.domain.width, self.domain.height
        for k, o in enumerate(self.obstacles.circles):
            # distance from the centre to the rectangle D; >= radius: no area of D is covered
            gap = math.hypot(max(-o.x, 0.0, o.x - w), max(-o.y, 0.0, o.y - h))
            if gap >= o.radius:
                raise ValueError(
                    f"obstacles.circles[{k}] = (x {o.x}, y {o.y}, radius {o.radius}) lies entirely "
                    f"outside the domain [0, {w}] x [0, {h}]; an obstacle must overlap D"
                )
        poses = self.agents.poses
        if poses and len(poses) != self.agents.count:
            raise ValueError(
                f"agents.poses has {len(poses)} entries but agents.count = {self.agents.count}"
            )
        for k, (x, y, _) in enumerate(poses):
            if not (0 < x < w and 0 < y < h):
                raise ValueError(
                    f"agents.poses[{k}] = ({x}, {y}) is outside the domain (0, {w}) x (0, {h})"
                )
            for o_idx, o in enumerate(self.obstacles.circles):
                gap = math.hypot(x - o.x, y - o.y) - o.radius
                if gap <= self.obstacles.clearance:
                    raise ValueError(
                        f"agents.poses[{k}] = ({x}, {y}) is within obstacles.clearance = "
                        f"{self.obstacles.clearance} of obstacles.circles[{o_idx}] "
                        f"(gap {gap:.3f} m)"
                    )
        for a in range(len(poses)):
            for b_ in range(a + 1, len(poses)):
                dist = math.hypot(poses[a][0] - poses[b_][0], poses[a][1] - poses[b_][1])
                if dist <= r:
                    raise ValueError(
                        f"agents.poses[{a}] and agents.poses[{b_}] are {dist:.3f} m apart; "
                        f"they must start more than avoidance.safety_radius r = {r} apart"
                    )
        return self

    def _check_groups(self) -> None:
        """`[[agents.group]]` (docs/mixed.md): the counts add up to agents.count, and each
        group's sensor obeys the global ranges (r < R_k; an explicit beta < alpha_k)."""
        groups = self.agents.group
        if not groups:
            return
        total = sum(g.count for g in groups)
        if total != self.agents.count:
            counts = " + ".join(str(g.count) for g in groups)
            raise ValueError(
                f"agents.group counts add up to {counts} = {total} but agents.count = "
                f"{self.agents.count}; they must be equal"
            )
        r, b = self.avoidance.safety_radius, self.avoidance.beta
        for k, g in enumerate(groups):
            big_r = self.sensing.radius if g.radius is None else g.radius
            alpha = self.sensing.half_angle if g.half_angle is None else g.half_angle
            if not r < big_r:
                raise ValueError(
                    f"agents.group[{k}].radius R = {big_r} must be larger than "
                    f"avoidance.safety_radius r = {r}"
                )
            if b is not None and not b < alpha:
                raise ValueError(
                    f"avoidance.beta = {b} must be smaller than agents.group[{k}].half_angle = "
                    f"{alpha:.6f} (beta is common; unset, it is alpha_i / 2 for each agent)"
                )

    @model_validator(mode="after")
    def _shapes(self) -> Scenario:
        """Polygonal geometry (docs/shapes.md): valid polygons, inside the grid rectangle,
        obstacles overlapping D, explicit starts inside D and clear of polygons."""
        if not _has_shapes(self):
            return self
        from ..model.shapes import ShapeError, check_circles, check_starts
        from .geojson import scenario_shapes

        try:
            shapes = scenario_shapes(self)
            if shapes is not None:
                check_circles(shapes, [(o.x, o.y, o.radius) for o in self.obstacles.circles])
                check_starts(shapes, self.agents.poses, self.obstacles.clearance)
        except ShapeError as err:
            raise ValueError(str(err)) from None
        return self

    @model_validator(mode="after")
    def _kernel_for_the_sensor(self) -> Scenario:
        """simulation.kernel = 'numba' with a built-in policy whose sensor is not the sector (a
        user policy's sensor is checked when it is imported: `policies.resolve`)."""
        kind = sensor_kind(self.policy.name)
        if kind is not None:
            check_kernel_for_sensor(self, kind)
        return self

    @model_validator(mode="after")
    def _bounded_work(self) -> Scenario:
        _planned_work(self, None)
        return self

    @property
    def beta(self) -> float:
        """beta, defaulting to alpha / 2 (the paper does not give it)."""
        return (
            self.avoidance.beta if self.avoidance.beta is not None else self.sensing.half_angle / 2
        )

    @property
    def exclusion(self) -> float:
        """Waypoint exclusion distance: the scenario's, or (r + R)/2 (Sec. V: "the safe distance",
        with room for the step that follows the jump)."""
        ex = self.supervisor.exclusion
        return ex if ex is not None else (self.avoidance.safety_radius + self.sensing.radius) / 2

    @property
    def standoff(self) -> float:
        sup = self.supervisor
        return sup.standoff if sup.standoff is not None else self.sensing.radius / 2

    def to_toml(self) -> str:
        """The full scenario (every value, defaults included) as TOML text."""
        return dump_toml(self.model_dump(mode="json", exclude_none=True))


def _has_shapes(scn: Scenario) -> bool:
    """Does the scenario give polygonal geometry (else: the rectangle and circles of today)?"""
    d = scn.domain
    return (
        d.boundary is not None
        or bool(d.holes)
        or d.geojson is not None
        or bool(scn.obstacles.polygons)
    )


# ------------------------------------------------------------------------ bounded work


@dataclass(frozen=True, slots=True)
class RunWork:
    """The planned work of one run, as bounded by the scenario's `[limits]`.

    steps: time steps (duration / dt); records: recorded values (recorded instants x agents);
    snapshot_cells: coverage maps kept in memory (snapshots + animation frames) x grid cells;
    cells: grid cells (capped at MAX_CELLS).
    """

    steps: int
    records: int
    snapshot_cells: int
    cells: int


def _planned_work(scn: Scenario, frame_interval: float | None) -> RunWork:
    """RunWork of `scn`; ValueError naming the key, the value and the limit when over one."""
    sim, lim = scn.simulation, scn.limits
    steps_f = sim.duration / sim.dt
    if not steps_f <= lim.max_steps:
        raise ValueError(
            f"simulation.duration = {sim.duration:g} at simulation.dt = {sim.dt:g} is "
            f"{steps_f:.3g} time steps; allowed: 1 to limits.max_steps = {lim.max_steps:,} "
            "(a larger dt, a shorter duration, or raise limits.max_steps)"
        )
    steps = max(1, round(steps_f))  # as the simulation counts them
    instants = steps // sim.record_every + 1
    records = instants * scn.agents.count
    if records > lim.max_records:
        raise ValueError(
            f"simulation.record_every = {sim.record_every} records {records:,} values "
            f"({instants:,} instants x {scn.agents.count} agents); allowed: at most "
            f"limits.max_records = {lim.max_records:,} (a larger record_every, or raise "
            "limits.max_records)"
        )
    dom = scn.domain
    cells = round(dom.width / dom.cell) * round(dom.height / dom.cell)
    snaps = len({round(t / sim.dt) for t in sim.snapshot_times if t / sim.dt <= steps + 0.5})
    frames = 0
    if frame_interval is not None:
        frames = steps // max(1, round(frame_interval / sim.dt)) + 1
    kept = (snaps + frames) * cells
    if kept > lim.max_snapshot_cells:
        what = f"{snaps} snapshots" + (f" + {frames} animation frames" if frames else "")
        raise ValueError(
            f"simulation.snapshot_times: {what} of {cells:,} grid cells keep {kept:,} cells; "
            f"allowed: at most limits.max_snapshot_cells = {lim.max_snapshot_cells:,} (fewer "
            "snapshot_times, a larger domain.cell, or raise limits.max_snapshot_cells)"
        )
    return RunWork(steps, records, kept, cells)


def check_run_limits(scn: Scenario, frame_interval: float | None = None) -> RunWork:
    """The planned work of one run, checked against `scn.limits`; raises ScenarioError (one
    line naming the key, the value and the allowed range) when over a limit.

    Every validated Scenario already passed this check without animation frames; call it to
    learn the work of a run (a sweep adds up `steps`) or with the `frame_interval` [s] of an
    animation, whose frames count with the snapshots.
    """
    try:
        return _planned_work(scn, frame_interval)
    except ValueError as err:
        raise ScenarioError(str(err)) from None


# ----------------------------------------------------------------------------- loading


_MAX_ERRORS = 5  # a message lists this many problems, then says how many more there are


def _loc_str(loc: tuple[Any, ...] | list[Any]) -> str:
    """A location as a dotted path: ('agents', 'poses', 0, 2) -> 'agents.poses[0][2]'.

    Keys that are not plain words are quoted (so the path stays on one line)."""
    out = ""
    for p in loc:
        if isinstance(p, int):
            out += f"[{p}]"
            continue
        s = str(p)
        key = s if s and all(c.isalnum() or c in "_-" for c in s) and s.isascii() else repr(s)
        out += f".{key}" if out else key
    return out


def _short(value: Any, limit: int = 80) -> str:
    """repr of a value, cut to `limit` characters; TOML spelling for booleans."""
    text = ("true" if value else "false") if isinstance(value, bool) else repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _submodel(ann: Any) -> type[BaseModel] | None:
    """The model class inside an annotation (`CoverageConfig`, `tuple[Obstacle, ...]`), if any."""
    try:
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            return ann
    except TypeError:  # parametrised generics such as tuple[float, ...]
        pass
    for arg in getattr(ann, "__args__", ()):
        model = _submodel(arg)
        if model is not None:
            return model
    return None


def _format_error(err: ValidationError) -> str:
    lines = []
    errors = err.errors()
    for e in errors[:_MAX_ERRORS]:
        loc_t = tuple(e["loc"])
        got = e.get("input")
        if e["type"] == "extra_forbidden":
            lines.append(_unknown_key_message(loc_t, got))
            continue
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "missing" and loc_t and isinstance(loc_t[-1], int):
            loc_t, msg = loc_t[:-1], f"too few items, [{loc_t[-1]}] is missing (got {_short(got)})"
        elif e["type"] == "missing":
            msg = "required key is missing"
        loc = _loc_str(loc_t)
        # model validators already name their fields ("domain.width = 15.0 must ...")
        where = f"{loc}: " if loc and not msg.startswith(loc) else ""
        if e["type"] in ("value_error", "missing"):
            shown = ""  # the message says it, or the input is the enclosing table
        else:
            shown = " (got a table)" if isinstance(got, dict) else f" (got {_short(got)})"
        lines.append(f"{where}{msg}{shown}")
    if len(errors) > _MAX_ERRORS:
        lines.append(f"and {len(errors) - _MAX_ERRORS} more problems")
    return " ".join("; ".join(lines).splitlines())


def _unknown_key_message(loc: tuple[Any, ...], value: Any = None) -> str:
    model: type[BaseModel] | None = Scenario
    for p in loc[:-1]:
        if isinstance(p, int) or model is None:
            continue
        fld = model.model_fields.get(str(p))
        model = _submodel(fld.annotation) if fld is not None else None
    allowed = sorted(model.model_fields) if model is not None else []
    by_lower = {a.lower(): a for a in allowed}
    guess = difflib.get_close_matches(str(loc[-1]).lower(), list(by_lower), n=1)
    hint = f"; did you mean '{by_lower[guess[0]]}'?" if guess else ""
    what = "section" if len(loc) == 1 and isinstance(value, dict) else "key"
    return f"unknown {what} '{_loc_str(loc)}'{hint} (allowed here: {', '.join(allowed)})"


def _check_finite(data: Any, path: tuple[Any, ...] = ()) -> None:
    if isinstance(data, float) and not math.isfinite(data):
        raise ScenarioError(f"{_loc_str(path) or 'value'}: must be a finite number, got {data}")
    if isinstance(data, dict):
        for k, v in data.items():
            _check_finite(v, (*path, k))
    if isinstance(data, list | tuple):
        for k, v in enumerate(data):
            _check_finite(v, (*path, k))


def _check_scalar_types(data: Any, ann: Any, path: tuple[Any, ...] = ()) -> None:
    """Reject what pydantic would silently convert: `true` or "6.0" for a number, 1 or "yes"
    for a boolean. Walks `data` along the annotation `ann`; everything else is left to pydantic."""
    args: tuple[Any, ...] = getattr(ann, "__args__", ())
    if type(None) in args:  # `float | None`
        ann = next((a for a in args if a is not type(None)), ann)
        args = getattr(ann, "__args__", ())
    if ann in (int, float) and isinstance(data, bool | str):
        kind = "an integer" if ann is int else "a number"
        raise ScenarioError(f"{_loc_str(path)}: must be {kind}, got {_short(data)}")
    if ann is bool and not isinstance(data, bool):
        raise ScenarioError(f"{_loc_str(path)}: must be true or false, got {_short(data)}")
    model = _submodel(ann) if not args else None
    if model is not None and isinstance(data, dict):
        for k, v in data.items():
            fld = model.model_fields.get(k) if isinstance(k, str) else None
            if fld is not None:
                _check_scalar_types(v, fld.annotation, (*path, k))
    elif getattr(ann, "__origin__", None) is tuple and isinstance(data, list | tuple):
        items = [args[0]] * len(data) if len(args) == 2 and args[1] is Ellipsis else list(args)
        for k, (v, a) in enumerate(zip(data, items, strict=False)):
            _check_scalar_types(v, a, (*path, k))


def _overflowing_section(data: dict[str, Any]) -> str:
    """The section whose own validation overflows (a value so large that arithmetic fails)."""
    for key, value in data.items():
        fld = Scenario.model_fields.get(key) if isinstance(key, str) else None
        model = _submodel(fld.annotation) if fld is not None else None
        if model is None or not isinstance(value, dict):
            continue
        try:
            model.model_validate(value)
        except ArithmeticError:
            return key
        except ValidationError:
            continue
    return "scenario"


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Validate a nested mapping into a Scenario; raises ScenarioError with one message."""
    _check_finite(data)
    _check_scalar_types(data, Scenario)
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_format_error(err)) from None
    except ArithmeticError as err:  # e.g. round(inf) for a huge domain.width / domain.cell
        where = _overflowing_section(data) if isinstance(data, dict) else "scenario"
        shown = f" (got {_short(data[where])})" if where != "scenario" else ""
        raise ScenarioError(
            f"{where}: values too large or too small to check ({err}){shown}; "
            "use numbers of a physical size"
        ) from None


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with the package."""
    files = resources.files("anisocov") / "scenarios"
    return sorted(p.name.removesuffix(".toml") for p in files.iterdir() if p.name.endswith(".toml"))


def read_scenario_dict(source: str | Path) -> dict[str, Any]:
    """Raw mapping of a scenario file, or of a built-in scenario given by name."""
    path = Path(source)
    if path.suffix != ".toml" and not path.exists():
        name = str(source)
        if name not in builtin_names():
            raise ScenarioError(
                f"no scenario file '{source}' and no built-in scenario of that name "
                f"(built-in: {', '.join(builtin_names())})"
            )
        text = (resources.files("anisocov") / "scenarios" / f"{name}.toml").read_text()
    else:
        text = _read_text(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{source}: not valid TOML: {err}") from None
    except RecursionError:  # arrays or inline tables nested hundreds of levels deep
        raise ScenarioError(
            f"{source}: not valid TOML: arrays or tables nested too deeply for the TOML reader"
        ) from None
    if path.is_file():
        data.setdefault("name", path.stem)  # not "paper": a file names its own runs
        _resolve_geojson(data, path.parent)
    else:
        _resolve_geojson(data, Path(str(resources.files("anisocov") / "scenarios")))
    return data


def _resolve_geojson(data: dict[str, Any], base: Path) -> None:
    """A relative `domain.geojson` is read from the scenario file's directory (a built-in's:
    the package's scenarios directory): it is rewritten as that path."""
    dom = data.get("domain")
    if isinstance(dom, dict) and isinstance(dom.get("geojson"), str):
        p = Path(dom["geojson"])
        if not p.is_absolute():
            dom["geojson"] = str(base / p)


def _read_text(path: Path) -> str:
    """A scenario file's text; ScenarioError for a missing, unreadable, non-regular (FIFO,
    device), oversized (MAX_SCENARIO_BYTES) or non-UTF-8 file. Nothing but a regular file is
    read, and never more than MAX_SCENARIO_BYTES + 1 bytes of it."""
    from .inputs import InputError, open_regular

    if path.is_dir():
        raise ScenarioError(f"'{path}' is a directory, not a scenario file")
    what = f"scenario file '{path}'"
    try:
        with open_regular(path, what) as (f, size):
            raw = f.read(MAX_SCENARIO_BYTES + 1) if size <= MAX_SCENARIO_BYTES else b""
    except InputError as err:
        raise ScenarioError(str(err)) from None
    except OSError as err:
        raise ScenarioError(f"cannot read {what}: {err.strerror}") from None
    if size > MAX_SCENARIO_BYTES or len(raw) > MAX_SCENARIO_BYTES:
        shown = f"{size:,}" if size > MAX_SCENARIO_BYTES else f"more than {MAX_SCENARIO_BYTES:,}"
        raise ScenarioError(
            f"{what} has {shown} bytes; a scenario file may have at most "
            f"{MAX_SCENARIO_BYTES:,} (give large geometry as domain.geojson, large maps as "
            "priority.file)"
        )
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        line = raw.count(b"\n", 0, err.start) + 1
        raise ScenarioError(
            f"{path}: not UTF-8 text (byte 0x{raw[err.start]:02x} on line {line}); "
            "save the scenario file as UTF-8"
        ) from None


def split_key(dotted: str) -> list[str]:
    """'coverage.k_u' -> ['coverage', 'k_u'] (the one home of dotted-key resolution: --set,
    sweep axes and their checks); an empty part stays '' for the caller to refuse."""
    return [k.strip() for k in dotted.strip().split(".")]


def parse_override(item: str) -> tuple[list[str], Any]:
    """`key.sub=value` -> (['key', 'sub'], value), the value parsed as TOML (else a string)."""
    if "=" not in item:
        raise ScenarioError(f"--set expects key=value (e.g. coverage.k_u=1.0), got '{item}'")
    key, raw = item.split("=", 1)
    keys = split_key(key)
    if not all(keys):
        raise ScenarioError(f"--set: empty key in '{item}'")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return keys, value


def set_dotted(
    data: dict[str, Any], keys: list[str], value: Any, context: str, suffix: str = ""
) -> None:
    """data[k1][k2]...[kn] = value, creating sections; a non-table on the way is an error
    `"{context}: '{k}' is not a section{suffix}"`."""
    node = data
    for k in keys[:-1]:
        child = node.setdefault(k, {})
        if not isinstance(child, dict):
            raise ScenarioError(f"{context}: '{k}' is not a section{suffix}")
        node = child
    node[keys[-1]] = value


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """A copy of `data` with each `key=value` override applied."""
    out = copy.deepcopy(data)
    for item in overrides:
        keys, value = parse_override(item)
        set_dotted(out, keys, value, f"--set {item}")
    return out


def load_scenario(source: str | Path = "paper", overrides: list[str] | None = None) -> Scenario:
    """Load, override and validate a scenario file or built-in name."""
    return scenario_from_dict(apply_overrides(read_scenario_dict(source), overrides or []))


# ------------------------------------------------------------------------------ TOML out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        # JSON escapes are valid TOML basic-string escapes; TOML also forbids a raw DEL
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dump_toml(data: dict[str, Any]) -> str:
    """Write a two-level mapping (top-level scalars, then tables) as TOML text."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines.extend(f"{kk} = {_toml_value(vv)}" for kk, vv in v.items())
    return "\n".join(lines) + "\n"
