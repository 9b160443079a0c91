"""The size plan of a replay page (docs/view.md, "Sizes"): what a page will come to, estimated
before it is built from what it holds (`page_bytes`, per agent, instant, pair, cell and frame,
as measured on Bokeh 3.9 pages), its time base (`view_indices`: the record thinned evenly to
about MAX_INSTANTS instants, keeping the instants asked for), and the plan that keeps a page
under MAX_PAGE_BYTES (`fit_page`: halve the instants or the recorded frames, whichever costs
more, until it fits; refuse with `ViewError` when even that is over).

`anisocov run --view` asks `page_bytes` before the run, so a team too large for any page is
refused before it simulates; `replay_data` asks `fit_page` for the page it builds.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from ..model.geometry import FloatArray
from .pages import ViewError

MAX_INSTANTS = 3000
"""The page's time base keeps at most about this many recorded instants (plus frame and jump
instants); the rest of the record is thinned evenly."""

MAX_PAGE_BYTES = 200 * 10**6
"""The most a replay page may come to by `page_bytes`' estimate [bytes]. Above it the page's
time base and then its recorded frames (those of `run --view`, not the snapshots) are thinned
until it fits; a page that does not fit even then is refused (`ViewError`)."""
# what one thing costs on the page, as measured on Bokeh 3.9 pages (docs/view.md, "Sizes"),
# arrays counted as base64 of their raw bytes (4/3), with no credit for gzip
PAGE_FIXED_BYTES = 1_750_000  # BokehJS inlined and the page's own models
AGENT_BYTES = 3_500  # its series' headers, its sectors, rear sector, trail and row as JSON
AGENT_INSTANT_BYTES = 30  # x, y, theta, u, omega float32, mode, break int8: 22 B as base64
PAIR_BYTES, PAIR_INSTANT_BYTES = 200, 11  # a distance column's header; a float64 as base64
INSTANT_BYTES = 22  # t float64, covered fraction and E/E0 float32
CELL_BYTES, FRAME_CELL_BYTES = 5.4, 1.4  # the float32 image; one uint8 code of each frame
JUMP_BYTES = 120  # t, agent, x0, y0, x1, y1 written out as JSON

log = logging.getLogger("anisocov.view.replay")
_HERE = "anisocov.view.replay_size"  # this module, as the messages name it


def view_indices(n_times: int, keep: Any = (), max_instants: int = MAX_INSTANTS) -> np.ndarray:
    """Sorted unique record indices of the page's time base: every `stride`-th of n_times
    (stride = ceil(n_times / max_instants)), the last one, and every index in `keep`."""
    if n_times < 1:
        raise ValueError("the result records no instant")
    stride = max(1, math.ceil(n_times / max(1, max_instants)))
    base = np.arange(0, n_times, stride)
    extra = np.asarray(list(keep), dtype=int).ravel()
    extra = extra[(extra >= 0) & (extra < n_times)]
    return np.unique(np.concatenate([base, [n_times - 1], extra]))


def page_bytes(
    n_agents: int, n_instants: int, n_pairs: int, n_frames: int, n_cells: int, n_jumps: int = 0
) -> int:
    """Estimated size [bytes] of a replay page of n_agents over n_instants view instants, with
    n_pairs distance series, n_frames coverage levels of n_cells cells and n_jumps supervisor
    jumps, before it is built: BokehJS and the fixed models (PAGE_FIXED_BYTES), per agent
    (AGENT_BYTES), per agent and instant, per pair, per pair and instant, per instant, per cell
    (the image) and per cell and frame, each array counted as the base64 of its raw bytes.
    Bokeh gzips every array and coverage maps compress well, so the page written is smaller
    (an upper bound for the arrays; the JSON parts are measured)."""
    k, n, p = int(n_instants), int(n_agents), int(n_pairs)
    return int(
        PAGE_FIXED_BYTES
        + n * (AGENT_BYTES + k * AGENT_INSTANT_BYTES)
        + p * (PAIR_BYTES + k * PAIR_INSTANT_BYTES)
        + k * INSTANT_BYTES
        + n_cells * (CELL_BYTES + FRAME_CELL_BYTES * max(1, int(n_frames)))
        + JUMP_BYTES * int(n_jumps)
    )


def page_limit(max_bytes: int | None = None) -> int:
    """The page limit [bytes]: `max_bytes`, or MAX_PAGE_BYTES (read at the call, so that one
    setting of it holds for every page and frame store)."""
    return MAX_PAGE_BYTES if max_bytes is None else int(max_bytes)


def megabytes(n_bytes: float) -> str:
    """A size in the page's messages: '325 MB', '1.0 MB'."""
    return f"{n_bytes / 1e6:.0f} MB" if n_bytes >= 10e6 else f"{n_bytes / 1e6:.1f} MB"


