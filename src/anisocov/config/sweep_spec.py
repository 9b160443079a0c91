"""The sweep file: its schema (pydantic), parsing and validation (docs/sweeps.md).

A sweep file names a base scenario, fixed overrides, the parameters to vary (lists or ranges,
combined as a full grid or zipped) and the seeds; every key it varies is checked against the
scenario schema before anything runs.
"""

from __future__ import annotations

import difflib
import itertools
import json
import math
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_serializer,
    field_validator,
)

from .loading import parse_override, split_key
from .scenario import Scenario
from .sections import PolicyConfig, ScenarioError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


class SweepError(ScenarioError):
    """A sweep that cannot be started: bad sweep file, output directory or scheduler."""


MAX_RUNS = 100_000
"""Runs per sweep allowed unless the sweep file raises it (`max_runs`): the plan, its records
and its table grow with the runs (10**6 seeds wrote a 68 MB sweep.json)."""


# ------------------------------------------------------------------------------ the sweep file


def is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _sig(x: float) -> float:
    """x rounded to 12 significant digits: 0.1 + 2 * 0.1 -> 0.3, not 0.30000000000000004."""
    return float(f"{x:.12g}")


def _too_many(where: str, n: int, limit: int, what: str = "values") -> ValueError:
    return ValueError(
        f"{where}: {n:,} {what}, more than the max_runs = {limit:,} runs a sweep may plan "
        "(set max_runs in the sweep file to allow more)"
    )


def _range_values(
    where: str, table: dict[str, Any], count_key: str, limit: int = MAX_RUNS
) -> tuple[Any, ...]:
    """{start, stop, num} (linspace, both ends) or {start, stop, step} (stop excluded); at most
    `limit` values (counted before any is made)."""
    forms = {"num": ("start", "stop", "num"), "step": ("start", "stop", "step")}
    allowed = forms[count_key]
    for k in table:
        if k not in allowed:
            guess = difflib.get_close_matches(str(k), [*allowed, "num", "step"], n=1)
            hint = f"; did you mean '{guess[0]}'?" if guess else ""
            raise ValueError(
                f"{where}: unknown key '{k}'{hint} (a range is {{ start, stop, num }} or "
                "{ start, stop, step })"
            )
    for k in allowed:
        if k not in table:
            raise ValueError(f"{where}: the range needs '{k}' (got keys {', '.join(table)})")
        if not is_number(table[k]) or not math.isfinite(table[k]):
            raise ValueError(f"{where}.{k}: must be a finite number, got {table[k]!r}")
    start, stop = table["start"], table["stop"]
    if count_key == "num":
        num = table["num"]
        if not isinstance(num, int) or num < 1:
            raise ValueError(f"{where}.num: must be an integer >= 1, got {num!r}")
        if num > limit:
            raise _too_many(where, num, limit)
        if num == 1:
            return (_sig(float(start)),)
        return tuple(_sig(start + (stop - start) * k / (num - 1)) for k in range(num))
    step = table["step"]
    if step == 0:
        raise ValueError(f"{where}.step: must not be 0")
    if all(isinstance(table[k], int) for k in allowed):
        whole = range(start, stop, step)
        if len(whole) > limit:
            raise _too_many(where, len(whole), limit)
        values: tuple[Any, ...] = tuple(whole)
    else:
        n = (stop - start) / step - 1e-9
        if not n <= limit:
            raise _too_many(where, math.ceil(n) if math.isfinite(n) else 0, limit)
        values = tuple(_sig(start + k * step) for k in range(max(0, math.ceil(n))))
    if not values:
        raise ValueError(
            f"{where}: the range start = {start}, stop = {stop}, step = {step} is empty "
            "(stop is excluded)"
        )
    return values


def _identity(value: Any) -> Any:
    """A hashable stand-in that is equal exactly when the values are (1 == 1.0 == True, as
    `==`): the value itself, or canonical JSON for lists and tables."""
    try:
        hash(value)
    except TypeError:
        return ("json", json.dumps(value, sort_keys=True, default=str))
    return value


def _first_repeat(values: Iterable[Any]) -> Any | None:
    """The first value listed twice (in one pass), or None."""
    seen = set()
    for v in values:
        key = _identity(v)
        if key in seen:
            return v
        seen.add(key)
    return None


