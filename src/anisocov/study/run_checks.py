"""What is checked before a run starts, so that a run that cannot succeed is refused with one
line and nothing written (the run service, `study.runner`, calls these in order).

- the options: `check_checkpoint_every`; the seed: `check_seed` (0 ... 2**63 - 1, what
  result.nc can store); the trust a scenario that names code needs: `require_trust`;
- the set-up: `setup_error` turns what building it raised into a ScenarioError;
- the replay page: `check_view_fits` (even the smallest page within `replay_size.MAX_PAGE_BYTES`);
- the output directory: free space for `estimated_bytes`, and a trial write of the result of
  the initial state (`probe_outdir`, or the output worker's verdict, `check_probe`).

`run_files` names every file a run may write (what overwrite replaces, what a resume cleans
up); `default_out` is the directory of a run given none.

Refusals are `RunRefused` (input) or `io.outdir.OutdirError` (the directory). Layer: `study`;
what it needs of the simulation, the result and the pages is imported inside the functions.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..io.outdir import OutdirError, check_free_space

if TYPE_CHECKING:
    from ..config.scenario import Scenario
    from ..config.sections import ScenarioError
    from ..sim.simulation import Simulation

MAX_SEED = 2**63 - 1
"""The largest seed: the NetCDF `seed` attribute is a signed 64-bit integer."""

SPACE_MARGIN = 4 * 2**20
"""Bytes for figures and file overheads in the free-space check (`estimated_bytes`)."""


class RunRefused(ValueError):
    """A run that cannot start: bad options, seed, trust or replay size (one line; exit status
    2 on the command line; nothing is written)."""


def run_files() -> list[str]:
    """Every file name a run may write into its directory (what overwrite replaces)."""
    from ..sim.checkpoint import CHECKPOINT_NAME
    from ..view.drawing import FIGURE_FORMATS, figure_path
    from ..view.frame_store import FRAMES_FILE
    from ..view.replay import VIEW_FILE
    from ..view.run_figures import FIGURE_FILES

    names = ["result.nc", "summary.json", CHECKPOINT_NAME, "coverage.gif", "coverage.mp4"]
    names += [VIEW_FILE, FRAMES_FILE]
    return names + [figure_path(f, fmt).name for f in FIGURE_FILES.values()
                    for fmt in FIGURE_FORMATS]  # fmt: skip


def default_out(scn: Scenario, seed: int) -> Path:
    """out/<scenario name>-seed<N>, the name made safe for a directory."""
    safe_name = "".join(c if c.isalnum() or c in "-_." else "_" for c in scn.name) or "run"
    return Path("out") / f"{safe_name}-seed{seed}"


def estimated_bytes(sim: Simulation, checkpoints: bool) -> int:
    """An upper bound of the bytes the run writes (uncompressed NetCDF, checkpoints)."""
    scn = sim.setup.scenario
    cells = sim.setup.grid.nx * sim.setup.grid.ny
    records = sim.n_steps // scn.simulation.record_every + 2
    pairs = sim.n * (sim.n - 1) // 2 if sim.n <= 16 else 0
    per_record = 49 * sim.n + 8 * pairs + 24  # 6 float64 + 1 int8 per agent, pairs, time
    nc = records * per_record + (len(scn.simulation.snapshot_times) + 2) * cells * 8
    memory = sim.setup.loop.memory  # own: Q_i per agent; network: Q_i and its unsent delta
    state = cells * 8 * {"own": sim.n + 1, "network": 2 * sim.n + 1}.get(memory, 1)
    return nc + (nc + state if checkpoints else 0) + SPACE_MARGIN


def setup_error(err: Exception) -> ScenarioError:
    """A scenario that validated but cannot be set up (placement, grid size, overflow)."""
    from ..config.sections import ScenarioError

    if isinstance(err, ScenarioError):
        return err
    return ScenarioError(f"the scenario cannot be set up: {type(err).__name__}: {err}")


def require_trust(scn: Scenario, trust_code: bool) -> None:
    """RunRefused when the scenario names code to run and `trust_code` is not given."""
    from ..policies import UntrustedCode
    from ..policies import require_trust as check

    try:
        check(scn, trust_code)
    except UntrustedCode as err:
        raise RunRefused(str(err)) from None


def check_seed(seed: int, given: bool) -> None:
    """RunRefused for a seed below 0 or above MAX_SEED (given: by the caller, not the scenario)."""
    what = "--seed" if given else "the scenario's seed"
    if seed < 0:
        raise RunRefused(f"{what} must be >= 0, got {seed}")
    if seed > MAX_SEED:
        raise RunRefused(
            f"{what} must be at most 2**63 - 1 = {MAX_SEED} (result.nc stores it as a 64-bit "
            f"integer), got {seed}"
        )


def check_checkpoint_every(every: float | None) -> None:
    if every is not None and not (every > 0 and math.isfinite(every)):
        raise RunRefused(f"--checkpoint-every must be a finite number > 0 seconds, got {every}")


def check_view_fits(sim: Simulation) -> None:
    """A run with the replay page: RunRefused before the run when even the smallest replay of
    this team and grid (two instants, no frames: `replay_size.page_bytes`) is over
    `replay_size.MAX_PAGE_BYTES`."""
    from ..sim.result import MAX_PAIRS_AGENTS
    from ..view.replay_size import MAX_PAGE_BYTES, page_bytes

    n, cells = sim.n, sim.setup.grid.in_domain.size
    pairs = n * (n - 1) // 2 if n <= MAX_PAIRS_AGENTS else 0
    least = page_bytes(n, 2, pairs, 0, cells)
    if least > MAX_PAGE_BYTES:
        raise RunRefused(
            f"--view: the replay of {n} agents on {cells} cells would be at least "
            f"{least / 1e6:.0f} MB, over the page limit of {MAX_PAGE_BYTES / 1e6:.0f} MB "
            "(anisocov.view.replay_size.MAX_PAGE_BYTES); run without --view, or with fewer "
            "agents or coarser cells (domain.cell)"
        )


def probe_outdir(sim: Simulation, out: Path, checkpoints: bool, worker: Any = None) -> None:
    """Refuse (OutdirError) before the run when its result could not be stored in `out`: check
    free space (`estimated_bytes`), and write the result of the state at hand
    (`result.probe_problem`), or have the output worker try it while the run goes on
    (`check_probe`)."""
    check_free_space(out, estimated_bytes(sim, checkpoints))
    if worker is not None and worker.probe(sim.record(), out):
        return
    from ..sim.result import probe_problem

    problem = probe_problem(sim.record(), out)
    if problem is not None:
        raise OutdirError(problem)


def check_probe(worker: Any, sim: Simulation, out: Path, wait: bool) -> None:
    """The output worker's verdict on the output directory (`probe_outdir`): OutdirError when
    the result could not be stored there (the run stops: nothing is written), and the check
    made here when the worker is gone. Nothing when the verdict is still to come (not wait)."""
    state, problem = worker.probe_problem(wait)
    if state == "lost":
        from ..sim.result import probe_problem

        problem = probe_problem(sim.record(), out)
        worker.close()
    if problem is not None:
        raise OutdirError(problem)


__all__ = [
    "MAX_SEED",
    "SPACE_MARGIN",
    "RunRefused",
    "check_checkpoint_every",
    "check_probe",
    "check_seed",
    "check_view_fits",
    "default_out",
    "estimated_bytes",
    "probe_outdir",
    "require_trust",
    "run_files",
    "setup_error",
]
