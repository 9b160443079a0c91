"""A CLI that answers at once (issue 15): the quick commands import no heavy library
(`anisocov --help`, `validate` and `show`; their wall time is measured by
benchmarks/cli_latency.py, not here), and `anisocov run` reports the time of each phase."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

HEAVY = ("xarray", "pandas", "scipy", "numba", "matplotlib", "dask", "netCDF4", "bokeh", "shapely")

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
        f"import sys, anisocov; before = [m for m in {HEAVY!r} if m in sys.modules];"
        "import anisocov.study.compare, anisocov.study.sweep_report;"
        "print(before, callable(anisocov.compare), type(anisocov.compare).__name__,"
        " type(anisocov.sweep_report).__name__, anisocov.Simulation.__name__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["[]", "True", "function", "function", "Simulation"]


def test_run_reports_each_phase_in_summary_and_with_verbose(tmp_path, capsys) -> None:
    from anisocov.cli import main

    out = tmp_path / "run"
    args = ["run", "paper", "--set", "simulation.duration=5", "--out", str(out)]
    assert main([*args, "--verbose"]) == 0  # -q and -v exclude each other
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    phases = summary["phase_times_s"]
    assert list(phases) == ["setup", "simulation", "writing", "figures"]
    assert all(math.isfinite(v) and v >= 0 for v in phases.values())
    assert "phases: setup" in printed and "figures" in printed
    # the simulation phase is the run itself: at least the loop's own wall time
    assert phases["simulation"] >= summary["wall_time_s"] - 1e-3
    out2 = tmp_path / "nofig"
    assert main(["run", "paper", "--set", "simulation.duration=5", "--out", str(out2),
                 "--quiet", "--no-figures"]) == 0  # fmt: skip
    assert list(json.loads((out2 / "summary.json").read_text())["phase_times_s"]) == [
        "setup", "simulation", "writing"
    ]  # fmt: skip


def test_summary_numbers_are_rounded_to_what_they_mean(tmp_path) -> None:
    """summary.json writes times as the multiples of dt they are (90.85, not
    90.85000000000001) and keeps the in-memory summary exact (issue 15)."""
    from anisocov.cli import main
    from anisocov.io.atomic import tidy_numbers

    assert 1817 * 0.05 == 90.85000000000001  # the float noise this is about
    assert tidy_numbers({"t": [1817 * 0.05, None, 3], "f": 2 / 3, "s": "x", "b": True}) == {
        "t": [90.85, None, 3], "f": 0.666666666667, "s": "x", "b": True
    }  # fmt: skip
    out = tmp_path / "run"
    args = ["run", "paper", "--set", "simulation.duration=60", "--out", str(out), "--quiet"]
    assert main([*args, "--no-figures"]) == 0
    s = json.loads((out / "summary.json").read_text())
    times = [t for t in s["time_to_fraction"].values() if t is not None]
    times += s["supervisor_activations"] + [s["t_final"]]
    assert times  # some instants to check
    for t in times:  # each a multiple of dt = 0.05 s, written with at most two decimals
        assert round(t, 2) == t and abs(t / 0.05 - round(t / 0.05)) < 1e-9


def _console(code: str, *args: str, tmp: Path) -> subprocess.CompletedProcess[str]:
    script = (
        "import atexit, sys\n"
        f"atexit.register(lambda: open({str(tmp / 'atexit.txt')!r}, 'w').write('ran'))\n"
        f"{code}\n"
        "from anisocov.cli import console\n"
        f"sys.argv = ['anisocov', *{list(args)!r}]\n"
        "console()\n"
    )
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)


def test_the_console_script_keeps_exit_status_output_and_exit_handlers(tmp_path) -> None:
    ok = _console("", "validate", "paper", tmp=tmp_path)
    assert ok.returncode == 0
    assert ok.stdout.startswith("paper: OK")  # flushed before the quick exit
    assert (tmp_path / "atexit.txt").read_text() == "ran"
    (tmp_path / "atexit.txt").unlink()
    bad = _console("", "validate", "no-such-scenario", tmp=tmp_path)
    assert bad.returncode == 2
    assert "no-such-scenario" in bad.stderr
    assert (tmp_path / "atexit.txt").read_text() == "ran"


def test_the_console_script_exits_the_ordinary_way_while_a_thread_runs(tmp_path) -> None:
    # a non-daemon thread that finishes only after main() returned: an os._exit would cut it
    thread = (
        "import threading, time\n"
        f"def late(): time.sleep(0.5); open({str(tmp_path / 'thread.txt')!r}, 'w').write('done')\n"
        "threading.Thread(target=late).start()"
    )
    res = _console(thread, "validate", "paper", tmp=tmp_path)
    assert res.returncode == 0
    assert (tmp_path / "thread.txt").read_text() == "done"
