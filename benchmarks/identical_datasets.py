"""Prove that a reshaping of the loop keeps results identical: run a fixed set of cases, save
their datasets and summaries, and compare two such sets value by value (no tolerance).

    python benchmarks/identical_datasets.py write DIR       # at the old commit, then the new
    python benchmarks/identical_datasets.py compare OLD NEW  # exit 1 on any difference

Cases: the five built-in scenarios, a 100-agent team, own memory, simulated transit, pose
noise with a freeze fault, and the NumPy reference engine. Every data variable and coordinate
must be bit-identical (NaN equal to NaN), every summary value equal; global attributes equal
except the version, the scenario text (which may gain keys whose values are their defaults,
reported) and the file's metadata (`METADATA_ATTRS`: conventions, discovery attributes and the
time of writing, which differ between any two writes). Variables are read as numbers
(`decode_times=False`): their attributes (units strings, names, the encoding of `time`, which
issue 28 changed from "seconds since 1970-01-01" to "s" for the same seconds) are metadata too,
and a change in them is reported as a note, not a difference. Variables present on one side
only are listed (a new record may add some).
`NEW_SIDE` adds overrides to a case only where the running code knows their section (e.g.
`occlusion.enabled=false` on the obstacles cases, which the old commit cannot parse).
Uses only the public API (`anisocov.load_scenario`, `.Scenario`, `.Simulation`, its `run()` and
`RunResult.save`), so it runs on any commit since the CLI existed, before and after the package
was reshaped into subpackages (issue 25).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import tomllib
import xarray as xr

CASES: dict[str, tuple[str, list[str]]] = {
    "paper": ("paper", []),
    "crowded": ("crowded", []),
    "obstacles": ("obstacles", []),
    "frozen": ("frozen", []),
    "paper-timeline": ("paper-timeline", ["simulation.duration=300"]),
    "team100": (
        "paper",
        ["agents.count=100", "domain.width=150", "domain.height=150", "simulation.duration=40"],
    ),
    "own-memory": ("paper", ["coverage.memory=own", "simulation.duration=200"]),
    "transit": ("paper", ["supervisor.transit=simulate", "simulation.duration=300"]),
    "noise-fault": (
        "crowded",
        ["faults.pose_noise_xy=0.2", "faults.pose_noise_theta=0.05", "simulation.duration=120"],
    ),
    "numpy": ("obstacles", ["simulation.kernel=numpy", "simulation.duration=60"]),
    # the worlds of issue 13 (occlusion, polygons, priority map, mixed team); a commit that
    # does not have them skips them (and `compare` reports them missing on that side)
    "warehouse": ("warehouse", ["simulation.duration=60"]),
    "campus": ("campus", ["simulation.duration=60"]),
    "mixed": ("mixed", ["simulation.duration=60"]),
    "occluded70": (  # the parallel occluded sampler (64 agents and more)
        "obstacles",
        ["agents.count=70", "domain.width=100", "domain.height=100", "simulation.duration=20"],
    ),
}
# Overrides added to a case only where the code knows the key (the new side of a comparison):
# the obstacles scenarios turn occlusion on by default since issue 13, and the old commit has
# no `occlusion` section; with it off they must be identical to the old commit's runs.
NEW_SIDE: dict[str, list[str]] = {
    "obstacles": ["occlusion.enabled=false"],
    "numpy": ["occlusion.enabled=false"],
}
IGNORED_SUMMARY = {"wall_time_s", "anisocov_version"}
METADATA_ATTRS = {
    "Conventions", "title", "summary", "keywords", "id", "date_created", "creator_name",
    "creator_type", "source", "processing_level", "product_version", "standard_name_vocabulary",
    "time_coverage_duration", "time_coverage_resolution", "history",
}  # fmt: skip
"""The file's metadata (issue 28: CF-1.10 and ACDD-1.3): not results, and partly the time of
writing, so never compared."""
IGNORED_ATTRS = {"anisocov_version", "scenario", *METADATA_ATTRS}


def write(out: Path) -> None:
    from anisocov import Scenario, Simulation, load_scenario  # public names on every commit

    for case, (name, overrides) in CASES.items():
        extra = [o for o in NEW_SIDE.get(case, []) if o.split(".")[0] in Scenario.model_fields]
        try:
            scn = load_scenario(name, overrides + extra)
        except Exception as exc:  # a built-in world this commit does not have
            print(f"{case}: skipped ({type(exc).__name__}: {exc})", flush=True)
            continue
        result = Simulation(scn).run()
        result.save(out / case)
        # the in-memory summary, every bit (summary.json itself rounds to 12 digits since
        # issue 15), so that summaries compare exactly across commits
        exact = json.dumps(result.summary, indent=2, default=float) + "\n"
        (out / case / "summary.json").write_text(exact)
        print(f"{case}: {result.summary['steps']} steps, "
              f"covered {result.summary['coverage_fraction']:.4f}", flush=True)  # fmt: skip


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def _attrs_text(attrs: dict) -> dict:
    """Attributes with array values made comparable."""
    return {k: np.asarray(v).tolist() for k, v in attrs.items()}


def _builtin(value: object) -> object:
    """A path to a file of the package's scenarios directory (a built-in's `domain.geojson`,
    resolved to an absolute path when loaded) as that directory's file name: two checkouts
    of the package name the same file by different paths."""
    if isinstance(value, str) and "/anisocov/scenarios/" in value:
        return "<built-in>/" + value.rpartition("/anisocov/scenarios/")[2]
    return value


def compare_case(a: Path, b: Path) -> list[str]:
    """The differences between two saved runs (empty: identical)."""
    bad: list[str] = []
    with (
        xr.open_dataset(a / "result.nc", decode_times=False) as da,
        xr.open_dataset(b / "result.nc", decode_times=False) as db,
    ):
        changed: dict[str, set[str]] = {}
        for name in sorted(set(da.variables) | set(db.variables)):
            if name not in da.variables or name not in db.variables:
                side = "new" if name in db.variables else "old"
                print(f"    note: variable '{name}' only in the {side} dataset")
                continue
            va, vb = da[name].values, db[name].values
            if va.shape != vb.shape or va.dtype != vb.dtype:
                bad.append(f"{name}: shape/dtype {va.shape} {va.dtype} vs {vb.shape} {vb.dtype}")
            elif not np.array_equal(va, vb, equal_nan=va.dtype.kind == "f"):
                diff = np.flatnonzero(va.ravel() != vb.ravel())
                bad.append(f"{name}: {diff.size} values differ (first at flat index {diff[0]})")
            aa, ab = _attrs_text(da[name].attrs), _attrs_text(db[name].attrs)
            if aa != ab:
                changed[name] = {k for k in set(aa) | set(ab) if aa.get(k) != ab.get(k)}
        if changed:
            keys = sorted(set().union(*changed.values()))
            print(f"    note: variable metadata changed on {len(changed)} variables "
                  f"({', '.join(keys)})")  # fmt: skip
        for key in sorted(set(da.attrs) | set(db.attrs)):
            if key in METADATA_ATTRS:
                continue
            if key in db.attrs and key not in da.attrs:
                print(f"    note: attribute {key} = {db.attrs[key]!r} only in the new dataset")
            elif key not in IGNORED_ATTRS and da.attrs.get(key) != db.attrs.get(key):
                bad.append(f"attribute {key}: {da.attrs.get(key)!r} vs {db.attrs.get(key)!r}")
        sa = _flat(tomllib.loads(da.attrs["scenario"]))
        sb = _flat(tomllib.loads(db.attrs["scenario"]))
        for key in sorted(set(sa) | set(sb)):
            if key in sa and key in sb and _builtin(sa[key]) != _builtin(sb[key]):
                bad.append(f"scenario {key}: {sa[key]!r} vs {sb[key]!r}")
            elif key not in sb:
                bad.append(f"scenario key {key} dropped")
            elif key not in sa:
                print(f"    note: scenario gained {key} = {sb[key]!r}")
    ja = json.loads((a / "summary.json").read_text())
    jb = json.loads((b / "summary.json").read_text())
    fa, fb = _flat(ja), _flat(jb)
    for key in sorted(set(fa) | set(fb)):
        if key.split(".")[0] in IGNORED_SUMMARY:
            continue
        if key not in fa or key not in fb:
            print(f"    note: summary key '{key}' only in the {'new' if key in fb else 'old'}")
        elif fa[key] != fb[key]:
            bad.append(f"summary {key}: {fa[key]!r} vs {fb[key]!r}")
    return bad


def compare(old: Path, new: Path) -> int:
    failed = 0
    for case in CASES:
        if not (old / case).is_dir() or not (new / case).is_dir():
            print(f"{case}: MISSING in {'old' if not (old / case).is_dir() else 'new'}")
            failed += 1
            continue
        bad = compare_case(old / case, new / case)
        print(f"{case}: {'identical' if not bad else 'DIFFERENT'}")
        for line in bad:
            print(f"    {line}")
        failed += bool(bad)
    print(f"{len(CASES) - failed} of {len(CASES)} cases identical")
    return 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("write", help="run the cases and save them under DIR")
    w.add_argument("dir", type=Path)
    c = sub.add_parser("compare", help="compare two directories written by `write`")
    c.add_argument("old", type=Path)
    c.add_argument("new", type=Path)
    args = ap.parse_args(argv)
    if args.cmd == "write":
        write(args.dir)
        return 0
    return compare(args.old, args.new)


if __name__ == "__main__":
    sys.exit(main())
