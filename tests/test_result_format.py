"""result.nc follows the CF conventions (docs/result-format.md): axes with CF attributes, no fill
values, the scenario as run embedded; a CF checker finds no errors; MATLAB/Octave's `ncread`
reads the same numbers as xarray."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import netCDF4
import numpy as np
import pytest

from anisocov import load_result, load_scenario
from anisocov.config.loading import scenario_from_dict
from anisocov.sim.result import TIME_UNITS
from anisocov.sim.simulation import Simulation

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SEED = 4  # not the scenario's seed (0): the file must say which one ran
TINY = [
    "domain.cell=0.5",
    "agents.count=2",
    "simulation.duration=2",
    "simulation.snapshot_times=[0, 1, 2]",
    "obstacles.circles=[{x=7.5,y=7.5,radius=1.0}]",
]


@pytest.fixture(scope="module")
def result_nc(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """result.nc of a 2 s, 2-agent run on a 0.5 m grid with one obstacle, seed 4."""
    out = tmp_path_factory.mktemp("run")
    nc, _ = Simulation(load_scenario("paper", TINY), SEED).run().save(out)
    return nc


def test_no_variable_carries_a_fill_value(result_nc: Path) -> None:
    with netCDF4.Dataset(result_nc) as f:
        filled = [name for name, var in f.variables.items() if "_FillValue" in var.ncattrs()]
    assert filled == []  # CF 2.5.1: never on a coordinate variable; no data is missing


@pytest.mark.parametrize(
    ("name", "attrs"),
    [
        ("time", {"axis": "T", "standard_name": "time", "units": TIME_UNITS}),
        ("x", {"axis": "X", "standard_name": "projection_x_coordinate", "units": "m"}),
        ("y", {"axis": "Y", "standard_name": "projection_y_coordinate", "units": "m"}),
    ],
)
def test_axes_carry_cf_attributes(result_nc: Path, name: str, attrs: dict[str, str]) -> None:
    with netCDF4.Dataset(result_nc) as f:
        var = f.variables[name]
        got = {k: var.getncattr(k) for k in var.ncattrs()}
        assert var.dtype == np.float64
    assert attrs.items() <= got.items()
    assert got["long_name"]


def test_every_variable_has_a_long_name_and_no_int64(result_nc: Path) -> None:
    with netCDF4.Dataset(result_nc) as f:
        unnamed = [n for n, v in f.variables.items() if "long_name" not in v.ncattrs()]
        wide = [n for n, v in f.variables.items() if v.dtype == np.int64]
    assert unnamed == [] and wide == []  # CF-1.8 has no 64-bit integers


def test_embedded_scenario_is_the_one_that_ran(result_nc: Path) -> None:
    ds = load_result(result_nc)
    embedded = tomllib.loads(ds.attrs["scenario"])
    assert embedded["seed"] == ds.attrs["seed"] == SEED
    again = scenario_from_dict(embedded)
    assert again.model_copy(update={"seed": 0}) == load_scenario("paper", TINY)
    assert f"seed {SEED}" in ds.attrs["history"]


def test_load_result_keeps_time_in_seconds(result_nc: Path) -> None:
    t = load_result(result_nc)["time"].values
    assert t.dtype == np.float64
    np.testing.assert_allclose(t, np.arange(41) * 0.05, rtol=0, atol=1e-12)


def _failed_checks(report: dict[str, object], priority: str) -> list[str]:
    failed = []
    for check in report[priority]:  # type: ignore[attr-defined]
        value = check["value"]
        ok = value[0] == value[1] if isinstance(value, list | tuple) else bool(value)
        if not ok:
            failed.append(f"{check['name']}: {check['msgs'][:2]}")
    return failed


def test_cf_checker_finds_no_errors(result_nc: Path, tmp_path: Path) -> None:
    """IOOS compliance-checker, CF-1.8 suite: no error (high priority); the only warning is the
    documented dimension order (docs/result-format.md, "CF conventions")."""
    runner = pytest.importorskip("compliance_checker.runner", reason="pip install '.[test]'")
    runner.CheckSuite().load_all_available_checkers()
    report_path = tmp_path / "cf.json"
    runner.ComplianceChecker.run_checker(
        str(result_nc),
        ["cf:1.8"],
        verbose=0,
        criteria="normal",
        output_filename=str(report_path),
        output_format="json",
    )
    report = json.loads(report_path.read_text())["cf:1.8"]
    assert _failed_checks(report, "high_priorities") == []
    warnings = _failed_checks(report, "medium_priorities")
    assert all(w.startswith("§2.4 Dimensions") for w in warnings), warnings
    assert _failed_checks(report, "low_priorities") == []


def test_octave_ncread_reads_what_xarray_reads(result_nc: Path) -> None:
    """The MATLAB promise, checked with GNU Octave and its netcdf package (`ncread`)."""
    octave = shutil.which("octave")
    if octave is None:
        pytest.skip("octave is not installed (Debian: apt-get install octave octave-netcdf)")
    script = (
        "pkg load netcdf; "
        f"v = ncread('{result_nc}', 'normalized_error'); t = ncread('{result_nc}', 'time'); "
        "printf('%d %d\\n', size(v)); printf('%.17g\\n', [v; t]);"
    )
    proc = subprocess.run(
        [octave, "--no-gui", "--no-window-system", "--quiet", "--norc", "--eval", script],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.split()
    ds = load_result(result_nc)
    n = ds.sizes["time"]
    assert [int(lines[0]), int(lines[1])] == [n, 1]
    numbers = np.array([float(x) for x in lines[2:]])
    np.testing.assert_array_equal(numbers[:n], ds["normalized_error"].values)
    np.testing.assert_array_equal(numbers[n:], ds["time"].values)  # plain seconds in MATLAB
