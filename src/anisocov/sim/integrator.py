"""One (sub-)step of the unicycle (1) through the discrete-time guard, with its books.

`Integrator` holds what the loop's moves need that stays fixed over a run: the scenario's guard
parameters, the rectangle of D, and which guard runs: the NumPy reference
`safety.guard_velocities` (NumPy engine), or the compiled `guard_kernel` over all pairs (small
teams, up to `neighbours.DENSE_MAX` agents) or over a k-d tree's pairs (`guard_tree`, larger
teams). `move` returns the new poses and the [u, omega] each agent drove, and keeps the
recorder's books of the move (braked, path length, speed maxima, safety state). For a small
team on the compiled engine the guard and the books are one compiled call
(`step_kernel.guarded_move`, issue 16), with the same numbers as the step-by-step
`move_reference` (tests/test_step_speed.py). The loop (`simulation.Simulation`) keeps the state:
an integrator holds none.
"""

from __future__ import annotations

import functools
from types import ModuleType

import numpy as np

from ..model.dynamics import unicycle_step
from ..model.geometry import FloatArray, max_abs
from ..model.neighbours import DENSE_MAX
from ..model.safety import compiled_guard, guard_velocities
from ..world.setup import Setup
from .recorder import Recorder


class Integrator:
    """The guarded move of a run: su, the run's setup; n, the team size; compiled: the numba
    engine runs (the compiled guard); fused: the guard is on and compiled over all pairs, so
    `move` is one compiled call (set False to take `move_reference`, as the tests do)."""

    def __init__(self, su: Setup, n: int, compiled: bool) -> None:
        self.su = su
        self.n = n
        self.compiled = compiled
        self.fused = su.loop.guard and compiled and n <= DENSE_MAX
        # beyond DENSE_MAX in a rectangle: the k-d tree guard and the books in one call
        self.tree_fused = su.loop.guard and compiled and n > DENSE_MAX and su.shapes is None
        self.width = su.grid.nx * su.grid.cell  # the rectangle of D [m] (the guard's walls)
        self.height = su.grid.ny * su.grid.cell

    def guard(
        self, poses: FloatArray, u: FloatArray, w: FloatArray, h_: float
    ) -> tuple[FloatArray, np.ndarray, FloatArray]:
        """`safety.guard_velocities` at (N, 3) poses with this scenario's limits: (u_safe (N,),
        braked by a pair (N,) bool, guarded poses (N, 3))."""
        su = self.su
        fast = compiled_guard() if self.compiled else None
        args = (
            poses, u, w, h_, su.avoidance.safety_radius, su.obstacles, su.loop.clearance,
            self.width, self.height,
        )  # fmt: skip
        if su.shapes is not None:  # polygonal domain or obstacles (docs/shapes.md)
            if fast is None:
                return guard_velocities(*args, su.shape_arrays)
            fn = fast.guard_shapes if self.n <= DENSE_MAX else fast.guard_tree
            return fn(*args, *su.shape_arrays.astuple())
        if fast is None:
            return guard_velocities(*args)
        # all pairs compiled for small teams; pairs from a k-d tree beyond
        return (fast.guard if self.n <= DENSE_MAX else fast.guard_tree)(*args)

    def reach(self, poses: FloatArray, u: FloatArray, w: FloatArray, dt: float) -> float:
        """Largest speed any agent can actually use over the step dt: |u|, or what the guard
        lets it move over the whole step (an agent held by the guard needs no sub-steps)."""
        lp = self.su.loop
        fastest = max_abs(u)
        if not lp.guard or fastest * dt <= lp.max_substep:
            return fastest
        if self.tree_fused:  # the guard as `tree_move` runs it, in one compiled call
            su = self.su
            done, reach = _step_kernel().tree_reach(
                poses, u, w, dt, su.avoidance.safety_radius, su.obstacles, su.loop.clearance,
                self.width, self.height,
            )  # fmt: skip
            if done:
                return float(reach)
        safe, _, _ = self.guard(poses, u, w, dt)
        return max_abs(safe)

    def move(
        self, poses: FloatArray, u: FloatArray, w: FloatArray, h_: float, rec: Recorder,
        guarded: np.ndarray,
    ) -> tuple[FloatArray, FloatArray]:  # fmt: skip
        """One (sub-)step of (1) of length h_ from (N, 3) poses, through the guard when it is
        on: (new poses (N, 3), applied (N, 2) [u_safe, omega]); guarded (N,) bool |= (the
        guard cut u), and the books in `rec`."""
        if self.tree_fused:
            return self._tree_move(poses, u, w, h_, rec, guarded)
        if not self.fused:
            return self.move_reference(poses, u, w, h_, rec, guarded)
        su = self.su
        shapes = su.shape_arrays.astuple() if su.shapes is not None else _no_shapes()
        new, applied, any_pair, any_cut, speed_max, turn_max = _step_kernel().guarded_move(
            poses, u, w, h_, su.avoidance.safety_radius, su.obstacles, su.loop.clearance,
            self.width, self.height, *shapes, guarded, rec.motion.path_length,
        )  # fmt: skip
        rec.braked(any_pair, any_cut)
        rec.drove_maxima(speed_max, turn_max)
        rec.account(new)
        return new, applied

    def _tree_move(
        self, poses: FloatArray, u: FloatArray, w: FloatArray, h_: float, rec: Recorder,
        guarded: np.ndarray,
    ) -> tuple[FloatArray, FloatArray]:  # fmt: skip
        """`move_reference` with the compiled guard over the grid's pairs, for a team beyond
        `neighbours.DENSE_MAX` agents in a rectangle, as one compiled call
        (`step_kernel.tree_move`, the same numbers); where the grid cannot take the positions,
        `move_reference` itself (and the tree's pairs)."""
        su = self.su
        done, new, applied, any_pair, any_cut, speed_max, turn_max, dmin, dmin_ok, out = (
            _step_kernel().tree_move(
                poses, u, w, h_, su.avoidance.safety_radius, su.obstacles, su.loop.clearance,
                self.width, self.height, guarded, rec.motion.path_length,
            )
        )  # fmt: skip
        if not done:
            return self.move_reference(poses, u, w, h_, rec, guarded)
        rec.braked(any_pair, any_cut)
        rec.drove_maxima(speed_max, turn_max)
        if dmin_ok:
            rec.account_known(new, dmin, out)
        else:
            rec.account(new)
        return new, applied

    def move_reference(
        self, poses: FloatArray, u: FloatArray, w: FloatArray, h_: float, rec: Recorder,
        guarded: np.ndarray,
    ) -> tuple[FloatArray, FloatArray]:  # fmt: skip
        """`move` step by step: the guard (NumPy, compiled, or compiled over a k-d tree's
        pairs), then the books of the move."""
        if self.su.loop.guard:
            safe, by_pair, new = self.guard(poses, u, w, h_)
            cut = safe != u
            rec.braked(bool(by_pair.any()), bool(cut.any()))
            guarded |= cut
        else:
            safe = u
            new = unicycle_step(poses, u, w, h_)
        applied = np.empty((self.n, 2))  # [safe, w] as columns (np.column_stack, cheaper)
        applied[:, 0] = safe
        applied[:, 1] = w
        rec.drove(safe, w, h_)
        rec.account(new)
        return new, applied

    def moved(self, start: FloatArray, poses: FloatArray) -> tuple[bool, bool, np.ndarray]:
        """(every entry of the (N, 3) poses finite, some agent's position changed since
        `start`, the agents whose pose changed (intp)): `step_kernel.moved_agents` when the
        move is compiled (`fused`, `tree_fused`), NumPy otherwise (the same answers)."""
        if self.fused or self.tree_fused:
            return _step_kernel().moved_agents(start, poses)
        changed = poses != start  # (N, 3)
        moved_xy = bool(np.any(changed[:, :2]))
        finite = bool(np.all(np.isfinite(poses)))
        return finite, moved_xy, np.flatnonzero(np.any(changed, axis=1))


@functools.cache
def _step_kernel() -> ModuleType:
    """`step_kernel`, imported (numba) on first use."""
    from ..kernels import integrator as step_kernel

    return step_kernel


@functools.cache
def _no_shapes() -> tuple[FloatArray, FloatArray, np.ndarray]:
    """The shape arrays of a scenario without polygons, as `guard_kernel.guard` passes them
    (no walls, no polygon edges, one polygon start)."""
    no_edges = np.zeros((0, 4))
    no_edges.flags.writeable = False
    start = np.zeros(1, dtype=np.int64)
    start.flags.writeable = False
    return no_edges, no_edges, start


__all__ = ["Integrator"]
