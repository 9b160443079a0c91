"""The distributed run's parts without a network (issue 29): the binary messages, a peer's
footprint sample installed in another engine, the world and its agents as plain objects in
lock-step (the same numbers as the one-process loop, which is the reference), refusals."""

from __future__ import annotations

import numpy as np
import pytest

from anisocov.config.loading import load_scenario
from anisocov.distributed import codec
from anisocov.distributed.agent import AgentNode, DistributedRefused, build_engine
from anisocov.distributed.world import LocalExchange, attach
from anisocov.model.control import Neighbours
from anisocov.sim.simulation import Simulation
from anisocov.world.setup import build_setup


def _sense(k: int, with_neighbours: bool) -> codec.Sense:
    rng = np.random.default_rng(7)
    nb = None
    if with_neighbours:
        nb = Neighbours(
            rng.normal(size=(k, 2)), rng.normal(size=k), rng.normal(size=k),
            rng.normal(size=k), rng.normal(size=k), rng.random(k) < 0.5, rng.normal(size=k),
        )  # fmt: skip
    return codec.Sense(
        12345, 3, codec.ACTIVE | codec.RESEND, rng.normal(size=3), rng.normal(size=3),
        rng.normal(size=3), rng.normal(size=2), -0.0, nb, np.array([True, False, True]),
    )  # fmt: skip


@pytest.mark.parametrize("with_neighbours", [False, True])
def test_a_sense_message_comes_back_bit_for_bit(with_neighbours: bool) -> None:
    m = _sense(4, with_neighbours)
    data = codec.encode_sense(m)
    back = codec.decode_sense(data)
    assert (back.step, back.sub, back.flags) == (12345, 3, codec.ACTIVE | codec.RESEND)
    for name in ("close_pose", "pose", "seen", "applied", "live"):
        assert np.array_equal(getattr(back, name), getattr(m, name)), name
    assert np.signbit(back.speed) and back.speed == 0.0  # -0.0 kept as -0.0
    # the layout the module documents: 12-byte header, 12 doubles, counts, 7 arrays, the mask
    k = 4 if with_neighbours else 0
    arrays = (2 + 4 + 1 / 8 + 1) * 8 * k if with_neighbours else 0
    assert len(data) == 12 + 96 + 4 + int(arrays) + 2 + 3
    if with_neighbours:
        assert m.neighbours is not None and back.neighbours is not None
        for name in ("positions", "headings", "speeds", "radius", "safety", "omni", "detection"):
            assert np.array_equal(getattr(back.neighbours, name), getattr(m.neighbours, name))
    else:
        assert back.neighbours is None


def test_memory_and_command_messages_come_back_and_malformed_ones_are_refused() -> None:
    idx = np.array([3, 99, 100000], dtype=np.int32)
    s = np.array([0.25, 1e-300, 7.0])
    mem = codec.Memory(9, 2, 77, codec.Sample(idx, s), None, 41, 0.45, (1.5, -2.0))
    back = codec.decode_memory(codec.encode_memory(mem))
    assert back.close is not None and back.jump is None
    assert np.array_equal(back.close.idx, idx) and np.array_equal(back.close.s, s)
    assert (back.step, back.sender, back.incarnation, back.seq) == (9, 2, 77, 41)
    assert (back.t_send, back.position) == (0.45, (1.5, -2.0))
    data = codec.encode_memory(mem)
    assert len(data) == 12 + 2 + 4 + 4 + 3 * 8 + 4 + 3 * 4 + 3 * 8
    cmd = codec.Command(5, 1, 0.5, -1.25, 2, 4000000000)
    assert codec.decode_cmd(codec.encode_cmd(cmd)) == cmd
    with pytest.raises(codec.MessageError, match="truncated"):
        codec.decode_memory(data[:-1])
    with pytest.raises(codec.MessageError, match="after the message"):
        codec.decode_cmd(codec.encode_cmd(cmd) + b"x")
    with pytest.raises(codec.MessageError, match="not an anisocov message"):
        codec.decode_cmd(b"XX" + codec.encode_cmd(cmd)[2:])
    with pytest.raises(codec.MessageError, match="expected a sense"):
        codec.decode_sense(codec.encode_cmd(cmd))


def test_an_installed_sample_deposits_what_the_sampled_one_does() -> None:
    """Engine A samples agent 1; engine B gets only A's (cells, S) and deposits: the two Q are
    the same bits (an independent path: B never samples)."""
    scn = load_scenario("paper", [])
    su = build_setup(scn, 0)
    a, b = build_engine(su, 4), build_engine(su, 4)
    poses = su.initial_poses.copy()
    a.sample(poses)
    for j in range(4):
        idx, s = a.cells_of(j)
        assert idx.dtype == np.int32 and idx.size > 100 and np.all(s >= 0)
        b.install(j, idx, s)
    for w in (0.025, 0.025, 0.025):
        a.deposit(w)
        b.deposit(w)
    assert np.array_equal(a.q_total, b.q_total)
    assert a.q_total.max() > 0
    with pytest.raises(ValueError, match="outside the grid"):
        b.install(0, np.array([-1], dtype=np.int32), np.array([1.0]))


