"""Side by side with IR-SIM: ms per simulation step, ours against a peer simulator.

In ONE process, with the repetitions interleaved (so background load hits both alike), this times

* IR-SIM (PyPI ``ir-sim``, import ``irsim``): 4 differential-drive robots (radius 0.2 m,
  |v| <= 1 m/s, |omega| <= 1 rad/s) on a 15 m x 15 m world, ``step_time`` 0.05 s, headless
  (``headless=True``: no figure, no window; ``render()`` is never called), with IR-SIM's own
  fog-of-map (``world.fog_map``) at 0.1 m cells: every step each robot reveals every fog cell in
  its 60 deg field-of-view sector of radius 6 m (``fov`` / ``fov_radius``,
  ``FogMap.reveal_fov``). The robots wander between random goals with IR-SIM's ``dash``
  behaviour (default goal seeking) and, as a second row, its ``rvo`` behaviour (goal seeking
  with reciprocal-velocity-obstacle avoidance, the closer analogue of our avoidance law).
  ``collision_mode: unobstructed`` so that robots that touch keep moving (in the default
  ``stop`` mode they freeze for good); the collision query itself still runs every step.
* anisocov: the built-in ``paper`` scenario, ``Simulation(load_scenario("paper",
  ["simulation.duration=<steps x 0.05>"]), seed).run()``; ms/step = ``wall_time_s / steps``.
  One discarded warm-up run first, so numba compilation / cache loading is excluded.

Usage (needs the optional extra: ``pip install -e ".[bench]"``):

    python benchmarks/compare_irsim.py                      # 2,000 steps x 5 repetitions
    python benchmarks/compare_irsim.py --steps 1000 --repeats 3
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import platform
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("MPLBACKEND", "Agg")

DT = 0.05  # both simulators: 0.05 s steps
SIDE = 15.0  # 15 m square
CELL = 0.1  # 0.1 m grid / fog cells
FOV = 1.0471975511965976  # 60 deg, full angle (IR-SIM's fov is the full angle)
FOV_RADIUS = 6.0  # m

IRSIM_WORLD = """\
world:
  height: {side}
  width: {side}
  step_time: {dt}
  fog_map: true
  fog_map_resolution: {cell}
  collision_mode: unobstructed

robot:
  - number: 4
    distribution: {{name: random, range_low: [1, 1, -3.14], range_high: [14, 14, 3.14],
                    min_distance: 6.0}}
    kinematics: {{name: diff}}
    shape: {{name: circle, radius: 0.2}}
    vel_max: [1.0, 1.0]
    behavior: {{name: {behavior}, wander: true,
               range_low: [0.5, 0.5, -3.14], range_high: [14.5, 14.5, 3.14]}}
    fov: {fov}
    fov_radius: {fov_radius}
