"""How many CPUs this process may use: the one count behind the warm-up's choice to compile
in two forked halves (`sim.warmup`), the first run's expected-time message (`cli.run`) and
the size of a local dask cluster (`study.sweep_dask`). Imports nothing but `os`, so a caller
pays no import for it.
"""

from __future__ import annotations

import os


def usable_cores() -> int:
    """CPUs this process may run on: its affinity where the OS tells it (a container's or a
    `taskset`'s limit), else the machine's count, at least 1."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1  # pragma: no cover - not Linux


__all__ = ["usable_cores"]
