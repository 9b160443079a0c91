"""The physical world as a plain object: the loop of `sim.Simulation`, its controls asked of
the agents.

The world is a `Simulation` (the same unicycle integration through the guard, perception,
faults, coverage engine on the true field, recorder, `RunResult`) whose policy is a
`RemotePolicy`: at every (sub-)step its `react` sends each agent a SENSE message (its poses,
the neighbours its sensors detect, its last applied controls; `codec.Sense`) through an
`Exchange` and returns the agents' commands. Nothing of the math is copied: `Simulation.step`
runs as in one process. The policy instance the simulation built stays in the world as the
supervisor service: the Sec. V supervisor is centralised (it reads E, Q and every pose), so it
runs here and its decisions reach the agents as jumps of their poses.

An agent the exchange reports gone (killed, or silent past its timeout) is frozen in place as
the `frozen` fault freezes a robot (u = omega = 0, mode COVERAGE); the others go on.
"""

from __future__ import annotations

import time
from typing import Protocol

import numpy as np

from ..model.control import COVERAGE
from ..model.geometry import FloatArray
from ..policies.base import Activation, Observation, Percept, Policy
from . import codec


class Exchange(Protocol):
    """How the world talks to its agents (the Zenoh transport, or agents in this process).

    begin(step): the start of step k; returns (live (N,) bool: agents whose commands the world
    waits for, first (N,) bool: agents that (re)joined and start afresh). round(senses): send
    each live agent its SENSE message and return the commands that came back (an agent
    missing from the answer is frozen for this (sub-)step)."""

    def begin(self, step: int) -> tuple[np.ndarray, np.ndarray]: ...

    def round(self, senses: dict[int, codec.Sense]) -> dict[int, codec.Command]: ...


class RemotePolicy(Policy):
    """The world's side of the agents' policies: `supervise` is the supervisor service (the
    wrapped policy's own), `nominal` only notes the observation, `react` is one round of
    messages with the agents. close_poses(): (N, 3) the poses at the end of the last step (the
    simulation's, read when a step begins)."""

    name = "remote"

    def __init__(self, inner: Policy, exchange: Exchange, poses_now: ProvidesPoses) -> None:
        super().__init__(inner.ctx)
        self.inner = inner
        self.exchange = exchange
        self.poses_now = poses_now
        self.n = inner.ctx.n
        self._close: FloatArray = np.zeros((self.n, 3))
        self._live = np.ones(self.n, dtype=bool)
        self._first = np.ones(self.n, dtype=bool)
        self._sub = 0
        self._step = -1
        self.messages = 0  # SENSE messages sent
        self.step1_at: float | None = None  # perf_counter() when step 1 began

    def supervises(self, step: int) -> bool:
        """Called first in every step (`Simulation._supervise`): the step begins here."""
        self._begin(step)
        return self.inner.supervises(step)

    def _begin(self, step: int) -> None:
        if step == self._step:
            return
        self._step = step
        if step == 1:  # the steady state's clock starts after the first step (kernels loaded)
            self.step1_at = time.perf_counter()
        self._close = np.array(self.poses_now(), dtype=float)
        self._live, self._first = self.exchange.begin(step)
        self._sub = 0

    def supervise(self, obs: Observation) -> Activation | None:
        return self.inner.supervise(obs)

    def nominal(self, obs: Observation) -> FloatArray:
        """Nothing is computed here: the agents compute their law in `react`'s first round."""
        self._begin(obs.step)
        self._sub = 0
        return np.zeros((self.n, 2))

    def react(
        self, obs: Observation, nominal: FloatArray, percept: Percept
    ) -> tuple[FloatArray, FloatArray, np.ndarray]:
        """One round: every live agent its SENSE message, its (u, omega, mode) back."""
        live, first = self._live, self._first
        resend = bool(first.any()) and self._sub == 0
        senses: dict[int, codec.Sense] = {}
        applied = obs.applied if obs.applied is not None else np.zeros((self.n, 2))
        for i in np.flatnonzero(live).tolist():
            flags = codec.ACTIVE if obs.active[i] else 0
            if resend:
                flags |= codec.RESEND
            if first[i]:
                flags |= codec.FIRST
            senses[i] = codec.Sense(
                obs.step, self._sub, flags, self._close[i], obs.poses[i], percept.seen[i],
                applied[i], float(percept.speeds[i]), percept.neighbours.get(i), live,
            )  # fmt: skip
        self.messages += len(senses)
        answers = self.exchange.round(senses)
        self._sub += 1
        u = np.zeros(self.n)
        w = np.zeros(self.n)
        mode = np.full(self.n, COVERAGE, dtype=np.int8)
        for i, c in answers.items():
            u[i], w[i], mode[i] = c.u, c.omega, c.mode
        return u, w, mode


class ProvidesPoses(Protocol):
    def __call__(self) -> FloatArray: ...


class LocalExchange:
    """The agents as `AgentNode`s in this process, in lock-step: the distributed code without
    a network (tests; `docs/distributed.md`). alive: (N,) bool, False for an agent removed
    (`kill`); memory messages go to every other live agent."""

    def __init__(self, agents: list[AgentNodeLike]) -> None:
        self.agents = agents
        n = len(agents)
        self.alive = np.ones(n, dtype=bool)
        self._joined = np.ones(n, dtype=bool)
        self.bytes_sent = 0

    def kill(self, i: int) -> None:
        self.alive[i] = False

    def rejoin(self, i: int, agent: AgentNodeLike) -> None:
        self.agents[i] = agent
        self.alive[i] = True
        self._joined[i] = True

    def begin(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        first, self._joined = self._joined, np.zeros_like(self._joined)
        return self.alive.copy(), first

    def round(self, senses: dict[int, codec.Sense]) -> dict[int, codec.Command]:
        out: dict[int, codec.Command] = {}
        wire = {i: codec.decode_sense(codec.encode_sense(m)) for i, m in senses.items()}
        self.bytes_sent += sum(len(codec.encode_sense(m)) for m in senses.values())
        if all(m.sub == 0 for m in wire.values()):
            news = {}
            for i, m in wire.items():
                mem = self.agents[i].sense(m)
                if mem is not None:
                    data = codec.encode_news(mem)
                    self.bytes_sent += len(data) * max(0, len(wire) - 1)
                    news[i] = codec.decode_news(data)
            for i in wire:
                for j, mem in news.items():
                    if j != i:
                        self.agents[i].absorb(mem)
            for i in wire:
                out[i] = codec.decode_cmd(codec.encode_cmd(self.agents[i].command()))
        else:
            for i, m in wire.items():
                out[i] = codec.decode_cmd(codec.encode_cmd(self.agents[i].react(m)))
        return out


class AgentNodeLike(Protocol):
    def sense(self, msg: codec.Sense) -> codec.News | None: ...

    def absorb(self, news: codec.News) -> None: ...

    def command(self) -> codec.Command: ...

    def react(self, msg: codec.Sense) -> codec.Command: ...


def attach(sim: object, exchange: Exchange) -> RemotePolicy:
    """Make `sim` (a `Simulation`, not yet started) the world of a distributed run: its policy
    becomes a `RemotePolicy` around the one it built (kept as the supervisor service)."""
    from ..sim.simulation import Simulation

    assert isinstance(sim, Simulation)
    remote = RemotePolicy(sim.policy, exchange, lambda: sim.poses)
    sim.policy = remote
    return remote


__all__ = ["AgentNodeLike", "Exchange", "LocalExchange", "ProvidesPoses", "RemotePolicy", "attach"]
