"""Scenario loading (scenario.py): files, built-ins, overrides, error messages, and a property
test that no mutated scenario escapes as anything but a one-line ScenarioError."""

from __future__ import annotations

import copy
import math
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from anisocov.config.loading import (
    apply_overrides,
    builtin_names,
    load_scenario,
    parse_override,
    read_scenario_dict,
    scenario_from_dict,
)
from anisocov.config.scenario import RunWork, Scenario, check_run_limits
from anisocov.config.sections import ScenarioError
from anisocov.config.toml import dump_toml
from anisocov.sim.simulation import build_setup
from anisocov.world.gains import k_av

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PAPER = read_scenario_dict("paper")


def _error(data: dict[str, Any]) -> str:
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    msg = str(info.value)
    assert msg and "\n" not in msg
    return msg


def _with(section: str, **values: Any) -> dict[str, Any]:
    data = copy.deepcopy(PAPER)
    data[section].update(values)
    return data


# ------------------------------------------------------------------------ the paper scenario


def test_paper_is_builtin_and_carries_sec_vi_values() -> None:
    assert "paper" in builtin_names()
    scn = load_scenario("paper")
    assert scn.agents.count == 4
    assert (scn.domain.width, scn.domain.height) == (15.0, 15.0)
    assert (scn.sensing.radius, scn.avoidance.safety_radius) == (6.0, 3.0)
    assert scn.sensing.half_angle == pytest.approx(math.pi / 6)
    assert (scn.coverage.c_star, scn.coverage.k_u, scn.coverage.k_omega) == (1.0, 0.535, 0.05)
    assert scn.simulation.duration == 600.0
    # k_av = 1.01 x 3 k_u alpha (C* R)^2 / cos(alpha) = 1.01 x 34.93
    assert k_av(scn) == pytest.approx(1.01 * 3 * 0.535 * (math.pi / 6) * 36 / math.cos(math.pi / 6))


def test_file_and_builtin_name_load_the_same(tmp_path: Path) -> None:
    path = tmp_path / "copy.toml"
    path.write_text(load_scenario("paper").to_toml(), encoding="utf-8")
    assert load_scenario(path) == load_scenario("paper")
    assert load_scenario(str(path)) == load_scenario("paper")


def test_to_toml_round_trips_with_poses_and_obstacles() -> None:
    scn = load_scenario(
        "paper",
        [
            "agents.count=2",
            "agents.poses=[[2,2,0],[12,12,3.1]]",
            "obstacles.circles=[{x=7.5,y=7.5,radius=1.0}]",
            'description="quote \\" and backslash \\\\ and\\nnewline"',
        ],
    )
    back = scenario_from_dict(tomllib.loads(scn.to_toml()))
    assert back == scn


# ------------------------------------------------------------------------------- overrides


def test_parse_override_reads_toml_values_and_falls_back_to_strings() -> None:
    assert parse_override("coverage.k_u=1.0") == (["coverage", "k_u"], 1.0)
    assert parse_override(" agents.count = 6 ") == (["agents", "count"], 6)
    assert parse_override("coverage.law=printed") == (["coverage", "law"], "printed")
    assert parse_override('coverage.law="printed"') == (["coverage", "law"], "printed")
    assert parse_override("supervisor.enabled=false") == (["supervisor", "enabled"], False)
    assert parse_override("description=a=b") == (["description"], "a=b")
    assert parse_override("agents.poses=[[2,2,0]]") == (["agents", "poses"], [[2, 2, 0]])
    nan = parse_override("coverage.k_u=nan")[1]
    assert isinstance(nan, float) and math.isnan(nan)


@pytest.mark.parametrize(
    ("item", "fragment"),
    [
        ("coverage.k_u", "--set expects key=value"),
        ("=1", "empty key"),
        ("coverage..k_u=1", "empty key"),
        ("coverage.=1", "empty key"),
    ],
)
def test_parse_override_rejects_malformed_items(item: str, fragment: str) -> None:
    with pytest.raises(ScenarioError, match="--set") as info:
        parse_override(item)
    assert fragment in str(info.value)
    assert item in str(info.value)


