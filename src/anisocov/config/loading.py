"""Loading scenarios: files and built-in names, TOML, `--set` overrides, and one-message errors.

A file is read as a bounded input (a regular file of at most `MAX_SCENARIO_BYTES`,
`inputs.open_regular`), parsed as TOML, overridden with dotted keys (``coverage.k_u=1.0``) and
validated into a `scenario.Scenario`: unknown keys are refused with a "did you mean", and
out-of-range values name the field, the value and the allowed range, all in one message
(`ScenarioError`).
"""

from __future__ import annotations

import copy
import difflib
import math
import sys
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from .scenario import Scenario
from .sections import MAX_SCENARIO_BYTES, ScenarioError, short_repr

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

# ----------------------------------------------------------------------------- loading


_MAX_ERRORS = 5  # a message lists this many problems, then says how many more there are


def _loc_str(loc: tuple[Any, ...] | list[Any]) -> str:
    """A location as a dotted path: ('agents', 'poses', 0, 2) -> 'agents.poses[0][2]'.

    Keys that are not plain words are quoted (so the path stays on one line)."""
    out = ""
    for p in loc:
        if isinstance(p, int):
            out += f"[{p}]"
            continue
        s = str(p)
        key = s if s and all(c.isalnum() or c in "_-" for c in s) and s.isascii() else repr(s)
        out += f".{key}" if out else key
    return out


def _submodel(ann: Any) -> type[BaseModel] | None:
    """The model class inside an annotation (`CoverageConfig`, `tuple[Obstacle, ...]`), if any."""
    try:
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            return ann
    except TypeError:  # parametrised generics such as tuple[float, ...]
        pass
    for arg in getattr(ann, "__args__", ()):
        model = _submodel(arg)
        if model is not None:
            return model
    return None


def _format_error(err: ValidationError) -> str:
    lines = []
    errors = err.errors()
    for e in errors[:_MAX_ERRORS]:
        loc_t = tuple(e["loc"])
        got = e.get("input")
        if e["type"] == "extra_forbidden":
            lines.append(_unknown_key_message(loc_t, got))
            continue
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "missing" and loc_t and isinstance(loc_t[-1], int):
            shown = short_repr(got)
            loc_t, msg = loc_t[:-1], f"too few items, [{loc_t[-1]}] is missing (got {shown})"
        elif e["type"] == "missing":
            msg = "required key is missing"
        loc = _loc_str(loc_t)
        # model validators already name their fields ("domain.width = 15.0 must ...")
        where = f"{loc}: " if loc and not msg.startswith(loc) else ""
        if e["type"] in ("value_error", "missing"):
            shown = ""  # the message says it, or the input is the enclosing table
        else:
            shown = " (got a table)" if isinstance(got, dict) else f" (got {short_repr(got)})"
        lines.append(f"{where}{msg}{shown}")
    if len(errors) > _MAX_ERRORS:
        lines.append(f"and {len(errors) - _MAX_ERRORS} more problems")
    return " ".join("; ".join(lines).splitlines())


def _unknown_key_message(loc: tuple[Any, ...], value: Any = None) -> str:
    model: type[BaseModel] | None = Scenario
    for p in loc[:-1]:
        if isinstance(p, int) or model is None:
            continue
        fld = model.model_fields.get(str(p))
        model = _submodel(fld.annotation) if fld is not None else None
    allowed = sorted(model.model_fields) if model is not None else []
    by_lower = {a.lower(): a for a in allowed}
    guess = difflib.get_close_matches(str(loc[-1]).lower(), list(by_lower), n=1)
    hint = f"; did you mean '{by_lower[guess[0]]}'?" if guess else ""
    what = "section" if len(loc) == 1 and isinstance(value, dict) else "key"
    return f"unknown {what} '{_loc_str(loc)}'{hint} (allowed here: {', '.join(allowed)})"


