"""The quick commands import no heavy library (issue 15: `anisocov --help`, `validate` and
`show` answer at once; their wall time is measured by benchmarks/cli_latency.py, not here)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("xarray", "pandas", "scipy", "numba", "matplotlib", "dask", "netCDF4")

PROBE = """
import json, sys
from anisocov.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as e:  # --help exits from argparse
    code = e.code
print(json.dumps({"code": code, "loaded": sorted(m for m in %r if m in sys.modules)}),
      file=sys.stderr)
"""


def _loaded(*args: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", PROBE % (HEAVY,), *args], capture_output=True, text=True, check=True
    )
    return json.loads(out.stderr.strip().splitlines()[-1])


@pytest.mark.parametrize(
    ("args", "allowed"),
    [
        (("--help",), ()),
        (("show", "paper"), ()),
        (("show", "--list"), ()),
        (("validate", "paper"), ()),  # numpy only: the seeded placements are built
        (("validate", "no-such-scenario"), ()),
    ],
)
def test_quick_commands_import_no_heavy_library(args: tuple[str, ...], allowed: tuple) -> None:
    got = _loaded(*args)
    assert got["code"] in (0, 2)
    assert [m for m in got["loaded"] if m not in allowed] == []


def test_the_package_imports_lazily_and_keeps_its_functions() -> None:
    code = (
        "import sys, anisocov; before = [m for m in %r if m in sys.modules];"
        "import anisocov.compare, anisocov.sweep_report;"
        "print(before, callable(anisocov.compare), type(anisocov.compare).__name__,"
        " type(anisocov.sweep_report).__name__, anisocov.Simulation.__name__)" % (HEAVY,)
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["[]", "True", "function", "function", "Simulation"]
