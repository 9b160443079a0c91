"""One agent as a plain object: its policy, its own coverage memory, its messages.

An `AgentNode` is agent i of a run (the scenario and seed, sent by the world). It holds

- a policy instance for the whole team (`policies.make_policy`, seeded as the one-process run
  seeds it) that is fed only the rows agent i knows, and from which only row i is read back.
  The paper's law (19) and switching (Theorem 2) are local (`policies.base`, "Locality"), so
  row i is the same bits as in one process. Unknown rows are NaN (other agents' poses) or zero
  (their footprint integrals), so a policy that read them would show it;
- its coverage memory: an engine of its own (`sim.engine.make_engine`, the same kind and
  sizes as the world's) in which it samples its own footprint at the poses the world reports
  and deposits the trapezoid (4) of each step as the world's engine does. Under
  `coverage.memory = "own"` that is Q_i, its own deposits only. Under "shared" it also
  installs every peer's footprint sample from their MEMORY messages (`Engine.install`), and
  the engine's deposits, in agent order, make the team's Q bit for bit (a sample is the
  delta of Q per half step, dQ = dt/2 S_j on its cells, until the next one). Under a
  `[network]` (`world.network`) it is the in-process `NetworkMemory` of agent i: its own
  deposits plus the Q-deltas its peers sent every period that `network.deliver` let through
  (DELTA messages: the cells a sender's deposits changed since its last message), each added
  at the first step at or after its simulated arrival time, in the order (arrival, seq,
  sender); the range check uses both agents' positions at the send time.

A step (`sense`, then `absorb` every peer's news, then `command`) mirrors `Simulation.step`:
closing half of step k-1 at the pose after its move, the supervisor's jump, the integrals
(18) and the opening half of step k, `nominal` and `react`. A sub-step (`react`) recomputes
only the reaction to the new percept. docs/distributed.md says what each agent knows.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..config.policy_options import OursOptions
from ..config.scenario import Scenario
from ..model.geometry import FloatArray
from ..policies import make_policy, resolve
from ..policies.base import Observation, Percept, Policy, PolicyContext
from ..sim.engine import CoverageView, Engine, NetworkMemory, make_engine
from ..study.run_checks import RunRefused
from ..world.network import decode_delta, link
from ..world.setup import Setup, build_setup
from . import codec

DISTRIBUTED_POLICIES = ("paper", "printed", "ours")
"""The policies an agent process can run: local in what they read (`policies.base`); the
Sec. V supervisor is the world's (its decisions reach an agent as its jump). `ours` is local
under own memory and a `[network]`; under shared memory its division reads every agent's pose
and heading (`policies.ours`), which an agent is not told, so there it needs share = 1."""


Deliver = Callable[[int, int, int, int, float, float], "float | None"]
"""deliver(seed, sender, receiver, seq, t_send, distance): the simulated time at which MEMORY
message number `seq` of `sender`, sent at t_send [s] from `distance` [m] away, reaches
`receiver`, or None when it is lost. A pure function of its arguments (a network model seeds
itself from them), so every agent decides it alone and arrival order does not matter; agent i
at step k uses exactly the messages delivered at or before t_k (`AgentNode.command`)."""


def perfect_link(
    seed: int, sender: int, receiver: int, seq: int, t_send: float, distance: float
) -> float | None:
    """The default `Deliver`: every message arrives when it is sent (lock-step's numbers)."""
    return t_send


POSITIONS_KEPT = 400
"""Steps of its own positions an agent keeps for the range check of late DELTA messages."""


class DistributedRefused(RunRefused):
    """A scenario the distributed run cannot host; the message says why and what is allowed
    (one line, exit status 2 on the command line)."""


def check_distributable(scenario: Scenario) -> None:
    """DistributedRefused unless the scenario's policy is local (`DISTRIBUTED_POLICIES`), its
    supervisor jumps (a simulated transit is state the agent's policy would need from the
    world's) and its coverage engine is the compiled one (`Engine.install`)."""
    name = scenario.policy.name
    if name not in DISTRIBUTED_POLICIES:
        raise DistributedRefused(
            f"policy.name = '{name}' cannot run as agent processes (allowed: "
            f"{', '.join(DISTRIBUTED_POLICIES)}: their controls of agent i read agent i's "
            "row only)"
        )
    if name == "ours" and scenario.coverage.memory == "shared" and not scenario.network.active:
        share = OursOptions.model_validate(scenario.policy.options_for("ours")).share
        if share < 1.0:
            raise DistributedRefused(
                f"policy.ours.share = {share:g} under coverage.memory = 'shared' cannot run as "
                "agent processes: its division reads every agent's pose and heading, which an "
                "agent is not told (allowed: policy.ours.share = 1, coverage.memory = 'own', "
                "or a [network])"
            )
    if scenario.supervisor.enabled and scenario.supervisor.transit != "jump":
        raise DistributedRefused(
            f"supervisor.transit = '{scenario.supervisor.transit}' cannot run as agent "
            "processes (allowed: 'jump', or supervisor.enabled = false)"
        )
    if scenario.simulation.kernel == "numpy":
        raise DistributedRefused(
            "simulation.kernel = 'numpy' cannot run as agent processes (allowed: 'auto' or "
            "'numba', whose engine installs a peer's footprint sample)"
        )


def build_engine(su: Setup, n: int) -> Engine:
    """The engine `Simulation` builds for this setup (the same arguments)."""
    lp = su.loop
    return make_engine(
        lp.kernel, su.grid, su.sensor, n, lp.c_star, own=lp.memory == "own",
        footprints=su.team.coverage_footprints(su.sensor), c_star_map=su.c_star_map,
        occlusion=su.occlusion,
        network=None if lp.network is None else (lp.network, su.seed),
    )  # fmt: skip


class AgentNode:
    """Agent `agent` of the run of `scenario` with `seed` (see the module docstring).

    incarnation: a number of this process's life (a restarted agent has another), sent with
    its commands so that the world can tell a rejoined agent from a late message."""

    def __init__(
        self,
        scenario: Scenario,
        seed: int,
        agent: int,
        incarnation: int = 0,
        trust_code: bool = False,
        deliver: Deliver | None = None,
    ) -> None:
        """deliver: the network model applied to the messages it receives (`Deliver`; None:
        the scenario's `[network]` (`world.network.link`), or `perfect_link` without one)."""
        check_distributable(scenario)
        cls = resolve(scenario, trust_code)
        self.setup = su = build_setup(scenario, seed, sensor=cls.sensor)
        self.n = n = su.initial_poses.shape[0]
        if not 0 <= agent < n:
            raise DistributedRefused(f"agent id {agent} is not one of the team's 0..{n - 1}")
        self.i = agent
        self.incarnation = incarnation
        self.dt = su.loop.dt
        self.shared = su.loop.memory == "shared"
        self.network = su.loop.network  # a [network]: Q-deltas (`NetworkMemory`), or None
        self.engine = build_engine(su, n)
        mem = self.engine.memory
        self._net: NetworkMemory | None = mem if isinstance(mem, NetworkMemory) else None
        self._where: dict[int, tuple[float, float]] = {}  # step -> own position then [m]
        if self.shared and not hasattr(self.engine, "install"):
            raise DistributedRefused("shared memory needs the compiled engine (numba)")
        self.memory = CoverageView(self.engine, su.grid)
        self.policy: Policy = make_policy(
            cls, PolicyContext(su, self.dt, n, np.random.default_rng([su.seed, 1]), trust_code)
        )
        self.poses = np.full((n, 3), np.nan)  # agent i knows its own pose only
        self.sampled: FloatArray | None = None  # the pose its footprint sample is at
        self._scratch: Engine | None = None  # samples a jump's footprint before the close
        self._sense: codec.Sense | None = None
        if deliver is None:
            deliver = perfect_link if self.network is None else link(self.network)
        self.deliver = deliver
        self._seq = 0  # MEMORY messages sent
        self._inbox: list[tuple[float, int, int, codec.Memory]] = []  # (t_deliver, step, j, m)
        self._obs: Observation | None = None
        self._nominal: FloatArray | None = None

    def warm(self) -> None:
        """Load (or compile) the engine's kernels on a scratch engine, before the agent says
        HELLO, so that its first command is as quick as the others (the world waits for a
        command `agent_timeout` seconds)."""
        scratch = build_engine(self.setup, self.n)
        poses = np.full((self.n, 3), np.nan)
        poses[self.i] = self.setup.initial_poses[self.i]
        scratch.sample(poses, [self.i])
        scratch.deposit(0.5 * self.dt)
        scratch.integrals_then_deposit(poses[:, 2], 0.5 * self.dt)
        if self.shared:
            idx, s = scratch.cells_of(self.i)
            scratch.install(self.i, idx, s)

    # ----------------------------------------------------------------------- one step

    @property
    def listens(self) -> bool:
        """Does this agent use its peers' messages (shared memory, or a `[network]`)?"""
        return self.shared or self._net is not None

    def expects(self, step: int) -> bool:
        """Does every live peer send a message at step `step` (lock-step waits for them)?
        Shared memory: every step; a `[network]`: when a period ends (`NetworkMemory.sends`)."""
        return self.shared or (self._net is not None and self._net.sends(step))

    def sense(self, msg: codec.Sense) -> codec.News | None:
        """Take the world's sense message for a new step: sample the own footprint where the
        move of the last step left it. Returns the message to publish (shared memory: a
        MEMORY message, the own sample when it changed, the first step, or when the world
        asks, a jump's sample too; a `[network]`: the DELTA of `_send_delta` when a period
        ends), or None (own memory: nothing to tell)."""
        i = self.i
        self._sense = msg
        first = bool(msg.flags & codec.FIRST) or self.sampled is None
        close = None
        if first or np.any(msg.close_pose != self.sampled):
            self.poses[i] = msg.close_pose
            self.engine.sample(self.poses, [i])
            self.sampled = msg.close_pose.copy()
            close = True
        if self._net is not None:
            return self._send_delta(msg, first)
        jump = None
        if np.any(msg.pose != msg.close_pose):  # the supervisor moved it: its new sample
            if self.shared:
                jump = self._sample_elsewhere(msg.pose)
        if not self.shared:
            return None
        if close or msg.flags & codec.RESEND:
            idx, s = self.engine.cells_of(i)
            close_smp: codec.Sample | None = codec.Sample(idx, s)
        else:
            close_smp = None
        self._seq += 1
        x, y = (float(v) for v in msg.pose[:2])
        return codec.Memory(
            msg.step, i, self.incarnation, close_smp, jump, self._seq - 1, msg.step * self.dt,
            (x, y),
        )  # fmt: skip

    def _send_delta(self, msg: codec.Sense, first: bool) -> codec.DeltaNews | None:
        """Under a `[network]`: the closing half of step k-1's deposit (4) now, so that the
        delta holds it as `NetworkMemory.exchange` finds it at step k; then, when a period
        ends, the message `NetworkMemory.take` makes (seq = k // period_steps, t = k dt) with
        the own position at step k (after the move, before any jump: the range check's)."""
        net = self._net
        assert net is not None
        x, y = (float(v) for v in msg.close_pose[:2])
        self._where[msg.step] = (x, y)
        for old in [s for s in self._where if s < msg.step - POSITIONS_KEPT]:
            del self._where[old]
        if not first:
            self.engine.deposit(0.5 * self.dt)
        if not net.sends(msg.step):
            return None
        seq = msg.step // net.spec.period_steps
        data = net.take(self.i, seq, msg.step * self.dt)
        return codec.DeltaNews(msg.step, self.incarnation, (x, y), decode_delta(data))

    def _position_at(self, step: int) -> tuple[float, float]:
        """The own position at step `step` (after the move of step k-1): the one noted then,
        else the nearest noted before it (an asynchronous agent skips steps), else the
        earliest noted."""
        if step in self._where:
            return self._where[step]
        before = [s for s in self._where if s <= step]
        return self._where[max(before) if before else min(self._where)]

    def _sample_elsewhere(self, pose: FloatArray) -> codec.Sample:
        """The own footprint sample at `pose` from a scratch engine (the same serial kernel:
        the same bits), leaving the memory's sample for the closing deposit."""
        if self._scratch is None:
            self._scratch = build_engine(self.setup, self.n)
        poses = np.full((self.n, 3), np.nan)
        poses[self.i] = pose
        self._scratch.sample(poses, [self.i])
        idx, s = self._scratch.cells_of(self.i)
        return codec.Sample(idx, s)

    def absorb(self, news: codec.News) -> None:
        """A peer's message: kept until the simulated time `deliver` gives it (dropped when it
        says lost). A MEMORY message (shared memory) at the distance from the sender's
        position to agent i's now; a DELTA (a `[network]`) at the distance between the two
        positions at the send time, pending in the `NetworkMemory` (`NetworkMemory.decide`'s
        rule with this agent's `deliver`)."""
        if news.sender == self.i or self._sense is None:
            return
        if isinstance(news, codec.DeltaNews):
            net = self._net
            if net is None:
                return
            d = news.delta
            xi, yi = self._position_at(news.step)
            dist = float(np.hypot(xi - news.position[0], yi - news.position[1]))
            net.links += 1
            t = self.deliver(int(self.setup.seed), d.sender, self.i, d.seq, d.t, dist)
            if t is not None:
                net.pending.append((t, d.seq, d.sender, self.i, d.indices, d.values))
            return
        here = self._sense.pose
        dist = math.hypot(news.position[0] - float(here[0]), news.position[1] - float(here[1]))
        seed = int(self.setup.seed)
        t = self.deliver(seed, news.sender, self.i, news.seq, news.t_send, dist)
        if t is not None:
            self._inbox.append((float(t), news.step, news.sender, news))

    def _due(self, t_k: float) -> list[tuple[int, codec.Memory]]:
        """The received messages delivered by t_k, in (step, sender) order (the engine's
        order of deposits), taken out of the inbox."""
        due = [(step, j, m) for t, step, j, m in self._inbox if t <= t_k]
        self._inbox = [e for e in self._inbox if not e[0] <= t_k]
        return [(step, m) for step, _, m in sorted(due, key=lambda e: (e[0], e[1]))]

    def command(self) -> codec.Command:
        """Agent i's command for the step `sense` began: the closing half of the last step's
        deposit (4), the supervisor's jump, the integrals (18) and the opening half, then
        `nominal` and `react` of the policy on the rows agent i knows."""
        msg = self._sense
        assert msg is not None, "sense() first"
        i, eng, half = self.i, self.engine, 0.5 * self.dt
        first = bool(msg.flags & codec.FIRST) or self._obs is None
        if self._net is not None:  # the closing half went in `sense`, before the delta
            self._net.apply_due(msg.step * self.dt)
            due = []
        else:
            due = self._due(msg.step * self.dt)
            for step, m in due:  # a late message's samples at once; this step's jump after
                for smp in (m.close, m.jump if step < msg.step else None):
                    if smp is not None:
                        eng.install(m.sender, smp.idx, smp.s)
            if not first:
                eng.deposit(half)  # the closing half of step k-1
        if np.any(msg.pose != msg.close_pose):
            self.poses[i] = msg.pose
            eng.sample(self.poses, [i])
            self.sampled = msg.pose.copy()
        for step, m in due:
            if m.jump is not None and step == msg.step:
                eng.install(m.sender, m.jump.idx, m.jump.s)
        self.poses[i] = msg.pose
        a, after = eng.integrals_then_deposit(self.poses[:, 2], half)
        eng.commit(after)
        integrals = np.zeros_like(a)
        integrals[i] = a[i]  # the rows of the others are not agent i's to know
        active = np.zeros(self.n, dtype=bool)
        active[i] = bool(msg.flags & codec.ACTIVE)
        applied = np.zeros((self.n, 2))
        applied[i] = msg.applied
        poses = self.poses.copy()
        poses.flags.writeable = False
        self._obs = Observation(
            msg.step * self.dt, msg.step, poses, integrals, active, self.memory, applied
        )
        self._nominal = self.policy.nominal(self._obs)
        return self._react(msg)

    def react(self, msg: codec.Sense) -> codec.Command:
        """A sub-step's command: the policy's reaction to the new percept, the nominal controls
        held (as `Simulation.step`)."""
        return self._react(msg)

    def _react(self, msg: codec.Sense) -> codec.Command:
        assert self._obs is not None and self._nominal is not None
        i, n = self.i, self.n
        seen = np.full((n, 3), np.nan)
        seen[i] = msg.seen
        speeds = np.zeros(n)
        speeds[i] = msg.speed
        neighbours = {i: msg.neighbours} if msg.neighbours is not None else {}
        u, w, mode = self.policy.react(self._obs, self._nominal, Percept(seen, neighbours, speeds))
        return codec.Command(
            msg.step, msg.sub, float(u[i]), float(w[i]), int(mode[i]), self.incarnation
        )


__all__ = [
    "DISTRIBUTED_POLICIES",
    "AgentNode",
    "Deliver",
    "DistributedRefused",
    "build_engine",
    "check_distributable",
    "perfect_link",
]