def test_apply_overrides_copies_and_reports_non_sections() -> None:
    data = read_scenario_dict("paper")
    out = apply_overrides(data, ["coverage.k_u=1.0", "newsection.key=3"])
    assert out["coverage"]["k_u"] == 1.0 and out["newsection"] == {"key": 3}
    assert data == PAPER  # the input is not modified
    with pytest.raises(ScenarioError, match=r"'k_u' is not a section"):
        apply_overrides(data, ["coverage.k_u.x=1"])


def test_load_scenario_applies_overrides() -> None:
    assert load_scenario("paper", ["coverage.k_u=1.0"]).coverage.k_u == 1.0
    assert load_scenario("paper", ["coverage.law=printed"]).coverage.law == "printed"
    scn = load_scenario("paper", ["agents.poses=[[2,2,0],[12,12,3.1]]", "agents.count=2"])
    assert scn.agents.count == 2
    assert scn.agents.poses == ((2.0, 2.0, 0.0), (12.0, 12.0, 3.1))
    assert load_scenario("paper", ["seed=7"]).seed == 7


# --------------------------------------------------------------------------- error messages


@pytest.mark.parametrize(
    ("data", "fragments"),
    [
        (_with("coverage", k_uu=1.0), ["unknown key 'coverage.k_uu'", "did you mean 'k_u'?"]),
        (_with("coverage", K_U=1.0), ["did you mean 'k_u'?"]),
        ({**PAPER, "sensng": {"radius": 6.0}}, ["unknown section 'sensng'", "'sensing'"]),
        ({**PAPER, "sede": 3}, ["unknown key 'sede'", "did you mean 'seed'?"]),
        ({**PAPER, "zzz": {}}, ["unknown section 'zzz'", "allowed here: agents, avoidance"]),
        (
            _with("obstacles", circles=[{"x": 1.0, "y": 1.0, "radius": 1.0, "radus": 2.0}]),
            ["unknown key 'obstacles.circles[0].radus'", "did you mean 'radius'?"],
        ),
        (
            _with("coverage", **{"a b\nc": 1}),
            ["unknown key 'coverage.'a b\\nc''", "allowed here: c_star"],
        ),
    ],
)
def test_unknown_keys_name_the_path_and_suggest(data: dict[str, Any], fragments: list[str]) -> None:
    msg = _error(data)
    for f in fragments:
        assert f in msg


@pytest.mark.parametrize(
    ("data", "fragments"),
    [
        (_with("coverage", k_u="fast"), ["coverage.k_u", "must be a number", "'fast'"]),
        (_with("coverage", k_u="1.0"), ["coverage.k_u", "must be a number", "'1.0'"]),
        (_with("coverage", k_u=True), ["coverage.k_u", "must be a number", "true"]),
        (_with("agents", count=True), ["agents.count", "must be an integer", "true"]),
        (_with("agents", count=2.5), ["agents.count", "integer", "2.5"]),
        (_with("supervisor", enabled=1), ["supervisor.enabled", "true or false", "got 1"]),
        (_with("supervisor", enabled="no"), ["supervisor.enabled", "true or false", "'no'"]),
        (_with("coverage", law="fastest"), ["coverage.law", "'ascent' or 'printed'", "fastest"]),
        (_with("agents", poses=[[2, "x", 0]]), ["agents.poses[0][1]", "number", "'x'"]),
        (
            _with("agents", count=1, poses=[[2, 2]]),
            ["agents.poses[0]", "too few items", "got [2, 2]"],
        ),
        (_with("obstacles", circles=[{"x": 1, "y": 1}]), ["obstacles.circles[0].radius"]),
        ({**PAPER, "coverage": 3}, ["coverage", "valid dictionary", "got 3"]),
        ({**PAPER, "name": 3}, ["name", "valid string", "got 3"]),
        (
            _with("agents", count=2, poses=[[1, 1, 0]] * 40),
            ["agents.poses has 40 entries"],
        ),
    ],
)
def test_wrong_types_name_field_value_and_allowed(
    data: dict[str, Any], fragments: list[str]
) -> None:
    msg = _error(data)
    for f in fragments:
        assert f in msg, msg


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize(
    ("section", "key"),
    [("coverage", "k_u"), ("sensing", "half_angle"), ("avoidance", "beta"), ("simulation", "dt")],
)
def test_non_finite_numbers_are_rejected_by_path(section: str, key: str, value: float) -> None:
    msg = _error(_with(section, **{key: value}))
    assert msg == f"{section}.{key}: must be a finite number, got {value}"


