"""The `random` baseline: reflection geometry, staying inside D without the guard, the Poisson
heading process, limits, reproducibility for a seed, bounces off perceived agents, options."""

from __future__ import annotations

import math

import numpy as np
import pytest

from anisocov.config.loading import load_scenario
from anisocov.config.sections import ScenarioError
from anisocov.model.control import Neighbours
from anisocov.model.dynamics import unicycle_step
from anisocov.policies.base import Observation, Percept, PolicyContext
from anisocov.policies.random_walk import RandomPolicy, bounce_heading, reflect

try:
    from anisocov.world.setup import build_setup
except ImportError:  # before the loop's split (issue 12, step 1)
    from anisocov.sim.simulation import build_setup  # type: ignore[attr-defined,no-redef]


class NoMemory:
    kind = "shared"

    def level(self, i: int) -> np.ndarray:
        raise AssertionError("the random walk reads no coverage")

    shared = level  # type: ignore[assignment]

    def error(self) -> float:
        return 0.0

    def coverage_rate(self, pose: np.ndarray) -> float:
        return 0.0


def make(sets: list[str], scenario: str = "paper", seed: int = 0, rng_seed: int = 7):
    scn = load_scenario(scenario, ["policy.name=random", *sets])
    su = build_setup(scn, seed)
    n = su.initial_poses.shape[0]
    pol = RandomPolicy(PolicyContext(su, scn.simulation.dt, n, np.random.default_rng(rng_seed)))
    return pol, su, scn


def observe(poses: np.ndarray, k: int, dt: float = 0.05) -> Observation:
    n = poses.shape[0]
    return Observation(k * dt, k, poses.copy(), np.zeros((n, 3)), np.ones(n, bool), NoMemory())


