"""Coverage engines: storage of Q (and Q_i) and the per-agent footprint work of a step.

Two implementations with one interface: `NumpyEngine` (the reference, built on
`coverage.sample_footprint` and `coverage.footprint_integrals`) and `NumbaEngine` (compiled
kernels of `kernels.py`, sector cells only, agents sampled in parallel). They agree to rounding
(tests/test_engine.py). `make_engine` picks numba when it is installed, unless told otherwise.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Callable
from typing import Literal

import numpy as np

from ..model.coverage import (
    FootprintSample,
    Grid,
    footprint_integrals,
    h,
    rate_sum,
    sample_footprint,
)
from ..model.geometry import FloatArray
from ..model.occlusion import Occlusion, sees
from ..model.sensing import Footprint
from ..model.sensing_disc import DiscFootprint

KernelChoice = Literal["auto", "numpy", "numba"]
TILE = 32  # side of an own-memory tile [cells]
PARALLEL_MIN_AGENTS = 64  # below this a parallel launch costs more than it saves (and
# oversubscribes the cores when several simulations run side by side, as in a sweep)
RESYNC_COMPILED_MIN_CELLS = 1_000_000  # from here E is recomputed by a compiled parallel pass
DEPOSIT_BANDS = 64  # row bands of the parallel deposit (a few per core, for balance)


def numba_available() -> bool:
    return importlib.util.find_spec("numba") is not None


class Memory:
    """Coverage memory as a strategy (chosen once, in the engine's constructor): which level
    each agent is given for its integrals (18). `SharedMemory`: the broadcast Q for all;
    `DenseOwnMemory` (NumPy engine) and `TiledOwnMemory` (compiled engine): agent i its own
    Q_i = int S_i dt, deposited alongside Q.

    deposit(eng, weight): the own levels' part of `Engine.deposit`; gather(eng): the compiled
    engine's `_levels[i, :k]` = agent i's level at its k sample cells; level_at(eng, i, flat):
    the same for the NumPy engine; dense(eng): (N, ny*nx) own levels or None; nbytes: memory
    held for them; fused: the integrals may read Q in the pass that deposits (shared only).
    """

    kind = "base"
    fused = False

    def deposit(self, eng: Engine, weight: float) -> None:
        return None

    def level_at(self, eng: Engine, i: int, flat: np.ndarray) -> FloatArray:
        raise NotImplementedError

    def gather(self, eng: NumbaEngine) -> None:
        raise NotImplementedError

    def dense(self, eng: Engine) -> FloatArray | None:
        return None

    def level_of(self, eng: Engine, i: int) -> FloatArray:
        """(ny*nx,) the level agent i is given."""
        return eng.q_total

    def nbytes(self) -> int:
        return 0


class SharedMemory(Memory):
    """Every agent is given the broadcast Q (the paper's default)."""

    kind = "shared"
    fused = True

    def level_at(self, eng: Engine, i: int, flat: np.ndarray) -> FloatArray:
        return eng.q_total[flat]

    def gather(self, eng: NumbaEngine) -> None:
        eng._k.gather_shared(eng.q_total, eng.idx, eng.counts, eng._levels)


class DenseOwnMemory(Memory):
    """Own levels Q_i as N full grids (the NumPy reference)."""

    kind = "own"

    def __init__(self, n: int, cells: int) -> None:
        self.q = np.zeros((n, cells))

    def deposit(self, eng: Engine, weight: float) -> None:
        assert isinstance(eng, NumpyEngine)
        for i, smp in enumerate(eng.samples):
            self.q[i, smp.flat] += weight * smp.s

    def level_at(self, eng: Engine, i: int, flat: np.ndarray) -> FloatArray:
        return self.q[i, flat]

    def dense(self, eng: Engine) -> FloatArray | None:
        return self.q

    def level_of(self, eng: Engine, i: int) -> FloatArray:
        return self.q[i]

    def nbytes(self) -> int:
        return int(self.q.nbytes)


class TiledOwnMemory(Memory):
    """Own levels Q_i on the TILE x TILE tiles each agent's footprint has touched, in a shared
    pool that grows on demand (memory follows the area each agent has seen, not N |D|)."""

    kind = "own"

    def __init__(self, grid: Grid, fp: Footprint, n: int) -> None:
        self.ntx = -(-grid.nx // TILE)
        self.nty = -(-grid.ny // TILE)
        self.table = np.full((n, self.ntx * self.nty), -1, dtype=np.int32)
        per_agent = (math.ceil(2 * fp.radius / grid.cell / TILE) + 1) ** 2
        self.pool = np.zeros((n * per_agent, TILE * TILE))
        self.used = np.zeros(1, dtype=np.int64)

    def deposit(self, eng: Engine, weight: float) -> None:
        assert isinstance(eng, NumbaEngine)
        k, nx = eng._k, eng.grid.nx
        while k.tiles_alloc(
            self.table, self.used, eng.idx, eng.counts, nx, TILE, self.ntx, self.pool.shape[0]
        ):
            grown = np.zeros((2 * self.pool.shape[0], TILE * TILE))
            grown[: self.pool.shape[0]] = self.pool
            self.pool = grown
        k.deposit_own_tiled(
            self.table, self.pool, eng.idx, eng.s, eng.counts, weight, nx, TILE, self.ntx
        )

    def gather(self, eng: NumbaEngine) -> None:
        eng._k.gather_tiled(
            self.table, self.pool, eng.idx, eng.counts, eng.grid.nx, TILE, self.ntx, eng._levels
        )

    def dense(self, eng: Engine) -> FloatArray | None:
        return np.array([self.level_of(eng, i) for i in range(eng.n)]).reshape(eng.n, -1)

    def level_of(self, eng: Engine, i: int) -> FloatArray:
        g = eng.grid
        out = np.zeros((self.nty * TILE, self.ntx * TILE))
        for t in np.flatnonzero(self.table[i] >= 0):
            ty, tx = divmod(int(t), self.ntx)
            block = self.pool[self.table[i, t]].reshape(TILE, TILE)
            out[ty * TILE : (ty + 1) * TILE, tx * TILE : (tx + 1) * TILE] = block
        return out[: g.ny, : g.nx].ravel()

    def nbytes(self) -> int:
        return int(self.pool.nbytes + self.table.nbytes)


class Engine:
    """Q storage plus footprint sampling, deposit and the integrals (18) for N agents.

    q_total: (ny*nx,) global level Q; memory: the `Memory` strategy (shared or own levels),
    q_own: (N, ny*nx) own levels Q_i, or None in shared mode (Q_i is then not stored).
    error: running E (6); n_covered: cells of D with Q >= C*.
    c_star: the constant C*; c_star_map: (ny*nx,) per-cell C*(p) (`priority.py`) or None;
    target: what the kernels are given, the map when there is one, else the constant.
    occlusion: what blocks the sensors' view (S^vis = S vis, docs/occlusion.md), or None:
    nothing does (the unoccluded kernels, unchanged).
    """

    name = "base"
    memory: Memory

    def __init__(
        self,
        grid: Grid,
        fp: Footprint | DiscFootprint,
        n: int,
        c_star: float,
        footprints: tuple[Footprint, ...] | None = None,
        c_star_map: FloatArray | None = None,
        occlusion: Occlusion | None = None,
    ) -> None:
        self.grid = grid
        self.fp = fp
        self.occlusion = occlusion
        self.footprints = footprints  # a mixed team: agent i deposits with footprints[i]
        self.n = n
        self.c_star = c_star
        self.q_total = np.zeros(grid.ny * grid.nx)
        self.c_star_map: FloatArray | None = None
        self.target: float | FloatArray = c_star
        if c_star_map is None:
            self.error = c_star**3 * grid.area
            self.n_covered = 0
        else:
            cmap = np.ascontiguousarray(np.asarray(c_star_map, dtype=np.float64).ravel())
            if cmap.shape != self.q_total.shape:
                raise ValueError(f"c_star_map must have {grid.ny} x {grid.nx} cells")
            self.c_star_map = self.target = cmap
            self.error, self.n_covered = Engine.exact(self)  # E(0), cells with C*(p) = 0

    def target_at(self, flat: np.ndarray) -> float | FloatArray:
        """C* at the flat cells `flat`: the constant, or the map's values there."""
        return self.c_star if self.c_star_map is None else self.c_star_map[flat]

    @property
    def q_own(self) -> FloatArray | None:
        """(N, ny*nx) own levels in `own` memory mode (for inspection), else None."""
        return self.memory.dense(self)

    @property
    def own_memory_bytes(self) -> int:
        """Bytes held for the own levels Q_i."""
        return self.memory.nbytes()

    def sample(self, poses: FloatArray, agents: list[int] | None = None) -> None:
        """(Re)compute S_i, dS_i/dq_i on D n SF_i at `poses` for all or the listed agents."""
        raise NotImplementedError

    def deposit(self, weight: float) -> None:
        """Q += weight * S_i for every agent's current sample (agents in index order)."""
        raise NotImplementedError

    def integrals(self, theta: FloatArray) -> FloatArray:
        """(N, 3) a_i0, a_i1, a_i2 of Eq. (18) from the level each agent is given."""
        raise NotImplementedError

    def integrals_then_deposit(
        self, theta: FloatArray, weight: float
    ) -> tuple[FloatArray, tuple[float, int]]:
        """`integrals(theta)`, then `deposit(weight)`, leaving E and the covered count as they
        were before the deposit: returns (integrals (N, 3), their values after it) for the
        caller to `commit` when the step is ready (a record taken in between still sees the
        state before the deposit)."""
        a = self.integrals(theta)
        before = (self.error, self.n_covered)
        self.deposit(weight)
        after = (self.error, self.n_covered)
        self.error, self.n_covered = before
        return a, after

    def commit(self, after: tuple[float, int]) -> None:
        """Set E and the covered count returned by `integrals_then_deposit`."""
        self.error, self.n_covered = after

    def coverage_rate(self, pose: FloatArray) -> float:
        """-e~ at a candidate pose: int h'(C* - Q) S over its footprint (Eq. (15)), used by the
        supervisor to pick a waypoint heading."""
        smp = sample_footprint(self.grid, pose, self.fp, self.occlusion)
        level = self.q_total[smp.flat]
        return rate_sum(level, smp.s, self.target_at(smp.flat))

    def sees(self, pose: FloatArray, point: FloatArray) -> bool:
        """Is `point` (2,) visible from the pose (no occluder on the sight segment)?"""
        return sees(self.occlusion, pose, point)

    def exact(self) -> tuple[float, int]:
        """E and the covered count recomputed from Q (no state changes)."""
        dom = self.grid.in_domain.ravel()
        inside = self.q_total[dom]
        c = self.c_star if self.c_star_map is None else self.c_star_map[dom]
        error = float(h(c - inside).sum()) * self.grid.cell_area
        return error, int(np.count_nonzero(inside >= c))

    def resync(self) -> None:
        """Recompute E and the covered count from Q (running sums drift by rounding)."""
        self.error, self.n_covered = self.exact()


class NumpyEngine(Engine):
    """Reference implementation: one `FootprintSample` per agent, NumPy arithmetic."""

    name = "numpy"

    def __init__(
        self,
        grid: Grid,
        fp: Footprint | DiscFootprint,
        n: int,
        c_star: float,
        own: bool,
        footprints: tuple[Footprint, ...] | None = None,
        c_star_map: FloatArray | None = None,
        occlusion: Occlusion | None = None,
    ) -> None:
        super().__init__(grid, fp, n, c_star, footprints, c_star_map, occlusion)
        self.memory = DenseOwnMemory(n, grid.ny * grid.nx) if own else SharedMemory()
        self.samples: list[FootprintSample] = []

    def _fp(self, i: int) -> Footprint | DiscFootprint:
        return self.fp if self.footprints is None else self.footprints[i]

    def sample(self, poses: FloatArray, agents: list[int] | None = None) -> None:
        if agents is None or not self.samples:
            self.samples = [
                sample_footprint(self.grid, poses[i], self._fp(i), self.occlusion)
                for i in range(self.n)
            ]
            return
        for i in agents:
            self.samples[i] = sample_footprint(self.grid, poses[i], self._fp(i), self.occlusion)

    def deposit(self, weight: float) -> None:
        for smp in self.samples:
            idx = smp.flat
            c = self.target_at(idx)
            add = weight * smp.s
            old = self.q_total[idx]
            new = old + add
            self.error += float(np.sum(h(c - new) - h(c - old))) * self.grid.cell_area
            self.n_covered += int(np.count_nonzero(new >= c) - np.count_nonzero(old >= c))
            self.q_total[idx] = new
        self.memory.deposit(self, weight)

    def integrals(self, theta: FloatArray) -> FloatArray:
        out = np.empty((self.n, 3))
        for i, smp in enumerate(self.samples):
            level = self.memory.level_at(self, i, smp.flat)
            out[i] = footprint_integrals(
                level, smp, float(theta[i]), self.target_at(smp.flat), self.grid.cell_area
            )
        return out


class NumbaEngine(Engine):
    """Compiled kernels over sector cells, with per-agent buffers of fixed capacity.

    In `own` memory mode Q_i is not stored as N full grids but on tiles (`TiledOwnMemory`).

    A pending close: with many agents and shared Q, `deposit` (the closing half of a step)
    is only noted, and made by whoever next needs Q, E or the samples: reading `q_total`,
    `error` or `n_covered`, `sample`, pickling; or by the next `integrals_then_deposit`, which
    then makes it in the same banded pass as the opening half (`kernels.
    close_gather_deposit_banded`: the same operations per cell in the same order, so the same
    bits as the two passes). Nothing outside can see the difference; a loop that reads none of
    them between the two halves saves one pass over Q per step.
    """

    name = "numba"
    _pending: float | None = None  # weight of a closing deposit not yet made (None: none)

    def __init__(
        self,
        grid: Grid,
        fp: Footprint,
        n: int,
        c_star: float,
        own: bool,
        footprints: tuple[Footprint, ...] | None = None,
        c_star_map: FloatArray | None = None,
        occlusion: Occlusion | None = None,
    ) -> None:
        super().__init__(grid, fp, n, c_star, footprints, c_star_map, occlusion)
        self.sector = fp  # the compiled kernels sample the sector only (make_engine)
        # a mixed team: each agent's R_i, alpha_i (None: every agent has `fp`)
        self._radii: FloatArray | None = None
        self._alphas: FloatArray | None = None
        sizing = fp
        if footprints is not None:
            self._radii = np.array([f.radius for f in footprints])
            self._alphas = np.array([f.half_angle for f in footprints])
            sizing = max(set(footprints), key=_sector_capacity_of(grid))
        self.memory = TiledOwnMemory(grid, sizing, n) if own else SharedMemory()
        self._attach_kernels()
        cap = _sector_capacity_of(grid)(sizing)  # buffers sized by the largest footprint
        self.cap = cap
        self.idx = np.zeros((n, cap), dtype=np.int32)  # flat cell index: MAX_CELLS < 2**31
        self.s = np.zeros((n, cap))
        self.g = np.zeros((n, 3, cap))  # planar: dS/dx_i, dS/dy_i, dS/dtheta_i rows
        self.counts = np.zeros(n, dtype=np.int64)
        self._dom = np.ascontiguousarray(grid.in_domain.ravel())
        self._all = np.arange(n, dtype=np.int64)
        self._out = np.zeros((n, 3))
        self._levels = np.zeros((n, cap))
        rows = -(-grid.ny // DEPOSIT_BANDS)  # the parallel passes over Q: whole-row bands
        self._band_cells = rows * grid.nx
        self._nbands = -(-grid.ny // rows)
        self._scratch_idx = np.zeros(cap, dtype=np.int32)
        self._scratch_s = np.zeros(cap)
        self._scratch_g = np.zeros((3, cap))

    @property
    def q_total(self) -> FloatArray:
        """(ny*nx,) Q, with any pending closing deposit made."""
        if self._pending is not None:
            self._flush()
        return self._q

    @q_total.setter
    def q_total(self, value: FloatArray) -> None:
        self._pending = None
        self._q = value

    @property
    def error(self) -> float:
        """Running E (6), with any pending closing deposit made."""
        if self._pending is not None:
            self._flush()
        return self._error

    @error.setter
    def error(self, value: float) -> None:
        if self._pending is not None:
            self._flush()
        self._error = value

    @property
    def n_covered(self) -> int:
        """Cells of D with Q >= C*, with any pending closing deposit made."""
        if self._pending is not None:
            self._flush()
        return self._n_covered

    @n_covered.setter
    def n_covered(self, value: int) -> None:
        if self._pending is not None:
            self._flush()
        self._n_covered = value

    def _flush(self) -> None:
        """Make the pending closing deposit (`deposit_banded`, as `deposit` would have)."""
        weight, self._pending = self._pending, None
        assert weight is not None
        de, dn = self._k.deposit_banded(
            self._q, self.idx, self.s, self.counts, weight, self.target, self._band_cells,
            self._nbands,
        )  # fmt: skip
        self._error += de * self.grid.cell_area
        self._n_covered += dn

    def __getstate__(self) -> dict[str, object]:
        if self._pending is not None:
            self._flush()
        state = self.__dict__.copy()
        for name in ("_k", "_cov", "_occ"):  # modules: re-imported on unpickling
            del state[name]
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        for name in ("q_total", "error", "n_covered"):  # a checkpoint from before the pending
            if name in state:  # close stored them as plain attributes
                state["_" + name if name != "q_total" else "_q"] = state.pop(name)
        self.__dict__.update(state)
        self._attach_kernels()

    def _attach_kernels(self) -> None:
        """The compiled kernels (numba, imported here): `_k` the passes over Q
        (`kernels.engine`), `_cov` sampling and the integrals (`kernels.coverage`), `_occ` the
        occluded sampler (`kernels.occlusion`)."""
        from ..kernels import coverage, occlusion
        from ..kernels import engine as passes

        self._k, self._cov, self._occ = passes, coverage, occlusion

    def sample(self, poses: FloatArray, agents: list[int] | None = None) -> None:
        if self._pending is not None:  # the pending close deposits the samples it was given
            self._flush()
        who = self._all if agents is None else np.asarray(agents, dtype=np.int64)
        g, fp = self.grid, self.sector
        if self.occlusion is not None:
            self._sample_occluded(poses, who)
            return
        if self._radii is not None and self._alphas is not None:  # a mixed team
            par = who.size >= PARALLEL_MIN_AGENTS
            each = self._cov.sample_all_each_parallel if par else self._cov.sample_all_each
            each(
                np.ascontiguousarray(poses, dtype=np.float64), who, self._radii, self._alphas,
                g.x0, g.y0, g.cell, g.nx, g.ny, self._dom, self.idx, self.s, self.g, self.counts,
            )  # fmt: skip
        else:
            fn = (
                self._cov.sample_all_parallel
                if who.size >= PARALLEL_MIN_AGENTS
                else self._cov.sample_all
            )
            fn(
                np.ascontiguousarray(poses, dtype=np.float64), who, fp.radius, fp.half_angle,
                g.x0, g.y0, g.cell, g.nx, g.ny, self._dom, self.idx, self.s, self.g, self.counts,
            )  # fmt: skip
        if self.counts.min() < 0:
            raise RuntimeError(f"footprint buffer of {self.cap} cells too small (engine bug)")

    def _sample_occluded(self, poses: FloatArray, who: np.ndarray) -> None:
        """`sample` with the occluded kernels (`kernels.sample_one_occluded`), each agent with
        its own R_i, alpha_i (the same for all but in a mixed team)."""
        assert self.occlusion is not None
        g, fp, oc = self.grid, self.sector, self.occlusion.occluders
        radii = self._radii if self._radii is not None else np.full(self.n, fp.radius)
        alphas = self._alphas if self._alphas is not None else np.full(self.n, fp.half_angle)
        fn = (
            self._occ.sample_all_occluded_parallel
            if who.size >= PARALLEL_MIN_AGENTS
            else self._occ.sample_all_occluded
        )
        fn(
            np.ascontiguousarray(poses, dtype=np.float64), who, radii, alphas,
            g.x0, g.y0, g.cell, g.nx, g.ny, self._dom, oc.circles, oc.segs, oc.verts, oc.nbrs,
            self.occlusion.softness, self.idx, self.s, self.g, self.counts,
        )  # fmt: skip
        if self.counts.min() < 0:
            raise RuntimeError(f"footprint buffer of {self.cap} cells too small (engine bug)")

    def _parallel(self) -> bool:
        return self.n >= PARALLEL_MIN_AGENTS

    def deposit(self, weight: float) -> None:
        if self._parallel() and self.memory.fused:  # shared Q: a pending close (class doc)
            if self._pending is not None:
                self._flush()
            self._pending = weight
            return
        if self._parallel():
            de, dn = self._k.deposit_banded(
                self.q_total, self.idx, self.s, self.counts, weight, self.target,
                self._band_cells, self._nbands,
            )  # fmt: skip
        else:
            de, dn = self._k.deposit_all(
                self.q_total, self.idx, self.s, self.counts, weight, self.target
            )
        self.error += de * self.grid.cell_area
        self.n_covered += dn
        self.memory.deposit(self, weight)

    def integrals_then_deposit(
        self, theta: FloatArray, weight: float
    ) -> tuple[FloatArray, tuple[float, int]]:
        if self.memory.fused and not self._parallel() and weight >= 0:
            return self._integrals_then_deposit_serial(theta, weight)
        if not (self.memory.fused and self._parallel()):
            return super().integrals_then_deposit(theta, weight)
        # many agents, shared Q: one banded pass reads the levels and deposits (Q stays in cache)
        # and makes a pending close first (the same samples: nothing resampled since)
        g = self.grid
        if self._pending is not None:
            w_close, self._pending = self._pending, None
            dc, nc, de, dn = self._k.close_gather_deposit_banded(
                self._q, self.idx, self.s, self.counts, w_close, weight, self.target,
                self._band_cells, self._nbands, self._levels,
            )  # fmt: skip
            self._error += dc * g.cell_area
            self._n_covered += nc
        else:
            de, dn = self._k.gather_deposit_banded(
                self._q, self.idx, self.s, self.counts, weight, self.target, self._band_cells,
                self._nbands, self._levels,
            )  # fmt: skip
        self._cov.integrals_all_parallel(
            self._levels, self.idx, self.s, self.g, self.counts, np.ascontiguousarray(theta),
            self.target, g.cell_area, self._out,
        )  # fmt: skip
        return self._out.copy(), (self.error + de * g.cell_area, self.n_covered + int(dn))

    def _integrals_then_deposit_serial(
        self, theta: FloatArray, weight: float
    ) -> tuple[FloatArray, tuple[float, int]]:
        """`integrals_then_deposit` for a few agents and shared Q: the gather, the integrals
        and the deposit of the base class's two calls in one compiled call, the same numbers."""
        g = self.grid
        de, dn = self._k.integrals_deposit_shared(
            self.q_total, self.idx, self.s, self.g, self.counts, np.ascontiguousarray(theta),
            self.target, g.cell_area, weight, self._levels, self._out,
        )  # fmt: skip
        return self._out.copy(), (self.error + de * g.cell_area, self.n_covered + dn)

    def integrals(self, theta: FloatArray) -> FloatArray:
        if self.memory.fused and self._parallel():  # gather and integrals in one parallel pass
            self._k.gather_integrals_parallel(
                self.q_total, self.idx, self.s, self.g, self.counts, np.ascontiguousarray(theta),
                self.target, self.grid.cell_area, self._levels, self._out,
            )  # fmt: skip
            return self._out.copy()
        self.memory.gather(self)
        self._cov.integrals_all(
            self._levels, self.idx, self.s, self.g, self.counts, np.ascontiguousarray(theta),
            self.target, self.grid.cell_area, self._out,
        )  # fmt: skip
        return self._out.copy()

    def exact(self) -> tuple[float, int]:
        if self.grid.nx * self.grid.ny < RESYNC_COMPILED_MIN_CELLS:
            return super().exact()
        total, covered = self._k.error_and_covered(self.q_total, self._dom, self.target, 65536)
        return float(total) * self.grid.cell_area, int(covered)

    def coverage_rate(self, pose: FloatArray) -> float:
        g, fp = self.grid, self.sector
        if self.occlusion is not None:
            oc = self.occlusion.occluders
            k = self._occ.sample_one_occluded(
                np.ascontiguousarray(pose, dtype=np.float64), fp.radius, fp.half_angle, g.x0,
                g.y0, g.cell, g.nx, g.ny, self._dom, oc.circles, oc.segs, oc.verts, oc.nbrs,
                self.occlusion.softness, self._scratch_idx, self._scratch_s, self._scratch_g,
            )  # fmt: skip
            flat = self._scratch_idx[:k]
            return rate_sum(self.q_total[flat], self._scratch_s[:k], self.target_at(flat))
        k = self._cov.sample_one(
            np.ascontiguousarray(pose, dtype=np.float64), fp.radius, fp.half_angle, g.x0, g.y0,
            g.cell, g.nx, g.ny, self._dom, self._scratch_idx, self._scratch_s, self._scratch_g,
        )  # fmt: skip
        level = self.q_total[self._scratch_idx[:k]]
        return rate_sum(level, self._scratch_s[:k], self.target_at(self._scratch_idx[:k]))

    def sample_of(self, i: int) -> FootprintSample:
        """Agent i's current sample as a `FootprintSample` (for tests and inspection)."""
        k = int(self.counts[i])
        flat = self.idx[i, :k].astype(np.intp)
        rows, cols = np.divmod(flat, self.grid.nx)
        return FootprintSample(rows, cols, flat, self.s[i, :k].copy(), self.g[i, :, :k].T.copy())


class CoverageView:
    """Read-only access to an engine's levels for a policy (`policies.base.CoverageMemory`).

    kind: "shared" (every agent is given the broadcast Q) or "own" (agent i its Q_i).
    level(i), shared(): (ny, nx) read-only views; error(): E (6) recomputed from Q;
    coverage_rate(pose): -e~ of (15) on the global Q. In `supervise` (before the step's
    deposit) error() also resynchronises the engine's running E, as the paper's supervisor
    always has; later in the step (the levels then include the opening half dt/2 S(t) of the
    step's deposit) it only reads, so a policy cannot change what is recorded.
    """

    def __init__(self, engine: Engine, grid: Grid) -> None:
        self._engine = engine
        self._shape = (grid.ny, grid.nx)
        self.kind = engine.memory.kind
        self.resyncs = False  # set by the loop around `supervise`

    def _view(self, flat: FloatArray) -> FloatArray:
        v = flat.reshape(self._shape)
        v.flags.writeable = False
        return v

    def level(self, i: int) -> FloatArray:
        return self._view(self._engine.memory.level_of(self._engine, i))

    def shared(self) -> FloatArray:
        return self._view(self._engine.q_total)

    def error(self) -> float:
        if self.resyncs:
            self._engine.resync()
            return self._engine.error
        return self._engine.exact()[0]

    def coverage_rate(self, pose: FloatArray) -> float:
        return self._engine.coverage_rate(pose)

    def sees(self, pose: FloatArray, point: FloatArray) -> bool:
        """Is `point` visible from the pose (occlusion; always True without it)?"""
        return self._engine.sees(pose, point)


def _sector_capacity_of(grid: Grid) -> Callable[[Footprint], int]:
    """Sample buffer capacity of a sector on `grid`: its area plus a band one cell wide around
    its perimeter, padded."""

    def cap(fp: Footprint) -> int:
        area_cells = fp.half_angle * fp.radius**2 / grid.cell_area
        perim_cells = (2 * fp.radius + 2 * fp.half_angle * fp.radius) / grid.cell
        return math.ceil(area_cells + 3 * perim_cells + 16)

    return cap


def make_engine(
    kernel: KernelChoice,
    grid: Grid,
    fp: Footprint | DiscFootprint,
    n: int,
    c_star: float,
    own: bool,
    footprints: tuple[Footprint, ...] | None = None,
    c_star_map: FloatArray | None = None,
    occlusion: Occlusion | None = None,
) -> Engine:
    """The engine for `kernel`: "auto" takes numba when it is installed, else NumPy.
    c_star_map: (ny, nx) or (ny*nx,) per-cell C*(p) (`priority.target_map`), None: constant.

    The compiled kernels sample the sector footprint only: for a `DiscFootprint` (the
    isotropic baseline's sensor) "auto" takes the NumPy engine and "numba" is refused.
    occlusion: the occluders and softness (`Setup.occlusion`); None, or one without any
    occluder, gives the unoccluded engine (the same code path and numbers as before).
    """
    if occlusion is not None and occlusion.occluders.empty:
        occlusion = None
    if isinstance(fp, DiscFootprint):
        if kernel == "numba":
            raise ValueError(
                "simulation.kernel = 'numba' compiles the sector footprint only; this policy "
                "deposits coverage with a disc footprint (DiscFootprint), which runs on the "
                "NumPy engine: use simulation.kernel = 'auto' or 'numpy'"
            )
        # NumpyEngine hands fp to coverage.sample_footprint only, which takes both footprints
        return NumpyEngine(grid, fp, n, c_star, own, c_star_map=c_star_map, occlusion=occlusion)
    if kernel == "numba" or (kernel == "auto" and numba_available()):
        if not numba_available():
            raise ImportError("simulation.kernel = 'numba' needs numba (pip install numba)")
        return NumbaEngine(grid, fp, n, c_star, own, footprints, c_star_map, occlusion)
    return NumpyEngine(grid, fp, n, c_star, own, footprints, c_star_map, occlusion)
