"""Realising a scenario: grid, models, gains, obstacles, initial poses and the loop's parameters.

`build_setup(scenario, seed)` is the only place that reads a `Scenario` for the loop: it
places the seeded obstacles and starts, builds the footprint, avoidance parameters, gains,
supervisor rules and the `LoopParams` every step reads. Nothing here holds run state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..config.geojson import scenario_shapes
from ..config.registry import SensorKind, sensor_kind
from ..config.scenario import Scenario
from ..config.sections import KernelChoice, ScenarioError
from ..model.avoidance import AvoidanceParams
from ..model.control import ControlGains
from ..model.coverage import Grid
from ..model.edges import ShapeArrays
from ..model.geometry import FloatArray, wrap_angle
from ..model.occlusion import Occluders, Occlusion
from ..model.safety import GuardDomain
from ..model.sensing import Footprint
from ..model.sensing_disc import DiscFootprint
from ..model.shapes import ShapeError, Shapes
from ..model.supervisor import WaypointRules
from . import sensors
from .gains import avoidance_params, control_gains
from .network import NetworkSpec
from .team import Team, build_team


@dataclass(frozen=True)
class LoopParams:
    """Every number the loop reads, resolved from the scenario once (the loop reads no raw
    `scenario.*`).

    dt [s], n_steps, record_every; max_substep [m] (sub-step length of the integration);
    guard: the discrete-time safety guard on; ring_radius [m] (0: off); clearance [m] around
    obstacles and avoid_band [m] (obstacles are perceived within clearance + band);
    snapshot_steps / checkpoint_steps: step -> time [s];
    freeze_at: agent -> time of its actuator failure [s]; pose_noise_xy [m], pose_noise_theta
    [rad]; kernel ("auto", "numpy", "numba"); memory ("shared", "own", or "network" when the
    scenario has a `[network]`, whose resolved keys are `network`, else None); c_star;
    max_speed [m/s] and max_turn_rate [rad/s]: the limits applied to every policy (None: none);
    max_speed_each / max_turn_rate_each: (N,) per-agent limits of a mixed team (inf: none), or
    None when every agent has the common one (docs/mixed.md); stop_at_covered: end the run at
    the first step whose covered fraction reaches it (None: the full duration; a checkpoint of
    before issue 26 reads None).
    """

    dt: float
    n_steps: int
    record_every: int
    max_substep: float
    guard: bool
    ring_radius: float
    clearance: float
    avoid_band: float
    snapshot_steps: dict[int, float]
    checkpoint_steps: dict[int, float]
    freeze_at: dict[int, float]
    pose_noise_xy: float
    pose_noise_theta: float
    kernel: KernelChoice
    memory: str
    c_star: float
    max_speed: float | None
    max_turn_rate: float | None
    max_speed_each: FloatArray | None = None
    max_turn_rate_each: FloatArray | None = None
    stop_at_covered: float | None = None
    network: NetworkSpec | None = None

    def frozen(self, i: int, t: float) -> bool:
        """Has agent i's actuator failed by time t (faults.freeze)?"""
        return i in self.freeze_at and t >= self.freeze_at[i] - 1e-9