def test_non_finite_inside_lists_and_tables() -> None:
    msg = _error(_with("agents", count=1, poses=[[2.0, 2.0, math.nan]]))
    assert msg.startswith("agents.poses[0][2]: must be a finite number")
    msg = _error(_with("obstacles", circles=[{"x": math.inf, "y": 1.0, "radius": 1.0}]))
    assert msg.startswith("obstacles.circles[0].x: must be a finite number")


def test_model_validator_messages_are_not_prefixed_twice() -> None:
    msg = _error(_with("domain", cell=0.7))
    assert msg.startswith("domain.width = 15.0 must be a whole multiple of domain.cell = 0.7")
    msg = _error(_with("simulation", dt=700.0))
    assert msg.startswith("simulation.dt = 700.0 must not exceed duration 600.0")


def test_many_errors_stay_on_one_short_line() -> None:
    data = copy.deepcopy(PAPER)
    for key in data["coverage"]:
        data["coverage"][key] = [1, 2]
    for key in data["domain"]:
        data["domain"][key] = {"a": 1}
    msg = _error(data)
    assert "more problems" in msg and len(msg) < 1000


def test_overflowing_values_become_scenario_errors() -> None:
    msg = _error(_with("domain", width=1e308, cell=1e-10))
    assert msg.startswith("domain.width:") and "1e+308" in msg  # above the 1e5 m bound
    msg = _error(_with("domain", width=10.0, cell=5e-324))  # width/cell = inf
    assert msg.startswith("domain: values too large or too small")


def test_missing_sources_name_the_source(tmp_path: Path) -> None:
    with pytest.raises(
        ScenarioError,
        match=r"no built-in scenario.*built-in: campus, crowded, frozen, mixed, obstacles, paper, "
        r"paper-timeline, warehouse\)",
    ):
        read_scenario_dict("no-such-scenario")
    with pytest.raises(ScenarioError, match=r"does not exist"):
        read_scenario_dict(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[coverage\nk_u = 1\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"bad.toml: not valid TOML: .*line 1"):
        read_scenario_dict(bad)


def test_nan_and_inf_in_a_toml_file(tmp_path: Path) -> None:
    path = tmp_path / "nan.toml"
    path.write_text("[sensing]\nradius = inf\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"^sensing.radius: must be a finite number, got inf$"):
        load_scenario(path)
    path.write_text("[coverage]\nk_omega = -nan\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"^coverage.k_omega: must be a finite number"):
        load_scenario(path)


# ---------------------------------------------------------------- property: mutated scenarios

_SPECIAL = [0, 0.0, -0.0, -1, 1, 2, 0.5, -2.5, 1e308, -1e308, 5e-324, 1e-12, 1e12, math.pi / 2]
_NEAR_KEYS = ["k_uu", "sensng", "radius", "Cell", "count", "", "poses", "x", "half angle"]

scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-50.0, max_value=50.0),
    st.sampled_from(_SPECIAL),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.integers(min_value=-3, max_value=20),
    st.booleans(),
    st.text(max_size=6),
    st.sampled_from(["ascent", "printed", "own", "jump", "simulate", "1.0", "nan"]),
    st.none(),
)
numbers = st.one_of(
    st.sampled_from(_SPECIAL),
    st.floats(min_value=-1e3, max_value=1e3),
    st.floats(min_value=1e-3, max_value=1e200),
    st.integers(min_value=-3, max_value=10),
)
json_values = st.recursive(
    scalars,
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(st.text(max_size=5) | st.sampled_from(_NEAR_KEYS), inner, max_size=3)
    ),
    max_leaves=8,
)


