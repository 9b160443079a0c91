"""Finite bounds of the learning environments' observations, where the model gives them
(docs/rl.md, "Observation bounds"). Each is derived, not measured:

- `map` channel 0, the deficit max(C*(p) - Q(p), 0): Q >= 0 (coverage only accumulates,
  S >= 0), so 0 <= deficit <= max_p C*(p) (`priority.max_target`; C* without a map).
  Channel 1 is an indicator, in {0, 1}.
- `self`, the applied (u, omega): the loop applies the agent's own action, clipped to or
  checked against the action box [-u_max, u_max] x [-w_max, w_max], and the guard only scales
  u by a factor in [0, 1] (`safety.guard`), so |u| <= u_max, |omega| <= w_max. Not bounded
  when the paper law drives the agent (an expert step) and the scenario sets no loop limits:
  the law's speed may exceed the coverage bound on the grid (docs/errata.md sec. 10).
- `neighbours`: rows only for agents at distance d < R_i, and [dx, dy] is the offset rotated
  into the agent's frame, so |dx|, |dy| <= d < R <= max_i R_i; [cos, sin] in [-1, 1].
- state: positions in [0, width] x [0, height] (every domain lies in it) when the
  guard is on (it keeps every agent in D; with it off an agent can drive out: unbounded);
  headings in (-pi, pi] after any move (`dynamics.unicycle` wraps them), at reset at most
  max(pi, max |theta| of `agents.poses`); the deficit as `map`'s channel 0.

The bounds are float32, as the spaces: float32 rounding is monotone, so a float64 value within a
bound casts to a float32 value within the float32 bound. The neighbour and position bounds get
one float32 step of margin for the rotation's and the cell sums' rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from ..config.scenario import Scenario
from ..policies.observation import ObsSpec, action_bounds
from ..world.priority import max_target

F32 = np.float32


def _up(v: float) -> np.float32:
    """float32(v) and one float32 step up (a margin for rounding)."""
    return np.nextafter(F32(v), F32(np.inf))


@dataclass(frozen=True)
class ObservationBounds:
    """The bounds of a scenario's observations: c_star_max = max C* (the deficit's bound),
    u_max, w_max the action box, radius_max = max_i R_i, extent (x0, x1, y0, y1) [m] the
    positions' box or None (guard off), heading_max the headings' bound [rad], width W and
    k = K of `ObsSpec`."""

    c_star_max: float
    u_max: float
    w_max: float
    radius_max: float
    extent: tuple[float, float, float, float] | None
    heading_max: float
    width: int
    k: int

    def map_space(self, lead: tuple[int, ...] = ()) -> spaces.Box:
        """Box(0, [C*max, 1] per channel, lead + (2, W, W), float32)."""
        w = self.width
        high = np.empty((*lead, 2, w, w), dtype=F32)
        high[..., 0, :, :] = F32(self.c_star_max)
        high[..., 1, :, :] = 1.0
        return spaces.Box(np.zeros_like(high), high, dtype=F32)

    def self_space(self, bounded: bool, lead: tuple[int, ...] = ()) -> spaces.Box:
        """Box of the applied (u, omega), lead + (2,): the action box, or unbounded."""
        hi = np.array([self.u_max, self.w_max], dtype=F32) if bounded else np.full(2, np.inf, F32)
        high = np.broadcast_to(hi, (*lead, 2)).copy()
        return spaces.Box(-high, high, dtype=F32)

    def neighbours_space(self, lead: tuple[int, ...] = ()) -> spaces.Box:
        """Box of the neighbour rows, lead + (K, 4): [dx, dy] within R_max, [cos, sin] in
        [-1, 1]."""
        hi = np.array([_up(self.radius_max), _up(self.radius_max), 1.0, 1.0], dtype=F32)
        high = np.broadcast_to(hi, (*lead, self.k, 4)).copy()
        return spaces.Box(-high, high, dtype=F32)

    def agent_space(self, self_bounded: bool) -> spaces.Dict:
        """One agent's observation space (the PettingZoo and single-agent envs)."""
        return spaces.Dict(
            {
                "map": self.map_space(),
                "self": self.self_space(self_bounded),
                "neighbours": self.neighbours_space(),
                "mask": spaces.MultiBinary(self.k),
            }
        )

    def state_bounds(self, n: int, cells: int) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) float32 of the global state: n poses [x, y, theta] then `cells`
        deficits."""
        low = np.empty(3 * n + cells, dtype=F32)
        high = np.empty_like(low)
        if self.extent is None:
            low[: 3 * n : 3], high[: 3 * n : 3] = -np.inf, np.inf
            low[1 : 3 * n : 3], high[1 : 3 * n : 3] = -np.inf, np.inf
        else:
            x0, x1, y0, y1 = self.extent
            low[: 3 * n : 3], high[: 3 * n : 3] = -_up(-x0), _up(x1)
            low[1 : 3 * n : 3], high[1 : 3 * n : 3] = -_up(-y0), _up(y1)
        low[2 : 3 * n : 3], high[2 : 3 * n : 3] = -_up(self.heading_max), _up(self.heading_max)
        low[3 * n :], high[3 * n :] = 0.0, F32(self.c_star_max)
        return low, high


def observation_bounds(scn: Scenario, obs: ObsSpec) -> ObservationBounds:
    """The bounds of `scn`'s observations with the observation shape `obs` (module docstring)."""
    u_max, w_max = action_bounds(scn)
    radii = [scn.sensing.radius, *(g.radius for g in scn.agents.group if g.radius is not None)]
    d = scn.domain  # the grid and every domain lie in [0, width] x [0, height]
    extent = (0.0, float(d.width), 0.0, float(d.height)) if scn.safety.guard else None
    given = [abs(float(p[2])) for p in scn.agents.poses]
    return ObservationBounds(
        c_star_max=max_target(scn),
        u_max=u_max,
        w_max=w_max,
        radius_max=float(max(radii)),
        extent=extent,
        heading_max=max([math.pi, *given]),
        width=obs.width,
        k=obs.max_neighbours,
    )


__all__ = ["ObservationBounds", "observation_bounds"]
