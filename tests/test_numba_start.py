"""numba's start in a fresh process without scipy.linalg (issue 27): the first compiled call of
a kernel loads numba's registries, whose BLAS probe would import scipy.linalg
(`kernels.fastmath.skip_blas_probe`); BLAS still works where a function uses it."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytest.importorskip("numba")

PROBE = """
import json, sys
import numpy as np
from anisocov.kernels import integrator
finite, moved_any, moved = integrator.moved_agents(np.zeros((4, 3)), np.eye(4, 3))
first = {"scipy_linalg": "scipy.linalg" in sys.modules, "moved": moved.tolist(),
         "finite": bool(finite), "moved_any": bool(moved_any)}
import numba
from numba.np import arraymath
rng = np.random.default_rng(3)
a, b = rng.random((5, 7)), rng.random((7, 4))
dot = numba.njit(lambda x, y: np.dot(x, y))(a, b)
print(json.dumps({**first, "have_blas": bool(arraymath._HAVE_BLAS),
                  "dot_error": float(np.max(np.abs(dot - a @ b))),
                  "blas_real": hasattr(sys.modules["scipy.linalg.cython_blas"], "__pyx_capi__")}))
"""


def test_first_kernel_call_imports_no_scipy_linalg_and_blas_still_works() -> None:
    """A kernel's first call leaves scipy.linalg unimported; np.dot compiled afterwards gets
    scipy's real BLAS module and agrees with NumPy's product (5x7 by 7x4, float64) to rounding."""
    out = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, check=True
    ).stdout
    got = json.loads(out.strip().splitlines()[-1])
    assert got["scipy_linalg"] is False
    # the kernel itself answered: rows 0-2 of eye(4, 3) differ from zeros, row 3 does not
    assert got["moved"] == [0, 1, 2] and got["finite"] and got["moved_any"]
    assert got["have_blas"] is True
    assert got["blas_real"] is True
    assert got["dot_error"] < 1e-14


STAND_IN = """
import json, sys
from anisocov.kernels.fastmath import BLAS_MODULE, BlasStandIn
assert "scipy.linalg" not in sys.modules
stand_in = BlasStandIn(BLAS_MODULE)
sys.modules[BLAS_MODULE] = stand_in
capi = stand_in.__pyx_capi__  # a read, as a Cython module importing scipy's BLAS makes
real = sys.modules[BLAS_MODULE]
same = sorted(capi) == sorted(real.__pyx_capi__)
print(json.dumps({"replaced": real is not stand_in, "same": same, "ddot": "ddot" in capi}))
"""


def test_a_read_from_the_stand_in_is_answered_by_scipys_real_blas_module() -> None:
    """Another thread reading from the stand-in while the probe runs gets scipy's real BLAS
    (its C entry points, `__pyx_capi__`, ddot among them), and the stand-in leaves
    sys.modules."""
    out = subprocess.run(
        [sys.executable, "-c", STAND_IN], capture_output=True, text=True, check=True
    ).stdout
    got = json.loads(out.strip().splitlines()[-1])
    assert got == {"replaced": True, "same": True, "ddot": True}