"""


def import_irsim() -> Any:
    """Import irsim, or exit with the install hint. Its import prints to stdout the
    interactive matplotlib backends it failed to load on a headless machine; that noise is
    swallowed so the table stays clean (it falls back to Agg, and we run headless anyway)."""
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import irsim
    except ImportError:
        sys.exit(
            "compare_irsim.py needs IR-SIM (PyPI 'ir-sim'), an optional benchmark extra:\n"
            '    pip install ".[bench]"        (or: pip install -e ".[bench]")'
        )
    return irsim


@dataclass
class Series:
    name: str
    what: str
    ms: list[float] = field(default_factory=list)
    end: str = ""


def irsim_run(irsim: Any, world: Path, steps: int, warmup: int, seed: int) -> tuple[float, str]:
    """A fresh headless IR-SIM env: `warmup` untimed steps, then ms/step over `steps`."""
    env = irsim.make(str(world), headless=True, display=False, log_level="ERROR", seed=seed)
    assert env._world.fog_map is not None and env._world.fog_map.shape == (150, 150)
    for _ in range(warmup):
        env.step()
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step()
    ms = (time.perf_counter() - t0) / steps * 1e3
    end = f"fog explored {env._world.fog_map.explored_ratio:.1%}"
    env.end(0)
    return ms, end


def ours_run(steps: int, seed: int) -> tuple[float, str]:
    from anisocov import load_scenario
    from anisocov.sim.simulation import Simulation

    res = Simulation(load_scenario("paper", [f"simulation.duration={steps * DT:g}"]), seed).run()
    s = res.summary
    assert s["steps"] == steps, s["steps"]
    return s["wall_time_s"] / s["steps"] * 1e3, f"covered {s['coverage_fraction']:.1%}"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="timed steps per repetition")
    ap.add_argument("--repeats", type=int, default=5, help="interleaved repetitions")
    ap.add_argument("--warmup", type=int, default=50, help="untimed IR-SIM steps per repetition")
    ap.add_argument("--seed", type=int, default=0, help="seed of both (same workload each rep)")
    args = ap.parse_args(argv)
    if args.steps < 1 or args.repeats < 1 or args.warmup < 0:
        ap.error("--steps and --repeats must be >= 1, --warmup >= 0")

    irsim = import_irsim()
    import numpy as np

    tmp = tempfile.TemporaryDirectory(prefix="compare_irsim_")
    worlds: dict[str, Path] = {}
    for beh in ("dash", "rvo"):
        p = Path(tmp.name) / f"irsim_{beh}.yaml"
        p.write_text(
            IRSIM_WORLD.format(
                side=SIDE, dt=DT, cell=CELL, behavior=beh, fov=FOV, fov_radius=FOV_RADIUS
            )
        )
        worlds[beh] = p

    ours = Series(
        "anisocov `paper`",
        "4 unicycles: S_i deposit into Q on the 0.1 m grid (22,500 cells), footprint "
        "integrals (18), coverage law (19), avoidance + switching (sub-stepped), "
        "supervisor check, state record",
    )
    fog = "fog-of-map reveal of each 60°/6 m sector on the 0.1 m grid, collision query"
    dash = Series("IR-SIM `dash`", f"4 diff-drive robots: dash-to-random-goal behaviour, {fog}")
    rvo = Series("IR-SIM `rvo`", f"4 diff-drive robots: RVO-avoiding goal behaviour, {fog}")

    def run_ours() -> None:
        ms, ours.end = ours_run(args.steps, args.seed)
        ours.ms.append(ms)

    def run_irsim(series: Series, beh: str) -> None:
        ms, series.end = irsim_run(irsim, worlds[beh], args.steps, args.warmup, args.seed)
        series.ms.append(ms)

    # warm-up: numba kernels compiled / loaded from cache, IR-SIM imports and first calls
    ours_run(args.steps, args.seed)
    for beh in worlds:
        irsim_run(irsim, worlds[beh], min(args.steps, 200), args.warmup, args.seed)

    jobs = [run_ours, lambda: run_irsim(dash, "dash"), lambda: run_irsim(rvo, "rvo")]
    for r in range(args.repeats):
        for job in jobs if r % 2 == 0 else jobs[::-1]:  # alternate the order each repetition
            job()
        print(
            f"rep {r + 1}/{args.repeats}: ours {ours.ms[-1]:.3f}, IR-SIM dash {dash.ms[-1]:.3f}, "
            f"rvo {rvo.ms[-1]:.3f} ms/step",
            file=sys.stderr,
        )
    tmp.cleanup()

    med = {s.name: statistics.median(s.ms) for s in (ours, dash, rvo)}
    lines = [
        f"{args.steps} steps of 0.05 s per repetition, {args.repeats} interleaved repetitions, "
        f"seed {args.seed}",
        "",
        "| simulator | what one step computes | median ms/step | min | max | ours / this "
        "(medians) | ours / this (paired reps, min-max) | state at the end |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in (ours, dash, rvo):
        if s is ours:
            ratio, paired = "—", "—"
        else:
            ratio = f"{med[ours.name] / med[s.name]:.2f}"
            pr = [a / b for a, b in zip(ours.ms, s.ms, strict=True)]
            paired = f"{min(pr):.2f}-{max(pr):.2f}"
        lines.append(
            f"| {s.name} | {s.what} | {med[s.name]:.3f} | {min(s.ms):.3f} | {max(s.ms):.3f} "
            f"| {ratio} | {paired} | {s.end} |"
        )
    target = med[ours.name] / med[dash.name]
    lines += [
        "",
        f"Ratio ours / IR-SIM (dash): **{target:.2f}** "
        f"(target ≤ 0.25, issue 16: {'met' if target <= 0.25 else 'not met'}); "
        f"ours / IR-SIM (rvo): {med[ours.name] / med[rvo.name]:.2f}",
        "",
        f"Machine: processor {platform.processor() or platform.machine()!r}, "
        f"{os.cpu_count()} CPUs, {platform.system()} {platform.release()}, "
        f"Python {platform.python_version()}, ir-sim {irsim.__version__}, numpy {np.__version__}",
    ]
    print("\n".join(lines))


if __name__ == "__main__":
    main()
