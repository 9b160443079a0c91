"""The shipped learned policy (issue 30): its weights, one forward step against JAX's, its
decentralised input, loading without --trust-code, and a malformed weights file refused.

The fixture tests/data/learned_ours_step.npz holds five inputs and the logits JAX computed
for them from the shipped weights at training time (benchmarks/train_learned.py), an
independent implementation of the same forward pass."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from anisocov.config.loading import load_scenario
from anisocov.policies import PolicyError
from anisocov.policies.learned_net import (
    BUILTIN,
    block_windows,
    goal_rows,
    load_net,
    model_path,
    net_inputs,
    save_net,
)
from anisocov.policies.observation import ObsSpec
from anisocov.sim.simulation import Simulation
from anisocov.world.setup import build_setup

DATA = Path(__file__).resolve().parent / "data"


def test_the_shipped_weights_are_small_and_load() -> None:
    path = model_path("")
    assert path is not None and path.name == BUILTIN["dagger-ours"]
    assert path.stat().st_size < 400_000  # << 1 MB
    net = load_net(path)
    assert net.expert == "ours" and net.weights[0].shape[0] == net.n_inputs


def test_one_step_equals_the_forward_pass_jax_computed_at_training_time() -> None:
    net = load_net(model_path("dagger-ours"))  # type: ignore[arg-type]
    fix = np.load(DATA / "learned_ours_step.npz", allow_pickle=False)
    logits = net.logits(fix["x"])
    np.testing.assert_allclose(logits, fix["logits"], rtol=1e-5, atol=1e-4)
    # the action is the table row of the largest logit JAX gave
    np.testing.assert_array_equal(net.act(fix["x"]), net.actions[np.argmax(fix["logits"], 1)])


def test_block_windows_by_hand() -> None:
    """A grid of 1 m cells, Q = C* but one cell: a window cell of res 3 m (3 x 3 blocks) whose
    block holds that cell reads its deficit; the domain share at the grid's edge is 6/9."""
    scn = load_scenario("paper", ["domain.cell=1.0"])
    grid = build_setup(scn, 0).grid
    level = np.ones(grid.ny * grid.nx)
    level[7 * grid.nx + 7] = 0.25  # cell (row 7, col 7): deficit 0.75
    pose = np.array([[7.5, 7.5, 0.0]])  # at that cell's centre, facing +x
    w = block_windows(pose, level, 1.0, grid, ObsSpec(2, 3.0, 0))
    assert w.shape == (1, 2, 5, 5)
    assert w[0, 0, 2, 2] == pytest.approx(0.75)  # the centre block holds it
    assert w[0, 0, 2, 3] == 0.0  # 3 m ahead: cells 9..11, none uncovered
    edge = block_windows(np.array([[0.5, 7.5, 0.0]]), level, 1.0, grid, ObsSpec(1, 3.0, 0))
    assert edge[0, 1, 1, 1] == pytest.approx(6 / 9)  # the block over x = -1..2: 6 of 9 in D
    assert edge[0, 1, 1, 0] == 0.0  # 3 m behind: off the grid


def _inputs(poses: np.ndarray, level: np.ndarray, grid: object) -> np.ndarray:
    net = load_net(model_path(""))  # type: ignore[arg-type]
    return net_inputs(net, poses, level, 1.0, grid, np.full(len(poses), 6.0))  # type: ignore[arg-type]


def test_agent_0s_input_and_action_do_not_see_a_far_agent_or_the_far_map() -> None:
    """Decentralised: on a 40 m square, agent 0's input (so its action) is the same when agent 1,
    beyond R, moves, and when the map beyond its windows' reach changes; it does change when
    the map inside its fine window changes (the test can fail)."""
    scn = load_scenario("paper", ["domain.width=40", "domain.height=40", "domain.cell=0.25"])
    grid = build_setup(scn, 0).grid
    rng = np.random.default_rng(3)
    level = rng.uniform(0, 1.2, grid.ny * grid.nx)
    poses = np.array([[8.0, 8.0, 0.3], [30.0, 30.0, 1.0], [11.0, 9.0, 2.0]])
    base = _inputs(poses, level, grid)
    moved = poses.copy()
    moved[1] = [34.0, 25.0, -2.0]  # still > R = 6 m from agent 0
    np.testing.assert_array_equal(_inputs(moved, level, grid)[0], base[0])
    reach = 6 * 2.0 + 2.0 + 0.5  # coarse half x res, the block, a cell: < 15 m from agent 0
    xc, yc = np.meshgrid(
        (np.arange(grid.nx) + 0.5) * grid.cell, (np.arange(grid.ny) + 0.5) * grid.cell
    )
    far = (np.hypot(xc - 8.0, yc - 8.0) > reach * np.sqrt(2)).ravel()
    changed = level.copy()
    changed[far] = rng.uniform(0, 1.2, int(far.sum()))
    np.testing.assert_array_equal(_inputs(poses, changed, grid)[0], base[0])
    near = (np.hypot(xc - 9.0, yc - 8.0) < 1.0).ravel()
    changed = level.copy()
    changed[near] = 0.0
    assert not np.array_equal(_inputs(poses, changed, grid)[0], base[0])
    # agent 2 is within R of agent 0: moving it changes agent 0's neighbour rows
    moved = poses.copy()
    moved[2, :2] += 1.0
    assert not np.array_equal(_inputs(moved, level, grid)[0], base[0])