def _values(where: str, raw: Any, limit: int = MAX_RUNS) -> tuple[Any, ...]:
    """The values of one varied key: a non-empty list, or a range table."""
    if isinstance(raw, list):
        if not raw:
            raise ValueError(f"{where}: empty list; give at least one value")
        if len(raw) > limit:
            raise _too_many(where, len(raw), limit)
        twice = _first_repeat(raw)
        if twice is not None:
            raise ValueError(f"{where}: the value {twice!r} is listed twice")
        return tuple(raw)
    if isinstance(raw, dict):
        return _range_values(where, raw, "step" if "step" in raw else "num", limit)
    raise ValueError(
        f"{where}: must be a list of values or a range {{ start, stop, num }} / "
        f"{{ start, stop, step }}, got {raw!r}"
    )


def _model_of(ann: Any) -> type[BaseModel] | None:
    return ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None


def _check_policy_option(name: str, option: str, where: str) -> None:
    """`policy.<name>.<option>`: an option of a policy's `[policy.<name>]` table (a user
    policy's options are known once it is imported, with trust: not checked here)."""
    from .registry import BUILTIN, PolicyError, check_name, is_code

    try:
        check_name(name)
    except PolicyError as err:
        raise ValueError(f"{where}: policy.{name}: {err}") from None
    if is_code(name):
        return
    fields = sorted(BUILTIN[name].options.model_fields)
    if option not in fields:
        guess = difflib.get_close_matches(option, fields, n=1)
        hint = f"; did you mean '{guess[0]}'?" if guess else ""
        raise ValueError(
            f"{where}: policy '{name}' has no option '{option}'{hint} "
            f"(its options: {', '.join(fields) or 'none'})"
        )


def check_scenario_key(dotted: str, where: str) -> None:
    """Check that a dotted key names one value of a scenario (`coverage.k_u`), with a
    did-you-mean suggestion when it does not. Raises ValueError."""
    keys = split_key(dotted)
    if not all(keys):
        raise ValueError(f"{where}: empty key in '{dotted}'")
    model: type[BaseModel] = Scenario
    for depth, k in enumerate(keys):
        path = ".".join(keys[: depth + 1])
        fields = model.model_fields
        if k not in fields and model is PolicyConfig and depth == len(keys) - 2:
            _check_policy_option(k, keys[-1], where)
            return
        if k not in fields:
            allowed = sorted(fields)
            guess = difflib.get_close_matches(k.lower(), allowed, n=1)
            hint = f"; did you mean '{guess[0]}'?" if guess else ""
            raise ValueError(
                f"{where}: unknown scenario key '{path}'{hint} (allowed here: {', '.join(allowed)})"
            )
        sub = _model_of(fields[k].annotation)
        last = depth == len(keys) - 1
        if sub is None and not last:
            raise ValueError(f"{where}: '{path}' is a value, not a section")
        if sub is not None and last:
            raise ValueError(
                f"{where}: '{path}' is a section; name one of its keys "
                f"({', '.join(sorted(sub.model_fields))})"
            )
        if sub is not None:
            model = sub
    if keys == ["seed"]:
        raise ValueError(f"{where}: vary the seed with the `seeds` key, not 'seed'")


def _limit(info: ValidationInfo) -> int:
    """max_runs of the file being validated (validated before `seeds` and `vary`)."""
    limit = info.data.get("max_runs", MAX_RUNS)
    return limit if isinstance(limit, int) else MAX_RUNS