@dataclass(frozen=True)
class Setup:
    """Everything derived from a scenario and a seed before the first step.

    footprint: the sector S_i used for perception (what lies inside S_i, Sec. II); sensor: the
    footprint coverage is deposited with (Eq. (4)): the same sector, unless the policy brings
    its own (`Policy.coverage_sensor`); policy: the policy's name; loop: `LoopParams`;
    team: each agent's sensor, gains and limits (`team.Team`; uniform without
    `[[agents.group]]`, and then `footprint`, `avoidance` and `gains` are every agent's).
    c_star_map: (ny, nx) per-cell targets C*(p) of `[priority]` (`priority.target_map`), or
    None for the constant `loop.c_star`.
    occlusion: what blocks the cameras' view of coverage (`occlusion_of`), or None (off, or
    nothing to occlude): the engines then take the unoccluded path.
    """

    scenario: Scenario
    seed: int
    grid: Grid
    footprint: Footprint
    avoidance: AvoidanceParams
    gains: ControlGains
    obstacles: FloatArray  # (K, 3) [cx, cy, radius]
    initial_poses: FloatArray  # (N, 3)
    rules: WaypointRules
    sensor: Footprint | DiscFootprint
    policy: str
    loop: LoopParams
    team: Team
    c_star_map: FloatArray | None = None
    shapes: Shapes | None = None  # polygonal domain / obstacles (docs/shapes.md); None: none

    occlusion: Occlusion | None = None

    @property
    def c_star_field(self) -> float | FloatArray:
        """C* as its readers take it: the (ny, nx) map C*(p), or the constant C*."""
        return self.loop.c_star if self.c_star_map is None else self.c_star_map

    @property
    def shape_arrays(self) -> ShapeArrays:
        """The polygon geometry as edge arrays for the guard (empty when there is none)."""
        return self.shapes.arrays if self.shapes is not None else _NO_SHAPES

    @property
    def guard_domain(self) -> GuardDomain:
        """The guard's domain of the run (`model.safety.GuardDomain`): the grid's rectangle,
        the circular obstacles and their clearance, and the polygons (`shape_arrays`)."""
        g = self.grid
        shapes = self.shape_arrays if self.shapes is not None else None
        return GuardDomain.of(
            g.nx * g.cell, g.ny * g.cell, self.obstacles, self.loop.clearance, shapes
        )

    def rings(self) -> list[FloatArray]:
        """Closed rings ((n, 2), first vertex not repeated) of every polygon obstacle and of the
        domain's boundary and holes (`Shapes.rings`); [] without polygonal geometry."""
        return self.shapes.rings() if self.shapes is not None else []


_NO_SHAPES = ShapeArrays.empty()


def _steps(times: tuple[float, ...], dt: float, n_steps: int) -> dict[int, float]:
    """step -> time for the instants a run reaches (later ones, even 1e308 s, never happen)."""
    return {round(t / dt): t for t in times if t / dt <= n_steps + 1}


def loop_params(scn: Scenario, team: Team | None = None) -> LoopParams:
    """The `LoopParams` of a scenario (team: its `Team`, if already built)."""
    sim = scn.simulation
    dt = sim.dt
    n_steps = round(sim.duration / dt)
    freeze_at: dict[int, float] = {}
    for fault in scn.faults.freeze:
        freeze_at[fault.agent] = min(fault.time, freeze_at.get(fault.agent, np.inf))
    team = build_team(scn) if team is None else team
    limits_each = not team.uniform_limits
    return LoopParams(
        dt=dt,
        n_steps=n_steps,
        record_every=sim.record_every,
        max_substep=scn.avoidance.max_substep,
        guard=scn.safety.guard,
        ring_radius=scn.safety.ring_radius,
        clearance=scn.obstacles.clearance,
        avoid_band=scn.obstacles.avoid_band,
        snapshot_steps=_steps(sim.snapshot_times, dt, n_steps),
        checkpoint_steps=_steps(sim.checkpoints, dt, n_steps),
        freeze_at=freeze_at,
        pose_noise_xy=scn.faults.pose_noise_xy,
        pose_noise_theta=scn.faults.pose_noise_theta,
        kernel=sim.kernel,
        memory="network" if scn.network.active else scn.coverage.memory,
        c_star=scn.coverage.c_star,
        max_speed=scn.policy.max_speed,
        max_turn_rate=scn.policy.max_turn_rate,
        max_speed_each=team.max_speed if limits_each else None,
        max_turn_rate_each=team.max_turn_rate if limits_each else None,
        stop_at_covered=sim.stop_at_covered,
        network=NetworkSpec.from_scenario(scn),
    )


START_ATTEMPTS = 200_000
"""Random start positions drawn before `initial_poses` gives up (no room for the team)."""

PLACEMENT_RESTARTS = 200
"""Random obstacles are placed one after another; when the ones already placed leave no room
for the next (random sequential placement can jam a domain that has room for all of them in
another arrangement), the random ones are drawn again, up to this many times."""