def _check_finite(data: Any, path: tuple[Any, ...] = ()) -> None:
    if isinstance(data, float) and not math.isfinite(data):
        raise ScenarioError(f"{_loc_str(path) or 'value'}: must be a finite number, got {data}")
    if isinstance(data, dict):
        for k, v in data.items():
            _check_finite(v, (*path, k))
    if isinstance(data, list | tuple):
        for k, v in enumerate(data):
            _check_finite(v, (*path, k))


def _check_scalar_types(data: Any, ann: Any, path: tuple[Any, ...] = ()) -> None:
    """Reject what pydantic would silently convert: `true` or "6.0" for a number, 1 or "yes"
    for a boolean. Walks `data` along the annotation `ann`; everything else is left to pydantic."""
    args: tuple[Any, ...] = getattr(ann, "__args__", ())
    if type(None) in args:  # `float | None`
        ann = next((a for a in args if a is not type(None)), ann)
        args = getattr(ann, "__args__", ())
    if ann in (int, float) and isinstance(data, bool | str):
        kind = "an integer" if ann is int else "a number"
        raise ScenarioError(f"{_loc_str(path)}: must be {kind}, got {short_repr(data)}")
    if ann is bool and not isinstance(data, bool):
        raise ScenarioError(f"{_loc_str(path)}: must be true or false, got {short_repr(data)}")
    model = _submodel(ann) if not args else None
    if model is not None and isinstance(data, dict):
        for k, v in data.items():
            fld = model.model_fields.get(k) if isinstance(k, str) else None
            if fld is not None:
                _check_scalar_types(v, fld.annotation, (*path, k))
    elif getattr(ann, "__origin__", None) is tuple and isinstance(data, list | tuple):
        items = [args[0]] * len(data) if len(args) == 2 and args[1] is Ellipsis else list(args)
        for k, (v, a) in enumerate(zip(data, items, strict=False)):
            _check_scalar_types(v, a, (*path, k))


def _overflowing_section(data: dict[str, Any]) -> str:
    """The section whose own validation overflows (a value so large that arithmetic fails)."""
    for key, value in data.items():
        fld = Scenario.model_fields.get(key) if isinstance(key, str) else None
        model = _submodel(fld.annotation) if fld is not None else None
        if model is None or not isinstance(value, dict):
            continue
        try:
            model.model_validate(value)
        except ArithmeticError:
            return key
        except ValidationError:
            continue
    return "scenario"


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Validate a nested mapping into a Scenario; raises ScenarioError with one message."""
    _check_finite(data)
    _check_scalar_types(data, Scenario)
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_format_error(err)) from None
    except ArithmeticError as err:  # e.g. round(inf) for a huge domain.width / domain.cell
        where = _overflowing_section(data) if isinstance(data, dict) else "scenario"
        shown = f" (got {short_repr(data[where])})" if where != "scenario" else ""
        raise ScenarioError(
            f"{where}: values too large or too small to check ({err}){shown}; "
            "use numbers of a physical size"
        ) from None


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with the package."""
    files = resources.files("anisocov") / "scenarios"
    return sorted(p.name.removesuffix(".toml") for p in files.iterdir() if p.name.endswith(".toml"))


