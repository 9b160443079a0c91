"""Runs that stop when the question is answered (issue 26, item 4): `simulation.stop_at_covered`
ends a run at the first step whose covered fraction reaches it; the run is the full run, bit for
bit, up to there (checked against the full run's own recorded curve), its record says where and
why it stopped, and it resumes from a checkpoint like any other run."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from anisocov import load_scenario
from anisocov.config.scenario import ScenarioError
from anisocov.sim.checkpoint import load_checkpoint, save_checkpoint
from anisocov.sim.result import drop_write_attrs
from anisocov.sim.simulation import Simulation

SHORT = ["domain.cell=0.25", "simulation.duration=20"]
F = 0.3


@pytest.fixture(scope="module")
def runs() -> tuple[xr.Dataset, dict, xr.Dataset, dict]:
    full = Simulation(load_scenario("paper", SHORT), 3).run()
    stop = Simulation(load_scenario("paper", [*SHORT, f"simulation.stop_at_covered={F}"]), 3).run()
    return full.dataset, full.summary, stop.dataset, stop.summary


def test_a_stopped_run_is_the_full_run_up_to_its_first_step_at_f(runs) -> None:
    fd, _, sd, _ = runs
    frac = fd["covered_fraction"].values
    hit = np.flatnonzero(frac >= F)
    assert hit.size and 0 < hit[0] < fd.sizes["time"] - 1, "the full run should cross f inside"
    k = int(hit[0])  # the full run's first recorded step at or above f
    assert sd.sizes["time"] == k + 1
    assert sd["time"].values[-1] == fd["time"].values[k]
    for name, var in fd.data_vars.items():
        if "time" not in var.dims:
            continue
        a, b = var.isel(time=slice(0, k)).values, sd[name].isel(time=slice(0, k)).values
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name
    # at the stop: the same poses and covered fraction; the run ended, so no control is applied
    for name in ("pos_x", "pos_y", "theta", "covered_fraction"):
        assert np.array_equal(fd[name].values[k], sd[name].values[k]), name
    assert not np.any(sd["u"].values[k]) and not np.any(sd["omega"].values[k])
    assert sd["covered_fraction"].values[k] >= F > sd["covered_fraction"].values[k - 1]


def test_the_record_says_where_and_why_the_run_stopped(runs) -> None:
    fd, fs, sd, ss = runs
    t_hit = float(fd["time"].values[np.flatnonzero(fd["covered_fraction"].values >= F)[0]])
    assert ss["complete"] is True and ss["stop_reason"] == "covered"
    assert ss["stopped_at_s"] == ss["t_final"] == t_hit == ss["time_to_fraction"][f"{F:g}"]
    assert ss["stop_at_covered"] == F and ss["duration_s"] == 20.0
    assert (sd.attrs["stop_reason"], sd.attrs["stop_at_covered"], sd.attrs["complete"]) == (
        "covered",
        F,
        1,
    )
    assert fs["stop_reason"] == "duration" and fs["stop_at_covered"] is None
    assert fs["stopped_at_s"] == fs["t_final"] == 20.0
    assert (fd.attrs["stop_reason"], fd.attrs["stop_at_covered"]) == ("duration", -1.0)
    # not the record of an interrupted run (complete false, no reason)
    sim = Simulation(load_scenario("paper", SHORT), 3)
    sim.step()
    part = sim.partial_result()
    assert part.summary["complete"] is False and part.summary["stop_reason"] is None
    assert part.summary["stopped_at_s"] is None and part.dataset.attrs["stop_reason"] == ""


def test_a_stopped_run_resumes_from_a_checkpoint(tmp_path, runs) -> None:
    _, _, sd, ss = runs
    sim = Simulation(load_scenario("paper", [*SHORT, f"simulation.stop_at_covered={F}"]), 3)

    class Crash(Exception):
        pass

    def ck_then_crash(s: Simulation) -> None:
        save_checkpoint(s, tmp_path)
        raise Crash

    with pytest.raises(Crash):
        sim.run(checkpoint=ck_then_crash, checkpoint_every=2.0)
    resumed = load_checkpoint(tmp_path).run()
    xr.testing.assert_identical(drop_write_attrs(resumed.dataset), drop_write_attrs(sd))
    drop = {"wall_time_s"}
    assert {k: v for k, v in resumed.summary.items() if k not in drop} == {
        k: v for k, v in ss.items() if k not in drop
    }


def test_stop_at_one_ends_only_when_every_cell_is_covered_or_at_the_duration() -> None:
    # a fraction never reached in 2 s: the run goes to its duration and says so
    res = Simulation(load_scenario("paper", [*SHORT, "simulation.duration=2",
                                             "simulation.stop_at_covered=1"]), 0).run()  # fmt: skip
    assert res.summary["stop_reason"] == "duration" and res.summary["t_final"] == 2.0
    assert res.summary["coverage_fraction"] < 1.0


@pytest.mark.parametrize("value", ["0", "-0.1", "1.5", "nan", '"half"'])
def test_a_bad_stop_fraction_is_one_clear_message(value: str) -> None:
    with pytest.raises(ScenarioError, match="stop_at_covered") as err:
        load_scenario("paper", [f"simulation.stop_at_covered={value}"])
    assert len(str(err.value).strip().splitlines()) == 1


def test_compare_stops_its_runs_at_its_largest_fraction_unless_told_not_to() -> None:
    from anisocov.study.compare import STOP_KEY, plan_compare
    from anisocov.study.compare_table import FRACTIONS

    def stop_of(**kw) -> list[str]:
        spec = plan_compare("paper", "paper,lawnmower", 1, **kw)[0]
        return [s for s in spec["set"] if s.startswith(STOP_KEY)]

    assert stop_of() == [f"{STOP_KEY}={max(FRACTIONS)!r}"] == [f"{STOP_KEY}=0.99"]
    assert stop_of(full_duration=True) == []
    assert stop_of(overrides=[f"{STOP_KEY}=0.9"]) == [f"{STOP_KEY}=0.9"]


def test_a_stopped_runs_later_checkpoints_are_lower_bounds_and_marked() -> None:
    import pandas as pd

    from anisocov.io.statistics import (
        bounded_quantile,
        checkpoint_is_lower_bound,
        pad_stopped_checkpoints,
        pad_stopped_curves,
    )

    t = pd.DataFrame(
        {
            "status": ["ok", "ok", "ok"],
            "stop_reason": ["covered", "duration", "covered"],
            "t_final": [40.0, 600.0, 80.0],
            "duration_s": [600.0, 600.0, 600.0],
            "coverage_fraction": [0.991, 0.95, 0.993],
            "coverage_at_50": [np.nan, 0.6, 0.7],
            "coverage_at_600": [np.nan, 0.95, np.nan],
        }
    )
    p = pad_stopped_checkpoints(t)
    assert p["coverage_at_50"].tolist() == [0.991, 0.6, 0.7]  # run 0 stopped at 40 s
    assert p["coverage_at_600"].tolist() == [0.991, 0.95, 0.993]
    assert checkpoint_is_lower_bound(p, 50).tolist() == [True, False, False]
    assert checkpoint_is_lower_bound(p, 600).tolist() == [True, False, True]
    # at 50 s, sorted 0.6, 0.7, 0.991 (bound): the median (0.7) is exact, q75 (0.7 .. 0.991) not
    lower = checkpoint_is_lower_bound(p, 50)
    assert bounded_quantile(p["coverage_at_50"], lower, 0.5) == (0.7, True)
    v, exact = bounded_quantile(p["coverage_at_50"], lower, 0.75)
    assert v == pytest.approx(0.7 + 0.5 * (0.991 - 0.7)) and not exact
    # a curve held at its last value after its end; the other run's gap stays a gap
    # a curve held at its last value after its end; the other run's end stays an end, and a
    # time only one run has a sample at (an off-grid final sample) is not drawn
    wide = np.array([[0.1, 0.1], [0.99, np.nan], [np.nan, 0.5], [np.nan, np.nan]])
    held, keep = pad_stopped_curves(wide, [True, False])
    assert held[3, 0] == 0.99 and np.isnan(held[3, 1])
    assert keep.tolist() == [True, False, True, True]
