"""Hypothesis profiles: `ci` (selected by CI=true) is derandomized and keeps no example
database, so a CI run is repeatable and a red run is reproducible with the same command;
`dev` (the default elsewhere) draws new examples each run and prints the failing example's
blob. To reproduce a local failure, rerun the test with the `@reproduce_failure(...)` line
hypothesis prints, or with `--hypothesis-seed=N` (the seed pytest's header shows)."""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("dev", print_blob=True)
settings.load_profile("ci" if os.environ.get("CI", "").lower() == "true" else "dev")
