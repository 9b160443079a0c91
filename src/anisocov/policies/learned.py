"""A learned policy in the loop: a model trained in the learning env (docs/rl.md).

`[policy.learned] model` names the model: "" (the default) or the built-in name
"dagger-ours", the shipped network of issue 30 (a second expert, the paper's law, was not
shipped: `benchmarks/train_learned.py --expert paper` trains one into an .npz file), or the
path of an .npz weights file of the same kind (`learned_net`: data evaluated by a NumPy
forward pass, loaded without `--trust-code`, its observation given by the file, the window
options ignored); a `"module:function"` callable taking one agent's
observation dict (`env_obs.agent_observations`, the same numbers the env gives) and returning
(u, omega), or the path of a saved Stable-Baselines3 model (`.zip`, the `[sb3]` extra; its
deterministic action); `normalized_actions = true` when the model was trained with
`normalize_actions=True` (its actions in [-1, 1]^2 are clipped and scaled by (u_max, w_max)).
The observation is built in `supervise`, where the loop's state is the
one the env observes after a step (Q before the step's deposit, the poses before any move),
and the actions are clipped to the env's action space (`env_obs.action_bounds`), as
`CoverageEnv(clip_actions=True)` does; they are held over the step, and the loop applies the
common limits and the guard as to every policy. Deterministic: no randomness of its own.

The two other kinds of model are code: a "module:function" is imported and called, and a saved SB3
model unpickles code stored in the file (cloudpickle) when it is loaded. Either is loaded only
when the run was given `trust_code` (`--trust-code`; `policies.require_trust`), and loading an
SB3 file logs a warning that says so. Such a run cannot be checkpointed (the checkpoint would
have to name the model's code).
"""

from __future__ import annotations

import importlib
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..config.policy_options import LearnedOptions
from ..model.geometry import FloatArray
from . import TRUST_HINT, PolicyError, UntrustedCode, check_model, options_of
from .base import Activation, Observation, Policy, PolicyContext
from .learned_net import LearnedNet, load_net, model_path, net_inputs
from .observation import ObsSpec, action_bounds, agent_levels, agent_observations, split_agents

ObsCallable = Callable[[dict[str, np.ndarray]], Any]
log = logging.getLogger("anisocov")


def load_model(model: str, trust_code: bool = False) -> ObsCallable:
    """The callable a `model` option names ("module:function", or an SB3 .zip path); both run
    code, so UntrustedCode unless `trust_code`."""
    check_model(model)
    path = Path(model)
    if path.is_file():
        if not trust_code:
            raise UntrustedCode(
                f"policy.learned.model = '{model}' is a saved Stable-Baselines3 model, whose "
                f"loading runs code stored in the file: {TRUST_HINT}"
            )
        log.warning(
            "loading the Stable-Baselines3 model %s: this runs code stored in the file "
            "(--trust-code was given)",
            path,
        )
        return _sb3_callable(path)
    if ":" in model:
        mod, _, fn = model.partition(":")
        if not trust_code:
            raise UntrustedCode(
                f"policy.learned.model = '{model}' imports module '{mod}': {TRUST_HINT}"
            )
        try:
            obj = getattr(importlib.import_module(mod), fn)
        except (ImportError, AttributeError) as err:
            raise PolicyError(f"policy.learned.model '{model}' cannot be imported: {err}") from None
        if not callable(obj):
            raise PolicyError(f"policy.learned.model '{model}' is not callable")
        return obj
    raise PolicyError(f"policy.learned.model '{model}' names no model")  # check_model refused


def _sb3_callable(path: Path) -> ObsCallable:
    try:
        from stable_baselines3 import PPO
    except ImportError:
        raise PolicyError(
            "a saved model needs stable-baselines3: pip install 'anisocov[sb3]'"
        ) from None
    net = PPO.load(str(path), device="cpu")

    def act(obs: dict[str, np.ndarray]) -> Any:
        action, _ = net.predict(obs, deterministic=True)
        return action

    return act