def _slots(node: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key / index path in a nested dict-and-list value."""
    out: list[tuple[Any, ...]] = []
    items = node.items() if isinstance(node, dict) else enumerate(node)
    for k, v in items:
        out.append((*path, k))
        if isinstance(v, dict | list):
            out.extend(_slots(v, (*path, k)))
    return out


def _parent(data: Any, path: tuple[Any, ...]) -> Any:
    for k in path[:-1]:
        data = data[k]
    return data


@st.composite
def mutated_paper(draw: st.DrawFn) -> dict[str, Any]:
    """The paper scenario with 1-4 random replacements, scalings, deletions or extra keys."""
    data = copy.deepcopy(PAPER)
    for _ in range(draw(st.integers(1, 4))):
        slots = _slots(data)
        op = draw(st.sampled_from(["replace", "replace", "scale", "delete", "add"]))
        if not slots:
            op = "add"
        if op == "add":
            holders = [()] + [s for s in slots if isinstance(_parent(data, s)[s[-1]], dict)]
            where = draw(st.sampled_from(holders))
            node = _parent(data, (*where, None)) if where else data
            key = draw(st.sampled_from(_NEAR_KEYS) | st.text(max_size=5))
            node[key] = draw(json_values)
            continue
        path = draw(st.sampled_from(slots))
        parent = _parent(data, path)
        if op == "delete":
            del parent[path[-1]]
        elif op == "scale" and isinstance(parent[path[-1]], int | float):
            parent[path[-1]] *= draw(st.sampled_from([0, -1, 0.5, 2, 3, 1e-3, 1e3, 1e200]))
        elif isinstance(parent[path[-1]], int | float) and draw(st.booleans()):
            parent[path[-1]] = draw(numbers)
        else:
            parent[path[-1]] = draw(json_values)
    return data


def _cheap_to_set_up(scn: Scenario) -> bool:
    """Scenario validation puts no bound on grid size or on placement effort, so a mutated
    scenario may legitimately take minutes in build_setup; keep the property fast."""
    cells = (scn.domain.width / scn.domain.cell) * (scn.domain.height / scn.domain.cell)
    return cells <= 1e6 and scn.agents.count <= 6 and scn.obstacles.random_count <= 8


def test_huge_sensing_radius_is_rejected_at_validation() -> None:
    with pytest.raises(ScenarioError, match=r"sensing\.radius"):
        scenario_from_dict(_with("sensing", radius=1e200))


@pytest.mark.parametrize(
    "change",
    [
        {"agents": {"start_margin": 8.0}},
        {"obstacles": {"random_count": 1, "random_radius": 7.0}},
    ],
)
def test_margins_wider_than_the_domain_are_scenario_errors(change: dict[str, Any]) -> None:
    data = copy.deepcopy(PAPER)
    for section, values in change.items():
        data[section].update(values)
    with pytest.raises(ScenarioError, match="leaves no room"):
        build_setup(scenario_from_dict(data))


def test_domain_accepted_by_validation_is_accepted_by_the_grid() -> None:
    data = _with("domain", width=1.0000005, height=1.0, cell=1.0)
    data["agents"].update(count=1, start_margin=0.1)
    data["avoidance"].update(safety_radius=0.5)
    data["sensing"].update(radius=1.0)
    data["supervisor"].update(wall_margin=0.1)
    scn = scenario_from_dict(data)
    assert build_setup(scn).grid.nx == 1


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_paper())
def test_mutated_scenarios_validate_or_raise_one_line_scenario_error(
    data: dict[str, Any],
) -> None:
    try:
        scn = scenario_from_dict(data)
    except ScenarioError as err:
        msg = str(err)
        assert msg.strip() and "\n" not in msg and "\r" not in msg
        return
    assert isinstance(scn, Scenario)
    if _cheap_to_set_up(scn):
        try:
            build_setup(scn)
        except ScenarioError as err:
            assert str(err).strip() and "\n" not in str(err)


toml_scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(_SPECIAL),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.booleans(),
    st.text(max_size=6),
)
toml_values = toml_scalars | st.lists(toml_scalars | st.lists(toml_scalars, max_size=3), max_size=3)


@st.composite
def mutated_paper_two_levels(draw: st.DrawFn) -> dict[str, Any]:
    """Mutations that dump_toml can write: leaves of the paper's sections and top level."""
    data = copy.deepcopy(PAPER)
    for _ in range(draw(st.integers(1, 3))):
        section = draw(
            st.sampled_from([None, *(k for k, v in data.items() if isinstance(v, dict))])
        )
        node = data if section is None else data[section]
        leaves = [k for k, v in node.items() if not isinstance(v, dict)]
        key = draw(st.sampled_from(leaves + _NEAR_KEYS[:4]))
        if draw(st.booleans()) and key in node:
            del node[key]
        else:
            node[key] = draw(toml_values)
    return data


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_paper_two_levels())
def test_mutated_scenario_files_load_or_raise_one_line_scenario_error(
    tmp_path_factory: pytest.TempPathFactory, data: dict[str, Any]
) -> None:
    path = tmp_path_factory.mktemp("scn") / "mutated.toml"
    path.write_text(dump_toml(data), encoding="utf-8")
    try:
        scn = load_scenario(path)
    except ScenarioError as err:
        assert str(err).strip() and "\n" not in str(err)
        return
    assert scn == scenario_from_dict(tomllib.loads(scn.to_toml()))


