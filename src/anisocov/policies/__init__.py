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

Code named in data runs only when the user asks (docs/safety.md, "Code named in data"): a
scenario that names a module (a "module:Class" policy, a learned model's "module:function" or a
saved Stable-Baselines3 file, which unpickles code) is refused (`UntrustedCode`) unless the
caller passes `trust_code=True` (`--trust-code` on the command line). Validating a scenario
never imports such a module: `check_name` and `check_options` check only the name's form then.

Layer: above `world`. A policy may import `world`, `io`, `config`, `model` and `kernels`; never
the loop (the loop hands it an `Observation` and a `Percept`), a figure or a study.
"""

from __future__ import annotations

import difflib
import importlib
import keyword
from pathlib import Path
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


class UntrustedCode(PolicyError):
    """A scenario names Python code outside anisocov and the caller did not opt in."""


TRUST_HINT = (
    "anisocov runs code named in a file only when asked: add --trust-code to the command "
    "(Python: trust_code=True) if you trust it"
)


class NoOptions(BaseModel):
    """A policy without options."""

    model_config = ConfigDict(extra="forbid")


def policy_names() -> list[str]:
    """The built-in policy names, in the order of the docs."""
    return list(BUILTIN)


def is_code(name: str) -> bool:
    """Does a policy name (or a learned model) name Python code by import path ("m:C")?"""
    return ":" in name


def _dotted(text: str) -> bool:
    parts = text.split(".")
    return all(p.isidentifier() and not keyword.iskeyword(p) for p in parts)


def check_code_path(name: str, what: str) -> None:
    """PolicyError unless `name` has the form "package.module:Name" (nothing is imported)."""
    mod, _, attr = name.partition(":")
    if not (_dotted(mod) and _dotted(attr)):
        raise PolicyError(
            f"{what} '{name}' is not an import path of the form 'package.module:Name'"
        )


def check_name(name: str) -> None:
    """PolicyError unless `name` is built in or has the form "module:Class"; a user policy is
    not imported here (`policy_class(name, trust_code=True)` does, at run time)."""
    if name in BUILTIN:
        return
    if is_code(name):
        check_code_path(name, "policy")
        return
    policy_class(name)


def check_model(model: str) -> None:
    """PolicyError unless `model` names a learned model as `learned.load_model` takes it: a
    "module:function" import path (not imported here) or an existing regular file (not opened
    here)."""
    if not model:
        raise PolicyError("policy.learned.model is required ('module:function' or a model path)")
    path = Path(model)
    if ":" in model and not path.exists():
        check_code_path(model, "policy.learned.model")
        return
    if path.suffix == ".zip" and not path.is_file():
        raise PolicyError(f"policy.learned.model '{model}': no such file")
    if not path.is_file():
        raise PolicyError(
            f"policy.learned.model '{model}' is neither 'module:function' nor an existing file"
        )


def named_code(scenario: Any, policy: str | None = None) -> list[str]:
    """What Python code outside anisocov running `scenario` (a Scenario or its mapping; with
    `policy` instead of its own `policy.name`, if given) would import or unpickle, one
    description each; [] for none. Reads names only: nothing is imported or opened."""
    if isinstance(scenario, dict):  # a scenario mapping, as a sweep plan holds it
        table = scenario.get("policy", {})
        own, learned = table.get("name", "paper"), table.get("learned", {})
    else:
        own, learned = scenario.policy.name, scenario.policy.options_for("learned")
    name = own if policy is None else policy
    if is_code(name):
        return [f"policy.name = '{name}' imports module '{name.partition(':')[0]}'"]
    if name == "learned":
        model = str(learned.get("model", "") if isinstance(learned, dict) else "")
        if is_code(model):
            mod = model.partition(":")[0]
            return [f"policy.learned.model = '{model}' imports module '{mod}'"]
        if model:
            return [
                f"policy.learned.model = '{model}' is a saved Stable-Baselines3 model, whose "
                "loading runs code stored in the file"
            ]
    return []


def require_trust(scenario: Any, trust_code: bool, policy: str | None = None) -> None:
    """UntrustedCode (one line) when running `scenario` would run code it names and the caller
    has not opted in with `trust_code`."""
    code = named_code(scenario, policy)
    if code and not trust_code:
        raise UntrustedCode(f"{'; '.join(code)}: {TRUST_HINT}")


def policy_class(name: str, trust_code: bool = False) -> type[Policy]:
    """The class for a built-in name or a "module:Class" path; PolicyError with a
    did-you-mean for an unknown name. A "module:Class" path is imported only with
    `trust_code` (else UntrustedCode)."""
    from .base import Policy

    if name in BUILTIN:
        mod, cls, _ = BUILTIN[name]
        return getattr(importlib.import_module(f"{__name__}.{mod}"), cls)
    if is_code(name):
        check_code_path(name, "policy")
        if not trust_code:
            raise UntrustedCode(
                f"policy.name = '{name}' imports module '{name.partition(':')[0]}': {TRUST_HINT}"
            )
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


def options_model(name: str, trust_code: bool = False) -> type[BaseModel]:
    """The pydantic model of a policy's `[policy.<name>]` options (NoOptions if it has none)."""
    return getattr(policy_class(name, trust_code), "Options", NoOptions)


def check_options(name: str, table: dict[str, Any], trust_code: bool = False) -> dict[str, Any]:
    """Validate the `[policy.<name>]` table; the validated values with defaults filled in.
    The table of a user policy ("module:Class") is returned as written unless `trust_code`:
    its options model lives in code that validation does not import."""
    if is_code(name) and not trust_code:
        check_code_path(name, "policy")
        return dict(table)
    model = options_model(name, trust_code)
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
    """An instance of the named policy for one run (a user policy needs `ctx.trust_code`)."""
    return policy_class(name, ctx.trust_code)(ctx)


def options_of(ctx: PolicyContext, name: str) -> Any:
    """The validated options instance of policy `name` from the run's scenario."""
    table = ctx.setup.scenario.policy.options_for(name)
    return options_model(name, ctx.trust_code).model_validate(table)


__all__ = [
    "BUILTIN",
    "TRUST_HINT",
    "NoOptions",
    "PolicyError",
    "UntrustedCode",
    "check_code_path",
    "check_model",
    "check_name",
    "check_options",
    "is_code",
    "make_policy",
    "named_code",
    "options_model",
    "options_of",
    "policy_class",
    "policy_names",
    "require_trust",
]
