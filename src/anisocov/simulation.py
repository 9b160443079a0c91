"""The simulation loop: the only place that holds state.

Each step of length dt, for every agent: sample the footprint S_i on the grid, close the coverage
integral of the previous interval, compute the footprint integrals (18) from the level the agent
is given (broadcast Q or own Q_i), the local coverage law (19), perceive the neighbours inside S_i,
switch (Theorem 2), open the coverage integral of this interval, and integrate the unicycle (1).
Supervisor checks (Sec. V) run at multiples of the check period.

Coverage accumulation. Q(t, p) = int_0^t S(q(tau), p) dtau (4) is accumulated with the
trapezoidal rule in time, Q(t_k+1) = Q(t_k) + dt/2 (S(q_k) + S(q_k+1)), on cell centres in space
(midpoint rule); a supervisor jump at t_k ends one interval and starts the next at the new pose.
The trapezoid is second order in dt where S is smooth along the path (error <= dt^2/12 max|S''|
per unit time), first order for the cells the sector boundary crosses during a step.

Discrete-time integration. (u, omega) are held over the step and (1) is integrated exactly (arcs).
When some agent would move more than `avoidance.max_substep` in one step (avoidance speeds
k_av dt ~ 1.8 m), the step is split into sub-steps that each move at most that far, and the
avoidance part of the control (perception, switching, u_av, omega_av) is recomputed at each one;
the coverage controls stay those of the step start. A sub-step that would take an agent out of D
or into an obstacle's clearance is replaced by a turn on the spot (u = 0).
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time as _time
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from .avoidance import AvoidanceParams
from .control import (
    AVOID_FULL,
    AVOID_LINEAR,
    COVERAGE,
    TRANSIT,
    ControlGains,
    Neighbours,
    agent_control,
    local_coverage_control,
)
from .coverage import Grid, initial_error
from .dynamics import unicycle_step
from .engine import Engine, make_engine
from .geometry import FloatArray, wrap_angle
from .neighbours import DENSE_MAX, close_pairs, nearest_distance
from .safety import guard_velocities, obstacle_gaps
from .scenario import Scenario, ScenarioError
from .sensing import Footprint, detects
from .supervisor import WaypointRules, is_stalled, select_waypoints

if TYPE_CHECKING:
    from .result import RunResult


class SimulationError(RuntimeError):
    """A run that cannot go on (a non-finite state); the message names agent, time and term."""


@dataclass(frozen=True)
class Setup:
    """Everything derived from a scenario and a seed before the first step."""

    scenario: Scenario
    seed: int
    grid: Grid
    footprint: Footprint
    avoidance: AvoidanceParams
    gains: ControlGains
    obstacles: FloatArray  # (K, 3) [cx, cy, radius]
    initial_poses: FloatArray  # (N, 3)
    rules: WaypointRules


PLACEMENT_RESTARTS = 200
"""Random obstacles are placed one after another; when the ones already placed leave no room
for the next (random sequential placement can jam a domain that has room for all of them in
another arrangement), the random ones are drawn again, up to this many times."""


def place_obstacles(scn: Scenario, rng: np.random.Generator) -> FloatArray:
    """The scenario's circles plus `random_count` seeded circles clear of each other and walls."""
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
                if all(math.hypot(cx - a, cy - b) > rad + ra + gap for a, b, ra in obs):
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


def initial_poses(scn: Scenario, obstacles: FloatArray, rng: np.random.Generator) -> FloatArray:
    """The scenario's poses, or seeded random ones: inside D by start_margin, start_separation
    apart, clear of obstacles by their clearance + r/2. Headings uniform in (-pi, pi]."""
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
    pts: list[tuple[float, float]] = []
    for _attempt in range(200_000):
        x, y = rng.uniform(m, w - m), rng.uniform(m, hgt - m)
        if any(math.hypot(x - px, y - py) < sep for px, py in pts):
            continue
        if any(math.hypot(x - cx, y - cy) < r + clear for cx, cy, r in obstacles):
            continue
        pts.append((x, y))
        if len(pts) == a.count:
            break
    else:
        raise ScenarioError(
            f"cannot place agents.count = {a.count} agents at least agents.start_separation = "
            f"{sep} m apart in a {w} x {hgt} domain (margin {m}); lower the separation or the count"
        )
    th = rng.uniform(-math.pi, math.pi, a.count)
    return np.column_stack([np.array(pts), wrap_angle(th)])


