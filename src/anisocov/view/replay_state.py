"""What the replay shows (NumPy only, unit-tested; docs/view.md): from a result Dataset and,
optionally, the frame store of `anisocov run --view`, the arrays the page shows
(`replay_data` -> `ReplayData`: the view instants, poses, speeds, modes, jumps, distances and
the coverage levels quantised), and what the page draws at one instant (`state_at`,
`status_text`, `mode_segments`, `sector_outline` of the forward sector SF_i and the rear
sector SB_i of Sec. II). The page's CustomJS (`replay`) computes the same from the same
arrays, so these functions are the reference of what it shows.

The page is kept under its size limit by the size plan (`replay_size.fit_page`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..model.geometry import FloatArray
from .drawing import agent_sectors, dataset_rings, find_jumps, grid_extent, seconds
from .frame_store import FRAMES_FIX, check_frames, quantise
from .pages import ViewError
from .replay_size import MAX_INSTANTS, fit_page, page_limit

if TYPE_CHECKING:
    import xarray as xr

MODE_LABELS = ("coverage", "avoidance", "avoidance", "transit")
"""The page's name of each `mode` value (MODE_NAMES): both avoidance variants are avoidance."""
SECTOR_POINTS = 24
"""Arc points of a sector outline (as `drawing.sector_polygon` of the static figures)."""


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


