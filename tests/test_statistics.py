"""One statistic of times to a covered fraction everywhere (issue 26, item 6): a run that never
reached f is later than every time, so compare.md, sweep-report's markdown, the view page's
data and the Parquet tables (read back with pandas and DuckDB) give the same median and
quartiles, and the median is "never" when more than half of the runs never got there.

The expected numbers are worked out by hand from the order statistics (numpy's default linear
interpolation: position q (n - 1) in the sorted times, never sorting last)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from anisocov.io.statistics import (
    NEVER,
    TimeSummary,
    stored_times,
    time_cell,
    time_quantile,
    time_summary,
)

INF = math.inf
# T(0.99) per run (None: never reached; "failed": the run failed, no summary)
RUNS: dict[str, list[Any]] = {
    "alpha": [10.0, 20.0, 30.0, None, "failed"],  # 1 of 4 never
    "beta": [40.0, None, None],  # 2 of 3 never: the median is never
    "gamma": [12.0, 14.0, 16.0, 18.0, 20.0],  # every run got there
}
# by hand: alpha sorted 10 20 30 inf, positions 0.75, 1.5, 2.25 -> 17.5, 25, inf (30 and inf)
# beta sorted 40 inf inf: position 0.5 lies between 40 and inf -> inf; 1 and 1.5 -> inf
# gamma: positions 1, 2, 3 -> 14, 16, 18
EXPECTED = {
    "alpha": (17.5, 25.0, INF, 4, 1, "25.0 (17.5–never), 1 never"),
    "beta": (INF, INF, INF, 3, 2, "never (2 of 3)"),
    "gamma": (14.0, 16.0, 18.0, 5, 0, "16.0 (14.0–18.0)"),
}


def test_time_quantile_counts_never_later_than_every_time():
    assert time_quantile([1.0, 2.0, 3.0, INF], 0.5) == 2.5
    assert time_quantile([1.0, 2.0, 3.0, INF], 0.75) == INF
    assert time_quantile([3.0, INF, INF], 0.0) == 3.0  # the least is a time
    assert time_quantile([INF, INF], 0.5) == INF  # not inf - inf = NaN
    assert time_quantile([5.0, math.nan, 1.0], 0.5) == 3.0  # NaN: no value, left out
    assert math.isnan(time_quantile([], 0.5))
    v = np.random.default_rng(3).exponential(size=41)
    for q in (0.0, 0.1, 0.25, 0.5, 0.9, 1.0):
        assert time_quantile(v, q) == pytest.approx(float(np.quantile(v, q)), rel=1e-12)
    with pytest.raises(ValueError, match=r"must lie in \[0, 1\]"):
        time_quantile([1.0], 1.5)


def test_the_median_is_never_exactly_when_more_than_half_never_got_there():
    rng = np.random.default_rng(7)
    for n in range(1, 12):
        for k in range(n + 1):
            v = np.concatenate([rng.uniform(1, 100, n - k), np.full(k, INF)])
            rng.shuffle(v)
            # odd n: the middle one is never iff k > n/2; even n: (a + b)/2 with b never iff
            # k >= n/2: the upper middle is never (it is in the later half)
            never = k > (n - 1) // 2 if n % 2 == 0 else k > n // 2
            assert math.isinf(time_summary(v).median) == never, (n, k)


def test_the_text_of_never_is_one():
    assert time_cell(TimeSummary(25.0, 17.5, INF, 4, 1)) == "25.0 (17.5–never), 1 never"
    assert time_cell(TimeSummary(INF, INF, INF, 3, 2)) == "never (2 of 3)"
    assert time_cell(TimeSummary(math.nan, math.nan, math.nan, 0, 0)) == "–"


def _write_sweep(out: Path) -> None:
    """A compare-shaped sweep directory (varied key policy.name) with the runs of RUNS."""
    configs = [{"policy.name": p} for p in RUNS]
    runs, recs = [], []
    for c, times in enumerate(RUNS.values()):
        for seed, t in enumerate(times):
            rid = f"c{c}-s{seed}"
            runs.append({"run_id": rid, "config": c, "seed": seed})
            if t == "failed":
                recs.append({"run_id": rid, "status": "failed", "error": "ValueError: boom"})
                continue
            end = 60.0
            summary = {
                "complete": True,
                "t_final": end,
                "coverage_fraction": 0.995 if t is not None else 0.95,
                "time_to_fraction": {"0.5": 1.0, "0.9": 5.0, "0.99": t},
                "min_pair_distance": 1.0,
                "wall_time_s": 1.0,
            }
            reach = t if t is not None else end
            curve = {"time": [0.0, reach, end], "covered_fraction": [0.0, 0.9, 0.95]}
            recs.append({"run_id": rid, "status": "ok", "summary": summary, "curve": curve})
    plan = {
        "keys": ["policy.name"],
        "configurations": configs,
        "runs": runs,
        "base": "paper",
        "spec": {
            "name": "never",
            "base": "paper",
            "set": [],
            "seeds": [0, 1, 2, 3, 4],
            "mode": "grid",
        },
    }
    from anisocov.io.sweep_store import PLAN_FILE, RUNS_DIR, build_tables, write_tables

    (out / RUNS_DIR).mkdir(parents=True)
    (out / PLAN_FILE).write_text(json.dumps(plan), encoding="utf-8")
    for r in recs:
        (out / RUNS_DIR / f"{r['run_id']}.json").write_text(json.dumps(r), encoding="utf-8")
    table, curves = build_tables(plan, {r["run_id"]: r for r in recs})
    write_tables(out, table, curves)


def _cells(md: str, label: str) -> list[str]:
    row = next(line for line in md.splitlines() if line.startswith(f"| {label} |"))
    return [c.strip() for c in row.strip("|").split("|")]


def _column(md: str, title: str) -> int:
    """The index of the column whose header starts with `title` (in the first table that has
    one), so that a column added before it does not move what the test reads."""
    for line in md.splitlines():
        if line.startswith("|") and title in line:
            heads = [c.strip() for c in line.strip("|").split("|")]
            return next(i for i, h in enumerate(heads) if h.startswith(title))
    raise AssertionError(f"no column {title!r}")


def test_markdown_html_and_parquet_agree_on_never(tmp_path: Path) -> None:
    import pandas as pd

    from anisocov.study.compare_markdown import markdown
    from anisocov.study.compare_table import Limits, policy_table
    from anisocov.study.sweep_report import make_report
    from anisocov.study.sweep_view import sweep_view_data
    from anisocov.view.sweep_page import sweep_document, write_sweep_page

    out = tmp_path / "sweep"
    _write_sweep(out)

    # the stored form: +inf for never, a missing value for the failed run
    res = pd.read_parquet(out / "results.parquet")
    t = res.set_index("run_id")["time_to_0.99"]
    assert t["c0-s3"] == INF and t["c1-s1"] == INF and math.isnan(t["c0-s4"])
    assert np.isinf(pd.read_csv(out / "results.csv")["time_to_0.99"]).sum() == 3

    # sweep-report's markdown
    make_report(out)
    report = (out / "report" / "report.md").read_text(encoding="utf-8")
    # compare.md, from compare's per-policy table, and compare.parquet read back
    lim = Limits(1.0, 1.0, "option", "option")
    table = policy_table(res, list(RUNS), lim)
    meta = {"scenario": "paper", "policies": list(RUNS), "seeds": [0, 1, 2, 3, 4],
            "overrides": [], "account": "test", "bound": False,
            "limits": {"max_speed": 1.0, "speed_source": "option", "max_turn_rate": 1.0,
                       "turn_source": "option"}}  # fmt: skip
    compare_md = markdown(table, meta, res)
    table.to_parquet(tmp_path / "compare.parquet", index=False)
    back = pd.read_parquet(tmp_path / "compare.parquet").set_index("policy")
    # the page's data, and the page itself
    data = sweep_view_data(out, with_bound=False)
    sweep_document(data)  # draws (the text columns are strings)
    html = write_sweep_page(data, tmp_path / "page.html").read_text(encoding="utf-8")

    try:
        import duckdb
    except ImportError:  # pragma: no cover - duckdb is in the test extras
        duckdb = None
    for pol, (q25, med, q75, n, never, text) in EXPECTED.items():
        ok = res[(res["policy.name"] == pol) & (res["status"] == "ok")]["time_to_0.99"]
        assert time_summary(ok) == TimeSummary(med, q25, q75, n, never)
        assert _cells(report, f"name={pol}")[5] == text  # time to 99 %
        assert _cells(compare_md, pol)[_column(compare_md, "T(99 %)")] == text
        assert (back.loc[pol, "time_to_0.99_median"], back.loc[pol, "time_to_0.99_q25"],
                back.loc[pol, "time_to_0.99_q75"], back.loc[pol, "never_0.99"]) == (
                    med, q25, q75, never)  # fmt: skip
        i = data.table["label"].index(pol)
        assert (data.table["t99"][i], data.table["t99_q25"][i], data.table["t99_q75"][i]) == (
            med,
            q25,
            q75,
        )
        assert data.table["t99_text"][i] == text
        assert json.dumps(text)[1:-1] in html  # the page's table cell (its JSON data)
        assert ok.median() == med  # pandas' own median on the stored column
        if duckdb is not None:
            con = duckdb.connect()
            got = con.execute(
                'SELECT median("time_to_0.99"), quantile_cont("time_to_0.99", 0.25), '
                'quantile_cont("time_to_0.99", 0.75) FROM read_parquet(?) '
                "WHERE \"policy.name\" = ? AND status = 'ok'",
                [str(out / "results.parquet"), pol],
            ).fetchone()
            assert got == (med, q25, q75)
            # the failed run's missing value is a null, which DuckDB leaves out too
            got_all = con.execute(
                'SELECT median("time_to_0.99") FROM read_parquet(?) WHERE "policy.name" = ?',
                [str(out / "results.parquet"), pol],
            ).fetchone()
            assert got_all == (med,)


def test_stored_times_reads_an_old_table_and_keeps_the_unknown_of_a_stopped_run():
    import pandas as pd

    old = pd.DataFrame(
        {"status": ["ok", "ok", "failed"], "time_to_0.99": [3.0, math.nan, math.nan]}
    )
    assert stored_times(old)["time_to_0.99"].tolist()[:2] == [3.0, NEVER]
    assert math.isnan(stored_times(old)["time_to_0.99"].iloc[2])
    stopped = pd.DataFrame(
        {
            "status": ["ok", "ok"],
            "stop_reason": ["covered", "duration"],
            "stop_at_covered": [0.99, 0.99],
            "time_to_0.99": [30.0, math.nan],
            "time_to_0.996": [math.nan, math.nan],
        }
    )
    s = stored_times(stopped)
    # stopped on reaching 99 %: whether it would have reached 99.6 % is not known
    assert math.isnan(s["time_to_0.996"].iloc[0])
    assert s["time_to_0.99"].iloc[1] == NEVER and s["time_to_0.996"].iloc[1] == NEVER
