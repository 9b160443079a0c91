"""`anisocov compare`: every policy x seed of one scenario, one table row per policy
(issue 12, item 4; docs/compare.md).

A compare is a sweep (docs/sweeps.md) whose one varied key is `policy.name` and whose seeds
are the compare's seeds: it runs on the same Dask machinery (`sweep.run_sweep`), with the same
output directory, resume, failure rows, `--scheduler` and `--workers`. On top of the sweep's
files it writes into DIR:

    compare.md            the table (below) in Markdown, with the limits and the bound
    compare.parquet       the same table, one row per policy, numbers unrounded
    compare_runs.parquet  the sweep's per-run table plus t_lb(f) and eta(f) of every run
    compare.json          what was compared: scenario, policies, seeds, limits, bound
    compare_covered_fraction.png, compare_eta.png, compare_trajectories.png   the figures

Every policy obeys the same stated limits, `policy.max_speed` and `policy.max_turn_rate`
(saturation of |u| and |omega| by the loop): by default the paper's own coverage-mode bounds
(`coverage_speed_bound`, docs/errata.md sections 8 and 10) and the larger of its turn-rate
bound and the avoidance saturation omega_max (`default_turn_limit`), so that no policy wins by
driving faster.

Per policy, over the ok runs of its seeds (median and inter-quartile range, `quantile`): the
time to 50/90/99 % of D covered (a run that never got there counts as +inf), the covered
fraction at 50 s and 600 s, eta(90 %) = T_lb(0.9) / T(0.9) (0 for never; T_lb from
`anisocov.study.bound`, docs/bound.md), the minimum pair distance, the guard's interventions
(`steps_guard_limited`: steps in which the guard cut some agent's speed, for a pair, a wall or
an obstacle), the steps in which the common speed limit cut a policy's |u|
(`steps_speed_limited`), the path length per agent and the speeds actually driven.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._version import __version__
from ..config.loading import load_scenario, parse_override, scenario_from_dict
from ..config.scenario import Scenario
from ..config.sections import ScenarioError
from ..config.sweep_spec import SweepError
from ..io.sweep_store import RESULTS_DIR, _write_atomic, one_line
from ..view import compare_plots
from ..view.compare_plots import FIG_BANDS, FIG_ETA, FIG_TRAJECTORIES
from ..world.limits import (
    coverage_speed_bound,
    coverage_turn_bound,
    default_turn_limit,
    sector_gradient_integrals,
)

if TYPE_CHECKING:
    import pandas as pd

    from .sweep import SweepOutcome, SweepProgress

log = logging.getLogger("anisocov.compare")

DEFAULT_POLICIES = ("paper", "printed", "lawnmower", "cvt", "isotropic", "random")
FRACTIONS = (0.5, 0.9, 0.99)
"""Covered fractions f whose time T(f) and efficiency eta(f) are tabled."""
AT_TIMES = (50, 600)
"""Checkpoints [s] whose covered fraction is tabled (`coverage_at_<t>` of the summary)."""
ETA_FRACTION = 0.9

COMPARE_MD, COMPARE_PARQUET = "compare.md", "compare.parquet"
RUNS_PARQUET, COMPARE_JSON = "compare_runs.parquet", "compare.json"
OUTPUT_FILES = (COMPARE_MD, COMPARE_PARQUET, RUNS_PARQUET, COMPARE_JSON, FIG_BANDS, FIG_ETA,
                FIG_TRAJECTORIES)  # fmt: skip

POLICY_KEY = "policy.name"


class CompareError(SweepError):
    """A compare that cannot start: a bad policy name or option, seeds, limits, scenario or
    output directory (exit status 2 on the command line; nothing is written)."""


# --------------------------------------------------------------------------- the limits


# the coverage-mode bounds live in `limits` (a model module; `ours` uses them too)


@dataclass(frozen=True)
class Limits:
    """The limits every policy of a compare obeys, and where each came from ("option": given
    to compare; "scenario": the scenario's own [policy] value; "bound": the default)."""

    max_speed: float
    max_turn_rate: float
    speed_source: str
    turn_source: str


def _positive(name: str, x: float | None) -> float | None:
    if x is None:
        return None
    if isinstance(x, bool) or not isinstance(x, int | float) or not (0 < x < math.inf):
        raise CompareError(f"{name} must be a finite number > 0, got {x!r}")
    return float(x)


def common_limits(
    scn: Scenario, max_speed: float | None = None, max_turn_rate: float | None = None
) -> Limits:
    """The compare's limits: the value given, else the scenario's `[policy]` value, else the
    default (`coverage_speed_bound`, `default_turn_limit`)."""
    ms, mt = _positive("--max-speed", max_speed), _positive("--max-turn-rate", max_turn_rate)
    if ms is not None:
        speed, s_src = ms, "option"
    elif scn.policy.max_speed is not None:
        speed, s_src = float(scn.policy.max_speed), "scenario"
    else:
        speed, s_src = coverage_speed_bound(scn), "bound"
    if mt is not None:
        turn, t_src = mt, "option"
    elif scn.policy.max_turn_rate is not None:
        turn, t_src = float(scn.policy.max_turn_rate), "scenario"
    else:
        turn, t_src = default_turn_limit(scn), "bound"
    return Limits(speed, turn, s_src, t_src)


# -------------------------------------------------------------------------- validation


def check_policies(policies: Sequence[str] | str) -> list[str]:
    """The policy names, checked: distinct and known (did-you-mean otherwise); a user policy's
    "module:Class" is checked for its form only (it is imported by the runs, with trust)."""
    from ..policies import PolicyError, check_name

    names = policies.split(",") if isinstance(policies, str) else list(policies)
    names = [str(n).strip() for n in names]
    if not names or any(not n for n in names):
        raise CompareError(
            f"--policies: give a comma-separated list of policy names, got {','.join(names)!r}"
        )
    twice = [n for i, n in enumerate(names) if n in names[:i]]
    if twice:
        raise CompareError(f"--policies: policy '{twice[0]}' is listed twice")
    for n in names:
        try:
            check_name(n)
        except PolicyError as err:
            raise CompareError(f"--policies: {err}") from None
    return names


def check_seeds(seeds: int | Sequence[int]) -> list[int] | range:
    """N (the seeds 0..N-1) or a list of distinct seeds >= 0."""
    if isinstance(seeds, bool):
        raise CompareError(f"--seeds must be a number of seeds or a list of seeds, got {seeds!r}")
    if isinstance(seeds, int):
        if seeds < 1:
            raise CompareError(f"--seeds must be >= 1, got {seeds}")
        return range(seeds)
    out = list(seeds)
    if not out or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in out):
        raise CompareError(f"--seeds: every seed must be an integer >= 0, got {out!r}")
    if len(set(out)) != len(out):
        raise CompareError(f"--seeds: a seed is listed twice in {out!r}")
    return out


