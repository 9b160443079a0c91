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

from .._version import __version__
from ..config.loading import load_scenario, parse_override, scenario_from_dict
from ..config.scenario import Scenario
from ..config.sections import ScenarioError
from ..config.sweep_spec import SweepError, parse_sweep
from ..io.atomic import write_atomic
from ..io.statistics import pad_stopped_checkpoints
from ..io.sweep_store import RESULTS_DIR, one_line
from ..view import compare_plots
from ..view.compare_plots import FIG_BANDS, FIG_ETA, FIG_TRAJECTORIES
from ..view.drawing import FIGURE_FORMATS, check_figure_format, figure_path
from ..world.limits import coverage_speed_bound, default_turn_limit
from .compare_markdown import markdown
from .compare_table import FRACTIONS, POLICY_KEY, BoundFor, Limits, add_efficiency, policy_table
from .sweep import SweepInterrupted, hold_out, run_sweep
from .sweep_dask import WORKER_TIMEOUT_S, check_workers
from .sweep_plan import make_plan
from .sweep_runs import check_run_timeout

if TYPE_CHECKING:
    import pandas as pd

    from .sweep import SweepOutcome, SweepProgress

log = logging.getLogger("anisocov.compare")

DEFAULT_POLICIES = ("paper", "printed", "lawnmower", "cvt", "isotropic", "random", "ours")

COMPARE_MD, COMPARE_PARQUET = "compare.md", "compare.parquet"
RUNS_PARQUET, COMPARE_JSON = "compare_runs.parquet", "compare.json"
OUTPUT_FILES = (COMPARE_MD, COMPARE_PARQUET, RUNS_PARQUET, COMPARE_JSON,
                *(str(figure_path(f, fmt)) for f in (FIG_BANDS, FIG_ETA, FIG_TRAJECTORIES)
                  for fmt in FIGURE_FORMATS))  # fmt: skip


class CompareError(SweepError):
    """A compare that cannot start: a bad policy name or option, seeds, limits, scenario or
    output directory (exit status 2 on the command line; nothing is written)."""


# --------------------------------------------------------------------------- the limits


# the coverage-mode bounds live in `world.limits` (`ours` and the env use them too)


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


MEMORY_KEY = "coverage.memory"
MEMORIES = ("own", "shared")


def check_memory(memory: Sequence[str] | str | None) -> list[str] | None:
    """The memory modes to compare under ("own", "shared", or both: "own,shared"), checked;
    None: the scenario's own `coverage.memory`."""
    if memory is None:
        return None
    names = memory.split(",") if isinstance(memory, str) else list(memory)
    names = [str(n).strip() for n in names]
    bad = [n for n in names if n not in MEMORIES]
    if not names or bad:
        raise CompareError(
            f"--memory: {bad[0] if bad else ''!r} is not a memory mode (allowed: own, shared, "
            "or both: own,shared)"
        )
    if len(set(names)) != len(names):
        raise CompareError(f"--memory: '{names[0]}' is listed twice")
    return names


def row_label(policy: str, memory: str, several: bool) -> str:
    """A table row's name: the policy, with its memory mode when several are compared."""
    return f"{policy} ({memory})" if several else policy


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


