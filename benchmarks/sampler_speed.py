"""The footprint samplers alone, warm: us per sector, paired with another checkout (issue 27).

Times the three compiled samplers that share `kernels.coverage`'s cell arithmetic and row pass
on the paper's sector (R = 6 m, alpha = pi/6) over a 15 m square at 0.1 m cells, for a seeded
set of poses (`--poses`, seed 0), one thread:

  rows      `kernels.coverage.sample_all` (the loop's sampler: S and its gradient);
  occluded  `kernels.occlusion.sample_all_occluded` with the `obstacles` scenario's kind of
            occluder (two discs, softness 0.3 m): the row path with visibility;
  clear     the same with no occluder (the row path's vectorised copy, `copy_run`);
  flat      `kernels.env_batched.sample_flat` (the batched env's sampler: S only).

Each checkout runs in its own fresh process (kernels compiled before timing), the checkouts
alternating `--rounds` times; each figure is the median over `--repeats` timed passes of all
poses, and the table gives the median over rounds. Also checks that the two checkouts return
the same cells and bits (a hash of every output).

    NUMBA_NUM_THREADS=1 python benchmarks/sampler_speed.py --before /work/main/src
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def _measure(poses_n: int, repeats: int) -> dict[str, object]:
    """In this process: CPU us per sector of each sampler (process time, medians of
    `repeats`) and a hash of its outputs."""
    import math

    import numpy as np

    from anisocov.kernels.coverage import sample_all
    from anisocov.kernels.env_batched import candidate_count, sample_flat
    from anisocov.kernels.occlusion import sample_all_occluded

    radius, alpha, cell, side = 6.0, math.pi / 6, 0.1, 15.0
    nx = ny = round(side / cell)
    rng = np.random.default_rng(0)
    poses = np.column_stack(
        [rng.uniform(0, side, poses_n), rng.uniform(0, side, poses_n), rng.uniform(-3, 3, poses_n)]
    )
    dom = np.ones(nx * ny, dtype=np.bool_)
    m = math.ceil(alpha * radius**2 / cell**2 + 3 * (2 * radius + 2 * alpha * radius) / cell + 16)
    agents = np.arange(poses_n, dtype=np.int64)
    idx = np.zeros((poses_n, m), np.int32)
    s = np.zeros((poses_n, m))
    g = np.zeros((poses_n, 3, m))
    counts = np.zeros(poses_n, np.int64)
    radii = np.full(poses_n, radius)
    alphas = np.full(poses_n, alpha)
    discs = np.array([[5.0, 5.0, 1.0], [10.0, 9.0, 1.5]])
    none3 = np.zeros((0, 3))
    segs = np.zeros((0, 4))
    verts = np.zeros((0, 2))
    nbrs = np.zeros((0, 4))
    lc = candidate_count(radius, cell, nx, ny, m)
    c_dx, c_dy, c_sv = np.zeros(lc), np.zeros(lc), np.zeros(lc)
    c_cell = np.zeros(lc, np.int64)
    c_in = np.zeros(lc, np.bool_)
    fidx = np.zeros(m, np.int32)
    fs = np.zeros(m)

    def rows() -> bytes:
        sample_all(poses, agents, radius, alpha, 0.0, 0.0, cell, nx, ny, dom, idx, s, g, counts)
        return _digest(counts, idx, s, g)

    def occluded(circles: np.ndarray) -> bytes:
        sample_all_occluded(
            poses, agents, radii, alphas, 0.0, 0.0, cell, nx, ny, dom, circles, segs, verts,
            nbrs, 0.3, idx, s, g, counts,
        )  # fmt: skip
        return _digest(counts, idx, s, g)

    def flat() -> bytes:
        h = hashlib.sha256()
        for i in range(poses_n):
            k = sample_flat(
                poses[i], radius, alpha, 0.0, 0.0, cell, nx, ny, dom, fidx, fs, c_dx, c_dy,
                c_cell, c_sv, c_in,
            )  # fmt: skip
            h.update(fidx[:k].tobytes() + fs[:k].tobytes())
        return h.digest()

    cases = {"rows": rows, "occluded": lambda: occluded(discs), "clear": lambda: occluded(none3)}
    cases["flat"] = flat
    out: dict[str, object] = {}
    for name, fn in cases.items():
        digest = fn()  # compiles
        times = []
        for _ in range(repeats):
            t0 = time.process_time()
            fn()
            times.append(time.process_time() - t0)
        out[name] = (statistics.median(times) / poses_n * 1e6, digest.hex()[:16])
    return out


def _digest(counts: object, idx: object, s: object, g: object) -> bytes:
    import numpy as np

    h = hashlib.sha256()
    for i, k in enumerate(np.asarray(counts)):
        h.update(np.asarray(idx)[i, :k].tobytes() + np.asarray(s)[i, :k].tobytes())
        h.update(np.ascontiguousarray(np.asarray(g)[i, :, :k]).tobytes())
    return h.digest()


def _child(src: str, poses_n: int, repeats: int) -> dict[str, list[object]]:
    env = dict(os.environ, PYTHONPATH=src)
    here = str(Path(__file__).parent)
    code = (
        f"import json, sys; sys.path.insert(0, {here!r}); import sampler_speed as b; "
        f"print(json.dumps(b._measure({poses_n}, {repeats})))"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(res.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default=None, help="another checkout's src, run alternately")
    ap.add_argument("--poses", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    srcs = {"after": str(SRC)}
    if args.before:
        srcs = {"before": args.before, "after": str(SRC)}
    runs: dict[str, list[dict[str, list[object]]]] = {k: [] for k in srcs}
    for _ in range(args.rounds):
        for label, src in srcs.items():
            runs[label].append(_child(src, args.poses, args.repeats))
    load = os.getloadavg()
    print(
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS')}"
        f", load {load[0]:.2f} {load[1]:.2f} at the end\nCommand: {' '.join(sys.argv)}\n"
        f"{args.poses} poses, {args.repeats} passes a round (median), {args.rounds} rounds "
        "alternating (median of rounds); target: after <= before (issue 27, no slowdown)\n"
    )
    labels = list(srcs)
    paired = "before" in runs
    print(
        "| sampler | " + " | ".join(f"{k} [CPU us/sector]" for k in labels)
        + (" | after/before (median of rounds' ratios; range) |" if paired else " |")
        + " same bits |"
    )  # fmt: skip
    print("|---|" + "---:|" * len(labels) + ("---:|" if paired else "") + "---|")
    for name in runs["after"][0]:
        meds = [statistics.median(float(r[name][0]) for r in runs[k]) for k in labels]
        same = len({str(r[name][1]) for k in labels for r in runs[k]}) == 1
        ratio = ""
        if paired:
            rs = [
                float(a[name][0]) / float(b[name][0])
                for a, b in zip(runs["after"], runs["before"], strict=True)
            ]
            ratio = f" {statistics.median(rs):.3f} ({min(rs):.3f}-{max(rs):.3f}) |"
        print(f"| {name} | " + " | ".join(f"{v:.2f}" for v in meds) + f" |{ratio} {same} |")


if __name__ == "__main__":
    main()
