"""Parameter sweeps (sweep, sweep_spec, sweep_store, sweep_report): a 2 x 2 x 2 sweep on a
real local Dask cluster, failures recorded as rows, resuming without running anything twice,
determinism, strict sweep files, the CLI and the report."""

from __future__ import annotations

import importlib
import json
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

import anisocov
from anisocov.cli import main
from anisocov.study.sweep import SweepError, SweepSpec, parse_sweep, run_sweep, sweep, sweep_report

sweep_mod = importlib.import_module("anisocov.study.sweep")
sweep_runs = importlib.import_module("anisocov.study.sweep_runs")
sweep_dask = importlib.import_module("anisocov.study.sweep_dask")
REAL_EXECUTE = sweep_runs.execute

SHORT = ["simulation.duration=3", "domain.cell=0.5", "simulation.checkpoints=[1, 3]"]
GRID = {
    "name": "grid",
    "base": "paper",
    "set": SHORT,
    "seeds": [0, 1],
    "vary": {"coverage.k_u": [0.535, 1.0], "coverage.memory": ["own", "shared"]},
}
NO_WALL = ["wall_time_s"]  # the only column that depends on the machine's load


def _write_toml(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def _records(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((out / "runs").glob("*.json"))}


@pytest.fixture(scope="module")
def cluster_sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, pd.DataFrame]:
    """The 2 (k_u) x 2 (memory) x 2 (seeds) sweep on a local dask.distributed cluster."""
    root = tmp_path_factory.mktemp("grid")
    sweep_file = _write_toml(
        root / "grid.toml",
        'name = "grid"\nbase = "paper"\n'
        'set = ["simulation.duration=3", "domain.cell=0.5", "simulation.checkpoints=[1, 3]"]\n'
        "seeds = { start = 0, stop = 2 }\n"
        '[vary]\n"coverage.k_u" = [0.535, 1.0]\n"coverage.memory" = ["own", "shared"]\n',
    )
    out = root / "out"
    table = sweep(sweep_file, out, workers=2)
    return out, table


@pytest.fixture(scope="module")
def client() -> Any:
    """A second, shared local cluster for the tests that pass a Client."""
    from dask.distributed import Client, LocalCluster

    cluster = LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


# ------------------------------------------------------------------------------ on a cluster


def test_grid_sweep_on_local_cluster(cluster_sweep: tuple[Path, pd.DataFrame]) -> None:
    out, table = cluster_sweep
    assert len(table) == 8
    assert table.attrs["sweep"]["executed"] == 8
    assert (table["status"] == "ok").all(), table["error"].tolist()
    assert table["error"].isna().all()
    # configuration order (grid, last key fastest), then seeds
    assert table["coverage.k_u"].tolist() == [0.535] * 4 + [1.0] * 4
    assert table["coverage.memory"].tolist() == ["own", "own", "shared", "shared"] * 2
    assert table["seed"].tolist() == [0, 1] * 4
    assert table["config"].tolist() == [0, 0, 1, 1, 2, 2, 3, 3]
    assert table["coverage_memory"].tolist() == table["coverage.memory"].tolist()
    assert table["run_id"].is_unique
    for col in (
        "coverage_fraction",
        "time_to_0.9",
        "time_to_0.99",
        "coverage_at_3",
        "min_pair_distance",
        "steps_below_safety_radius",
        "supervisor_activations",
        "safety_radius",
        "wall_time_s",
    ):
        assert col in table, col
    assert (table["t_final"] == 3.0).all()
    # the files hold the same table; the curves every run
    on_disk = pd.read_parquet(out / "results.parquet")
    pd.testing.assert_frame_equal(on_disk, table, check_dtype=False)
    csv = pd.read_csv(out / "results.csv")
    assert csv["run_id"].tolist() == table["run_id"].tolist()
    curves = pd.read_parquet(out / "curves.parquet")
    assert set(curves["run_id"]) == set(table["run_id"])
    one = curves[curves["run_id"] == table["run_id"][0]]
    assert one["time"].tolist() == [0.0, 1.0, 2.0, 3.0]
    assert len(_records(out)) == 8
    plan = json.loads((out / "sweep.json").read_text())
    assert plan["keys"] == ["coverage.k_u", "coverage.memory"]
    assert [r["run_id"] for r in plan["runs"]] == table["run_id"].tolist()