def _distributed(scn, seed=None):
    sim = Simulation(scn, seed)
    agents = [AgentNode(scn, sim.setup.seed, i) for i in range(sim.n)]
    ex = LocalExchange(agents)
    attach(sim, ex)
    return sim, ex


@pytest.mark.parametrize("name", ["paper", "crowded", "obstacles"])
@pytest.mark.parametrize("memory", ["own", "shared"])
def test_world_and_agents_in_lockstep_are_the_one_process_run(name, memory, same_run) -> None:
    """The distributed code (each agent its own engine and policy, fed only what it knows,
    messages through their binary encoding) gives the one-process run bit for bit."""
    scn = load_scenario(name, ["simulation.duration=4", f"coverage.memory='{memory}'"])
    ref = Simulation(scn).run()
    sim, ex = _distributed(scn)
    same_run(ref, sim.run())
    assert ex.bytes_sent > 0


def test_a_supervisor_jump_reaches_the_agents_and_the_numbers_stay_the_same(same_run) -> None:
    """A stall check every 1 s that always fires (stall_rate huge): the world's supervisor
    jumps agents, and their memories follow (shared Q)."""
    sets = ["simulation.duration=3", "supervisor.check_period=1.0", "supervisor.stall_rate=10"]
    scn = load_scenario("paper", sets)
    ref = Simulation(scn).run()
    assert len(ref.summary["supervisor_activations"]) >= 2  # the case exercises jumps
    sim, _ = _distributed(scn)
    same_run(ref, sim.run())


def test_a_removed_agent_is_frozen_in_place_and_the_others_go_on() -> None:
    scn = load_scenario("paper", ["simulation.duration=6", "coverage.memory='own'"])
    sim, ex = _distributed(scn)
    sim.advance(progress=lambda s: ex.kill(1) if s.step_index == 40 else None, every=1)
    poses = sim.partial_result().dataset["pos_x"].transpose("time", "agent").values
    assert not np.all(poses[:41, 1] == poses[0, 1])  # robot 1 moved before
    assert np.all(poses[41:, 1] == poses[41, 1])  # and is held from its freeze on
    assert not np.all(poses[41:, 0] == poses[41, 0])  # robot 0 still moves
    assert sim.partial_result().summary["min_pair_distance"] >= 3.0  # r: the others stay safe


@pytest.mark.parametrize(
    ("sets", "what"),
    [
        (["policy.name='lawnmower'"], "policy.name = 'lawnmower' cannot run as agent"),
        (["supervisor.transit='simulate'"], "supervisor.transit = 'simulate'"),
        (["simulation.kernel='numpy'"], "simulation.kernel = 'numpy'"),
        (["policy.name='ours'", "coverage.memory='shared'"], "policy.ours.share = 0.5 under"),
    ],
)
def test_what_the_agents_cannot_host_is_refused_in_one_line(sets, what) -> None:
    with pytest.raises(DistributedRefused, match=what) as err:
        AgentNode(load_scenario("paper", sets), 0, 0)
    assert "allowed" in str(err.value) and "\n" not in str(err.value)


def _lost(seed, sender, receiver, seq, t_send, distance):
    return None


def test_a_network_that_loses_every_memory_message_gives_own_memory() -> None:
    """The network hook (`AgentNode(deliver=...)`): under shared memory with every MEMORY
    message lost, each agent's Q holds its own deposits only, which is what own memory is:
    the run is the one-process own-memory run bit for bit."""
    sets = ["simulation.duration=4"]
    ref = Simulation(load_scenario("paper", [*sets, "coverage.memory='own'"])).run()
    scn = load_scenario("paper", [*sets, "coverage.memory='shared'"])
    sim = Simulation(scn)
    agents = [AgentNode(scn, sim.setup.seed, i, deliver=_lost) for i in range(sim.n)]
    attach(sim, LocalExchange(agents))
    got = sim.run()
    for v in ref.dataset.data_vars:
        x, y = ref.dataset[v].values, got.dataset[v].values
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), v
    differ = {k for k in ref.summary if ref.summary[k] != got.summary[k] and "wall" not in k}
    assert differ == {"coverage_memory"}  # the one thing that is not the same run
    shared = Simulation(scn).run()  # and shared memory itself differs: the case is not trivial
    assert not np.array_equal(shared.dataset["pos_x"].values, got.dataset["pos_x"].values)


