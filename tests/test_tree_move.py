"""The compiled move of mid-size teams (issue 16, case (b)) gives the numbers of the general code.

`kernels.integrator.tree_move` replaces, for a team beyond `neighbours.DENSE_MAX` agents in a
rectangle, the step-by-step `Integrator.move_reference`: `safety.guard_tree` (pairs from
`neighbours.close_pairs`), the books of `Recorder.drove` and the safety state of
`Recorder.account`; `kernels.integrator.tree_reach` replaces the guard of `Integrator.reach`.
Each is checked against those references bit for bit, on random teams (grid and tree pairs,
non-finite poses) and in whole runs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from anisocov import load_scenario
from anisocov.kernels.integrator import tree_move, tree_reach
from anisocov.model.geometry import max_abs
from anisocov.model.neighbours import DENSE_MAX, nearest_distance
from anisocov.model.safety import GuardDomain, guard_tree
from anisocov.sim.simulation import Simulation


def _team(rng, n, side):
    poses = np.column_stack(
        [rng.uniform(0, side, n), rng.uniform(0, side, n), rng.uniform(-3, 3, n)]
    )
    if rng.random() < 0.15:  # a few far away: the grid gives up, the tree answers
        poses[: max(1, n // 10), :2] *= 1e7
    if rng.random() < 0.1:
        poses[int(rng.integers(0, n)), int(rng.integers(0, 2))] = np.nan
    return poses


def test_tree_move_is_the_tree_guard_and_its_books():
    rng = np.random.default_rng(16)
    done_count = 0
    for trial in range(400):
        n = int(rng.integers(DENSE_MAX + 1, 160))
        side = float(rng.choice([10.0, 40.0, 100.0]))
        poses = _team(rng, n, side)
        u = rng.normal(0.0, 2.0, n) * (rng.random(n) < 0.8)
        if trial % 17 == 0:
            u[:] = 0.0
        w = rng.normal(0.0, 1.0, n)
        obstacles = rng.uniform(0.5, side - 0.5, (int(rng.integers(0, 3)), 3)) * [1, 1, 0.05]
        h = 0.05 * (1 + trial % 3)
        domain = GuardDomain.of(side, side, obstacles, 0.3)
        args = (poses, u, w, h, 1.0, domain.packed)
        guarded = rng.random(n) < 0.2
        path = rng.uniform(0, 5, n)
        g0, p0 = guarded.copy(), path.copy()
        reached, reach = tree_reach(*args)  # Integrator.reach: the same guard, its max |u_safe|
        done, new, applied, any_pair, any_cut, smax, tmax, dmin, dmin_ok, out = tree_move(
            *args, guarded, path
        )
        assert reached == done
        if not done:  # nothing changed: the caller runs the reference
            assert np.array_equal(guarded, g0)
            assert np.array_equal(path, p0)
            continue
        done_count += 1
        safe, by_pair, new_ref = guard_tree(poses, u, w, h, 1.0, domain)
        assert reach == max_abs(safe) or (math.isnan(reach) and math.isnan(max_abs(safe)))
        assert np.array_equal(new, new_ref, equal_nan=True)
        assert np.array_equal(applied, np.column_stack([safe, w]), equal_nan=True)
        assert any_pair == bool(np.any(by_pair))
        assert any_cut == bool(np.any(safe != u))
        assert np.array_equal(guarded, g0 | (safe != u))
        assert np.array_equal(path, p0 + np.abs(safe) * h, equal_nan=True)
        for got, ref in ((smax, safe), (tmax, w)):  # Recorder.drove: max_abs (NumPy beyond 16)
            want = float(np.max(np.abs(ref), initial=0.0))
            assert got == want or (math.isnan(got) and math.isnan(want))
        pos = new_ref[:, :2]
        assert out == bool(
            np.any((pos[:, 0] < 0) | (pos[:, 0] > side) | (pos[:, 1] < 0) | (pos[:, 1] > side))
        )
        if dmin_ok:  # else the caller asks `Recorder.account`, i.e. nearest_distance itself
            assert dmin == nearest_distance(pos)
        _check_floor(args, g0, p0, floor=float(rng.uniform(0.5, 4.0)))
    assert done_count > 200


def _check_floor(args, g0, p0, floor):
    """tree_move with a finite floor (issue 27): the same move and books as without one, and a
    dmin that is the smallest distance (brute force over all pairs) wherever that is below
    floor, else some value >= floor."""
    ref = tree_move(*args, g0.copy(), p0.copy())
    got = tree_move(*args, g0.copy(), p0.copy(), floor)
    if not (ref[0] and got[0]):
        return
    for k in (1, 2):
        assert np.array_equal(got[k], ref[k], equal_nan=True)
    assert got[3:7] == ref[3:7] or any(isinstance(x, float) and math.isnan(x) for x in ref[5:7])
    assert got[9] == ref[9]
    pos = ref[1][:, :2]
    if not got[8] or not np.all(np.isfinite(pos)):
        return
    d = np.sqrt(((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1))  # brute force, all pairs
    true = float(d[np.triu_indices(len(pos), 1)].min())
    dmin = got[7]
    assert (dmin == true) if true < floor else (dmin >= floor)


def test_floor_finds_the_close_pairs_of_a_crowd():
    """Agents packed at ~1.6 m moving ~0.25 m a sub-step towards each other: the smallest
    distance after the move is under the floor, found among the widened search's pairs."""
    rng = np.random.default_rng(27)
    n = 400
    g = np.stack(np.meshgrid(np.arange(20.0), np.arange(20.0)), -1).reshape(-1, 2) * 1.6 + 2
    poses = np.column_stack([g + rng.normal(0, 0.05, g.shape), rng.uniform(-3, 3, n)])
    u = rng.uniform(-5.0, 5.0, n)
    w = rng.normal(0.0, 1.0, n)
    domain = GuardDomain.of(40.0, 40.0, np.zeros((0, 3)), 0.3)
    for floor in (1.0, 1.5, 1.7, 2.5):
        _check_floor((poses, u, w, 0.05, 1.0, domain.packed), np.zeros(n, bool), np.zeros(n), floor)


def _run(overrides, reference):
    sim = Simulation(load_scenario("paper", overrides), 0)
    assert sim.integrator.route == "grid" and sim.integrator.fused
    if reference:
        sim.integrator.step_by_step()
    return sim.run()


RUNS = [
    [
        "agents.count=60",
        "domain.width=40",
        "domain.height=40",
        "agents.start_separation=4",
        "simulation.duration=10",
    ],
    [
        "agents.count=80",
        "domain.width=50",
        "domain.height=50",
        "agents.start_separation=4",
        "simulation.duration=8",
        "obstacles.random_count=4",
        "faults.pose_noise_xy=0.1",
    ],
]


@pytest.mark.parametrize("overrides", RUNS)
def test_runs_with_the_tree_move_are_the_reference(overrides, same_run):
    same_run(_run(overrides, False), _run(overrides, True))
