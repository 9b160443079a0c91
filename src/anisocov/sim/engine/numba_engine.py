"""The compiled engine: `base.Engine` on numba's kernels (`kernels.coverage`,
`kernels.occlusion`, `kernels.engine`), sector cells only, agents sampled in parallel; its
own-memory levels Q_i on tiles (`TiledOwnMemory`). It agrees with the NumPy engine to rounding
(tests/test_engine.py). numba is imported when an engine is built, not with this module."""

from __future__ import annotations

import math

import numpy as np

from ...model.coverage import FootprintSample, Grid, rate_sum
from ...model.geometry import FloatArray
from ...model.occlusion import Occlusion
from ...model.sensing import Footprint
from ...model.sensing_disc import DiscFootprint
from ...world.network import NetworkSpec
from .base import Engine, Memory, NetworkMemory, SharedMemory

TILE = 32  # side of an own-memory tile [cells]
PARALLEL_MIN_AGENTS = 64  # below this a parallel launch costs more than it saves (and
# oversubscribes the cores when several simulations run side by side, as in a sweep)
RESYNC_COMPILED_MIN_CELLS = 1_000_000  # from here E is recomputed by a compiled parallel pass
DEPOSIT_BANDS = 64  # row bands of the parallel deposit (a few per core, for balance)


class TiledOwnMemory(Memory):
    """Own levels Q_i on the TILE x TILE tiles each agent's footprint has touched, in a shared
    pool that grows on demand (memory follows the area each agent has seen, not N |D|)."""

    kind = "own"

    def __init__(self, grid: Grid, fp: Footprint | DiscFootprint, n: int) -> None:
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


class CompiledNetworkMemory(NetworkMemory):
    """`NetworkMemory` deposited from the compiled engine's sample arrays
    (`kernels.deposit_network`, the arithmetic of `deposit_own_tiled`) and gathered by
    `kernels.gather_rows`."""

    def deposit(self, eng: Engine, weight: float) -> None:
        assert isinstance(eng, NumbaEngine)
        eng._k.deposit_network(self.q, self.delta, eng.idx, eng.s, eng.counts, weight)

    def gather(self, eng: NumbaEngine) -> None:
        eng._k.gather_rows(self.q, eng.idx, eng.counts, eng._levels)


