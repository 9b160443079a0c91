"""The record of a run: the trace, the safety counters and the motion statistics.

`Recorder` is the only writer; the loop hands it the state at the moments the result needs
(docs/result-format.md), and `Recorder.record(...)` returns a `RunRecord`, the frozen value a
`RunResult` is built from (the result never sees the simulator).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..model.edges import inside_edges, polygon_gaps
from ..model.geometry import FloatArray, max_abs, outside_rectangle
from ..model.neighbours import DENSE_MAX, nearest_distance
from ..model.safety import GuardDomain, compiled_guard, obstacle_gaps
from ..world.setup import Setup


@dataclass
class Trace:
    """Recorded history of a run (see docs/result-format.md); filled by `Recorder`.

    jumped: per recorded instant, (N,) bool: the agents a supervisor activation moved at once
    since the previous record.
    """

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
    jumped: list[np.ndarray] = field(default_factory=list)


@dataclass
class Safety:
    """Running safety counters over every step (and sub-step) of a run."""

    min_pair_distance: float = math.inf
    min_obstacle_clearance: float = math.inf
    steps_below_safety_radius: int = 0
    steps_inside_clearance: int = 0
    steps_outside_domain: int = 0
    steps_guard_braked: int = 0
    steps_guard_limited: int = 0
    steps_speed_limited: int = 0
    steps_turn_limited: int = 0
    steps_blind_closing: int = 0
    avoidance_sign_flips: int = 0


@dataclass
class Motion:
    """What the agents actually drove (after the limits and the guard; jumps apart).

    path_length: (N,) distance driven [m], sum of |u| h over the (sub-)steps (the exact arc
    length of (1)); speed_max [m/s], turn_rate_max [rad/s]: the largest |u|, |omega| applied;
    jump_length: (N,) distance moved by supervisor jumps [m].
    """

    path_length: FloatArray
    jump_length: FloatArray
    speed_max: float = 0.0
    turn_rate_max: float = 0.0


@dataclass(frozen=True)
class RunRecord:
    """Everything a `RunResult` is built from, taken when the run stopped.

    q_total: (ny*nx,) final Q; steps: steps taken; error, e0: final and initial E (6);
    n_covered, n_domain: cells with Q >= C* and cells of D; kernel: the engine's name;
    frames: (F, ny*nx) float32 coverage frames kept for an animation, frame_times: (F,) [s].
    """

    setup: Setup
    trace: Trace
    safety: Safety
    motion: Motion
    q_total: FloatArray
    n: int
    steps: int
    dt: float
    complete: bool
    wall_time: float
    error: float
    e0: float
    n_covered: int
    n_domain: int
    kernel: str
    frames: list[FloatArray]
    frame_times: list[float]
    stop_reason: str | None = None
    """why a finished run ended: "duration" or "covered" (simulation.stop_at_covered)"""
    command: str | None = None
    """the command line that made the run (result.nc's `history`); None: a library call"""
    network: dict[str, int] | None = None
    """under `[network]`: the memory's counters (`NetworkMemory.counters`); else None"""


def safety_state(pos: FloatArray, domain: GuardDomain, compiled: bool) -> tuple[float, float, bool]:
    """(nearest pair distance, smallest obstacle gap, some agent outside D) at pos (N, 2);
    inf where there is no pair / no obstacle. compiled: `kernels.safety.safety_state` (up to
    `neighbours.DENSE_MAX` agents). With the polygonal domain of `domain` outside it or in a
    hole is outside D, and the polygon obstacles' true distances count as obstacle gaps."""
    if compiled and pos.shape[0] <= DENSE_MAX:
        # C order, as the guard's poses: the kernels it shares with the guard compile once
        dmin, g, out = compiled_guard().safety_state(np.ascontiguousarray(pos), domain.packed)
        return float(dmin), float(g), bool(out)
    obstacles, shapes = domain.obstacles, domain.shapes
    dmin = nearest_distance(pos)  # inf for fewer than two agents
    g = float(obstacle_gaps(pos, obstacles).min()) if obstacles.size else math.inf
    out = bool(np.any(outside_rectangle(pos, domain.width, domain.height)))
    if shapes is not None:  # docs/shapes.md
        if shapes.n_polygons and pos.shape[0]:
            g = min(g, float(polygon_gaps(pos, shapes).min()))
        if shapes.walls.size:
            out = out or not bool(np.all(inside_edges(pos, shapes.walls)))
    return dmin, g, out


class Recorder:
    """Owns the trace, the safety counters and the motion statistics of one run."""

    # the (shape, bytes) of the positions `account` saw last and their state (a class default:
    # a checkpoint of before issue 27 has none)
    _last_state: tuple[tuple[tuple[int, ...], bytes], tuple[bool, bool, bool]] | None = None

    def __init__(self, su: Setup, n: int, compiled: bool, frame_every: int) -> None:
        self.su = su
        self.n = n
        self.compiled = compiled
        self.domain = su.guard_domain
        self.frame_every = frame_every
        self.trace = Trace()
        self.safety = Safety()
        self.motion = Motion(np.zeros(n), np.zeros(n))
        self.frames: list[FloatArray] = []
        self.frame_times: list[float] = []
        self._pending_jumps = np.zeros(n, dtype=bool)
        self._jumps_pending = False  # some activation since the last record
        self._no_jumps = np.zeros(n, dtype=bool)
        self._no_jumps.flags.writeable = False
        self._below = self._inside = self._outside = self._braked = False
        self._limited = self._speed = self._turn = False
        self._last_state = None

    # -------------------------------------------------------------------------- safety

    def begin_step(self) -> None:
        """Clear the per-step flags (a step counts once however many sub-steps it has)."""
        self._below = self._inside = self._outside = self._braked = False
        self._limited = self._speed = self._turn = False

    def braked(self, any_pair: bool, any_agent: bool = False) -> None:
        """The guard braked some agent for a pair (any_pair), or for anything: a pair, a wall,
        an obstacle (any_agent), during this step."""
        self._braked = self._braked or any_pair
        self._limited = self._limited or any_agent or any_pair

    def limited(self, speed: bool = False, turn: bool = False) -> None:
        """The common limits cut some agent's |u| (speed) or |omega| (turn) this step."""
        self._speed = self._speed or speed
        self._turn = self._turn or turn

    def account(self, poses: FloatArray) -> None:
        """Fold the safety state of poses (N, 3) into this step's flags and the minima. The
        state is a function of the positions' bits: positions with the bits of the last ones
        (nobody moved) reuse its state, compared as bytes (one copy, no NumPy ufuncs)."""
        pos = poses[:, :2]
        key = (pos.shape, pos.tobytes())
        last = self._last_state
        if last is None or last[0] != key:
            last = self._last_state = (key, self._state(pos))  # else: nobody moved
        below, inside, outside = last[1]
        self._below |= below
        self._inside |= inside
        self._outside |= outside

    def account_known(self, poses: FloatArray, dmin: float, out: bool) -> None:
        """`account` of poses (N, 3) in a rectangle (no polygons) whose smallest pair distance
        dmin and outside-D flag `out` the caller has computed as `safety_state` does
        (`kernels.integrator.tree_move`): the obstacle gaps alone are computed here. The state is a
        function of the positions, so folding it in anew, rather than reusing the state of
        unchanged positions, changes nothing."""
        obstacles = self.domain.obstacles
        pos = poses[:, :2]
        g = float(obstacle_gaps(pos, obstacles).min()) if obstacles.size else math.inf
        below, inside, outside = self._fold(dmin, g, out)
        self._below |= below
        self._inside |= inside
        self._outside |= outside

    def _state(self, pos: FloatArray) -> tuple[bool, bool, bool]:
        return self._fold(*safety_state(pos, self.domain, self.compiled))

    def _fold(self, dmin: float, g: float, out: bool) -> tuple[bool, bool, bool]:
        """Fold a safety state (`safety_state`'s three numbers) into the minima: the flags
        (below r, inside the clearance, outside D)."""
        su, s, lp, d = self.su, self.safety, self.su.loop, self.domain
        s.min_pair_distance = min(s.min_pair_distance, dmin)
        any_obstacle = bool(d.obstacles.size) or d.poly_start.size > 1  # circles or polygons
        if any_obstacle:
            s.min_obstacle_clearance = min(s.min_obstacle_clearance, g)
        return (
            dmin < su.avoidance.safety_radius,
            any_obstacle and g < lp.clearance,
            out,
        )

    def start(self, poses: FloatArray) -> None:
        """Account for the initial state (it counts as a step for the unsafe counters)."""
        self.begin_step()
        self.account(poses)
        s = self.safety
        s.steps_below_safety_radius += int(self._below)
        s.steps_outside_domain += int(self._outside)
        s.steps_inside_clearance += int(self._inside)

    def end_step(self, blind: bool) -> None:
        """Add this step's flags to the counters; blind: a pair closed unseen."""
        s = self.safety
        s.steps_below_safety_radius += int(self._below)
        s.steps_inside_clearance += int(self._inside)
        s.steps_outside_domain += int(self._outside)
        s.steps_guard_braked += int(self._braked)
        s.steps_guard_limited += int(self._limited)
        s.steps_speed_limited += int(self._speed)
        s.steps_turn_limited += int(self._turn)
        s.steps_blind_closing += int(blind)

    def sign_flips(self, count: int) -> None:
        self.safety.avoidance_sign_flips += count

    # ----------------------------------------------------------------- events and state

    def activation(self, t: float, jumped: list[int], distances: list[float]) -> None:
        """A supervisor activation at t that moved `jumped` at once, each this far [m]."""
        self.trace.activations.append(t)
        self._pending_jumps[jumped] = True
        self._jumps_pending = True
        self.motion.jump_length[jumped] += distances

    def drove(self, u: FloatArray, omega: FloatArray, h: float) -> None:
        """Motion statistics of one (sub-)step of length h [s] at the applied (N,) u, omega."""
        m = self.motion
        speed = np.abs(u)
        m.path_length += speed * h
        if speed.size:
            m.speed_max = max(m.speed_max, max_abs(u))
            m.turn_rate_max = max(m.turn_rate_max, max_abs(omega))

    def drove_maxima(self, speed_max: float, turn_max: float) -> None:
        """`drove` for a caller that has added |u| h to `motion.path_length` itself
        (`kernels.integrator.guarded_move`): fold in the (sub-)step's largest |u|, |omega|."""
        if self.n:
            m = self.motion
            m.speed_max = max(m.speed_max, speed_max)
            m.turn_rate_max = max(m.turn_rate_max, turn_max)

    def record(
        self, t: float, poses: FloatArray, u: FloatArray, omega: FloatArray, mode: np.ndarray,
        normalized_error: float, covered_fraction: float,
    ) -> None:  # fmt: skip
        """The state at a recorded instant."""
        tr = self.trace
        tr.time.append(t)
        tr.poses.append(poses.copy())
        tr.u.append(u.copy())
        tr.omega.append(omega.copy())
        tr.mode.append(mode.copy())
        tr.normalized_error.append(normalized_error)
        tr.covered_fraction.append(covered_fraction)
        if self._jumps_pending:
            tr.jumped.append(self._pending_jumps.copy())
            self._pending_jumps[:] = False
            self._jumps_pending = False
        else:  # no jump since the last record: one shared read-only row (the result copies)
            tr.jumped.append(self._no_jumps)

    def observes(self, step: int) -> bool:
        """Does `observe` keep anything at `step` (a snapshot, a checkpoint or a frame)?"""
        lp = self.su.loop
        return (
            step in lp.snapshot_steps
            or step in lp.checkpoint_steps
            or bool(self.frame_every and step % self.frame_every == 0)
        )

    def observe(
        self, step: int, q_total: FloatArray, normalized_error: float, covered_fraction: float
    ) -> None:
        """Snapshots, checkpoints and animation frames at `step` (after its closing half)."""
        lp = self.su.loop
        if step in lp.snapshot_steps:
            self.trace.snapshot_time.append(lp.snapshot_steps[step])
            self.trace.snapshots.append(q_total.copy())
        if step in lp.checkpoint_steps:
            self.trace.coverage_at[lp.checkpoint_steps[step]] = covered_fraction
            self.trace.error_at[lp.checkpoint_steps[step]] = normalized_error
        if self.frame_every and step % self.frame_every == 0:
            self.frames.append(q_total.astype(np.float32))
            self.frame_times.append(step * lp.dt)


__all__ = ["Motion", "Recorder", "RunRecord", "Safety", "Trace", "safety_state"]
