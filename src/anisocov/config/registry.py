"""The light registry of policies: what validating a scenario needs to know of a policy, without
importing one.

Each built-in policy is declared here by name with the module and class that implement it
(under `anisocov.policies`, imported only when a run makes one: `policies.policy_class`), a
one-line description, the kind of sensor it deposits coverage with (`"sector"`, the paper's
camera, or `"disc"`, the isotropic baseline's; `world.sensors` builds it) and the pydantic model
of its `[policy.<name>]` options (`config.policy_options`). A policy of the user's own is named
by its import path, `"package.module:ClassName"`: here only its form is checked; its class,
options and sensor are learned when a run imports it, which needs the user's explicit trust.

Code named in data runs only when the user asks (docs/safety.md, "Code named in data"): a
scenario that names a module (a "module:Class" policy, a learned model's "module:function" or a
saved Stable-Baselines3 file, which unpickles code) is refused (`UntrustedCode`) unless the
caller passes `trust_code=True` (`--trust-code` on the command line). `named_code` says what a
scenario names, from its names alone.
"""

from __future__ import annotations

import difflib
import keyword
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ValidationError

from .policy_options import (
    CvtOptions,
    IsotropicOptions,
    LawnmowerOptions,
    LearnedOptions,
    NoOptions,
    OursOptions,
    RandomOptions,
)

SensorKind = Literal["sector", "disc"]
"""The coverage sensor a policy deposits with: the paper's sector, or the disc of equal int S."""

INFORMATION: dict[str, str] = {
    "own pose": "its own position and heading",
    "sensed neighbours": "the poses of the agents inside its own sensor S_i (the paper's cones)",
    "all poses": "every agent's position, at every step (a partition or a supervisor needs them)",
    "memory near": "its coverage memory within its reach R + vT",
    "memory map": "its coverage memory over the whole domain (a search for uncovered cells)",
    "global map": "the team's shared coverage Q, whatever `coverage.memory` says",
    "central plan": "an assignment made once for the whole team at t = 0",
    "static map": "the walls and obstacles, known in advance",
}
"""The kinds of information a policy may use to choose its controls (`PolicyEntry.information`).
"Memory" is what `coverage.memory` makes it: with "own", the agent's own Q_i (what it sensed
itself); with "shared", the broadcast Q of the whole team, sent instantly to everybody (there is
no communication range: shared memory is global). `information_text` says it in words."""


@dataclass(frozen=True)
class PolicyEntry:
    """A built-in policy: anisocov.policies.<module>.<cls>, its description, its sensor kind,
    the model of its options table and the information it uses (keys of `INFORMATION`):
    `information` always, `shared_only` besides under `coverage.memory = "shared"` only."""

    module: str
    cls: str
    description: str
    sensor: SensorKind
    options: type[BaseModel]
    information: tuple[str, ...] = ()
    shared_only: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        unknown = [k for k in (*self.information, *self.shared_only) if k not in INFORMATION]
        if unknown:
            raise ValueError(
                f"policy information {unknown[0]!r} is not known (allowed: "
                f"{', '.join(INFORMATION)})"
            )


_PAPER_INFO = (
    "own pose",
    "sensed neighbours",
    "memory near",
    "all poses",
    "global map",
    "static map",
)  # the law (19) and Thm 2 are local; the Sec. V supervisor reads E, Q and every pose

BUILTIN: dict[str, PolicyEntry] = {
    "paper": PolicyEntry(
        "paper", "PaperPolicy", "law (19) + switching (Thm 2) + supervisor (Sec. V)",
        "sector", NoOptions,
        information=_PAPER_INFO,
    ),
    "printed": PolicyEntry(
        "paper", "PrintedPolicy", "the paper's law with the printed sign of (19)", "sector",
        NoOptions,
        information=_PAPER_INFO,
    ),
    "lawnmower": PolicyEntry(
        "lawnmower", "LawnmowerPolicy", "boustrophedon strips, one per agent", "sector",
        LawnmowerOptions,
        information=("own pose", "memory near", "memory map", "central plan", "static map"),
    ),
    "cvt": PolicyEntry(
        "cvt", "CvtPolicy", "Lloyd/Voronoi on the uncovered density (Cortes et al. 2004)",
        "sector", CvtOptions,
        information=("own pose", "all poses", "memory map", "static map"),
    ),
    "isotropic": PolicyEntry(
        "isotropic", "IsotropicPolicy", "Hussein-Stipanovic, disc footprint", "disc",
        IsotropicOptions,
        information=("own pose", "memory near", "memory map", "static map"),
    ),
    "random": PolicyEntry(
        "random_walk", "RandomPolicy", "random headings, bounce off walls (a floor)", "sector",
        RandomOptions,
        information=("own pose", "static map"),
    ),
    "ours": PolicyEntry(
        "ours", "OursPolicy", "anisocov's own: the paper's locality and safety, tuned",
        "sector", OursOptions,
        information=("own pose", "memory near", "memory map", "static map"),
        shared_only=("all poses",),  # the division of the uncovered mass (policies.ours)
    ),
    "learned": PolicyEntry(
        "learned", "LearnedPolicy", "a model trained in the learning env (docs/rl.md)",
        "sector", LearnedOptions,
        # memory map: the shipped network's goal rows read its memory over the whole domain
        information=("own pose", "all poses", "memory near", "memory map", "static map"),
    ),
}  # fmt: skip
"""name -> the built-in policy (in the order of the docs)."""