# ---------------------------------------------------------------------------- the numbers


def quantile(values: Any, q: float) -> float:
    """The q-quantile of values with +inf allowed (a run that never reached a fraction):
    linear interpolation between order statistics (numpy's default), where a neighbour that
    is +inf makes the result +inf; NaN values are dropped; NaN when none is left."""
    v = np.sort(np.asarray(values, dtype=float))
    v = v[~np.isnan(v)]
    if v.size == 0:
        return float("nan")
    pos = q * (v.size - 1)
    lo, hi = math.floor(pos), math.ceil(pos)
    frac = pos - lo
    if lo == hi or frac == 0.0:
        return float(v[lo])
    if math.isinf(v[hi]) or math.isinf(v[lo]):
        return float("inf")
    return float(v[lo] + (v[hi] - v[lo]) * frac)


def _num(table: Any, name: str) -> Any:
    """A numeric column as float (all NaN when the table has no such column)."""
    if name in table:
        return table[name].astype(float).to_numpy()
    return np.full(len(table), np.nan)


def _times(table: Any, f: float) -> Any:
    """T(f) of every row [s]; a run that never reached f is +inf."""
    t = _num(table, f"time_to_{f:g}")
    return np.where(np.isnan(t), np.inf, t)


BoundFor = Callable[[Any], Any]
"""setup -> an object with t_lb(f) and efficiency(f, t_f) (anisocov.study.bound.CoverageBound)."""


def _default_bound_for() -> BoundFor:
    from .bound import bound_for

    return bound_for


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
    and the bound of each policy's first run (for the figure)."""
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
        for col in _STATS:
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


