"""The network memory (issue 29, docs/network.md): each agent's level is its own deposits plus
the deltas the network delivered. Checked against independent references: the `own` run (loss
1 or range 0: bit for bit), the shared Q (a perfect network: equal up to the rounding of a
reordered sum, bounded below), conservation of what was sent, the arrival rule, and seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from anisocov import kernels
from anisocov.config.loading import load_scenario
from anisocov.model.coverage import Grid
from anisocov.model.sensing import Footprint
from anisocov.sim.engine import NetworkMemory, make_engine
from anisocov.sim.simulation import Simulation
from anisocov.world.network import NetworkSpec, deliver

FP = Footprint(6.0, math.pi / 6)
N, DT, STEPS = 4, 0.05, 40
U = 2.0**-53  # unit roundoff of float64
KERNELS = [
    "numpy",
    pytest.param("numba", marks=pytest.mark.skipif(not kernels.available(), reason="numba")),
]


def walk(seed: int = 3) -> np.ndarray:
    """(STEPS + 1, N, 3) a seeded random walk of the team inside the 15 m square."""
    rng = np.random.default_rng(seed)
    start = np.column_stack([rng.uniform(2, 13, N), rng.uniform(2, 13, N), rng.uniform(-3, 3, N)])
    steps = rng.normal(0, [0.05, 0.05, 0.1], (STEPS, N, 3))
    return np.concatenate([start[None], start + np.cumsum(steps, axis=0)])


def drive(kernel: str, spec: NetworkSpec | None, own: bool = False, seed: int = 0):
    """Run an engine open-loop along `walk()` (the trapezoid deposits of `Simulation.step`):
    returns the engine and, per step, (levels each agent is given after the exchange (N,
    cells), Q then, the integrals (N, 3))."""
    grid = Grid.rectangle(15.0, 15.0, 0.25, np.zeros((0, 3)))
    net = None if spec is None else (spec, seed)
    eng = make_engine(kernel, grid, FP, N, 1.0, own, network=net)  # type: ignore[arg-type]
    poses = walk()
    eng.sample(poses[0])
    out = []
    for k in range(STEPS):
        if isinstance(eng.memory, NetworkMemory):
            eng.memory.exchange(k, k * DT, poses[k])
        levels = np.array([eng.memory.level_of(eng, i) for i in range(N)])
        a, after = eng.integrals_then_deposit(poses[k][:, 2], 0.5 * DT)
        eng.commit(after)
        out.append((levels.copy(), eng.q_total.copy(), a))
        eng.sample(poses[k + 1])
        eng.deposit(0.5 * DT)
    return eng, out


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("spec", [NetworkSpec(loss=1.0), NetworkSpec(range=0.0, delay=0.2)])
def test_a_network_that_delivers_nothing_is_own_memory_bit_for_bit(kernel, spec):
    _, own = drive(kernel, None, own=True)
    _, net = drive(kernel, spec)
    for (lo, qo, ao), (ln, qn, an) in zip(own, net, strict=True):
        assert lo.tobytes() == ln.tobytes()
        assert qo.tobytes() == qn.tobytes()
        assert ao.tobytes() == an.tobytes()


@pytest.mark.parametrize("kernel", KERNELS)
def test_a_perfect_network_gives_the_shared_level_up_to_rounding(kernel):
    """After the exchange of step k every level Q_i holds the same non-negative terms as Q (all
    2 N k half-step deposits), summed in another order; for K non-negative terms each sum is
    within (K - 1) u of the exact one (Higham, Accuracy and Stability, Sec. 4.2), so
    |Q_i - Q| <= 2 (K - 1) u Q, K = 2 N k, cell by cell."""
    _, shared = drive(kernel, None)
    _, net = drive(kernel, NetworkSpec())
    for k, ((shared_levels, _, _), (levels, _, _)) in enumerate(zip(shared, net, strict=True)):
        ref = shared_levels[0]  # Q at t_k, the level the shared engine gives every agent
        bound = 2 * max(2 * N * k - 1, 0) * U * ref
        assert np.all(np.abs(levels - ref[None]) <= bound[None]), k
    assert np.any(shared[-1][0][0] > 0)


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("delay", [0.0, 0.2])
def test_what_is_sent_arrives_whole(kernel, delay):
    """Conservation: with no loss and unlimited range, once every message has arrived each
    level is the sum of every agent's deposits, i.e. Q (up to the rounding bound above), and
    each agent's own part is its `own`-memory level (an independent run)."""
    eng, _ = drive(kernel, NetworkSpec(delay=delay))
    mem = eng.memory
    assert isinstance(mem, NetworkMemory)
    mem.exchange(STEPS, STEPS * DT, walk()[STEPS])  # the last deltas
    mem.exchange(STEPS + 1, math.inf, walk()[STEPS])  # everything due
    assert not mem.pending and not mem.delta.any()
    q = eng.q_total
    bound = 2 * (2 * N * STEPS) * U * q
    assert np.all(np.abs(mem.q - q[None]) <= bound[None])
    # a message per agent at each of the steps 1 .. STEPS + 1, each heard by the other three
    assert mem.messages == N * (STEPS + 1) and mem.deliveries == mem.links == mem.messages * 3


