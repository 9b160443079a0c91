"""The NumPy engine: the reference implementation of `base.Engine`, one
`coverage.FootprintSample` per agent (`coverage.sample_footprint`, `footprint_integrals`), and
its own-memory levels Q_i as N full grids (`DenseOwnMemory`)."""

from __future__ import annotations

import numpy as np

from ...model.coverage import FootprintSample, Grid, footprint_integrals, h, sample_footprint
from ...model.geometry import FloatArray
from ...model.occlusion import Occlusion
from ...model.sensing import Footprint
from ...model.sensing_disc import DiscFootprint
from ...world.network import NetworkSpec
from .base import DenseLevels, Engine, Memory, NetworkMemory, SharedMemory


class DenseOwnMemory(DenseLevels):
    """Own levels Q_i as N full grids (the NumPy reference)."""

    kind = "own"

    def __init__(self, n: int, cells: int) -> None:
        self.q = np.zeros((n, cells))

    def deposit(self, eng: Engine, weight: float) -> None:
        assert isinstance(eng, NumpyEngine)
        for i, smp in enumerate(eng.samples):
            self.q[i, smp.flat] += weight * smp.s


class DenseNetworkMemory(NetworkMemory):
    """`NetworkMemory` deposited from the NumPy engine's samples: Q_i and the delta += the
    agent's own weight * S_i (the arithmetic of `DenseOwnMemory`)."""

    def deposit(self, eng: Engine, weight: float) -> None:
        assert isinstance(eng, NumpyEngine)
        for i, smp in enumerate(eng.samples):
            add = weight * smp.s
            self.q[i, smp.flat] += add
            self.delta[i, smp.flat] += add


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
        network: tuple[NetworkSpec, int] | None = None,
    ) -> None:
        """network: (spec, seed) of a `[network]`: the memory is then `DenseNetworkMemory`
        (`own` is not read)."""
        super().__init__(grid, fp, n, c_star, footprints, c_star_map, occlusion)
        cells = grid.ny * grid.nx
        self.memory: Memory = (
            DenseNetworkMemory(n, cells, *network)
            if network is not None
            else DenseOwnMemory(n, cells)
            if own
            else SharedMemory()
        )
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


__all__ = ["DenseNetworkMemory", "DenseOwnMemory", "NumpyEngine"]
