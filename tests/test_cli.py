"""The command line (cli.py): bad input exits 2 with one line and writes nothing; validate,
show and a tiny end-to-end run."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from anisocov.cli import main
from anisocov.config.loading import load_scenario, scenario_from_dict

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ALPHA = math.pi / 6


def _bad(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """Run main; assert exit 2, nothing on stdout, one 'anisocov: error:' line on stderr."""
    rc = main(argv)
    cap = capsys.readouterr()
    assert rc == 2, cap
    assert cap.out == ""
    lines = cap.err.splitlines()
    assert len(lines) == 1, cap.err
    assert lines[0].startswith("anisocov: error: ")
    return lines[0]


def _sets(*items: str) -> list[str]:
    return [a for item in items for a in ("--set", item)]


OBSTACLE = "obstacles.circles=[{x=7.5,y=7.5,radius=1.0}]"

# (id, --set items, fragments the message must contain: the field, the value, what is allowed)
BAD_SETS = [
    (
        "overlapping-agents",
        ["agents.count=2", "agents.poses=[[2,2,0],[3,3,0]]"],
        ["agents.poses[0] and agents.poses[1]", "1.414 m", "more than avoidance.safety_radius"],
    ),
    (
        "agent-inside-obstacle",
        ["agents.count=1", "agents.poses=[[7.5,7.5,0]]", OBSTACLE],
        ["agents.poses[0] = (7.5, 7.5)", "obstacles.clearance = 1.0", "obstacles.circles[0]"],
    ),
    (
        "agent-within-clearance",
        ["agents.count=1", "agents.poses=[[7.5,9.2,0]]", OBSTACLE],
        ["agents.poses[0] = (7.5, 9.2)", "obstacles.clearance = 1.0", "gap 0.700 m"],
    ),
    *[
        (
            f"agent-outside-D-{x}",
            ["agents.count=1", f"agents.poses=[[{x},7,0]]"],
            [f"agents.poses[0] = ({float(x)}, 7.0)", "outside the domain (0, 15.0) x (0, 15.0)"],
        )
        for x in ("-1", "0", "15", "20.5")
    ],
    *[
        (
            f"r-not-below-R-{r}",
            [f"avoidance.safety_radius={r}"],
            [f"avoidance.safety_radius r = {r}", "smaller than sensing.radius R = 6.0"],
        )
        for r in ("6.0", "7.5")
    ],
    *[
        (
            f"alpha-{a}",
            [f"sensing.half_angle={a}"],
            ["sensing.half_angle", f"got {float(a)}", "(0, pi/2)"],
        )
        for a in ("0", "-0.3", repr(math.pi / 2), "2.0")
    ],
    *[
        (
            f"beta-{b}",
            [f"avoidance.beta={b}"],
            [f"avoidance.beta = {float(b)}", "must be in (0, sensing.half_angle = 0.523599)"],
        )
        for b in ("0", repr(ALPHA), "0.6", "-0.1")
    ],
    *[
        (
            f"gain-{key}-{v}",
            [f"{key}={v}"],
            [key, "greater than 0", f"got {v}"],
        )
        for key in ("coverage.k_u", "coverage.k_omega", "avoidance.k_av")
        for v in ("0", "-1.5")
    ],
    *[
        (f"dt-{v}", [f"simulation.dt={v}"], ["simulation.dt", "greater than 0", f"got {v}"])
        for v in ("0", "-0.05")
    ],
    *[
        (f"non-finite-{key}-{v}", [f"{key}={v}"], [f"{key}: must be a finite number, got {v}"])
        for key in ("coverage.k_u", "sensing.radius", "simulation.duration", "seed")
        for v in ("nan", "inf", "-inf")
    ],
    (
        "non-finite-pose",
        ["agents.count=1", "agents.poses=[[2,2,nan]]"],
        ["agents.poses[0][2]: must be a finite number, got nan"],
    ),
    (
        "non-finite-obstacle",
        ["obstacles.circles=[{x=inf,y=1,radius=1}]"],
        ["obstacles.circles[0].x: must be a finite number, got inf"],
    ),
    (
        "unknown-key-in-section",
        ["coverage.k_uu=1.0"],
        ["unknown key 'coverage.k_uu'", "did you mean 'k_u'?", "allowed here: c_star"],
    ),
    (
        "unknown-top-level-section",
        ["sensng.radius=6"],
        ["unknown section 'sensng'", "did you mean 'sensing'?", "allowed here: agents"],
    ),
    (
        "unknown-top-level-key",
        ["sede=1"],
        ["unknown key 'sede'", "did you mean 'seed'?"],
    ),
    (
        "unknown-section-no-guess",
        ["wibble.x=1"],
        ["unknown section 'wibble'", "allowed here: agents, avoidance, coverage"],
    ),
    (
        "string-for-number",
        ["coverage.k_u=fast"],
        ["coverage.k_u", "must be a number", "'fast'"],
    ),
    (
        "quoted-number",
        ['coverage.k_u="1.0"'],
        ["coverage.k_u", "must be a number", "'1.0'"],
    ),
    (
        "bool-for-integer",
        ["agents.count=true"],
        ["agents.count", "must be an integer", "true"],
    ),
    ("bad-literal", ["coverage.law=fast"], ["coverage.law", "'ascent' or 'printed'", "'fast'"]),
    ("set-without-equals", ["coverage.k_u"], ["--set expects key=value", "'coverage.k_u'"]),
    ("set-into-a-value", ["coverage.k_u.x=1"], ["--set coverage.k_u.x=1", "not a section"]),
    (
        "cell-does-not-divide",
        ["domain.cell=0.7"],
        ["domain.width = 15.0", "whole multiple of domain.cell = 0.7"],
    ),
    (
        "pose-count-mismatch",
        ["agents.count=3", "agents.poses=[[2,2,0],[12,12,3.1]]"],
        ["agents.poses has 2 entries but agents.count = 3"],
    ),
    (
        "impossible-random-placement",
        ["agents.count=50"],
        ["agents.count = 50", "agents.start_separation = 6.0", "15.0 x 15.0"],
    ),
    (
        "width-above-bound",
        ["domain.width=1e308", "domain.cell=1e-10"],
        ["domain.width", "less than or equal to 100000", "1e+308"],
    ),
    (
        "overflowing-domain",
        ["domain.width=10", "domain.cell=5e-324"],
        ["domain: values too large or too small"],
    ),
    (
        "margin-wider-than-domain",
        ["agents.start_margin=8"],
        ["agents.start_margin = 8.0", "leaves no room", "less than half"],
    ),
    ("radius-above-bound", ["sensing.radius=1e200"], ["sensing.radius", "1e+200"]),
    (
        "grid-too-large",
        ["domain.cell=1e-300"],
        ["domain.cell = 1e-300", "grid cells", "at most 400,000,000"],
    ),
]


@pytest.mark.parametrize(
    ("sets", "fragments"), [c[1:] for c in BAD_SETS], ids=[c[0] for c in BAD_SETS]
)
def test_bad_overrides_exit_2_name_the_problem_and_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], sets: list[str], fragments: list[str]
) -> None:
    out = tmp_path / "out"
    line = _bad(
        capsys, ["run", "paper", *_sets(*sets), "--out", str(out), "--no-figures", "--quiet"]
    )
    for f in fragments:
        assert f in line, line
    assert not out.exists()


@pytest.mark.parametrize(("sets", "fragments"), [c[1:] for c in BAD_SETS[:6]])
def test_validate_reports_the_same(
    capsys: pytest.CaptureFixture[str], sets: list[str], fragments: list[str]
) -> None:
    line = _bad(capsys, ["validate", "paper", *_sets(*sets)])
    for f in fragments:
        assert f in line


BAD_FILES = [
    ("nan-in-file", "[coverage]\nk_u = nan\n", ["coverage.k_u: must be a finite number, got nan"]),
    ("inf-in-file", "[sensing]\nradius = +inf\n", ["sensing.radius: must be a finite number"]),
    (
        "neg-inf-in-list",
        "[simulation]\ncheckpoints = [50, -inf]\n",
        ["simulation.checkpoints[1]: must be a finite number, got -inf"],
    ),
    (
        "unknown-section-in-file",
        "[sensng]\nradius = 6.0\n",
        ["unknown section 'sensng'", "did you mean 'sensing'?"],
    ),
    (
        "unknown-key-in-file",
        "[coverage]\nk_uu = 1.0\n",
        ["unknown key 'coverage.k_uu'", "did you mean 'k_u'?"],
    ),
    ("wrong-type-in-file", '[coverage]\nk_u = "fast"\n', ["coverage.k_u", "number", "'fast'"]),
    ("invalid-toml", "[coverage\nk_u = 1.0\n", ["not valid TOML", "line 1"]),
    ("invalid-toml-value", "[coverage]\nk_u = 1.0.0\n", ["not valid TOML", "line 2"]),
    ("duplicate-key", "[coverage]\nk_u = 1.0\nk_u = 2.0\n", ["not valid TOML"]),
]


@pytest.mark.parametrize(
    ("text", "fragments"), [c[1:] for c in BAD_FILES], ids=[c[0] for c in BAD_FILES]
)
def test_bad_files_exit_2_name_the_problem_and_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, fragments: list[str]
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    line = _bad(capsys, ["run", str(path), "--out", str(out), "--no-figures", "--quiet"])
    for f in fragments:
        assert f in line, line
    assert not out.exists()
    assert _bad(capsys, ["validate", str(path)]) == line


@pytest.mark.parametrize(
    ("source", "fragment"),
    [
        (
            "no-such-scenario",
            "no built-in scenario of that name (built-in: campus, crowded, frozen, mixed, "
            "obstacles, paper",
        ),
        ("no/such/file.toml", "scenario file 'no/such/file.toml' does not exist"),
    ],
)
def test_missing_scenario_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], source: str, fragment: str
) -> None:
    out = tmp_path / "out"
    assert fragment in _bad(capsys, ["run", source, "--out", str(out), "--quiet"])
    assert not out.exists()
    assert fragment in _bad(capsys, ["validate", source])
    assert fragment in _bad(capsys, ["show", source])


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--seed", "-1"], "--seed must be >= 0, got -1"),
        (["--seed", "abc"], "argument --seed: invalid int value: 'abc'"),
        (["--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], fragment: str
) -> None:
    out = tmp_path / "out"
    assert fragment in _bad(capsys, ["run", "paper", "--out", str(out), *args])
    assert not out.exists()


def test_missing_command_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert "required" in _bad(capsys, [])
    assert "invalid choice: 'nope'" in _bad(capsys, ["nope"])


def test_bad_input_leaves_an_existing_empty_out_empty(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    _bad(capsys, ["run", "paper", "--set", "agents.count=50", "--out", str(out), "--quiet"])
    assert list(out.iterdir()) == []


def test_out_that_is_a_file_or_not_empty_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "file"
    f.write_text("keep", encoding="utf-8")
    line = _bad(capsys, ["run", "paper", "--out", str(f), "--quiet"])
    assert "exists and is not a directory" in line
    assert f.read_text(encoding="utf-8") == "keep"
    d = tmp_path / "full"
    d.mkdir()
    (d / "notes.txt").write_text("mine", encoding="utf-8")
    line = _bad(capsys, ["run", "paper", "--out", str(d), "--quiet"])
    assert "is not empty" in line and "--overwrite" in line
    assert [p.name for p in d.iterdir()] == ["notes.txt"]


# ------------------------------------------------------------------------ validate and show


def test_validate_paper_ok(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", "paper"]) == 0
    cap = capsys.readouterr()
    assert "OK" in cap.out and cap.err == ""


def test_validate_file_ok_and_bad(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = tmp_path / "good.toml"
    good.write_text("[coverage]\nk_u = 1.0\n", encoding="utf-8")
    assert main(["validate", str(good)]) == 0
    assert "OK" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text("[sensing]\nhalf_angle = 2.0\n", encoding="utf-8")
    assert "sensing.half_angle" in _bad(capsys, ["validate", str(bad)])


@pytest.mark.parametrize(
    "sets",
    [
        [],
        ["coverage.k_u=1.0", "coverage.law=printed"],
        ["agents.poses=[[2,2,0],[12,12,3.1]]", "agents.count=2", OBSTACLE, "avoidance.k_av=40"],
    ],
)
def test_show_prints_toml_that_round_trips(
    capsys: pytest.CaptureFixture[str], sets: list[str]
) -> None:
    assert main(["show", "paper", *_sets(*sets)]) == 0
    text = capsys.readouterr().out
    assert scenario_from_dict(tomllib.loads(text)) == load_scenario("paper", sets)


def test_show_list_names_paper(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["show", "--list"]) == 0
    assert "paper" in capsys.readouterr().out.split()


def test_overrides_reach_the_scenario(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["show", "paper", "--set", "coverage.k_u=1.0"]) == 0
    assert tomllib.loads(capsys.readouterr().out)["coverage"]["k_u"] == 1.0
    assert main(["show", "paper", "--set", "coverage.law=printed"]) == 0
    assert tomllib.loads(capsys.readouterr().out)["coverage"]["law"] == "printed"
    argv = ["show", "paper", *_sets("agents.poses=[[2,2,0],[12,12,3.1]]", "agents.count=2")]
    assert main(argv) == 0
    agents = tomllib.loads(capsys.readouterr().out)["agents"]
    assert agents["count"] == 2 and agents["poses"] == [[2.0, 2.0, 0.0], [12.0, 12.0, 3.1]]


# ------------------------------------------------------------------------------- end to end

SUMMARY_KEYS = {
    "scenario",
    "seed",
    "t_final",
    "coverage_fraction",
    "normalized_error",
    "coverage_at",
    "min_pair_distance",
    "min_obstacle_clearance",
    "steps_below_safety_radius",
    "steps_outside_domain",
    "supervisor_activations",
    "wall_time_s",
    "steps",
}


def test_tiny_run_writes_results_and_refuses_to_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    argv = [
        "run",
        "paper",
        *_sets("simulation.duration=2", "domain.cell=0.5"),
        "--out",
        str(out),
        "--no-figures",
        "--quiet",
    ]
    assert main(argv) == 0
    cap = capsys.readouterr()
    assert "covered" in cap.out
    nc, js = out / "result.nc", out / "summary.json"
    assert nc.is_file() and js.is_file()
    summary = json.loads(js.read_text(encoding="utf-8"))
    assert SUMMARY_KEYS <= set(summary)
    assert summary["scenario"] == "paper" and summary["seed"] == 0
    assert summary["t_final"] == pytest.approx(2.0)
    assert summary["steps"] == 40
    assert summary["steps_below_safety_radius"] == 0 and summary["steps_outside_domain"] == 0

    before = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.iterdir()}
    line = _bad(capsys, argv)
    assert "is not empty" in line and "--overwrite" in line
    after = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.iterdir()}
    assert after == before


def test_placement_error_names_a_separation_and_a_count_that_fit(capsys):
    """README's six agents in the paper's 15 m square at 6 m apart jam random sequential
    placement; the message names a smaller separation and a count, and each of them does
    place the team with the same seed (checked by building the set-up)."""
    import re

    from anisocov.world.setup import build_setup

    line = _bad(capsys, ["validate", "paper", *_sets("agents.count=6")])
    assert "agents.count = 6" in line and "agents.start_separation = 6.0" in line
    sep = float(re.search(r"agents\.start_separation = ([0-9.]+) places", line).group(1))
    count = int(re.search(r"agents\.count = (\d+) fits", line).group(1))
    assert 0 < sep < 6.0 and 1 <= count < 6
    fits_sep = load_scenario("paper", ["agents.count=6", f"agents.start_separation={sep}"])
    assert build_setup(fits_sep).initial_poses.shape == (6, 3)
    fits_count = load_scenario("paper", [f"agents.count={count}"])
    assert build_setup(fits_count).initial_poses.shape == (count, 3)
    poses = build_setup(fits_sep).initial_poses[:, :2]
    gaps = np.linalg.norm(poses[:, None] - poses[None], axis=-1)[np.triu_indices(6, 1)]
    assert gaps.min() >= sep