# ------------------------------------------------------------------------- the Markdown


def _fmt(x: float, digits: int = 1) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if math.isinf(x):
        return "never"
    return f"{x:.{digits}f}"


def _med(row: Any, col: str, digits: int = 1, scale: float = 1.0) -> str:
    med, lo, hi = (row[f"{col}_{k}"] * scale for k in ("median", "q25", "q75"))
    if math.isnan(med):
        return "–"
    return f"{_fmt(med, digits)} ({_fmt(lo, digits)}–{_fmt(hi, digits)})"


def _time_cell(row: Any, f: float) -> str:
    """'55.0 (50.1–61.2)', '55.0 (50.1–never), 3 never' or 'never (12 of 20)'."""
    never, ok = int(row[f"never_{f:g}"]), int(row["ok"])
    if not ok:
        return "–"
    if math.isinf(row[f"time_to_{f:g}_median"]):
        return f"never ({never} of {ok})"
    return _med(row, f"time_to_{f:g}") + (f", {never} never" if never else "")


def _seed_text(seeds: Sequence[int]) -> str:
    """'0…19' for a run of consecutive seeds, else the list."""
    s = list(seeds)
    if s and s == list(range(s[0], s[0] + len(s))):
        return f"{s[0]}…{s[-1]}" if len(s) > 1 else f"{s[0]}"
    return ", ".join(str(x) for x in s)


def markdown(table: Any, meta: dict[str, Any], runs: Any = None) -> str:
    """compare.md: what was run, the limits, the table and the figures. `runs` (the per-run
    table, with t_final and coverage_fraction) gives the runs' real length: the covered
    fraction is tabled at the checkpoints (AT_TIMES) the runs reached and at their end."""
    seeds = meta["seeds"]
    lim = meta["limits"]
    ok_runs = None
    if runs is not None and "t_final" in runs and "status" in runs:
        ok_runs = runs[(runs["status"] == "ok") & runs["t_final"].notna()]
    ends = (
        np.unique(np.round(ok_runs["t_final"].to_numpy(dtype=float), 9))
        if ok_runs is not None
        else np.zeros(0)
    )
    at = [t for t in AT_TIMES if not ends.size or t <= ends.min() + 1e-9]
    end_col = bool(ends.size) and not (ends.size == 1 and at and abs(at[-1] - ends[0]) < 1e-9)
    end_text = f"{ends[0]:g} s" if ends.size == 1 else f"{ends.min():g}–{ends.max():g} s"
    length = f" Runs of {end_text}." if ends.size else ""
    headers = "".join(f"| covered at {t:g} s [%] " for t in at)
    headers += f"| covered at the end, {end_text} [%] " if end_col else ""

    def end_cell(policy: str) -> str:
        assert ok_runs is not None
        v = ok_runs.loc[ok_runs[POLICY_KEY] == policy, "coverage_fraction"].to_numpy(float) * 100
        if not np.isfinite(v).any():
            return "–"
        med, lo, hi = (quantile(v, q) for q in (0.5, 0.25, 0.75))
        return f"{_fmt(med)} ({_fmt(lo)}–{_fmt(hi)})"

    lines = [
        f"# Compare: scenario `{meta['scenario']}`",
        "",
        f"Policies {', '.join(f'`{p}`' for p in meta['policies'])}; {len(seeds)} seeds "
        f"({_seed_text(seeds)}); overrides: "
        f"{', '.join(f'`{s}`' for s in meta['overrides']) or 'none'}. "
        f"{meta['account']}.{length}",
        "",
        f"Every policy obeys the same limits: |u| ≤ **{lim['max_speed']:.6g} m/s** "
        f"({_SOURCE[lim['speed_source']].format(what=_SPEED_DEFAULT)}) and "
        f"|ω| ≤ **{lim['max_turn_rate']:.6g} rad/s** "
        f"({_SOURCE[lim['turn_source']].format(what=_TURN_DEFAULT)}). Median "
        "(inter-quartile range) over the seeds, ok runs only; a run that never reached a "
        "fraction counts as never (+∞) in the times and as η = 0.",
        "",
        "| policy | runs | T(50 %) [s] | T(90 %) [s] | T(99 %) [s] "
        f"{headers}| η(90 %) | min pair distance [m] min / median "
        "| guard-limited steps | speed-limited steps | path per agent [m] "
        "| speed mean / max [m/s] | turn rate max [rad/s] |",
        "|---|---:|---:|---:|---:|" + "---:|" * (len(at) + end_col) + "---:|" * 7,
    ]
    for _, r in table.iterrows():
        n_ok = f"{r['ok']}" + (f" ({r['failed']} failed)" if r["failed"] else "")
        times = [_time_cell(r, f) for f in FRACTIONS]
        covered = [_med(r, f"coverage_at_{t:g}", 1, 100.0) for t in at]
        covered += [end_cell(str(r["policy"]))] if end_col else []
        lines.append(
            f"| {r['policy']} | {n_ok} | {' | '.join(times)} "
            + "".join(f"| {c} " for c in covered)
            + f"| {_med(r, f'eta_{ETA_FRACTION:g}', 3)} "
            f"| {_fmt(r['min_pair_distance_min'], 3)} / {_fmt(r['min_pair_distance_median'], 3)} "
            f"| {_med(r, 'steps_guard_limited', 0)} | {_med(r, 'steps_speed_limited', 0)} "
            f"| {_med(r, 'path_length_per_agent')} "
            f"| {_fmt(r['speed_mean_median'], 2)} / {_fmt(r['speed_max'], 2)} "
            f"| {_fmt(r['turn_rate_max'], 2)} |"
        )
    t_lb = table[f"t_lb_{ETA_FRACTION:g}"].astype(float).to_numpy()
    t_lb = t_lb[np.isfinite(t_lb)]
    if not meta.get("bound"):
        note = "No coverage bound was available: η and T_lb are empty."
    elif not t_lb.size:
        note = "No run is ok: η and T_lb are empty."
    else:
        lo, hi = float(t_lb.min()), float(t_lb.max())
        spread = f" ({lo:.2f}–{hi:.2f} over the policies' set-ups)" if hi > lo * 1.005 else ""
        note = (
            f"T_lb(90 %) = {float(np.median(t_lb)):.2f} s{spread}, the coverage-time bound of "
            "docs/bound.md; η(f) = T_lb(f) / T(f)."
        )
    lines += ["", note, ""]
    lines += [f"![{Path(p).stem}]({Path(p).name})\n" for p in meta.get("figures", [])]
    if meta.get("failed_errors"):
        lines += ["## Failed runs", ""]
        lines += [f"- {n} run(s): {err}" for err, n in meta["failed_errors"].items()]
        lines.append("")
    return "\n".join(lines)


