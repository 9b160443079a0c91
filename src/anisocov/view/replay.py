"""`anisocov view DIR`: a self-contained HTML replay of a saved run (issue 15; docs/view.md).

Two layers, as in the figures (drawing.py):

- data preparation (NumPy only, unit-tested): `quantise` / `dequantise` of the coverage level,
  `sector_outline` (forward and rear sectors), `replay_data` (the instants, poses, modes, jumps
  and coverage frames the page shows, from a result Dataset) and `state_at` (what the page
  draws at one instant; the page's CustomJS computes the same from the same arrays);
- the page (`replay_document`, `write_replay`): Bokeh, imported lazily, written with Bokeh's
  inline resources, so the file works opened from disk with no server and no network.

The coverage frames are the run's snapshots (`coverage_snapshot`), the frames of
`anisocov run --view` (`frames.nc`, `FRAMES_FILE`, or `coverage_frames` of an in-memory
result) and the final level, each quantised to one byte per cell (`quantise`); the page
decodes the frame at or before the selected time.
"""

from __future__ import annotations

import html
import logging
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config.scenario import ScenarioError
from ..model.geometry import FloatArray
from .drawing import PARULA_ANCHORS, find_jumps, grid_extent, seconds

if TYPE_CHECKING:
    import xarray as xr

VIEW_FILE = "view.html"
"""The page `anisocov run --view` and `anisocov view DIR` write by default."""
FRAMES_FILE = "frames.nc"
"""The coverage frames `anisocov run --view` keeps for the replay (quantised, one byte a cell)."""
FRAMES_PER_RUN = 200
"""Coverage frames `anisocov run --view` records: one every duration / FRAMES_PER_RUN."""
MAX_INSTANTS = 3000
"""The page's time base keeps at most about this many recorded instants (plus frame and jump
instants); the rest of the record is thinned evenly."""

LEVELS = 254
"""Quantisation levels of Q / C* in [0, 1]: code c stands for c / LEVELS * C*."""
OUTSIDE = 255
"""Code of a cell outside D (drawn grey)."""

MODE_LABELS = ("coverage", "avoidance", "avoidance", "transit")
"""The page's name of each `mode` value (MODE_NAMES): both avoidance variants are avoidance."""
MODE_COLOURS = {"coverage": "#ffffff", "avoidance": "#e6194b", "transit": "#f032e6"}
OUTSIDE_COLOUR = "#9e9e9e"
AGENT_COLOURS = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
)  # fmt: skip
SECTOR_POINTS = 24
"""Arc points of a sector outline (as plotting's static figures)."""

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


class ViewError(ScenarioError):
    """A page that cannot be made from what it was given: a damaged frame store, or a page
    over MAX_PAGE_BYTES (one message, exit status 2 on the command line; nothing written)."""


# ----------------------------------------------------------------------- pure data functions


def palette(n: int = 256) -> list[str]:
    """n hex colours of the Fig. 5 map (blue Q = 0 to yellow Q = C*), the parula-like anchors
    of drawing.PARULA_ANCHORS interpolated linearly at equal spacing."""
    anchors = np.asarray(PARULA_ANCHORS, dtype=float)
    pos = np.linspace(0.0, 1.0, anchors.shape[0])
    x = np.linspace(0.0, 1.0, n)
    rgb = np.stack([np.interp(x, pos, anchors[:, c]) for c in range(3)], axis=1)
    return ["#" + "".join(f"{round(255 * v):02x}" for v in row) for row in rgb]


def quantise(q: Any, c_star: float, in_domain: Any = None) -> np.ndarray:
    """Coverage level Q -> uint8 codes of the same shape: round(clip(Q / C*, 0, 1) * LEVELS);
    cells outside D (in_domain == 0) and non-finite values get OUTSIDE. Q > C* saturates at
    LEVELS (drawn yellow, as Fig. 5 clips it). Within [0, C*] the round trip through
    `dequantise` is off by at most C* / (2 LEVELS)."""
    if not (math.isfinite(c_star) and c_star > 0):
        raise ValueError(f"c_star must be a finite number > 0, got {c_star}")
    qa = np.asarray(q, dtype=float)
    bad = ~np.isfinite(qa)
    if in_domain is not None:
        bad |= np.broadcast_to(np.asarray(in_domain) == 0, qa.shape)
    codes = np.rint(np.clip(np.where(bad, 0.0, qa) / c_star, 0.0, 1.0) * LEVELS).astype(np.uint8)
    codes[bad] = OUTSIDE
    return codes


def dequantise(codes: Any, c_star: float) -> FloatArray:
    """uint8 codes of `quantise` -> Q (float), NaN for OUTSIDE."""
    c = np.asarray(codes, dtype=np.uint8)
    q = c.astype(float) * (c_star / LEVELS)
    q[c == OUTSIDE] = np.nan
    return q


def sector_outline(
    pose: Any, radius: float, half_angle: float, rear: bool = False, n: int = SECTOR_POINTS
) -> FloatArray:
    """(n + 2, 2) closed outline of the forward sector SF_i of pose [x, y, theta] (Sec. II):
    the apex, n arc points at angles theta - alpha ... theta + alpha (evenly spaced) at distance
    R, the apex again; rear=True: the rear sector SB_i, its mirror about the body y-axis (axis
    theta + pi). The page's CustomJS draws the same vertices."""
    x, y, th = (float(v) for v in np.asarray(pose, dtype=float)[:3])
    if rear:
        th += math.pi
    ang = th - half_angle + (2.0 * half_angle) * np.arange(n) / (n - 1)
    pts = np.empty((n + 2, 2))
    pts[0] = pts[-1] = (x, y)
    pts[1:-1, 0] = x + radius * np.cos(ang)
    pts[1:-1, 1] = y + radius * np.sin(ang)
    return pts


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


def _mb(n_bytes: float) -> str:
    return f"{n_bytes / 1e6:.0f} MB" if n_bytes >= 10e6 else f"{n_bytes / 1e6:.1f} MB"


