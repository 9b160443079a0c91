"""The numbers of a compare (docs/compare.md): the efficiency eta(f) = T_lb(f) / T(f) of every
run against the coverage-time bound of its set-up (`add_efficiency`), and the table of one row
per policy, medians and inter-quartile ranges over the seeds (`policy_table`, with `quantile`,
which lets a run that never reached a fraction count as +inf).

Pure pandas / NumPy on the sweep's per-run table; the bound comes in as a function
(`BoundFor`, by default `study.bound.bound_for`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config.loading import scenario_from_dict
from ..config.scenario import Scenario
from ..io.statistics import stored_times, time_quantile

if TYPE_CHECKING:
    import pandas as pd

FRACTIONS = (0.5, 0.9, 0.99)
"""Covered fractions f whose time T(f) and efficiency eta(f) are tabled."""
AT_TIMES = (50, 600)
"""Checkpoints [s] whose covered fraction is tabled (`coverage_at_<t>` of the summary)."""
ETA_FRACTION = 0.9

POLICY_KEY = "policy.name"
"""The one key a compare varies (a column of the per-run table)."""


@dataclass(frozen=True)
class Limits:
    """The limits every policy of a compare obeys, and where each came from ("option": given
    to compare; "scenario": the scenario's own [policy] value; "bound": the default;
    `compare.common_limits`)."""

    max_speed: float
    max_turn_rate: float
    speed_source: str
    turn_source: str


def quantile(values: Any, q: float) -> float:
    """The q-quantile with +inf (a run that never reached a fraction) later than every value:
    the one statistic of `io.statistics.time_quantile` (NaN dropped; NaN when none is left)."""
    return time_quantile(values, q)


def _num(table: Any, name: str) -> Any:
    """A numeric column as float (all NaN when the table has no such column)."""
    if name in table:
        return table[name].astype(float).to_numpy()
    return np.full(len(table), np.nan)


def _times(table: Any, f: float) -> Any:
    """T(f) of every row [s] in its stored form (`io.statistics.stored_times`): a run that
    never reached f is +inf; NaN where there is no value."""
    return _num(stored_times(table), f"time_to_{f:g}")


BoundFor = Callable[[Any], Any]
"""setup -> an object with t_lb(f) and efficiency(f, t_f) (anisocov.study.bound.CoverageBound)."""


def _build_setup(scn: Scenario, seed: int, trust_code: bool = False) -> Any:
    from ..policies import resolve
    from ..world.setup import build_setup

    return build_setup(scn, seed, sensor=resolve(scn, trust_code).sensor)


def add_efficiency(
    runs: Any,
    scenarios: dict[str, dict[str, Any]],
    bound_for: BoundFor | None,
    trust_code: bool = False,
) -> tuple[Any, dict[str, Any]]:
    """The per-run table with t_lb_<f> [s] and eta_<f> = t_lb(f) / T(f) for each f of
    FRACTIONS (eta 0 where the run never reached f; NaN for failed runs or without a bound),
    and the bound of each policy's first run (for the figure). Bounds with the weighted bound
    (B4, `has_dual`) add t_lb_dual_<f> and eta_dual_<f> (against max(B2, B4))."""
    runs = runs.copy()
    bounds: dict[str, Any] = {}
    for f in FRACTIONS:
        runs[f"t_lb_{f:g}"] = np.nan
        runs[f"eta_{f:g}"] = np.nan
    if bound_for is None:
        return runs, bounds
    cache: dict[tuple[str, int], Any] = {}
    t_cols = {f: _times(runs, f) for f in FRACTIONS}
    for i, (pol, seed, status) in enumerate(
        zip(runs[POLICY_KEY], runs["seed"], runs["status"], strict=True)
    ):
        if status != "ok":
            continue
        key = (str(pol), int(seed))
        if key not in cache:
            scn = scenario_from_dict(scenarios[str(pol)])
            cache[key] = bound_for(_build_setup(scn, int(seed), trust_code))
        b = cache[key]
        bounds.setdefault(str(pol), b)
        for f in FRACTIONS:
            t_lb = float(b.t_lb(f))
            t = float(t_cols[f][i])
            runs.loc[i, f"t_lb_{f:g}"] = t_lb
            runs.loc[i, f"eta_{f:g}"] = 0.0 if math.isinf(t) else float(b.efficiency(f, t))
            if getattr(b, "has_dual", False):  # the weighted bound (B4), docs/bound.md
                if f"eta_dual_{f:g}" not in runs:
                    runs[f"t_lb_dual_{f:g}"] = np.nan
                    runs[f"eta_dual_{f:g}"] = np.nan
                runs.loc[i, f"t_lb_dual_{f:g}"] = float(b.t_lb_dual(f))
                eta = 0.0 if math.isinf(t) else float(b.efficiency_dual(f, t))
                runs.loc[i, f"eta_dual_{f:g}"] = eta
    return runs, bounds


_STATS = (
    *(f"time_to_{f:g}" for f in FRACTIONS),
    *(f"coverage_at_{t:g}" for t in AT_TIMES),
    f"eta_{ETA_FRACTION:g}",
    "steps_guard_braked",
    "steps_guard_limited",
    "steps_speed_limited",
    "path_length_per_agent",
    "jump_length_per_agent",
    "speed_mean",
)
"""Columns of the per-policy table given as median, q25 and q75 over the seeds."""


def policy_table(runs: Any, policies: Sequence[str], limits: Limits) -> pd.DataFrame:
    """One row per policy from the per-run table (with `add_efficiency`'s columns): counts,
    median/q25/q75 of `_STATS` over the ok runs, never-reached counts, the closest approach
    (min and median of min_pair_distance), the speeds used (max of speed_max, of
    turn_rate_max), the median wall time, and the limits."""
    import pandas as pd

    rows = []
    for pol in policies:
        sub = runs[runs[POLICY_KEY] == pol]
        ok = sub[sub["status"] == "ok"]
        row: dict[str, Any] = {
            "policy": pol,
            "runs": len(sub),
            "ok": len(ok),
            "failed": int((sub["status"] == "failed").sum()),
        }
        extra = (f"eta_dual_{ETA_FRACTION:g}",) if f"eta_dual_{ETA_FRACTION:g}" in runs else ()
        for col in (*_STATS, *extra):
            vals = (
                _times(ok, float(col.removeprefix("time_to_")))
                if col.startswith("time_to_")
                else _num(ok, col)
            )
            for name, q in (("median", 0.5), ("q25", 0.25), ("q75", 0.75)):
                row[f"{col}_{name}"] = quantile(vals, q)
        for f in FRACTIONS:
            row[f"never_{f:g}"] = int(np.isinf(_times(ok, f)).sum())
        d = _num(ok, "min_pair_distance")
        row["min_pair_distance_min"] = float(np.nanmin(d)) if np.isfinite(d).any() else np.nan
        row["min_pair_distance_median"] = quantile(d, 0.5)
        for col in ("speed_max", "turn_rate_max"):
            v = _num(ok, col)
            row[col] = float(np.nanmax(v)) if np.isfinite(v).any() else np.nan
        t_lb = _num(ok, f"t_lb_{ETA_FRACTION:g}")
        row[f"t_lb_{ETA_FRACTION:g}"] = quantile(t_lb, 0.5)
        row["wall_time_s_median"] = quantile(_num(ok, "wall_time_s"), 0.5)
        row["max_speed_limit"] = limits.max_speed
        row["max_turn_rate_limit"] = limits.max_turn_rate
        rows.append(row)
    table = pd.DataFrame(rows)
    return table.astype({"policy": "string"})


__all__ = [
    "AT_TIMES",
    "ETA_FRACTION",
    "FRACTIONS",
    "POLICY_KEY",
    "BoundFor",
    "Limits",
    "add_efficiency",
    "policy_table",
    "quantile",
]
