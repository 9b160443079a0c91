"""Controllers: signs of (19) and (22), the cancellation property of (32), switching, locality."""

from __future__ import annotations

import math

import numpy as np
import pytest

from anisocov.config.loading import load_scenario
from anisocov.model.avoidance import AvoidanceParams, pair_avoidance
from anisocov.model.control import (
    AVOID_FULL,
    AVOID_LINEAR,
    COVERAGE,
    ControlGains,
    Neighbours,
    agent_control,
    avoidance_angular,
    avoidance_linear,
    evaluate_neighbours,
    local_coverage_control,
)
from anisocov.model.dynamics import unicycle_step
from anisocov.sim.simulation import Simulation

PARAMS = AvoidanceParams(6.0, 3.0, math.pi / 6, math.pi / 12)
GAINS = ControlGains(0.535, 0.05, 35.3, 2.0)


def neighbours_at(points: list[tuple[float, float]], headings=None, speeds=None) -> Neighbours:
    k = len(points)
    return Neighbours(
        np.array(points, dtype=float).reshape(-1, 2),
        np.zeros(k) if headings is None else np.asarray(headings, dtype=float),
        np.zeros(k) if speeds is None else np.asarray(speeds, dtype=float),
        np.zeros(k),
        np.full(k, PARAMS.safety_radius),
    )


def test_local_law_signs():
    g_print = ControlGains(0.5, 0.1, 35.0, 2.0, law="printed")
    assert local_coverage_control(2.0, -3.0, GAINS) == pytest.approx((0.535 * 2.0, -0.05 * 3.0))
    assert local_coverage_control(2.0, -3.0, g_print) == pytest.approx((-1.0, 0.3))


@pytest.mark.parametrize(
    ("target", "theta", "expected_sign"),
    [
        ((4.0, 0.0), 0.0, -1.0),  # j dead ahead in SF: back off
        ((-4.0, 0.0), 0.0, +1.0),  # j dead behind in SB: move forward
        ((0.0, 4.5), math.pi / 2, -1.0),  # ahead for a north-facing agent
    ],
)
def test_avoidance_linear_moves_away(target, theta, expected_sign):
    """Descent form of (22): u_av reduces V_ij, i.e. increases the distance to j."""
    neigh = neighbours_at([target])
    pose = np.array([0.0, 0.0, theta])
    pair = evaluate_neighbours(pose, neigh, PARAMS)
    u = avoidance_linear(pair, theta, 35.0)
    assert math.copysign(1.0, u) == expected_sign
    assert abs(u) == 35.0
    moved = unicycle_step(pose[None, :], np.array([u]), np.array([0.0]), 0.01)[0]
    assert np.hypot(*(moved[:2] - np.array(target))) > np.hypot(*target)


def test_printed_avoidance_sign_moves_towards():
    """The printed sign (+k_av sgn(...)) would shorten the distance: the erratum of (22)."""
    neigh = neighbours_at([(4.0, 0.0)])
    pose = np.array([0.0, 0.0, 0.0])
    pair = evaluate_neighbours(pose, neigh, PARAMS)
    u_printed = -avoidance_linear(pair, 0.0, 35.0)
    moved = unicycle_step(pose[None, :], np.array([u_printed]), np.array([0.0]), 0.01)[0]
    assert np.hypot(*(moved[:2] - np.array([4.0, 0.0]))) < 4.0


def test_switching_modes():
    pose = np.array([0.0, 0.0, 0.0])
    far = neighbours_at([(7.0, 0.0)])
    inner = neighbours_at([(4.0, 4.0 * math.tan(0.1))])  # |phi| = 0.1 < beta
    band = neighbours_at([(4.0 * math.cos(0.4), 4.0 * math.sin(0.4))])  # beta < 0.4 < alpha
    side = neighbours_at([(0.0, 4.0)])  # |phi| = pi/2: in neither sector
    assert agent_control(pose, (0.3, 0.1), Neighbours.none(), PARAMS, GAINS)[2] == COVERAGE
    assert agent_control(pose, (0.3, 0.1), far, PARAMS, GAINS) == (0.3, 0.1, COVERAGE)
    assert agent_control(pose, (0.3, 0.1), side, PARAMS, GAINS) == (0.3, 0.1, COVERAGE)
    u, w, m = agent_control(pose, (0.3, 0.1), inner, PARAMS, GAINS)
    assert m == AVOID_LINEAR and w == 0.1 and u == -GAINS.k_av
    u, w, m = agent_control(pose, (0.3, 0.1), band, PARAMS, GAINS)
    assert m == AVOID_FULL and u == -GAINS.k_av and w != 0.1