@pytest.mark.parametrize("kernel", KERNELS)
def test_a_lossy_network_delivers_between_own_and_shared(kernel):
    own_eng, _ = drive(kernel, None, own=True)
    eng, _ = drive(kernel, NetworkSpec(loss=0.3, delay=0.1, range=8.0))
    mem = eng.memory
    assert isinstance(mem, NetworkMemory)
    q, own = eng.q_total, own_eng.q_own
    assert own is not None
    tol = 2 * (2 * N * STEPS) * U * q
    assert np.all(mem.q <= q[None] + tol) and np.all(mem.q >= own - tol)
    assert 0 < mem.deliveries < mem.links  # some arrived, some did not
    assert np.any(mem.q > own + tol) and np.any(mem.q < q[None] - tol)


def test_a_message_is_added_at_the_first_step_at_or_after_its_arrival():
    spec = NetworkSpec(delay=0.2, period=50.0, period_steps=1000)
    mem = NetworkMemory(2, 10, spec, seed=11)
    poses = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0]])
    mem.delta[0, 5] = 0.25
    mem.exchange(1000, 1000 * DT, poses)  # agent 0 sends its one cell
    arrive = deliver(11, 0, 1, 1, 1000 * DT, 5.0, spec)
    assert arrive is not None and arrive > 1000 * DT
    for k in range(1000, 1100):
        mem.exchange(k, k * DT, poses)
        assert mem.q[1, 5] == (0.25 if k * DT >= arrive else 0.0), k
    assert mem.q[0, 5] == 0.0  # own deposits enter through `deposit`, not the network


SMALL = ["simulation.duration=4", "domain.cell=0.25", "simulation.snapshot_times=[0]"]


@pytest.mark.parametrize("kernel", KERNELS)
def test_a_run_under_total_loss_is_the_own_run(kernel):
    def run(extra):
        sim = Simulation(load_scenario("paper", [*SMALL, f"simulation.kernel={kernel}", *extra]))
        sim.run()
        return sim

    own, lost = run(["coverage.memory=own"]), run(["network.loss=1"])
    assert lost.memory.kind == "network" and own.memory.kind == "own"
    assert own.poses.tobytes() == lost.poses.tobytes()
    assert own.q_total.tobytes() == lost.q_total.tobytes()
    assert own.record().trace.covered_fraction == lost.record().trace.covered_fraction


def test_same_seed_same_run_another_seed_another():
    cond = [*SMALL, "network.delay=0.1", "network.loss=0.3", "simulation.kernel=numpy"]
    runs = []
    for seed in (0, 0, 1):
        sim = Simulation(load_scenario("paper", cond), seed=seed)
        sim.run()
        mem = sim.engine.memory
        assert isinstance(mem, NetworkMemory)
        runs.append((sim.poses.tobytes(), mem.q.tobytes(), mem.deliveries, mem.bytes_sent))
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]
