"""The sections of a scenario file: one pydantic model per TOML table, with its defaults (the
paper's Sec. VI), ranges and descriptions (every key is also explained in
`scenarios/paper.toml` and docs/guide.md). A section validates what it holds alone; what
several sections decide together is checked by `scenario.Scenario`.
"""

from __future__ import annotations

import difflib
import math
import os
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

MAX_CELLS = 400_000_000
"""Largest grid accepted (Q alone then takes 3.2 GB; sample indices are int32)."""

MAX_SCENARIO_BYTES = 16 * 2**20
"""Largest scenario file read (16 MiB; the built-in ones have a few kB): a bound on what the
TOML parser is given, which holds before any `[limits]` of the file is known."""

STEP_TOL = 1e-9
"""duration / dt may differ from a whole number by this fraction of it (float noise)."""


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message says what is wrong and what is allowed."""


def short_repr(value: Any, limit: int = 80) -> str:
    """repr of a value, cut to `limit` characters; TOML spelling for booleans."""
    text = ("true" if value else "false") if isinstance(value, bool) else repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


KernelChoice = Literal["auto", "numpy", "numba"]
"""`simulation.kernel`: the coverage engine (`sim.engine.make_engine`); auto: numba when it is
installed."""


class Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


Vertices = tuple[tuple[float, float], ...]
"""A polygon as a vertex list [[x, y], ...] in order around it (closing vertex optional)."""


class DomainConfig(Section):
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


class Obstacle(Section):
    """A known circular obstacle."""

    x: float
    y: float
    radius: float = Field(gt=0)


class ObstaclesConfig(Section):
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


class AgentGroup(Section):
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


class OcclusionConfig(Section):
    """Occlusion of the cameras by obstacles (issue 13, docs/occlusion.md): the deposit is
    S hard (a cell is seen or not, issue 26); the law's gradient uses the smooth S vis_w."""

    enabled: bool | None = Field(
        None,
        description="occlusion on/off; unset: on when the scenario has obstacles",
    )
    softness: float = Field(
        0.2,
        ge=0,
        le=1e3,
        description="width w of the penumbra of the law's smooth visibility model [m] (the "
        "deposit is always hard); 0: the law's gradient is the hard one too",
    )


class AgentsConfig(Section):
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


class SensingConfig(Section):
    """Forward sector SF_i (Sec. II)."""

    radius: float = Field(6.0, gt=0, le=1e4, description="R: sensing and detection radius [m]")
    half_angle: float = Field(math.pi / 6, description="alpha [rad], in (0, pi/2)")

    @field_validator("half_angle")
    @classmethod
    def _alpha(cls, v: float) -> float:
        if not 0 < v < math.pi / 2:
            raise ValueError(f"must be in (0, pi/2) = (0, {math.pi / 2:.6f}), got {v}")
        return v


class CoverageConfig(Section):
    """Coverage functional and local coverage law (Sec. III)."""

    c_star: float = Field(1.0, gt=0, le=1e6, description="C*: satisfactory coverage level")
    k_u: float = Field(0.535, gt=0, le=1e6, description="k_u^cov of (19a)")
    k_omega: float = Field(0.05, gt=0, le=1e6, description="k_omega^cov of (19b)")
    law: Literal["ascent", "printed"] = "ascent"
    memory: Literal["shared", "own"] = "shared"


class PriorityPreset(Section):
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


class PriorityConfig(Section):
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


class AvoidanceConfig(Section):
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


class SupervisorConfig(Section):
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


class SafetyConfig(Section):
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


class FreezeFault(Section):
    """Actuator failure: agent `agent` stops (u = omega = 0) from time `time` on."""

    agent: int = Field(ge=0)
    time: float = Field(ge=0, description="[s]")


class FaultsConfig(Section):
    """Faults a deployment meets: stopped agents and noisy pose estimates."""

    freeze: tuple[FreezeFault, ...] = ()
    pose_noise_xy: float = Field(
        0.0, ge=0, le=10, description="std of Gaussian noise on perceived positions [m]"
    )
    pose_noise_theta: float = Field(
        0.0, ge=0, le=3.2, description="std of Gaussian noise on perceived headings [rad]"
    )


class NetworkConfig(Section):
    """The network that carries each agent's coverage memory to the others (issue 29,
    docs/network.md): a range, a random delay and a loss per message, and the period of the
    messages. Every key unset (the default): no network, `coverage.memory` decides as before.
    Any key set: each agent's level Q_i is its own deposits plus the deltas of Q the others sent
    it every `period` that arrived (`world.network.deliver`); the unset keys then mean a
    perfect link (unlimited range, no delay, no loss, a message every step)."""

    range: float | None = Field(
        None, ge=0, le=1e6, description="a message reaches the agents within this distance of "
        "its sender when it is sent [m]; unset: unlimited"
    )  # fmt: skip
    delay: float | None = Field(
        None, ge=0, le=3600, description="mean of the exponential delay of a message [s]; "
        "unset: 0"
    )  # fmt: skip
    loss: float | None = Field(
        None, ge=0, le=1, description="probability that a message is lost, per message and "
        "receiver; unset: 0"
    )  # fmt: skip
    period: float | None = Field(
        None, gt=0, le=1e6, description="time between an agent's memory messages, a whole "
        "multiple of simulation.dt [s]; unset: every step (dt)"
    )  # fmt: skip

    @property
    def active(self) -> bool:
        """Is a network modelled (any key set)?"""
        return any(v is not None for v in (self.range, self.delay, self.loss, self.period))


class SimulationConfig(Section):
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
    stop_at_covered: float | None = Field(
        None,
        gt=0,
        le=1,
        description="end the run at the first step whose covered fraction of D is at least "
        "this, a fraction in (0, 1] (unset: run the full duration; `compare` sets 0.99)",
    )

    @model_validator(mode="after")
    def _times(self) -> SimulationConfig:
        if self.dt > self.duration:
            raise ValueError(f"simulation.dt = {self.dt} must not exceed duration {self.duration}")
        n = self.duration / self.dt
        if math.isfinite(n) and n < 2**53 and abs(n - round(n)) > STEP_TOL * n:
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


class LimitsConfig(Section):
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


class PolicyConfig(Section):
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
                got = short_repr(table)
                raise ValueError(f"policy.{key} must be a table of options (got {got})")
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
