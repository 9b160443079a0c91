"""A batched Gymnasium vector environment: B worlds of one scenario stepped in one compiled call.

`BatchedCoverageEnv(scenario, num_envs)` is a `gymnasium.vector.VectorEnv` (gymnasium 1.x
semantics) whose sub-environments are worlds; each world holds N agents, and its action and
observation are those of all its agents stacked agent-major, (N, ...) per world, following the
learning-environment spec of issue 14 (docs/rl.md):

- single_action_space: Box((N, 2), float32), row i = agent_i's (u [m/s], omega [rad/s]) within
  [-u_max, u_max] x [-w_max, w_max]; u_max = `policy.max_speed` or else
  `limits.coverage_speed_bound`, w_max = `policy.max_turn_rate` or else
  `limits.default_turn_limit`. action_space: Box((B, N, 2)).
- single_observation_space: Dict(map (N, 2, W, W) float32, self (N, 2) float32, neighbours
  (N, K, 4) float32, mask MultiBinary((N, K)) int8); observation_space: the same with a leading
  B (`gymnasium.vector.utils.batch_space`).
- rewards (B,): the mean over a world's agents of the spec's per-agent reward (the shared
  (E(t) - E(t + dt)) / E(0), plus `credit` times the agent's own share, minus `guard_penalty`
  when the guard cut its speed); the per-agent values are in infos["agent_rewards"] (B, N).
- terminations (B,): covered fraction >= `target`; truncations (B,): the step count reached
  duration / dt.
- autoreset: next-step (`metadata["autoreset_mode"]`, Gymnasium's default): the step after a
  world ends resets it (its action is ignored) and returns its first observation, reward 0,
  terminated = truncated = False.
- seeding: `reset(seed=s)` gives world k the world of `build_setup(scenario, seed=s + k)`;
  its e-th later episode (autoreset or `reset()` without a seed) is seed s + k + e B, so no two
  episodes of a batch share a start. Without any seed s = `scenario.seed`.
- reset mask: `reset(options={"reset_mask": mask})` (B,) bool resets only those worlds to
  their next episode; the others keep their state and observation bit for bit.
- normalize_actions=True: the action box is [-1, 1] and the physical action is the given one
  times (u_max, w_max); the observation bounds are derived in `bounds`.
- render (render_mode "rgb_array"): a tuple of one frame per world (`render_world(k)`).
- registered as `registration.BATCHED_ID` ("anisocov/CoverageBatched-v0", its
  `vector_entry_point`): ``gymnasium.make_vec(BATCHED_ID, num_envs=64, scenario=...)``.

Supported: a rectangular domain, circular obstacles (fixed and seeded) with occlusion off,
shared coverage memory, a constant C*, one sensor for all agents, N <= `neighbours.DENSE_MAX`,
the guard on or off. The scenario's policy and supervisor are not run (the actions come from
the learner); anything else (polygons, occlusion, own memory, priority maps, mixed teams,
faults) is refused by `ValueError` in the constructor. Importing this module needs gymnasium.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..config.loading import load_scenario
from ..config.scenario import Scenario
from ..model.coverage import Grid
from ..model.geometry import FloatArray
from ..model.neighbours import DENSE_MAX
from ..model.sensing import Footprint
from ..policies.observation import ObsSpec
from ..sim.engine import sector_capacity
from ..world.limits import coverage_speed_bound, default_turn_limit
from ..world.setup import build_setup, initial_poses, place_obstacles
from .bounds import observation_bounds
from .frames import frame, frame_dataset
from .registration import BATCHED_ID, env_spec

PARALLEL_MIN_WORLDS = 4
"""From this many worlds a step runs them over all cores: below it a parallel launch costs more
than it saves (docs/rl.md: with OpenMP's spin-waiting on a busy machine, far more)."""

MEMORY_LIMIT = 8 * 2**30
"""Default `memory_limit` [bytes] of a `BatchedCoverageEnv`: the most its worlds' state, spaces
and one step's observation may take (`memory_estimate`); raise it deliberately for a larger
batch."""

INT64_MAX = int(np.iinfo(np.int64).max)
"""The largest seed `_seeds` returns as int64 (beyond it, Python ints)."""

NOT_SUPPORTED = (
    "the batched environment supports rectangle domains, circular obstacles with occlusion "
    "off, shared memory, a constant C*, one sensor and no faults"
)


def _refusal(scn: Scenario) -> str | None:
    """Why the batched worlds cannot host `scn` (None: they can)."""
    d, ob = scn.domain, scn.obstacles
    if d.boundary is not None or d.holes or d.geojson is not None or ob.polygons:
        return "a polygonal domain or polygon obstacles (docs/shapes.md)"
    if (ob.circles or ob.random_count) and scn.occlusion.enabled is not False:
        return "occlusion (set occlusion.enabled = false to run obstacles without it)"
    if scn.coverage.memory != "shared":
        return "coverage.memory = 'own'"
    if scn.priority.presets or scn.priority.file is not None:
        return "a priority map C*(p) ([priority])"
    if scn.agents.group:
        return "a mixed team ([[agents.group]])"
    if scn.faults.freeze or scn.faults.pose_noise_xy or scn.faults.pose_noise_theta:
        return "faults (freeze, pose noise)"
    if scn.agents.count > DENSE_MAX:
        return f"more than {DENSE_MAX} agents per world (agents.count = {scn.agents.count})"
    return None


def memory_estimate(
    num_envs: int,
    agents: int,
    cells: int,
    capacity: int,
    obstacles: int,
    width: int,
    k: int,
    candidates: int = 0,
) -> dict[str, int]:
    """Bytes the env allocates, by part, before the first step: the worlds' state (the grid's
    coverage and domain, the footprint buffers of `capacity` cells per agent and the sampler's
    `candidates` (`kernels.env_batched.candidate_count`), poses...), the
    observation buffers (map window width x width, k neighbours) and their copy returned by a
    step (written by the kernel, fresh each step) and the last step's still held by a caller,
    and the batched spaces' bounds (a Box keeps low and high arrays of its full shape)."""
    b, n = num_envs, agents
    window = n * 2 * width * width * 4  # float32 map of one world
    neighbours = n * k * 4 * 4  # float32 (K, 4)
    per_world = {
        "grid": cells * (8 + 1),  # Q (float64) and D (bool)
        "footprints": n * capacity * (4 + 8) + candidates * (3 * 8 + 8 + 1),  # idx, S; list
        "map window": 4 * window,  # this step's and the last step's, the space's bounds
        "neighbours": 4 * neighbours + 2 * n * k,  # the same, and the int8 mask and its copy
        "poses and the rest": n * (3 * 8 * 2 + 2 * 8 * 2 + 8 + 8 + 1 + 4 * 2 * 4 * 2)
        + obstacles * 24
        + 17 * 8,
    }
    out = {part: b * size for part, size in per_world.items()}
    out["map window"] += 2 * window  # the single world's space, once
    out["neighbours"] += 2 * neighbours
    return out


def _check_memory(
    parts: dict[str, int], num_envs: int, window_half: int, max_neighbours: int, limit: int
) -> None:
    """ValueError naming the argument that makes the env too large for `limit` bytes."""
    total = sum(parts.values())
    if total <= limit:
        return
    gib = 2**30
    per_world = total / num_envs
    largest = max(parts, key=lambda p: parts[p])
    if per_world <= limit:  # the number of worlds
        what = f"num_envs = {num_envs:,}"
    elif largest == "map window":
        what = f"window_half = {window_half:,} (a {2 * window_half + 1:,}-cell window)"
    elif largest == "neighbours":
        what = f"max_neighbours = {max_neighbours:,}"
    else:  # the scenario's own size: its grid, its footprints, its team
        what = "the scenario (domain.cell, sensing.radius, agents.count)"
    fits = f", at most {int(limit // per_world):,} such worlds" if per_world <= limit else ""
    raise ValueError(
        f"{what} would need about {total / gib:.3g} GiB ({num_envs:,} world(s) of "
        f"{per_world / 2**20:.3g} MiB, the largest part {largest}: {parts[largest] / gib:.3g} "
        f"GiB); allowed: memory_limit = {limit / gib:.3g} GiB{fits} (fewer worlds, a smaller "
        "window_half, or raise memory_limit)"
    )


def _is_int(v: Any) -> bool:
    """An integer that is not a bool (True is an int to Python, not a count to us)."""
    return isinstance(v, int | np.integer) and not isinstance(v, bool | np.bool_)


def _checked_arguments(
    scn: Scenario,
    num_envs: Any,
    window_half: Any,
    window_res: float | None,
    max_neighbours: Any,
    memory_limit: Any,
    target: float,
    credit: float,
    guard_penalty: float,
) -> tuple[int, int, int, int]:
    """`BatchedCoverageEnv`'s arguments checked (one ValueError naming the argument and what
    is allowed): (num_envs, window_half, max_neighbours, memory_limit) as integers."""
    why = _refusal(scn)
    if why is not None:
        raise ValueError(f"{NOT_SUPPORTED}; this scenario has {why}")
    if not (_is_int(num_envs) and num_envs >= 1):
        raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    if not (_is_int(window_half) and window_half >= 0):
        raise ValueError(f"window_half must be an integer >= 0, got {window_half!r}")
    if window_half == 0 and window_res is None:
        raise ValueError("window_half = 0 needs window_res (the default is R / window_half)")
    if not (_is_int(max_neighbours) and max_neighbours >= 0):
        raise ValueError(f"max_neighbours must be an integer >= 0, got {max_neighbours!r}")
    if not (_is_int(memory_limit) and memory_limit >= 1):
        raise ValueError(f"memory_limit must be an integer >= 1 [bytes], got {memory_limit!r}")
    num_envs, window_half = int(num_envs), int(window_half)
    max_neighbours, memory_limit = int(max_neighbours), int(memory_limit)
    if not 0.0 < target <= 1.0:
        raise ValueError(f"target must be in (0, 1], got {target}")
    for name, v in (("credit", credit), ("guard_penalty", guard_penalty)):
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v}")
    return num_envs, window_half, max_neighbours, memory_limit


