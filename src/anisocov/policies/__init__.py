"""Policies: the controllers the loop hosts (see `base` for the interface).

Built in, by name (`[policy] name = ...` in a scenario, `--policies` of `anisocov compare`):

- `paper`: the paper's local law (19) with the switching of Theorem 2 and the Sec. V supervisor;
- `printed`: the same with the printed sign of (19) (docs/errata.md);
- `lawnmower`, `cvt`, `isotropic`, `random`: baselines (docs/baselines.md);
- `ours`: a policy of anisocov's own design that keeps the paper's locality
  (docs/baselines/ours.md);
- `learned`: a model trained in the learning env, `[policy.learned] model = ...` (docs/rl.md).

A policy of your own is named by its import path, `"package.module:ClassName"`: a subclass of
`base.Policy`, optionally with an `Options` pydantic model for its `[policy.<name>]` table and
a `sensor` kind. The names, options models and sensor kinds of the built-in policies are
declared in the light registry `config.registry` (re-exported here), so that validating a
scenario imports no policy; this module imports a policy only when one is asked for.

Code named in data runs only when the user asks (docs/safety.md, "Code named in data"): a
scenario that names a module (a "module:Class" policy, a learned model's "module:function" or a
saved Stable-Baselines3 file, which unpickles code) is refused (`UntrustedCode`) unless the
caller passes `trust_code=True` (`--trust-code` on the command line). Validating a scenario
never imports such a module: `check_name` and `check_options` check only the name's form then;
`policy_class` imports it, with trust.

Layer: above `world`. A policy may import `world`, `io`, `config`, `model` and `kernels`; never
the loop (the loop hands it an `Observation` and a `Percept`), a figure or a study.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel

from ..config import registry
from ..config.registry import (
    BUILTIN,
    TRUST_HINT,
    NoOptions,
    PolicyError,
    UntrustedCode,
    check_code_path,
    check_model,
    check_name,
    is_code,
    named_code,
    policy_names,
    require_trust,
)
from ..config.scenario import check_kernel_for_sensor

if TYPE_CHECKING:
    from ..config.scenario import Scenario
    from .base import Policy, PolicyContext


def policy_class(name: str, trust_code: bool = False) -> type[Policy]:
    """The class for a built-in name or a "module:Class" path; PolicyError with a
    did-you-mean for an unknown name. A "module:Class" path is imported only with
    `trust_code` (else UntrustedCode). The one place a policy name becomes a class."""
    from .base import Policy

    if name in BUILTIN:
        entry = BUILTIN[name]
        return getattr(importlib.import_module(f"{__name__}.{entry.module}"), entry.cls)
    check_name(name)  # unknown names: did-you-mean; else the form "module:Class"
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


def options_model(name: str, trust_code: bool = False) -> type[BaseModel]:
    """The pydantic model of a policy's `[policy.<name>]` options (NoOptions if it has none):
    the registry's for a built-in, the imported class's for a user policy (with trust)."""
    if name in BUILTIN:
        return BUILTIN[name].options
    return getattr(policy_class(name, trust_code), "Options", NoOptions)


def check_options(name: str, table: dict[str, Any], trust_code: bool = False) -> dict[str, Any]:
    """Validate the `[policy.<name>]` table (`registry.check_options`); a user policy's table
    is checked against its class's model only with `trust_code` (else returned as written)."""
    if is_code(name) and trust_code:
        return registry.check_options(name, table, options_model(name, trust_code))
    return registry.check_options(name, table)


def resolve(scenario: Scenario, trust_code: bool = False) -> type[Policy]:
    """The class of the scenario's policy, resolved once for a run (`policy_class`); a user
    policy's options table is checked against its class's model here, and its sensor against
    `simulation.kernel`, which validation could not do without importing it."""
    name = scenario.policy.name
    cls = policy_class(name, trust_code)
    if is_code(name):
        check_options(name, scenario.policy.options_for(name), trust_code)
        try:
            check_kernel_for_sensor(scenario, cls.sensor)
        except ValueError as err:
            raise PolicyError(str(err)) from None
    return cls


def make_policy(name: str | type[Policy], ctx: PolicyContext) -> Policy:
    """An instance of the named policy (or of its class, already resolved) for one run (a
    user policy named by its path needs `ctx.trust_code`)."""
    cls = policy_class(name, ctx.trust_code) if isinstance(name, str) else name
    return cls(ctx)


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
    "resolve",
]