class PolicyError(ValueError):
    """An unknown policy name or a bad option; the message says what is allowed."""


class UntrustedCode(PolicyError):
    """A scenario names Python code outside anisocov and the caller did not opt in."""


TRUST_HINT = (
    "anisocov runs code named in a file only when asked: add --trust-code to the command "
    "(Python: trust_code=True) if you trust it"
)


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
    """PolicyError unless `name` is built in (did-you-mean otherwise) or has the form
    "module:Class"; a user policy is not imported here (`policies.policy_class` does, with
    trust, at run time)."""
    if name in BUILTIN:
        return
    if is_code(name):
        check_code_path(name, "policy")
        return
    close = difflib.get_close_matches(name, BUILTIN, n=1)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    raise PolicyError(
        f"unknown policy '{name}'{hint} (allowed: {', '.join(BUILTIN)}, or 'module:Class')"
    )


def information_text(name: str, memory: str) -> str:
    """What a built-in policy uses, in words, under `coverage.memory` = memory ("own" or
    "shared"): e.g. "own pose; own Q_i near; own Q_i map; static map" (`shared_only` follows the
    first item under "shared"). "?" for a user's policy
    ("module:Class"), which declares nothing."""
    entry = BUILTIN.get(name)
    if entry is None:
        return "?"
    if memory not in ("own", "shared"):
        raise ValueError(f"coverage.memory must be 'own' or 'shared', got {memory!r}")
    mem = "own Q_i" if memory == "own" else "shared Q"
    words = {"memory near": f"{mem} near", "memory map": f"{mem} map", "global map": "shared Q map"}
    out: list[str] = []
    extra = entry.shared_only if memory == "shared" else ()
    keys = (*entry.information[:1], *extra, *entry.information[1:])  # after "own pose"
    for k in keys:
        w = words.get(k, k)
        if w not in out:
            out.append(w)
    return "; ".join(out)


def sensor_kind(name: str) -> SensorKind | None:
    """The coverage sensor of a built-in policy; None for a user's ("module:Class"), whose
    class says it (`Policy.sensor`) once it is imported."""
    entry = BUILTIN.get(name)
    return entry.sensor if entry is not None else None


def check_options(
    name: str, table: dict[str, Any], model: type[BaseModel] | None = None
) -> dict[str, Any]:
    """Validate the `[policy.<name>]` table: the validated values with defaults filled in.
    model: the options model of a user policy, from its imported class; without it the table
    of a user policy ("module:Class") is returned as written (its model lives in code that
    validation does not import)."""
    if model is None:
        if is_code(name):
            check_code_path(name, "policy")
            return dict(table)
        check_name(name)
        model = BUILTIN[name].options
    try:
        return model.model_validate(table).model_dump(mode="json")
    except ValidationError as err:
        raise PolicyError(_options_error(name, model, err)) from None


def _options_error(name: str, model: type[BaseModel], err: ValidationError) -> str:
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
    return "; ".join(lines)


def check_model(model: str) -> None:
    """PolicyError unless `model` names a learned model as `policies.learned` takes it: ""
    or a built-in name (the shipped networks), a "module:function" import path (not imported
    here) or an existing regular file (.npz weights or a saved SB3 model; not opened here)."""
    if model in ("", "dagger-ours"):
        return  # the shipped networks (policies.learned_net.BUILTIN)
    path = Path(model)
    if path.suffix == ".npz" and not path.is_file():
        raise PolicyError(f"policy.learned.model '{model}': no such file")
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
        if model and not model.endswith(".npz") and model != "dagger-ours":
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


__all__ = [
    "BUILTIN",
    "INFORMATION",
    "TRUST_HINT",
    "NoOptions",
    "PolicyEntry",
    "PolicyError",
    "SensorKind",
    "UntrustedCode",
    "check_code_path",
    "check_model",
    "check_name",
    "check_options",
    "information_text",
    "is_code",
    "named_code",
    "policy_names",
    "require_trust",
    "sensor_kind",
]