_SOURCE = {
    "option": "given",
    "scenario": "the scenario's [policy] value",
    "bound": "default: {what}, docs/compare.md",
}
_SPEED_DEFAULT = "the paper's coverage-mode bound k_u·3C*²·∫|∂S/∂s|"
_TURN_DEFAULT = "max(avoidance.omega_max, the coverage-mode bound k_ω·3C*²·∫|∂S/∂θ|)"


# ------------------------------------------------------------------------------ running


@dataclass
class CompareOutcome:
    """What `run_compare` did: the per-policy table, the per-run table (with eta), the
    limits, the sweep's outcome (its account) and the files written."""

    table: Any  # pandas.DataFrame, one row per policy
    runs: Any  # pandas.DataFrame, one row per run
    limits: Limits
    sweep: SweepOutcome
    written: list[Path] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)


def _base_source(scenario: str | Path) -> str:
    """A built-in name as is; a file as an absolute path (the sweep resolves it so)."""
    p = Path(scenario)
    if p.is_file():
        return str(p.resolve())
    return str(scenario)


TRANSIT = "simulate"
"""How compare runs the supervisor's waypoint moves unless --set says otherwise: simulated at the
common speed limit, not as jumps (which no speed limit binds)."""


def plan_compare(
    scenario: str | Path,
    policies: Sequence[str] | str,
    seeds: int | Sequence[int],
    overrides: Sequence[str] = (),
    max_speed: float | None = None,
    max_turn_rate: float | None = None,
    curve_step: float = 1.0,
    trust_code: bool = False,
) -> tuple[dict[str, Any], Limits, list[str], dict[str, dict[str, Any]]]:
    """Check everything and make the sweep: (sweep mapping, limits, policies, each policy's
    scenario mapping as the sweep runs it). Raises CompareError / ScenarioError before
    anything is written."""
    from ..config.sweep_spec import parse_sweep
    from .sweep import make_plan

    names = check_policies(policies)
    seed_list = check_seeds(seeds)
    if not trust_code:
        from ..policies import TRUST_HINT, named_code

        base_scn = load_scenario(
            _base_source(scenario), [o for o in overrides if not o.startswith("policy.name")]
        )
        for n in names:
            code = named_code(base_scn, n)
            if code:
                raise CompareError(f"--policies: {'; '.join(code)}: {TRUST_HINT}")
    overrides = list(overrides)
    given = set()
    for item in overrides:
        keys, _ = parse_override(item)
        given.add(".".join(k.strip() for k in keys))
    if POLICY_KEY in given:
        raise CompareError(
            "--set policy.name: the policy is what compare varies; name the policies with "
            "--policies"
        )
    for key, value in (("max_speed", max_speed), ("max_turn_rate", max_turn_rate)):
        if value is not None and f"policy.{key}" in given:
            raise CompareError(
                f"policy.{key} is given twice: in --set and as --{key.replace('_', '-')}"
            )
    base = _base_source(scenario)
    limits = common_limits(load_scenario(base, overrides), max_speed, max_turn_rate)
    fixed = [*overrides]
    if limits.speed_source != "scenario":
        fixed.append(f"policy.max_speed={limits.max_speed!r}")
    if limits.turn_source != "scenario":
        fixed.append(f"policy.max_turn_rate={limits.max_turn_rate!r}")
    if not {"supervisor.transit", "supervisor.transit_speed"} & given:
        # a jump (Sec. V) would move an agent at unbounded speed: the paper's supervisor (and
        # any policy that uses it) sends its agents by simulated transit at the common limit
        fixed += [
            f'supervisor.transit="{TRANSIT}"',
            f"supervisor.transit_speed={limits.max_speed!r}",
        ]
    spec: dict[str, Any] = {
        "name": f"compare {Path(str(scenario)).stem}",
        "description": f"anisocov compare {scenario} --policies {','.join(names)}",
        "base": base,
        "set": fixed,
        "seeds": (
            {"start": seed_list.start, "stop": seed_list.stop}
            if isinstance(seed_list, range)
            else list(seed_list)
        ),
        "vary": {POLICY_KEY: names},
        "curve_step": curve_step,
    }
    plan = make_plan(parse_sweep(spec, "compare"), Path.cwd())
    scenarios: dict[str, dict[str, Any]] = {}
    for cfg, data in zip(plan.configs, plan.scenarios, strict=True):
        name = cfg[POLICY_KEY]
        try:  # every policy's scenario (its options included) validates before any run
            scenario_from_dict(data)
        except ScenarioError as err:
            raise CompareError(f"policy '{name}': {err}") from None
        scenarios[name] = data
    return spec, limits, names, scenarios