def _seed_range(v: dict[str, Any], limit: int) -> range:
    for k in v:
        if k not in ("start", "stop", "step"):
            guess = difflib.get_close_matches(str(k), ["start", "stop", "step"], n=1)
            hint = f"; did you mean '{guess[0]}'?" if guess else ""
            raise ValueError(
                f"seeds: unknown key '{k}'{hint} (a seed range is "
                "{ start, stop, step }, stop excluded)"
            )
    bad = [k for k, x in v.items() if not isinstance(x, int) or isinstance(x, bool)]
    if bad or "stop" not in v:
        raise ValueError(
            f"seeds: a range needs integer start (default 0), stop and step (default 1), got {v!r}"
        )
    if v.get("step", 1) < 1:
        raise ValueError(f"seeds.step: must be >= 1, got {v['step']}")
    if v.get("start", 0) < 0:
        raise ValueError(f"seeds: every seed must be an integer >= 0, got start = {v['start']}")
    seeds = range(v.get("start", 0), v["stop"], v.get("step", 1))  # never materialised here
    if not seeds:
        raise ValueError("seeds: the range is empty (stop is excluded)")
    if len(seeds) > limit:
        raise _too_many("seeds", len(seeds), limit, "seeds")
    return seeds


class SweepSpec(BaseModel):
    """A sweep file, validated. `vary` maps dotted scenario keys to their values (ranges are
    expanded); `seeds` is a tuple, or a `range` for a seed range (never expanded here)."""

    model_config = ConfigDict(
        extra="forbid",
        frozen=True,
        strict=True,
        populate_by_name=True,
        arbitrary_types_allowed=True,  # range
    )

    name: str = Field("", description="used in report titles")
    description: str = ""
    base: str = Field("paper", description="built-in scenario name or file (relative to here)")
    fixed: tuple[str, ...] = Field((), alias="set", description="key=value overrides, all runs")
    max_runs: int = Field(
        MAX_RUNS, ge=1, le=10**9, description="runs the sweep may plan (configurations x seeds)"
    )
    seeds: tuple[int, ...] | range = Field((0,), description="a list, or { start, stop[, step] }")
    mode: Literal["grid", "zip"] = "grid"
    vary: dict[str, tuple[Any, ...]] = Field(default_factory=dict)
    curve_step: float = Field(1.0, gt=0, description="sampling step of curves.parquet [s]")

    @field_validator("fixed", mode="before")
    @classmethod
    def _fixed(cls, v: Any) -> tuple[str, ...]:
        if not isinstance(v, list | tuple) or not all(isinstance(x, str) for x in v):
            raise ValueError(f'set: must be a list of "key=value" strings, got {v!r}')
        for item in v:
            if "=" not in item:
                raise ValueError(f"set: expected key=value (e.g. coverage.k_u=1.0), got '{item}'")
            check_scenario_key(item.split("=", 1)[0].strip(), f"set '{item}'")
        return tuple(v)

    @field_validator("seeds", mode="before")
    @classmethod
    def _seeds(cls, v: Any, info: ValidationInfo) -> tuple[int, ...] | range:
        if isinstance(v, range):
            v = {"start": v.start, "stop": v.stop, "step": v.step}
        if isinstance(v, dict):
            return _seed_range(v, _limit(info))
        if not isinstance(v, list | tuple) or not v:
            raise ValueError(f"seeds: must be a non-empty list of integers or a range, got {v!r}")
        if len(v) > _limit(info):
            raise _too_many("seeds", len(v), _limit(info), "seeds")
        for s in v:
            if not isinstance(s, int) or isinstance(s, bool) or s < 0:
                raise ValueError(f"seeds: every seed must be an integer >= 0, got {s!r}")
        twice = _first_repeat(v)
        if twice is not None:
            raise ValueError(f"seeds: seed {twice} is listed twice")
        return tuple(v)

    @field_serializer("seeds")
    def _dump_seeds(self, v: tuple[int, ...] | range) -> Any:
        if isinstance(v, range):
            return {"start": v.start, "stop": v.stop, "step": v.step}
        return list(v)

    @field_validator("vary", mode="before")
    @classmethod
    def _vary(cls, v: Any, info: ValidationInfo) -> dict[str, tuple[Any, ...]]:
        if not isinstance(v, dict):
            raise ValueError(f"vary: must be a table of key = values, got {v!r}")
        out = {}
        for key, raw in v.items():
            check_scenario_key(key, f"vary '{key}'")
            out[key] = _values(f"vary.'{key}'", raw, _limit(info))
        return out

    @property
    def keys(self) -> list[str]:
        """The varied dotted keys, in file order."""
        return list(self.vary)

    @property
    def n_configurations(self) -> int:
        """How many configurations `configurations()` gives (counted, not made)."""
        lengths = [len(v) for v in self.vary.values()]
        if self.mode == "zip":
            return min(lengths, default=1)
        return math.prod(lengths)

    @property
    def n_runs(self) -> int:
        """Configurations x seeds, counted."""
        return self.n_configurations * len(self.seeds)

    def configurations(self) -> list[dict[str, Any]]:
        """Every configuration: {dotted key: value}, grid in file order (last key fastest)."""
        if not self.vary:
            return [{}]
        keys = self.keys
        columns = [self.vary[k] for k in keys]
        rows: Iterator[tuple[Any, ...]] = (
            zip(*columns, strict=True) if self.mode == "zip" else itertools.product(*columns)
        )
        return [dict(zip(keys, r, strict=True)) for r in rows]