@dataclass(frozen=True)
class ReplayData:
    """What the replay page shows, as arrays (shapes: K view instants, N agents, P pairs,
    F frames, J jumps, ny x nx cells).

    times (K,) [s] and index (K,) into the result's `time`; poses (K, N, 3); speed (K, N) u;
    omega (K, N); mode (K, N) int (MODE_NAMES); breaks (K, N) bool: a jump happened between
    view instants k - 1 and k (the trail is broken there); covered (K,) covered fraction;
    error (K,) E/E0; pair_distance (K, P), pair_labels (P,); jumps: dict of (J,) arrays t,
    agent, x0, y0, x1, y1 (every supervisor jump of the record: from, to); frame_times (F,),
    frame_kinds (F,) 'snapshot' / 'frame' / 'final', frame_codes (F, ny, nx) uint8
    (`quantise`); extent (x0, x1, y0, y1) of the grid; activation_times (A,); obstacles (M, 3)
    circles; rings: polygon rings ((n, 2) each, `drawing.dataset_rings`) with ring_roles (0
    domain boundary, 1 hole, 2 obstacle); c_star, radius R, half_angle alpha, safety_radius r
    (the scenario's); radii, half_angles (N,): each agent's own R_i, alpha_i (a mixed team);
    title; thinned: what was left out to keep the page under its size limit ("" for nothing).
    """

    times: FloatArray
    index: np.ndarray
    poses: FloatArray
    speed: FloatArray
    omega: FloatArray
    mode: np.ndarray
    breaks: np.ndarray
    covered: FloatArray
    error: FloatArray
    pair_distance: FloatArray
    pair_labels: tuple[str, ...]
    jumps: dict[str, np.ndarray]
    frame_times: FloatArray
    frame_kinds: tuple[str, ...]
    frame_codes: np.ndarray
    extent: tuple[float, float, float, float]
    activation_times: FloatArray
    obstacles: FloatArray
    c_star: float
    radius: float
    half_angle: float
    safety_radius: float
    title: str
    radii: FloatArray = field(default_factory=lambda: np.zeros(0))
    half_angles: FloatArray = field(default_factory=lambda: np.zeros(0))
    rings: tuple[FloatArray, ...] = ()
    ring_roles: tuple[int, ...] = ()
    thinned: str = ""

    @property
    def n_agents(self) -> int:
        return int(self.poses.shape[1])

    def frame_at(self, t: float) -> int:
        """Index of the coverage frame the page shows at time t: the last one at or before t
        (the first one before any)."""
        return max(0, int(np.searchsorted(self.frame_times, t + 1e-9, side="right")) - 1)

    def instant_at(self, t: float) -> int:
        """Index of the view instant nearest t (as the page's slider picks it)."""
        return int(np.argmin(np.abs(self.times - t)))


def _frames(
    ds: xr.Dataset, frames: xr.Dataset | None, c_star: float
) -> tuple[FloatArray, tuple[str, ...], np.ndarray]:
    """(times, kinds, codes) of every coverage level the result holds, by time; at equal
    times a snapshot wins over a frame, a frame over the final level."""
    in_domain = np.asarray(ds["in_domain"].values) if "in_domain" in ds else None
    found: dict[float, tuple[int, str, np.ndarray]] = {}

    def add(t: float, kind: str, rank: int, q: Any, quantised: bool = False) -> None:
        key = round(float(t), 6)
        if key in found and found[key][0] <= rank:
            return
        codes = np.asarray(q, dtype=np.uint8) if quantised else quantise(q, c_star, in_domain)
        found[key] = (rank, kind, codes)

    if "coverage_snapshot" in ds and "snapshot_time" in ds:
        for t, q in zip(seconds(ds["snapshot_time"]), ds["coverage_snapshot"].values, strict=True):
            add(t, "snapshot", 0, q)
    src = frames if frames is not None else ds
    if "coverage_frames" in src:
        quantised = src["coverage_frames"].dtype == np.uint8
        for t, q in zip(seconds(src["frame_time"]), src["coverage_frames"].values, strict=True):
            add(t, "frame", 1, q, quantised)
    if "final_coverage" in ds:
        add(float(seconds(ds["time"])[-1]), "final", 2, ds["final_coverage"].values)
    if not found:
        ny, nx = int(ds.sizes["y"]), int(ds.sizes["x"])
        add(float(seconds(ds["time"])[0]), "final", 2, np.zeros((ny, nx)))
    keys = sorted(found)
    codes = np.stack([found[k][2] for k in keys]).astype(np.uint8)
    return np.array(keys, dtype=float), tuple(found[k][1] for k in keys), codes


def check_frames(
    frames: xr.Dataset, ny: int | None = None, nx: int | None = None, where: str | None = None
) -> None:
    """ViewError unless `frames` is a frame store (`frames_dataset`), of an ny x nx grid when
    given: `coverage_frames(frame, y, x)`, uint8 codes or float levels, at finite
    `frame_time`s. `where` names it in the message (default: the file it was read from)."""
    where = where or str(frames.encoding.get("source") or "the frame store")
    if "coverage_frames" not in frames or "frame_time" not in frames:
        raise ViewError(f"{where} is not a frame store of `anisocov run --view` (no "
                        "coverage_frames and frame_time)")  # fmt: skip
    var = frames["coverage_frames"]
    shape = dict(zip(var.dims, var.shape, strict=True))
    if var.dims != ("frame", "y", "x"):
        raise ViewError(f"{where}: coverage_frames has dimensions {var.dims}, not (frame, y, x)")
    if ny is not None and (shape["y"], shape["x"]) != (ny, nx):
        raise ViewError(
            f"{where} holds frames of {shape['y']} x {shape['x']} cells; the run's grid is "
            f"{ny} x {nx}"
        )
    if var.dtype != np.uint8 and var.dtype.kind != "f":
        raise ViewError(f"{where}: coverage_frames is {var.dtype}; uint8 codes or floats only")
    t = np.asarray(frames["frame_time"].values)
    if t.shape != (shape["frame"],) or t.dtype.kind not in "iuf" or not np.isfinite(t).all():
        raise ViewError(f"{where}: frame_time must be one finite time [s] per frame")