# ------------------------------------------------------------------------- bounded work


@pytest.mark.parametrize(
    ("overrides", "fragments"),
    [
        (["simulation.dt=1e-300"], ["simulation.dt = 1e-300", "6e+302 time steps", "max_steps"]),
        (["simulation.duration=1e300"], ["simulation.duration = 1e+300", "limits.max_steps"]),
        (
            ["simulation.duration=1e300", "simulation.dt=1e-300"],
            ["inf time steps", "allowed: 1 to limits.max_steps = 10,000,000"],
        ),
        (
            ["agents.count=1000", "simulation.duration=6000"],
            ["simulation.record_every = 1", "1000 agents", "limits.max_records = 50,000,000"],
        ),
        (
            ["domain.width=1000", "domain.height=1000"],
            ["15 snapshots of 100,000,000 grid cells", "limits.max_snapshot_cells"],
        ),
    ],
    ids=["tiny-dt", "huge-duration", "both", "records", "snapshots"],
)
def test_unbounded_work_is_refused_naming_key_value_and_limit(
    overrides: list[str], fragments: list[str]
) -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper", overrides)
    msg = str(info.value)
    assert "\n" not in msg
    for fragment in fragments:
        assert fragment in msg, msg


def test_limits_can_be_raised_deliberately() -> None:
    big = ["agents.count=1000", "simulation.duration=6000"]
    assert load_scenario("paper", [*big, "limits.max_records=200000000"]).agents.count == 1000
    assert load_scenario("paper", [*big, "simulation.record_every=10"]).agents.count == 1000
    raised = ["simulation.record_every=1000", "limits.max_steps=20000000"]
    long = load_scenario("paper", ["simulation.duration=1e6", *raised])
    assert check_run_limits(long).steps == 20_000_000
    grid = ["domain.width=1000", "domain.height=1000"]
    assert load_scenario("paper", [*grid, "simulation.snapshot_times=[0, 600]"]).domain.width
    with pytest.raises(
        ScenarioError, match=r"limits.max_steps: .*less than or equal to 1000000000000"
    ):
        load_scenario("paper", ["limits.max_steps=1e13"])


def test_check_run_limits_counts_the_work_of_a_run() -> None:
    paper = load_scenario("paper")
    assert check_run_limits(paper) == RunWork(12_000, 12_001 * 4, 15 * 22_500, 22_500)
    short = load_scenario("paper", ["simulation.duration=20", "simulation.record_every=10"])
    # snapshots after the final time are never taken; 201 frames of an --animate run count too
    assert check_run_limits(short) == RunWork(400, 41 * 4, 5 * 22_500, 22_500)
    assert check_run_limits(short, 0.1).snapshot_cells == (5 + 201) * 22_500
    wide = load_scenario("paper", ["domain.width=300", "domain.height=300"])
    with pytest.raises(ScenarioError, match=r"15 snapshots \+ 201 animation frames of 9,000,000"):
        check_run_limits(wide, wide.simulation.duration / 200)