def read_scenario_dict(source: str | Path) -> dict[str, Any]:
    """Raw mapping of a scenario file, or of a built-in scenario given by name."""
    path = Path(source)
    if path.suffix != ".toml" and not path.exists():
        name = str(source)
        if name not in builtin_names():
            raise ScenarioError(
                f"no scenario file '{source}' and no built-in scenario of that name "
                f"(built-in: {', '.join(builtin_names())})"
            )
        text = (resources.files("anisocov") / "scenarios" / f"{name}.toml").read_text()
    else:
        text = _read_text(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{source}: not valid TOML: {err}") from None
    except RecursionError:  # arrays or inline tables nested hundreds of levels deep
        raise ScenarioError(
            f"{source}: not valid TOML: arrays or tables nested too deeply for the TOML reader"
        ) from None
    if path.is_file():
        data.setdefault("name", path.stem)  # not "paper": a file names its own runs
        _resolve_geojson(data, path.parent)
    else:
        _resolve_geojson(data, Path(str(resources.files("anisocov") / "scenarios")))
    return data


def _resolve_geojson(data: dict[str, Any], base: Path) -> None:
    """A relative `domain.geojson` is read from the scenario file's directory (a built-in's:
    the package's scenarios directory): it is rewritten as that path."""
    dom = data.get("domain")
    if isinstance(dom, dict) and isinstance(dom.get("geojson"), str):
        p = Path(dom["geojson"])
        if not p.is_absolute():
            dom["geojson"] = str(base / p)


def _read_text(path: Path) -> str:
    """A scenario file's text; ScenarioError for a missing, unreadable, non-regular (FIFO,
    device), oversized (MAX_SCENARIO_BYTES) or non-UTF-8 file. Nothing but a regular file is
    read, and never more than MAX_SCENARIO_BYTES + 1 bytes of it."""
    from .inputs import InputError, open_regular

    if path.is_dir():
        raise ScenarioError(f"'{path}' is a directory, not a scenario file")
    what = f"scenario file '{path}'"
    try:
        with open_regular(path, what) as (f, size):
            raw = f.read(MAX_SCENARIO_BYTES + 1) if size <= MAX_SCENARIO_BYTES else b""
    except InputError as err:
        raise ScenarioError(str(err)) from None
    except OSError as err:
        raise ScenarioError(f"cannot read {what}: {err.strerror}") from None
    if size > MAX_SCENARIO_BYTES or len(raw) > MAX_SCENARIO_BYTES:
        shown = f"{size:,}" if size > MAX_SCENARIO_BYTES else f"more than {MAX_SCENARIO_BYTES:,}"
        raise ScenarioError(
            f"{what} has {shown} bytes; a scenario file may have at most "
            f"{MAX_SCENARIO_BYTES:,} (give large geometry as domain.geojson, large maps as "
            "priority.file)"
        )
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        line = raw.count(b"\n", 0, err.start) + 1
        raise ScenarioError(
            f"{path}: not UTF-8 text (byte 0x{raw[err.start]:02x} on line {line}); "
            "save the scenario file as UTF-8"
        ) from None


def split_key(dotted: str) -> list[str]:
    """'coverage.k_u' -> ['coverage', 'k_u'] (the one home of dotted-key resolution: --set,
    sweep axes and their checks); an empty part stays '' for the caller to refuse."""
    return [k.strip() for k in dotted.strip().split(".")]


def parse_override(item: str) -> tuple[list[str], Any]:
    """`key.sub=value` -> (['key', 'sub'], value), the value parsed as TOML (else a string)."""
    if "=" not in item:
        raise ScenarioError(f"--set expects key=value (e.g. coverage.k_u=1.0), got '{item}'")
    key, raw = item.split("=", 1)
    keys = split_key(key)
    if not all(keys):
        raise ScenarioError(f"--set: empty key in '{item}'")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return keys, value


def set_dotted(
    data: dict[str, Any], keys: list[str], value: Any, context: str, suffix: str = ""
) -> None:
    """data[k1][k2]...[kn] = value, creating sections; a non-table on the way is an error
    `"{context}: '{k}' is not a section{suffix}"`."""
    node = data
    for k in keys[:-1]:
        child = node.setdefault(k, {})
        if not isinstance(child, dict):
            raise ScenarioError(f"{context}: '{k}' is not a section{suffix}")
        node = child
    node[keys[-1]] = value


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """A copy of `data` with each `key=value` override applied."""
    out = copy.deepcopy(data)
    for item in overrides:
        keys, value = parse_override(item)
        set_dotted(out, keys, value, f"--set {item}")
    return out


def load_scenario(source: str | Path = "paper", overrides: list[str] | None = None) -> Scenario:
    """Load, override and validate a scenario file or built-in name."""
    return scenario_from_dict(apply_overrides(read_scenario_dict(source), overrides or []))