class BatchedCoverageEnv(VectorEnv):
    """B worlds of one scenario as a Gymnasium vector env (see the module docstring).

    scenario: a `Scenario`, a built-in name or a file; num_envs: B; window_half: the map
    window's half side in cells (W = 2 half + 1); window_res: its cell side [m] (default R /
    half); max_neighbours: K; target: the covered fraction that terminates; credit,
    guard_penalty: reward options; clip_actions: clip out-of-box actions instead of refusing
    them (NaN is refused either way); overrides: `--set` style "key=value" for a named scenario;
    parallel: worlds over all cores (`step_worlds_parallel`); default from
    `PARALLEL_MIN_WORLDS` worlds on. The numbers are the same either way. memory_limit: the
    most bytes the env may allocate (`memory_estimate`, checked before anything large is
    allocated; default MEMORY_LIMIT).
    """

    def __init__(
        self,
        scenario: Scenario | str | Path = "paper",
        num_envs: int = 1,
        *,
        window_half: int = 8,
        window_res: float | None = None,
        max_neighbours: int = 4,
        target: float = 0.99,
        credit: float = 0.0,
        guard_penalty: float = 0.0,
        clip_actions: bool = False,
        normalize_actions: bool = False,
        overrides: list[str] | None = None,
        parallel: bool | None = None,
        memory_limit: int = MEMORY_LIMIT,
        render_mode: str | None = None,
    ) -> None:
        from ..kernels import env_batched as env_batched_kernel

        self.spec = env_spec(
            BATCHED_ID,
            {
                "scenario": scenario, "num_envs": num_envs, "window_half": window_half,
                "window_res": window_res, "max_neighbours": max_neighbours, "target": target,
                "credit": credit, "guard_penalty": guard_penalty, "clip_actions": clip_actions,
                "normalize_actions": normalize_actions, "overrides": overrides,
                "parallel": parallel, "memory_limit": memory_limit, "render_mode": render_mode,
            },
        )  # fmt: skip
        if not isinstance(normalize_actions, bool | np.bool_):
            raise ValueError(f"normalize_actions must be True or False, got {normalize_actions!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")

        scn = scenario if isinstance(scenario, Scenario) else load_scenario(scenario, overrides)
        num_envs, window_half, max_neighbours, memory_limit = _checked_arguments(
            scn, num_envs, window_half, window_res, max_neighbours, memory_limit, target,
            credit, guard_penalty,
        )  # fmt: skip
        self._k = env_batched_kernel
        self.metadata = {
            "autoreset_mode": AutoresetMode.NEXT_STEP,
            "render_modes": ["rgb_array"],
            "render_fps": 10,
        }
        self.render_mode = render_mode
        self.scenario = scn
        self.setup = su = build_setup(scn)
        if not isinstance(su.sensor, Footprint):
            raise ValueError(f"{NOT_SUPPORTED}; this scenario's policy deposits with a disc")
        self.num_envs = nb = num_envs
        self.n_agents = n = su.initial_poses.shape[0]
        self.possible_agents = [f"agent_{i}" for i in range(n)]
        self.window_half = window_half
        fp, g, lp = su.footprint, su.grid, su.loop
        self.window_res = float(fp.radius / window_half if window_res is None else window_res)
        if not (self.window_res > 0 and math.isfinite(self.window_res)):
            raise ValueError(f"window_res must be a finite number > 0, got {window_res}")
        self.max_neighbours = k = max_neighbours
        self.target, self.credit, self.guard_penalty = target, credit, guard_penalty
        self.clip_actions = clip_actions
        self.normalize_actions = bool(normalize_actions)
        self.u_max = lp.max_speed if lp.max_speed is not None else coverage_speed_bound(scn)
        self.w_max = lp.max_turn_rate if lp.max_turn_rate is not None else default_turn_limit(scn)
        self.action_scale = np.array([self.u_max, self.w_max])  # physical = scale * normalised
        self.bounds = observation_bounds(scn, ObsSpec(window_half, self.window_res, max_neighbours))
        self.dt, self.n_steps = lp.dt, lp.n_steps
        w = 2 * window_half + 1
        cells = g.nx * g.ny
        cap = sector_capacity(g, fp)
        k_obs = su.obstacles.shape[0]
        lc = self._k.candidate_count(fp.radius, g.cell, g.nx, g.ny, cap)
        parts = memory_estimate(nb, n, cells, cap, k_obs, w, k, candidates=lc)
        _check_memory(parts, nb, window_half, max_neighbours, memory_limit)
        self._make_spaces(n, w, k)
        self._allocate(nb, n, cells, cap, k_obs)
        self._cand = np.zeros((nb, 3, lc))  # sample_flat's candidates: dx, dy, S
        self._cand_cell = np.zeros((nb, lc), dtype=np.int64)
        self._cand_in = np.zeros((nb, lc), dtype=np.bool_)
        self._obs_shapes = ((nb, n, 2, w, w), (nb, n, 2), (nb, n, k, 4), (nb, n, k))
        self._geo = np.array(
            [fp.radius, fp.half_angle, g.x0, g.y0, g.cell, lp.c_star, lp.dt, lp.max_substep,
             su.avoidance.safety_radius, lp.clearance, g.nx * g.cell, g.ny * g.cell,
             g.cell_area, self.window_res],
        )  # fmt: skip
        self._dims = np.array([g.nx, g.ny, window_half], dtype=np.int64)
        self._flags = np.array([lp.guard], dtype=np.bool_)
        self._steps = np.zeros(nb, dtype=np.int64)
        self._episode = np.zeros(nb, dtype=np.int64)
        self._world_index = np.arange(nb)
        self._base_seed = scn.seed
        self._done = np.zeros(nb, dtype=np.bool_)
        self._fixed_dom: np.ndarray | None = None
        if not scn.obstacles.random_count:  # D is the same in every world and episode
            self._fixed_dom = np.ascontiguousarray(g.in_domain.ravel())
        self._no_actions = np.zeros((nb, n, 2))
        self._parallel = nb >= PARALLEL_MIN_WORLDS if parallel is None else bool(parallel)
        self._started = False

    def _make_spaces(self, n: int, w: int, k: int) -> None:
        """The action box (the loop's limits, or [-1, 1] with normalize_actions) and the
        observation dict of one world (`bounds.ObservationBounds`: the applied (u, omega) are
        bounded by the box, since only the given actions drive the agents), and their batches
        over the worlds."""
        if self.normalize_actions:
            low = np.full((n, 2), -1.0, dtype=np.float32)
        else:
            low = np.tile(np.array([-self.u_max, -self.w_max], dtype=np.float32), (n, 1))
        self.single_action_space = gym.spaces.Box(low, -low, dtype=np.float32)
        b = self.bounds
        self.single_observation_space = gym.spaces.Dict(
            {
                "map": b.map_space((n,)),
                "self": b.self_space(True, (n,)),
                "neighbours": b.neighbours_space((n,)),
                "mask": gym.spaces.MultiBinary((n, k)),
            }
        )
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._lo = self.single_action_space.low.astype(np.float64)
        self._hi = self.single_action_space.high.astype(np.float64)

    def _allocate(self, nb: int, n: int, cells: int, cap: int, k_obs: int) -> None:
        """The worlds' state, B = nb worlds leading: poses, Q, the footprint samples (cap
        cells an agent), the domains and obstacles, the errors and counts, the actions held.
        The observation arrays are new at every step (`_call`)."""
        self._poses = np.zeros((nb, n, 3))
        self._q = np.zeros((nb, cells))
        self._idx = np.zeros((nb, n, cap), dtype=np.int32)
        self._s = np.zeros((nb, n, cap))
        self._counts = np.zeros((nb, n), dtype=np.int64)
        self._dom = np.zeros((nb, cells), dtype=np.bool_)
        self._obstacles = np.zeros((nb, k_obs, 3))
        self._start = np.zeros((nb, n, 3))
        self._e0 = np.ones(nb)
        self._n_domain = np.ones(nb, dtype=np.int64)
        self._err = np.zeros(nb)
        self._ncov = np.zeros(nb, dtype=np.int64)
        self._applied = np.zeros((nb, n, 2))
        self._limited = np.zeros((nb, n), dtype=np.bool_)
        self._credit = np.zeros((nb, n))
        self._status = np.zeros(nb, dtype=np.int64)

    # ------------------------------------------------------------------------ worlds

    def world_seed(self, k: int) -> int:
        """The seed of world k's current (or next, before a reset) episode: s + k + e B (a
        Python int: any seed >= 0, as `CoverageEnv` takes it)."""
        return self._base_seed + k + int(self._episode[k]) * self.num_envs

    def _prepare(self, k: int) -> None:
        """Start poses, obstacles and D of world k's next episode (the draws of build_setup)."""
        scn, seed = self.scenario, self.world_seed(k)
        rng = np.random.default_rng(seed)
        obstacles = place_obstacles(scn, rng)
        self._start[k] = initial_poses(scn, obstacles, rng)
        self._obstacles[k] = obstacles
        if self._fixed_dom is not None:
            dom = self._fixed_dom
        else:
            d = scn.domain
            dom = Grid.rectangle(d.width, d.height, d.cell, obstacles).in_domain.ravel()
        self._dom[k] = dom
        n_dom = int(dom.sum())
        self._n_domain[k] = n_dom
        self._e0[k] = self.setup.loop.c_star**3 * (float(n_dom) * self.setup.grid.cell_area)

    def _call(self, mode: np.ndarray, actions: np.ndarray) -> None:
        """One compiled call: every world stepped or reset (mode (B,), never IDLE here) and
        observed into new arrays, which the step returns as they are (no copy)."""
        fn = self._k.step_worlds_parallel if self._parallel else self._k.step_worlds
        shapes = self._obs_shapes
        self._map = np.empty(shapes[0], dtype=np.float32)
        self._self = np.empty(shapes[1], dtype=np.float32)
        self._nb = np.empty(shapes[2], dtype=np.float32)
        self._mask = np.empty(shapes[3], dtype=np.int8)
        fn(
            mode, self._poses, self._q, self._idx, self._s, self._counts, self._dom,
            self._obstacles, actions, self._start, self._e0, self._geo, self._dims, self._flags,
            self._err, self._ncov, self._applied, self._limited, self._credit, self._status,
            self._cand, self._cand_cell, self._cand_in, self._map, self._self, self._nb, self._mask,
        )  # fmt: skip
        bad = np.flatnonzero(self._status[mode != self._k.IDLE] != self._k.OK)
        if bad.size:
            b = int(np.flatnonzero(mode != self._k.IDLE)[bad[0]])
            what = "a pose became non-finite" if self._status[b] == self._k.NON_FINITE else (
                "a footprint buffer was too small (bug)"
            )  # fmt: skip
            raise RuntimeError(f"world {b} at step {self._steps[b]}: {what}")

    def _obs(self) -> dict[str, np.ndarray]:
        """The last `_call`'s observation arrays (new at each call: nothing the env writes
        later aliases them)."""
        return {"map": self._map, "self": self._self, "neighbours": self._nb, "mask": self._mask}

    def _infos(self, agent_rewards: FloatArray) -> dict[str, Any]:
        return {
            "covered_fraction": self._ncov / self._n_domain,
            "agent_rewards": agent_rewards,
            "guard_limited": self._limited.copy(),
            "seed": self._seeds(),
        }

    def _seeds(self) -> np.ndarray:
        """(B,) every world's `world_seed`: int64, or Python ints (object) beyond int64."""
        nb = self.num_envs
        if self._base_seed + nb + int(self._episode.max()) * nb <= INT64_MAX:
            return self._base_seed + self._world_index + self._episode * nb
        return np.array([self.world_seed(k) for k in range(nb)], dtype=object)

    # ------------------------------------------------------------------------- API

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Reset every world: world k gets `build_setup(scenario, seed + k)` for a seed, else
        its next episode (s + k + e B).

        options={"reset_mask": mask}, mask (B,) bool numpy array with a True (Gymnasium 1.x's
        vector-env convention, as `SyncVectorEnv`): only the worlds with mask[k] start their
        next episode (s + k + (e + 1) B); the others keep their state and their observation bit
        for bit, and a pending autoreset of theirs stays pending. With a mask no seed is taken
        (it would re-seed every world's sequence: `reset(seed=...)` without a mask does)."""
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(f"reset takes only the option 'reset_mask', got {sorted(options)}")
        if mask is not None:
            return self._reset_masked(self._checked_mask(mask, seed))
        if seed is not None:
            if not _is_int(seed) or seed < 0:
                raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
            self._base_seed = int(seed)
            self._episode[:] = 0
        elif self._started:
            self._episode += 1
        for k in range(self.num_envs):
            self._prepare(k)
        mode = np.full(self.num_envs, self._k.RESET, dtype=np.int64)
        self._call(mode, self._no_actions)
        self._steps[:] = 0
        self._done[:] = False
        self._started = True
        return self._obs(), self._infos(np.zeros((self.num_envs, self.n_agents)))

    def _checked_mask(self, mask: Any, seed: int | None) -> np.ndarray:
        """The reset mask (B,) bool, or one ValueError/TypeError saying what is allowed."""
        nb = self.num_envs
        if not self._started:
            raise RuntimeError(
                "call reset() before reset(options={'reset_mask': ...}): a mask resets some "
                "worlds of a batch that has started"
            )
        if seed is not None:
            raise ValueError(
                "reset(seed=..., options={'reset_mask': ...}): a seed would re-seed every "
                "world's episode sequence; the masked worlds start their next episode "
                "(seed s + k + e B). Reset all worlds with reset(seed=...) instead"
            )
        if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (nb,):
            what = (
                f"a {mask.dtype} array of shape {mask.shape}"
                if isinstance(mask, np.ndarray)
                else type(mask).__name__
            )
            raise TypeError(
                f"options['reset_mask'] must be a numpy bool array of shape ({nb},), got {what}"
            )
        if not mask.any():
            raise ValueError("options['reset_mask'] must have at least one True (a world to reset)")
        return mask

    def _reset_masked(self, mask: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Reset the worlds of `mask` (B,) to their next episode; the others stay as they are
        (the kernel leaves IDLE worlds and their observation rows alone; the rows are copied
        from the last observation into the new arrays)."""
        last = self._obs()
        for k in np.flatnonzero(mask).tolist():
            self._episode[k] += 1
            self._prepare(k)
        mode = np.where(mask, self._k.RESET, self._k.IDLE).astype(np.int64)
        self._call(mode, self._no_actions)
        new = self._obs()
        keep = ~mask
        for key, arr in new.items():
            arr[keep] = last[key][keep]
        self._steps[mask] = 0
        self._done[mask] = False
        return new, self._infos(np.zeros((self.num_envs, self.n_agents)))

    def _actions(self, actions: Any, stepping: np.ndarray) -> np.ndarray:
        """(B, N, 2) float64 actions checked, clipped (clip_actions) and held to the loop's
        common limits (as Simulation._react applies them): a float array of the right shape in
        one compiled pass (`prepare_actions`), anything else, or a refusal, by `_checked`."""
        lp = self.setup.loop
        shape = (self.num_envs, self.n_agents, 2)
        scaled = self.normalize_actions  # the loop's limits after the scaling, not in the kernel
        if (
            isinstance(actions, np.ndarray)
            and actions.dtype in (np.float32, np.float64)
            and actions.shape == shape
        ):
            a = np.empty(shape)
            u_lim = math.inf if lp.max_speed is None or scaled else lp.max_speed
            w_lim = math.inf if lp.max_turn_rate is None or scaled else lp.max_turn_rate
            code = self._k.prepare_actions(
                actions, stepping, self._lo, self._hi, self.clip_actions, u_lim, w_lim, a
            )
            if code == 0:
                if not scaled:
                    return a
                a *= self.action_scale
                return self._limited_to_loop(a)
        a = self._checked(actions, stepping)  # refuses, naming the world and the agent
        if scaled:
            a *= self.action_scale
        return self._limited_to_loop(a)

    def _limited_to_loop(self, a: np.ndarray) -> np.ndarray:
        """(B, N, 2) actions clipped in place to the loop's common limits (as
        Simulation._react applies them)."""
        lp = self.setup.loop
        if lp.max_speed is not None:
            np.clip(a[..., 0], -lp.max_speed, lp.max_speed, out=a[..., 0])
        if lp.max_turn_rate is not None:
            np.clip(a[..., 1], -lp.max_turn_rate, lp.max_turn_rate, out=a[..., 1])
        return a

    def _checked(self, actions: Any, stepping: np.ndarray) -> np.ndarray:
        """(B, N, 2) float64 actions, or ValueError naming the world, the agent and the space."""
        shape = (self.num_envs, self.n_agents, 2)
        try:
            given = np.asarray(actions)
            if given.dtype.kind == "c":  # float64 would drop the imaginary part silently
                raise TypeError(f"complex values ({given.dtype}) are not real numbers")
            a = np.array(given, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ValueError(f"actions must be a real array of shape {shape}: {err}") from None
        if a.shape != shape:
            raise ValueError(
                f"actions must have shape {shape} (worlds, agents, [u, omega]), got {a.shape}; "
                f"each world's action space is {self.single_action_space}"
            )
        live = a[stepping]
        if not np.all(np.isfinite(live)):
            self._refuse(a, stepping, ~np.isfinite(a), "is not finite")
        if self.clip_actions:
            np.clip(a, self._lo, self._hi, out=a)
        elif np.any(live < self._lo) or np.any(live > self._hi):
            self._refuse(a, stepping, (a < self._lo) | (a > self._hi), "is outside the space")
        return a

    def _refuse(self, a: np.ndarray, stepping: np.ndarray, bad: np.ndarray, what: str) -> None:
        b, i, _ = (int(v) for v in np.argwhere(bad & stepping[:, None, None])[0])
        if self.normalize_actions:
            allowed = (
                f"allowed normalised u / u_max and omega / w_max in [-1, 1] (u_max = "
                f"{self.u_max:.6g} m/s, w_max = {self.w_max:.6g} rad/s)"
            )
        else:
            allowed = (
                f"allowed u in [{self._lo[i, 0]:.6g}, {self._hi[i, 0]:.6g}] m/s, omega in "
                f"[{self._lo[i, 1]:.6g}, {self._hi[i, 1]:.6g}] rad/s"
            )
        raise ValueError(
            f"world {b}, agent_{i}: action {a[b, i].tolist()} (u, omega) {what}: {allowed} "
            "(no world was stepped)"
        )

    def step(
        self, actions: Any
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One dt in every world (next-step autoreset of the worlds that ended last step)."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        resetting = self._done.copy()
        stepping = ~resetting
        a = self._actions(actions, stepping)
        for k in np.flatnonzero(resetting).tolist():
            self._episode[k] += 1
            self._prepare(k)
        e_before = self._err.copy()
        mode = np.where(resetting, self._k.RESET, self._k.STEP).astype(np.int64)
        self._call(mode, a)
        self._steps[stepping] += 1
        self._steps[resetting] = 0
        agent = np.empty((self.num_envs, self.n_agents))
        self._k.agent_rewards(
            e_before, self._err, self._e0, self._credit, self.setup.grid.cell_area,
            self.credit, self.guard_penalty, self._limited, resetting, agent,
        )  # fmt: skip
        rewards = agent.mean(axis=1)
        terminated = (self._ncov / self._n_domain >= self.target) & stepping
        truncated = (self._steps >= self.n_steps) & stepping
        self._done = terminated | truncated
        return self._obs(), rewards, terminated, truncated, self._infos(agent)

    # ------------------------------------------------------------------ inspection

    @property
    def poses(self) -> FloatArray:
        """(B, N, 3) poses [x, y, theta] (read-only copy)."""
        return self._poses.copy()

    @property
    def coverage(self) -> FloatArray:
        """(B, ny, nx) the shared coverage level Q of each world (copy)."""
        g = self.setup.grid
        return self._q.reshape(self.num_envs, g.ny, g.nx).copy()

    @property
    def error(self) -> FloatArray:
        """(B,) the running error E (6) of each world."""
        return self._err.copy()

    def render(self) -> tuple[np.ndarray, ...] | None:
        """With render_mode "rgb_array": one (H, W, 3) uint8 frame per world (the tuple
        Gymnasium's vector envs return, e.g. `SyncVectorEnv`), each `render_world(k)`. It draws
        B matplotlib figures (tens of ms each): for many worlds, render one."""
        if self.render_mode is None:
            return None
        return tuple(self.render_world(k) for k in range(self.num_envs))

    def render_world(self, k: int) -> np.ndarray:
        """(H, W, 3) uint8: world k's coverage level Q with its agents, their sectors and its
        obstacles (the single env's `render`, one montage panel of Fig. 5)."""
        if not (_is_int(k) and 0 <= k < self.num_envs):
            raise ValueError(f"world must be an integer in 0..{self.num_envs - 1}, got {k!r}")
        if not self._started:
            raise RuntimeError("call reset() before rendering")
        g = self.setup.grid
        ds = frame_dataset(self.setup, self._dom[k], self._obstacles[k])
        return frame(ds, self._q[k].reshape(g.ny, g.nx), self._poses[k])

    def close(self, **kwargs: Any) -> None:
        self.closed = True


__all__ = [
    "MEMORY_LIMIT",
    "NOT_SUPPORTED",
    "PARALLEL_MIN_WORLDS",
    "BatchedCoverageEnv",
    "memory_estimate",
]