def _fit_page(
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
                f"level(s) and {idx.size} instants would be about {_mb(est)} even thinned, "
                f"over the page limit of {_mb(max_bytes)} (anisocov.view.replay.MAX_PAGE_BYTES, "
                "an estimate by anisocov.view.replay.page_bytes): make the run with fewer agents, "
                "coarser cells (domain.cell) or fewer simulation.snapshot_times, or raise the "
                "limit: anisocov.view.replay.write_replay(ds, path, max_bytes=...)"
            )
        idx, est = plan(m, sel)
    cut = [f"{idx.size} of {first_k} instants"] if idx.size < first_k else []
    if sel.size < f_times.size:
        cut.append(f"{int(recorded[sel].sum())} of {int(recorded.sum())} recorded frames")
    note = ""
    if cut:
        note = (
            f"thinned to {' and '.join(cut)} to stay under the page limit of {_mb(max_bytes)} "
            f"(estimated {_mb(first_est)} in full; anisocov.view.replay.MAX_PAGE_BYTES)"
        )
        log.warning("view: %s", note)
    return idx, sel, note


def replay_data(
    ds: xr.Dataset,
    frames: xr.Dataset | None = None,
    max_instants: int = MAX_INSTANTS,
    max_bytes: int | None = None,
) -> ReplayData:
    """The arrays of the replay page from a result Dataset (docs/result-format.md) and,
    optionally, the frames of `anisocov run --view` (`coverage_frames(frame, y, x)` with
    `frame_time`, float Q or uint8 codes of `quantise`; ViewError if they are not that). The
    page is kept under max_bytes (default MAX_PAGE_BYTES) by `page_bytes`' estimate: the
    instants and recorded frames are thinned (`ReplayData.thinned` says so), and a page that
    cannot fit is refused with ViewError."""
    limit = MAX_PAGE_BYTES if max_bytes is None else int(max_bytes)
    c_star = float(ds.attrs.get("c_star", 1.0))
    if frames is not None:
        try:
            check_frames(frames, int(ds.sizes["y"]), int(ds.sizes["x"]))
        except ViewError as err:  # read from a file (load_frames): say what to do with it
            fix = f": {_FRAMES_FIX}" if frames.encoding.get("source") else ""
            raise ViewError(f"{err}{fix}") from None
    t_all = seconds(ds["time"])
    px = np.asarray(ds["pos_x"].values, dtype=float)
    py = np.asarray(ds["pos_y"].values, dtype=float)
    th = np.asarray(ds["theta"].values, dtype=float)
    n_t, n = px.shape
    f_times, f_kinds, f_codes = _frames(ds, frames, c_star)
    jumps = find_jumps(ds)  # (T - 1, N): the step k -> k + 1 was a jump
    jk, ja = np.nonzero(jumps) if jumps.size else (np.zeros(0, int), np.zeros(0, int))
    n_pairs = int(ds.sizes.get("pair", 0)) if "pair_distance" in ds else 0
    idx, keep, thinned = _fit_page(t_all, f_times, f_kinds, jk, (n, n_pairs, f_codes[0].size),
                                   max_instants, limit)  # fmt: skip
    if keep.size < f_times.size:
        f_times, f_codes = f_times[keep], f_codes[keep]
        f_kinds = tuple(f_kinds[i] for i in keep)
    # breaks: a jump ends in (idx[k-1], idx[k]]
    ends = np.zeros((n_t, n), dtype=np.int64)
    if jk.size:
        np.add.at(ends, (jk + 1, ja), 1)
    cum = np.cumsum(ends, axis=0)
    breaks = np.zeros((idx.size, n), dtype=bool)
    breaks[1:] = (cum[idx[1:]] - cum[idx[:-1]]) > 0

    def series(name: str, default: float = np.nan) -> FloatArray:
        if name not in ds:
            return np.full((idx.size, n), default)
        return np.asarray(ds[name].values, dtype=float)[idx]

    if n_pairs:
        dist = np.asarray(ds["pair_distance"].values, dtype=float)[idx]
        pi_ = np.asarray(ds["pair_i"].values, dtype=int)
        pj_ = np.asarray(ds["pair_j"].values, dtype=int)
        labels = tuple(
            f"d{i}{j}" if n <= 10 else f"d{i}-{j}" for i, j in zip(pi_, pj_, strict=True)
        )
    else:
        dist, labels = np.zeros((idx.size, 0)), ()
    acts = seconds(ds["activation_time"]) if "activation_time" in ds else np.zeros(0)
    if "obstacle_x" in ds:
        obstacles = np.stack(
            [np.atleast_1d(ds[k].values).astype(float)
             for k in ("obstacle_x", "obstacle_y", "obstacle_radius")], axis=1
        )  # fmt: skip
    else:
        obstacles = np.zeros((0, 3))
    name = ds.attrs.get("scenario_name", "run")
    seed = ds.attrs.get("seed", "?")
    big_r, alpha = float(ds.attrs["sensing_radius"]), float(ds.attrs["half_angle"])
    radii = (np.asarray(ds["agent_sensing_radius"].values, dtype=float)
             if "agent_sensing_radius" in ds else np.full(n, big_r))  # fmt: skip
    alphas = (np.asarray(ds["agent_half_angle"].values, dtype=float)
              if "agent_half_angle" in ds else np.full(n, alpha))  # fmt: skip
    from .drawing import dataset_rings

    rings = dataset_rings(ds)
    return ReplayData(
        times=t_all[idx],
        index=idx,
        poses=np.stack([px[idx], py[idx], th[idx]], axis=-1),
        speed=series("u"),
        omega=series("omega"),
        mode=np.asarray(ds["mode"].values, dtype=int)[idx]
        if "mode" in ds
        else np.zeros((idx.size, n), int),
        breaks=breaks,
        covered=np.asarray(ds["covered_fraction"].values, dtype=float)[idx],
        error=np.asarray(ds["normalized_error"].values, dtype=float)[idx],
        pair_distance=dist,
        pair_labels=labels,
        jumps={
            "t": t_all[jk + 1] if jk.size else np.zeros(0),
            "agent": ja.astype(int),
            "x0": px[jk, ja],
            "y0": py[jk, ja],
            "x1": px[jk + 1, ja],
            "y1": py[jk + 1, ja],
        },
        frame_times=f_times,
        frame_kinds=f_kinds,
        frame_codes=f_codes,
        extent=grid_extent(ds),
        activation_times=np.asarray(acts, dtype=float),
        obstacles=obstacles,
        c_star=c_star,
        radius=float(ds.attrs["sensing_radius"]),
        half_angle=float(ds.attrs["half_angle"]),
        safety_radius=float(ds.attrs["safety_radius"]),
        title=f"anisocov replay: scenario '{name}', seed {seed}",
        radii=radii,
        half_angles=alphas,
        rings=tuple(np.asarray(r, dtype=float) for r, _ in rings),
        ring_roles=tuple(role for _, role in rings),
        thinned=thinned,
    )


