"""The shipped learned policy's network: its decentralised input, its weights file and its
NumPy forward pass (issue 30, docs/rl.md "The shipped policy").

Input of agent i (`net_inputs`, one row of F float32 numbers), all from what agent i itself
has: its memory level (the level it is given: the broadcast Q, or its own Q_i), the static map,
its own last controls and the agents inside its sensing range R_i:

- two egocentric windows of its memory, with the geometry of `observation.window_points`
  (cell (a, b) at p = q_i + a res h_i + b res n_i): a fine one (half_f, res_f) and a coarse
  one (half_c, res_c). Each window cell holds two statistics of the axis-aligned block of
  k = max(1, round(res / cell)) grid cells a side around the grid cell containing p (cells
  outside the grid count as 0; `scipy.ndimage` filters, once a step): channel 0 the largest
  deficit (C*(p) - Q(p))+ / max C* on cells of D in the block, channel 1 the share of the
  block's cells in D. A block maximum instead of the point sample of
  `observation.deficit_windows`, so that a 0.1 m sliver left uncovered shows at full strength
  in a 2 m window cell (a first version with block means left the agents blind to slivers);
- the K nearest neighbours within R_i (`observation.neighbour_rows`): [dx / R_i, dy / R_i,
  cos, sin] and the mask;
- with `goal` (weights trained from round two of issue 30 on): where the agent's OWN memory
  still holds a deficit beyond its windows (`goal_rows`): the bearing (cos, sin) in its own
  frame of the nearest cell centre of D, as the crow flies, whose deficit exceeds `GOAL_FLOOR`
  C*, its distance d as d / (d + R_i) in [0, 1), and a flag 1 (all four 0 when no such cell is
  left). The same fact `ours` goes by when nothing is in reach (it seeks the nearest cell of its
  memory below (1 - gap_floor) C*, by Dijkstra distance); without it an agent whose windows
  show no deficit (a 20 m square: the coarse window reaches +-2R) has nothing to go by.

Not its own last controls: an imitator given its previous action learns to repeat it (the
"copycat" causal confusion of behaviour cloning, de Haan et al. 2019); in a first training run
with them the agents kept turning on the spot. Nothing else either: no absolute pose, no
other agent beyond R_i, no map beyond the coarse window's
reach. The network is an MLP with ReLU hidden layers whose output is one logit per row of an
action table (A, 2) of normalised controls (u / u_max, omega / w_max); the policy applies the
row of the largest logit (ties: the first) scaled by the run's (u_max, w_max). The table of the
`ours` imitation is `ours.candidate_controls` (its arcs and turns on the spot) and (0, 0).

The weights file is an .npz read with `allow_pickle=False` (data, not code: it needs no
`--trust-code`); `load_net` refuses a malformed one with one message naming what is wrong.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.ndimage import maximum_filter, uniform_filter

from ..config.registry import PolicyError
from ..model.coverage import Grid
from ..model.geometry import FloatArray
from .observation import ObsSpec, neighbour_rows, window_points

FORMAT = "anisocov-learned-1"
BUILTIN = {"dagger-ours": "dagger_ours.npz"}
"""Named built-in models (files of `anisocov/policies/models/`); "" means "dagger-ours"."""
DEFAULT = "dagger-ours"
KEYS = "format, window, actions, w0, b0, ..., w{L-1}, b{L-1}"
GOAL_FLOOR = 0.01
"""A cell counts as uncovered for `goal_rows` when its deficit exceeds this share of C*
(`ours`' default gap_floor)."""
N_GOAL = 4


@dataclass(frozen=True)
class LearnedNet:
    """A loaded network. window: (half_f, res_f / R, half_c, res_c / R, K); actions: (A, 2)
    normalised controls; weights[l]: (F_l, F_{l+1}) float32, biases[l]: (F_{l+1},) float32."""

    window: tuple[int, float, int, float, int]
    actions: FloatArray
    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    expert: str = ""
    hold: float = 0.0
    """[s] each choice is held this long (0: a new one every step), as `ours` holds its
    choice between replans: a choice made anew at every step can flip between two turns."""
    goal: bool = False
    """Whether the input ends with the N_GOAL numbers of `goal_rows`."""

    @property
    def n_inputs(self) -> int:
        hf, _, hc, _, k = self.window
        return 2 * (2 * hf + 1) ** 2 + 2 * (2 * hc + 1) ** 2 + 5 * k + N_GOAL * self.goal

    def specs(self, radius: float) -> tuple[ObsSpec, ObsSpec]:
        """The fine and coarse window specs for sensing radius R [m]."""
        hf, rf, hc, rc, k = self.window
        return ObsSpec(hf, rf * radius, k), ObsSpec(hc, rc * radius, k)

    def logits(self, x: np.ndarray) -> np.ndarray:
        """(N, A) float32 logits of inputs x (N, F): h_{l+1} = relu(h_l W_l + b_l), the last
        layer linear."""
        h = np.asarray(x, dtype=np.float32)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = h @ w + b
            if i < last:
                h = np.maximum(h, np.float32(0.0))
        return h

    def act(self, x: np.ndarray) -> FloatArray:
        """(N, 2) normalised controls: the action table's row of each agent's largest logit."""
        return self.actions[np.argmax(self.logits(x), axis=1)]


def model_path(model: str) -> Path | None:
    """The weights file a `policy.learned.model` names: "" or a built-in name -> the packaged
    file; a path ending in .npz -> that path; anything else -> None (not a NumPy network)."""
    if model in ("", *BUILTIN):
        name = BUILTIN[model or DEFAULT]
        return Path(str(resources.files("anisocov.policies").joinpath("models", name)))
    if model.endswith(".npz"):
        return Path(model)
    return None


def load_net(path: str | Path) -> LearnedNet:
    """The network of an .npz weights file (read with allow_pickle=False); PolicyError naming
    what is wrong for a missing, unreadable or malformed one."""
    where = f"learned weights file '{path}'"

    def bad(what: str) -> PolicyError:
        return PolicyError(f"{where} is malformed: {what} (expected the arrays {KEYS})")

    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise PolicyError(f"{where}: no such file") from None
    except (OSError, ValueError) as err:
        raise PolicyError(f"{where} is not a NumPy .npz archive of arrays: {err}") from None
    missing = [k for k in ("format", "window", "actions", "w0", "b0") if k not in data]
    if missing:
        raise bad(f"missing {', '.join(missing)}")
    if str(data["format"]) != FORMAT:
        raise bad(f"format {str(data['format'])!r}, not {FORMAT!r}")
    win = np.asarray(data["window"], dtype=float)
    if win.shape != (5,) or not np.all(np.isfinite(win)):
        raise bad("window must hold 5 finite numbers (half_f, res_f/R, half_c, res_c/R, K)")
    hf, rf, hc, rc, k = win
    if min(hf, hc) < 1 or min(rf, rc) <= 0 or k < 0 or any(v != int(v) for v in (hf, hc, k)):
        raise bad(f"window {win.tolist()}: halves >= 1 and K >= 0 integers, resolutions > 0")
    actions = np.asarray(data["actions"], dtype=float)
    if actions.ndim != 2 or actions.shape[1] != 2 or actions.shape[0] < 1:
        raise bad(f"actions has shape {actions.shape}, not (A, 2)")
    if not np.all(np.abs(actions) <= 1.0):
        raise bad("actions are normalised controls, each in [-1, 1]")
    n_layers = sum(1 for key in data if key.startswith("w") and key[1:].isdigit())
    weights, biases = [], []
    for i in range(n_layers):
        if f"w{i}" not in data or f"b{i}" not in data:
            raise bad(f"layer {i} lacks w{i} or b{i}")
        w, b = data[f"w{i}"], data[f"b{i}"]
        if (
            w.ndim != 2
            or b.shape != (w.shape[1],)
            or not (np.all(np.isfinite(w)) and np.all(np.isfinite(b)))
        ):
            raise bad(
                f"layer {i}: w{i} {w.shape} and b{i} {b.shape} must be (m, n) and (n,), finite"
            )
        weights.append(w.astype(np.float32))
        biases.append(b.astype(np.float32))
    window = (int(hf), float(rf), int(hc), float(rc), int(k))
    hold = float(np.asarray(data.get("hold", 0.0)))
    if not (np.isfinite(hold) and 0.0 <= hold <= 10.0):
        raise bad(f"hold {hold!r} must be a number of seconds in [0, 10]")
    goal = np.asarray(data.get("goal", 0))
    if goal.shape != () or goal.item() not in (0, 1):
        raise bad(f"goal {goal.tolist()!r} must be 0 or 1")
    net = LearnedNet(
        window,
        actions,
        tuple(weights),
        tuple(biases),
        str(data.get("expert", "")),
        hold,
        bool(goal.item()),
    )
    dims = [net.n_inputs] + [w.shape[1] for w in weights]
    for i, w in enumerate(weights):
        if w.shape[0] != dims[i]:
            raise bad(f"w{i} has {w.shape[0]} rows, the layer below gives {dims[i]}")
    if dims[-1] != actions.shape[0]:
        raise bad(f"the last layer gives {dims[-1]} logits for {actions.shape[0]} actions")
    return net


def block_windows(
    poses: FloatArray, level: FloatArray, c_star: float | FloatArray, grid: Grid, spec: ObsSpec
) -> np.ndarray:
    """(N, 2, W, W) float32 windows of block statistics (module docstring): channel 0 the
    largest deficit / max C*, channel 1 the mean of the indicator of D, over the k x k grid
    cells around the grid cell containing each window point (outside the grid: 0). level:
    (ny*nx,) the broadcast Q or (N, ny*nx) each agent's Q_i."""
    n = poses.shape[0]
    own = np.ndim(level) == 2 and np.shape(level)[0] == n and n > 1
    lev = np.asarray(level, dtype=float).reshape(-1, grid.ny, grid.nx)
    cs = np.asarray(c_star, dtype=float)
    scale = float(np.max(cs))
    dom = grid.in_domain
    k = max(1, round(spec.window_res / grid.cell))
    deficit = np.where(dom, np.maximum(cs - lev, 0.0), 0.0) / scale  # (1 or N, ny, nx)
    peak = np.stack([maximum_filter(d, size=k, mode="constant", cval=0.0) for d in deficit])
    share = uniform_filter(dom.astype(float), size=k, mode="constant", cval=0.0)
    pts = window_points(poses, spec)  # (N, W, W, 2)
    col = np.floor((pts[..., 0] - grid.x0) / grid.cell)
    row = np.floor((pts[..., 1] - grid.y0) / grid.cell)
    on = (col >= 0) & (col < grid.nx) & (row >= 0) & (row < grid.ny)
    r = np.where(on, row, 0).astype(np.intp)
    c = np.where(on, col, 0).astype(np.intp)
    j = np.arange(n)[:, None, None] if own else 0
    out = np.empty((n, 2, *pts.shape[1:3]), dtype=np.float32)
    out[:, 0] = np.where(on, peak[j, r, c], 0.0)
    out[:, 1] = np.where(on, share[r, c], 0.0)
    return out


def goal_rows(
    poses: FloatArray, level: FloatArray, c_star: float | FloatArray, grid: Grid, radius: float
) -> np.ndarray:
    """(N, 4) float32 [cos b, sin b, d / (d + R), 1] of each agent (module docstring): b the
    bearing in the agent's frame (b = atan2(dy, dx) - theta_i) and d the Euclidean distance
    from q_i to the nearest centre of a cell of D whose deficit C* - Q exceeds GOAL_FLOOR C*;
    a row of zeros when none is left. level: (ny*nx,) the broadcast Q or (N, ny*nx) each
    agent's own Q_i (then row i uses Q_i only)."""
    n = poses.shape[0]
    lev = np.asarray(level, dtype=float).reshape(-1, grid.ny * grid.nx)
    own = lev.shape[0] == n and n > 1
    cs = np.broadcast_to(np.asarray(c_star, dtype=float), (grid.ny, grid.nx)).ravel()
    dom = grid.in_domain.ravel()
    want = dom[None] & (cs[None] - lev > GOAL_FLOOR * cs[None])  # (1 or N, cells)
    centres = grid.centres().reshape(-1, 2)
    out = np.zeros((n, N_GOAL), dtype=np.float32)
    for i in range(n):
        cells = centres[want[i if own else 0]]
        if len(cells) == 0:
            continue
        rel = cells - poses[i, :2]
        d2 = np.einsum("ij,ij->i", rel, rel)
        j = int(np.argmin(d2))
        d = float(np.sqrt(d2[j]))
        b = float(np.arctan2(rel[j, 1], rel[j, 0]) - poses[i, 2])
        out[i] = (np.cos(b), np.sin(b), d / (d + radius), 1.0)
    return out


def net_inputs(
    net: LearnedNet,
    poses: FloatArray,
    level: FloatArray,
    c_star: float | FloatArray,
    grid: Grid,
    radii: FloatArray,
) -> np.ndarray:
    """(N, F) float32 inputs of every agent (module docstring). poses (N, 3); level (ny*nx,)
    or (N, ny*nx); radii (N,) R_i [m]. The windows' resolutions scale with R_i of agent 0's group
    (the team's R; the shipped model was trained on one R)."""
    radius = float(np.asarray(radii, dtype=float).reshape(-1)[0])
    fine, coarse = net.specs(radius)
    n = poses.shape[0]
    rows, mask = neighbour_rows(poses, np.asarray(radii, dtype=float), net.window[4])
    rows = rows.copy()
    rows[..., :2] /= np.asarray(radii, dtype=np.float32).reshape(-1, 1, 1)
    parts = [
        block_windows(poses, level, c_star, grid, fine).reshape(n, -1),
        block_windows(poses, level, c_star, grid, coarse).reshape(n, -1),
        rows.reshape(n, -1),
        mask.astype(np.float32),
    ]
    if net.goal:
        parts.append(goal_rows(poses, level, c_star, grid, radius))
    return np.concatenate(parts, axis=1).astype(np.float32)


def save_net(
    path: str | Path,
    window: tuple[int, float, int, float, int],
    actions: FloatArray,
    weights: list[np.ndarray],
    biases: list[np.ndarray],
    expert: str = "",
    hold: float = 0.0,
    goal: bool = False,
) -> None:
    """Write a weights file `load_net` reads (compressed .npz of plain arrays)."""
    arrays: dict[str, np.ndarray] = {
        "format": np.array(FORMAT),
        "window": np.array(window, dtype=float),
        "actions": np.asarray(actions, dtype=float),
        "expert": np.array(expert),
        "hold": np.array(float(hold)),
        "goal": np.array(int(goal)),
    }
    for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
        arrays[f"w{i}"] = np.asarray(w, dtype=np.float32)
        arrays[f"b{i}"] = np.asarray(b, dtype=np.float32)
    np.savez_compressed(path, **arrays)  # type: ignore[arg-type]


__all__ = [
    "BUILTIN",
    "DEFAULT",
    "FORMAT",
    "LearnedNet",
    "block_windows",
    "goal_rows",
    "load_net",
    "model_path",
    "net_inputs",
    "save_net",
]