STOP_KEY = "simulation.stop_at_covered"
"""Compare ends each run at the largest fraction its table reports (FRACTIONS) unless
--full-duration or --set names this key (docs/compare.md#stopping)."""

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
    full_duration: bool = False,
    memory: Sequence[str] | str | None = None,
) -> tuple[dict[str, Any], Limits, list[str], dict[str, dict[str, Any]]]:
    """Check everything and make the sweep: (sweep mapping, limits, policies, each row's
    scenario mapping as the sweep runs it, keyed by `row_label`). memory: the memory modes
    (`check_memory`; several: one row per policy x mode). Raises CompareError /
    ScenarioError before anything is written."""
    names = check_policies(policies)
    seed_list = check_seeds(seeds)
    mems = check_memory(memory)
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
    if mems is not None and MEMORY_KEY in given:
        raise CompareError(
            f"{MEMORY_KEY} is given twice: in --set and as --memory (name the modes with --memory)"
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
    if mems is not None and len(mems) == 1:
        fixed.append(f'{MEMORY_KEY}="{mems[0]}"')
    if not {"supervisor.transit", "supervisor.transit_speed"} & given:
        # a jump (Sec. V) would move an agent at unbounded speed: the paper's supervisor (and
        # any policy that uses it) sends its agents by simulated transit at the common limit
        fixed += [
            f'supervisor.transit="{TRANSIT}"',
            f"supervisor.transit_speed={limits.max_speed!r}",
        ]
    if not full_duration and STOP_KEY not in given:
        # the table's largest fraction answers the question: a run ends there (or never does)
        fixed.append(f"{STOP_KEY}={max(FRACTIONS)!r}")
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
    several = mems is not None and len(mems) > 1
    if several:
        spec["vary"][MEMORY_KEY] = mems
    plan = make_plan(parse_sweep(spec, "compare"), Path.cwd())
    scenarios: dict[str, dict[str, Any]] = {}
    for cfg, data in zip(plan.configs, plan.scenarios, strict=True):
        name = cfg[POLICY_KEY]
        try:  # every policy's scenario (its options included) validates before any run
            scn = scenario_from_dict(data)
        except ScenarioError as err:
            raise CompareError(f"policy '{name}': {err}") from None
        scenarios[row_label(name, scn.coverage.memory, several)] = data
    return spec, limits, names, scenarios


def _rows(scenarios: dict[str, dict[str, Any]]) -> dict[str, tuple[str, str]]:
    """label -> (policy, memory mode) of each row's scenario."""
    out: dict[str, tuple[str, str]] = {}
    for lab, data in scenarios.items():
        scn = scenario_from_dict(data)
        out[lab] = (scn.policy.name, scn.coverage.memory)
    return out


def _label_runs(runs: Any, scenarios: dict[str, dict[str, Any]]) -> tuple[Any, list[str]]:
    """The per-run table with its `memory` column and, when several memory modes were
    compared, POLICY_KEY holding each row's label ("ours (own)"); and the labels in order."""
    runs = runs.copy()
    labels = list(scenarios)
    mems = {lab: m for lab, (_, m) in _rows(scenarios).items()}
    if MEMORY_KEY in runs:
        runs["memory"] = runs[MEMORY_KEY].astype(str)
        runs[POLICY_KEY] = [
            row_label(str(p), str(m), True)
            for p, m in zip(runs[POLICY_KEY], runs["memory"], strict=True)
        ]
    else:
        runs["memory"] = [mems.get(str(p), "") for p in runs[POLICY_KEY]]
    return runs, labels


def _with_information(table: Any, scenarios: dict[str, dict[str, Any]]) -> Any:
    """The per-row table with `memory` and `information` (`config.registry.information_text`:
    what the policy uses under that memory mode) after the policy's name."""
    from ..config.registry import information_text

    rows = _rows(scenarios)
    labels = [str(x) for x in table["policy"]]
    table.insert(1, "memory", [rows[x][1] for x in labels])
    table.insert(2, "information", [information_text(*rows[x]) for x in labels])
    return table.astype({"memory": "string", "information": "string"})


def _default_bound_for() -> BoundFor:
    from .bound import bound_for

    return bound_for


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
    full_duration: bool = False,
    memory: Sequence[str] | str | None = None,
    figure_format: str = "png",
    dpi: float = 110,
) -> CompareOutcome:
    """Run (or resume) a compare into `out`; see `compare` for the arguments. Raises
    CompareError/ScenarioError for bad input (nothing written) and sweep.SweepInterrupted
    after Ctrl-C (the sweep's tables of the runs done are written, the compare's are not)."""
    if isinstance(bound_for, str) and bound_for != "default":
        raise CompareError(f"bound_for must be a callable, None or 'default', got {bound_for!r}")
    check_workers(workers)
    try:
        check_figure_format(figure_format, dpi)
    except ValueError as err:
        raise CompareError(str(err)) from None
    timeout = check_run_timeout(run_timeout)
    spec, limits, names, scenarios = plan_compare(
        scenario, policies, seeds, overrides, max_speed, max_turn_rate, curve_step, trust_code,
        full_duration, memory,
    )  # fmt: skip
    seed_list = _seed_list(spec)
    bound = _default_bound_for() if isinstance(bound_for, str) else bound_for
    # the trajectory panels read the first seed's result.nc; a remote cluster may not share
    # DIR with this machine, so there those runs are done again here instead
    remote = scheduler is not None and scheduler != "synchronous"
    keep = [seed_list[0]] if figures and out is not None and not remote else []
    with _out_dir(out) as where, contextlib.ExitStack() as held:
        hold_out(where, held)  # a second compare into `where` is refused until this one ends
        sweep_args = {
            "scheduler": scheduler,
            "workers": workers,
            "keep_results": keep,
            "retry_failed": retry_failed,
            "progress": progress,
            "overwrite": overwrite,
            "worker_timeout": WORKER_TIMEOUT_S if worker_timeout is None else worker_timeout,
            "run_timeout": timeout,
            "trust_code": trust_code,
        }
        done = _run_sweep(spec, where, sweep_args)
        # a run stopped at 99 % holds its last covered fraction at the later checkpoints
        labelled, labels = _label_runs(pad_stopped_checkpoints(done.table), scenarios)
        runs, bounds = add_efficiency(labelled, scenarios, bound, trust_code)
        table = _with_information(policy_table(runs, labels, limits), scenarios)
        meta = _meta(scenario, names, seed_list, overrides, limits, done, runs, timeout, bound)
        meta["memory"] = list(dict.fromkeys(str(m) for m in table["memory"]))
        meta["information"] = dict(zip(table["policy"], table["information"], strict=True))
        outcome = CompareOutcome(table, runs, limits, done, meta=meta)
        if out is not None:
            outcome.written = _write_outputs(
                where, outcome, scenarios, bounds, seed_list[0], figures, trust_code,
                (figure_format, dpi),
            )  # fmt: skip
    return outcome


