"""Checkpoints: the whole state of a run at a step boundary, to resume it later.

A checkpoint is a pickle of the `Simulation` object (scenario, poses, coverage levels, the
record so far, the supervisor's state and the random generator), written atomically next to the
results. Resuming continues the same run: the result equals that of an uninterrupted run
(tests/test_checkpoint.py). Only load checkpoints you wrote yourself: unpickling runs code.
"""

from __future__ import annotations

import os
import pickle
import tempfile
from pathlib import Path

from . import __version__
from .simulation import Simulation

CHECKPOINT_NAME = "checkpoint.pkl"


class CheckpointError(ValueError):
    """A checkpoint that cannot be read; the message says why."""


def save_checkpoint(sim: Simulation, outdir: str | Path) -> Path:
    """Write outdir/checkpoint.pkl atomically (temporary file, fsync, rename)."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / CHECKPOINT_NAME
    fd, tmp = tempfile.mkstemp(dir=out, prefix=f".{CHECKPOINT_NAME}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            pickle.dump({"version": __version__, "simulation": sim}, f, protocol=5)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_checkpoint(outdir: str | Path) -> Simulation:
    """The Simulation saved in outdir/checkpoint.pkl, ready to `run()` on."""
    path = Path(outdir) / CHECKPOINT_NAME
    if not path.is_file():
        raise CheckpointError(f"no checkpoint in {outdir} (expected {path})")
    try:
        with path.open("rb") as f:
            data = pickle.load(f)
    except (pickle.UnpicklingError, EOFError, AttributeError, ImportError) as err:
        raise CheckpointError(f"{path} is not a readable anisocov checkpoint: {err}") from None
    if not isinstance(data, dict) or not isinstance(data.get("simulation"), Simulation):
        raise CheckpointError(f"{path} is not an anisocov checkpoint")
    if data.get("version") != __version__:
        raise CheckpointError(
            f"{path} was written by anisocov {data.get('version')}; this is {__version__}"
        )
    return data["simulation"]