def replay_data(
    ds: xr.Dataset,
    frames: xr.Dataset | None = None,
    max_instants: int = MAX_INSTANTS,
    max_bytes: int | None = None,
) -> ReplayData:
    """The arrays of the replay page from a result Dataset (docs/result-format.md) and,
    optionally, the frames of `anisocov run --view` (`coverage_frames(frame, y, x)` with
    `frame_time`, float Q or uint8 codes of `quantise`; ViewError if they are not that). The
    page is kept under max_bytes (default `replay_size.MAX_PAGE_BYTES`) by `page_bytes`'
    estimate: the instants and recorded frames are thinned (`ReplayData.thinned` says so), and
    a page that cannot fit is refused with ViewError."""
    limit = page_limit(max_bytes)
    c_star = float(ds.attrs.get("c_star", 1.0))
    if frames is not None:
        _check_given_frames(ds, frames)
    t_all = seconds(ds["time"])
    px = np.asarray(ds["pos_x"].values, dtype=float)
    py = np.asarray(ds["pos_y"].values, dtype=float)
    th = np.asarray(ds["theta"].values, dtype=float)
    n_t, n = px.shape
    f_times, f_kinds, f_codes = _coverage_levels(ds, frames, c_star)
    jumps = find_jumps(ds)  # (T - 1, N): the step k -> k + 1 was a jump
    jk, ja = np.nonzero(jumps) if jumps.size else (np.zeros(0, int), np.zeros(0, int))
    n_pairs = int(ds.sizes.get("pair", 0)) if "pair_distance" in ds else 0
    idx, keep, thinned = fit_page(t_all, f_times, f_kinds, jk, (n, n_pairs, f_codes[0].size),
                                  max_instants, limit)  # fmt: skip
    if keep.size < f_times.size:
        f_times, f_codes = f_times[keep], f_codes[keep]
        f_kinds = tuple(f_kinds[i] for i in keep)
    dist, labels = _pair_series(ds, idx, n_pairs, n)
    acts = seconds(ds["activation_time"]) if "activation_time" in ds else np.zeros(0)
    radii, alphas = agent_sectors(ds)
    rings = dataset_rings(ds)
    name, seed = ds.attrs.get("scenario_name", "run"), ds.attrs.get("seed", "?")
    return ReplayData(
        times=t_all[idx],
        index=idx,
        poses=np.stack([px[idx], py[idx], th[idx]], axis=-1),
        speed=_agent_series(ds, "u", idx, n),
        omega=_agent_series(ds, "omega", idx, n),
        mode=np.asarray(ds["mode"].values, dtype=int)[idx]
        if "mode" in ds
        else np.zeros((idx.size, n), int),
        breaks=_breaks(jk, ja, idx, (n_t, n)),
        covered=np.asarray(ds["covered_fraction"].values, dtype=float)[idx],
        error=np.asarray(ds["normalized_error"].values, dtype=float)[idx],
        pair_distance=dist,
        pair_labels=labels,
        jumps=_jump_table(t_all, px, py, jk, ja),
        frame_times=f_times,
        frame_kinds=f_kinds,
        frame_codes=f_codes,
        extent=grid_extent(ds),
        activation_times=np.asarray(acts, dtype=float),
        obstacles=_circle_obstacles(ds),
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


def _check_given_frames(ds: xr.Dataset, frames: xr.Dataset) -> None:
    """ViewError unless `frames` is a frame store of the dataset's grid; of one read from a
    file (`load_frames`), the message says what to do with it."""
    try:
        check_frames(frames, int(ds.sizes["y"]), int(ds.sizes["x"]))
    except ViewError as err:
        fix = f": {FRAMES_FIX}" if frames.encoding.get("source") else ""
        raise ViewError(f"{err}{fix}") from None


def _coverage_levels(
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


def _agent_series(ds: xr.Dataset, name: str, idx: np.ndarray, n: int) -> FloatArray:
    """(K, N) floats of the per-agent variable `name` at the view instants; NaN without it."""
    if name not in ds:
        return np.full((idx.size, n), np.nan)
    return np.asarray(ds[name].values, dtype=float)[idx]


def _pair_series(
    ds: xr.Dataset, idx: np.ndarray, n_pairs: int, n: int
) -> tuple[FloatArray, tuple[str, ...]]:
    """((K, P) pair distances d_ij at the view instants, their labels 'dij', or 'di-j' past
    ten agents); ((K, 0), ()) without pairs."""
    if not n_pairs:
        return np.zeros((idx.size, 0)), ()
    dist = np.asarray(ds["pair_distance"].values, dtype=float)[idx]
    pi_ = np.asarray(ds["pair_i"].values, dtype=int)
    pj_ = np.asarray(ds["pair_j"].values, dtype=int)
    labels = tuple(f"d{i}{j}" if n <= 10 else f"d{i}-{j}" for i, j in zip(pi_, pj_, strict=True))
    return dist, labels


def _breaks(jk: np.ndarray, ja: np.ndarray, idx: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(K, N) bool: a jump of the record (steps jk -> jk + 1 of agents ja) ends in
    (idx[k - 1], idx[k]], so agent a's trail is broken before view instant k."""
    ends = np.zeros(shape, dtype=np.int64)
    if jk.size:
        np.add.at(ends, (jk + 1, ja), 1)
    cum = np.cumsum(ends, axis=0)
    breaks = np.zeros((idx.size, shape[1]), dtype=bool)
    breaks[1:] = (cum[idx[1:]] - cum[idx[:-1]]) > 0
    return breaks


def _jump_table(
    t_all: FloatArray, px: FloatArray, py: FloatArray, jk: np.ndarray, ja: np.ndarray
) -> dict[str, np.ndarray]:
    """Every supervisor jump of the record as (J,) arrays: the time it ended t, the agent, and
    the positions from (x0, y0) and to (x1, y1)."""
    return {
        "t": t_all[jk + 1] if jk.size else np.zeros(0),
        "agent": ja.astype(int),
        "x0": px[jk, ja],
        "y0": py[jk, ja],
        "x1": px[jk + 1, ja],
        "y1": py[jk + 1, ja],
    }


def _circle_obstacles(ds: xr.Dataset) -> FloatArray:
    """(M, 3) circular obstacles: centre x, y and radius; (0, 3) without them."""
    if "obstacle_x" not in ds:
        return np.zeros((0, 3))
    return np.stack(
        [np.atleast_1d(ds[k].values).astype(float)
         for k in ("obstacle_x", "obstacle_y", "obstacle_radius")], axis=1
    )  # fmt: skip


# ---------------------------------------------------------------------- what the page draws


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


def state_at(data: ReplayData, t: float, trail_s: float | None = None) -> dict[str, Any]:
    """What the page draws at time t (the view instant nearest t): the frame index, the
    agents (x, y, heading in degrees, u, omega, mode name), the forward and rear sector
    outlines, the trails up to t (NaN where a jump broke them) and the jumps done by then,
    and the status line. The page's CustomJS computes the same from the same arrays.

    trail_s: the page's "recent trail only" with its window [s]: the trails start at the
    first instant at or after t_k - trail_s (no break drawn before their first point) and only
    the jumps made since then are shown; None: from the start."""
    k = data.instant_at(t)
    tk = float(data.times[k])
    t_from = -math.inf if trail_s is None else tk - max(0.0, trail_s) - 1e-9
    j0 = min(int(np.searchsorted(data.times, t_from, side="left")), k)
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
        for j in range(j0, k + 1):
            if data.breaks[j, a] and j > j0:
                xs.append(math.nan)
                ys.append(math.nan)
            xs.append(float(data.poses[j, a, 0]))
            ys.append(float(data.poses[j, a, 1]))
        trails_x.append(xs)
        trails_y.append(ys)
    done = (data.jumps["t"] <= tk + 1e-9) & (data.jumps["t"] >= t_from)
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