def test_goal_rows_by_hand() -> None:
    """The nearest uncovered cell of the agent's memory, as the crow flies, in its own frame:
    on a 1 m grid with one cell (row 7, col 17) below C*, an agent at (2.5, 7.5) facing +y sees
    it 15 m away at -90 deg: (cos, sin, d / (d + R), 1) = (0, -1, 15 / 21, 1); with nothing
    uncovered the row is 0. Each agent reads its own memory only."""
    scn = load_scenario("paper", ["domain.cell=1.0", "domain.width=20"])
    grid = build_setup(scn, 0).grid
    level = np.ones(grid.ny * grid.nx)
    level[7 * grid.nx + 17] = 0.5  # centre (17.5, 7.5)
    pose = np.array([[2.5, 7.5, np.pi / 2]])
    np.testing.assert_allclose(
        goal_rows(pose, level, 1.0, grid, 6.0), [[0.0, -1.0, 15 / 21, 1.0]], atol=1e-6
    )
    assert not goal_rows(pose, np.ones_like(level), 1.0, grid, 6.0).any()
    # below GOAL_FLOOR C* (1 %) a deficit does not count
    level[7 * grid.nx + 17] = 0.995
    assert not goal_rows(pose, level, 1.0, grid, 6.0).any()
    # own memory (N, cells): agent 0 uses Q_0 only, whatever Q_1 holds
    own = np.ones((2, grid.ny * grid.nx))
    own[1, 3 * grid.nx + 3] = 0.0
    poses = np.array([[2.5, 7.5, 0.0], [10.5, 7.5, 0.0]])
    g = goal_rows(poses, own, 1.0, grid, 6.0)
    assert not g[0].any()
    d = np.hypot(3.5 - 10.5, 3.5 - 7.5)
    np.testing.assert_allclose(g[1], [-7.0 / d, -4.0 / d, d / (d + 6.0), 1.0], atol=1e-6)


def test_the_goal_rows_are_the_only_input_that_sees_the_far_map() -> None:
    """The shipped network has the goal rows; with the map near agent 0 fully covered, an
    uncovered cell far beyond its windows changes only those four numbers of its input."""
    net = load_net(model_path(""))  # type: ignore[arg-type]
    assert net.goal
    scn = load_scenario("paper", ["domain.width=40", "domain.height=40", "domain.cell=0.25"])
    grid = build_setup(scn, 0).grid
    poses = np.array([[8.0, 8.0, 0.3], [30.0, 30.0, 1.0]])
    level = np.ones(grid.ny * grid.nx) * 1.5
    far = level.copy()
    far[(36 * 4) * grid.nx + 36 * 4] = 0.0  # the cell at (36.1, 36.1)
    a = _inputs(poses, level, grid)[0]
    b = _inputs(poses, far, grid)[0]
    np.testing.assert_array_equal(a[:-4], b[:-4])
    assert not a[-4:].any() and b[-1] == 1.0 and b[-2] > 0.8


def test_learned_loads_without_trust_code_and_covers() -> None:
    """`policy.name = learned` with no model runs the shipped network, no --trust-code."""
    scn = load_scenario("paper", ["policy.name=learned", "simulation.duration=3",
                                  "domain.cell=0.25"])  # fmt: skip
    sim = Simulation(scn, seed=0, trust_code=False)
    start = sim.poses.copy()
    for _ in range(20):
        sim.step()
    assert sim.policy.net is not None  # type: ignore[attr-defined]
    assert np.all(np.hypot(*(sim.poses[:, :2] - start[:, :2]).T) > 0.0) or sim.error < sim.e0