def _seed_list(spec: dict[str, Any]) -> list[int]:
    seeds = spec["seeds"]
    return list(range(seeds["start"], seeds["stop"])) if isinstance(seeds, dict) else list(seeds)


@contextlib.contextmanager
def _out_dir(out: str | Path | None) -> Iterator[Path]:
    """The output directory, or a temporary one, removed afterwards, when out is None."""
    if out is not None:
        yield Path(out)
        return
    with tempfile.TemporaryDirectory(prefix="anisocov-compare-") as tmp:
        yield Path(tmp)


def run_compare(
    scenario: str | Path = "paper",
    policies: Sequence[str] | str = DEFAULT_POLICIES,
    seeds: int | Sequence[int] = 20,
    out: str | Path | None = None,
    overrides: Sequence[str] = (),
    max_speed: float | None = None,
    max_turn_rate: float | None = None,
    scheduler: Any = None,
    workers: int | None = None,
    retry_failed: bool = False,
    progress: bool | Callable[[SweepProgress], None] = False,
    overwrite: bool = False,
    worker_timeout: float | None = None,
    curve_step: float = 1.0,
    figures: bool = True,
    bound_for: BoundFor | str | None = "default",
    run_timeout: float | None = None,
    trust_code: bool = False,
) -> CompareOutcome:
    """Run (or resume) a compare into `out`; see `compare` for the arguments. Raises
    CompareError/ScenarioError for bad input (nothing written) and sweep.SweepInterrupted
    after Ctrl-C (the sweep's tables of the runs done are written, the compare's are not)."""
    from .sweep import (
        WORKER_TIMEOUT_S,
        SweepInterrupted,
        check_run_timeout,
        check_workers,
        hold_out,
        run_sweep,
    )

    if isinstance(bound_for, str) and bound_for != "default":
        raise CompareError(f"bound_for must be a callable, None or 'default', got {bound_for!r}")
    check_workers(workers)
    timeout = check_run_timeout(run_timeout)
    spec, limits, names, scenarios = plan_compare(
        scenario, policies, seeds, overrides, max_speed, max_turn_rate, curve_step, trust_code
    )
    seed_list = _seed_list(spec)
    bound = _default_bound_for() if isinstance(bound_for, str) else bound_for
    # the trajectory panels read the first seed's result.nc; a remote cluster may not share
    # DIR with this machine, so there those runs are done again here instead
    remote = scheduler is not None and scheduler != "synchronous"
    keep = [seed_list[0]] if figures and out is not None and not remote else []
    with _out_dir(out) as where, contextlib.ExitStack() as held:
        hold_out(where, held)  # a second compare into `where` is refused until this one ends
        try:
            done = run_sweep(
                spec,
                where,
                scheduler=scheduler,
                workers=workers,
                keep_results=keep,
                retry_failed=retry_failed,
                progress=progress,
                overwrite=overwrite,
                worker_timeout=WORKER_TIMEOUT_S if worker_timeout is None else worker_timeout,
                run_timeout=timeout,
                trust_code=trust_code,
                _locked=True,
            )
        except SweepInterrupted:
            if overwrite:  # the compare replaced is gone: so are its tables and figures
                for name in OUTPUT_FILES:
                    (where / name).unlink(missing_ok=True)
            raise
        runs, bounds = add_efficiency(done.table, scenarios, bound, trust_code)
        table = policy_table(runs, names, limits)
        failed = runs[runs["status"] == "failed"]
        meta: dict[str, Any] = {
            "scenario": str(scenario),
            "policies": names,
            "seeds": seed_list,
            "overrides": list(overrides),
            "limits": {
                "max_speed": limits.max_speed,
                "max_turn_rate": limits.max_turn_rate,
                "speed_source": limits.speed_source,
                "turn_source": limits.turn_source,
            },
            "account": done.account(),
            "run_timeout": timeout,
            "bound": None if bound is None else f"{bound.__module__}.{bound.__qualname__}",
            "failed_errors": failed["error"].value_counts().to_dict() if len(failed) else {},
            "anisocov_version": __version__,
        }
        outcome = CompareOutcome(table, runs, limits, done, meta=meta)
        if out is not None:
            outcome.written = _write_outputs(
                where, outcome, scenarios, bounds, seed_list[0], figures, trust_code
            )
    return outcome