def mode_segments(data: ReplayData) -> dict[str, list[Any]]:
    """Runs of one mode per agent over the view instants: left, right [s], agent, mode (the
    page's mode name), for the mode strip. A run ends at the next run's first instant."""
    out: dict[str, list[Any]] = {"left": [], "right": [], "agent": [], "mode": []}
    t = data.times
    t_end = float(t[-1]) + (float(t[-1] - t[-2]) if t.size > 1 else 1.0)
    for a in range(data.n_agents):
        labels = np.array([MODE_LABELS[int(m)] if 0 <= m < len(MODE_LABELS) else "coverage"
                           for m in data.mode[:, a]])  # fmt: skip
        change = np.flatnonzero(labels[1:] != labels[:-1]) + 1
        starts = np.r_[0, change]
        stops = np.r_[change, t.size]
        for s, e in zip(starts, stops, strict=True):
            out["left"].append(float(t[s]))
            out["right"].append(float(t[e]) if e < t.size else t_end)
            out["agent"].append(a)
            out["mode"].append(str(labels[s]))
    return out


def state_at(data: ReplayData, t: float) -> dict[str, Any]:
    """What the page draws at time t (the view instant nearest t): the frame index, the
    agents (x, y, heading in degrees, u, omega, mode name), the forward and rear sector
    outlines, the trails up to t (NaN where a jump broke them) and the jumps done by then,
    and the status line. The page's CustomJS computes the same from the same arrays."""
    k = data.instant_at(t)
    tk = float(data.times[k])
    f = data.frame_at(tk)
    poses = data.poses[k]
    agents = {
        "agent": list(range(data.n_agents)),
        "x": poses[:, 0].tolist(),
        "y": poses[:, 1].tolist(),
        "theta_deg": np.degrees(poses[:, 2]).tolist(),
        "u": data.speed[k].tolist(),
        "omega": data.omega[k].tolist(),
        "mode_name": [MODE_LABELS[int(m)] for m in data.mode[k]],
    }
    each = list(zip(poses, data.radii, data.half_angles, strict=True))
    fwd = [sector_outline(p, r, a) for p, r, a in each]
    rear = [sector_outline(p, r, a, rear=True) for p, r, a in each]
    trails_x, trails_y = [], []
    for a in range(data.n_agents):
        xs: list[float] = []
        ys: list[float] = []
        for j in range(k + 1):
            if data.breaks[j, a]:
                xs.append(math.nan)
                ys.append(math.nan)
            xs.append(float(data.poses[j, a, 0]))
            ys.append(float(data.poses[j, a, 1]))
        trails_x.append(xs)
        trails_y.append(ys)
    done = data.jumps["t"] <= tk + 1e-9
    return {
        "k": k,
        "t": tk,
        "frame": f,
        "agents": agents,
        "sectors": {"xs": [s[:, 0].tolist() for s in fwd], "ys": [s[:, 1].tolist() for s in fwd]},
        "rear": {"xs": [s[:, 0].tolist() for s in rear], "ys": [s[:, 1].tolist() for s in rear]},
        "trails": {"xs": trails_x, "ys": trails_y},
        "jumps": {key: np.asarray(v)[done].tolist() for key, v in data.jumps.items()},
        "status": status_text(data, k, f),
    }


def status_text(data: ReplayData, k: int, f: int) -> str:
    """The status line of view instant k showing frame f (plain text; the page writes the same
    with its CustomJS)."""
    return (
        f"t = {data.times[k]:.2f} s | covered {100.0 * data.covered[k]:.2f} % of D | "
        f"E/E0 = {data.error[k]:.4f} | Q shown: {data.frame_kinds[f]} at t = "
        f"{data.frame_times[f]:.2f} s"
    )


# ---------------------------------------------------------------------------------- the page

