"""Coverage engines: storage of Q (and Q_i) and the per-agent footprint work of a step.

Two implementations with one interface (`base.Engine`): `NumpyEngine` (the reference, built on
`coverage.sample_footprint` and `coverage.footprint_integrals`: `numpy_engine`) and
`NumbaEngine` (the compiled kernels of `kernels.coverage`, `kernels.occlusion` and
`kernels.engine`, sector cells only, agents sampled in parallel: `numba_engine`). They agree to
rounding (tests/test_engine.py). `make_engine` picks numba when it is installed, unless told
otherwise.
"""

from __future__ import annotations

from typing import Literal

from ... import kernels
from ...model.coverage import Grid
from ...model.geometry import FloatArray
from ...model.occlusion import Occlusion
from ...model.sensing import Footprint
from ...model.sensing_disc import DiscFootprint
from ...world.network import NetworkSpec
from .base import CoverageView, Engine, Memory, NetworkMemory, SharedMemory
from .numba_engine import (
    DEPOSIT_BANDS,
    PARALLEL_MIN_AGENTS,
    RESYNC_COMPILED_MIN_CELLS,
    TILE,
    CompiledNetworkMemory,
    NumbaEngine,
    TiledOwnMemory,
    sector_capacity,
)
from .numpy_engine import DenseNetworkMemory, DenseOwnMemory, NumpyEngine

KernelChoice = Literal["auto", "numpy", "numba"]


def numba_available() -> bool:
    """Is numba installed (`kernels.available`, the one backend test)?"""
    return kernels.available()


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
    network: tuple[NetworkSpec, int] | None = None,
) -> Engine:
    """The engine for `kernel`: "auto" takes numba when it is installed, else NumPy.
    c_star_map: (ny, nx) or (ny*nx,) per-cell C*(p) (`priority.target_map`), None: constant.

    A `DiscFootprint` (the isotropic baseline's sensor) is sampled by the compiled disc
    kernels (`kernels.sensing_disc`) too; a mixed team's `footprints` are sectors only.
    occlusion: the occluders and softness (`Setup.occlusion`); None, or one without any
    occluder, gives the unoccluded engine (the same code path and numbers as before).
    network: (spec, seed) of a `[network]` (`world.network`): each agent's level is then its
    own deposits plus what the network delivered of the others' (`NetworkMemory`); None: `own`
    decides between the own levels and the shared Q.
    """
    if occlusion is not None and occlusion.occluders.empty:
        occlusion = None
    if isinstance(fp, DiscFootprint):
        footprints = None  # every agent deposits with the one disc (a mixed team's are sectors)
    if kernel == "numba" or (kernel == "auto" and numba_available()):
        if not numba_available():
            raise ImportError("simulation.kernel = 'numba' needs numba (pip install numba)")
        return NumbaEngine(grid, fp, n, c_star, own, footprints, c_star_map, occlusion, network)
    return NumpyEngine(grid, fp, n, c_star, own, footprints, c_star_map, occlusion, network)


__all__ = [
    "DEPOSIT_BANDS", "PARALLEL_MIN_AGENTS", "RESYNC_COMPILED_MIN_CELLS", "TILE",
    "CompiledNetworkMemory", "CoverageView", "DenseNetworkMemory", "DenseOwnMemory", "Engine",
    "KernelChoice", "Memory", "NetworkMemory", "NumbaEngine", "NumpyEngine", "SharedMemory",
    "TiledOwnMemory", "make_engine", "numba_available", "sector_capacity",
]  # fmt: skip
