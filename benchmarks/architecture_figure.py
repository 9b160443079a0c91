"""Draw the package's layers from its import graph: docs/img/architecture.png (issue 25).

    python benchmarks/architecture_figure.py [--out docs/img/architecture.png]

The graph is the one tests/test_architecture.py checks: every import of every module of
src/anisocov (module level, inside functions, under TYPE_CHECKING, `import_module`), and the
layer table declared there. Each layer is a band, lowest at the bottom, with its modules; an
arrow from a band to a band below it is drawn for every pair of layers with imports between
them, its width growing with their number (which is printed on it). An arrow pointing up
would be a violation: the test fails on one, and the figure would show it in red.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def layer_edges() -> tuple[list[str], dict[int, list[str]], Counter[tuple[int, int]]]:
    """(layer names, layer -> its modules, (from layer, to layer) -> number of imports)."""
    sys.path.insert(0, str(ROOT / "tests"))
    from test_architecture import LAYERS, import_graph, layer_of

    graph = import_graph(ROOT / "src")
    members: dict[int, list[str]] = {i: [] for i in range(len(LAYERS))}
    for mod in graph:
        members[layer_of(mod)].append(mod)
    edges: Counter[tuple[int, int]] = Counter()
    for mod, deps in graph.items():
        for dep in deps:
            a, b = layer_of(mod), layer_of(dep)
            if a != b:
                edges[a, b] += 1
    return list(LAYERS), members, edges


def module_list(layer: str, modules: list[str]) -> str:
    """The modules of a layer by their names inside it; a package's own __init__ is named
    only where it holds code of its own (the command line, the public API)."""
    if layer in ("anisocov._version",):
        return "the version string"
    if layer == "anisocov":
        return "__init__: the public API (run, load_scenario, load_result, sweep, compare, ...)"
    names = sorted(
        "__init__" if m == layer else m.removeprefix(layer + ".")
        for m in modules
        if m != layer or layer == "anisocov.cli"
    )
    return ", ".join(names)


def draw(out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

    layers, members, edges = layer_edges()
    n = len(layers)
    width, band, lane = 17.5, 1.0, 0.5
    fig, ax = plt.subplots(figsize=(15, 0.8 * n + 1.2))
    colours = plt.get_cmap("tab20")
    for i, name in enumerate(layers):
        y = i * band
        ax.add_patch(
            FancyBboxPatch(
                (0.0, y + 0.1), width, band - 0.2, boxstyle="round,pad=0.02",
                facecolor=colours(i % 20), alpha=0.35, edgecolor="none",
            )
        )  # fmt: skip
        ax.text(0.15, y + band / 2, name.removeprefix("anisocov.") or name, va="center",
                ha="left", fontsize=11, fontweight="bold")  # fmt: skip
        text = "\n".join(textwrap.wrap(module_list(name, members[i]), 120))
        ax.text(2.2, y + band / 2, text, va="center", ha="left", fontsize=7.5)
    # one lane per importing layer: its arrows go down to every layer it imports from
    for a in range(n):
        targets = sorted((b for (s_, b) in edges if s_ == a), reverse=True)
        for j, b in enumerate(targets):
            x = width + 0.4 + lane * a + 0.06 * j
            count = edges[a, b]
            ax.add_patch(
                FancyArrowPatch(
                    (x, a * band + 0.5 * band), (x, b * band + 0.62 * band), arrowstyle="-|>",
                    mutation_scale=7, linewidth=0.5 + 0.3 * count ** 0.5,
                    color="tab:red" if b > a else colours(a % 20), alpha=0.9,
                )
            )  # fmt: skip
            ax.text(x + 0.03, b * band + 0.62 * band + (0.08 if b > a else -0.12), str(count),
                    fontsize=5.5, ha="left", va="center")  # fmt: skip
    ax.set_xlim(0, width + 0.4 + lane * n + 0.3)
    ax.set_ylim(0, n * band)
    ax.axis("off")
    total = sum(edges.values())
    up_count = sum(c for (a, b), c in edges.items() if b > a)
    ax.set_title(
        f"anisocov's layers, lowest first at the bottom: {total} imports between layers, "
        f"{up_count} pointing up (arrows: importer -> imported)",
        fontsize=10,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "architecture.png")
    args = ap.parse_args()
    layers, members, edges = layer_edges()
    print("| layer | modules | imports into lower layers |")
    print("|---|---|---|")
    for i in reversed(range(len(layers))):
        down = sum(c for (a, b), c in edges.items() if a == i and b < i)
        print(f"| {layers[i]} | {len(members[i])} | {down} |")
    print(f"wrote {draw(args.out)}")


if __name__ == "__main__":
    main()