def test_a_delayed_message_is_used_at_its_delivery_time_only() -> None:
    """deliver = t_send + 0.5 s: agent 0 at step k has exactly the messages sent at or before
    t_k - 0.5 s installed (the hook's rule), checked on the inbox it keeps."""
    scn = load_scenario("paper", ["simulation.duration=2"])
    sim = Simulation(scn)
    delay = lambda seed, j, i, seq, t, d: t + 0.5  # noqa: E731
    agents = [AgentNode(scn, sim.setup.seed, i, deliver=delay) for i in range(sim.n)]
    attach(sim, LocalExchange(agents))
    seen: list[tuple[int, float]] = []

    def check(s) -> None:
        t_k = (s.step_index - 1) * s.dt  # the step just made
        pending = [t for t, *_ in agents[0]._inbox]
        seen.append((len(pending), min(pending) if pending else np.inf))
        assert all(t > t_k for t in pending)  # nothing due is left waiting

    sim.advance(progress=check, every=1)
    counts = [c for c, _ in seen[15:]]
    assert min(counts) == 3 * 10  # 3 peers x the 10 steps of 0.5 s in flight (dt = 0.05)


NETWORK = ["network.delay=0.05", "network.loss=0.1", "network.range=12.0", "network.period=0.1"]
"""A [network] of the issue's kind: 50 ms mean delay, 10 % loss, range 2R (R = 6 m), a
Q-delta every 2 dt."""


def test_agents_under_a_network_are_the_in_process_network_memory(same_run) -> None:
    """With [network], each agent process keeps agent i's part of `NetworkMemory`: it sends
    its Q-delta (the DELTA message) every period, decides each peer's delta with
    `network.deliver` at both positions of the send time and adds it when due. The run is the
    in-process `NetworkMemory` run bit for bit (the reference: one engine holding every Q_i),
    and what the agents sent and received adds up to that engine's counters."""
    scn = load_scenario("paper", ["simulation.duration=4", *NETWORK])
    ref = Simulation(scn).run()
    sim, ex = _distributed(scn)
    got = sim.run()
    same_run(ref, got)
    assert ref.summary["coverage_memory"] == "network"
    counts = {k: sum(a._net.counters()[k] for a in ex.agents) for k in ref.summary["network"]
              if k != "bytes_per_agent_second"}  # fmt: skip
    assert counts == {k: ref.summary["network"][k] for k in counts}
    assert counts["messages"] == 4 * len(range(2, 80, 2))  # one per agent at steps 2, ..., 78
    assert counts["deliveries"] + counts["pending"] < counts["links"]  # some were dropped
    for memory in ("own", "shared"):  # the network is neither: the case is not trivial
        sets = ["simulation.duration=4", f"coverage.memory='{memory}'"]
        other = Simulation(load_scenario("paper", sets)).run()
        assert not np.array_equal(other.dataset["pos_x"].values, got.dataset["pos_x"].values)


def test_a_delta_message_comes_back_and_a_bad_one_is_refused() -> None:
    from anisocov.world import network

    idx = np.array([0, 7, 2**31 - 1], dtype=np.int32)
    val = np.array([0.125, 5e-324, 3.0])
    d = network.Delta(3, 17, 0.85, idx, val)
    m = codec.DeltaNews(17, 99, (4.5, -0.25), d)
    data = codec.encode_news(m)
    assert len(data) == 12 + 20 + 24 + 12 * 3  # our header, <Idd, the Q-delta of 3 cells
    back = codec.decode_news(data)
    assert isinstance(back, codec.DeltaNews)
    assert (back.step, back.sender, back.incarnation, back.position) == (17, 3, 99, (4.5, -0.25))
    assert (back.delta.seq, back.delta.t) == (17, 0.85)
    assert np.array_equal(back.delta.indices, idx) and np.array_equal(back.delta.values, val)
    with pytest.raises(codec.MessageError, match="bytes, got"):
        codec.decode_news(data[:-1])
    with pytest.raises(codec.MessageError, match="expected a delta"):
        codec.decode_delta(codec.encode_cmd(codec.Command(1, 0, 0.0, 0.0, 0, 0)))


@pytest.mark.parametrize(
    "memory",
    [["coverage.memory='own'"], NETWORK, ["coverage.memory='shared'", "policy.ours.share=1.0"]],
    ids=["own", "network", "shared-undivided"],
)
def test_ours_as_agents_is_the_one_process_run(memory, same_run) -> None:
    """`ours` in agent processes: each agent's replans read its own pose and its own level
    only (own memory, or a [network]; shared memory without the division), so the run is the
    one-process run bit for bit; and it is ours' run, not the paper law's."""
    scn = load_scenario("paper", ["simulation.duration=6", "policy.name='ours'", *memory])
    ref = Simulation(scn).run()
    sim, _ = _distributed(scn)
    got = sim.run()
    same_run(ref, got)
    paper = Simulation(load_scenario("paper", ["simulation.duration=6", *memory])).run()
    assert not np.array_equal(paper.dataset["pos_x"].values, got.dataset["pos_x"].values)
