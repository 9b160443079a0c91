"""One (sub-)step of the unicycle (1) through the discrete-time guard, with its books.

`Integrator` holds what the loop's moves need that stays fixed over a run: the scenario's safety
radius, the guard's domain (`safety.GuardDomain`: the rectangle of D, the obstacles and the
clearance, the polygons), and the route a move takes, chosen once in the constructor (as
jax-md's `simulate` binds its move function once), so that a (sub-)step calls one function:

  - "unguarded": the guard is off; the unicycle, then the books (`move_reference`);
  - "numpy": the NumPy engine; the reference guard `safety.guard_velocities`, then the books;
  - "dense": the compiled engine, up to `neighbours.DENSE_MAX` agents; the compiled guard over
    all pairs and the books in one compiled call (`kernels.integrator.guarded_move`, issue 16);
  - "grid": the compiled engine, a larger team in a rectangle; the compiled guard over the
    compiled grid search's pairs and the books in one call (`kernels.integrator.tree_move`),
    or, where the grid cannot take the positions, `move_reference` with `safety.guard_tree`;
  - "tree": the compiled engine, a larger team with polygons; `safety.guard_tree` (the pairs
    of `close_pairs`, the rest compiled), then the books.

`move` returns the new poses and the [u, omega] each agent drove, and keeps the recorder's books
of the move (braked, path length, speed maxima, safety state); every route gives the numbers of
the step-by-step `move_reference` with its guard (tests/test_step_speed.py,
tests/test_tree_move.py). The loop (`simulation.Simulation`) keeps the state: an integrator
holds none.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from types import ModuleType

import numpy as np

from ..model.dynamics import unicycle_step
from ..model.geometry import FloatArray, max_abs
from ..model.neighbours import DENSE_MAX
from ..model.safety import compiled_guard, guard_tree, guard_velocities
from ..world.setup import Setup
from .recorder import Recorder

Guard = Callable[
    [FloatArray, FloatArray, FloatArray, float], tuple[FloatArray, np.ndarray, FloatArray]
]
Move = Callable[
    [FloatArray, FloatArray, FloatArray, float, Recorder, np.ndarray], tuple[FloatArray, FloatArray]
]
Moved = Callable[[FloatArray, FloatArray], tuple[bool, bool, np.ndarray]]

ROUTES = ("unguarded", "numpy", "dense", "grid", "tree")
"""The routes of a move (module docstring), as `Integrator.route` names them."""


class Integrator:
    """The guarded move of a run: su, the run's setup; n, the team size; compiled: the numba
    engine runs (the compiled guard). route: the route of every move (module docstring);
    fused: the route's move is one compiled call ("dense", "grid"; `step_by_step` turns it
    off, as the tests do to compare with `move_reference`)."""

    def __init__(self, su: Setup, n: int, compiled: bool) -> None:
        self.su = su
        self.n = n
        self.compiled = compiled
        self.r = su.avoidance.safety_radius
        self.domain = su.guard_domain
        if not su.loop.guard:
            self.route = "unguarded"
        elif not compiled:
            self.route = "numpy"
        elif n <= DENSE_MAX:
            self.route = "dense"
        else:
            self.route = "grid" if self.domain.shapes is None else "tree"
        self.fused = self.route in ("dense", "grid")
        self._bind()

    def _bind(self) -> None:
        """The functions of the route: `_guard`, `_move` and `_moved` (what `guard`, `move`
        and `moved` call). Bound again on unpickling: a checkpoint holds no functions."""
        guards = {"dense": self._dense_guard, "grid": self._tree_guard, "tree": self._tree_guard}
        self._guard: Guard = guards.get(self.route, self._numpy_guard)
        self._move: Move = self.move_reference
        self._moved: Moved = _moved_numpy
        if self.fused:
            self._move = self._dense_move if self.route == "dense" else self._grid_move
            self._moved = _step_kernel().moved_agents

    def __getstate__(self) -> dict[str, object]:
        state = self.__dict__.copy()
        for name in ("_guard", "_move", "_moved"):
            del state[name]
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._bind()

    def step_by_step(self) -> None:
        """Take `move_reference` (the route's guard, then the books in NumPy) for every move,
        and the NumPy end-of-step checks: the references of the fused routes."""
        self.fused = False
        self._bind()

    def guard(
        self, poses: FloatArray, u: FloatArray, w: FloatArray, h_: float
    ) -> tuple[FloatArray, np.ndarray, FloatArray]:
        """The route's guard at (N, 3) poses over h_ (`safety.guard_velocities` or a compiled
        twin): (u_safe (N,), braked by a pair (N,) bool, guarded poses (N, 3))."""
        return self._guard(poses, u, w, h_)

    def _numpy_guard(
        self, poses: FloatArray, u: FloatArray, w: FloatArray, h_: float
    ) -> tuple[FloatArray, np.ndarray, FloatArray]:
        return guard_velocities(poses, u, w, h_, self.r, self.domain)

    def _dense_guard(
        self, poses: FloatArray, u: FloatArray, w: FloatArray, h_: float
    ) -> tuple[FloatArray, np.ndarray, FloatArray]:
        return compiled_guard().guard(poses, u, w, h_, self.r, self.domain.packed)

    def _tree_guard(
        self, poses: FloatArray, u: FloatArray, w: FloatArray, h_: float
    ) -> tuple[FloatArray, np.ndarray, FloatArray]:
        return guard_tree(poses, u, w, h_, self.r, self.domain)

    def reach(self, poses: FloatArray, u: FloatArray, w: FloatArray, dt: float) -> float:
        """Largest speed any agent can actually use over the step dt: |u|, or what the guard
        lets it move over the whole step (an agent held by the guard needs no sub-steps)."""
        lp = self.su.loop
        fastest = max_abs(u)
        if not lp.guard or fastest * dt <= lp.max_substep:
            return fastest
        if self.route == "grid" and self.fused:  # the guard as `tree_move` runs it, one call
            done, reach = _step_kernel().tree_reach(poses, u, w, dt, self.r, self.domain.packed)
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
        return self._move(poses, u, w, h_, rec, guarded)

    def _dense_move(
        self, poses: FloatArray, u: FloatArray, w: FloatArray, h_: float, rec: Recorder,
        guarded: np.ndarray,
    ) -> tuple[FloatArray, FloatArray]:  # fmt: skip
        """`move_reference` for a small team, as one compiled call
        (`kernels.integrator.guarded_move`, the same numbers)."""
        new, applied, any_pair, any_cut, speed_max, turn_max = _step_kernel().guarded_move(
            poses, u, w, h_, self.r, self.domain.packed, guarded, rec.motion.path_length
        )
        rec.braked(any_pair, any_cut)
        rec.drove_maxima(speed_max, turn_max)
        rec.account(new)
        return new, applied

    def _grid_move(
        self, poses: FloatArray, u: FloatArray, w: FloatArray, h_: float, rec: Recorder,
        guarded: np.ndarray,
    ) -> tuple[FloatArray, FloatArray]:  # fmt: skip
        """`move_reference` with the compiled guard over the grid's pairs, for a team beyond
        `neighbours.DENSE_MAX` agents in a rectangle, as one compiled call
        (`kernels.integrator.tree_move`, the same numbers); where the grid cannot take the
        positions, `move_reference` itself (and the tree's pairs).

        The floor handed to `tree_move` is max(smallest pair distance so far, r): a distance
        at or above it changes neither `Recorder`'s minimum nor its below-r flag, so the move
        need only find the distances under it (among the pairs of the guard's own search,
        widened to cover them: no second search of the whole team per sub-step, issue 27)."""
        floor = max(rec.safety.min_pair_distance, self.r)
        done, new, applied, any_pair, any_cut, speed_max, turn_max, dmin, dmin_ok, out = (
            _step_kernel().tree_move(
                poses,
                u,
                w,
                h_,
                self.r,
                self.domain.packed,
                guarded,
                rec.motion.path_length,
                floor,
            )
        )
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
        """`move` step by step: the route's guard (NumPy, compiled, or compiled over the
        pairs of `close_pairs`), then the books of the move."""
        if self.route != "unguarded":
            safe, by_pair, new = self._guard(poses, u, w, h_)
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
        `start`, the agents whose pose changed (intp)): `kernels.integrator.moved_agents`
        where the move is one compiled call (`fused`), NumPy otherwise (the same answers)."""
        return self._moved(start, poses)


def _moved_numpy(start: FloatArray, poses: FloatArray) -> tuple[bool, bool, np.ndarray]:
    """`Integrator.moved` in NumPy."""
    changed = poses != start  # (N, 3)
    moved_xy = bool(np.any(changed[:, :2]))
    finite = bool(np.all(np.isfinite(poses)))
    return finite, moved_xy, np.flatnonzero(np.any(changed, axis=1))


@functools.cache
def _step_kernel() -> ModuleType:
    """`kernels.integrator`, imported (numba) on first use."""
    from ..kernels import integrator as step_kernel

    return step_kernel


__all__ = ["ROUTES", "Integrator"]
