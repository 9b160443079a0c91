"""Regenerate the figures shown in the README and the docs (docs/img/) with the CLI's own
commands.

    python benchmarks/readme_figures.py                     # all
    python benchmarks/readme_figures.py mixed campus        # only those scenarios' figures

`paper`: `anisocov run` (seed 0) into a temporary directory, its Fig. 5 and Fig. 6 PNGs, then
`anisocov figure sensing` / `anisocov figure avoidance` for Figs. 2 and 4. The issue-13 worlds
(seed 0 each): `mixed` (docs/mixed.md: mixed_fig5_coverage.png, mixed_fig6a_distances.png),
`warehouse` and `campus` (docs/shapes.md: warehouse_fig5.png, campus_fig5.png, and the campus
priority map campus_priority.png for docs/priority.md).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from anisocov.cli import main

IMG = Path(__file__).resolve().parents[1] / "docs" / "img"

WORLDS: dict[str, dict[str, str]] = {
    "mixed": {
        "fig5_coverage.png": "mixed_fig5_coverage.png",
        "fig6a_distances.png": "mixed_fig6a_distances.png",
    },
    "warehouse": {"fig5_coverage.png": "warehouse_fig5.png"},
    "campus": {"fig5_coverage.png": "campus_fig5.png", "priority.png": "campus_priority.png"},
}
"""scenario -> {figure the run writes: name under docs/img}."""


def run() -> None:
    IMG.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "paper-seed0"
        if main(["run", "paper", "--seed", "0", "--out", str(out), "--quiet"]) != 0:
            raise SystemExit("anisocov run failed")
        for name in ("fig5_coverage.png", "fig6a_distances.png", "fig6b_error.png"):
            shutil.copy(out / name, IMG / name)
    for which, name in (("sensing", "fig2_sensing.png"), ("avoidance", "fig4_avoidance.png")):
        if main(["figure", which, "--out", str(IMG / name)]) != 0:
            raise SystemExit(f"anisocov figure {which} failed")


def world(scenario: str) -> None:
    """Seed 0 of a built-in scenario; copy the figures of WORLDS[scenario]."""
    IMG.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / f"{scenario}-seed0"
        if main(["run", scenario, "--seed", "0", "--out", str(out), "--quiet"]) != 0:
            raise SystemExit(f"anisocov run {scenario} failed")
        for name, target in WORLDS[scenario].items():
            shutil.copy(out / name, IMG / target)


if __name__ == "__main__":
    which = sys.argv[1:] or ["paper", *WORLDS]
    unknown = sorted(set(which) - {"paper", *WORLDS})
    if unknown:
        raise SystemExit(f"unknown: {', '.join(unknown)} (choose from paper, {', '.join(WORLDS)})")
    if "paper" in which:
        run()
    for name in WORLDS:
        if name in which:
            world(name)