def build_setup(scn: Scenario, seed: int | None = None) -> Setup:
    """Derive grid, models, gains, obstacles and initial poses (seeded)."""
    s = scn.seed if seed is None else seed
    rng = np.random.default_rng(s)
    obstacles = place_obstacles(scn, rng)
    poses = initial_poses(scn, obstacles, rng)
    grid = Grid.rectangle(scn.domain.width, scn.domain.height, scn.domain.cell, obstacles)
    fp = Footprint(scn.sensing.radius, scn.sensing.half_angle)
    av = AvoidanceParams(
        scn.sensing.radius,
        scn.avoidance.safety_radius,
        fp.half_angle,
        scn.beta,
        scn.avoidance.inside_safety,
    )
    gains = ControlGains(
        scn.coverage.k_u,
        scn.coverage.k_omega,
        scn.k_av,
        scn.avoidance.omega_max,
        scn.coverage.law,
        scn.avoidance.sign,
        scn.avoidance.sign_width,
    )
    sup = scn.supervisor
    rules = WaypointRules(
        sup.mu1,
        sup.mu2,
        scn.exclusion,
        min(scn.exclusion, scn.avoidance.safety_radius + scn.avoidance.max_substep),
        scn.obstacles.clearance + scn.avoidance.max_substep,
        scn.standoff,
        sup.headings,
        sup.wall_margin,
    )
    return Setup(scn, s, grid, fp, av, gains, obstacles, poses, rules)


@dataclass
class Trace:
    """Recorded history of a run (see docs/result-format.md); filled by `Simulation`."""

    time: list[float] = field(default_factory=list)
    poses: list[FloatArray] = field(default_factory=list)
    u: list[FloatArray] = field(default_factory=list)
    omega: list[FloatArray] = field(default_factory=list)
    mode: list[np.ndarray] = field(default_factory=list)
    normalized_error: list[float] = field(default_factory=list)
    covered_fraction: list[float] = field(default_factory=list)
    snapshot_time: list[float] = field(default_factory=list)
    snapshots: list[FloatArray] = field(default_factory=list)
    activations: list[float] = field(default_factory=list)
    coverage_at: dict[float, float] = field(default_factory=dict)
    error_at: dict[float, float] = field(default_factory=dict)


@dataclass
class Safety:
    """Running safety counters over every step (and sub-step) of a run."""

    min_pair_distance: float = math.inf
    min_obstacle_clearance: float = math.inf
    steps_below_safety_radius: int = 0
    steps_inside_clearance: int = 0
    steps_outside_domain: int = 0
    steps_guard_braked: int = 0
    steps_blind_closing: int = 0
    avoidance_sign_flips: int = 0


@dataclass
class _Transit:
    target: FloatArray
    deadline: float