def check_run_count(spec: SweepSpec, source: str = "sweep") -> None:
    """Refuse a sweep that plans more than its max_runs runs (before any is planned)."""
    n = spec.n_runs
    if n > spec.max_runs:
        raise SweepError(
            f"{source}: the sweep plans {n:,} runs ({spec.n_configurations:,} configurations x "
            f"{len(spec.seeds):,} seeds); at most max_runs = {spec.max_runs:,} are allowed (set "
            "max_runs in the sweep file to allow more)"
        )


def _spec_error(err: ValidationError, source: str) -> SweepError:
    lines = []
    allowed = sorted(f.alias or n for n, f in SweepSpec.model_fields.items())
    for e in err.errors()[:5]:
        loc = ".".join(str(p) for p in e["loc"])
        if e["type"] == "extra_forbidden":
            key = str(e["loc"][-1])
            guess = difflib.get_close_matches(key.lower(), allowed, n=1)
            hint = f"; did you mean '{guess[0]}'?" if guess else ""
            lines.append(f"unknown key '{loc}'{hint} (allowed here: {', '.join(allowed)})")
            continue
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "value_error" or msg.startswith(loc):
            lines.append(msg)
        else:
            lines.append(f"{loc}: {msg} (got {e.get('input')!r})")
    return SweepError(f"{source}: " + "; ".join(lines))


def parse_sweep(data: dict[str, Any], source: str = "sweep") -> SweepSpec:
    """Validate the mapping of a sweep file; raises SweepError with one message."""
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as err:
        raise _spec_error(err, source) from None
    if spec.mode == "zip":
        lengths = {k: len(v) for k, v in spec.vary.items()}
        if len(set(lengths.values())) > 1:
            shown = ", ".join(f"{k}: {n}" for k, n in lengths.items())
            raise SweepError(f'{source}: mode = "zip" needs lists of equal length, got {shown}')
    check_run_count(spec, source)
    fixed = {".".join(parse_override(s)[0]) for s in spec.fixed}
    both = [k for k in spec.keys if ".".join(split_key(k)) in fixed]
    if both:
        raise SweepError(f"{source}: '{both[0]}' is both fixed in `set` and varied in `vary`")
    configs = spec.configurations()
    first: dict[Any, int] = {}
    for b, cfg in enumerate(configs):
        a = first.setdefault(tuple(_identity(v) for v in cfg.values()), b)
        if a != b:
            raise SweepError(f"{source}: configurations {a} and {b} are the same: {configs[a]}")
    return spec


def load_sweep(path: str | Path) -> tuple[SweepSpec, Path]:
    """Read and validate a sweep file; returns the spec and the directory it lies in."""
    from .inputs import InputError, read_bounded
    from .sections import MAX_SCENARIO_BYTES

    p = Path(path)
    try:  # a regular file only (a FIFO would block, a device never end), and not too large
        raw = read_bounded(p, MAX_SCENARIO_BYTES, f"sweep file '{path}'", "16 MiB")
        data = tomllib.loads(raw.decode("utf-8"))
    except InputError as err:
        raise SweepError(str(err)) from None
    except tomllib.TOMLDecodeError as err:
        raise SweepError(f"{path}: not valid TOML: {err}") from None
    except (UnicodeDecodeError, RecursionError) as err:
        raise SweepError(f"{path}: cannot be read: {type(err).__name__}: {err}") from None
    return parse_sweep(data, str(path)), p.parent
