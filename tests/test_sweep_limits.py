"""Sweeps that must not lie or run away (issue 11): one declared type per table column (two
sweeps' tables read together in pyarrow and DuckDB), a different sweep refused in an existing
directory, runs per sweep and work per run bounded before anything is planned or run."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from anisocov.cli import main
from anisocov.config.sweep_spec import MAX_RUNS
from anisocov.io.sweep_store import RUN_COLUMNS, summary_dtype
from anisocov.study.sweep import SweepError, parse_sweep, run_sweep, sweep

SHORT = ["simulation.duration=3", "domain.cell=0.5", "simulation.checkpoints=[1, 3]"]


def _spec(betas: list[float], seeds: list[int] | None = None) -> dict[str, Any]:
    return {"set": SHORT, "seeds": seeds or [0, 1], "vary": {"avoidance.beta": betas}}


# ------------------------------------------------------------------------------ the schema


@pytest.fixture(scope="module")
def three_sweeps(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """All ok (error all null), some failed, all failed (beta = 0.9 > alpha is invalid)."""
    root = tmp_path_factory.mktemp("schema")
    outs = [root / "ok", root / "mixed", root / "failed"]
    for out, betas in zip(outs, ([0.1, 0.2], [0.1, 0.9], [0.9, 0.95]), strict=True):
        sweep(_spec(betas), out, scheduler="synchronous")
    return outs


def test_every_column_has_its_declared_type(three_sweeps: list[Path]) -> None:
    import pyarrow.parquet as pq

    arrow = {  # pandas' string dtype is Arrow's large_string
        "string": {"string", "large_string"},
        "Int64": {"int64"},
        "float64": {"double"},
        "boolean": {"bool"},
    }
    for out in three_sweeps:
        schema = pq.read_schema(out / "results.parquet")
        for name in schema.names:
            declared = RUN_COLUMNS.get(name) or summary_dtype(name)
            if name == "avoidance.beta":
                declared = "float64"  # a varied key: typed by the plan's values
            assert declared is not None, f"column '{name}' has no declared type (sweep_store)"
            assert str(schema.field(name).type) in arrow[declared], (out.name, name)
    ok = pq.read_schema(three_sweeps[0] / "results.parquet")
    assert str(ok.field("error").type) in arrow["string"]  # all null, still a string column


def test_two_sweeps_tables_read_together_in_pyarrow_and_duckdb(three_sweeps: list[Path]) -> None:
    import duckdb
    import pyarrow as pa
    import pyarrow.dataset as ds
    import pyarrow.parquet as pq

    ok, mixed, failed = (str(p / "results.parquet") for p in three_sweeps)
    both = pa.concat_tables([pq.read_table(ok), pq.read_table(mixed)])  # identical schemas
    assert both.num_rows == 8
    assert both.column("status").to_pylist().count("failed") == 2
    # all three, one dataset (the failed sweep has no per-checkpoint columns: they read as null)
    table = ds.dataset([ok, mixed, failed], format="parquet").to_table()
    assert table.num_rows == 12 and table.column("error").null_count == 6

    con = duckdb.connect()
    rows = con.sql(
        f"SELECT status, count(*) AS n, count(error) AS errors FROM read_parquet(['{ok}', "
        f"'{mixed}']) GROUP BY status ORDER BY status"
    ).fetchall()
    assert rows == [("failed", 2, 2), ("ok", 6, 0)]
    n = con.sql(
        f"SELECT count(*) FROM read_parquet(['{ok}', '{mixed}', '{failed}'], union_by_name = true)"
        " WHERE error IS NULL AND coverage_fraction IS NOT NULL"
    ).fetchall()
    assert n == [(6,)]


def test_an_empty_table_has_the_declared_columns(tmp_path: Path) -> None:
    from anisocov.io.sweep_store import build_tables

    plan = {"keys": ["coverage.k_u"], "configurations": [{"coverage.k_u": 1.0}], "runs": []}
    table, _ = build_tables(plan, {})
    assert list(table.columns[:7]) == ["run_id", "config", "coverage.k_u", *list(RUN_COLUMNS)[2:]]
    assert str(table["error"].dtype) == "string" and str(table["complete"].dtype) == "boolean"
    table.to_parquet(tmp_path / "t.parquet")


# --------------------------------------------------------------------- an existing sweep dir


def test_a_different_sweep_is_refused_in_an_existing_directory(tmp_path: Path) -> None:
    out = tmp_path / "out"
    sweep(_spec([0.1]), out, scheduler="synchronous")
    before = {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    other = {**_spec([0.1]), "set": [*SHORT, "agents.count=3"]}  # every run is another
    with pytest.raises(SweepError, match=r"holds another sweep: 2 of its 2 runs are not in"):
        run_sweep(other, out, scheduler="synchronous")
    assert {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    # a subset of the plan is another sweep too: its table would drop recorded runs
    with pytest.raises(SweepError, match="1 of its 2 runs"):
        run_sweep(_spec([0.1], [0]), out, scheduler="synchronous")
    # --overwrite replaces it: plan, records and table are the new sweep's only
    table = sweep(other, out, scheduler="synchronous", overwrite=True)
    assert table.attrs["sweep"]["executed"] == 2
    plan = json.loads((out / "sweep.json").read_text())
    assert sorted(r["run_id"] for r in plan["runs"]) == sorted(table["run_id"])
    assert sorted(p.stem for p in (out / "runs").glob("*.json")) == sorted(table["run_id"])
    assert sorted(pd.read_parquet(out / "results.parquet")["run_id"]) == sorted(table["run_id"])


def test_an_unreadable_plan_is_refused_unless_overwritten(tmp_path: Path) -> None:
    out = tmp_path / "out"
    sweep(_spec([0.1], [0]), out, scheduler="synchronous")
    (out / "sweep.json").write_text("{ truncated")
    with pytest.raises(SweepError, match=r"sweep\.json cannot be read .*--overwrite"):
        run_sweep(_spec([0.1], [0]), out, scheduler="synchronous")
    table = sweep(_spec([0.1], [0]), out, scheduler="synchronous", overwrite=True)
    assert table.attrs["sweep"]["executed"] == 1 and table.attrs["sweep"]["reused"] == 0


def test_cli_refuses_another_sweep_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a = tmp_path / "a.toml"
    a.write_text(f"set = {json.dumps(SHORT)}\nseeds = [0]\n")
    b = tmp_path / "b.toml"
    b.write_text(f'base = "paper"\nset = {json.dumps([*SHORT, "agents.count=2"])}\nseeds = [0]\n')
    out = tmp_path / "out"
    argv = ["--out", str(out), "--scheduler", "synchronous", "--quiet"]
    assert main(["sweep", str(a), *argv]) == 0
    capsys.readouterr()
    assert main(["sweep", str(b), *argv]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and len(cap.err.splitlines()) == 1
    assert "holds another sweep" in cap.err and "--overwrite" in cap.err
    assert main(["sweep", str(b), *argv, "--overwrite"]) == 0
    assert "1 runs: 1 ok, 0 failed, 0 not run (1 run now, 0 found done" in capsys.readouterr().out


# --------------------------------------------------------------------------- bounded work


def test_a_huge_sweep_is_refused_before_it_is_planned() -> None:
    """In a subprocess limited to 1 GB of memory: each sweep is refused in well under a second
    (materialised, 10**9 seeds alone take tens of GB)."""
    cases = [
        {"seeds": {"start": 0, "stop": 1_000_000_000}},
        {"seeds": {"start": 0, "stop": 10**18, "step": 7}},
        {"seeds": list(range(MAX_RUNS + 1))},
        {"vary": {"coverage.k_u": {"start": 0, "stop": 1, "step": 1e-12}}},
        {"vary": {"coverage.k_u": {"start": 0, "stop": 1, "num": 10**12}}},
        {  # 200 x 200 x 200 configurations x 2 seeds: only the product is too large
            "seeds": [0, 1],
            "vary": {
                "coverage.k_u": {"start": 1, "stop": 201, "step": 1},
                "coverage.k_omega": {"start": 1, "stop": 201, "step": 1},
                "coverage.c_star": {"start": 1, "stop": 201, "step": 1},
            },
        },
    ]
    script = textwrap.dedent(
        """
        import json, resource, sys, time
        resource.setrlimit(resource.RLIMIT_AS, (2**30, 2**30))
        from anisocov.config.sweep_spec import SweepError, parse_sweep
        for case in json.loads(sys.stdin.read()):
            t = time.perf_counter()
            try:
                parse_sweep(case, "s.toml")
            except SweepError as err:
                print(json.dumps([str(err), time.perf_counter() - t]))
            else:
                print(json.dumps(["accepted", 0]))
        """
    )
    res = subprocess.run(
        [sys.executable, "-c", script],
        input=json.dumps(cases),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    results = [json.loads(line) for line in res.stdout.splitlines()]
    assert len(results) == len(cases)
    for (msg, seconds), case in zip(results, cases, strict=True):
        assert msg.startswith("s.toml: ") and "max_runs" in msg, (case, msg)
        assert "set max_runs in the sweep file to allow more" in msg
        assert seconds < 1.0, (msg, seconds)
    assert "1,000,000,000 seeds" in results[0][0]
    assert "16,000,000 runs (8,000,000 configurations x 2 seeds)" in results[-1][0]


def test_max_runs_raises_the_limit_deliberately() -> None:
    with pytest.raises(SweepError, match=r"150 runs .* at most max_runs = 100 are allowed"):
        parse_sweep({"max_runs": 100, "seeds": {"stop": 50}, "vary": {"coverage.k_u": [1, 2, 3]}})
    spec = parse_sweep(
        {"max_runs": 150, "seeds": {"stop": 50}, "vary": {"coverage.k_u": [1, 2, 3]}}
    )
    assert spec.n_runs == 150 and spec.seeds == range(50)
    with pytest.raises(SweepError, match="max_runs"):
        parse_sweep({"max_runs": 0})
    many = parse_sweep({"max_runs": 2 * MAX_RUNS, "seeds": {"stop": MAX_RUNS + 1}})
    assert len(many.seeds) == MAX_RUNS + 1


def test_a_seed_range_stays_a_range_in_the_plan_file(tmp_path: Path) -> None:
    out = tmp_path / "out"
    sweep({"set": SHORT, "seeds": {"start": 2, "stop": 4}}, out, scheduler="synchronous")
    plan = json.loads((out / "sweep.json").read_text())
    assert plan["spec"]["seeds"] == {"start": 2, "stop": 4, "step": 1}
    assert [r["seed"] for r in plan["runs"]] == [2, 3]
    from anisocov.study.sweep import sweep_report

    assert "; [2, 3]. 2 of 2 planned runs recorded" in sweep_report(out)[-1].read_text()


def test_a_configuration_over_the_per_run_limits_fails_at_once(tmp_path: Path) -> None:
    """dt = 1e-300 would run forever: the scenario's [limits] refuse it as a failed row before
    any step; the other configuration runs. `set` raises a per-run limit deliberately."""
    spec = {"set": SHORT, "seeds": [0], "vary": {"simulation.dt": [0.05, 1e-300]}}
    started = time.perf_counter()
    table = sweep(spec, tmp_path / "out", scheduler="synchronous")
    assert time.perf_counter() - started < 30
    assert table["status"].tolist() == ["ok", "failed"]
    assert "limits.max_steps" in table["error"][1]
    raised = {**spec, "set": [*SHORT, "limits.max_steps=100"], "vary": {"simulation.dt": [0.05]}}
    assert sweep(raised, tmp_path / "raised", scheduler="synchronous")["status"].tolist() == ["ok"]
    lowered = {**raised, "set": [*SHORT, "limits.max_steps=10"]}
    assert sweep(lowered, tmp_path / "low", scheduler="synchronous")["status"][0] == "failed"