class Simulation:
    """One run of a scenario. `run()` steps to the final time and returns a `RunResult`."""

    def __init__(
        self, scenario: Scenario, seed: int | None = None, frame_interval: float | None = None
    ) -> None:
        """frame_interval: also keep Q every this many seconds (for animations; not saved)."""
        self.setup = build_setup(scenario, seed)
        su = self.setup
        scn = su.scenario
        self.n = su.initial_poses.shape[0]
        self.dt = scn.simulation.dt
        self.n_steps = round(scn.simulation.duration / self.dt)
        self.c_star = scn.coverage.c_star
        self.poses = su.initial_poses.copy()
        self.u = np.zeros(self.n)
        self.omega = np.zeros(self.n)
        self.mode = np.zeros(self.n, dtype=np.int8)
        g = su.grid
        self.engine: Engine = make_engine(
            scn.simulation.kernel, g, su.footprint, self.n, self.c_star,
            own=scn.coverage.memory == "own",
        )  # fmt: skip
        self.e0 = initial_error(g, self.c_star)
        self.n_domain = int(g.in_domain.sum())
        self.rng = np.random.default_rng([su.seed, 1])
        self.noise_rng = np.random.default_rng([su.seed, 2])
        self.freeze_at: dict[int, float] = {}
        for fault in scn.faults.freeze:
            self.freeze_at[fault.agent] = min(fault.time, self.freeze_at.get(fault.agent, np.inf))
        self.transit: dict[int, _Transit] = {}
        self.trace = Trace()
        self.safety = Safety()
        self.step_index = 0
        self.last_check_error = self.e0
        self.check_every = max(1, round(scn.supervisor.check_period / self.dt))
        self._snap_steps = {round(t / self.dt): t for t in scn.simulation.snapshot_times}
        self._frame_every = (
            max(1, round(frame_interval / self.dt)) if frame_interval is not None else 0
        )
        self.frames: list[FloatArray] = []
        self.frame_times: list[float] = []
        self._ckpt_steps = {round(t / self.dt): t for t in scn.simulation.checkpoints}
        self.wall_time = 0.0
        self.complete = False
        self.interrupted = False
        self.stop_signal: int | None = None
        self._started = False
        self._below = self._inside = self._outside = self._braked = False
        self._accounted: tuple[FloatArray, tuple[bool, bool, bool]] | None = None

    @property
    def _fast_guard(self) -> ModuleType | None:
        """The compiled guard (`guard_kernel`) when the numba engine runs, else None: the NumPy
        reference `safety.guard_velocities`. A property, so checkpoints hold no module."""
        if self.engine.name != "numba":
            return None
        from . import guard_kernel

        return guard_kernel

    # ---------------------------------------------------------------- coverage bookkeeping

    @property
    def q_total(self) -> FloatArray:
        """(ny*nx,) global coverage level Q (row-major over the grid)."""
        return self.engine.q_total

    @property
    def q_own(self) -> FloatArray | None:
        """(N, ny*nx) own levels Q_i in `own` memory mode, else None."""
        return self.engine.q_own

    @property
    def error(self) -> float:
        """Running global error E(t), Eq. (6)."""
        return self.engine.error

    @property
    def n_covered(self) -> int:
        """Number of cells of D with Q >= C*."""
        return self.engine.n_covered

    # ----------------------------------------------------------------------- perception

    def _perception(self, seen: FloatArray, speeds: FloatArray) -> dict[int, Neighbours]:
        """What each agent perceives (agents absent: nothing): the agents and obstacles in its S_i,
        plus, with the optional proximity ring, agents closer than `safety.ring_radius`
        (flagged omni). seen: (N, 3) poses as the agents perceive them (true or noisy);
        speeds: (N,) the u_j each agent applied last (what a neighbour can observe)."""
        su = self.setup
        fp = su.footprint
        ring = su.scenario.safety.ring_radius
        rows: defaultdict[int, list[tuple[FloatArray, float, float, float, float, bool, float]]]
        rows = defaultdict(list)  # only agents that perceive something get an entry
        pairs = close_pairs(seen[:, :2], max(fp.radius, ring))
        if not pairs.size and not su.obstacles.size:
            return {}
        if pairs.size:
            a, b = pairs[:, 0], pairs[:, 1]
            d = np.hypot(*(seen[a, :2] - seen[b, :2]).T)
            near = d < ring
            for obs, tgt in ((a, b), (b, a)):
                sees = detects(seen[obs], seen[tgt, :2], fp)
                for i, j, by_ring in zip(
                    obs[sees | near].tolist(), tgt[sees | near].tolist(),
                    (~sees & near)[sees | near].tolist(), strict=True,
                ):  # fmt: skip
                    rows[i].append(
                        (seen[j, :2], seen[j, 2], speeds[j], 0.0, su.avoidance.safety_radius,
                         bool(by_ring), fp.radius)
                    )  # fmt: skip
        if su.obstacles.size:
            obs_det = su.scenario.obstacles.clearance + su.scenario.obstacles.avoid_band
            k_obs = su.obstacles.shape[0]
            c = su.obstacles[:, :2]
            off = seen[:, None, :2] - c[None, :, :]  # (N, K, 2)
            dist = np.hypot(off[..., 0], off[..., 1])
            nearest = (
                c[None] + su.obstacles[None, :, 2:3] * off / np.maximum(dist, 1e-12)[..., None]
            )
            sees = detects(np.repeat(seen, k_obs, axis=0), nearest.reshape(-1, 2), fp).reshape(
                self.n, k_obs
            )
            for i, k in zip(*(x.tolist() for x in np.nonzero(sees)), strict=True):
                rows[i].append(
                    (c[k], 0.0, 0.0, su.obstacles[k, 2], su.scenario.obstacles.clearance, False,
                     obs_det)
                )  # fmt: skip
        out: dict[int, Neighbours] = {}
        for i in sorted(rows):
            r = rows[i]
            omni = np.array([x[5] for x in r])
            out[i] = Neighbours(
                np.array([x[0] for x in r]),
                np.array([x[1] for x in r]),
                np.array([x[2] for x in r]),
                np.array([x[3] for x in r]),
                np.array([x[4] for x in r]),
                omni if omni.any() else None,
                np.array([x[6] for x in r]),
            )
        return out

    def _seen_poses(self) -> FloatArray:
        """Poses as the agents perceive them: true, or with the scenario's Gaussian noise."""
        f = self.setup.scenario.faults
        if f.pose_noise_xy == 0 and f.pose_noise_theta == 0:
            return self.poses
        noisy = self.poses.copy()
        noisy[:, :2] += self.noise_rng.normal(0.0, f.pose_noise_xy, (self.n, 2))
        noisy[:, 2] = wrap_angle(
            noisy[:, 2] + self.noise_rng.normal(0.0, f.pose_noise_theta, self.n)
        )
        return noisy

    # -------------------------------------------------------------------------- control

    def _transit_control(self, i: int) -> tuple[float, float, bool]:
        """Pursuit of the waypoint: (u, omega, arrived)."""
        tr = self.transit[i]
        pose = self.poses[i]
        off = tr.target[:2] - pose[:2]
        dist = math.hypot(off[0], off[1])
        speed = self.setup.scenario.supervisor.transit_speed
        w_max = self.setup.gains.omega_max
        if dist > max(0.1, speed * self.dt):
            err = math.remainder(math.atan2(off[1], off[0]) - pose[2], 2 * math.pi)
            u = speed * max(0.0, math.cos(err)) * min(1.0, dist)
            return u, float(np.clip(2.0 * err, -w_max, w_max)), False
        err = math.remainder(tr.target[2] - pose[2], 2 * math.pi)
        if abs(err) > 0.05:
            return 0.0, float(np.clip(err / self.dt, -w_max, w_max)), False
        return 0.0, 0.0, True

    def _controls(
        self, base: list[tuple[float, float]], speeds: FloatArray
    ) -> tuple[FloatArray, FloatArray, np.ndarray]:
        """(u, omega, mode) of every agent from its base law and what it perceives.

        Each agent's control is `agent_control` of its own (perceived) pose, its base law and
        its own `Neighbours`: nothing else about the others reaches it.
        """
        su = self.setup
        seen = self._seen_poses()
        perceived = self._perception(seen, speeds)
        laws = np.array(base, dtype=float).reshape(self.n, 2)
        u = laws[:, 0].copy()  # an agent that perceives nothing applies its base law
        w = laws[:, 1].copy()
        mode = np.full(self.n, COVERAGE, dtype=np.int8)
        t = self.step_index * self.dt
        frozen = [i for i in self.freeze_at if self._frozen(i, t)]
        for i, neigh in perceived.items():
            if i not in frozen:
                u[i], w[i], mode[i] = agent_control(seen[i], base[i], neigh, su.avoidance, su.gains)
        for i in self.transit:
            if mode[i] == COVERAGE:
                mode[i] = TRANSIT
        for i in frozen:  # actuator failure: no motion whatever the law says
            u[i], w[i], mode[i] = 0.0, 0.0, COVERAGE
        return u, w, mode

    def _frozen(self, i: int, t: float) -> bool:
        """Has agent i's actuator failed by time t (faults.freeze)?"""
        return i in self.freeze_at and t >= self.freeze_at[i] - 1e-9

    def _check_finite(self, u: FloatArray, w: FloatArray, mode: np.ndarray) -> None:
        if math.isfinite(float(np.sum(u)) + float(np.sum(w))):
            return  # a finite sum means every entry is finite; otherwise look entry by entry
        t = self.step_index * self.dt
        for name, arr in (("u", u), ("omega", w)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                i = int(bad[0])
                term = {
                    COVERAGE: "coverage law (19)",
                    AVOID_FULL: "avoidance (22)/(32)",
                    AVOID_LINEAR: "avoidance (22)",
                    TRANSIT: "transit",
                }[int(mode[i])]
                raise SimulationError(
                    f"agent {i} at t = {t:.3f} s: {name} became {arr[i]} in the {term}"
                )

    # ------------------------------------------------------------------------ integration

    def _reach(self, u: FloatArray, w: FloatArray) -> float:
        """Largest speed any agent can actually use this step: |u|, or what the guard lets it
        move over the whole step (an agent held by the guard needs no sub-steps)."""
        su = self.setup
        if not su.scenario.safety.guard or float(np.max(np.abs(u), initial=0.0)) * self.dt <= (
            su.scenario.avoidance.max_substep
        ):
            return float(np.max(np.abs(u), initial=0.0))
        safe, _, _ = self._guard(u, w, self.dt)
        return float(np.max(np.abs(safe), initial=0.0))

    def _guard(
        self, u: FloatArray, w: FloatArray, h_: float
    ) -> tuple[FloatArray, np.ndarray, FloatArray]:
        """`safety.guard_velocities` for the current poses with this scenario's limits."""
        su = self.setup
        fast = self._fast_guard
        if fast is None:
            fn = guard_velocities
        else:  # all pairs compiled for small teams; pairs from a k-d tree beyond
            fn = fast.guard if self.n <= DENSE_MAX else fast.guard_tree
        return fn(
            self.poses, u, w, h_, su.avoidance.safety_radius, su.obstacles,
            su.scenario.obstacles.clearance, su.grid.nx * su.grid.cell, su.grid.ny * su.grid.cell,
        )  # fmt: skip

    def _guarded_move(self, u: FloatArray, w: FloatArray, h_: float) -> None:
        """Integrate one (sub-)step, through the discrete-time guard when it is on."""
        su = self.setup
        if su.scenario.safety.guard:
            _, by_pair, new = self._guard(u, w, h_)
            self._braked = self._braked or bool(np.any(by_pair))
            self.poses = new
        else:
            self.poses = unicycle_step(self.poses, u, w, h_)
        self._account_safety()

    def _blind_closing(self, before: FloatArray) -> bool:
        """Did some pair within R get closer during the step while neither saw the other?"""
        fp = self.setup.footprint
        pairs = close_pairs(before[:, :2], fp.radius)
        if not pairs.size:
            return False
        i, j = pairs[:, 0], pairs[:, 1]
        d0 = np.hypot(*(before[i, :2] - before[j, :2]).T)
        d1 = np.hypot(*(self.poses[i, :2] - self.poses[j, :2]).T)
        closing = d1 < d0 - 1e-12
        if not np.any(closing):
            return False
        i, j = i[closing], j[closing]
        seen = detects(before[i], before[j, :2], fp) | detects(before[j], before[i, :2], fp)
        return bool(np.any(~seen))

    def _account_safety(self) -> None:
        """Fold the safety state of the current poses into this step's flags and the minima."""
        pos = self.poses[:, :2]
        if self._accounted is None or not np.array_equal(self._accounted[0], pos):
            self._accounted = (pos.copy(), self._safety_state(pos))  # else: nobody moved
        below, inside, outside = self._accounted[1]
        self._below |= below
        self._inside |= inside
        self._outside |= outside

    def _safety_state(self, pos: FloatArray) -> tuple[bool, bool, bool]:
        """(pair below r, agent inside a clearance, agent outside D) at positions pos; updates
        the running minima."""
        su = self.setup
        s = self.safety
        wd, ht = su.grid.nx * su.grid.cell, su.grid.ny * su.grid.cell
        if self._fast_guard is not None and self.n <= DENSE_MAX:  # the same, compiled
            dmin, g, out = self._fast_guard.safety_state(pos, su.obstacles, wd, ht)
        else:
            dmin = nearest_distance(pos)  # inf for fewer than two agents
            g = float(obstacle_gaps(pos, su.obstacles).min()) if su.obstacles.size else math.inf
            out = np.any((pos[:, 0] < 0) | (pos[:, 0] > wd) | (pos[:, 1] < 0) | (pos[:, 1] > ht))
        s.min_pair_distance = min(s.min_pair_distance, dmin)
        if su.obstacles.size:
            s.min_obstacle_clearance = min(s.min_obstacle_clearance, g)
        return (
            dmin < su.avoidance.safety_radius,
            bool(su.obstacles.size) and g < su.scenario.obstacles.clearance,
            bool(out),
        )

    # ----------------------------------------------------------------------- supervisor

    def _supervise(self) -> None:
        su = self.setup
        scn = su.scenario
        k = self.step_index
        if not scn.supervisor.enabled or k == 0 or k % self.check_every or self.transit:
            return
        self.engine.resync()
        e_prev, self.last_check_error = self.last_check_error, self.error
        if not is_stalled(
            self.error,
            e_prev,
            scn.supervisor.check_period,
            self.e0,
            scn.supervisor.stall_rate,
            tol=1e-12,
        ):
            return
        q = self.q_total.reshape(su.grid.ny, su.grid.nx)
        movable = [i for i in range(self.n) if not self._frozen(i, k * self.dt)]
        chosen = select_waypoints(
            q,
            su.grid,
            self.poses,
            movable,
            su.obstacles,
            su.footprint,
            self.c_star,
            su.rules,
            self.rng,
            self.engine.coverage_rate,
        )
        if not chosen:
            return
        self.trace.activations.append(k * self.dt)
        jumped = []
        for i, pose in chosen.items():
            if scn.supervisor.transit == "jump":
                self.poses[i] = pose
                jumped.append(i)
            else:
                dist = float(np.hypot(*(pose[:2] - self.poses[i, :2])))
                deadline = k * self.dt + 3.0 * dist / scn.supervisor.transit_speed + 30.0
                self.transit[i] = _Transit(pose, deadline)
        if jumped:
            self.engine.sample(self.poses, jumped)

    # ------------------------------------------------------------------------- stepping

    def _record(self) -> None:
        tr = self.trace
        tr.time.append(self.step_index * self.dt)
        tr.poses.append(self.poses.copy())
        tr.u.append(self.u.copy())
        tr.omega.append(self.omega.copy())
        tr.mode.append(self.mode.copy())
        tr.normalized_error.append(self.error / self.e0)
        tr.covered_fraction.append(self.n_covered / self.n_domain)

    def _observe(self) -> None:
        """Snapshots, checkpoints and the record at the current step (after the closing half)."""
        k = self.step_index
        if k in self._snap_steps:
            self.trace.snapshot_time.append(self._snap_steps[k])
            self.trace.snapshots.append(self.q_total.copy())
        if k in self._ckpt_steps:
            self.trace.coverage_at[self._ckpt_steps[k]] = self.n_covered / self.n_domain
            self.trace.error_at[self._ckpt_steps[k]] = self.error / self.e0
        if self._frame_every and k % self._frame_every == 0:
            self.frames.append(self.q_total.astype(np.float32))
            self.frame_times.append(k * self.dt)

    def step(self) -> None:
        """Advance one dt from step_index; the engine holds S_i at the current poses and Q
        with the previous interval closed."""
        su = self.setup
        dt = self.dt
        self._supervise()
        # (18) from Q(t), and the opening half of the trapezoid Q += dt/2 S(t) in the same pass
        # over Q; its change of E is committed after the record of t
        a, after_open = self.engine.integrals_then_deposit(self.poses[:, 2], 0.5 * dt)
        base: list[tuple[float, float]] = []
        for i in range(self.n):
            if i in self.transit:
                tu, tw, arrived = self._transit_control(i)
                if arrived or self.step_index * dt > self.transit[i].deadline:
                    del self.transit[i]
                else:
                    base.append((tu, tw))
                    continue
            base.append(local_coverage_control(float(a[i, 1]), float(a[i, 2]), su.gains))
        u, w, mode = self._controls(base, self.u)
        self._check_finite(u, w, mode)
        avoiding = (mode == AVOID_FULL) | (mode == AVOID_LINEAR)
        was = (self.mode == AVOID_FULL) | (self.mode == AVOID_LINEAR)
        flips = avoiding & was & (np.sign(u) * np.sign(self.u) < 0)
        self.safety.avoidance_sign_flips += int(flips.sum())
        self.u, self.omega, self.mode = u, w, mode
        if self.step_index % su.scenario.simulation.record_every == 0:
            self._record()
        self.engine.commit(after_open)
        self._below = self._inside = self._outside = self._braked = False
        start_poses = self.poses.copy()
        n_sub = max(1, math.ceil(self._reach(u, w) * dt / su.scenario.avoidance.max_substep))
        h_ = dt / n_sub
        speeds = u
        for sub in range(n_sub):
            if sub > 0:
                u, w, _ = self._controls(base, speeds)
                self._check_finite(u, w, mode)
                speeds = u
            self._guarded_move(u, w, h_)
        if not np.all(np.isfinite(self.poses)):
            i = int(np.flatnonzero(~np.all(np.isfinite(self.poses), axis=1))[0])
            raise SimulationError(
                f"agent {i} at t = {self.step_index * dt:.3f} s: pose became {self.poses[i]} "
                "in the unicycle integration (1)"
            )
        s = self.safety
        s.steps_below_safety_radius += int(self._below)
        s.steps_inside_clearance += int(self._inside)
        s.steps_outside_domain += int(self._outside)
        s.steps_guard_braked += int(self._braked)
        if not np.array_equal(start_poses[:, :2], self.poses[:, :2]):
            s.steps_blind_closing += int(self._blind_closing(start_poses))
        self.step_index += 1
        moved = np.flatnonzero(np.any(self.poses != start_poses, axis=1))
        if moved.size:  # an agent that did not move keeps its footprint sample
            self.engine.sample(self.poses, None if moved.size == self.n else moved.tolist())
        self.engine.deposit(0.5 * dt)
        self._observe()

    def _start(self) -> None:
        """Account for the initial state and sample the first footprints (once per run)."""
        self._below = self._inside = self._outside = self._braked = False
        self._account_safety()
        self.safety.steps_below_safety_radius += int(self._below)
        self.safety.steps_outside_domain += int(self._outside)
        self.safety.steps_inside_clearance += int(self._inside)
        self.engine.sample(self.poses)
        self._observe()
        self._started = True

    def run(
        self,
        progress: Callable[[Simulation], None] | None = None,
        every: int = 200,
        checkpoint: Callable[[Simulation], None] | None = None,
        checkpoint_every: float | None = None,
    ) -> RunResult:
        """Step to the final time (or on from where a resumed run stopped).

        progress(sim) is called every `every` steps; checkpoint(sim) every `checkpoint_every`
        simulated seconds. Ctrl-C (SIGINT) or SIGTERM stops the run at the next step boundary,
        so the state stays consistent: the result then has complete = False and `stop_signal`
        says which signal (a second signal interrupts at once). `wall_time` sums all segments of
        a resumed run. A non-finite state raises SimulationError after recording `failure`.
        """
        from .result import RunResult

        start = _time.perf_counter()
        if not getattr(self, "_started", False):
            self._start()
        ck_steps = (
            max(1, round(checkpoint_every / self.dt)) if checkpoint and checkpoint_every else 0
        )
        self.interrupted = False
        with _stop_on_sigint() as stop:
            try:
                while self.step_index < self.n_steps and not stop.requested:
                    self.step()
                    if progress is not None and self.step_index % every == 0:
                        progress(self)
                    if ck_steps and self.step_index % ck_steps == 0 and checkpoint is not None:
                        now = _time.perf_counter()  # the checkpoint holds the time so far
                        self.wall_time += now - start
                        start = now
                        checkpoint(self)
            finally:
                self.wall_time += _time.perf_counter() - start
            self.interrupted = stop.requested
            self.stop_signal = stop.signum
        if self.step_index >= self.n_steps:
            self.u = np.zeros(self.n)
            self.omega = np.zeros(self.n)
            self.engine.resync()
            self._record()
            self.complete = True
        if progress is not None:
            progress(self)
        return RunResult.from_simulation(self)

    def partial_result(self) -> RunResult:
        """The result so far (complete = False unless the run has finished)."""
        from .result import RunResult

        return RunResult.from_simulation(self)


class _StopFlag:
    requested = False
    signum: int | None = None


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def _stop_on_sigint() -> Iterator[_StopFlag]:
    """While active, the first SIGINT or SIGTERM sets a flag instead of raising or ending the
    process (main thread only); a second one raises KeyboardInterrupt."""
    flag = _StopFlag()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum: int, frame: object) -> None:
        if flag.requested:
            raise KeyboardInterrupt
        flag.requested = True
        flag.signum = signum

    previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield flag
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


__all__ = ["Setup", "Simulation", "SimulationError", "build_setup"]
