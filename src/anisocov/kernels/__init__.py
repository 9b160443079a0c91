"""Compiled twins (numba): the loops of the hot paths, each the twin of a NumPy reference.

`kernels/X.py` is the compiled twin of `<layer>/X.py`: `coverage` of `model.coverage` (footprint
sampling, the integrals (18)), `occlusion` of `model.occlusion` (the occluded sampler),
`neighbours` of `model.neighbours` (the neighbour grid), `control` of `model.control` (the
avoidance law), `safety` of `model.safety` (the guard), `engine` of `sim.engine` (the passes over
Q: deposits, gathers, own-memory tiles), `integrator` of `sim.integrator` (guarded moves),
`perception` of `sim.perception`, `env_batched` of `env.batched`; `fastmath` holds what they
share (a fast atan, prefetching, one loop compiled serial and parallel). Every twin is tested
equal to its reference, bit for bit where the docstring says so.

Layer: the ground floor. A kernel may import numba, NumPy and other kernels only: it takes
arrays and numbers, never a model object, so it may import nothing else of anisocov (the
reference module unpacks its dataclasses before calling it).
"""