def _trajectory_datasets(
    out: Path,
    runs: Any,
    scenarios: dict[str, dict[str, Any]],
    seed: int,
    trust_code: bool = False,
) -> dict[str, Any]:
    """policy -> the dataset of its run of `seed` (DIR/results/<run_id>/result.nc, else the
    run again in this process), or the error text of a failed run."""
    from ..sim.result import load_result

    data: dict[str, Any] = {}
    for pol in scenarios:
        row = runs[(runs[POLICY_KEY] == pol) & (runs["seed"] == seed)]
        if row.empty:
            continue
        if row["status"].iloc[0] != "ok":
            data[pol] = str(row["error"].iloc[0])
            continue
        nc = out / RESULTS_DIR / str(row["run_id"].iloc[0]) / "result.nc"
        if nc.is_file():
            try:
                data[pol] = load_result(nc)
                continue
            except Exception as err:  # a damaged file: run it again
                log.warning("cannot read %s (%s); running it again", nc, one_line(err))
        from ..sim.simulation import Simulation

        log.info("running %s seed %d here for its trajectory panel", pol, seed)
        scn = scenario_from_dict(scenarios[pol])
        data[pol] = Simulation(scn, seed, trust_code=trust_code).run().dataset
    return data


def _write_outputs(
    out: Path,
    outcome: CompareOutcome,
    scenarios: dict[str, dict[str, Any]],
    bounds: dict[str, Any],
    seed: int,
    figures: bool,
    trust_code: bool = False,
) -> list[Path]:
    from ..io.atomic import write_text_atomic
    from ..io.sweep_store import load_sweep_dir

    written: list[Path] = []
    meta = outcome.meta
    if figures:
        _, _, curves = load_sweep_dir(out)
        written += compare_plots.write_figures(
            out,
            outcome.runs,
            curves,
            list(scenarios),
            bounds,
            _trajectory_datasets(out, outcome.runs, scenarios, seed, trust_code),
            seed,
            FRACTIONS,
            POLICY_KEY,
        )
    meta["figures"] = [p.name for p in written]
    p = out / COMPARE_PARQUET
    _write_atomic(p, lambda tmp: outcome.table.to_parquet(tmp, index=False))
    written.append(p)
    p = out / RUNS_PARQUET
    _write_atomic(p, lambda tmp: outcome.runs.to_parquet(tmp, index=False))
    written.append(p)
    p = out / COMPARE_JSON
    write_text_atomic(p, json.dumps(meta, indent=2, default=str) + "\n")
    written.append(p)
    p = out / COMPARE_MD
    write_text_atomic(p, markdown(outcome.table, meta, outcome.runs))
    written.append(p)
    return written