def test_validate_refuses_unbounded_work_with_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    line = _cli_error(capsys, ["validate", "paper", "--set", "simulation.dt=1e-300"])
    assert "limits.max_steps" in line


# ------------------------------------------------------------------- scenario-file input


def _cli_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """main(argv) exits 2 with one 'anisocov: error:' line and nothing on stdout."""
    from anisocov.cli import main

    rc = main(argv)
    cap = capsys.readouterr()
    assert rc == 2, cap
    assert cap.out == ""
    lines = cap.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("anisocov: error: "), cap.err
    return lines[0]


@pytest.mark.parametrize("command", ["run", "validate", "show"])
def test_non_utf8_scenario_file_is_one_line_exit_2(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes('name = "caf\u00e9"\n\n[agents]\ncount = 2 # \u00e9\n'.encode("latin-1"))
    extra = ["--out", str(tmp_path / "out"), "--quiet"] if command == "run" else []
    line = _cli_error(capsys, [command, str(path), *extra])
    assert "latin1.toml: not UTF-8 text (byte 0xe9 on line 1)" in line
    assert not (tmp_path / "out").exists()


def test_unreadable_and_directory_sources_are_scenario_errors(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"is a directory, not a scenario file"):
        read_scenario_dict(tmp_path)
    with pytest.raises(ScenarioError, match=r"is a directory"):
        read_scenario_dict(".")


def test_a_file_without_name_is_named_after_its_stem(tmp_path: Path) -> None:
    path = tmp_path / "my-study.toml"
    path.write_text("[agents]\ncount = 2\n", encoding="utf-8")
    assert load_scenario(path).name == "my-study"
    assert 'name = "my-study"' in load_scenario(path).to_toml()
    path.write_text('name = "kept"\n', encoding="utf-8")
    assert load_scenario(path).name == "kept"
    assert load_scenario("crowded").name == "crowded"


@pytest.mark.parametrize(
    ("duration", "dt"), [(600, 0.05), (0.3, 0.1), (1.0, 0.1), (60.05, 0.05), (7, 7), (1e5, 0.01)]
)
def test_duration_a_whole_number_of_steps_passes(duration: float, dt: float) -> None:
    scn = load_scenario("paper", [f"simulation.duration={duration!r}", f"simulation.dt={dt!r}"])
    assert check_run_limits(scn).steps == round(duration / dt)


def test_duration_not_a_multiple_of_dt_is_refused() -> None:
    msg = _error(_with("simulation", duration=60.03, dt=0.05))
    assert msg == (
        "simulation.duration = 60.03 is not a whole number of steps of simulation.dt = 0.05 "
        "(1200.6 steps); use a multiple of dt, e.g. 60 or 60.05"
    )


@pytest.mark.parametrize(
    ("circle", "inside"),
    [
        ({"x": -5.0, "y": 7.0, "radius": 1.0}, False),  # left of D
        ({"x": 30.0, "y": 30.0, "radius": 2.0}, False),  # beyond a corner
        ({"x": 16.0, "y": 16.0, "radius": 2**0.5}, False),  # touching the corner only
        ({"x": 7.0, "y": -1.0, "radius": 1.0}, False),  # touching the wall only
        ({"x": -0.5, "y": 7.0, "radius": 1.0}, True),  # partly inside
        ({"x": 15.5, "y": 15.5, "radius": 1.0}, True),  # over the corner
        ({"x": 7.5, "y": 7.5, "radius": 1.0}, True),
    ],
)
def test_obstacle_entirely_outside_the_domain_is_refused(
    circle: dict[str, float], inside: bool
) -> None:
    data = _with("obstacles", circles=[circle])
    if inside:
        assert scenario_from_dict(data).obstacles.circles[0].x == circle["x"]
    else:
        msg = _error(data)
        assert msg.startswith("obstacles.circles[0] = (x ") and "entirely outside" in msg, msg