def test_under_a_network_memory_each_agent_reads_its_own_level() -> None:
    """A network that delivers nothing (loss 1) is `own` memory bit for bit (docs/network.md),
    so the learned team must move exactly as under `own`: it reads each agent's Q_i whatever
    the memory is called, never the global Q (which is what `shared` gives, and moves it
    differently; checked too, so the comparison can tell the two apart)."""
    base = ["policy.name=learned", "simulation.duration=30", "domain.cell=0.25"]

    def poses(extra: list[str]) -> np.ndarray:
        sim = Simulation(load_scenario("paper", [*base, *extra]), seed=0)
        for _ in range(300):
            sim.step()
        return sim.poses.copy()

    own = poses(["coverage.memory=own"])
    assert np.array_equal(poses(["coverage.memory=own", "network.loss=1.0"]), own)
    assert not np.array_equal(poses(["coverage.memory=shared"]), own)


@pytest.mark.parametrize(
    ("arrays", "says"),
    [
        ({"format": np.array("nope")}, "missing window, actions, w0, b0"),
        ("notzip", "is not a NumPy .npz archive"),
        ({"w0": np.zeros((3, 2)), "b0": np.zeros(2)}, "the layer below gives"),
        ({"actions": np.ones((17, 3))}, "actions has shape (17, 3), not (A, 2)"),
        ({"w1": np.full((64, 64), np.nan)}, "layer 1"),
    ],
)
def test_a_malformed_weights_file_is_refused_with_one_message(
    tmp_path: Path, arrays: object, says: str
) -> None:
    path = tmp_path / "bad.npz"
    if arrays == "notzip":
        path.write_bytes(b"not an archive")
    else:
        good = dict(np.load(model_path(""), allow_pickle=False))  # type: ignore[arg-type]
        if "format" in arrays:  # type: ignore[operator]
            good = dict(arrays)  # type: ignore[arg-type]
        else:
            good.update(arrays)  # type: ignore[arg-type]
        np.savez(path, **good)
    with pytest.raises(PolicyError) as err:
        load_net(path)
    msg = str(err.value)
    assert says in msg and str(path) in msg and "\n" not in msg


def test_a_saved_network_round_trips(tmp_path: Path) -> None:
    net = load_net(model_path(""))  # type: ignore[arg-type]
    path = tmp_path / "copy.npz"
    save_net(path, net.window, net.actions, list(net.weights), list(net.biases), "ours", 0.5,
             net.goal)  # fmt: skip
    again = load_net(path)
    assert again.hold == 0.5 and again.window == net.window and again.goal == net.goal
    x = np.random.default_rng(0).uniform(0, 1, (3, net.n_inputs)).astype(np.float32)
    np.testing.assert_array_equal(again.logits(x), net.logits(x))


def test_an_agent_the_guard_stopped_turns_a_quarter_turn_on_the_spot() -> None:
    """`unblocked` (as `OursPolicy.blocked`): an agent that moved less than a tenth of what
    its held speed asked turns on the spot at w_max on its held side for (pi/2) / w_max s; one
    that moved keeps the network's choice."""
    scn = load_scenario("paper", ["policy.name=learned", "domain.cell=0.25"])
    sim = Simulation(scn, seed=0)
    pol = sim.policy
    obs = sim._observation(sim._no_integrals)  # the state the policy sees at step 0
    pol.pending = np.array([[3.0, -1.0], [3.0, 1.0], [0.0, 1.0], [3.0, 0.0]])  # type: ignore[attr-defined]
    pol.last = np.asarray(obs.poses)[:, :2].copy()  # type: ignore[attr-defined]
    pol.last[3] -= [1.0, 0.0]  # agent 3 moved 1 m since  # type: ignore[attr-defined]
    net_choice = np.full((4, 2), 0.5)
    out = pol.unblocked(obs, net_choice.copy())  # type: ignore[attr-defined]
    np.testing.assert_array_equal(out[0], [0.0, -2.0])  # stopped, held a right turn
    np.testing.assert_array_equal(out[1], [0.0, 2.0])
    np.testing.assert_array_equal(out[2], [0.5, 0.5])  # asked for no speed: not blocked
    np.testing.assert_array_equal(out[3], [0.5, 0.5])  # moved
    assert pol.turning[0] == pytest.approx(np.pi / 4)  # type: ignore[attr-defined]