class LearnedPolicy(Policy):
    """Each agent's (u, omega) from the model applied to its own observation."""

    name = "learned"
    Options = LearnedOptions

    def __init__(self, ctx: PolicyContext) -> None:
        super().__init__(ctx)
        opts: LearnedOptions = options_of(ctx, "learned")
        scn = ctx.setup.scenario
        weights = model_path(opts.model)
        self.net: LearnedNet | None = None if weights is None else load_net(weights)
        self.model = load_model(opts.model, ctx.trust_code) if self.net is None else _no_model
        self.spec = ObsSpec.for_scenario(
            scn, opts.window_half, opts.window_res, opts.max_neighbours
        )
        self.hi = np.array(action_bounds(scn), dtype=np.float32).astype(float)  # the env's box
        # normalized_actions: the box is [-1, 1]^2 and a means (a_u u_max, a_w w_max) in float64,
        # as CoverageEnv(normalize_actions=True, clip_actions=True) maps it
        self.scale = np.array(action_bounds(scn), dtype=float) if opts.normalized_actions else None
        self.pending = np.zeros((ctx.n, 2))
        self.every = 1 if self.net is None else max(1, round(self.net.hold / ctx.dt))
        self.last: FloatArray | None = None  # the poses at the last choice (`unblocked`)
        self.turning = np.full(ctx.n, -np.inf)  # a quarter turn on the spot lasts until then

    def observe(self, obs: Observation) -> dict[str, np.ndarray]:
        """Every agent's observation now, batched (`env_obs.agent_observations`)."""
        su = self.ctx.setup
        level = agent_levels(obs.memory, self.ctx.n)
        applied = obs.applied if obs.applied is not None else np.zeros((self.ctx.n, 2))
        return agent_observations(
            np.asarray(obs.poses), level, su.c_star_field, su.grid, applied, su.team.radius,
            self.spec,
        )  # fmt: skip

    def supervise(self, obs: Observation) -> Activation | None:
        """Not a supervisor: the observation is taken here, before the step's deposit."""
        if self.net is not None:
            if obs.step % self.every == 0:  # else the choice is held (LearnedNet.hold)
                self.pending = self.unblocked(obs, self.net_actions(obs))
            return None
        batch = self.observe(obs)
        out = np.zeros((self.ctx.n, 2))
        for i in range(self.ctx.n):
            a = np.asarray(self.model(split_agents(batch, i)), dtype=float).reshape(-1)
            if a.shape != (2,) or not np.all(np.isfinite(a)):
                raise PolicyError(f"the learned model gave agent {i} {a.tolist()}, not (u, omega)")
            if self.scale is None:
                out[i] = np.clip(a, -self.hi, self.hi)  # as CoverageEnv(clip_actions=True)
            else:
                out[i] = np.clip(a, -1.0, 1.0) * self.scale
        self.pending = out
        return None

    def unblocked(self, obs: Observation, act: FloatArray) -> FloatArray:
        """`ours`' rule for an agent the guard stopped (`OursPolicy.blocked`): one that moved
        less than a tenth of what its held speed asked since its last choice turns on the spot
        for a quarter turn (the side of its held turn) instead of the network's choice; a fact
        about its own pose only."""
        poses = np.asarray(obs.poses)
        w_max = float(action_bounds(self.ctx.setup.scenario)[1])
        for i in range(self.ctx.n):
            if obs.t < self.turning[i]:
                act[i] = self.pending[i]
                continue
            asked = abs(float(self.pending[i, 0])) * self.every * self.ctx.dt
            if self.last is not None and asked > 0:
                moved = float(np.hypot(*(poses[i, :2] - self.last[i])))
                if moved < 0.1 * asked:
                    act[i] = (0.0, w_max if self.pending[i, 1] >= 0 else -w_max)
                    self.turning[i] = obs.t + 0.5 * np.pi / w_max
        self.last = poses[:, :2].copy()
        return act

    def net_actions(self, obs: Observation) -> FloatArray:
        """(N, 2) [u, omega] of the NumPy network (`learned_net`): each agent's row of the
        action table times (u_max, w_max), zero for an inactive agent."""
        assert self.net is not None
        su, n = self.ctx.setup, self.ctx.n
        level = agent_levels(obs.memory, n)
        limits = action_bounds(su.scenario)
        x = net_inputs(
            self.net, np.asarray(obs.poses), level, su.c_star_field, su.grid, su.team.radius
        )
        out = self.net.act(x) * np.asarray(limits, dtype=float)
        out[~np.asarray(obs.active, dtype=bool)] = 0.0
        return np.asarray(out, dtype=float)

    def nominal(self, obs: Observation) -> FloatArray:
        return self.pending.copy()


def _no_model(obs: dict[str, np.ndarray]) -> Any:
    raise PolicyError("the NumPy network takes no observation dict")  # never called


__all__ = ["LearnedOptions", "LearnedPolicy", "load_model"]
