"""The coverage engine's interface: storage of Q (and Q_i) and the per-agent footprint work of
a step (`Engine`), the coverage memory as a strategy (`Memory`, `SharedMemory`), and what a
policy reads of it (`CoverageView`).

The two engines are `numpy_engine.NumpyEngine` (the reference) and `numba_engine.NumbaEngine`
(compiled); `make_engine` (the package) chooses one.
"""

from __future__ import annotations

import numpy as np

from ...model.coverage import Grid, h, rate_sum, sample_footprint
from ...model.geometry import FloatArray
from ...model.occlusion import Occlusion, sees
from ...model.sensing import Footprint
from ...model.sensing_disc import DiscFootprint
from ...world.network import Delta, NetworkSpec, decode_delta, deliver, encode_delta


class Memory:
    """Coverage memory as a strategy (chosen once, in the engine's constructor): which level
    each agent is given for its integrals (18). `SharedMemory`: the broadcast Q for all;
    `numpy_engine.DenseOwnMemory` and `numba_engine.TiledOwnMemory` (each with its engine, whose
    arrays it deposits from): agent i its own Q_i = int S_i dt, deposited alongside Q.

    deposit(eng, weight): the own levels' part of `Engine.deposit`; level_at(eng, i, flat):
    agent i's level at the flat cells (the NumPy engine; the compiled engine gathers its own,
    `NumbaEngine.gather`); dense(eng): (N, ny*nx) own levels or None; nbytes: memory held for
    them; fused: the integrals may read Q in the pass that deposits (shared only).
    """

    kind = "base"
    fused = False

    def deposit(self, eng: Engine, weight: float) -> None:
        return None

    def level_at(self, eng: Engine, i: int, flat: np.ndarray) -> FloatArray:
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


class DenseLevels(Memory):
    """Own levels held as N full grids, q: (N, cells) (`numpy_engine.DenseOwnMemory`, and
    `NetworkMemory` on either engine): agent i's level is row i."""

    q: FloatArray

    def level_at(self, eng: Engine, i: int, flat: np.ndarray) -> FloatArray:
        return self.q[i, flat]

    def dense(self, eng: Engine) -> FloatArray | None:
        return self.q

    def level_of(self, eng: Engine, i: int) -> FloatArray:
        return self.q[i]

    def nbytes(self) -> int:
        return int(self.q.nbytes)


