"""Policies: the controllers the loop hosts (see `base` for the interface).

Built in, by name (`[policy] name = ...` in a scenario, `--policies` of `anisocov compare`):

- `paper`: the paper's local law (19) with the switching of Theorem 2 and the Sec. V supervisor;
- `printed`: the same with the printed sign of (19) (docs/errata.md);
- `lawnmower`, `cvt`, `isotropic`, `random`: baselines (docs/baselines.md);
- `ours`: a policy of anisocov's own design that keeps the paper's locality
  (docs/baselines/ours.md);
- `learned`: a model trained in the learning env, `[policy.learned] model = ...` (docs/rl.md).

A policy of your own is named by its import path, `"package.module:ClassName"`: a subclass of
`base.Policy`, optionally with an `Options` pydantic model for its `[policy.<name>]` table.
This module imports no policy until one is asked for, so loading a scenario stays cheap.
"""

from __future__ import annotations

import difflib
import importlib
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel, ConfigDict, ValidationError

if TYPE_CHECKING:
    from .base import Policy, PolicyContext

BUILTIN: dict[str, tuple[str, str, str]] = {
    "paper": ("paper", "PaperPolicy", "law (19) + switching (Thm 2) + supervisor (Sec. V)"),
    "printed": ("paper", "PrintedPolicy", "the paper's law with the printed sign of (19)"),
    "lawnmower": ("lawnmower", "LawnmowerPolicy", "boustrophedon strips, one per agent"),
    "cvt": ("cvt", "CvtPolicy", "Lloyd/Voronoi on the uncovered density (Cortes et al. 2004)"),
    "isotropic": ("isotropic", "IsotropicPolicy", "Hussein-Stipanovic, disc footprint"),
    "random": ("random_walk", "RandomPolicy", "random headings, bounce off walls (a floor)"),
    "ours": ("ours", "OursPolicy", "anisocov's own: the paper's locality and safety, tuned"),
    "learned": ("learned", "LearnedPolicy", "a model trained in the learning env (docs/rl.md)"),
}
"""name -> (module under anisocov.policies, class, one-line description)."""


class PolicyError(ValueError):
    """An unknown policy name or a bad option; the message says what is allowed."""


class NoOptions(BaseModel):
    """A policy without options."""

    model_config = ConfigDict(extra="forbid")


def policy_names() -> list[str]:
    """The built-in policy names, in the order of the docs."""
    return list(BUILTIN)


def check_name(name: str) -> None:
    """PolicyError unless `name` is built in or an importable "module:Class" policy."""
    if name not in BUILTIN:
        policy_class(name)


def policy_class(name: str) -> type[Policy]:
    """The class for a built-in name or a "module:Class" path; PolicyError with a
    did-you-mean for an unknown name."""
    from .base import Policy

    if name in BUILTIN:
        mod, cls, _ = BUILTIN[name]
        return getattr(importlib.import_module(f"{__name__}.{mod}"), cls)
    if ":" in name:
        mod, _, cls = name.partition(":")
        try:
            obj = getattr(importlib.import_module(mod), cls)
        except (ImportError, AttributeError) as err:
            raise PolicyError(f"policy '{name}' cannot be imported: {err}") from None
        if not (isinstance(obj, type) and issubclass(obj, Policy)):
            raise PolicyError(f"policy '{name}' is not a subclass of anisocov.policies.Policy")
        return obj
    close = difflib.get_close_matches(name, BUILTIN, n=1)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    raise PolicyError(
        f"unknown policy '{name}'{hint} (allowed: {', '.join(BUILTIN)}, or 'module:Class')"
    )


def options_model(name: str) -> type[BaseModel]:
    """The pydantic model of a policy's `[policy.<name>]` options (NoOptions if it has none)."""
    return getattr(policy_class(name), "Options", NoOptions)


def check_options(name: str, table: dict[str, Any]) -> dict[str, Any]:
    """Validate the `[policy.<name>]` table; the validated values with defaults filled in."""
    model = options_model(name)
    try:
        return model.model_validate(table).model_dump(mode="json")
    except ValidationError as err:
        lines = []
        for e in err.errors():
            key = ".".join(str(p) for p in e["loc"])
            if e["type"] == "extra_forbidden":
                allowed = list(model.model_fields)
                close = difflib.get_close_matches(str(e["loc"][-1]), allowed, n=1)
                hint = f"; did you mean '{close[0]}'?" if close else ""
                lines.append(
                    f"policy.{name}: unknown option '{key}'{hint} "
                    f"(allowed: {', '.join(allowed) or 'none'})"
                )
            else:
                lines.append(f"policy.{name}.{key}: {e['msg']} (got {e.get('input')!r})")
        raise PolicyError("; ".join(lines)) from None


def make_policy(name: str, ctx: PolicyContext) -> Policy:
    """An instance of the named policy for one run."""
    return policy_class(name)(ctx)


def options_of(ctx: PolicyContext, name: str) -> Any:
    """The validated options instance of policy `name` from the run's scenario."""
    table = ctx.setup.scenario.policy.options_for(name)
    return options_model(name).model_validate(table)


__all__ = [
    "BUILTIN",
    "NoOptions",
    "PolicyError",
    "check_name",
    "check_options",
    "make_policy",
    "options_model",
    "options_of",
    "policy_class",
    "policy_names",
]
