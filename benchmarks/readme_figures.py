"""Regenerate the figures shown in the README (docs/img/) with the CLI's own commands.

    python benchmarks/readme_figures.py            # all
    python benchmarks/readme_figures.py mixed      # only the mixed team's (docs/mixed.md)

Runs `anisocov run` (paper scenario, seed 0) into a temporary directory and copies its Fig. 5
and Fig. 6 PNGs, then `anisocov figure sensing` / `anisocov figure avoidance` for Figs. 2 and 4;
and the `mixed` scenario's Fig. 5 montage and distances (seed 0) as mixed_*.png.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from anisocov.cli import main

IMG = Path(__file__).resolve().parents[1] / "docs" / "img"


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


def mixed() -> None:
    IMG.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "mixed-seed0"
        if main(["run", "mixed", "--seed", "0", "--out", str(out), "--quiet"]) != 0:
            raise SystemExit("anisocov run mixed failed")
        for name in ("fig5_coverage.png", "fig6a_distances.png"):
            shutil.copy(out / name, IMG / f"mixed_{name}")


if __name__ == "__main__":
    which = sys.argv[1:] or ["paper", "mixed"]
    if "paper" in which:
        run()
    if "mixed" in which:
        mixed()