def place_obstacles(
    scn: Scenario, rng: np.random.Generator, shapes: Shapes | None = None
) -> FloatArray:
    """The scenario's circles plus `random_count` seeded circles clear of each other and walls
    (and, with polygonal geometry, inside the true domain by radius + 2 clearance and as far
    from every polygon obstacle)."""
    fixed = [(o.x, o.y, o.radius) for o in scn.obstacles.circles]
    w, hgt = scn.domain.width, scn.domain.height
    rad = scn.obstacles.random_radius
    gap = 2.0 * scn.obstacles.clearance
    if scn.obstacles.random_count and min(w, hgt) <= 2 * (rad + gap):
        raise ScenarioError(
            f"obstacles.random_radius = {rad} with clearance {scn.obstacles.clearance} leaves no "
            f"room for an obstacle in a {w} x {hgt} domain; use smaller obstacles"
        )
    for _restart in range(PLACEMENT_RESTARTS):
        obs = list(fixed)
        for _ in range(scn.obstacles.random_count):
            for _attempt in range(2_000):
                cx = rng.uniform(rad + gap, w - rad - gap)
                cy = rng.uniform(rad + gap, hgt - rad - gap)
                if all(math.hypot(cx - a, cy - b) > rad + ra + gap for a, b, ra in obs) and (
                    shapes is None
                    or shapes.admits_indexed(np.array([[cx, cy]]), rad + gap, rad + gap)[0]
                ):
                    obs.append((cx, cy, rad))
                    break
            else:
                break  # jammed: draw all random obstacles again
        else:
            return np.array(obs, dtype=float).reshape(-1, 3)
    raise ScenarioError(
        f"cannot place obstacles.random_count = {scn.obstacles.random_count} obstacles of "
        f"radius {rad} (clearance {scn.obstacles.clearance} m from each other and the walls) in "
        f"a {w} x {hgt} domain in {PLACEMENT_RESTARTS} tries; use fewer or smaller ones"
    )


def initial_poses(
    scn: Scenario, obstacles: FloatArray, rng: np.random.Generator, shapes: Shapes | None = None
) -> FloatArray:
    """The scenario's poses, or seeded random ones: inside D by start_margin, start_separation
    apart, clear of obstacles (circles and polygons) by their clearance + r/2. Headings
    uniform in (-pi, pi]."""
    a = scn.agents
    if a.poses:
        poses = np.array(a.poses, dtype=float)
        poses[:, 2] = wrap_angle(poses[:, 2])
        return poses
    w, hgt, m = scn.domain.width, scn.domain.height, a.start_margin
    if min(w, hgt) <= 2 * m:
        raise ScenarioError(
            f"agents.start_margin = {m} leaves no room for random starts in a {w} x {hgt} "
            "domain; it must be less than half the smaller side"
        )
    sep = a.start_separation
    clear = scn.obstacles.clearance + scn.avoidance.safety_radius / 2
    state = rng.bit_generator.state  # for the suggestion of a separation that fits
    if shapes is not None:
        pts = _starts_among_shapes(scn, obstacles, rng, shapes, clear)
    else:
        pts = _random_starts(scn, obstacles, rng, sep, clear)
    if len(pts) < a.count:
        fits = ""
        if shapes is None:
            fits = _fitting_separation(scn, obstacles, rng, state, clear)
        raise ScenarioError(
            f"cannot place agents.count = {a.count} agents at least agents.start_separation = "
            f"{sep} m apart in a {w} x {hgt} domain (margin {m}): random starts placed only "
            f"{len(pts)} in {START_ATTEMPTS} draws; lower the separation{fits} or the count "
            f"(agents.count = {len(pts)} fits with this seed), or give agents.poses"
        )
    th = rng.uniform(-math.pi, math.pi, a.count)
    return np.column_stack([np.array(pts), wrap_angle(th)])


def _start_fits(
    x: float,
    y: float,
    pts: list[tuple[float, float]],
    sep: float,
    obstacles: FloatArray,
    clear: float,
) -> bool:
    """A start at (x, y) is kept: `sep` from every start kept in `pts` and `clear` outside
    every circle obstacle (rows cx, cy, r)."""
    if any(math.hypot(x - px, y - py) < sep for px, py in pts):
        return False
    return not any(math.hypot(x - cx, y - cy) < r + clear for cx, cy, r in obstacles)