def fit_page(
    t_all: FloatArray,
    f_times: FloatArray,
    f_kinds: tuple[str, ...],
    jump_steps: np.ndarray,
    sizes: tuple[int, int, int],
    max_instants: int,
    max_bytes: int,
) -> tuple[np.ndarray, np.ndarray, str]:
    """(view instants, indices of the coverage levels kept, what was thinned) for a page
    under max_bytes by `page_bytes`: while it is over, halve whichever costs more of the
    instants (down to the ends, the levels' and jumps' instants) and the recorded frames
    (kind 'frame'; snapshots and the final level stay). ViewError when even that is over."""
    n_agents, n_pairs, n_cells = sizes
    n_t = t_all.size
    keep_jumps = [*jump_steps, *(jump_steps + 1)]
    sel = np.arange(f_times.size)
    recorded = np.array([k == "frame" for k in f_kinds], dtype=bool)

    def plan(m: int, sel: np.ndarray) -> tuple[np.ndarray, int]:
        near = [int(np.argmin(np.abs(t_all - t))) for t in f_times[sel]]
        idx = view_indices(n_t, [*near, *keep_jumps], m)
        return idx, page_bytes(n_agents, idx.size, n_pairs, sel.size, n_cells, jump_steps.size)

    m = max_instants
    idx, est = plan(m, sel)
    first_k, first_est = idx.size, est
    per_instant = n_agents * AGENT_INSTANT_BYTES + n_pairs * PAIR_INSTANT_BYTES + INSTANT_BYTES
    while est > max_bytes:
        rec = sel[recorded[sel]]
        can_thin_time = m > 2 and idx.size > plan(2, sel)[0].size
        if rec.size and (rec.size * n_cells * FRAME_CELL_BYTES >= idx.size * per_instant
                         or not can_thin_time):  # fmt: skip
            sel = np.sort(np.r_[sel[~recorded[sel]], rec[::2] if rec.size > 1 else []]).astype(int)
        elif can_thin_time:
            m = max(2, min(m, idx.size) // 2)
        else:
            raise ViewError(
                f"the replay of {n_agents} agents on {n_cells} cells with {sel.size} coverage "
                f"level(s) and {idx.size} instants would be about {megabytes(est)} even thinned, "
                f"over the page limit of {megabytes(max_bytes)} ({_HERE}.MAX_PAGE_BYTES, an "
                f"estimate by {_HERE}.page_bytes): make the run with fewer agents, coarser cells "
                "(domain.cell) or fewer simulation.snapshot_times, or raise the limit: "
                "anisocov.view.replay.write_replay(ds, path, max_bytes=...)"
            )
        idx, est = plan(m, sel)
    cut = [f"{idx.size} of {first_k} instants"] if idx.size < first_k else []
    if sel.size < f_times.size:
        cut.append(f"{int(recorded[sel].sum())} of {int(recorded.sum())} recorded frames")
    note = ""
    if cut:
        note = (
            f"thinned to {' and '.join(cut)} to stay under the page limit of "
            f"{megabytes(max_bytes)} (estimated {megabytes(first_est)} in full; "
            f"{_HERE}.MAX_PAGE_BYTES)"
        )
        log.warning("view: %s", note)
    return idx, sel, note
