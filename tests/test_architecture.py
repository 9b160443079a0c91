"""The house in layers (issue 25): every import of anisocov's modules points down the declared
table of layers, and no import circle exists, counting every import there is: at module level,
inside functions, under `if TYPE_CHECKING:`, and `importlib.import_module` of a literal name or
of the module's own package. The test is shown to fail on planted upward imports of each kind
and on a planted circle.

The layers, from the ground up (docs/architecture.md): a module may import modules of its own
layer and of the layers below it, never of a layer above.
"""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "anisocov"

LAYERS: tuple[str, ...] = (
    "anisocov._version",  # the version string
    "anisocov.kernels",  # compiled twins: loops on arrays and numbers only
    "anisocov.model",  # the paper's pure math and its extensions
    "anisocov.config",  # the scenario schema, its loading and the light policy registry
    "anisocov.io",  # file primitives: atomic writes, output directories, the sweep store
    "anisocov.world",  # a scenario made concrete: set-up, team, sensors, maps, limits
    "anisocov.policies",  # the controllers the loop hosts, and the observation they share
    "anisocov.sim",  # the loop and its products: engine, ..., recorder, result, checkpoint
    "anisocov.view",  # figures, animation, the replay and sweep pages, the output worker
    "anisocov.study",  # the run service, sweeps, reports, compare, the bound
    "anisocov.env",  # the learning environments
    "anisocov.distributed",  # agents as processes: world, agent, messages, Zenoh transport
    "anisocov.cli",  # parsing and printing
    "anisocov",  # the public API (its names load lazily)
)
"""The layers, lowest first. A module belongs to the longest prefix of its name here."""

ALLOWED_UPWARD: frozenset[tuple[str, str]] = frozenset()
"""(importer, imported) pairs excused from the rule. Empty: there is no exception."""


def layer_of(module: str) -> int:
    """Index in LAYERS of the layer `module` belongs to (the longest matching prefix)."""
    found = [i for i, name in enumerate(LAYERS) if module == name or module.startswith(name + ".")]
    if not found:
        raise AssertionError(f"{module} is in no layer of LAYERS")
    return max(found, key=lambda i: len(LAYERS[i]))


def module_name(path: Path, root: Path) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _exists(dotted: str, root: Path) -> bool:
    p = root / Path(*dotted.split("."))
    return p.with_suffix(".py").exists() or (p / "__init__.py").exists()


def imports_of(source: str, module: str, is_package: bool, root: Path) -> set[str]:
    """Every anisocov module that `source` (the text of `module`) imports, wherever the import
    statement is (module level, functions, TYPE_CHECKING blocks), plus `importlib.import_module`
    of a literal name, and of an f-string relative to the module's package (counted as that
    package)."""
    tree = ast.parse(source)
    package = module if is_package else module.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target != "anisocov" and not target.startswith("anisocov."):
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                out.add(sub if _exists(sub, root) else target)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("anisocov"))
        elif isinstance(node, ast.Call) and ast.unparse(node.func).endswith("import_module"):
            arg = node.args[0] if node.args else None
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                name = package + arg.value if arg.value.startswith(".") else arg.value
                if name.startswith("anisocov"):
                    out.add(name)
            elif isinstance(arg, ast.JoinedStr):  # f".{x}" or f"{__name__}.{x}": in the package
                out.add(package)
    out.discard(module)
    return out


def import_graph(root: Path = SRC.parent) -> dict[str, set[str]]:
    """module -> the anisocov modules it imports, for every module under root/anisocov."""
    graph = {}
    for p in sorted((root / "anisocov").rglob("*.py")):
        name = module_name(p, root)
        graph[name] = imports_of(p.read_text(), name, p.name == "__init__.py", root)
    return graph