class NetworkMemory(DenseLevels):
    """Each agent's level Q_i is what it deposited itself plus the deltas of Q the others sent
    it that arrived (issue 29, docs/network.md): agent j sends, at the steps k with
    k % period_steps == 0 (k > 0), the cells its footprint changed since its last message
    and the amounts (`network.encode_delta`); each other agent i receives it at the time
    `network.deliver` gives (or never: lost, out of range), and it is added to Q_i at the first
    step whose time is >= that. What is due at a step is added in the order (arrival time, seq,
    sender), so a run does not depend on the order messages were decided in.

    q: (N, cells) the levels Q_i; delta: (N, cells) each agent's deposits since its last
    message; pending: messages decided but not yet due, (t_arrive, seq, sender, receiver,
    indices, values). Counters: messages (sent, one per sender and period), bytes_sent (their
    `delta_size`, once per message: a broadcast), deliveries (messages x receivers that
    arrived), links (messages x receivers decided). The subclasses deposit from their engine's
    arrays: `numpy_engine.DenseNetworkMemory`, `numba_engine.CompiledNetworkMemory`.
    """

    kind = "network"

    def __init__(self, n: int, cells: int, spec: NetworkSpec, seed: int) -> None:
        self.spec, self.seed = spec, seed
        self.q = np.zeros((n, cells))
        self.delta = np.zeros((n, cells))
        self.pending: list[tuple[float, int, int, int, np.ndarray, np.ndarray]] = []
        self.messages = 0
        self.bytes_sent = 0
        self.deliveries = 0
        self.links = 0

    def exchange(self, step: int, t: float, poses: FloatArray) -> None:
        """The network's part of step `step` at time t (before the policy reads the levels):
        each agent sends its delta if a period ends here (distances from `poses` (N, 3)), then
        every message due by t is added to its receiver's level. An agent process does the
        same in three parts (`take`, `decide`, `apply_due`; docs/distributed.md)."""
        n = self.q.shape[0]
        if self.sends(step):
            seq = step // self.spec.period_steps
            for j in range(n):
                msg = decode_delta(self.take(j, seq, t))  # what every receiver reads
                for i in range(n):
                    if i == j:
                        continue
                    self.decide(msg, i, float(np.hypot(*(poses[i, :2] - poses[j, :2]))))
        self.apply_due(t)

    def sends(self, step: int) -> bool:
        """Does a period end at step `step` (k > 0, k % period_steps == 0)? Then every agent
        sends its delta, message number seq = k // period_steps."""
        return step > 0 and step % self.spec.period_steps == 0

    def take(self, j: int, seq: int, t: float) -> bytes:
        """Agent j's message `seq` sent at t [s]: the cells its deposits changed since its
        last message and the amounts (`network.encode_delta`); its delta is then cleared."""
        cells = np.flatnonzero(self.delta[j]).astype(np.int32)
        data = encode_delta(cells, self.delta[j, cells], j, seq, t)
        self.delta[j, cells] = 0.0
        self.messages += 1
        self.bytes_sent += len(data)
        return data

    def decide(self, msg: Delta, receiver: int, distance: float) -> None:
        """`network.deliver` for one message and receiver at `distance` [m] from the sender at
        the send time: kept as pending with its arrival time, or dropped (lost, out of
        range)."""
        self.links += 1
        arrive = deliver(self.seed, msg.sender, receiver, msg.seq, msg.t, distance, self.spec)
        if arrive is not None:
            self.pending.append((arrive, msg.seq, msg.sender, receiver, msg.indices, msg.values))

    def apply_due(self, t: float) -> None:
        """Add every pending message due by t [s] to its receiver's level, in the order
        (arrival time, seq, sender, receiver)."""
        if not self.pending:
            return
        due = [m for m in self.pending if m[0] <= t]
        if not due:
            return
        self.pending = [m for m in self.pending if m[0] > t]
        due.sort(key=lambda m: m[:4])
        for _, _, _, i, cells, values in due:
            self.q[i, cells] += values
        self.deliveries += len(due)

    def counters(self) -> dict[str, int]:
        """messages, bytes_sent, links (messages x receivers decided), deliveries (of those,
        the ones that arrived) and pending (decided, not yet arrived)."""
        return {
            "messages": self.messages,
            "bytes_sent": self.bytes_sent,
            "links": self.links,
            "deliveries": self.deliveries,
            "pending": len(self.pending),
        }

    def nbytes(self) -> int:
        return int(self.q.nbytes + self.delta.nbytes)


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

    def cells_of(self, i: int) -> tuple[np.ndarray, FloatArray]:
        """Agent i's current footprint sample as (flat cell indices (k,) int32, S_i there (k,)
        float64): what its deposits add to Q, weight * S_i, per half step (`install`)."""
        raise NotImplementedError

    def install(self, i: int, idx: np.ndarray, s: FloatArray) -> None:
        """Make (idx, s) of `cells_of` agent i's sample without sampling it (an agent process
        learns a peer's footprint from its message, docs/distributed.md): its later deposits
        are then those of the engine that sampled it, bit for bit. The gradient rows are not
        sent, so agent i's own integrals (18) are not meaningful after it (only its deposits)."""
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


class CoverageView:
    """Read-only access to an engine's levels for a policy (`policies.base.CoverageMemory`).

    kind: "shared" (every agent is given the broadcast Q), "own" (agent i its Q_i) or
    "network" (agent i its Q_i plus what the network delivered of the others'; `NetworkMemory`).
    level(i), shared(): (ny, nx) read-only views (shared(): the global Q in every mode, also
    "network"); error(): E (6) recomputed from Q; coverage_rate(pose): -e~ of (15) on the
    global Q. In `supervise` (before the step's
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


__all__ = ["CoverageView", "Engine", "Memory", "NetworkMemory", "SharedMemory"]
