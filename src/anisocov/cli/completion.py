"""`anisocov completion bash|zsh|tcsh`: the shell's tab-completion script of the whole command
line, made by shtab from the parser itself (so it cannot drift from the commands and options),
with scenario arguments completing to the built-in names and *.toml files, and paths to files
or directories. The script is static: pressing tab runs no Python.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .common import EXIT_OK
from .parser import build_parser

DIRECTORY_DESTS = frozenset({"out", "resume", "dir", "sweep_dir"})
"""Arguments (argparse dests) that name a directory; other Path arguments name a file."""


def _scenario_completion(shtab: Any) -> dict[str, Any]:
    """shtab's completion of a scenario argument: the built-in names and *.toml files
    (bash: both; zsh and tcsh: the files, via shtab.glob)."""
    from ..config.loading import builtin_names

    comp: dict[str, Any] = dict(shtab.glob("*.toml"))
    names = " ".join(builtin_names())
    comp["bash"] = "_anisocov_scenarios"
    comp["preamble"] = {
        **comp.get("preamble", {}),
        "bash": (
            "_anisocov_scenarios() {\n"
            f'  compgen -W "{names}" -- "$1"\n'
            "  compgen -f -X '!*.toml' -- \"$1\"\n"
            '  compgen -d -- "$1"\n'
            "}\n"
        ),
    }
    return comp


def annotated_parser() -> argparse.ArgumentParser:
    """`build_parser()` with shtab's `complete` set on the scenario and path arguments."""
    import shtab

    parser = build_parser()
    scenario = _scenario_completion(shtab)
    stack = [parser]
    while stack:
        p = stack.pop()
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                stack.extend(action.choices.values())
            elif action.dest == "scenario":
                action.complete = scenario  # type: ignore[attr-defined]
            elif action.type is Path:
                kind = shtab.DIRECTORY if action.dest in DIRECTORY_DESTS else shtab.FILE
                action.complete = kind  # type: ignore[attr-defined]
    return parser


def cmd_completion(args: argparse.Namespace) -> int:
    import shtab

    print(shtab.complete(annotated_parser(), shell=args.shell), end="")
    return EXIT_OK


__all__ = ["DIRECTORY_DESTS", "annotated_parser", "cmd_completion"]