def _run_sweep(spec: dict[str, Any], where: Path, sweep_args: dict[str, Any]) -> SweepOutcome:
    """The compare's sweep into `where` (held by the caller). After Ctrl-C with overwrite, the
    compare that was replaced is gone: so are its tables and figures."""
    try:
        return run_sweep(spec, where, **sweep_args, _locked=True)
    except SweepInterrupted:
        if sweep_args["overwrite"]:
            for name in OUTPUT_FILES:
                (where / name).unlink(missing_ok=True)
        raise


def _meta(
    scenario: str | Path,
    names: list[str],
    seed_list: list[int],
    overrides: Sequence[str],
    limits: Limits,
    done: SweepOutcome,
    runs: Any,
    timeout: float | None,
    bound: BoundFor | None,
) -> dict[str, Any]:
    """compare.json: what was compared, the limits, the account, the bound and the errors."""
    failed = runs[runs["status"] == "failed"]
    return {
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
    style: tuple[str, float] = ("png", 110),
) -> list[Path]:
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
            fmt=style[0],
            dpi=style[1],
        )
    meta["figures"] = [p.name for p in written]
    p = out / COMPARE_PARQUET
    write_atomic(p, lambda tmp: outcome.table.to_parquet(tmp, index=False))
    written.append(p)
    p = out / RUNS_PARQUET
    write_atomic(p, lambda tmp: outcome.runs.to_parquet(tmp, index=False))
    written.append(p)
    p = out / COMPARE_JSON
    write_atomic(p, json.dumps(meta, indent=2, default=str) + "\n")
    written.append(p)
    p = out / COMPARE_MD
    write_atomic(p, markdown(outcome.table, meta, outcome.runs))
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
    full_duration: bool = False,
    memory: Sequence[str] | str | None = None,
    figure_format: str = "png",
    dpi: float = 110,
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
    "module:Class" (or a learned model) may be imported and run (refused otherwise);
    full_duration: run every run to the scenario's duration (default: a run ends when its
    covered fraction reaches 99 %, the largest fraction tabled; docs/compare.md#stopping);
    memory: the memory modes ("own", "shared" or "own,shared": one row per policy x mode;
    None: the scenario's `coverage.memory`). Each row says its memory and the information
    its policy uses (`config.registry.information_text`). figure_format, dpi: the figures'
    file format (png, pdf or svg) and resolution (default PNG at 110 dpi).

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
        full_duration,
        memory,
        figure_format=figure_format,
        dpi=dpi,
    )
    table: pd.DataFrame = outcome.table
    table.attrs["compare"] = {k: v for k, v in outcome.meta.items() if k != "figures"}
    return table


__all__ = [
    "DEFAULT_POLICIES",
    "MEMORIES",
    "MEMORY_KEY",
    "OUTPUT_FILES",
    "STOP_KEY",
    "TRANSIT",
    "CompareError",
    "CompareOutcome",
    "check_memory",
    "check_policies",
    "check_seeds",
    "common_limits",
    "compare",
    "plan_compare",
    "row_label",
    "run_compare",
]