def test_omega_av_cancels_angular_terms():
    """With omega_av of (32), dA_i/dt reduces to (27): sum_j e^-v dv/dp_i . (p_i' - p_j').

    Checked by finite differences of A_i along the actual motion of i and its neighbours.
    """
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(400):
        k = int(rng.integers(1, 4))
        phis = rng.uniform(PARAMS.beta + 0.02, PARAMS.half_angle - 0.02, k) * rng.choice([-1, 1], k)
        rear = rng.random(k) < 0.3
        dist = rng.uniform(3.3, 5.8, k)
        th_i = rng.uniform(-math.pi, math.pi)
        ang = th_i + phis + np.where(rear, math.pi, 0.0)
        pts = np.column_stack([dist * np.cos(ang), dist * np.sin(ang)])
        heads = rng.uniform(-math.pi, math.pi, k)
        speeds = rng.uniform(-0.5, 0.5, k)
        neigh = neighbours_at([tuple(p) for p in pts], heads, speeds)
        pose = np.array([0.0, 0.0, th_i])
        pair = evaluate_neighbours(pose, neigh, PARAMS)
        if not np.all((pair.sigma > 0) & (pair.sigma < 1)):
            continue
        u_i = float(rng.choice([-1.0, 1.0]) * 35.0)
        den = float(np.sum(pair.H))
        if abs(den) < 1e-3:
            continue
        w_i = avoidance_angular(pair, u_i, th_i, neigh, omega_max=1e9)
        if abs(w_i) > 50.0:  # finite differences along very tight arcs need a tinier step
            continue
        eps = 1e-6

        def a_total(
            t: float, pose=pose, pts=pts, heads=heads, speeds=speeds, w_i=w_i, u_i=u_i, k=k
        ):
            pi_t = unicycle_step(pose[None, :], np.array([u_i]), np.array([w_i]), t)[0]
            pj_t = pts + t * speeds[:, None] * np.column_stack([np.cos(heads), np.sin(heads)])
            res = pair_avoidance(np.tile(pi_t[:2], (k, 1)), np.full(k, pi_t[2]), pj_t, PARAMS)
            return float(res.A.sum())

        # five-point central difference, error O(eps^4)
        da_dt = (-a_total(2 * eps) + 8 * a_total(eps) - 8 * a_total(-eps) + a_total(-2 * eps)) / (
            12 * eps
        )
        hi = np.array([math.cos(th_i), math.sin(th_i)])
        hj = np.column_stack([np.cos(heads), np.sin(heads)])
        rel = u_i * hi[None, :] - speeds[:, None] * hj
        reduced = float(np.sum(pair.dV_dpi * rel))
        assert da_dt == pytest.approx(reduced, rel=1e-4, abs=1e-6)
        checked += 1
    assert checked >= 50


def test_omega_av_saturates_when_denominator_vanishes():
    neigh = neighbours_at([(4.0 * math.cos(0.4), 4.0 * math.sin(0.4))], speeds=[0.0])
    pair = evaluate_neighbours(np.array([0.0, 0.0, 0.0]), neigh, PARAMS)
    w = avoidance_angular(pair, 35.0, 0.0, neigh, omega_max=0.5)
    assert abs(w) <= 0.5 + 1e-12


def _sim_with(poses: list[list[float]]) -> Simulation:
    scn = load_scenario(
        "paper",
        [
            f"agents.count={len(poses)}",
            f"agents.poses={poses}",
            "domain.cell=0.25",
            "simulation.duration=1",
        ],
    )
    return Simulation(scn, 0)


def test_control_is_local():
    """Moving an agent that stays outside S_0 does not change agent 0's control; moving one
    inside S_0 does."""
    base = [[7.0, 7.0, 0.0], [7.0, 11.5, 0.0]]  # agent 1 beside agent 0: |phi| = pi/2
    moved_outside = [[7.0, 7.0, 0.0], [7.5, 11.0, 2.0]]  # still at |phi| > alpha, d < R
    moved_far = [[7.0, 7.0, 0.0], [1.0, 14.0, -1.0]]  # beyond R
    moved_inside = [[7.0, 7.0, 0.0], [11.0, 7.3, 0.0]]  # ahead of agent 0, d = 4
    results = []
    for poses in (base, moved_outside, moved_far, moved_inside):
        sim = _sim_with(poses)
        sim.engine.sample(sim.poses)
        a = sim.engine.integrals(sim.poses[:, 2])
        cov = local_coverage_control(a[0, 1], a[0, 2], sim.setup.gains)
        obs = sim._observation(a)  # what the policy sees; perception is the loop's
        u, w, mode = sim._react(obs, np.array([cov, (0.0, 0.0)]), np.zeros(sim.n))
        results.append((u[0], w[0], mode[0]))
    assert results[0] == results[1] == results[2]
    assert results[3] != results[0]
    assert results[3][2] != COVERAGE


@pytest.mark.parametrize("side", [+1.0, -1.0], ids=["phi>0 (den>0)", "phi<0 (den<0)"])
def test_omega_av_saturation_keeps_the_sign_of_the_ratio(side):
    """Where |num/den| > omega_max the saturated omega_av has the sign of num/den, i.e.
    sgn(num) sgn(den): the denominator sum H_ij is negative for neighbours at phi < 0 (the
    saturated branch used to return sgn(num) alone and turned the wrong way there)."""
    phi = side * 0.4  # beta < |phi| < alpha: 0 < sigma < 1
    neigh = neighbours_at([(4.0 * math.cos(phi), 4.0 * math.sin(phi))], speeds=[0.0])
    pair = evaluate_neighbours(np.array([0.0, 0.0, 0.0]), neigh, PARAMS)
    den = float(np.sum(pair.H))
    assert np.sign(den) == side  # the two cases really cover both signs of the denominator
    for u_i in (35.0, -35.0):
        exact = avoidance_angular(pair, u_i, 0.0, neigh, omega_max=1e9)  # unsaturated ratio
        assert abs(exact) > 0.5  # so omega_max = 0.5 saturates it
        sat = avoidance_angular(pair, u_i, 0.0, neigh, omega_max=0.5)
        assert sat == pytest.approx(math.copysign(0.5, exact))