def test_same_seeds_give_the_same_table(
    cluster_sweep: tuple[Path, pd.DataFrame], tmp_path: Path
) -> None:
    """The same sweep in this process (no Dask) gives the cluster's table, wall time aside."""
    _, table = cluster_sweep
    again = sweep(GRID, tmp_path / "again", scheduler="synchronous")
    pd.testing.assert_frame_equal(again.drop(columns=NO_WALL), table.drop(columns=NO_WALL))


def test_resumed_sweep_on_the_cluster_runs_nothing_again(
    cluster_sweep: tuple[Path, pd.DataFrame], client: Any
) -> None:
    out, table = cluster_sweep
    before = _records(out)
    (out / "results.parquet").unlink()
    (out / "results.csv").unlink()
    again = sweep(GRID, out, scheduler=client)
    assert again.attrs["sweep"] == {**again.attrs["sweep"], "executed": 0, "reused": 8}
    assert _records(out) == before  # no record rewritten
    pd.testing.assert_frame_equal(again, table)
    assert (out / "results.parquet").is_file() and (out / "results.csv").is_file()


def test_a_long_plan_streams_to_the_cluster(
    tmp_path: Path, client: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With at most 3 runs in flight, 8 runs are submitted as others finish; none is lost."""
    from distributed import Client

    submitted: list[int] = []
    real_submit = Client.submit

    def counting_submit(self: Any, *args: Any, **kwargs: Any) -> Any:
        submitted.append(len([f for f in self.futures.values() if f.status == "pending"]))
        return real_submit(self, *args, **kwargs)

    monkeypatch.setattr(sweep_dask, "IN_FLIGHT", 3)
    monkeypatch.setattr(Client, "submit", counting_submit)
    table = sweep(GRID, tmp_path / "out", scheduler=client)
    assert len(table) == 8 and (table["status"] == "ok").all()
    assert table.attrs["sweep"]["not_run"] == 0
    assert len(submitted) == 8 and max(submitted) <= 2  # never more than 3 pending


def test_invalid_configuration_is_recorded_and_the_rest_finish(tmp_path: Path, client: Any) -> None:
    spec = {
        "set": SHORT,
        "seeds": [0, 1],
        "vary": {"avoidance.beta": [0.1, 0.9]},  # 0.9 > alpha = pi/6: invalid
    }
    table = sweep(spec, tmp_path / "out", scheduler=client.scheduler.address)  # an address
    assert table["status"].tolist() == ["ok", "ok", "failed", "failed"]
    bad = table[table["status"] == "failed"]
    assert bad["error"].str.startswith("ScenarioError: avoidance.beta = 0.9").all()
    assert bad["coverage_fraction"].isna().all()
    ok = table[table["status"] == "ok"]
    assert ok["coverage_fraction"].notna().all()
    # a failed run counts as done; --retry-failed runs exactly those again
    again = sweep(spec, tmp_path / "out", scheduler=client)
    assert again.attrs["sweep"]["executed"] == 0
    retried = sweep(spec, tmp_path / "out", scheduler=client, retry_failed=True)
    assert retried.attrs["sweep"]["executed"] == 2
    assert retried.attrs["sweep"]["failed"] == 2


def test_interrupted_cluster_sweep_keeps_its_records(tmp_path: Path, client: Any) -> None:
    """Ctrl-C (here: from the progress callback) cancels the rest; the table holds the runs
    done, and resuming does only the others."""
    out = tmp_path / "out"

    def interrupt(p: Any) -> None:
        if p.done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep(GRID, out, scheduler=client, progress=interrupt)
    done = set(pd.read_parquet(out / "results.parquet")["run_id"])
    assert len(done) == 2 and set(_records(out)) == {f"{r}.json" for r in done}
    table = sweep(GRID, out, scheduler=client)
    assert table.attrs["sweep"]["executed"] == 6 and table.attrs["sweep"]["reused"] == 2
    assert (table["status"] == "ok").all()


def test_cli_sweep_on_an_existing_cluster(
    tmp_path: Path, client: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    f = _write_toml(tmp_path / "s.toml", f"set = {json.dumps(SHORT)}\nseeds = [0, 1, 2]\n")
    argv = ["sweep", str(f), "--out", str(tmp_path / "o"), "--quiet"]
    assert main([*argv, "--scheduler", client.scheduler.address]) == 0
    out = capsys.readouterr().out
    assert out.startswith("3 runs: 3 ok, 0 failed, 0 not run (3 run now, 0 found done in ")
    assert f"cluster at {client.scheduler.address}, 2 workers" in out
    assert main(argv) == 0  # resumed: nothing to run, no cluster started
    assert "(0 run now, 3 found done in " in capsys.readouterr().out


# ------------------------------------------------------------------------ in this process


class _Counter:
    """Wraps sweep.execute, counting executions per run id; optionally interrupts."""

    def __init__(self, interrupt_after: int | None = None) -> None:
        self.calls: list[str] = []
        self.interrupt_after = interrupt_after

    def __call__(self, task: Any) -> dict[str, Any]:
        if self.interrupt_after is not None and len(self.calls) == self.interrupt_after:
            raise KeyboardInterrupt
        self.calls.append(task.run_id)
        return REAL_EXECUTE(task)


def test_interrupted_sweep_resumes_without_running_anything_twice(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    first = _Counter(interrupt_after=3)
    monkeypatch.setattr(sweep_runs, "execute", first)
    with pytest.raises(KeyboardInterrupt):
        sweep(GRID, out, scheduler="synchronous")
    assert len(first.calls) == 3
    partial = pd.read_parquet(out / "results.parquet")  # written on the way out
    assert partial["run_id"].tolist() == first.calls

    second = _Counter()
    monkeypatch.setattr(sweep_runs, "execute", second)
    table = sweep(GRID, out, scheduler="synchronous")
    assert len(second.calls) == 5
    assert not set(first.calls) & set(second.calls)
    assert sorted(first.calls + second.calls) == sorted(table["run_id"])
    assert (table["status"] == "ok").all()

    third = _Counter()
    monkeypatch.setattr(sweep_runs, "execute", third)
    (out / "results.parquet").unlink()
    assert sweep(GRID, out, scheduler="synchronous")["run_id"].tolist() == table["run_id"].tolist()
    assert third.calls == []


def test_extending_a_sweep_runs_only_the_new_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = {"set": SHORT, "seeds": [0], "vary": {"coverage.k_u": [0.535]}}
    sweep(spec, tmp_path / "out", scheduler="synchronous")
    counter = _Counter()
    monkeypatch.setattr(sweep_runs, "execute", counter)
    bigger = {**spec, "seeds": [0, 1], "vary": {"coverage.k_u": [0.535, 1.0]}}
    table = sweep(bigger, tmp_path / "out", scheduler="synchronous")
    assert len(table) == 4 and len(counter.calls) == 3


def test_exception_inside_a_run_is_recorded(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from anisocov.sim.simulation import Simulation

    real_run = Simulation.run

    def flaky(self: Simulation, *args: Any, **kwargs: Any) -> Any:
        if self.setup.seed == 1:
            raise RuntimeError("boom\nsecond line")
        return real_run(self, *args, **kwargs)

    monkeypatch.setattr(Simulation, "run", flaky)
    table = sweep({"set": SHORT, "seeds": [0, 1, 2]}, tmp_path / "out", scheduler="synchronous")
    assert table["status"].tolist() == ["ok", "failed", "ok"]
    assert table["error"][1] == "RuntimeError: boom second line"


def test_keep_results_saves_result_files(tmp_path: Path) -> None:
    table = sweep(
        {"set": SHORT, "seeds": [4]}, tmp_path / "out", scheduler="synchronous", keep_results=True
    )
    run_dir = tmp_path / "out" / "results" / table["run_id"][0]
    ds = anisocov.load_result(run_dir)
    assert float(ds["time"][-1]) == 3.0
    assert int(ds.attrs["seed"]) == 4


def test_progress_callback_counts(tmp_path: Path) -> None:
    seen: list[tuple[int, int, int]] = []
    spec = {"set": SHORT, "seeds": [0, 1], "vary": {"avoidance.beta": [0.1, 0.9]}}
    sweep(
        spec,
        tmp_path / "out",
        scheduler="synchronous",
        progress=lambda p: seen.append((p.done, p.failed, p.remaining)),
    )
    assert seen == [(1, 0, 3), (2, 0, 2), (3, 1, 1), (4, 2, 0)]


# ------------------------------------------------------------------------------ sweep files


def test_ranges_seeds_and_modes() -> None:
    spec = parse_sweep(
        {
            "seeds": {"start": 3, "stop": 9, "step": 2},
            "vary": {
                "avoidance.beta": {"start": 0.1, "stop": 0.4, "num": 4},
                "coverage.k_u": {"start": 0.1, "stop": 0.4, "step": 0.1},
                "agents.count": {"start": 2, "stop": 5, "step": 1},
            },
        }
    )
    assert spec.seeds == range(3, 9, 2)  # a range stays a range: never materialised
    assert spec.vary["avoidance.beta"] == (0.1, 0.2, 0.3, 0.4)
    assert spec.vary["coverage.k_u"] == (0.1, 0.2, 0.3)  # stop excluded, as range()
    assert spec.vary["agents.count"] == (2, 3, 4)
    assert len(spec.configurations()) == 4 * 3 * 3
    assert spec.configurations()[1] == {
        "avoidance.beta": 0.1,
        "coverage.k_u": 0.1,
        "agents.count": 3,
    }
    zipped = parse_sweep({"mode": "zip", "vary": {"coverage.k_u": [1, 2], "agents.count": [3, 4]}})
    assert zipped.configurations() == [
        {"coverage.k_u": 1, "agents.count": 3},
        {"coverage.k_u": 2, "agents.count": 4},
    ]
    assert parse_sweep({}).configurations() == [{}] and parse_sweep({}).seeds == (0,)


BAD_SPECS = [
    ({"vay": {}}, ["unknown key 'vay'", "did you mean 'vary'"]),
    ({"seed": [1]}, ["unknown key 'seed'", "did you mean 'seeds'"]),
    (
        {"vary": {"coverage.k_uu": [1]}},
        ["unknown scenario key 'coverage.k_uu'", "did you mean 'k_u'"],
    ),
    ({"vary": {"coverag.k_u": [1]}}, ["unknown scenario key 'coverag'", "'coverage'"]),
    ({"vary": {"coverage": [1]}}, ["'coverage' is a section", "k_u"]),
    ({"vary": {"coverage.k_u.x": [1]}}, ["'coverage.k_u' is a value, not a section"]),
    ({"vary": {"seed": [1, 2]}}, ["the `seeds` key"]),
    ({"vary": {"coverage.k_u": []}}, ["empty list"]),
    ({"vary": {"coverage.k_u": 1.0}}, ["must be a list of values or a range"]),
    ({"vary": {"coverage.k_u": [1.0, 1.0]}}, ["listed twice"]),
    (
        {"vary": {"coverage.k_u": {"start": 0, "stop": 1, "nmu": 3}}},
        ["unknown key 'nmu'", "did you mean 'num'"],
    ),
    ({"vary": {"coverage.k_u": {"start": 1, "stop": 0, "step": 0.5}}}, ["is empty"]),
    ({"vary": {"coverage.k_u": {"start": 0, "stop": 1, "num": 0}}}, ["num: must be an integer"]),
    ({"vary": {"coverage.k_u": {"start": 0, "stop": 1, "step": 0}}}, ["must not be 0"]),
    (
        {"mode": "zip", "vary": {"coverage.k_u": [1, 2], "agents.count": [3]}},
        ["equal length", "coverage.k_u: 2", "agents.count: 1"],
    ),
    ({"mode": "product"}, ["mode", "'grid'", "'zip'"]),
    ({"seeds": []}, ["seeds", "non-empty"]),
    ({"seeds": [0, -1]}, ["integer >= 0", "-1"]),
    ({"seeds": [1, 1]}, ["seed 1 is listed twice"]),
    ({"seeds": [True]}, ["integer >= 0"]),
    ({"seeds": {"start": 0, "stp": 5}}, ["unknown key 'stp'", "did you mean 'stop'"]),
    ({"seeds": {"start": 5, "stop": 5}}, ["range is empty"]),
    ({"set": ["coverage.k_u"]}, ["expected key=value"]),
    ({"set": ["coverage.kk=1"]}, ["unknown scenario key 'coverage.kk'"]),
    ({"set": "coverage.k_u=1"}, ["must be a list"]),
    ({"set": ["coverage.k_u=1"], "vary": {"coverage.k_u": [1, 2]}}, ["both fixed", "varied"]),
    ({"curve_step": 0}, ["curve_step", "greater than 0"]),
    ({"name": 3}, ["name", "string"]),
]


@pytest.mark.parametrize(("data", "fragments"), BAD_SPECS, ids=[str(d) for d, _ in BAD_SPECS])
def test_bad_sweep_files_are_refused(data: dict[str, Any], fragments: list[str]) -> None:
    with pytest.raises(SweepError) as err:
        parse_sweep(data, "s.toml")
    msg = str(err.value)
    assert msg.startswith("s.toml: ") and "\n" not in msg
    for frag in fragments:
        assert frag in msg, msg


def test_base_is_relative_to_the_sweep_file(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "mine.toml").write_text("[agents]\ncount = 2\n")
    f = _write_toml(tmp_path / "sub" / "s.toml", 'base = "mine.toml"\nseeds = [0]\n')
    spec, root = sweep_mod.load_sweep(f)
    plan = sweep_mod.make_plan(spec, root)
    assert plan.scenarios[0]["agents"]["count"] == 2
    assert isinstance(spec, SweepSpec)
    with pytest.raises(SweepError, match=r"scenario file 'nope\.toml' does not exist"):
        sweep_mod.make_plan(parse_sweep({"base": "nope.toml"}), tmp_path)


def test_run_id_depends_on_scenario_and_seed() -> None:
    plan = sweep_mod.make_plan(parse_sweep(GRID))
    again = sweep_mod.make_plan(parse_sweep(GRID))
    assert plan.runs == again.runs
    other = sweep_mod.make_plan(parse_sweep({**GRID, "set": [*SHORT, "agents.count=3"]}))
    assert not {r for r, _, _ in plan.runs} & {r for r, _, _ in other.runs}


def test_output_directory_must_be_new_or_a_sweep(tmp_path: Path) -> None:
    (tmp_path / "other.txt").write_text("x")
    with pytest.raises(SweepError, match="holds no sweep"):
        run_sweep({"set": SHORT}, tmp_path, scheduler="synchronous")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.txt"]


# ------------------------------------------------------------------------------ CLI, report


def test_cli_bad_sweep_file_exits_2_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = _write_toml(tmp_path / "bad.toml", '[vary]\n"coverage.k_uu" = [1.0]\n')
    out = tmp_path / "out"
    for argv in (
        ["sweep", str(f), "--out", str(out)],
        ["sweep", str(tmp_path / "missing.toml"), "--out", str(out)],
        ["sweep", str(f), "--out", str(out), "--workers", "0"],
        ["sweep-report", str(tmp_path / "nothing-here")],
        ["sweep-report", str(tmp_path)],
    ):
        assert main(argv) == 2
        cap = capsys.readouterr()
        assert cap.out == ""
        lines = cap.err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("anisocov: error: "), cap.err
    assert not out.exists()


def test_cli_sweep_and_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """End to end, in this process: runs that reach 90 % and 99 %, one invalid configuration;
    then the report's figures and table."""
    f = _write_toml(
        tmp_path / "s.toml",
        'name = "cli"\nset = ["domain.cell=0.5", "simulation.duration=120"]\nseeds = [0, 1]\n'
        '[vary]\n"coverage.memory" = ["own", "shared"]\n"sensing.half_angle" = [0.5, 2.0]\n',
    )
    out = tmp_path / "out"
    rc = main(["sweep", str(f), "--out", str(out), "--scheduler", "synchronous", "--quiet"])
    cap = capsys.readouterr()
    assert rc == 1, cap.err  # some runs failed (half_angle = 2.0 is invalid)
    assert "8 runs: 4 ok, 4 failed, 0 not run (8 run now, 0 found done" in cap.out
    table = pd.read_parquet(out / "results.parquet")
    ok = table[table["status"] == "ok"]
    assert len(ok) == 4 and ok["time_to_0.9"].notna().all()

    assert main(["sweep-report", str(out)]) == 0
    written = [Path(line.removeprefix("wrote ")) for line in capsys.readouterr().out.splitlines()]
    names = sorted(p.name for p in written)
    assert names == [
        "covered_fraction_bands.png",
        "min_distance.png",
        "report.md",
        "time_to_90_99.png",
    ]
    assert all(p.stat().st_size > 1000 for p in written)
    md = (out / "report" / "report.md").read_text()
    assert "| memory=own, half_angle=0.5 | 2 | 0 | " in md
    assert "| memory=own, half_angle=2.0 | 2 | 2 |" in md
    assert "## Failed runs" in md and "sensing.half_angle" in md


def test_report_from_records_alone(
    cluster_sweep: tuple[Path, pd.DataFrame], tmp_path: Path
) -> None:
    """sweep-report rebuilds the table from runs/ when the table files are gone."""
    import shutil

    src, _ = cluster_sweep
    out = tmp_path / "copy"
    shutil.copytree(src, out, ignore=shutil.ignore_patterns("*.parquet", "*.csv", "report"))
    paths = sweep_report(out)
    assert [p.name for p in paths][-1] == "report.md"
    assert "| k_u=0.535, memory=own | 2 | 0 |" in (out / "report" / "report.md").read_text()


def test_api_is_exported() -> None:
    assert anisocov.sweep is sweep
    assert anisocov.sweep_report is sweep_report
