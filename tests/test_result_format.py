"""result.nc follows the CF and ACDD conventions (docs/result-format.md): axes with CF
attributes, no fill values, UDUNITS unit strings, discovery attributes, `history` with the
command and its time, the scenario as run embedded; time in plain seconds, so a plain
`xarray.open_dataset(...).sel(time=t)` works, and MATLAB/Octave's `ncread` and `ncdump` read
the same numbers as xarray; files of before issue 28 (time in "seconds since 1970-01-01") are
read by `load_result` as they were."""

from __future__ import annotations

import json
import re
import shlex
import shutil
import subprocess
import sys
from datetime import datetime, timedelta, timezone
from pathlib import Path

import netCDF4
import numpy as np
import pytest
import xarray as xr

import anisocov
from anisocov import load_result, load_scenario
from anisocov.cli import main
from anisocov.config.loading import scenario_from_dict
from anisocov.sim.result import LEGACY_TIME_UNITS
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


DT = 0.05  # the paper scenario's time step [s]
STAMP = re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ")  # ISO 8601, UTC, to the second


@pytest.fixture(scope="module")
def result_nc(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """result.nc of a 2 s, 2-agent run on a 0.5 m grid with one obstacle, seed 4."""
    out = tmp_path_factory.mktemp("run")
    nc, _ = Simulation(load_scenario("paper", TINY), SEED).run().save(out)
    return nc


def _legacy_copy(nc: Path, dest: Path) -> Path:
    """A copy of `nc` with time encoded as result files before issue 28 had it: CF calendar
    time "seconds since 1970-01-01 00:00:00" (the epoch standing for t = 0), the same numbers."""
    shutil.copy(nc, dest)
    with netCDF4.Dataset(dest, "a") as f:
        t = f.variables["time"]
        t.setncatts({"units": LEGACY_TIME_UNITS, "calendar": "standard", "standard_name": "time",
                     "axis": "T"})  # fmt: skip
    return dest


def test_no_variable_carries_a_fill_value(result_nc: Path) -> None:
    with netCDF4.Dataset(result_nc) as f:
        filled = [name for name, var in f.variables.items() if "_FillValue" in var.ncattrs()]
    assert filled == []  # CF 2.5.1: never on a coordinate variable; no data is missing


@pytest.mark.parametrize(
    ("name", "attrs"),
    [
        ("time", {"units": "s"}),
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
    if name == "time":  # a duration axis: nothing that makes readers take it for a date
        assert not {"axis", "standard_name", "calendar"} & got.keys()
        assert "since" not in got["units"]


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


def _stamp_near_now(text: str, before: datetime) -> datetime:
    """The ISO timestamp at the start of `text`, checked to lie between `before` and now."""
    m = STAMP.match(text)
    assert m, text
    t = datetime.strptime(m.group(), "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=timezone.utc)
    assert before - timedelta(seconds=1) <= t <= datetime.now(timezone.utc)
    return t


def test_history_of_a_library_run_names_the_function_and_the_time(tmp_path: Path) -> None:
    before = datetime.now(timezone.utc)
    Simulation(load_scenario("paper", TINY), SEED).run().save(tmp_path / "sim")
    anisocov.run("paper", SEED, TINY, out=tmp_path / "api", figures=False)
    for sub, function in (("sim", "anisocov.Simulation"), ("api", "anisocov.run")):
        attrs = load_result(tmp_path / sub).attrs
        _stamp_near_now(attrs["history"], before)
        assert attrs["history"].startswith(f"{attrs['date_created']}: written by {function} (")


def test_history_of_a_cli_run_is_its_command_line(tmp_path: Path) -> None:
    """The command as typed, quoted so that a shell runs it again (a value with a space)."""
    out = tmp_path / "out dir"
    argv = ["run", "paper", *[a for o in TINY for a in ("--set", o)], "--seed", str(SEED),
            "--no-figures", "--out", str(out)]  # fmt: skip
    before = datetime.now(timezone.utc)
    assert main(argv) == 0
    history = load_result(out).attrs["history"]
    t = _stamp_near_now(history, before)
    command = history.split(": ", 1)[1].rsplit(" (anisocov ", 1)[0]
    assert shlex.split(command) == ["anisocov", *argv]
    assert load_result(out).attrs["date_created"] == t.strftime("%Y-%m-%dT%H:%M:%SZ")


ACDD_GLOBALS = ("title", "summary", "keywords", "Conventions", "id", "date_created",
                "creator_name", "source", "history", "processing_level", "product_version",
                "standard_name_vocabulary", "time_coverage_duration",
                "time_coverage_resolution")  # fmt: skip


def test_discovery_attributes(result_nc: Path) -> None:
    """ACDD-1.3 global attributes, with values that follow from the run: 41 instants of 0.05 s
    make a 2 s run (ISO 8601 durations), and the id is the same for the same run."""
    attrs = load_result(result_nc).attrs
    assert all(isinstance(attrs.get(k), str) and attrs[k] for k in ACDD_GLOBALS)
    assert attrs["Conventions"] == "CF-1.10, ACDD-1.3"
    assert STAMP.fullmatch(attrs["date_created"])
    assert attrs["time_coverage_duration"] == "PT2S"
    assert attrs["time_coverage_resolution"] == "PT0.05S"
    assert "2 unicycle agents" in attrs["summary"] and f"seed {SEED}" in attrs["summary"]
    again = Simulation(load_scenario("paper", TINY), SEED).run().dataset.attrs
    other = Simulation(load_scenario("paper", TINY), SEED + 1).run().dataset.attrs
    assert again["id"] == attrs["id"] != other["id"]


def test_units_are_udunits_strings(result_nc: Path) -> None:
    """Every units attribute parses as UDUNITS-2 (cf_units, which compliance-checker uses), is
    written the CF way ("m s-1", never "m/s"), and the speeds and rates are what they say."""
    cf_units = pytest.importorskip("cf_units", reason="pip install '.[test]'")
    with netCDF4.Dataset(result_nc) as f:
        units = {n: v.getncattr("units") for n, v in f.variables.items() if "units" in v.ncattrs()}
    assert not [u for u in units.values() if "/" in u]
    for u in set(units.values()):
        cf_units.Unit(u)  # raises ValueError on a string UDUNITS does not know
    assert units["u"] == units["agent_max_speed"] == "m s-1"
    assert units["omega"] == units["agent_max_turn_rate"] == "rad s-1"
    assert cf_units.Unit("m s-1").convert(1.0, "km h-1") == pytest.approx(3.6)


def test_plain_xarray_reads_time_as_seconds(result_nc: Path) -> None:
    """What the README does: a plain `xr.open_dataset(path)` (no decode_times=False), time in
    float seconds, `.sel(time=1.0)` the instant 1.0 / dt = 20; every variable as load_result."""
    ref = load_result(result_nc)
    with xr.open_dataset(result_nc) as ds:
        assert ds["time"].dtype == np.float64
        at = ds.sel(time=1.0)
        np.testing.assert_array_equal(at["pos_x"].values, ref["pos_x"].values[round(1.0 / DT)])
        assert float(at["time"]) == ref["time"].values[20]
        for name in ref.variables:
            np.testing.assert_array_equal(ds[name].values, ref[name].values)
    np.testing.assert_allclose(ref["time"].values, np.arange(41) * DT, rtol=0, atol=1e-12)


def test_files_before_issue_28_read_as_before(result_nc: Path, tmp_path: Path) -> None:
    """load_result reads a result.nc with the old time encoding (seconds since 1970-01-01,
    the epoch standing for t = 0) as the same float seconds and values as the new file; a
    plain xarray decodes that old axis to dates, which subtract back to the same seconds."""
    old = _legacy_copy(result_nc, tmp_path / "old.nc")
    a, b = load_result(old), load_result(result_nc)
    assert a["time"].dtype == np.float64
    for name in b.variables:
        np.testing.assert_array_equal(a[name].values, b[name].values)
    with xr.open_dataset(old) as plain:
        assert plain["time"].dtype.kind == "M"
        secs = (plain["time"].values - np.datetime64("1970-01-01")) / np.timedelta64(1, "s")
    np.testing.assert_allclose(secs, b["time"].values, rtol=0, atol=1e-6)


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
            failed.append(f"{check['name']}: {check['msgs']}")
    return failed


def _checker_report(nc: Path, suite: str, tmp_path: Path) -> dict[str, object]:
    runner = pytest.importorskip("compliance_checker.runner", reason="pip install '.[test]'")
    runner.CheckSuite().load_all_available_checkers()
    report_path = tmp_path / f"{suite.replace(':', '-')}.json"
    runner.ComplianceChecker.run_checker(
        str(nc),
        [suite],
        verbose=0,
        criteria="normal",
        output_filename=str(report_path),
        output_format="json",
    )
    return json.loads(report_path.read_text())[suite]  # type: ignore[no-any-return]


TIME_NAME_RULE = "§5.1 Independent Latitude, Longitude, Vertical, and Time Axes"
"""The checker's one rule result.nc does not meet, by choice (docs/result-format.md, "Time"):
it takes a dimension *named* `time` for a calendar axis and wants standard_name "time", which
CF then requires to have "since <date>" units, which every xarray decodes to dates."""


def test_cf_checker_finds_no_errors_but_the_time_name_rule(result_nc: Path, tmp_path: Path) -> None:
    """IOOS compliance-checker, CF-1.10 suite: no error, warning or note, but for the §5.1
    rule on the dimension's name, and that one for `time` only."""
    report = _checker_report(result_nc, "cf:1.10", tmp_path)
    high = _failed_checks(report, "high_priorities")
    assert len(high) == 1 and high[0].startswith(TIME_NAME_RULE), high
    assert set(re.findall(r"Coordinate variable '(\w+)'", high[0])) == {"time"}
    assert _failed_checks(report, "medium_priorities") == []
    assert _failed_checks(report, "low_priorities") == []


def test_the_legacy_time_encoding_met_the_time_name_rule(result_nc: Path, tmp_path: Path) -> None:
    """The rule above is about the encoding of time alone: with the old "seconds since
    1970-01-01" time the same file has no CF error (what issue 28 trades for plain readers)."""
    old = _legacy_copy(result_nc, tmp_path / "old.nc")
    assert _failed_checks(_checker_report(old, "cf:1.10", tmp_path), "high_priorities") == []


NO_CF_NAME = {  # quantities of this model that the CF standard name table has no name for
    "activation_time", "agent_beta", "agent_group", "agent_half_angle", "agent_k_omega",
    "agent_k_u", "agent_max_speed", "agent_max_turn_rate", "agent_sensing_radius",
    "coverage_snapshot", "covered_fraction", "final_coverage", "in_domain", "nearest_distance",
    "normalized_error", "obstacle_radius", "pair_distance",
}  # fmt: skip


def test_acdd_checker_finds_only_the_missing_cf_names(result_nc: Path, tmp_path: Path) -> None:
    """compliance-checker ACDD-1.3: every highly recommended global attribute (title, summary,
    keywords, Conventions) and variable attribute (long_name, units, coverage_content_type)
    is there; the only high-priority findings are the standard_name of the variables CF has
    no name for (a made-up name would be a CF error), and date_created is ISO 8601."""
    report = _checker_report(result_nc, "acdd:1.3", tmp_path)
    high = _failed_checks(report, "high_priorities")
    missing = {re.match(r'variable "(\w+)" missing', h).group(1) for h in high}  # type: ignore[union-attr]
    assert all(h.endswith("['standard_name']") for h in high), high
    assert missing == NO_CF_NAME
    medium = " ".join(_failed_checks(report, "medium_priorities"))
    assert "date_created" not in medium and "id not present" not in medium
    assert "history" not in medium and "creator_name" not in medium


def _octave(script: str) -> list[str]:
    octave = shutil.which("octave")
    if octave is None:
        pytest.skip("octave is not installed (Debian: apt-get install octave octave-netcdf)")
    proc = subprocess.run(
        [octave, "--no-gui", "--no-window-system", "--quiet", "--norc", "--eval", script],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.split()


def test_octave_ncread_reads_what_xarray_reads(result_nc: Path) -> None:
    """The MATLAB promise, checked with GNU Octave and its netcdf package (`ncread`,
    `ncreadatt`) against a plain `xarray.open_dataset`: time in seconds with units "s",
    normalized_error, and pos_x (Octave's column-major order: agent x time, transposed)."""
    lines = _octave(
        "pkg load netcdf; "
        f"f = '{result_nc}'; v = ncread(f, 'normalized_error'); t = ncread(f, 'time'); "
        "p = ncread(f, 'pos_x'); printf('%s\\n', ncreadatt(f, 'time', 'units')); "
        "printf('%d %d %d %d\\n', size(v), size(p)); printf('%.17g\\n', [v; t; p(:)]);"
    )
    with xr.open_dataset(result_nc) as ds:
        n, agents = ds.sizes["time"], ds.sizes["agent"]
        assert lines[0] == "s"
        assert [int(x) for x in lines[1:5]] == [n, 1, agents, n]
        numbers = np.array([float(x) for x in lines[5:]])
        np.testing.assert_array_equal(numbers[:n], ds["normalized_error"].values)
        np.testing.assert_array_equal(numbers[n : 2 * n], ds["time"].values)  # plain seconds
        octave_pos = numbers[2 * n :].reshape(n, agents)  # p(:) runs down agent columns first
        np.testing.assert_array_equal(octave_pos, ds["pos_x"].values)


def _ncdump_values(text: str, name: str) -> np.ndarray:
    """The numbers of `name = ... ;` in ncdump's data section."""
    body = text.split("data:", 1)[1]
    m = re.search(rf"^ {name} =(.*?);", body, re.S | re.M)
    assert m, name
    return np.array([float(x) for x in m.group(1).replace("\n", " ").split(",")])


def test_ncdump_reads_what_xarray_reads(result_nc: Path) -> None:
    """netCDF's own `ncdump` (netcdf-bin) at 17 significant digits: time's units "s" and the
    values of time and normalized_error as a plain `xarray.open_dataset`."""
    ncdump = shutil.which("ncdump")
    if ncdump is None:
        pytest.skip("ncdump is not installed (Debian: apt-get install netcdf-bin)")
    text = subprocess.run(
        [ncdump, "-p", "9,17", "-v", "time,normalized_error", str(result_nc)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    assert re.search(r'^\s*time:units = "s" ;$', text, re.M)
    with xr.open_dataset(result_nc) as ds:
        for name in ("time", "normalized_error"):
            np.testing.assert_array_equal(_ncdump_values(text, name), ds[name].values)
