"""`anisocov compare` and `anisocov.study.compare.compare` (issue 12, item 4; docs/compare.md)."""

from __future__ import annotations

import importlib
import json
import math
import statistics
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from anisocov.cli import main
from anisocov.config.loading import load_scenario
from anisocov.model.sensing import Footprint, sensing_gradient
from anisocov.policies.base import Observation, Policy
from anisocov.sim.result import load_result
from anisocov.study.compare import CompareError, check_policies, common_limits, compare
from anisocov.study.compare_table import add_efficiency, quantile
from anisocov.view.compare_plots import lowest_bound, plot_eta, plot_trajectory
from anisocov.world.limits import (
    coverage_speed_bound,
    coverage_turn_bound,
    default_turn_limit,
    sector_gradient_integrals,
)

cmp = importlib.import_module("anisocov.study.compare")
SRC = Path(__file__).resolve().parents[1] / "src" / "anisocov"
TINY = ["--set", "simulation.duration=50"]  # 4 agents, 1000 steps a run; coverage_at_50 exists


# ------------------------------------------------------------------------- the limits


def _polar_midpoint(big_r: float, alpha: float, n_rho: int = 1000, n_phi: int = 400):
    """int_SF |dS/ds| dp and int_SF |dS/dtheta| dp by the midpoint rule in polar coordinates,
    with the library's sensing_gradient (Eq. (3) differentiated in Cartesian form) - an
    implementation independent of compare's polar closed form. The grid is graded towards the
    arc and the straight edges (rho = R (1 - (1 - u)^3), likewise in phi), where the gradient
    has thin layers; measured error on the paper's sector: 1e-5 and 2e-4."""
    u = (np.arange(n_rho) + 0.5) / n_rho
    rho, d_rho = big_r * (1 - (1 - u) ** 3), 3 * big_r * (1 - u) ** 2 / n_rho
    v = -1 + (np.arange(n_phi) + 0.5) * 2 / n_phi
    phi = alpha * np.sign(v) * (1 - (1 - abs(v)) ** 3)
    d_phi = 3 * alpha * (1 - abs(v)) ** 2 * 2 / n_phi
    rr, pp = np.meshgrid(rho, phi, indexing="ij")
    theta = 0.3  # any heading
    pts = np.stack([rr * np.cos(theta + pp), rr * np.sin(theta + pp)], axis=-1).reshape(-1, 2)
    g = sensing_gradient(pts, np.array([0.0, 0.0, theta]), Footprint(big_r, alpha))
    along = g[:, 0] * math.cos(theta) + g[:, 1] * math.sin(theta)
    w = (rr * np.outer(d_rho, d_phi)).ravel()
    return float(np.sum(np.abs(along) * w)), float(np.sum(np.abs(g[:, 2]) * w))


@pytest.mark.parametrize(("big_r", "alpha"), [(6.0, math.pi / 6), (3.0, 0.4)])
def test_sector_gradient_integrals_match_an_independent_quadrature(big_r, alpha):
    i_s, i_t = sector_gradient_integrals(big_r, alpha)
    ref_s, ref_t = _polar_midpoint(big_r, alpha)
    assert i_s == pytest.approx(ref_s, rel=1e-4)
    assert i_t == pytest.approx(ref_t, rel=1e-4)


