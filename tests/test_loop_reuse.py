"""The per-step loop's reuse of unchanged work (issue 27): the answers it reuses are those the
work would give anew."""

from __future__ import annotations

from dataclasses import fields, replace

import numpy as np

from anisocov import load_scenario
from anisocov.sim.perception import perceive
from anisocov.sim.simulation import Simulation


def _same_neighbours(a: dict, b: dict) -> bool:
    if a.keys() != b.keys():
        return False
    for i in a:
        for f in fields(a[i]):
            x, y = getattr(a[i], f.name), getattr(b[i], f.name)
            if (x is None) != (y is None):
                return False
            if x is not None and not np.array_equal(x, y):
                return False
    return True


def test_reused_perception_is_perception_anew() -> None:
    """Over a crowded run (agents in each other's S_i) the loop's perception equals
    `perceive` called afresh every step; at a step where agents see each other a second call
    with the same poses and speeds reuses the answer (and a policy that edits its dict does
    not edit the reused one), and other speeds give `perceive`'s new answer."""
    sim = Simulation(load_scenario("crowded", ["simulation.duration=30"]), 0)
    sim._start()
    seen_at = None
    for _ in range(sim.n_steps):
        got = sim._perceive(sim.poses, sim.u)
        want = perceive(sim.poses, sim.u, sim.setup)
        assert _same_neighbours(got, want)
        if want and seen_at is None:
            seen_at = (sim.poses.copy(), sim.u.copy(), want)
        sim.step()
    assert seen_at is not None  # the comparison covered non-empty percepts
    poses, u, want = seen_at
    first = sim._perceive(poses, u)
    memo = sim._perceived
    first.pop(next(iter(first)))  # a policy that edits what it was given
    again = sim._perceive(poses.copy(), u.copy())  # the same bits in other arrays
    assert sim._perceived is memo  # reused, not recomputed
    assert _same_neighbours(again, want)
    faster = u + 0.25
    assert _same_neighbours(sim._perceive(poses, faster), perceive(poses, faster, sim.setup))
    assert sim._perceived is not memo


def test_law_factors_follow_the_gains() -> None:
    """Law (19) u = k_u a_i1, omega = k_omega a_i2 (ascent): with the gains replaced after a
    first call, the nominal controls use the new gains (the factors are not stale)."""
    sim = Simulation(load_scenario("paper", ["simulation.duration=1"]), 0)
    pol = sim.policy
    a = np.array([[0.0, 0.5, -0.25]] * sim.n)
    obs = sim._observation(a)
    first = pol.nominal(obs)
    g = pol.gains
    assert np.allclose(first, [[g.k_u * 0.5, g.k_omega * -0.25]] * sim.n, rtol=0, atol=1e-15)
    pol.gains = replace(g, k_u=3.0 * g.k_u, k_omega=0.5 * g.k_omega)
    second = pol.nominal(obs)
    assert np.allclose(
        second, [[3.0 * g.k_u * 0.5, 0.5 * g.k_omega * -0.25]] * sim.n, rtol=0, atol=1e-15
    )
