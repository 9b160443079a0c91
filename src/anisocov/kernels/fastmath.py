"""What the compiled twins share: a fast atan, cache-line prefetching, one body compiled
both serial and parallel, and numba's start without its BLAS probe.

`fast_atan` (and its unreduced core `atan_core`) is Cephes' atan, several times cheaper than
libm's atan2 in the footprint samplers (`kernels.coverage`, `kernels.occlusion`); `prefetch` and
`prefetch_read` ask the CPU for a cache line ahead of its use (the deposits of `kernels.engine`,
the sampler's domain mask). `serial_and_parallel` compiles one loop over agents (or worlds) twice,
with and without numba's `parallel=True`. `skip_blas_probe` (run when this module is imported)
keeps numba's first compiled call from importing scipy.linalg. Importing this module requires
numba.
"""

from __future__ import annotations

import importlib
import math
import sys
import types as pytypes
from collections.abc import Callable
from typing import Any

import numba as nb
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

#: The module numba's BLAS probe imports (`numba.np.linalg.ensure_blas`).
BLAS_MODULE = "scipy.linalg.cython_blas"


class BlasStandIn(pytypes.ModuleType):
    """The empty module `skip_blas_probe` puts under `BLAS_MODULE` while numba's probe runs.
    Should anything else read from it meanwhile (another thread importing a scipy module that
    needs scipy's BLAS), the read takes it out of `sys.modules` and is answered from scipy's
    real module, imported then."""

    def __getattr__(self, name: str) -> Any:
        if sys.modules.get(self.__name__) is self:
            del sys.modules[self.__name__]
        return getattr(importlib.import_module(self.__name__), name)


def skip_blas_probe() -> bool:
    """Import `numba.np.arraymath` without the scipy.linalg import of its BLAS probe; True if
    this call did so (False: arraymath or scipy's BLAS module was imported already).

    numba loads its typing and lowering registries on the first compiled call of a process
    (a kernel's cache load included), and one of them, `numba.np.arraymath`, asks at import
    whether BLAS is there (`_check_blas`: `import scipy.linalg.cython_blas`), for np.dot and
    the functions built on it. Importing scipy.linalg costs 0.2-0.25 s on the project's
    machine (scipy's array-API layer imports numpy.f2py), a fifth of `anisocov run paper`'s
    simulation phase, and no kernel here uses BLAS. So arraymath is imported (here, when the
    kernels are: some 0.05 s that the first compiled call no longer pays) with a stand-in
    module under that name (`BlasStandIn`), which is removed right after: the probe answers
    yes (scipy is a dependency of anisocov, so BLAS is there), numba's check that scipy's BLAS
    has the integer width numba was built for still runs (it reads scipy.__config__), and any
    later import of the name (np.dot typed in a kernel, numba's BLAS wrappers at their first
    call) gets scipy's real module."""
    if "numba.np.arraymath" in sys.modules or BLAS_MODULE in sys.modules:
        return False
    stand_in = BlasStandIn(BLAS_MODULE)
    sys.modules[BLAS_MODULE] = stand_in
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        if sys.modules.get(BLAS_MODULE) is stand_in:
            del sys.modules[BLAS_MODULE]
    return True


skip_blas_probe()

# Rational approximation of atan on [0, 0.66] with Cephes' range reduction (S. L. Moshier,
# Cephes Math Library, atan.c): relative error ~2e-16 on the whole line. Inside a sector of
# half-angle alpha < pi/2 the body-frame x is positive, so phi = atan(y/x) and no quadrant logic
# is needed; this is several times cheaper than libm's atan2 and, being branch-light, keeps the
# sampling loop fast (atan2 was ~60% of it).
_AT_P = (-8.750608600031904122785e-01, -1.615753718733365076637e01, -7.500855792314704667340e01,
         -1.228866684490136173410e02, -6.485021904942025371773e01)  # fmt: skip
_AT_Q = (2.485846490142306297962e01, 1.650270098316988542046e02, 4.328810604912902668951e02,
         4.853903996359136964868e02, 1.945506571482613964425e02)  # fmt: skip