def test_paper_limits_are_the_errata_numbers():
    scn = load_scenario("paper")
    # docs/errata.md sec. 8: int |dS/ds| = 1.995, sharp |u_cov| <= 3 k_u C*^2 1.995 = 3.20
    assert coverage_speed_bound(scn) == pytest.approx(3 * 0.535 * 1.995, abs=2e-3)
    i_s, _ = sector_gradient_integrals(6.0, math.pi / 6)
    assert coverage_speed_bound(scn) >= 3 * 0.535 * i_s  # rounded up, never below the bound
    assert coverage_speed_bound(scn) <= 3 * 0.535 * i_s * (1 + 1e-5)
    # turn: k_omega 3 C*^2 int |dS/dtheta| = 0.05 * 3 * 9.09 = 1.36 < omega_max = 2
    _, ref_t = _polar_midpoint(6.0, math.pi / 6)
    assert coverage_turn_bound(scn) == pytest.approx(0.05 * 3 * ref_t, rel=1e-4)
    assert default_turn_limit(scn) == 2.0
    fast = load_scenario("paper", ["coverage.k_omega=0.5"])
    assert default_turn_limit(fast) == pytest.approx(0.5 * 3 * ref_t, rel=1e-4)


def test_limits_come_from_the_option_then_the_scenario_then_the_bound():
    scn = load_scenario("paper", ["policy.max_speed=1.5"])
    lim = common_limits(scn)
    assert (lim.max_speed, lim.speed_source) == (1.5, "scenario")
    assert (lim.max_turn_rate, lim.turn_source) == (2.0, "bound")
    lim = common_limits(scn, max_speed=0.7, max_turn_rate=0.25)
    assert (lim.max_speed, lim.speed_source, lim.max_turn_rate) == (0.7, "option", 0.25)
    with pytest.raises(CompareError, match="--max-speed must be a finite number > 0"):
        common_limits(scn, max_speed=-1.0)


def test_quantile_counts_never_as_infinity():
    assert quantile([1.0, 2.0, 3.0, math.inf], 0.5) == 2.5  # (2 + 3) / 2
    assert quantile([1.0, 2.0, 3.0, math.inf], 0.75) == math.inf  # between 3 and never
    assert quantile([1.0, 2.0, 3.0, math.inf], 0.25) == 1.75  # 1 + 0.75 (2 - 1)
    assert quantile([5.0, math.nan, 1.0], 0.5) == 3.0  # NaN (no value) is left out
    assert math.isnan(quantile([], 0.5))
    v = np.random.default_rng(1).normal(size=37)
    for q in (0.1, 0.25, 0.5, 0.9):
        assert quantile(v, q) == pytest.approx(float(np.quantile(v, q)), rel=1e-12)


# -------------------------------------------------------------------- input checking