def walk(pol: RandomPolicy, poses: np.ndarray, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Integrate Eq. (1) under the nominal controls alone (no guard): (T, N, 3) poses and
    (T, N, 2) controls."""
    dt = pol.ctx.dt
    traj, ctl = [], []
    for k in range(round(seconds / dt)):
        c = pol.nominal(observe(poses, k, dt))
        poses = unicycle_step(poses, c[:, 0], c[:, 1], dt)
        traj.append(poses)
        ctl.append(c)
    return np.array(traj), np.array(ctl)


# ------------------------------------------------------------------------ geometry


def test_reflect_closed_form():
    d = np.array([-1.0, 1.0]) / math.sqrt(2)
    np.testing.assert_allclose(
        reflect(d, np.array([1.0, 0.0])), [1 / math.sqrt(2), 1 / math.sqrt(2)]
    )
    n = np.array([1.0, 1.0]) / math.sqrt(2)
    np.testing.assert_allclose(reflect(np.array([-1.0, 0.0]), n), [0.0, 1.0], atol=1e-15)


@pytest.mark.parametrize(
    ("pos", "heading", "expect", "hit"),
    [
        ((0.5, 7.0), math.pi, 0.0, True),  # into the left wall: reversed
        ((0.5, 7.0), 3 * math.pi / 4, math.pi / 4, True),  # oblique: mirrored in x
        ((0.5, 7.0), math.pi / 2, math.pi / 2, False),  # along the wall: kept
        ((0.5, 7.0), 0.3, 0.3, False),  # away from the wall: kept
        # into a corner: reflected off the nearer wall (x, first at a tie), then slid along
        # the other, which it would still point toward: leaves along the wall
        ((0.5, 0.5), -3 * math.pi / 4, 0.0, True),
        ((14.6, 14.6), math.pi / 4, math.pi, True),
        ((0.5, 1.5), -3 * math.pi / 4, -math.pi / 4, True),  # only the left wall is near
        ((7.0, 7.0), 2.0, 2.0, False),  # far from everything
    ],
)
def test_bounce_heading_off_walls(pos, heading, expect, hit):
    got, bounced = bounce_heading(np.array(pos), heading, 15.0, 15.0, np.zeros((0, 3)), 1.0, 1.0)
    assert bounced is hit
    assert math.remainder(got - expect, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_corridor_narrower_than_two_bands_is_passed_along():
    """D = 15 x 1.6 with a 1 m band: at mid-height both long walls are near. Heading 45 deg
    down the corridor, the goal is reflected off the bottom (to +45 deg), which points at the
    top wall, so it is slid along it: heading 0, along the corridor."""
    got, hit = bounce_heading(
        np.array([5.0, 0.8]), -math.pi / 4, 15.0, 1.6, np.zeros((0, 3)), 1.0, 1.0
    )
    assert hit and got == pytest.approx(0.0, abs=1e-12)


def test_bounce_heading_off_an_obstacle_clearance():
    """Obstacle (7, 7) radius 1, clearance 1: the clearance circle has radius 2. At (4.5, 7)
    (0.5 m from it) heading east, straight at the centre: reversed; heading 45 deg north-east
    (normal (-1, 0)): mirrored to 135 deg."""
    obs = np.array([[7.0, 7.0, 1.0]])
    got, hit = bounce_heading(np.array([4.5, 7.0]), 0.0, 15.0, 15.0, obs, 1.0, 1.0)
    assert hit and abs(math.remainder(got - math.pi, 2 * math.pi)) < 1e-12
    got, hit = bounce_heading(np.array([4.5, 7.0]), math.pi / 4, 15.0, 15.0, obs, 1.0, 1.0)
    assert hit and got == pytest.approx(3 * math.pi / 4)
    _, hit = bounce_heading(np.array([3.0, 7.0]), 0.0, 15.0, 15.0, obs, 1.0, 1.0)  # 1 m off
    assert not hit


# ---------------------------------------------------------------- staying inside D


@pytest.mark.parametrize(("scenario", "seed"), [("paper", 0), ("paper", 1), ("obstacles", 0)])
def test_walk_stays_margin_inside_D_without_any_guard(scenario, seed):
    """600 s of the nominal controls alone (no guard, no avoidance): the band
    b = margin + s/w_max + s/k_turn bounds the outward travel of a turn (module docstring) by
    b - margin, and the agent enters the band at most s dt deep before it reflects, so it keeps
    margin - s dt = 0.475 m from every wall and obstacle clearance."""
    pol, su, scn = make([], scenario, seed)
    traj, _ = walk(pol, su.initial_poses.copy(), 600.0)
    xy = traj[..., :2]
    w, h = scn.domain.width, scn.domain.height
    wall = min(xy[..., 0].min(), xy[..., 1].min(), (w - xy[..., 0]).min(), (h - xy[..., 1]).min())
    floor = pol.opts.margin - pol.speed * pol.ctx.dt
    assert wall >= floor
    ob = np.asarray(su.obstacles)
    if ob.size:
        gaps = np.hypot(xy[..., None, 0] - ob[:, 0], xy[..., None, 1] - ob[:, 1]) - ob[:, 2]
        assert (gaps - scn.obstacles.clearance).min() >= floor
    assert pol.bounces.sum() > 0  # it did meet the boundary
    # and it explored: each agent visits cells in at least 3 of the 4 quadrants of D
    for i in range(xy.shape[1]):
        quads = {(bool(x > w / 2), bool(y > h / 2)) for x, y in xy[::200, i]}
        assert len(quads) >= 3


# -------------------------------------------------------- the Poisson heading process


def test_turn_count_follows_the_poisson_rate():
    """Rate 0.2 Hz over 400 s: a Poisson count of mean 80 (sd 8.9); 4.5 sd either side."""
    pol, su, _ = make(["agents.count=1", "policy.random.turn_rate_hz=0.2"])
    walk(pol, su.initial_poses.copy(), 400.0)
    assert 40 <= pol.turns[0] <= 120


def test_no_turns_at_rate_zero_and_the_first_leg_keeps_the_start_heading():
    pol, su, _ = make(
        ["agents.count=1", "agents.poses=[[7.5,7.5,0.7]]", "policy.random.turn_rate_hz=0"]
    )
    traj, ctl = walk(pol, su.initial_poses.copy(), 2.0)
    assert pol.turns[0] == 0
    np.testing.assert_allclose(traj[:, 0, 2], 0.7, atol=1e-12)  # straight on
    np.testing.assert_allclose(ctl[:, 0, 0], 0.5)  # the constant speed


def test_same_seed_same_walk_other_seed_other_walk():
    a, su, _ = make([], rng_seed=11)
    b, _, _ = make([], rng_seed=11)
    c, _, _ = make([], rng_seed=12)
    ta, _ = walk(a, su.initial_poses.copy(), 60.0)
    tb, _ = walk(b, su.initial_poses.copy(), 60.0)
    tc, _ = walk(c, su.initial_poses.copy(), 60.0)
    np.testing.assert_array_equal(ta, tb)
    assert np.abs(ta - tc).max() > 1.0


# ------------------------------------------------------------------------ limits


def test_speed_and_turn_rate_limits():
    pol, su, _ = make([])
    _, ctl = walk(pol, su.initial_poses.copy(), 120.0)
    assert np.abs(ctl[..., 0]).max() == pytest.approx(0.5)  # Options.speed, reached
    assert np.abs(ctl[..., 1]).max() <= 1.0 + 1e-12  # Options.turn_cap
    assert ctl[..., 0].min() >= 0  # forward only: the camera leads
    pol, su, _ = make(["policy.max_speed=0.2", "policy.max_turn_rate=0.4"])
    assert pol.speed == 0.2 and pol.w_max == 0.4
    assert pol.band == pytest.approx(0.5 + 0.2 / 0.4 + 0.2 / 2.0)
    _, ctl = walk(pol, su.initial_poses.copy(), 120.0)
    assert np.abs(ctl[..., 0]).max() == pytest.approx(0.2)
    assert np.abs(ctl[..., 1]).max() <= 0.4 + 1e-12


# --------------------------------------------------------------------- neighbours


def test_react_bounces_off_a_perceived_agent_ahead():
    """Agent 0 at (5, 7.5) heading east; a perceived agent at (8.5, 7.5), 3.5 m ahead
    (< r + band = 3 + 1.25): the goal is reflected about the line of centres (reversed), the
    heading error is pi, so u = 0 and omega is saturated. One behind it is ignored."""
    pol, su, _ = make(["agents.count=2", "agents.poses=[[5,7.5,0],[8.5,7.5,0]]"])
    poses = su.initial_poses.copy()
    obs = observe(poses, 0)
    nom = pol.nominal(obs)
    assert nom[0, 0] == pytest.approx(0.5)
    ahead = Neighbours(
        np.array([[8.5, 7.5]]), np.zeros(1), np.zeros(1), np.zeros(1), np.full(1, 3.0)
    )
    u, w, _ = pol.react(obs, nom, Percept(poses.copy(), {0: ahead}, np.zeros(2)))
    assert abs(math.remainder(pol.goal[0] - math.pi, 2 * math.pi)) < 1e-12
    assert u[0] == pytest.approx(0.0, abs=1e-12) and abs(w[0]) == pytest.approx(1.0)
    assert (u[1], w[1]) == (nom[1, 0], nom[1, 1])
    behind = Neighbours(
        np.array([[2.0, 7.5]]), np.zeros(1), np.zeros(1), np.zeros(1), np.full(1, 3.0)
    )
    pol2, _, _ = make(["agents.count=2", "agents.poses=[[5,7.5,0],[8.5,7.5,0]]"])
    nom2 = pol2.nominal(obs)
    u2, _, _ = pol2.react(obs, nom2, Percept(poses.copy(), {0: behind}, np.zeros(2)))
    assert u2[0] == pytest.approx(0.5) and pol2.bounces[0] == 0


# ------------------------------------------------------------------------- options


@pytest.mark.parametrize(
    ("override", "names"),
    [
        ("policy.random.bad=1", "bad"),
        ("policy.random.speed=0", "speed"),
        ("policy.random.turn_rate_hz=-1", "turn_rate_hz"),
    ],
)
def test_bad_options_are_refused_naming_the_key(override, names):
    with pytest.raises(ScenarioError, match=names):
        load_scenario("paper", ["policy.name=random", override])


# ---------------------------------------------------------------------- end to end


@pytest.mark.parametrize("scenario", ["paper", "obstacles"])
def test_end_to_end_one_agent_is_never_braked_by_the_guard(scenario):
    """Under the loop with its guard on, one agent (no pairs to brake) walks 200 s: the
    bounces alone keep it inside D and off the clearances, so the guard never acts. It moves:
    standing still it would cover at most its sector, alpha R^2 / |D| <= 0.084 of D."""
    from anisocov.sim.simulation import Simulation

    scn = load_scenario(
        scenario, ["policy.name=random", "agents.count=1", "simulation.duration=200"]
    )
    res = Simulation(scn, seed=0).run()
    assert res.summary["steps_guard_limited"] == 0  # no wall or clearance made it brake
    assert res.summary["steps_outside_domain"] == 0
    assert res.summary["steps_inside_obstacle_clearance"] == 0
    assert res.dataset["covered_fraction"].values[-1] > (math.pi / 6) * 36 / 225
    assert res.summary["speed_max"] == pytest.approx(0.5, abs=1e-6)
