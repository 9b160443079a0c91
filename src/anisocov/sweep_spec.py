"""The sweep file: its schema (pydantic), parsing and validation (docs/sweeps.md).

A sweep file names a base scenario, fixed overrides, the parameters to vary (lists or ranges,
combined as a full grid or zipped) and the seeds; every key it varies is checked against the
scenario schema before anything runs.
"""

from __future__ import annotations

import difflib
import itertools
import math
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .scenario import (
    Scenario,
    ScenarioError,
    parse_override,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


class SweepError(ScenarioError):
    """A sweep that cannot be started: bad sweep file, output directory or scheduler."""


# ------------------------------------------------------------------------------ the sweep file


def _number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _sig(x: float) -> float:
    """x rounded to 12 significant digits: 0.1 + 2 * 0.1 -> 0.3, not 0.30000000000000004."""
    return float(f"{x:.12g}")


def _range_values(where: str, table: dict[str, Any], count_key: str) -> tuple[Any, ...]:
    """{start, stop, num} (linspace, both ends) or {start, stop, step} (stop excluded)."""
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
        if not _number(table[k]) or not math.isfinite(table[k]):
            raise ValueError(f"{where}.{k}: must be a finite number, got {table[k]!r}")
    start, stop = table["start"], table["stop"]
    if count_key == "num":
        num = table["num"]
        if not isinstance(num, int) or num < 1:
            raise ValueError(f"{where}.num: must be an integer >= 1, got {num!r}")
        if num == 1:
            return (_sig(float(start)),)
        return tuple(_sig(start + (stop - start) * k / (num - 1)) for k in range(num))
    step = table["step"]
    if step == 0:
        raise ValueError(f"{where}.step: must not be 0")
    if all(isinstance(table[k], int) for k in allowed):
        values: tuple[Any, ...] = tuple(range(start, stop, step))
    else:
        n = math.ceil((stop - start) / step - 1e-9)
        values = tuple(_sig(start + k * step) for k in range(max(0, n)))
    if not values:
        raise ValueError(
            f"{where}: the range start = {start}, stop = {stop}, step = {step} is empty "
            "(stop is excluded)"
        )
    return values


def _values(where: str, raw: Any) -> tuple[Any, ...]:
    """The values of one varied key: a non-empty list, or a range table."""
    if isinstance(raw, list):
        if not raw:
            raise ValueError(f"{where}: empty list; give at least one value")
        for a, b in itertools.combinations(range(len(raw)), 2):
            if raw[a] == raw[b]:
                raise ValueError(f"{where}: the value {raw[a]!r} is listed twice")
        return tuple(raw)
    if isinstance(raw, dict):
        return _range_values(where, raw, "step" if "step" in raw else "num")
    raise ValueError(
        f"{where}: must be a list of values or a range {{ start, stop, num }} / "
        f"{{ start, stop, step }}, got {raw!r}"
    )


def _model_of(ann: Any) -> type[BaseModel] | None:
    return ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None


def check_scenario_key(dotted: str, where: str) -> None:
    """Check that a dotted key names one value of a scenario (`coverage.k_u`), with a
    did-you-mean suggestion when it does not. Raises ValueError."""
    keys = [k.strip() for k in dotted.split(".")]
    if not all(keys):
        raise ValueError(f"{where}: empty key in '{dotted}'")
    model: type[BaseModel] = Scenario
    for depth, k in enumerate(keys):
        path = ".".join(keys[: depth + 1])
        fields = model.model_fields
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


class SweepSpec(BaseModel):
    """A sweep file, validated. `vary` maps dotted scenario keys to their values (ranges are
    expanded); `seeds` is the expanded list."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, populate_by_name=True)

    name: str = Field("", description="used in report titles")
    description: str = ""
    base: str = Field("paper", description="built-in scenario name or file (relative to here)")
    fixed: tuple[str, ...] = Field((), alias="set", description="key=value overrides, all runs")
    seeds: tuple[int, ...] = Field((0,), description="a list, or { start, stop[, step] }")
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
    def _seeds(cls, v: Any) -> tuple[int, ...]:
        if isinstance(v, dict):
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
                    f"seeds: a range needs integer start (default 0), stop and step "
                    f"(default 1), got {v!r}"
                )
            if v.get("step", 1) < 1:
                raise ValueError(f"seeds.step: must be >= 1, got {v['step']}")
            v = list(range(v.get("start", 0), v["stop"], v.get("step", 1)))
            if not v:
                raise ValueError("seeds: the range is empty (stop is excluded)")
        if not isinstance(v, list | tuple) or not v:
            raise ValueError(f"seeds: must be a non-empty list of integers or a range, got {v!r}")
        for s in v:
            if not isinstance(s, int) or isinstance(s, bool) or s < 0:
                raise ValueError(f"seeds: every seed must be an integer >= 0, got {s!r}")
        if len(set(v)) != len(v):
            twice = next(s for s in v if list(v).count(s) > 1)
            raise ValueError(f"seeds: seed {twice} is listed twice")
        return tuple(v)

    @field_validator("vary", mode="before")
    @classmethod
    def _vary(cls, v: Any) -> dict[str, tuple[Any, ...]]:
        if not isinstance(v, dict):
            raise ValueError(f"vary: must be a table of key = values, got {v!r}")
        out = {}
        for key, raw in v.items():
            check_scenario_key(key, f"vary '{key}'")
            out[key] = _values(f"vary.'{key}'", raw)
        return out

    @property
    def keys(self) -> list[str]:
        """The varied dotted keys, in file order."""
        return list(self.vary)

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
    fixed = {".".join(parse_override(s)[0]) for s in spec.fixed}
    both = [k for k in spec.keys if ".".join(x.strip() for x in k.split(".")) in fixed]
    if both:
        raise SweepError(f"{source}: '{both[0]}' is both fixed in `set` and varied in `vary`")
    configs = spec.configurations()
    for a, b in itertools.combinations(range(len(configs)), 2):
        if configs[a] == configs[b]:
            raise SweepError(f"{source}: configurations {a} and {b} are the same: {configs[a]}")
    return spec


def load_sweep(path: str | Path) -> tuple[SweepSpec, Path]:
    """Read and validate a sweep file; returns the spec and the directory it lies in."""
    p = Path(path)
    if not p.is_file():
        raise SweepError(f"sweep file '{path}' does not exist")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise SweepError(f"{path}: not valid TOML: {err}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise SweepError(f"{path}: cannot be read: {err}") from None
    return parse_sweep(data, str(path)), p.parent