def upward(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    """(importer, imported) pairs where the imported module's layer is above the importer's."""
    return [
        (mod, dep)
        for mod, deps in sorted(graph.items())
        for dep in sorted(deps)
        if layer_of(dep) > layer_of(mod) and (mod, dep) not in ALLOWED_UPWARD
    ]


def cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A circle of imports, as [a, b, ..., a], or None. A package's `__init__` that imports
    its own submodules is no circle with them (the submodule's import of the package name
    only runs the package's __init__, which Python finishes first)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph.get(m, ())):
            if d not in graph:
                continue
            if state.get(d) == 1:
                return [*stack[stack.index(d) :], d]
            if d not in state and (found := visit(d)):
                return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


# ------------------------------------------------------------------------ the rule itself


def test_every_module_is_in_a_layer_and_every_import_points_down() -> None:
    graph = import_graph()
    assert len(graph) > 60 and all(layer_of(m) >= 0 for m in graph)
    assert upward(graph) == []


def test_no_import_circle() -> None:
    assert cycle(import_graph()) is None


def test_the_allow_list_is_empty() -> None:
    assert ALLOWED_UPWARD == frozenset()


def test_every_layer_is_a_package_with_a_docstring_that_names_its_layer() -> None:
    """Each subpackage says what it holds and what it may import."""
    for name in LAYERS[1:-1]:
        init = SRC / name.removeprefix("anisocov.") / "__init__.py"
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        assert len(doc) > 200 and "may import" in doc, name


# ------------------------------------------------------------ the test cannot be fooled


def _planted(tmp_path: Path, files: dict[str, str]) -> dict[str, set[str]]:
    """The import graph of a copy of the package with `files` (path -> text) added."""
    shutil.copytree(SRC, tmp_path / "anisocov", ignore=shutil.ignore_patterns("__pycache__"))
    for rel, text in files.items():
        (tmp_path / "anisocov" / rel).write_text(text)
    return import_graph(tmp_path)


@pytest.mark.parametrize(
    "text",
    [
        "from ..sim.simulation import Simulation\n",  # at module level
        "def f():\n    from ..cli import main\n    return main\n",  # inside a function
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..sim.result import R\n",
        "import importlib\nm = importlib.import_module('anisocov.study.sweep')\n",
        "import anisocov.view.plotting\n",
    ],
    ids=["module-level", "function", "type-checking", "import_module", "import"],
)
def test_a_planted_upward_import_is_found(tmp_path: Path, text: str) -> None:
    graph = _planted(tmp_path, {"model/planted.py": text})
    assert [a for a, _ in upward(graph)] == ["anisocov.model.planted"]


def test_a_planted_circle_is_found(tmp_path: Path) -> None:
    graph = _planted(
        tmp_path,
        {
            "model/planted_a.py": "from .planted_b import x\n",
            "model/planted_b.py": "def f():\n    from .planted_a import y\n",
        },
    )
    assert [a for a, _ in upward(graph) if "planted" in a] == []  # one layer: only the circle
    assert cycle(graph) is not None  # the package itself has none (test_no_import_circle)
    planted = {m: d for m, d in graph.items() if "planted" in m}
    assert cycle(planted) == [
        "anisocov.model.planted_a",
        "anisocov.model.planted_b",
        "anisocov.model.planted_a",
    ]


def test_the_cycle_finder_and_the_layer_table() -> None:
    assert cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert cycle({"a": {"b"}, "b": set()}) is None
    assert layer_of("anisocov.model.sensing") < layer_of("anisocov.sim.simulation")
    assert layer_of("anisocov") == len(LAYERS) - 1
    with pytest.raises(AssertionError, match="in no layer"):
        layer_of("numpy")


# ------------------------------------------------------------------- other house rules


def test_result_does_not_know_the_simulator() -> None:
    graph = import_graph()
    assert "anisocov.sim.simulation" not in graph["anisocov.sim.result"]
    assert "anisocov.sim.simulation" not in graph["anisocov.sim.recorder"]


def test_no_library_module_chooses_the_matplotlib_backend() -> None:
    """A notebook keeps its backend: figures are drawn on Agg canvases of their own
    (view.drawing.Offscreen), never by `matplotlib.use` (which the sweep report used to call)."""
    calls = []
    for path in SRC.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and ast.unparse(node.func).endswith("matplotlib.use"):
                calls.append(f"{path.name}:{node.lineno}")
    assert calls == []


def test_no_private_name_is_imported_from_another_module() -> None:
    """What two modules share is public: no `from .x import _name` and no `x._name` of an
    imported anisocov module (a module may call its own private names)."""
    found = []
    for path in SRC.rglob("*.py"):
        tree = ast.parse(path.read_text())
        own = module_name(path, SRC.parent)
        aliases = set()
        for node in ast.walk(tree):
            if not isinstance(node, ast.ImportFrom):
                continue
            if node.level == 0 and not (node.module or "").startswith("anisocov"):
                continue
            for a in node.names:
                if a.name.startswith("_") and not a.name.startswith("__"):
                    found.append(
                        f"{own}: from {'.' * node.level}{node.module or ''} import {a.name}"
                    )
                aliases.add(a.asname or a.name)
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in aliases
                and node.value.id != own.rpartition(".")[2]  # the module itself
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                found.append(f"{own}: {node.value.id}.{node.attr}")
    assert sorted(found) == []