def _random_starts(
    scn: Scenario, obstacles: FloatArray, rng: np.random.Generator, sep: float, clear: float
) -> list[tuple[float, float]]:
    """Random sequential placement of `initial_poses` without polygons: up to START_ATTEMPTS
    uniform draws in D less the margin, each kept when it is `sep` from the starts kept and
    `clear` outside every circle obstacle; stops at agents.count starts."""
    a = scn.agents
    w, hgt, m = scn.domain.width, scn.domain.height, a.start_margin
    pts: list[tuple[float, float]] = []
    for _attempt in range(START_ATTEMPTS):
        x, y = rng.uniform(m, w - m), rng.uniform(m, hgt - m)
        if not _start_fits(x, y, pts, sep, obstacles, clear):
            continue
        pts.append((x, y))
        if len(pts) == a.count:
            break
    return pts


SUGGESTED_FRACTIONS = (0.9, 0.8, 0.7, 0.6, 0.5)
"""The separations (fractions of agents.start_separation, rounded to 0.1 m) a failed random
placement tries again, from the same generator state, to name one that fits."""


def _fitting_separation(
    scn: Scenario,
    obstacles: FloatArray,
    rng: np.random.Generator,
    state: Mapping[str, Any],
    clear: float,
) -> str:
    """' (e.g. agents.start_separation = S places them with this seed)' for the largest S of
    SUGGESTED_FRACTIONS with which `_random_starts`, from the generator state the failed
    placement started from, places every agent; '' if none does. The run's own generator is
    not touched (only the error message uses this)."""
    sep = scn.agents.start_separation
    for f in SUGGESTED_FRACTIONS:
        s = round(sep * f, 1)
        if not 0 < s < sep:
            continue
        trial = np.random.Generator(type(rng.bit_generator)())
        trial.bit_generator.state = state
        if len(_random_starts(scn, obstacles, trial, s, clear)) == scn.agents.count:
            return f" (e.g. agents.start_separation = {s:g} places them with this seed)"
    return ""


def _starts_among_shapes(
    scn: Scenario,
    obstacles: FloatArray,
    rng: np.random.Generator,
    shapes: Shapes,
    clear: float,
) -> list[tuple[float, float]]:
    """The starts of `initial_poses` with polygonal geometry: the same draws, tests and
    answers as its one-candidate loop (and the generator left where that loop leaves it), but
    the candidates are drawn in blocks and tested against the shapes a block at a time
    (`Shapes.admits_indexed`), so the START_ATTEMPTS tries stay quick among thousands of
    polygons or along a long boundary. Fewer than agents.count points: no room."""
    a = scn.agents
    w, hgt, m, sep = scn.domain.width, scn.domain.height, a.start_margin, a.start_separation
    pts: list[tuple[float, float]] = []
    tried, block = 0, 16
    while tried < START_ATTEMPTS and len(pts) < a.count:
        n = min(block, START_ATTEMPTS - tried)
        low, high = np.tile([m, m], n), np.tile([w - m, hgt - m], n)
        state = rng.bit_generator.state
        xy = rng.uniform(low, high).reshape(n, 2)  # x, y, x, y, ...: the scalar draws' order
        fits = shapes.admits_indexed(xy, m, clear)
        used = n
        for j in range(n):
            if not fits[j]:
                continue
            x, y = float(xy[j, 0]), float(xy[j, 1])
            if not _start_fits(x, y, pts, sep, obstacles, clear):
                continue
            pts.append((x, y))
            if len(pts) == a.count:
                used = j + 1
                break
        if used < n:  # draw again only what the one-candidate loop would have drawn
            rng.bit_generator.state = state
            rng.uniform(np.tile([m, m], used), np.tile([w - m, hgt - m], used))
        tried += used
        block = min(4 * block, 4096)
    return pts


