"""The comments of a scenario file carried into `anisocov show`'s resolved TOML (issue 28).

`show` prints `Scenario.to_toml()` (every value, defaults included: `[table]` headers and
one-line `key = value` entries, config/toml.py). The file the scenario came from (a built-in
or the user's .toml) holds comments: blocks of whole-line comments above a key or a header,
and a comment after a value (continued on indented comment lines below it). `with_comments`
puts each of them back beside the same (table, key) of the resolved text:

- a whole-line block goes above its key (or header), a value's comment after the value;
- a location the resolved text spells differently (a `[[agents.group]]` table and its keys,
  which the resolved text writes as `group = [...]` under `[agents]`) goes to its parent
  (table `agents`, key `group`); anything else left over ends the text, so no comment is lost;
- a key given with --set is marked `# --set KEY=VALUE`, followed by the file's comment, which
  described the value it replaces.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

KEY = re.compile(r'^\s*("[^"]+"|[A-Za-z0-9_-]+)\s*=')
HEADER = re.compile(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?")
COMMENT_COLUMN = 31
"""Where a value's comment starts (as in the built-in files), unless the line is longer."""

Where = tuple[str, str]
"""(table, key) of a line; ("", "[table]") for a table's header."""


@dataclass
class _Notes:
    """The comments of a file: blocks of whole-line comments (each with the location it comes
    before, and the key it comments out, if it starts `# key = ...` or `# key`), the comments
    after each location's value, the locations in file order, and the comments after the
    last one."""

    blocks: list[tuple[Where, Where | None, list[str]]] = field(default_factory=list)
    after: dict[Where, list[str]] = field(default_factory=dict)
    order: list[Where] = field(default_factory=list)
    tail: list[str] = field(default_factory=list)


COMMENTED_KEY = re.compile(r"^#\s*([A-Za-z0-9_]+)\s*(=|$)")


def _split_comment(line: str) -> tuple[str, str]:
    """The code of a TOML line and its comment ('' if none): the first '#' outside a string."""
    quote = ""
    i = 0
    while i < len(line):
        c = line[i]
        if quote:
            if c == "\\" and quote == '"':
                i += 1
            elif c == quote:
                quote = ""
        elif c in "\"'":
            quote = c
        elif c == "#":
            return line[:i].rstrip(), line[i:].strip()
        i += 1
    return line.rstrip(), ""


def _key(name: str) -> str:
    return name.strip().strip('"')


def _read(text: str) -> _Notes:
    """Where each comment of a scenario file's text belongs."""
    notes = _Notes()
    table, pending = "", []
    last: Where | None = None
    for line in text.splitlines():
        code, comment = _split_comment(line)
        if not code.strip():
            if comment and last is not None and line[:1].isspace():
                notes.after.setdefault(last, []).append(comment)  # a value's comment, continued
            elif comment:
                pending.append(line.rstrip())
                last = None
            else:
                last = None
            continue
        header, key = HEADER.match(code), KEY.match(code)
        if header and not key:
            where: Where = ("", f"[{header.group(1).strip()}]")
        elif key:
            where = (table, _key(key.group(1)))
        else:  # the continuation of a multi-line value
            if comment and last is not None:
                notes.after.setdefault(last, []).append(comment)
            continue
        if pending:
            named = COMMENTED_KEY.match(pending[0].strip())
            notes.blocks.append((where, (table, named.group(1)) if named else None, pending))
            pending = []
        if header and not key:
            table = header.group(1).strip()
        if comment:
            notes.after.setdefault(where, []).append(comment)
        if where not in notes.order:
            notes.order.append(where)
        last = where
    notes.tail = pending
    return notes


def _parent(where: Where) -> Where | None:
    """The resolved text's spelling of a location it has not: table a.b -> (a, b)."""
    table, key = where
    name = key[1:-1] if not table else table
    if "." not in name:
        return None
    parent, child = name.rsplit(".", 1)
    return (parent, child)


def with_comments(resolved: str, source: str, overrides: dict[str, str] | None = None) -> str:
    """`resolved` (dump_toml text) with the comments of `source` (a scenario file's text),
    and the keys of `overrides` ({"table.key" or "key": "KEY=VALUE"}) marked as set."""
    notes = _read(source)
    overrides = overrides or {}
    lines = resolved.splitlines()
    present: set[Where] = set()
    table = ""
    for line in lines:
        header, key = HEADER.match(line), KEY.match(line)
        if header and not key:
            table = header.group(1).strip()
            present.add(("", f"[{table}]"))
        elif key:
            present.add((table, _key(key.group(1))))

    def placed(where: Where) -> Where | None:
        while where not in present:
            parent = _parent(where)
            if parent is None:
                return None
            where = parent
        return where

    above: dict[Where, list[str]] = {}
    leftover: list[str] = []
    for anchor, commented, block in notes.blocks:
        target = commented if commented in present else placed(anchor)
        if target is None:
            leftover += block
        else:
            above.setdefault(target, []).extend(block)
    for loc in notes.order:  # values' comments of locations the resolved text spells apart
        if loc in present or loc not in notes.after:
            continue
        target = placed(loc)
        name = f"{loc[0]}.{loc[1]}" if loc[0] else loc[1][1:-1]
        moved = [f"# {name}: {c.lstrip('# ')}" for c in notes.after[loc]]
        if target is None:
            leftover += moved
        else:
            above.setdefault(target, []).extend(moved)
    out: list[str] = []
    table = ""
    for line in lines:
        header, key = HEADER.match(line), KEY.match(line)
        if header and not key:
            table = header.group(1).strip()
            where: Where = ("", f"[{table}]")
        elif key:
            where = (table, _key(key.group(1)))
        else:
            out.append(line)
            continue
        out += above.get(where, [])
        after = list(notes.after.get(where, []))
        dotted = f"{where[0]}.{where[1]}" if where[0] else where[1]
        if key and dotted in overrides:
            after = [
                f"# --set {overrides[dotted]}",
                *(f"# (file: {c.lstrip('# ')})" for c in after),
            ]
        if after:
            pad = " " * max(COMMENT_COLUMN - len(line), 2)
            out.append(f"{line}{pad}{after[0]}")
            out += [" " * max(COMMENT_COLUMN, len(line) + 2) + c for c in after[1:]]
        else:
            out.append(line)
    out += leftover + notes.tail
    return "\n".join(out) + "\n"


__all__ = ["with_comments"]
