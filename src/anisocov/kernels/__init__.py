"""Compiled twins (numba): the loops of the hot paths, each the twin of a NumPy reference.

`kernels/X.py` is the compiled twin of `<layer>/X.py`: `coverage` of `model.coverage` (footprint
sampling, the integrals (18)), `occlusion` of `model.occlusion` (the occluded samplers),
`sensing_disc` of `model.sensing_disc` (the isotropic disc's sampler),
`neighbours` of `model.neighbours` (the neighbour grid), `control` of `model.control` (the
avoidance law), `safety` of `model.safety` (the guard), `engine` of `sim.engine` (the passes over
Q: deposits, gathers, own-memory tiles), `integrator` of `sim.integrator` (guarded moves),
`perception` of `sim.perception`, `env_batched` of `env.batched`; `fastmath` holds what they
share (a fast atan, prefetching, one loop compiled serial and parallel). Every twin is tested
equal to its reference, bit for bit where the docstring says so.

The one backend switch is `available()`: a module with a compiled twin asks it, and imports the
twin (and numba) only where it says yes; the scenario's `simulation.kernel` ("auto", "numpy",
"numba") then chooses the engine (`sim.engine.make_engine`).

Layer: the ground floor. A kernel may import numba, NumPy and other kernels only: it takes
arrays and numbers, never a model object, so it may import nothing else of anisocov (the
reference module unpacks its dataclasses before calling it). This package itself imports
neither numba nor a kernel.
"""

from __future__ import annotations

import functools
import importlib.util


@functools.cache
def available() -> bool:
    """Is numba installed, so that the compiled twins can be imported (not importing it)?"""
    return importlib.util.find_spec("numba") is not None


__all__ = ["available"]