_UPDATE_JS = """
const t_req = slider.value;
const T = series.data.t;
let lo = 0, hi = T.length - 1;
while (hi - lo > 1) { const mid = (lo + hi) >> 1; if (T[mid] <= t_req) lo = mid; else hi = mid; }
const k = Math.abs(T[hi] - t_req) < Math.abs(T[lo] - t_req) ? hi : lo;
const tk = T[k];
const FT = fmeta.data.t;
let f = 0;
for (let i = 0; i < FT.length; i++) { if (FT[i] <= tk + 1e-9) f = i; }
const st = (globalThis.__anisocov_view = globalThis.__anisocov_view || {frame: -1});
if (st.frame !== f) {
  const codes = frames.data.codes[0];
  const img = image.data.image[0];
  const n = img.length, off = f * n, scale = c_star / levels;
  for (let i = 0; i < n; i++) {
    const c = codes[off + i];
    img[i] = c === outside ? NaN : c * scale;
  }
  st.frame = f;
  image.change.emit();
}
const S = series.data;
const ax = [], ay = [], ath = [], au = [], aw = [], am = [], ids = [];
const sx = [], sy = [], rx = [], ry = [], tx = [], ty = [];
for (let a = 0; a < n_agents; a++) {
  const x = S["x" + a][k], y = S["y" + a][k], th = S["th" + a][k];
  ids.push(a); ax.push(x); ay.push(y); ath.push(th * 180 / Math.PI);
  au.push(S["u" + a][k]); aw.push(S["w" + a][k]); am.push(mode_labels[S["m" + a][k]]);
  const alpha = alphas[a], radius = radii[a];
  for (const [back, X, Y] of [[0, sx, sy], [1, rx, ry]]) {
    const h = th + back * Math.PI, px = [x], py = [y];
    for (let j = 0; j < n_arc; j++) {
      const ang = h - alpha + (2 * alpha) * j / (n_arc - 1);
      px.push(x + radius * Math.cos(ang)); py.push(y + radius * Math.sin(ang));
    }
    px.push(x); py.push(y);
    X.push(px); Y.push(py);
  }
  const X = S["x" + a], Y = S["y" + a], B = S["b" + a], lx = [], ly = [];
  for (let j = 0; j <= k; j++) {
    if (B[j]) { lx.push(NaN); ly.push(NaN); }
    lx.push(X[j]); ly.push(Y[j]);
  }
  tx.push(lx); ty.push(ly);
}
agents.data = {agent: ids, x: ax, y: ay, theta_deg: ath, u: au, omega: aw, mode_name: am,
               colour: ids.map((a) => agent_colours[a % agent_colours.length]),
               fill: am.map((m) => mode_colours[m])};
sectors.data = {xs: sx, ys: sy, agent: ids};
rear.data = {xs: rx, ys: ry, agent: ids};
trails.data = {xs: tx, ys: ty, colour: ids.map((a) => agent_colours[a % agent_colours.length])};
const J = jumps_all.data, shown = {t: [], agent: [], x0: [], y0: [], x1: [], y1: []};
for (let j = 0; j < J.t.length; j++) {
  if (J.t[j] <= tk + 1e-9) { for (const key in shown) shown[key].push(J[key][j]); }
}
jumps.data = shown;
for (const c of cursors) c.location = tk;
const kinds = fmeta.data.kind;
status.text = "t = " + tk.toFixed(2) + " s | covered " + (100 * S.cov[k]).toFixed(2) +
  " % of D | E/E0 = " + S.err[k].toFixed(4) + " | Q shown: " + kinds[f] + " at t = " +
  FT[f].toFixed(2) + " s";
"""

_PLAY_JS = """
const st = (globalThis.__anisocov_play = globalThis.__anisocov_play || {timer: null});
if (st.timer !== null) { clearInterval(st.timer); st.timer = null; }
if (toggle.active) {
  toggle.label = "\u275a\u275a Pause";
  st.timer = setInterval(() => {
    const step = (slider.end - slider.start) / ticks * parseFloat(speed.value);
    let v = slider.value + step;
    if (v >= slider.end) { v = slider.end; toggle.active = false; }
    slider.value = v;
  }, interval);
} else {
  toggle.label = "\u25b6 Play";
}
"""

_TAP_JS = """
slider.value = Math.min(slider.end, Math.max(slider.start, cb_obj.x));
"""


def _series_source(data: ReplayData) -> dict[str, Any]:
    cols: dict[str, Any] = {
        "t": data.times.astype(float),
        "cov": data.covered.astype(np.float32),
        "err": data.error.astype(np.float32),
    }
    for a in range(data.n_agents):
        cols[f"x{a}"] = data.poses[:, a, 0].astype(np.float32)
        cols[f"y{a}"] = data.poses[:, a, 1].astype(np.float32)
        cols[f"th{a}"] = data.poses[:, a, 2].astype(np.float32)
        cols[f"u{a}"] = data.speed[:, a].astype(np.float32)
        cols[f"w{a}"] = data.omega[:, a].astype(np.float32)
        cols[f"m{a}"] = data.mode[:, a].astype(np.int8)
        cols[f"b{a}"] = data.breaks[:, a].astype(np.int8)
    return cols


