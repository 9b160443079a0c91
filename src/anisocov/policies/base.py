"""The policy interface: what the loop gives a controller and what it takes back.

A policy maps each agent's local view to its nominal controls (u, omega). The loop
(`simulation.Simulation`) owns everything else, and applies it to every policy alike:
perception (the neighbours inside S_i, pose noise), actuator faults, the common speed and
turn-rate limits of `[policy]`, the discrete-time safety guard, the coverage integral (4), the
record. A step of the loop calls, in this order:

1. `supervise(obs)` once per step, before the footprint integrals. A centralised layer (the
   paper's Sec. V supervisor) may return an `Activation` whose `jumps` move agents at once; the
   loop teleports them, resamples their footprints and records who jumped. Default: None.
2. `nominal(obs)` once per step: (N, 2) [u, omega] from the agent's own pose, its footprint
   integrals (18) and its coverage memory (`obs.memory`). These are held over the step.
3. `react(obs, nominal, percept)` at the step start and again at every integration sub-step:
   (u, omega, mode) from the nominal controls and what each agent perceives now
   (`percept.neighbours[i]`: agents and obstacles inside S_i). Default: the nominal controls,
   mode COVERAGE. The paper's switching law (Theorem 2) lives here.

Locality. `Observation` and `Percept` carry every agent's row so that a policy can be written
with arrays, but a local policy (the paper's and the baselines') computes agent i's controls
from row i, `percept.neighbours[i]` and `obs.memory.level(i)` only. A centralised layer (the
supervisor, the CVT partition) says so in its docstring.

Randomness comes from `PolicyContext.rng`, seeded from the run's seed; a policy keeps no
global state. A policy is pickled with the run's checkpoint.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np

from ..config.registry import SensorKind
from ..model.control import COVERAGE, Neighbours
from ..model.geometry import FloatArray

if TYPE_CHECKING:
    from ..world.setup import Setup


class CoverageMemory(Protocol):
    """Read access to the coverage levels (the loop's engine behind a strategy object).

    level(i): (ny, nx) the level Q agent i is given ("shared": the broadcast Q, "own": its Q_i);
    shared(): (ny, nx) the global Q; error(): the global error E(t) (6), recomputed exactly
    from Q; coverage_rate(pose): -e~ of (15) at a candidate pose on the global Q (occluded
    when occlusion is on); sees(pose, point): is the point visible from the pose (occlusion)?
    """

    kind: str

    def level(self, i: int) -> FloatArray: ...

    def shared(self) -> FloatArray: ...

    def error(self) -> float: ...

    def coverage_rate(self, pose: FloatArray) -> float: ...

    def sees(self, pose: FloatArray, point: FloatArray) -> bool: ...


@dataclass(slots=True)
class Observation:
    """The state a policy sees at the start of a step.

    t: time [s]; step: step index; poses: (N, 3) [x, y, theta] true poses (each agent knows
    its own); integrals: (N, 3) a_i0, a_i1, a_i2 of Eq. (18) from the level each agent is
    given; active: (N,) bool, False for an agent whose actuator has failed (faults.freeze);
    memory: the coverage levels (see `CoverageMemory`); applied: (N, 2) [u, omega] each agent
    drove over the last step, after the limits and the guard (zeros at the start; what its
    odometry measures), or None where the caller has none.
    """

    t: float
    step: int
    poses: FloatArray
    integrals: FloatArray
    active: np.ndarray
    memory: CoverageMemory
    applied: FloatArray | None = None


@dataclass(slots=True)
class Percept:
    """What the agents perceive at one (sub-)step.

    seen: (N, 3) poses as perceived (true, or with the scenario's pose noise); neighbours:
    agent index -> `Neighbours` inside its S_i (agents that perceive nothing are absent);
    speeds: (N,) the u each agent applied last (what a neighbour can observe).
    """

    seen: FloatArray
    neighbours: dict[int, Neighbours]
    speeds: FloatArray


@dataclass(frozen=True)
class Activation:
    """A supervisor activation: the agents it moves at once (index -> (3,) pose); empty when
    it sends them by simulated transit instead."""

    jumps: dict[int, FloatArray]


@dataclass(frozen=True)
class PolicyContext:
    """What a policy may use to set itself up: the run's setup (grid, footprint, gains,
    obstacles, scenario), its step dt, the team size and a seeded generator of its own.
    trust_code: the user allowed this run to import and run code its scenario names (a user
    policy, a learned model; `policies.require_trust`)."""

    setup: Setup
    dt: float
    n: int
    rng: np.random.Generator
    trust_code: bool = False


class Policy(ABC):
    """A controller for the whole team; see the module docstring for the call order."""

    name: ClassVar[str] = "policy"

    sensor: ClassVar[SensorKind] = "sector"
    """The sensor the loop deposits coverage with (Eq. (4)) for this policy: "sector", the
    scenario's camera (`sensing.Footprint`), or "disc", the disc of the sector's int S dp (the
    isotropic baseline's); `world.sensors` builds it. Perception (what lies inside S_i)
    always uses the sector."""

    def __init__(self, ctx: PolicyContext) -> None:
        self.ctx = ctx

    def supervise(self, obs: Observation) -> Activation | None:
        """A centralised activation at this step, or None (the default: none)."""
        return None

    def supervises(self, step: int) -> bool:
        """May `supervise` act (return an activation or change the policy's state) at this
        step? False lets the loop skip the call and the observation built for it. Default:
        True wherever a subclass overrides `supervise` (a policy that supervises only now and
        then says when, as the paper's does)."""
        return type(self).supervise is not Policy.supervise

    @abstractmethod
    def nominal(self, obs: Observation) -> FloatArray:
        """(N, 2) [u, omega] nominal controls, held over the step."""

    def react(
        self, obs: Observation, nominal: FloatArray, percept: Percept
    ) -> tuple[FloatArray, FloatArray, np.ndarray]:
        """(u (N,), omega (N,), mode (N,) int8) from the nominal controls and the percept.
        Default: the nominal controls, mode COVERAGE (no reaction to neighbours; the loop's
        guard still keeps the team safe)."""
        u = np.array(nominal[:, 0], dtype=float)
        w = np.array(nominal[:, 1], dtype=float)
        return u, w, np.full(u.shape[0], COVERAGE, dtype=np.int8)


__all__ = ["Activation", "CoverageMemory", "Observation", "Percept", "Policy", "PolicyContext"]
