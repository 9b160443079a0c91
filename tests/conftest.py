"""Shared fixtures (`same_run`, `small`) and the Hypothesis profiles: `ci` (selected by CI=true) is
derandomized and keeps no example database, so a CI run is repeatable and a red run is
reproducible with the same command; `dev` (the default elsewhere) draws new examples each run
and prints the failing example's blob. To reproduce a local failure, rerun the test with the
`@reproduce_failure(...)` line hypothesis prints, or with `--hypothesis-seed=N` (the seed
pytest's header shows)."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("dev", print_blob=True)
settings.load_profile("ci" if os.environ.get("CI", "").lower() == "true" else "dev")


def _assert_same_run(a: Any, b: Any) -> None:
    """Two `RunResult`s hold the same numbers: every variable of the dataset bit for bit (NaN
    where NaN) and every summary entry but the wall times."""
    da, db = a.dataset, b.dataset
    assert set(da.data_vars) == set(db.data_vars)
    for v in da.data_vars:
        x, y = da[v].values, db[v].values
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), v
        else:
            assert np.array_equal(x, y), v
    sa = {k: v for k, v in a.summary.items() if "wall" not in k}
    sb = {k: v for k, v in b.summary.items() if "wall" not in k}
    assert sa == sb


@pytest.fixture
def same_run() -> Callable[[Any, Any], None]:
    """`_assert_same_run`: for tests that run a scenario two ways (a fast path and its
    reference)."""
    return _assert_same_run


@pytest.fixture
def small() -> list[str]:
    """Overrides that shrink `paper` to a quick learning-environment world (tests/test_env.py,
    tests/test_env_gym.py): an 8 m square at 0.25 m cells, 2 agents 3.5 m apart, 3 s. A fresh
    list for each test, so a test that extends it changes no other."""
    return [
        "domain.width=8",
        "domain.height=8",
        "domain.cell=0.25",
        "agents.count=2",
        "agents.start_separation=3.5",
        "simulation.duration=3",
    ]