_TAN_3PI_8 = 2.41421356237309504880
_PIO2_LO = 6.123233995736765886130e-17  # pi/2 - fl(pi/2)


def _prefetch_intrinsic(write: int):  # type: ignore[no-untyped-def]
    """An intrinsic f(arr, i) that asks the CPU to bring the cache line of arr[i] (1-D,
    0 <= i < arr.size) into its caches (`llvm.prefetch`, high locality; write: 1 for a line
    that will be written, 0 for one only read). It changes no value, only when the memory is
    read: the deposits and the sampler touch Q and the domain mask in short row segments of
    sectors, each line once per pass, so without it much of their time went to waiting for
    those lines."""

    @intrinsic
    def prefetch(typingctx, arr, i):  # type: ignore[no-untyped-def]
        sig = types.void(arr, i)

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            aryty = signature.args[0]
            ary = context.make_array(aryty)(context, builder, args[0])
            ptr = cgutils.get_item_pointer(
                context, builder, aryty, ary, [args[1]], wraparound=False
            )
            i8p = ir.IntType(8).as_pointer()
            i32 = ir.IntType(32)
            fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
            fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0")
            builder.call(fn, [builder.bitcast(ptr, i8p), i32(write), i32(3), i32(1)])
            return context.get_dummy_value()

        return sig, codegen

    return prefetch


prefetch = _prefetch_intrinsic(1)
prefetch_read = _prefetch_intrinsic(0)


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def atan_core(x: float) -> float:
    """atan(x) for |x| <= 0.66 by the rational form of `fast_atan` (no reduction)."""
    z = x * x
    p = (((_AT_P[0] * z + _AT_P[1]) * z + _AT_P[2]) * z + _AT_P[3]) * z + _AT_P[4]
    q = ((((z + _AT_Q[0]) * z + _AT_Q[1]) * z + _AT_Q[2]) * z + _AT_Q[3]) * z + _AT_Q[4]
    return x * (z * p / q) + x


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def fast_atan(x: float) -> float:
    """atan(x) for finite x, to within ~2 ulp of the correctly rounded value."""
    if abs(x) <= 0.66:  # every cell of a sector with alpha <= 33 deg: no reduction, and the
        # rational form is odd in x, so no sign either (the same numbers as the path below)
        return atan_core(x)
    sign = 1.0
    if x < 0.0:
        x = -x
        sign = -1.0
    if x > _TAN_3PI_8:
        y = 0.5 * math.pi
        f = _PIO2_LO
        x = -1.0 / x
    elif x > 0.66:
        y = 0.25 * math.pi
        f = 0.5 * _PIO2_LO
        x = (x - 1.0) / (x + 1.0)
    else:
        y = 0.0
        f = 0.0
    return sign * (y + (atan_core(x) + f))


def serial_and_parallel(body: Callable[..., Any]) -> tuple[Any, Any]:
    """(serial, parallel): the plain function `body`, whose outer loop is `nb.prange`, compiled
    twice, as `body.__name__` without its leading underscore and with `_parallel` added.

    In the serial one numba runs the prange as a range (the code of a range loop, so the same
    machine code as a loop written with range); in the parallel one the iterations are spread
    over the cores. Each is compiled from its own copy of `body` under its own name, because
    numba's on-disk cache is keyed by the function's qualified name and bytecode, not by the
    compiler's flags: the same function compiled twice would load one of the two for both."""
    name = body.__name__.lstrip("_")
    compiled = []
    for twin, parallel in ((name, False), (name + "_parallel", True)):
        fn = pytypes.FunctionType(
            body.__code__, body.__globals__, twin, body.__defaults__, body.__closure__
        )
        fn.__qualname__ = twin
        fn.__doc__ = body.__doc__
        fn.__annotations__ = body.__annotations__
        compiled.append(nb.njit(cache=True, nogil=True, error_model="numpy", parallel=parallel)(fn))
    return compiled[0], compiled[1]


__all__ = [
    "BLAS_MODULE",
    "BlasStandIn",
    "atan_core",
    "fast_atan",
    "prefetch",
    "prefetch_read",
    "serial_and_parallel",
    "skip_blas_probe",
]