def test_policy_names_are_checked_with_did_you_mean():
    assert check_policies("paper, printed") == ["paper", "printed"]
    with pytest.raises(CompareError, match="did you mean 'paper'"):
        check_policies(["papr"])
    with pytest.raises(CompareError, match="listed twice"):
        check_policies("paper,paper")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--policies", "paper,lawnmowr"], "did you mean 'lawnmower'"),
        (["--policies", "paper,"], "comma-separated list"),
        (["--set", "policy.paper.speed=1"], "unknown option 'speed'"),
        (["--set", "policy.name=printed"], "policy.name"),
        (["--max-speed", "-2"], "--max-speed must be a finite number > 0"),
        (["--seeds", "0"], "--seeds must be >= 1"),
        (["--seeds", "a,b"], "--seeds"),
        (["--set", "coverage.k_uu=1"], "did you mean 'k_u'"),
        (["--max-speed", "2", "--set", "policy.max_speed=1"], "given twice"),
    ],
)
def test_refused_input_exits_2_and_writes_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "cmp"
    rc = main(["compare", "paper", "--out", str(out), "--scheduler", "synchronous", *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_a_dotted_policy_option_is_a_sweep_key_with_did_you_mean():
    from anisocov.config.sweep_spec import check_scenario_key

    check_scenario_key("policy.name", "vary")
    with pytest.raises(ValueError, match="policy 'paper' has no option 'x'"):
        check_scenario_key("policy.paper.x", "vary")
    with pytest.raises(ValueError, match="did you mean 'lawnmower'"):
        check_scenario_key("policy.lawnmowr.x", "vary")


def test_no_import_circle_between_sweep_and_its_readers():
    """The sweep's readers (report, store, spec, compare figures) never import the sweep
    itself (tests/test_architecture.py checks every circle; this names the one that was)."""
    from test_architecture import import_graph

    graph = import_graph()
    for name in ("study.sweep_report", "io.sweep_store", "config.sweep_spec", "view.compare_plots"):
        assert "anisocov.study.sweep" not in graph[f"anisocov.{name}"], name
    from anisocov.study.sweep import describe_configuration, load_sweep_dir  # still importable

    assert describe_configuration(["coverage.k_u"], {"coverage.k_u": 1}) == "k_u=1"
    assert callable(load_sweep_dir)


# ------------------------------------------------------------------------ end to end


class StubBound:
    """T_lb(f) = 10 f seconds (stands in for anisocov.study.bound in these tests)."""

    def t_lb(self, f: float) -> float:
        return 10.0 * f

    def efficiency(self, f: float, t_f: float) -> float:
        return 10.0 * f / t_f


def stub_bound_for(setup: Any) -> StubBound:
    assert setup.grid.in_domain.any()
    return StubBound()


@pytest.fixture(scope="module")
def compared(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    mp = pytest.MonkeyPatch()
    mp.setattr(cmp, "_default_bound_for", lambda: stub_bound_for)
    out = tmp_path_factory.mktemp("compare") / "cmp"
    argv = ["compare", "paper", "--policies", "paper,printed", "--seeds", "2", *TINY]
    argv += ["--out", str(out), "--scheduler", "synchronous", "--quiet"]
    try:
        rc = main(argv)
    finally:
        mp.undo()
    return {"rc": rc, "out": out, "argv": argv}


def _records(out: Path) -> dict[str, list[dict[str, Any]]]:
    """policy -> the summaries of its runs, read from the run records and the plan."""
    plan = json.loads((out / "sweep.json").read_text())
    by_policy: dict[str, list[dict[str, Any]]] = {}
    for run in plan["runs"]:
        rec = json.loads((out / "runs" / f"{run['run_id']}.json").read_text())
        assert rec["status"] == "ok", rec["error"]
        pol = plan["configurations"][run["config"]]["policy.name"]
        by_policy.setdefault(pol, []).append(rec["summary"])
    return by_policy


def _t(summary: dict[str, Any], f: str) -> float:
    v = summary["time_to_fraction"][f]
    return math.inf if v is None else float(v)


def test_compare_writes_the_table_and_figures(compared):
    assert compared["rc"] == 0
    out = compared["out"]
    for name in [
        "compare.md",
        "compare.parquet",
        "compare_runs.parquet",
        "compare.json",
        "compare_covered_fraction.png",
        "compare_eta.png",
        "compare_trajectories.png",
    ]:
        assert (out / name).stat().st_size > 0, name
    table = pd.read_parquet(out / "compare.parquet")
    assert table["policy"].tolist() == ["paper", "printed"]
    for col in [
        "time_to_0.5_median",
        "time_to_0.9_q25",
        "time_to_0.99_q75",
        "coverage_at_50_median",
        "coverage_at_600_median",
        "eta_0.9_median",
        "min_pair_distance_min",
        "steps_guard_braked_median",
        "path_length_per_agent_median",
        "speed_mean_median",
        "speed_max",
        "turn_rate_max",
        "max_speed_limit",
        "max_turn_rate_limit",
        "never_0.9",
    ]:
        assert col in table, col
    md = (out / "compare.md").read_text()
    assert "| paper |" in md and "| printed |" in md
    assert "![compare_trajectories](compare_trajectories.png)" in md


def test_medians_equal_those_of_the_run_summaries(compared):
    out = compared["out"]
    table = pd.read_parquet(out / "compare.parquet").set_index("policy")
    for pol, sums in _records(out).items():
        row = table.loc[pol]
        assert len(sums) == 2 and row["ok"] == 2
        assert all(s["policy"] == pol for s in sums)  # the loop ran that policy
        for f in ("0.5", "0.9", "0.99"):
            assert row[f"time_to_{f}_median"] == statistics.median(_t(s, f) for s in sums)
            assert row[f"never_{f}"] == sum(math.isinf(_t(s, f)) for s in sums)
        assert row["coverage_at_50_median"] == pytest.approx(
            statistics.median(s["coverage_at"]["50"] for s in sums), rel=1e-12
        )
        assert row["min_pair_distance_min"] == min(s["min_pair_distance"] for s in sums)
        assert row["steps_guard_braked_median"] == statistics.median(
            s["steps_guard_braked"] for s in sums
        )
        # eta = T_lb / T with the stub's T_lb(0.9) = 9 s, 0 for a run that never got there
        eta = [0.0 if math.isinf(_t(s, "0.9")) else 9.0 / _t(s, "0.9") for s in sums]
        assert row["eta_0.9_median"] == pytest.approx(statistics.median(eta), rel=1e-12)
        assert row["path_length_per_agent_median"] == pytest.approx(
            statistics.median(s["path_length_per_agent"] for s in sums), rel=1e-12
        )
        assert row["speed_max"] == max(s["speed_max"] for s in sums)
        assert row["steps_guard_limited_median"] == statistics.median(
            s["steps_guard_limited"] for s in sums
        )


def test_every_policy_ran_under_the_same_stated_limits(compared):
    out = compared["out"]
    meta = json.loads((out / "compare.json").read_text())
    limit = meta["limits"]["max_speed"]
    assert limit == coverage_speed_bound(load_scenario("paper"))
    assert meta["limits"]["max_turn_rate"] == 2.0
    plan = json.loads((out / "sweep.json").read_text())
    assert f"policy.max_speed={limit!r}" in plan["spec"]["set"]
    for sums in _records(out).values():
        for s in sums:
            assert s["max_speed"] == limit
            # what an agent drove never exceeds the limit (the loop saturates |u|)
            assert s["speed_max"] <= limit * (1 + 1e-9)
            assert s["turn_rate_max"] <= 2.0 * (1 + 1e-9)
            assert s["jump_length_per_agent"] == 0.0  # waypoints are reached by transit


def test_a_resumed_compare_reruns_nothing(compared, monkeypatch, capsys):
    from anisocov.sim.simulation import Simulation

    calls = []
    sweep_runs = importlib.import_module("anisocov.study.sweep_runs")
    monkeypatch.setattr(sweep_runs, "execute", lambda task: calls.append(task))
    monkeypatch.setattr(Simulation, "run", lambda self: calls.append(self))
    monkeypatch.setattr(cmp, "_default_bound_for", lambda: stub_bound_for)
    before = pd.read_parquet(compared["out"] / "compare.parquet")
    assert main(compared["argv"]) == 0
    assert calls == []
    assert "(0 run now, 4 found done in" in capsys.readouterr().out
    pd.testing.assert_frame_equal(pd.read_parquet(compared["out"] / "compare.parquet"), before)


def test_plot_functions_draw_on_the_given_axes(compared):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = compared["out"]
    runs = pd.read_parquet(out / "compare_runs.parquet")
    rid = runs.loc[(runs["policy.name"] == "paper") & (runs["seed"] == 0), "run_id"].iloc[0]
    ds = load_result(out / "results" / rid)  # the first seed's result.nc is kept
    fig, (a, b) = plt.subplots(1, 2)
    artists = plot_trajectory(ds, "paper", ax=a)
    assert artists and all(x.axes is a for x in artists)
    image = np.ma.masked_invalid(artists[0].get_array())
    q = np.asarray(ds["final_coverage"].values)
    inside = np.asarray(ds["in_domain"].values) == 1
    np.testing.assert_array_equal(np.asarray(image)[inside], q[inside])
    etas = {"paper": {0.9: np.array([0.2, 0.4, np.nan])}}
    drawn = plot_eta(etas, ax=b)
    medians = [x for x in drawn if type(x).__name__ == "LineCollection" and x.get_zorder() == 4]
    assert len(medians) == 1
    assert medians[0].get_segments()[0][0][1] == pytest.approx(0.3)  # median of 0.2, 0.4
    plt.close(fig)


def test_python_api_returns_one_row_per_policy_without_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    df = compare(
        "paper",
        ["printed"],
        [3],
        overrides=["simulation.duration=5"],
        scheduler="synchronous",
        bound_for=None,
    )
    assert df["policy"].tolist() == ["printed"]
    assert df.loc[0, "runs"] == 1 and df.loc[0, "ok"] == 1
    assert math.isnan(df.loc[0, "eta_0.9_median"])  # no bound given
    assert df.attrs["compare"]["seeds"] == [3]
    assert df.attrs["compare"]["limits"]["max_speed"] == coverage_speed_bound(
        load_scenario("paper")
    )
    assert list(tmp_path.iterdir()) == []  # out=None: a temporary directory, removed


def test_the_bound_curve_is_the_least_of_the_policies_bounds():
    class Scaled(StubBound):
        def t_lb(self, f: float) -> float:
            return 12.0 * f if f < 0.5 else 8.0 * f

    t, f = lowest_bound([StubBound(), Scaled()], n=5)
    np.testing.assert_allclose(f, [0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(t, [0.0, 2.5, 4.0, 6.0, 8.0])  # min(10 f, 12 f | 8 f)
    assert lowest_bound([]) is None


def test_no_run_beats_the_real_bound(compared):
    from anisocov.study import bound

    out = compared["out"]
    runs = pd.read_parquet(out / "compare_runs.parquet")
    *_, scenarios = cmp.plan_compare("paper", "paper,printed", 2, TINY[1::2])
    checked, _ = add_efficiency(runs, scenarios, bound.bound_for)
    for f in ("0.5", "0.9", "0.99"):
        t = runs[f"time_to_{f}"].astype(float)
        reached = t.notna().to_numpy()
        assert (t[reached] >= checked.loc[reached, f"t_lb_{f}"]).all()
        assert (checked[f"eta_{f}"] <= 1.0).all()
    assert runs["time_to_0.5"].notna().any()  # the paper's law covers half of D in 50 s


class Exploding(Policy):
    """A policy that fails after its first second (a failure row of the compare)."""

    def nominal(self, obs: Observation) -> np.ndarray:
        if obs.t > 1.0:
            raise RuntimeError("boom at t > 1 s")
        return np.zeros((self.ctx.n, 2))


def test_a_failing_policy_is_a_counted_failure_row(tmp_path, capsys):
    out = tmp_path / "cmp"
    name = f"{__name__}:Exploding"
    argv = ["compare", "paper", "--policies", f"printed,{name}", "--seeds", "1"]
    argv += ["--set", "simulation.duration=3", "--out", str(out), "--scheduler", "synchronous"]
    assert main([*argv, "--quiet", "--no-figures"]) == 2  # names code: refused without opt-in
    assert "--trust-code" in capsys.readouterr().err and not out.exists()
    assert main([*argv, "--quiet", "--no-figures", "--trust-code"]) == 1  # a failed run: 1
    assert "2 runs: 1 ok, 1 failed, 0 not run" in capsys.readouterr().out
    table = pd.read_parquet(out / "compare.parquet").set_index("policy")
    assert (table.loc[name, "runs"], table.loc[name, "ok"], table.loc[name, "failed"]) == (1, 0, 1)
    assert math.isnan(table.loc[name, "time_to_0.5_median"])
    assert table.loc["printed", "ok"] == 1
    md = (out / "compare.md").read_text()
    assert "## Failed runs" in md and "RuntimeError: boom at t > 1 s" in md