class NumbaEngine(Engine):
    """Compiled kernels over sector cells, with per-agent buffers of fixed capacity.

    In `own` memory mode Q_i is not stored as N full grids but on tiles (`TiledOwnMemory`).

    A pending close: with shared Q, `deposit` (the closing half of a step) is only noted, and
    made by whoever next needs Q, E or the samples: reading `q_total`, `error` or `n_covered`,
    `sample`, pickling; or by the next `integrals_then_deposit`, which then makes it in the
    same call as the opening half: for many agents in the same banded pass (`kernels.
    close_gather_deposit_banded`: the same operations per cell in the same order, so the same
    bits as the two passes), for a few in one serial call (`kernels.
    close_integrals_deposit_shared`: `deposit_all`, then the opening call's functions; issue
    27). Nothing outside can see the difference; a loop that reads none of them between the
    two halves saves one pass over Q per step (many agents) or one launch and its Python
    (a few).
    """

    name = "numba"
    _pending: float | None = None  # weight of a closing deposit not yet made (None: none)
    _covered_samples = False
    """Had every agent's sample cells Q >= C* (and S >= 0) at the last serial gather, with no
    resampling and no access to Q since? Q then only grew by deposits of weight >= 0, so
    they still have, and the integrals (18) are exactly 0 (every term is skipped): the
    serial opening call makes only the deposits (`_integrals_then_deposit_serial`; a team at
    rest over covered ground, most of the paper's steps; issue 27). A class default: a
    checkpoint of before has none."""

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
        network: tuple[NetworkSpec, int] | None = None,
    ) -> None:
        """network: (spec, seed) of a `[network]`: the memory is then `CompiledNetworkMemory`
        (`own` is not read)."""
        super().__init__(grid, fp, n, c_star, footprints, c_star_map, occlusion)
        # the isotropic baseline's disc (`kernels.sensing_disc`), or the sector
        self.disc = fp if isinstance(fp, DiscFootprint) else None
        self.sector: Footprint | None = fp if isinstance(fp, Footprint) else None
        # a mixed team: each agent's R_i, alpha_i (None: every agent has `fp`)
        self._radii: FloatArray | None = None
        self._alphas: FloatArray | None = None
        sizing: Footprint | DiscFootprint = fp
        if footprints is not None:
            self._radii = np.array([f.radius for f in footprints])
            self._alphas = np.array([f.half_angle for f in footprints])
            sizing = max(set(footprints), key=lambda f: sector_capacity(grid, f))
        self.memory: Memory = (
            CompiledNetworkMemory(n, grid.ny * grid.nx, *network)
            if network is not None
            else TiledOwnMemory(grid, sizing, n)
            if own
            else SharedMemory()
        )
        self._attach_kernels()
        cap = (  # buffers sized by the largest footprint
            disc_capacity(grid, sizing)
            if isinstance(sizing, DiscFootprint)
            else sector_capacity(grid, sizing)
        )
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
        self._covered_samples = False  # the caller may write into Q
        return self._q

    @q_total.setter
    def q_total(self, value: FloatArray) -> None:
        self._pending = None
        self._covered_samples = False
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

    def commit(self, after: tuple[float, int]) -> None:
        """`Engine.commit` on the stored E and count (the setters' pending check once)."""
        if self._pending is not None:
            self._flush()
        self._error, self._n_covered = after

    def _flush(self) -> None:
        """Make the pending closing deposit (`deposit_banded` for many agents, `deposit_all`
        for a few, as `deposit` would have)."""
        weight, self._pending = self._pending, None
        assert weight is not None
        if self._parallel():
            de, dn = self._k.deposit_banded(
                self._q, self.idx, self.s, self.counts, weight, self.target, self._band_cells,
                self._nbands,
            )  # fmt: skip
        else:
            de, dn = self._k.deposit_all(
                self._q, self.idx, self.s, self.counts, weight, self.target
            )
        self._error += de * self.grid.cell_area
        self._n_covered += dn

    def __getstate__(self) -> dict[str, object]:
        if self._pending is not None:
            self._flush()
        state = self.__dict__.copy()
        for name in ("_k", "_cov", "_occ", "_dsk"):  # modules: re-imported on unpickling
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
        occluded samplers (`kernels.occlusion`), `_dsk` the disc's (`kernels.sensing_disc`)."""
        from ...kernels import coverage, occlusion, sensing_disc
        from ...kernels import engine as passes

        self._k, self._cov, self._occ, self._dsk = passes, coverage, occlusion, sensing_disc

    def sample(self, poses: FloatArray, agents: list[int] | None = None) -> None:
        if self._pending is not None:  # the pending close deposits the samples it was given
            self._flush()
        self._covered_samples = False
        who = self._all if agents is None else np.asarray(agents, dtype=np.int64)
        if self.disc is not None:
            self._sample_disc(poses, who, self.disc)
            return
        g, fp = self.grid, self.sector
        assert fp is not None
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
        assert fp is not None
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

    def _sample_disc(self, poses: FloatArray, who: np.ndarray, disc: DiscFootprint) -> None:
        """`sample` for the isotropic baseline's disc (`kernels.sample_all_disc`, occluded:
        `kernels.sample_all_disc_occluded`)."""
        g, par = self.grid, who.size >= PARALLEL_MIN_AGENTS
        head = (np.ascontiguousarray(poses, dtype=np.float64), who, disc.radius, disc.peak,
                g.x0, g.y0, g.cell, g.nx, g.ny, self._dom)  # fmt: skip
        out = (self.idx, self.s, self.g, self.counts)
        if self.occlusion is None:
            fn = self._dsk.sample_all_disc_parallel if par else self._dsk.sample_all_disc
            fn(*head, *out)
        else:
            oc = self.occlusion.occluders
            fn = (
                self._occ.sample_all_disc_occluded_parallel
                if par
                else self._occ.sample_all_disc_occluded
            )
            fn(*head, oc.circles, oc.segs, oc.verts, oc.nbrs, self.occlusion.softness, *out)
        if self.counts.min() < 0:
            raise RuntimeError(f"footprint buffer of {self.cap} cells too small (engine bug)")

    def _parallel(self) -> bool:
        return self.n >= PARALLEL_MIN_AGENTS

    def cells_of(self, i: int) -> tuple[np.ndarray, FloatArray]:
        if self._pending is not None:  # (a pending close would not change the sample)
            self._flush()
        k = int(self.counts[i])
        return self.idx[i, :k].copy(), self.s[i, :k].copy()

    def install(self, i: int, idx: np.ndarray, s: FloatArray) -> None:
        if self._pending is not None:  # the pending close deposits the samples it was given
            self._flush()
        self._covered_samples = False
        k = int(idx.shape[0])
        if k > self.cap or s.shape != (k,):
            raise ValueError(f"a footprint sample of {k} cells does not fit {self.cap} cells")
        if k and (int(idx.min()) < 0 or int(idx.max()) >= self.grid.nx * self.grid.ny):
            raise ValueError("a footprint sample's cell index lies outside the grid")
        self.idx[i, :k] = idx
        self.s[i, :k] = s
        self.g[i, :, :k] = 0.0
        self.counts[i] = k

    def deposit(self, weight: float) -> None:
        if self.memory.fused:  # shared Q: a pending close (class doc)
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
        and the deposit of the base class's two calls in one compiled call, the same numbers;
        a pending close first, in the same call (class doc). Where the samples are covered
        (`_covered_samples`) only the deposits are made (`kernels.deposit_covered`: the Q of
        the kernel's first and last functions, `deposit_all`, whose dE and count are then
        +0.0 and 0) and the integrals are the zeros of the last call."""
        cell_area = self.grid.cell_area
        close = self._pending
        if self._covered_samples and (close is None or close >= 0.0):
            weights = np.array([weight] if close is None else [close, weight])
            self._pending = None
            self._k.deposit_covered(self._q, self.idx, self.s, self.counts, weights)
            if close is not None:  # deposit_all's (dE, count +) on covered cells: (+0.0, 0)
                self._error += 0.0 * cell_area
            return self._out.copy(), (self._error + 0.0 * cell_area, self._n_covered)
        theta = np.ascontiguousarray(theta)
        if close is not None:
            self._pending = None
            dc, nc, de, dn = self._k.close_integrals_deposit_shared(
                self._q, self.idx, self.s, self.g, self.counts, theta, self.target, cell_area,
                close, weight, self._levels, self._out,
            )  # fmt: skip
            self._error += dc * cell_area
            self._n_covered += nc
        else:
            de, dn = self._k.integrals_deposit_shared(
                self._q, self.idx, self.s, self.g, self.counts, theta, self.target, cell_area,
                weight, self._levels, self._out,
            )  # fmt: skip
        if not self._out.any():  # all zero: were the gathered levels all covered?
            self._covered_samples = self._samples_covered()
        return self._out.copy(), (self._error + de * cell_area, self._n_covered + dn)

    def _samples_covered(self) -> bool:
        """Is C* - level <= 0 at every agent's sample cells (`_levels`, the last gather: the
        test by which `integrals_one` skips a cell) and S >= 0 there (a deposit then never
        lowers Q)? NaN answers no."""
        for i in range(self.n):
            k = int(self.counts[i])
            c_star = self.target
            target = c_star[self.idx[i, :k]] if isinstance(c_star, np.ndarray) else c_star
            if not (np.all(target - self._levels[i, :k] <= 0.0) and np.all(self.s[i, :k] >= 0.0)):
                return False
        return True

    def integrals(self, theta: FloatArray) -> FloatArray:
        if self.memory.fused and self._parallel():  # gather and integrals in one parallel pass
            self._k.gather_integrals_parallel(
                self.q_total, self.idx, self.s, self.g, self.counts, np.ascontiguousarray(theta),
                self.target, self.grid.cell_area, self._levels, self._out,
            )  # fmt: skip
            return self._out.copy()
        self.gather()
        self._cov.integrals_all(
            self._levels, self.idx, self.s, self.g, self.counts, np.ascontiguousarray(theta),
            self.target, self.grid.cell_area, self._out,
        )  # fmt: skip
        return self._out.copy()

    def gather(self) -> None:
        """`_levels[i, :k]` = agent i's level at its k sample cells: Q (shared memory), or
        Q_i from the tiles (`TiledOwnMemory.gather`)."""
        if isinstance(self.memory, TiledOwnMemory | CompiledNetworkMemory):
            self.memory.gather(self)
        else:
            self._k.gather_shared(self.q_total, self.idx, self.counts, self._levels)

    def exact(self) -> tuple[float, int]:
        if self.grid.nx * self.grid.ny < RESYNC_COMPILED_MIN_CELLS:
            return super().exact()
        total, covered = self._k.error_and_covered(self.q_total, self._dom, self.target, 65536)
        return float(total) * self.grid.cell_area, int(covered)

    def coverage_rate(self, pose: FloatArray) -> float:
        if self.disc is not None:
            k = self.sample_disc_at(pose, self._scratch_idx, self._scratch_s, self._scratch_g)
            flat = self._scratch_idx[:k]
            return rate_sum(self.q_total[flat], self._scratch_s[:k], self.target_at(flat))
        g, fp = self.grid, self.sector
        assert fp is not None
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

    def sample_disc_at(
        self, pose: FloatArray, idx: np.ndarray, s: FloatArray, grad: FloatArray
    ) -> int:
        """The disc's sample at one pose into idx (cap,), s (cap,), grad (3, cap); the count."""
        g, disc = self.grid, self.disc
        assert disc is not None
        head = (np.ascontiguousarray(pose, dtype=np.float64), disc.radius, disc.peak, g.x0,
                g.y0, g.cell, g.nx, g.ny, self._dom)  # fmt: skip
        if self.occlusion is None:
            k = int(self._dsk.sample_one_disc(*head, idx, s, grad))
        else:
            oc = self.occlusion.occluders
            k = int(self._occ.sample_one_disc_occluded(
                *head, oc.circles, oc.segs, oc.verts, oc.nbrs, self.occlusion.softness, idx, s,
                grad,
            ))  # fmt: skip
        if k < 0:
            raise RuntimeError(f"footprint buffer of {self.cap} cells too small (engine bug)")
        return k

    def sample_of(self, i: int) -> FootprintSample:
        """Agent i's current sample as a `FootprintSample` (for tests and inspection)."""
        k = int(self.counts[i])
        flat = self.idx[i, :k].astype(np.intp)
        rows, cols = np.divmod(flat, self.grid.nx)
        return FootprintSample(rows, cols, flat, self.s[i, :k].copy(), self.g[i, :, :k].T.copy())


def disc_capacity(grid: Grid, fp: DiscFootprint) -> int:
    """Sample buffer capacity of a disc footprint on `grid`: its area plus a band one cell
    wide around its perimeter, padded (as `sector_capacity`)."""
    area_cells = math.pi * fp.radius**2 / grid.cell_area
    return math.ceil(area_cells + 3 * 2 * math.pi * fp.radius / grid.cell + 16)


def sector_capacity(grid: Grid, fp: Footprint) -> int:
    """Sample buffer capacity of a sector on `grid`: its area plus a band one cell wide around
    its perimeter, padded."""
    area_cells = fp.half_angle * fp.radius**2 / grid.cell_area
    perim_cells = (2 * fp.radius + 2 * fp.half_angle * fp.radius) / grid.cell
    return math.ceil(area_cells + 3 * perim_cells + 16)


__all__ = [
    "DEPOSIT_BANDS", "PARALLEL_MIN_AGENTS", "RESYNC_COMPILED_MIN_CELLS", "TILE",
    "CompiledNetworkMemory", "NumbaEngine", "TiledOwnMemory", "disc_capacity", "sector_capacity",
]  # fmt: skip