def replay_document(data: ReplayData) -> Any:
    """The replay page as a Bokeh layout (see docs/view.md for what it shows)."""
    bk = bokeh()
    column, row, figure = bk.column, bk.row, bk.figure
    ColorBar, ColumnDataSource, CustomJS, Div = (
        bk.ColorBar,
        bk.ColumnDataSource,
        bk.CustomJS,
        bk.Div,
    )
    HoverTool, Legend, LegendItem = bk.HoverTool, bk.Legend, bk.LegendItem
    LinearColorMapper, Range1d, Select, Slider = (
        bk.LinearColorMapper,
        bk.Range1d,
        bk.Select,
        bk.Slider,
    )
    Span, Toggle = bk.Span, bk.Toggle

    x0, x1, y0, y1 = data.extent
    t0, t1 = float(data.times[0]), float(data.times[-1])
    init = state_at(data, t0)
    ny, nx = data.frame_codes.shape[1:]
    mapper = LinearColorMapper(
        palette=palette(), low=0.0, high=data.c_star, nan_color=OUTSIDE_COLOUR,
        high_color=palette()[-1], low_color=palette()[0],
    )  # fmt: skip
    frame_w = 560
    frame_h = max(120, round(frame_w * (y1 - y0) / max(x1 - x0, 1e-9)))
    if frame_h > 640:
        frame_w, frame_h = round(frame_w * 640 / frame_h), 640
    m = figure(
        name="map",
        title="Coverage level Q (blue = 0, yellow = C*) with agents, sectors and trails",
        x_range=Range1d(x0, x1, bounds=(x0, x1)),
        y_range=Range1d(y0, y1, bounds=(y0, y1)),
        frame_width=frame_w,
        frame_height=frame_h,
        tools="pan,wheel_zoom,box_zoom,reset,save",
        active_scroll=None,
        x_axis_label="x [m]",
        y_axis_label="y [m]",
        toolbar_location="above",
    )
    m.grid.visible = False
    q0 = np.ascontiguousarray(
        dequantise(data.frame_codes[init["frame"]], data.c_star).astype(np.float32)
    )
    image = ColumnDataSource({"image": [q0]}, name="coverage_image")
    m.image(image="image", x=x0, y=y0, dw=x1 - x0, dh=y1 - y0, color_mapper=mapper,
            source=image, name="coverage")  # fmt: skip
    m.add_layout(ColorBar(color_mapper=mapper, title="Q", width=12), "right")
    if data.obstacles.size:
        m.circle(x=data.obstacles[:, 0], y=data.obstacles[:, 1], radius=data.obstacles[:, 2],
                 fill_color=None, line_color="black", line_width=1.5)  # fmt: skip
    if data.rings:  # polygon obstacles outlined, the domain's boundary and holes as walls
        closed = [np.vstack([r, r[:1]]) for r in data.rings]
        m.multi_line(xs=[c[:, 0].tolist() for c in closed], ys=[c[:, 1].tolist() for c in closed],
                     line_color="black", line_width=[1.5 if k == 2 else 2.5
                                                     for k in data.ring_roles],
                     name="walls")  # fmt: skip
    colours = [AGENT_COLOURS[a % len(AGENT_COLOURS)] for a in range(data.n_agents)]
    trails = ColumnDataSource({**init["trails"], "colour": colours}, name="trails")
    m.multi_line(xs="xs", ys="ys", line_color="colour", line_width=1.4, line_alpha=0.9,
                 source=trails, name="trail")  # fmt: skip
    rear = ColumnDataSource({**init["rear"], "agent": init["agents"]["agent"]}, name="rear_sectors")
    m.patches(xs="xs", ys="ys", source=rear, fill_alpha=0.0, line_color="white", line_width=1.0,
              line_dash="dashed", name="rear_sector")  # fmt: skip
    sectors = ColumnDataSource({**init["sectors"], "agent": init["agents"]["agent"]},
                               name="sectors")  # fmt: skip
    m.patches(xs="xs", ys="ys", source=sectors, fill_alpha=0.0, line_color="#1a1a1a",
              line_width=3.2)  # fmt: skip
    m.patches(xs="xs", ys="ys", source=sectors, fill_color="white", fill_alpha=0.12,
              line_color="white", line_width=1.4, name="sector")  # fmt: skip
    jumps_all = ColumnDataSource({k: np.asarray(v).tolist() for k, v in data.jumps.items()},
                                 name="jumps_all")  # fmt: skip
    jumps = ColumnDataSource(init["jumps"], name="jumps")
    m.segment(x0="x0", y0="y0", x1="x1", y1="y1", source=jumps, line_color="black",
              line_dash=[4, 3], line_width=1.2)  # fmt: skip
    jump_marks = m.scatter(x="x1", y="y1", source=jumps, marker="star", size=11,
                           fill_color="#ffe000", line_color="black")  # fmt: skip
    agent_data = {**init["agents"], "colour": colours,
                  "fill": [MODE_COLOURS[mn] for mn in init["agents"]["mode_name"]]}  # fmt: skip
    agents = ColumnDataSource(agent_data, name="agents")
    dots = m.scatter(x="x", y="y", source=agents, size=12, fill_color="fill",
                     line_color="colour", line_width=3, name="agent")  # fmt: skip
    m.add_tools(
        HoverTool(
            renderers=[dots],
            tooltips=[
                ("agent", "@agent"),
                ("pose", "x = @x{0.00} m, y = @y{0.00} m, θ = @theta_deg{0.0}°"),
                ("speed", "u = @u{0.000} m/s, ω = @omega{0.000} rad/s"),
                ("mode", "@mode_name"),
            ],
        )
    )
    items = [
        LegendItem(
            label=name,
            renderers=[
                m.scatter(x=[math.nan], y=[math.nan], size=10, fill_color=col, line_color="black")
            ],
        )
        for name, col in MODE_COLOURS.items()
    ]
    items.append(LegendItem(label="supervisor jump", renderers=[jump_marks]))
    m.add_layout(Legend(items=items, title="mode", location="top_left", label_text_font_size="8pt"),
                 "below")  # fmt: skip
    m.legend.orientation = "horizontal"

    series = ColumnDataSource(_series_source(data), name="series")
    t_range = Range1d(t0, t1 if t1 > t0 else t0 + 1.0, bounds=(t0, max(t1, t0 + 1.0)))
    cursors: list[Any] = []

    def time_panel(title: str, y_label: str, height: int, name: str) -> Any:
        p = figure(title=title, x_range=t_range, width=620, height=height, name=name,
                   x_axis_label="time [s]", y_axis_label=y_label,
                   tools="xpan,xwheel_zoom,reset,save", active_scroll=None,
                   toolbar_location="above")  # fmt: skip
        c = Span(location=t0, dimension="height", line_color="black", line_width=1.5,
                 name=f"cursor_{name}")  # fmt: skip
        p.add_layout(c)
        cursors.append(c)
        return p

    d = time_panel("Fig. 6(a): inter-agent distances", "distance [m]", 260, "fig6a")
    d_src = ColumnDataSource({"t": data.times, **{lab: data.pair_distance[:, j]
                              for j, lab in enumerate(data.pair_labels)}})  # fmt: skip
    for j, lab in enumerate(data.pair_labels[:45]):
        d.line("t", lab, source=d_src, line_color=AGENT_COLOURS[j % len(AGENT_COLOURS)],
               line_width=1.0, legend_label=lab)  # fmt: skip
    d.add_layout(Span(location=data.safety_radius, dimension="width", line_color="red",
                      line_width=1.5))  # fmt: skip
    d.add_layout(Span(location=data.radius, dimension="width", line_color="black",
                      line_dash="dashed", line_width=1.5))  # fmt: skip
    d.line(
        [math.nan],
        [math.nan],
        line_color="red",
        legend_label=f"avoidance r = {data.safety_radius:g} m",
    )
    d.line(
        [math.nan],
        [math.nan],
        line_color="black",
        line_dash="dashed",
        legend_label=f"detection R = {data.radius:g} m",
    )
    top = float(np.nanmax(data.pair_distance)) if data.pair_distance.size else 0.0
    d.y_range = Range1d(0.0, max(top * 1.05, 1.15 * data.radius))
    if d.legend:
        d.legend.label_text_font_size = "7pt"
        d.legend.click_policy = "hide"
        d.legend.ncols = 2 if len(data.pair_labels) > 8 else 1
        d.add_layout(d.legend[0], "right")

    e = time_panel("Fig. 6(b): normalised error E/E0 and covered fraction", "E/E0, fraction",
                   240, "fig6b")  # fmt: skip
    if data.activation_times.size:
        e.segment(x0=data.activation_times, x1=data.activation_times, y0=0.0, y1=1.0,
                  line_color="#999999", line_alpha=0.5,
                  legend_label="supervisor activation")  # fmt: skip
    e.line(
        "t", "err", source=series, line_color="#1f77b4", line_width=1.6, legend_label="E(t)/E(0)"
    )
    e.line("t", "cov", source=series, line_color="#ff7f0e", line_dash="dashed", line_width=1.2,
           legend_label="covered fraction")  # fmt: skip
    e.y_range = Range1d(0.0, 1.02)
    e.legend.label_text_font_size = "7pt"
    e.legend.click_policy = "hide"
    e.add_layout(e.legend[0], "right")

    s = time_panel("Mode of each agent (supervisor jumps: stars)", "agent",
                   max(120, 40 + 22 * data.n_agents), "modes")  # fmt: skip
    segs = mode_segments(data)
    seg_src = ColumnDataSource({**segs, "bottom": [a - 0.4 for a in segs["agent"]],
                                "top": [a + 0.4 for a in segs["agent"]],
                                "colour": [MODE_COLOURS[mn] for mn in segs["mode"]]})  # fmt: skip
    quads = s.quad(left="left", right="right", bottom="bottom", top="top", source=seg_src,
                   fill_color="colour", line_alpha=0.0)  # fmt: skip
    s.add_tools(HoverTool(renderers=[quads], tooltips=[("agent", "@agent"), ("mode", "@mode"),
                                                       ("from", "@left{0.00} s"),
                                                       ("to", "@right{0.00} s")]))  # fmt: skip
    stars = s.scatter(x="t", y="agent", source=jumps_all, marker="star", size=10,
                      fill_color="#ffe000", line_color="black")  # fmt: skip
    jump_tip = [("supervisor jump", "agent @agent at t = @t{0.00} s")]
    s.add_tools(HoverTool(renderers=[stars], tooltips=jump_tip))
    s.y_range = Range1d(-0.6, data.n_agents - 0.4)
    s.yaxis.ticker = list(range(data.n_agents))
    s.background_fill_color = "#dddddd"

    step = float(np.min(np.diff(data.times))) if data.times.size > 1 else 1.0
    base_step = float(np.median(np.diff(data.times))) if data.times.size > 1 else 1.0
    slider = Slider(start=t0, end=t1 if t1 > t0 else t0 + base_step, value=t0,
                    step=min(step, base_step), title="time [s]", name="time_slider",
                    width=560, format="0[.]00")  # fmt: skip
    status = Div(text=init["status"], name="status", width=900,
                 styles={"font-family": "monospace", "font-size": "13px"})  # fmt: skip
    fmeta = ColumnDataSource({"t": data.frame_times, "kind": list(data.frame_kinds)},
                             name="frame_meta")  # fmt: skip
    frames = ColumnDataSource({"codes": [data.frame_codes.reshape(data.frame_codes.shape[0], -1)]},
                              name="frames")  # fmt: skip
    update = CustomJS(
        args=dict(
            slider=slider, series=series, fmeta=fmeta, frames=frames, image=image,
            agents=agents, sectors=sectors, rear=rear, trails=trails, jumps=jumps,
            jumps_all=jumps_all, cursors=cursors, status=status, n_agents=data.n_agents,
            c_star=data.c_star, levels=LEVELS, outside=OUTSIDE, radii=data.radii.tolist(),
            alphas=data.half_angles.tolist(), n_arc=SECTOR_POINTS, mode_labels=list(MODE_LABELS),
            mode_colours=MODE_COLOURS, agent_colours=list(AGENT_COLOURS),
        ),
        code=_UPDATE_JS,
    )  # fmt: skip
    slider.js_on_change("value", update)
    toggle = Toggle(label="\u25b6 Play", active=False, width=90, name="play")
    speed = Select(title="", value="1", options=[("0.25", "×0.25"), ("1", "×1"), ("4", "×4")],
                   width=80, name="speed")  # fmt: skip
    play = CustomJS(args=dict(toggle=toggle, slider=slider, speed=speed, ticks=600, interval=50),
                    code=_PLAY_JS)  # fmt: skip
    toggle.js_on_change("active", play)
    tap = CustomJS(args=dict(slider=slider), code=_TAP_JS)
    for p in (d, e, s):
        p.js_on_event("tap", tap)
    head = Div(text=f"<h3 style='margin:4px 0'>{html_text(data.title)}</h3>"
               f"<p style='margin:0;font-size:12px'>{ny} x {nx} cells, {len(data.frame_times)} "
               f"coverage frames, {data.n_agents} agents, R = {data.radius:g} m, "
               f"α = {math.degrees(data.half_angle):.4g}°, r = {data.safety_radius:g} m. "
               "Slider or a click on a time panel picks the time; hover an agent for its pose, "
               f"speed and mode.{' Page ' + html_text(data.thinned) + '.' if data.thinned else ''}"
               "</p>", width=1200)  # fmt: skip
    controls = row(toggle, speed, slider)
    return column(head, controls, status, row(m, column(d, e, s)))