def occlusion_of(
    scn: Scenario, circles: FloatArray, rings: list[FloatArray] | None = None
) -> Occlusion | None:
    """The resolved `[occlusion]`: None when it is off (`enabled = false`) or when there is
    nothing to occlude; unset `enabled` means on whenever occluders exist. circles: (K, 3)
    obstacles; rings: closed polygon rings (polygon obstacles, a non-convex domain's boundary
    rings), each (n, 2) with the first vertex not repeated."""
    occ = Occluders.build(circles, rings or [])
    if scn.occlusion.enabled is False or occ.empty:
        return None
    return Occlusion(occ, scn.occlusion.softness)


def build_setup(
    scn: Scenario, seed: int | None = None, *, sensor: SensorKind | None = None
) -> Setup:
    """Derive grid, models, gains, obstacles and initial poses (seeded).

    sensor: the kind of coverage sensor of the policy that will run ("sector" or "disc"); None
    takes the registry's kind of a built-in policy (`config.registry`). A user policy's kind is
    its class's (`Policy.sensor`), which only a caller that imported it knows: `Simulation`
    passes it, and `anisocov validate`, which imports no code, passes "sector". The world
    never imports a policy."""
    kind = sensor if sensor is not None else sensor_kind(scn.policy.name)
    if kind is None:
        raise ScenarioError(
            f"policy '{scn.policy.name}' is code outside anisocov: its sensor is known once it "
            "is imported (build_setup(..., sensor=cls.sensor))"
        )
    s = scn.seed if seed is None else seed
    rng = np.random.default_rng(s)
    try:
        shapes = scenario_shapes(scn)
    except ShapeError as err:  # validated with the scenario; a GeoJSON changed since
        raise ScenarioError(str(err)) from None
    obstacles = place_obstacles(scn, rng, shapes)
    poses = initial_poses(scn, obstacles, rng, shapes)
    grid = Grid.rectangle(scn.domain.width, scn.domain.height, scn.domain.cell, obstacles)
    if shapes is not None:  # polygons in a separate step: the rectangle and circles as before
        grid = replace(grid, in_domain=grid.in_domain & shapes.rasterise(grid.xs, grid.ys))
    c_star_map = _c_star_map(scn, grid)  # the map file is read here (a bad one is refused)
    fp = sensors.sector(scn)
    team = build_team(scn)
    return Setup(
        scn, s, grid, fp, avoidance_params(scn, fp), control_gains(scn), obstacles, poses,
        waypoint_rules(scn, shapes), sensors.coverage_sensor(scn, kind, fp), scn.policy.name,
        loop_params(scn, team), team, c_star_map, shapes,
        occlusion_of(scn, obstacles, shapes.rings() if shapes is not None else None),
    )  # fmt: skip


def waypoint_rules(scn: Scenario, shapes: Shapes | None) -> WaypointRules:
    """The Sec. V supervisor's rules: mu1, mu2 of (23), the exclusion distances from agents
    and waypoints ((r + R)/2, falling back to r + max_substep) and from obstacles, the
    standoff, the heading rule, the wall margin and the polygons."""
    sup = scn.supervisor
    return WaypointRules(
        sup.mu1,
        sup.mu2,
        scn.exclusion,
        min(scn.exclusion, scn.avoidance.safety_radius + scn.avoidance.max_substep),
        scn.obstacles.clearance + scn.avoidance.max_substep,
        scn.standoff,
        sup.headings,
        sup.wall_margin,
        shapes,
    )


def _c_star_map(scn: Scenario, grid: Grid) -> FloatArray | None:
    """`priority.target_map` of the scenario, read-only (None: no map)."""
    from .priority import target_map

    try:
        cmap = target_map(scn, grid)
    except ValueError as err:  # read here, not when the scenario is loaded
        raise ScenarioError(str(err)) from None
    if cmap is not None:
        cmap.flags.writeable = False
    return cmap


__all__ = [
    "PLACEMENT_RESTARTS",
    "START_ATTEMPTS",
    "LoopParams",
    "Setup",
    "build_setup",
    "initial_poses",
    "loop_params",
    "occlusion_of",
    "place_obstacles",
    "waypoint_rules",
]