def compare(
    scenario: str | Path = "paper",
    policies: Sequence[str] | str = DEFAULT_POLICIES,
    seeds: int | Sequence[int] = 20,
    out: str | Path | None = None,
    overrides: Sequence[str] = (),
    max_speed: float | None = None,
    max_turn_rate: float | None = None,
    scheduler: Any = None,
    workers: int | None = None,
    retry_failed: bool = False,
    progress: bool | Callable[[SweepProgress], None] = False,
    overwrite: bool = False,
    worker_timeout: float | None = None,
    curve_step: float = 1.0,
    figures: bool = True,
    bound_for: BoundFor | str | None = "default",
    run_timeout: float | None = None,
    trust_code: bool = False,
) -> pd.DataFrame:
    """Run every policy x seed of a scenario and return the per-policy table (docs/compare.md).

    scenario: a built-in name or a scenario file; policies: names (or "a,b,c"); seeds: N for
    0..N-1, or a list; out: the directory (a sweep directory: resumable), None for a temporary
    one that is removed (no files kept); overrides: "key=value" as `--set` (not policy.name);
    max_speed / max_turn_rate: the common limits (default: the scenario's [policy] values,
    else the paper's coverage-mode bounds, see `common_limits`); scheduler, workers,
    retry_failed, progress, overwrite, worker_timeout: as `anisocov.sweep`; curve_step: the
    covered-fraction curves' step [s]; figures: write the figures; bound_for: setup ->
    CoverageBound (default `anisocov.study.bound.bound_for`; None: no eta); run_timeout: the most
    seconds one run may take, as `anisocov.sweep` (None: no limit); trust_code: policies named
    "module:Class" (or a learned model) may be imported and run (refused otherwise).

    Returns one row per policy; `attrs["compare"]` holds the limits and the run account. The
    per-run table with t_lb and eta is `run_compare(...).runs` (and compare_runs.parquet).
    """
    outcome = run_compare(
        scenario,
        policies,
        seeds,
        out,
        overrides,
        max_speed,
        max_turn_rate,
        scheduler,
        workers,
        retry_failed,
        progress,
        overwrite,
        worker_timeout,
        curve_step,
        figures,
        bound_for,
        run_timeout,
        trust_code,
    )
    table: pd.DataFrame = outcome.table
    table.attrs["compare"] = {k: v for k, v in outcome.meta.items() if k != "figures"}
    return table


__all__ = [
    "DEFAULT_POLICIES",
    "CompareError",
    "CompareOutcome",
    "Limits",
    "check_policies",
    "common_limits",
    "compare",
    "coverage_speed_bound",
    "coverage_turn_bound",
    "default_turn_limit",
    "policy_table",
    "quantile",
    "run_compare",
    "sector_gradient_integrals",
]
