"""A scenario: the validated description of one experiment, and the work a run of it plans.

A scenario holds every number of a run, section by section (`sections`); the checks that span
sections live here: r < R, beta < alpha, the mixed team's groups, explicit starts clear of each
other and of obstacles, polygonal geometry (`geojson.scenario_shapes`), the compiled engine's
sensor, and the bounded work of a run (`check_run_limits`: time steps, recorded values,
coverage maps kept, against `[limits]`), so that a typo cannot start a run that never ends.
Loading files and `--set` overrides is `loading`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pydantic import Field, model_validator

from .registry import SensorKind, sensor_kind
from .sections import (
    STEP_TOL,
    AgentsConfig,
    AvoidanceConfig,
    CoverageConfig,
    DomainConfig,
    FaultsConfig,
    LimitsConfig,
    NetworkConfig,
    ObstaclesConfig,
    OcclusionConfig,
    PolicyConfig,
    PriorityConfig,
    SafetyConfig,
    ScenarioError,
    Section,
    SensingConfig,
    SimulationConfig,
    SupervisorConfig,
)
from .toml import dump_toml


def check_kernel_for_sensor(scn: Scenario, sensor: SensorKind) -> None:
    """ValueError when `simulation.kernel = 'numba'` meets a coverage sensor it cannot compile.
    Both kinds compile since issue 26 (the sector: `kernels.coverage`; the disc:
    `kernels.sensing_disc`); kept for the sensor kinds to come."""
    if scn.simulation.kernel == "numba" and sensor not in SENSOR_CLASS:
        raise ValueError(
            f"simulation.kernel = 'numba' compiles {', '.join(SENSOR_CLASS.values())} "
            f"footprints only; policy '{scn.policy.name}' deposits coverage with sensor kind "
            f"{sensor!r}: use simulation.kernel = 'auto' or 'numpy'"
        )


SENSOR_CLASS = {"sector": "Footprint", "disc": "DiscFootprint"}
"""The class of each sensor kind (model.sensing, model.sensing_disc), as messages name it."""


class Scenario(Section):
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
    network: NetworkConfig = NetworkConfig()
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
    def _network_period(self) -> Scenario:
        """network.period is a whole number of steps of simulation.dt (at least one): an agent
        sends at the steps k with k % (period / dt) == 0, so a period between two multiples
        would be rounded silently; it is refused instead."""
        period, dt = self.network.period, self.simulation.dt
        if period is None:
            return self
        n = period / dt
        if n < 1 - STEP_TOL or abs(n - round(n)) > STEP_TOL * max(n, 1.0):
            lo, hi = max(1, math.floor(n)) * dt, max(1, math.ceil(n)) * dt
            use = f"{lo:.10g}" if lo == hi else f"{lo:.10g} or {hi:.10g}"
            raise ValueError(
                f"network.period = {period} must be a whole number (at least 1) of steps of "
                f"simulation.dt = {dt} ({n:.6g} steps); use e.g. {use}"
            )
        return self

    @model_validator(mode="after")
    def _shapes(self) -> Scenario:
        """Polygonal geometry (docs/shapes.md): valid polygons, inside the grid rectangle,
        obstacles overlapping D, explicit starts inside D and clear of polygons."""
        if not has_shapes(self):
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
        planned_work(self, None)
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


def has_shapes(scn: Scenario) -> bool:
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


def planned_work(scn: Scenario, frame_interval: float | None) -> RunWork:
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
        return planned_work(scn, frame_interval)
    except ValueError as err:
        raise ScenarioError(str(err)) from None