def bokeh() -> Any:
    """Bokeh's layouts, models and `figure`, imported on first use, as one untyped namespace:
    Bokeh's bundled type hints refuse valid calls (`Range1d(0.0, 1.0)`, `image(...,
    color_mapper=...)`), so the page code uses it untyped."""
    import importlib
    from types import SimpleNamespace

    layouts = importlib.import_module("bokeh.layouts")
    models = importlib.import_module("bokeh.models")
    plotting = importlib.import_module("bokeh.plotting")
    names = {k: getattr(models, k) for k in dir(models) if not k.startswith("_")}
    return SimpleNamespace(**names, column=layouts.column, row=layouts.row, figure=plotting.figure)


def html_text(value: object) -> str:
    """`value` as text that is safe inside the HTML of a page: every string that does not come
    from this module (a scenario name, a file name, a sweep's labels, an error message) passes
    through here before it reaches markup (a Bokeh `Div`'s text is raw HTML). `html.escape`
    with quotes, so it is safe in an attribute too. Text that Bokeh draws itself (the page's
    `<title>`, table cells, tooltip fields, legend labels) is escaped by Bokeh and goes there
    raw, or it would show the entities."""
    return html.escape(str(value), quote=True)


def html_page(model: Any, title: str) -> str:
    """A standalone HTML page of a Bokeh model: BokehJS inlined (no CDN, no server)."""
    from bokeh.embed import file_html
    from bokeh.resources import INLINE

    return str(file_html(model, INLINE, title))


