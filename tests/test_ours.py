"""The `ours` policy (src/anisocov/policies/ours.py): its doses against a quadrature of Eq. (3),
its choice against a brute-force integral of the swept uncovered mass, the admissible set
against hand geometry, locality, safety on the crowded scenario, and refused options."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from anisocov import load_scenario
from anisocov.config.sections import ScenarioError
from anisocov.model.sensing import Footprint, sensing_function
from anisocov.policies.base import Observation, PolicyContext
from anisocov.policies.ours import OursPolicy, body_doses, candidate_controls
from anisocov.sim.simulation import Simulation
from anisocov.world.setup import build_setup

LIMITS = ["policy.max_speed=3.2", "policy.max_turn_rate=2.0"]


class FakeMemory:
    """A coverage memory with one (ny, nx) level per agent (own memory)."""

    kind = "own"

    def __init__(self, levels: list[np.ndarray]) -> None:
        self.levels = levels

    def level(self, i: int) -> np.ndarray:
        return self.levels[i]

    def shared(self) -> np.ndarray:
        return sum(self.levels)

    def error(self) -> float:
        return 0.0

    def coverage_rate(self, pose: np.ndarray) -> float:
        return 0.0


def make_policy(extra: list[str] | None = None) -> OursPolicy:
    scn = load_scenario("paper", ["policy.name=ours", *LIMITS, *(extra or [])])
    su = build_setup(scn, 0)
    n = su.initial_poses.shape[0]
    return OursPolicy(PolicyContext(su, scn.simulation.dt, n, np.random.default_rng(0)))


def observation(poses: np.ndarray, levels: list[np.ndarray], step: int = 0) -> Observation:
    n = poses.shape[0]
    return Observation(step * 0.05, step, poses, np.zeros((n, 3)), np.ones(n, bool),
                       FakeMemory(levels))  # fmt: skip


def test_doses_carry_the_footprint_mass_over_the_horizon():
    """Sum of D_c times the cell area = T int_SF S dp for every candidate (the grid's midpoint
    sum against a polar quadrature of Eq. (3); the apex disc and lattice cost < 2 %)."""
    fp = Footprint(6.0, math.pi / 6)
    horizon = 1.0
    cand = body_doses(candidate_controls(3.2, 2.0, 3), horizon, fp, 0.1, stride=1)

    def s_polar(phi: float, d: float) -> float:
        return d * float(sensing_function(np.array([[d * math.cos(phi), d * math.sin(phi)]]),
                                          np.zeros(3), fp)[0])  # fmt: skip

    mass, _ = integrate.dblquad(s_polar, 0.0, 6.0, -math.pi / 6, math.pi / 6, epsabs=1e-6)
    per = cand.area * np.bincount(cand.owner, weights=cand.dose)
    assert per.shape == (cand.controls.shape[0],)
    np.testing.assert_allclose(per, horizon * mass, rtol=0.02)


def brute_force_swept(pose: np.ndarray, u: float, w: float, horizon: float, pol: OursPolicy,
                      gap: np.ndarray) -> float:  # fmt: skip
    """sum_p a min(g, int_0^T S(q(t), p) dt) with q(t) by Euler steps of the unicycle (1) and S
    of Eq. (3) at every cell centre (independent of the policy's body-frame lattice)."""
    grid = pol.ctx.setup.grid
    gx, gy = np.meshgrid(grid.x0 + (np.arange(grid.nx) + 0.5) * grid.cell,
                         grid.y0 + (np.arange(grid.ny) + 0.5) * grid.cell)  # fmt: skip
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    fp = pol.ctx.setup.footprint
    n_t = 100
    h = horizon / n_t
    q = pose.astype(float).copy()
    dose = np.zeros(pts.shape[0])
    for _ in range(n_t):  # midpoint in time: half an Euler step, sample, half a step
        q_mid = q + 0.5 * h * np.array([u * math.cos(q[2]), u * math.sin(q[2]), w])
        near = (pts[:, 0] - q_mid[0]) ** 2 + (pts[:, 1] - q_mid[1]) ** 2 < fp.radius**2
        dose[near] += h * sensing_function(pts[near], q_mid, fp)
        q = q + h * np.array([u * math.cos(q_mid[2]), u * math.sin(q_mid[2]), w])
    return grid.cell**2 * float(np.minimum(gap.ravel(), dose).sum())


@pytest.mark.parametrize("patch", [(3.0, 4.0), (5.0, -3.5), (6.5, 0.5)])
def test_choice_maximises_the_brute_force_swept_uncovered_mass(patch):
    """On a field that is covered except an uncovered disc (radius 2 m) at an offset from the
    agent, the candidate the policy applies is the admissible one whose brute-force swept
    mass is largest, and its scores are that integral to within a few per cent."""
    pol = make_policy(["policy.ours.stride=1"])
    grid = pol.ctx.setup.grid
    pose = np.array([7.5, 7.5, 0.3])
    c, s = math.cos(pose[2]), math.sin(pose[2])
    centre = pose[:2] + np.array([c * patch[0] - s * patch[1], s * patch[0] + c * patch[1]])
    gx, gy = np.meshgrid(grid.x0 + (np.arange(grid.nx) + 0.5) * grid.cell,
                         grid.y0 + (np.arange(grid.ny) + 0.5) * grid.cell)  # fmt: skip
    level = np.where(np.hypot(gx - centre[0], gy - centre[1]) < 2.0, 0.0, 1.0)
    gap = np.maximum(1.0 - level, 0.0)
    brute = np.array([brute_force_swept(pose, u, w, pol.opt.horizon, pol, gap)
                      for u, w in pol.cand.controls])  # fmt: skip
    scores = pol.scores(pose, pol.gap(level))
    assert pol.admissible(pose).all()  # in the middle of D: every candidate qualifies
    np.testing.assert_allclose(scores, brute, rtol=0.06, atol=2e-3)
    poses = np.tile(pose, (4, 1))
    out = pol.nominal(observation(poses, [level] * 4))
    np.testing.assert_array_equal(out[0], pol.cand.controls[int(np.argmax(brute))])


def test_facing_a_wall_only_the_turns_on_the_spot_are_admissible():
    """From (0.5, 7.5) facing the west wall (theta = pi): straight ahead at 3.2 m/s for 1 s ends
    at x = -2.7; the tightest arcs (radius u / omega = 1.6 m and 0.8 m) reach
    x = 0.5 - 1.6 and 0.5 - 0.8 < 0 on their way; only u = 0 keeps x = 0.5 >= the margin."""
    pol = make_policy()
    ok = pol.admissible(np.array([0.5, 7.5, math.pi]))
    expected = pol.cand.controls[:, 0] == 0.0
    np.testing.assert_array_equal(ok, expected)
    # facing into D from the same spot, the straight candidate at full speed qualifies
    ok_in = pol.admissible(np.array([0.5, 7.5, 0.0]))
    straight = (pol.cand.controls[:, 0] == 3.2) & (pol.cand.controls[:, 1] == 0.0)
    assert ok_in[straight].all()


def test_control_is_local_to_the_agent_pose_and_its_own_memory():
    """Under own memory (the paper's setting) agent 0's nominal control does not change when the
    other agents move (anywhere) or when their own memory levels change; it does change when
    its own level does."""
    own = ['coverage.memory="own"']
    pol = make_policy(own)
    grid = pol.ctx.setup.grid
    rng = np.random.default_rng(3)
    base = [np.clip(rng.uniform(-0.5, 1.5, (grid.ny, grid.nx)), 0.0, None) for _ in range(4)]
    poses = np.array([[4.0, 4.0, 0.7], [11.0, 11.0, -2.0], [4.0, 11.0, 0.0], [11.0, 4.0, 2.0]])
    ref = make_policy(own).nominal(observation(poses, base))[0]
    moved = poses.copy()
    moved[1:, :2] = [[5.0, 5.5], [6.0, 3.0], [3.0, 6.0]]  # inside agent 0's sector, even
    others = [base[0], *(np.zeros_like(b) for b in base[1:])]
    np.testing.assert_array_equal(pol.nominal(observation(moved, others))[0], ref)
    mine = [np.ones_like(base[0]), *base[1:]]  # agent 0's memory says: all covered
    np.testing.assert_array_equal(make_policy(own).nominal(observation(poses, mine))[0], [0, 0])
    assert np.any(ref != 0)


@pytest.mark.parametrize("seed", [0, 1])
def test_crowded_keeps_every_pair_outside_r_with_the_guard(seed):
    """Eight agents in the 15 m square for 12 s: no recorded pair distance below r = 3 m, and no
    applied speed or turn rate above the common limits."""
    scn = load_scenario("crowded", ["policy.name=ours", *LIMITS, "simulation.duration=12"])
    res = Simulation(scn, seed).run()
    r = scn.avoidance.safety_radius
    assert float(np.nanmin(res.dataset["pair_distance"].values)) >= r - 1e-9
    assert res.summary["min_pair_distance"] >= r - 1e-9
    assert float(np.abs(res.dataset["u"].values).max()) <= 3.2 + 1e-12
    assert float(np.abs(res.dataset["omega"].values).max()) <= 2.0 + 1e-12


def test_paper_avoidance_switching_is_available():
    """avoidance = "paper" runs the switching law of Theorem 2; a short run stays safe too."""
    scn = load_scenario("paper", ["policy.name=ours", *LIMITS, "policy.ours.avoidance=paper",
                                  "simulation.duration=10"])  # fmt: skip
    res = Simulation(scn, 0).run()
    assert res.summary["min_pair_distance"] >= scn.avoidance.safety_radius - 1e-9


def test_unknown_and_bad_options_are_refused_with_a_clear_message():
    with pytest.raises(ScenarioError, match=r"unknown option 'bad'.*allowed: speed, horizon"):
        load_scenario("paper", ["policy.name=ours", "policy.ours.bad=1"])
    with pytest.raises(ScenarioError, match=r"policy\.ours\.horizon"):
        load_scenario("paper", ["policy.name=ours", "policy.ours.horizon=-1"])
    with pytest.raises(ScenarioError, match=r"policy\.ours\.avoidance"):
        load_scenario("paper", ["policy.name=ours", "policy.ours.avoidance=none"])
