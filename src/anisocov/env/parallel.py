"""A learning environment over any scenario: a PettingZoo `ParallelEnv` (docs/rl.md).

`CoverageEnv` hosts an external-action policy (`HostedPolicy`) in the ordinary loop
(`simulation.Simulation`): one env step is one loop step of dt, so the shield (the guard), the
common limits, the sub-stepping of long moves, the coverage integral (4) and the record are
the loop's own, for learned actions exactly as for the baselines. The observation is
`env_obs.agent_observations` (shared with the `learned` policy), the reward the team's
decrease of E (6) normalised by E(0).

The expert. `expert_actions(env)` returns what the `paper` policy would do now (a dry run of
the step on a copy of the world), as an `ExpertActions` dict. Passed back to `step` unchanged,
it marks the step as the expert's: the env then runs the paper policy whole for that step,
its supervisor (Sec. V jumps and transits) and its switching law re-evaluated at every
sub-step, so that stepping with `expert_actions` reproduces `anisocov run` of the scenario
and seed bit for bit. The same values given as a plain dict are ordinary actions, held over the
step (they differ from the paper's run when a long avoidance move is sub-stepped or the
supervisor would fire). Residual mode (`residual=True`): the applied action is the paper
policy's (its supervisor included, re-evaluated at each sub-step) plus the given one, clipped
to the action space.

`SingleAgentEnv` (a Gymnasium `Env`): one agent learns, the others run the paper's law and
switching (no supervisor: it would move the learner) or a given callable.
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
except ImportError as err:  # pragma: no cover - the [env] extra
    raise ImportError(
        f"anisocov.env.parallel needs pettingzoo and gymnasium ({err}): pip install 'anisocov[env]'"
    ) from None

from ..config.loading import load_scenario
from ..config.scenario import Scenario
from ..model.control import COVERAGE
from ..model.coverage import h, sample_footprint
from ..model.geometry import FloatArray
from ..policies.base import Activation, Observation, Percept, Policy
from ..policies.observation import (
    OBS_KEYS,
    ObsSpec,
    action_bounds,
    agent_observations,
    split_agents,
)
from ..policies.paper import PaperPolicy
from ..sim.recorder import Recorder
from ..sim.simulation import Simulation
from .bounds import observation_bounds
from .frames import frame, frame_dataset
from .registration import COVERAGE_ID, PARALLEL_ID, env_spec

AgentCallable = Callable[[dict[str, np.ndarray]], Any]


class HostedPolicy(Policy):
    """The env's policy in the loop: external actions, the paper policy, or both.

    expert: (N,) bool, the agents the paper policy drives this step (its law (19) and the
    switching of Theorem 2 at every sub-step); the others drive `actions` (N, 2), held over
    the step. The paper's supervisor runs only when every agent is the expert's.
    residual: (N, 2) added to the paper policy's controls (then clipped to the action
    box `bounds`), or None."""

    name = "env"

    def __init__(self, paper: PaperPolicy, bounds: tuple[float, float]) -> None:
        super().__init__(paper.ctx)
        self.paper = paper
        self.bounds = bounds
        n = paper.ctx.n
        self.expert = np.zeros(n, dtype=bool)
        self.actions = np.zeros((n, 2))
        self.residual: FloatArray | None = None
        self.q_start: FloatArray | None = None  # Q before the step (for the credit)
        self.poses_start: FloatArray | None = None  # poses after the supervisor's jumps
        self.want_start = False

    def supervise(self, obs: Observation) -> Activation | None:
        if self.want_start:
            self.q_start = np.array(obs.memory.shared(), dtype=float).ravel()
        if self.expert.all():
            return self.paper.supervise(obs)
        return None

    def nominal(self, obs: Observation) -> FloatArray:
        if self.want_start:
            self.poses_start = np.array(obs.poses)
        if not self.expert.any():
            return self.actions.copy()
        out = self.paper.nominal(obs)
        out[~self.expert] = self.actions[~self.expert]
        return out

    def react(
        self, obs: Observation, nominal: FloatArray, percept: Percept
    ) -> tuple[FloatArray, FloatArray, np.ndarray]:
        if not self.expert.any():
            u, w = nominal[:, 0].copy(), nominal[:, 1].copy()
            return u, w, np.full(u.shape[0], COVERAGE, dtype=np.int8)
        u, w, mode = self.paper.react(obs, nominal, percept)
        other = ~self.expert
        u[other], w[other], mode[other] = self.actions[other, 0], self.actions[other, 1], COVERAGE
        if self.residual is not None:
            u_max, w_max = self.bounds
            u = np.clip(u + self.residual[:, 0], -u_max, u_max)
            w = np.clip(w + self.residual[:, 1], -w_max, w_max)
        return u, w, mode


class ExpertActions(dict[str, np.ndarray]):
    """agent -> (2,) float32 [u, omega]: the paper policy's controls at the start of the step
    (clipped to the action space), marked with the env state they were computed for. `raw`:
    the unclipped values (N, 2)."""

    def __init__(self, values: dict[str, np.ndarray], token: tuple[int, int], raw: FloatArray):
        super().__init__(values)
        self.token = token
        self.raw = raw
        self._frozen = {k: v.copy() for k, v in values.items()}

    def unchanged(self) -> bool:
        """Are the values still the ones `expert_actions` returned?"""
        return self.keys() == self._frozen.keys() and all(
            isinstance(self[k], np.ndarray) and np.array_equal(self[k], v)
            for k, v in self._frozen.items()
        )


def _scenario_of(scenario: str | Path | Scenario, overrides: list[str] | None) -> Scenario:
    if isinstance(scenario, Scenario):
        if overrides:
            raise ValueError("overrides apply to a scenario file or name, not a Scenario object")
        scn = scenario
    else:
        scn = load_scenario(scenario, list(overrides or []))
    if scn.policy.name != "paper":  # the env hosts the actions; the expert is the paper policy
        scn = scn.model_copy(update={"policy": scn.policy.model_copy(update={"name": "paper"})})
    return scn


class CoverageEnv(ParallelEnv):
    """PettingZoo parallel env over a scenario (a built-in name, a TOML file or a `Scenario`),
    with `--set`-style `overrides` (e.g. ["simulation.duration=60"]).

    Options (docs/rl.md): window_half, window_res [m], max_neighbours (the observation,
    `env_obs.ObsSpec`); target: covered fraction that terminates; credit: weight of each
    agent's own decrease of E in its reward; guard_penalty: subtracted per step in which the
    guard cut that agent's speed; residual: actions are added to the paper policy's;
    clip_actions: clip out-of-space actions instead of refusing them; normalize_actions:
    the action space is [-1, 1]^2 and an action a means the physical (a_u u_max, a_w w_max)
    (the default, False, keeps physical units: the `learned` policy, the expert's targets and
    saved models speak them); render_mode: "rgb_array" or None.

    `spec` is a Gymnasium `EnvSpec` (id `PARALLEL_ID`, entry point
    `coverage_v0.parallel_env`, the constructor's keyword arguments); `obs_spec` the
    observation's shape (`ObsSpec`)."""

    metadata: ClassVar[dict[str, Any]] = {
        "name": "anisocov_coverage_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 10,
    }

    def __init__(
        self,
        scenario: str | Path | Scenario = "paper",
        overrides: list[str] | None = None,
        *,
        window_half: int = 8,
        window_res: float | None = None,
        max_neighbours: int = 4,
        target: float = 0.99,
        credit: float = 0.0,
        guard_penalty: float = 0.0,
        residual: bool = False,
        clip_actions: bool = False,
        normalize_actions: bool = False,
        render_mode: str | None = None,
    ) -> None:
        kwargs = {
            "scenario": scenario, "overrides": overrides, "window_half": window_half,
            "window_res": window_res, "max_neighbours": max_neighbours, "target": target,
            "credit": credit, "guard_penalty": guard_penalty, "residual": residual,
            "clip_actions": clip_actions, "normalize_actions": normalize_actions,
            "render_mode": render_mode,
        }  # fmt: skip
        self.spec = env_spec(PARALLEL_ID, kwargs)
        self.scenario = _scenario_of(scenario, overrides)
        self.obs_spec = ObsSpec.for_scenario(self.scenario, window_half, window_res, max_neighbours)
        for name, v in (("target", target), ("credit", credit), ("guard_penalty", guard_penalty)):
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        if not 0.0 < target <= 1.0:
            raise ValueError(f"target must be a covered fraction in (0, 1], got {target}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.target = float(target)
        self.credit = float(credit)
        self.guard_penalty = float(guard_penalty)
        self.residual = bool(residual)
        self.clip_actions = bool(clip_actions)
        if not isinstance(normalize_actions, bool | np.bool_):
            raise ValueError(f"normalize_actions must be True or False, got {normalize_actions!r}")
        self.normalize_actions = bool(normalize_actions)
        self.render_mode = render_mode
        self.u_max, self.w_max = action_bounds(self.scenario)
        self.action_scale = np.array([self.u_max, self.w_max])  # physical = scale * normalised
        self.bounds = observation_bounds(self.scenario, self.obs_spec)
        n = self.scenario.agents.count
        self.possible_agents = [f"agent_{i}" for i in range(n)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._base_seed = self.scenario.seed
        self._episode = -1
        self._resets = 0  # marks ExpertActions with the episode they belong to
        self.sim: Simulation | None = None
        self._dataset: Any = None

    # ------------------------------------------------------------------------ spaces

    @functools.cache  # noqa: B019 (one space object per agent, PettingZoo)
    def observation_space(self, agent: str) -> spaces.Dict:
        self._check_agent(agent)
        return self.bounds.agent_space(self._own_applied_bounded())

    def _own_applied_bounded(self) -> bool:
        """Is every agent's applied (u, omega) inside the action box? Yes when it drives
        only its own (checked) actions; an expert step (`expert_actions`) applies the paper
        law, which is not held to the box unless the scenario sets the loop's limits
        (`policy.max_speed`, `policy.max_turn_rate`: its speed may exceed the coverage bound
        by ~20 % on the grid, docs/errata.md sec. 10)."""
        pol = self.scenario.policy
        return pol.max_speed is not None and pol.max_turn_rate is not None

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        if self.normalize_actions:
            return spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        hi = np.array([self.u_max, self.w_max], dtype=np.float32)
        return spaces.Box(-hi, hi, dtype=np.float32)

    @functools.cached_property
    def state_space(self) -> spaces.Box:
        """Poses (N * 3) then the deficit (C* - Q)+ of every grid cell (ny * nx), each within
        `ObservationBounds.state_bounds`."""
        low, high = self.bounds.state_bounds(len(self.possible_agents), self._grid_size())
        return spaces.Box(low, high, dtype=np.float32)

    def _grid_size(self) -> int:
        d = self.scenario.domain
        return round(d.width / d.cell) * round(d.height / d.cell)

    def _check_agent(self, agent: str) -> None:
        if agent not in self._index:
            raise ValueError(f"unknown agent {agent!r} (agents: {', '.join(self.possible_agents)})")

    # ------------------------------------------------------------------------ episodes

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, Any]]]:
        """The world of `build_setup(scenario, seed)`; without a seed, the next of the
        sequence seed + episode index after the last seeded reset (options: accepted and
        unused)."""
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
            self._base_seed, self._episode = int(seed), 0
        else:
            self._episode += 1
        self._resets += 1
        sim = Simulation(self.scenario, self._base_seed + self._episode)
        if not isinstance(sim.policy, PaperPolicy):
            raise TypeError("the env's world must host the paper policy")
        sim.policy = HostedPolicy(sim.policy, (self.u_max, self.w_max))
        sim._start()
        self.sim = sim
        self.agents = list(self.possible_agents)
        self._e0 = sim.error
        self._dataset = None
        obs = self._observations()
        return obs, {a: {} for a in self.agents}

    def _observations(self) -> dict[str, dict[str, np.ndarray]]:
        batch = self.observe_all()
        return {a: split_agents(batch, i) for i, a in enumerate(self.possible_agents)}

    def observe_all(self) -> dict[str, np.ndarray]:
        """Every agent's observation of the current state, batched ((N, ...) arrays)."""
        sim = self._require()
        su = sim.setup
        own = sim.q_own
        level = own if own is not None else sim.q_total
        return agent_observations(
            sim.poses, level, su.c_star_field, su.grid, sim.applied, su.team.radius, self.obs_spec
        )

    def _require(self) -> Simulation:
        if self.sim is None:
            raise RuntimeError("call reset() first")
        return self.sim

    # ------------------------------------------------------------------------ stepping

    def _actions_array(self, actions: Mapping[str, Any]) -> FloatArray:
        """(N, 2) float64 from the dict; ValueError naming the agent and the allowed space."""
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions must be a dict agent -> (u, omega), got {type(actions)}")
        for a in actions:
            if a not in self._index:
                raise ValueError(
                    f"unknown agent {a!r} in actions (agents: {', '.join(self.agents)})"
                )
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for {', '.join(missing)}")
        out = np.zeros((len(self.possible_agents), 2))
        allowed = (
            f"Box(low=[{-self.u_max:.6g}, {-self.w_max:.6g}], high=[{self.u_max:.6g}, "
            f"{self.w_max:.6g}]) of (u [m/s], omega [rad/s])"
        )
        if self.normalize_actions:
            allowed = (
                "Box(low=[-1, -1], high=[1, 1]) of normalised (u / u_max, omega / w_max), "
                f"u_max = {self.u_max:.6g} m/s, w_max = {self.w_max:.6g} rad/s"
            )
        scale = self.action_scale if self.normalize_actions else None
        for a in self.agents:
            space = self.action_space(a)
            try:
                v = np.asarray(actions[a], dtype=float)
            except (TypeError, ValueError):
                raise ValueError(
                    f"{a}: action {actions[a]!r} is not numeric; allowed: {allowed}"
                ) from None
            if v.shape != (2,):
                raise ValueError(
                    f"{a}: action of shape {v.shape}, expected (2,); allowed: {allowed}"
                )
            if not np.all(np.isfinite(v)):
                raise ValueError(f"{a}: action {v.tolist()} is not finite; allowed: {allowed}")
            lo, hi = space.low.astype(float), space.high.astype(float)
            if self.clip_actions:
                v = np.clip(v, lo, hi)
            elif np.any(v < lo) or np.any(v > hi):
                raise ValueError(f"{a}: action {v.tolist()} is outside {allowed}")
            out[self._index[a]] = v if scale is None else v * scale
        return out

    def step(
        self, actions: Mapping[str, Any]
    ) -> tuple[
        dict[str, dict[str, np.ndarray]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """One loop step of dt; the world is unchanged when the actions are refused."""
        self._require()
        if not self.agents:
            return {}, {}, {}, {}, {}
        n = len(self.possible_agents)
        expert = (
            isinstance(actions, ExpertActions)
            and actions.token == self._token()
            and actions.unchanged()
        )
        if expert:
            return self._advance(np.ones(n, dtype=bool), np.zeros((n, 2)), None)
        arr = self._actions_array(actions)  # raises before anything changes
        if self.residual:
            return self._advance(np.ones(n, dtype=bool), np.zeros((n, 2)), arr)
        return self._advance(np.zeros(n, dtype=bool), arr, None)

    def _advance(
        self, expert: np.ndarray, arr: FloatArray, residual: FloatArray | None
    ) -> tuple[
        dict[str, dict[str, np.ndarray]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """One loop step with the paper policy driving `expert` (N,) and `arr` (N, 2) the
        others (plus `residual` (N, 2) on the paper's controls, or None)."""
        sim = self._require()
        host = sim.policy
        assert isinstance(host, HostedPolicy)
        host.expert, host.actions, host.residual = expert, arr, residual
        host.want_start = self.credit != 0.0
        e_before = sim.error
        sim.step()
        host.want_start = False
        team = (e_before - sim.error) / self._e0
        rewards = np.full(len(self.possible_agents), team)
        if self.credit:
            rewards += self.credit * self._own_decrease(host, sim)
        if self.guard_penalty:
            rewards -= self.guard_penalty * sim.guarded
        done = sim.covered_fraction >= self.target
        over = sim.step_index >= sim.n_steps
        obs = self._observations()
        agents = self.agents
        out = (
            obs,
            {a: float(rewards[self._index[a]]) for a in agents},
            dict.fromkeys(agents, bool(done)),
            dict.fromkeys(agents, bool(over and not done)),
            {a: {"guarded": bool(sim.guarded[self._index[a]])} for a in agents},
        )
        if done or over:
            self.agents = []
        return out

    def _token(self) -> tuple[int, int]:
        return (self._resets, self._require().step_index)

    def _own_decrease(self, host: HostedPolicy, sim: Simulation) -> FloatArray:
        """(N,) each agent's share of the step's decrease of E, normalised by E(0): its terms of
        the deposit as the loop makes it (dt/2 S_i at the start poses, then dt/2 S_i at the end
        poses, agents in index order within each half, on the Q before the step), so the shares
        add up to the team's decrease. The batched env (`env_batched`) computes the same in its
        kernel."""
        su = sim.setup
        q0, start = host.q_start, host.poses_start
        if q0 is None or start is None:
            return np.zeros(sim.n)
        fps = su.team.coverage_footprints(su.sensor) or (su.sensor,) * sim.n
        c = su.c_star_field
        flat_c = None if np.ndim(c) == 0 else np.asarray(c).ravel()
        q = q0.copy()
        out = np.zeros(sim.n)
        for poses in (start, sim.poses):
            for i in range(sim.n):
                smp = sample_footprint(su.grid, poses[i], fps[i], su.occlusion)
                ci = c if flat_c is None else flat_c[smp.flat]
                old = q[smp.flat]
                new = old + 0.5 * sim.dt * smp.s
                out[i] += float(np.sum(h(ci - old) - h(ci - new)))
                q[smp.flat] = new
        return out * su.grid.cell_area / self._e0

    # ------------------------------------------------------------------------ extras

    def state(self) -> np.ndarray:
        """Global state: poses (N * 3) then the deficit (C* - Q)+ on the grid (ny * nx)."""
        sim = self._require()
        c = np.asarray(sim.setup.c_star_field, dtype=float)
        deficit = np.where(
            sim.setup.grid.in_domain.ravel(), np.maximum(c.ravel() - sim.q_total, 0.0), 0.0
        )
        return np.concatenate([sim.poses.ravel(), deficit]).astype(np.float32)

    def render(self) -> np.ndarray | None:
        """(H, W, 3) uint8: the current Q with the agents and their sectors (rgb_array)."""
        if self.render_mode is None:
            return None
        sim = self._require()
        if self._dataset is None:
            self._dataset = frame_dataset(sim.setup)
        g = sim.setup.grid
        return frame(self._dataset, sim.q_total.reshape(g.ny, g.nx), sim.poses)

    def close(self) -> None:
        self.sim = None
        self.agents = []

    # ------------------------------------------------------------------------ expert

    def expert_step_controls(self) -> FloatArray:
        """(N, 2) [u, omega] the paper policy applies at the start of the step from the
        current state (after the common limits): a dry run of the step on a copy."""
        sim = self._require()
        host = sim.policy
        assert isinstance(host, HostedPolicy)
        memo: dict[int, Any] = {id(sim.setup): sim.setup}
        fresh = Recorder(sim.setup, sim.n, sim.engine.name == "numba", 0)
        fresh.start(sim.poses)
        memo[id(sim.recorder)] = fresh
        dry = copy.deepcopy(sim, memo)
        dry_host = dry.policy
        assert isinstance(dry_host, HostedPolicy)
        dry_host.expert = np.ones(sim.n, dtype=bool)
        dry_host.residual = None
        dry_host.want_start = False
        dry.step()
        return np.column_stack([dry.u, dry.omega])


def expert_actions(env: CoverageEnv | SingleAgentEnv) -> ExpertActions:
    """What the `paper` policy would do in the env's current state: agent -> (2,) float32
    [u, omega] (clipped to the action space), for imitation and residual learning. Passed to
    `env.step` unchanged, the step is the paper policy's own (supervisor and sub-steps
    included): this reproduces `anisocov run` bit for bit."""
    base = env.env if isinstance(env, SingleAgentEnv) else env
    raw = base.expert_step_controls()
    hi = base.action_scale
    clipped = np.clip(raw, -hi, hi)
    if base.normalize_actions:  # in the env's action space: [-1, 1]
        clipped = np.clip(clipped / hi, -1.0, 1.0)
    values = {a: clipped[i].astype(np.float32) for i, a in enumerate(base.agents)}
    return ExpertActions(values, base._token(), raw)


class SingleAgentEnv(gymnasium.Env):
    """Gymnasium view of a `CoverageEnv`: agent `learner` (an index) takes the actions; the
    others run `others`: "paper" (the paper's law (19) with the switching of Theorem 2,
    re-evaluated at each sub-step; its supervisor is off, since it would move the learner
    too) or a callable from one agent's observation dict to (u, omega). Reward: the team's
    (the learner's). Extra keyword arguments go to `CoverageEnv` (`normalize_actions=True`:
    the learner's actions in [-1, 1]^2, see there).

    Registered as `COVERAGE_ID` ("anisocov/Coverage-v0"): ``gymnasium.make(COVERAGE_ID,
    scenario="paper", overrides=[...])``; `spec` is its `EnvSpec` however it was built. The
    learner's `self` is bounded by the action box (it drives only its own checked actions;
    `bounds`)."""

    metadata = CoverageEnv.metadata

    def __init__(
        self,
        scenario: str | Path | Scenario = "paper",
        overrides: list[str] | None = None,
        *,
        learner: int = 0,
        others: str | AgentCallable = "paper",
        **options: Any,
    ) -> None:
        kwargs = {"scenario": scenario, "overrides": overrides, "learner": learner}
        self.spec = env_spec(COVERAGE_ID, {**kwargs, "others": others, **options})
        self.env = CoverageEnv(scenario, overrides, **options)
        n = len(self.env.possible_agents)
        if isinstance(learner, bool) or not isinstance(learner, int) or not 0 <= learner < n:
            raise ValueError(f"learner must be an agent index in 0..{n - 1}, got {learner!r}")
        if others != "paper" and not callable(others):
            raise ValueError(f"others must be 'paper' or a callable, got {others!r}")
        self.learner = learner
        self.agent = self.env.possible_agents[learner]
        self.others = others
        self.observation_space = self.env.bounds.agent_space(self_bounded=True)
        self.action_space = self.env.action_space(self.agent)
        self.render_mode = self.env.render_mode
        mask = np.zeros(n, dtype=bool)
        if others == "paper":
            mask[:] = True
            mask[learner] = False
        self._paper_mask = mask
        self._last: dict[str, dict[str, np.ndarray]] = {}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        obs, infos = self.env.reset(seed=seed, options=options)
        self._last = obs
        return obs[self.agent], infos[self.agent]

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        env = self.env
        actions: dict[str, Any] = {}
        for a in env.agents:
            if a == self.agent:
                actions[a] = action
            elif callable(self.others):
                actions[a] = self.others(self._last[a])
            else:
                actions[a] = np.zeros(2, dtype=np.float32)  # replaced by the paper's law
        if not env.agents:
            raise RuntimeError("the episode is over: call reset()")
        arr = env._actions_array(actions)
        obs, rew, term, trunc, info = env._advance(self._paper_mask.copy(), arr, None)
        self._last = obs
        a = self.agent
        return obs[a], rew[a], term[a], trunc[a], info[a]

    def render(self) -> np.ndarray | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


__all__ = [
    "OBS_KEYS",
    "CoverageEnv",
    "ExpertActions",
    "HostedPolicy",
    "SingleAgentEnv",
    "expert_actions",
]