def write_html_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write the page via a temporary file in the same directory and a rename."""
    from ..io.atomic import default_mode

    out = Path(path)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, default_mode())
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


def write_replay(
    ds: xr.Dataset,
    path: str | os.PathLike[str],
    frames: xr.Dataset | None = None,
    max_bytes: int | None = None,
) -> Path:
    """Write the replay page of a result Dataset (and the frames of `anisocov run --view`, when
    given) to `path`, under max_bytes (default MAX_PAGE_BYTES, see `replay_data`); returns the
    path. Nothing is written when it raises (ViewError)."""
    data = replay_data(ds, frames, max_bytes=max_bytes)
    return write_html_atomic(path, html_page(replay_document(data), data.title))


# ------------------------------------------------------------------------------ frame store


def frames_dataset(times: Any, levels: Any, c_star: float, in_domain: Any = None) -> xr.Dataset:
    """The frame store of `anisocov run --view` (FRAMES_FILE): `coverage_frames(frame, y, x)`
    as uint8 codes of `quantise` (Q = code / 254 C*, 255 outside D) at `frame_time` [s]."""
    import xarray as xr

    codes = quantise(np.asarray(levels, dtype=float), c_star, in_domain)
    return xr.Dataset(
        {
            "coverage_frames": (
                ("frame", "y", "x"),
                codes,
                {
                    "long_name": "coverage level Q quantised: Q = code / 254 * c_star; 255 "
                    "outside D",
                    "units": "1",
                },
            )
        },
        coords={"frame_time": (("frame",), np.asarray(times, dtype=float), {"units": "s"})},
        attrs={"c_star": float(c_star), "levels": LEVELS, "outside_code": OUTSIDE},
    )


def save_frames(frames: xr.Dataset, path: str | os.PathLike[str]) -> Path:
    """Write a frame store (`frames_dataset`) as compressed NetCDF-4, atomically."""
    from ..io.atomic import default_mode

    out = Path(path)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp")
    os.close(fd)
    enc: dict[str, dict[str, Any]] = {str(k): {"_FillValue": None} for k in frames.variables}
    enc["coverage_frames"].update(zlib=True, complevel=4)
    try:
        frames.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=enc)
        os.chmod(tmp, default_mode())
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


_FRAMES_FIX = (
    "move it away to view the run's snapshots only, or make it again with `anisocov run --view`"
)


def load_frames(path: str | os.PathLike[str], max_bytes: int | None = None) -> xr.Dataset | None:
    """The frame store at path, or None when there is none. A file there that cannot be read
    or is not a frame store (`check_frames`) is refused with ViewError, naming the file and
    what to do: a page without the frames it was made to show would look whole and is not.
    Of a store whose codes alone exceed max_bytes (default MAX_PAGE_BYTES), only frames evenly
    spaced up to that size are read (the page would thin them anyway)."""
    import xarray as xr

    p = Path(path)
    if not p.exists():
        return None
    fix = _FRAMES_FIX
    if not p.is_file():
        raise ViewError(f"{p} is not a regular file: {fix}")
    limit = MAX_PAGE_BYTES if max_bytes is None else int(max_bytes)
    try:
        with xr.open_dataset(p, engine="netcdf4", decode_times=False, mask_and_scale=False) as f:
            check_frames(f, where=str(p))
            n, ny, nx = f["coverage_frames"].shape
            per = ny * nx * f["coverage_frames"].dtype.itemsize
            if n > 1 and n * per > limit:
                keep = np.unique(np.linspace(0, n - 1, max(1, limit // per)).round().astype(int))
                log.warning("view: %s holds %d frames of %d x %d cells; reading %d of them "
                            "(page limit %s)", p, n, ny, nx, keep.size, _mb(limit))  # fmt: skip
                loaded = f.isel(frame=keep).load()
            else:
                loaded = f.load()
    except ViewError as err:
        raise ViewError(f"{err}: {fix}") from None
    except Exception as err:  # netCDF4/HDF5/xarray raise several types for a damaged file
        first = (str(err).strip().splitlines() or [""])[0]
        raise ViewError(
            f"{p} is not a readable frame store ({type(err).__name__}: {first}): {fix}"
        ) from None
    loaded.encoding["source"] = str(p)
    return loaded
