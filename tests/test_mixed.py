"""Mixed teams (docs/mixed.md): `[[agents.group]]`, `team.Team`, each agent's own sensor, gains
and limits through sensing, perception, avoidance and control, and the pairwise Theorem 2 bound."""

from __future__ import annotations

import math

import numpy as np
import pytest

from anisocov.config.loading import load_scenario
from anisocov.config.sections import ScenarioError
from anisocov.model.avoidance import (
    AvoidanceParams,
    coverage_speed_sup,
    gain_bound,
    pair_avoidance,
    pair_gain_bound,
)
from anisocov.model.control import (
    AVOID_FULL,
    ControlGains,
    Neighbours,
    agent_control,
    avoidance_angular,
    avoidance_linear,
    switching_mode,
)
from anisocov.model.coverage import Grid, sample_footprint
from anisocov.model.sensing import Footprint, detects, detects_each
from anisocov.sim.engine import NumpyEngine
from anisocov.sim.perception import perceive
from anisocov.sim.simulation import Simulation
from anisocov.world.gains import k_av
from anisocov.world.limits import sector_gradient_integrals
from anisocov.world.setup import build_setup
from anisocov.world.team import build_team, pairwise_gain_bound, pairwise_gain_bounds

WIDE = Footprint(4.0, math.radians(50))
NARROW = Footprint(9.0, math.radians(15))
GROUPS = (
    f"agents.group=[{{count = 2, radius = 4.0, half_angle = {WIDE.half_angle!r}}}, "
    f"{{count = 2, radius = 9.0, half_angle = {NARROW.half_angle!r}, k_u = 0.3}}]"
)


# ----------------------------------------------------------------------- scenario keys


def test_groups_resolve_per_agent_in_group_order():
    scn = load_scenario("mixed", [GROUPS, "policy.max_speed=2.0"])
    team = build_team(scn)
    assert team.radius.tolist() == [4.0, 4.0, 9.0, 9.0]
    assert team.half_angle.tolist() == [WIDE.half_angle] * 2 + [NARROW.half_angle] * 2
    assert team.beta.tolist() == [WIDE.half_angle / 2] * 2 + [NARROW.half_angle / 2] * 2
    assert team.k_u.tolist() == [0.535, 0.535, 0.3, 0.3]  # absent: coverage.k_u
    assert team.k_omega.tolist() == [0.05] * 4
    assert team.max_speed.tolist() == [2.0] * 4  # absent: policy.max_speed
    assert team.max_turn_rate.tolist() == [math.inf] * 4  # none
    assert team.group.tolist() == [0, 0, 1, 1]
    assert team.footprints == (WIDE, WIDE, NARROW, NARROW)
    assert not team.uniform_sensor and not team.uniform_gains and team.uniform_limits
    assert [a.detection_radius for a in team.avoidance] == [4.0, 4.0, 9.0, 9.0]
    assert {a.safety_radius for a in team.avoidance} == {3.0}  # r is one number


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("agents.group=[{count = 1}, {count = 2}]", "add up to 1 + 2 = 3 but agents.count = 4"),
        ("agents.group=[{count = 2}, {count = 2, half_angle = 1.6}]", "agents.group[1].half_angle"),
        ("agents.group=[{count = 4, radius = 2.5}]", "agents.group[0].radius R = 2.5"),
        ("agents.group=[{count = 4, radius = -1.0}]", "agents.group[0].radius"),
        ("agents.group=[{count = 4, k_u = 0}]", "agents.group[0].k_u"),
        ("agents.group=[{count = 4, max_speed = 0}]", "agents.group[0].max_speed"),
        ("agents.group=[{count = 0}]", "agents.group[0].count"),
        ("agents.group=[{count = 4, radiuss = 5.0}]", "did you mean 'radius'"),
        ("agents.group=[{count = 4, radius = true}]", "agents.group[0].radius: must be a number"),
    ],
)
def test_bad_groups_are_refused_naming_the_key(override, message):
    with pytest.raises(ScenarioError, match=None) as err:
        load_scenario("paper", [override])
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_an_explicit_beta_must_fit_every_group():
    # paper.toml sets beta = pi/12, which is alpha of the narrow group: refused
    with pytest.raises(ScenarioError, match=r"agents\.group\[1\]\.half_angle"):
        load_scenario("paper", [GROUPS])
    with pytest.raises(ScenarioError, match=r"agents\.group\[1\]\.half_angle"):
        load_scenario("mixed", [GROUPS, "avoidance.beta=0.27"])
    scn = load_scenario("mixed", [GROUPS, "avoidance.beta=0.1"])
    assert build_team(scn).beta.tolist() == [0.1] * 4


# ----------------------------------------------------------- uniform teams: bit for bit


def test_groups_with_the_global_values_are_a_uniform_team():
    plain = load_scenario("paper")
    grouped = load_scenario("paper", ["agents.group=[{count = 1}, {count = 3, radius = 6.0}]"])
    team = build_team(grouped)
    assert team.uniform and build_team(plain).uniform
    assert k_av(grouped) == k_av(plain)  # the same arithmetic: equal to the last bit
    assert pairwise_gain_bound(plain) == gain_bound(0.535, 1.0, 6.0, math.pi / 6)


def test_a_uniform_grouped_team_runs_bit_identically():
    base = ["simulation.duration=12", "simulation.checkpoints=[10]"]
    grouped = ["agents.group=[{count = 2}, {count = 2, k_u = 0.535, radius = 6.0}]"]
    a = Simulation(load_scenario("paper", base), 0).run().dataset
    b = Simulation(load_scenario("paper", [*base, *grouped]), 0).run().dataset
    for name in ("pos_x", "pos_y", "theta", "u", "omega", "final_coverage", "normalized_error"):
        assert np.array_equal(a[name].values, b[name].values), name


# ----------------------------------------------------------------- sensing and engines


def test_numpy_engine_samples_each_agents_own_footprint():
    grid = Grid.rectangle(15.0, 15.0, 0.1)
    poses = np.array([[3.0, 3.0, 0.7], [12.0, 12.0, -2.4], [2.0, 13.0, -0.9]])
    fps = (WIDE, NARROW, WIDE)
    eng = NumpyEngine(grid, Footprint(6.0, math.pi / 6), 3, 1.0, own=False, footprints=fps)
    eng.sample(poses)
    for i in range(3):
        ref = sample_footprint(grid, poses[i], fps[i])
        assert np.array_equal(eng.samples[i].flat, ref.flat)
        assert np.array_equal(eng.samples[i].s, ref.s)
        # independent: the sample's farthest cell is within R_i and beyond R_i - 2 cells
        d = np.hypot(grid.xs[ref.cols] - poses[i, 0], grid.ys[ref.rows] - poses[i, 1])
        assert fps[i].radius - 0.2 < d.max() < fps[i].radius


@pytest.mark.parametrize("n", [5, 70])  # serial and parallel kernels
def test_engines_agree_with_a_mixed_team(n):
    pytest.importorskip("numba")
    from anisocov.sim.engine import NumbaEngine

    rng = np.random.default_rng(13)
    grid = Grid.rectangle(15.0, 15.0, 0.1, np.array([[7.0, 7.0, 1.0]]))
    fps = tuple(WIDE if k % 3 else NARROW for k in range(n))
    base = Footprint(6.0, math.pi / 6)
    ref = NumpyEngine(grid, base, n, 1.0, own=False, footprints=fps)
    fast = NumbaEngine(grid, base, n, 1.0, own=False, footprints=fps)
    assert fast.cap >= max(f.half_angle * f.radius**2 for f in fps) / grid.cell_area
    poses = np.column_stack(
        [rng.uniform(1, 14, n), rng.uniform(1, 14, n), rng.uniform(-math.pi, math.pi, n)]
    )
    for _ in range(8):
        for eng in (ref, fast):
            eng.sample(poses)
            eng.deposit(0.3)
        poses[:, :2] += rng.normal(0, 0.3, (n, 2))
        poses[:, 2] += rng.normal(0, 0.2, n)
    for i in range(n):
        smp = fast.sample_of(i)
        assert np.array_equal(smp.flat, ref.samples[i].flat)
        np.testing.assert_allclose(smp.s, ref.samples[i].s, rtol=1e-10, atol=0)
    np.testing.assert_allclose(fast.q_total, ref.q_total, rtol=1e-10, atol=0)
    for eng in (ref, fast):
        eng.sample(poses)
    np.testing.assert_allclose(
        fast.integrals(poses[:, 2]), ref.integrals(poses[:, 2]), rtol=1e-10, atol=1e-13
    )


def test_mixed_runs_agree_across_engines():
    pytest.importorskip("numba")
    base = [
        "simulation.duration=0.5",
        "simulation.checkpoints=[0.5]",
        "simulation.snapshot_times=[0]",
    ]
    a = Simulation(load_scenario("mixed", [*base, "simulation.kernel=numpy"]), 0).run()
    b = Simulation(load_scenario("mixed", [*base, "simulation.kernel=numba"]), 0).run()
    for name in ("pos_x", "pos_y", "theta", "normalized_error", "final_coverage"):
        np.testing.assert_allclose(b.dataset[name], a.dataset[name], rtol=1e-9, atol=1e-12)


def test_detects_each_is_detects_row_by_row():
    rng = np.random.default_rng(2)
    poses = np.column_stack(
        [rng.uniform(0, 15, 400), rng.uniform(0, 15, 400), rng.uniform(-4, 4, 400)]
    )
    pts = rng.uniform(0, 15, (400, 2))
    wide = rng.random(400) < 0.5
    got = detects_each(
        poses, pts, np.where(wide, WIDE.radius, NARROW.radius),
        np.where(wide, WIDE.half_angle, NARROW.half_angle),
    )  # fmt: skip
    expected = np.where(wide, detects(poses, pts, WIDE), detects(poses, pts, NARROW))
    assert np.array_equal(got, expected) and got.any() and not got.all()


def _mixed_setup(poses: list[list[float]]):
    scn = load_scenario(
        "mixed",
        [GROUPS.replace("count = 2", "count = 1"), "agents.count=2", f"agents.poses={poses}"],
    )
    return build_setup(scn)


def test_each_agent_perceives_with_its_own_sector():
    # agent 0 (wide-short, R 4) at the origin looking +x; agent 1 (narrow-long, R 9) 7 m ahead
    # looking back at it: 1 sees 0 (7 < 9, in its cone), 0 does not see 1 (7 > 4)
    su = _mixed_setup([[1.0, 7.0, 0.0], [8.0, 7.0, math.pi]])
    got = perceive(su.initial_poses, np.zeros(2), su)
    assert list(got) == [1]
    assert got[1].detection.tolist() == [9.0]  # the R of (7) is the perceiver's own
    # 3.5 m apart: both see each other, each with its own R
    su = _mixed_setup([[1.0, 7.0, 0.0], [4.5, 7.0, math.pi]])
    got = perceive(su.initial_poses, np.zeros(2), su)
    assert sorted(got) == [0, 1]
    assert got[0].detection.tolist() == [4.0] and got[1].detection.tolist() == [9.0]


def test_avoidance_and_law_19_use_each_agents_own_values():
    su = _mixed_setup([[1.0, 7.0, 0.0], [4.5, 7.2, math.pi]])
    sim = Simulation(su.scenario, 0)
    sim._start()
    a, _ = sim.engine.integrals_then_deposit(sim.poses[:, 2], 0.0)
    obs = sim._observation(a)
    nominal = sim.policy.nominal(obs)
    team = su.team
    np.testing.assert_array_equal(nominal[:, 0], team.k_u * a[:, 1])  # ascent law, own k_u
    np.testing.assert_array_equal(nominal[:, 1], team.k_omega * a[:, 2])
    u, w, mode = sim._react(obs, nominal, np.zeros(2))
    neigh = perceive(sim.poses, np.zeros(2), su)
    for i in (0, 1):
        base = (float(nominal[i, 0]), float(nominal[i, 1]))
        exp = agent_control(sim.poses[i], base, neigh[i], team.avoidance[i], su.gains)
        assert (u[i], w[i], mode[i]) == pytest.approx(exp)
    # the pair functions of agent 0 differ from those of the scenario-wide sector
    p0 = pair_avoidance(sim.poses[:1, :2], sim.poses[:1, 2], sim.poses[1:, :2], team.avoidance[0])
    pg = pair_avoidance(sim.poses[:1, :2], sim.poses[:1, 2], sim.poses[1:, :2], su.avoidance)
    assert p0.A[0] != pg.A[0]


def test_per_agent_speed_and_turn_limits():
    scn = load_scenario(
        "mixed",
        [
            "simulation.duration=20", "simulation.snapshot_times=[0]",
            "simulation.checkpoints=[20]",
            "agents.group=[{count = 2, radius = 4.0, half_angle = 0.87, max_speed = 0.2, "
            "max_turn_rate = 0.1}, {count = 2, radius = 9.0, half_angle = 0.26}]",
        ],
    )  # fmt: skip
    ds = Simulation(scn, 0).run().dataset
    u, w = np.abs(ds["u"].values), np.abs(ds["omega"].values)
    assert u[:, :2].max() <= 0.2 and w[:, :2].max() <= 0.1
    assert u[:, 2:].max() > 0.2 and w[:, 2:].max() > 0.1  # the other group is not limited
    assert np.isnan(ds["agent_max_speed"].values[2:]).all()
    assert ds["agent_max_speed"].values[:2].tolist() == [0.2, 0.2]


# -------------------------------------------------------- Theorem 2, pairwise (docs/mixed.md)


def test_pairwise_bounds_by_hand():
    scn = load_scenario("mixed")
    b = pairwise_gain_bounds(scn)
    a_w, a_n = WIDE.half_angle, NARROW.half_angle
    u_w = 3 * 0.535 * a_w * 16.0  # sup |u_cov| = 3 k_u alpha (C* R)^2 with C* = 1
    u_n = 3 * 0.3 * a_n * 81.0
    expected = [
        [u_w / math.cos(a_w), u_n / math.cos(a_w)],
        [u_w / math.cos(a_n), u_n / math.cos(a_n)],
    ]
    np.testing.assert_allclose(b, expected, rtol=1e-14)
    assert k_av(scn) == pytest.approx(1.01 * max(map(max, expected)), rel=1e-14)
    # one agent per group: the diagonal (a pair needs two agents) is left out; here the wide
    # group's own entry is the largest, so the bound is lower
    one = load_scenario("mixed", ["agents.count=2", GROUPS.replace("count = 2", "count = 1")])
    bb = pairwise_gain_bounds(one)
    assert pairwise_gain_bound(one) == max(bb[0, 1], bb[1, 0]) == bb[0, 1] < bb[0, 0]


@pytest.mark.parametrize("fp", [WIDE, NARROW, Footprint(6.0, math.pi / 6)])
def test_the_coverage_speed_bound_holds_against_its_sup(fp):
    """sup over levels 0 <= Q <= C* of |k_u a_i1| two ways: the sharp continuous bound
    k_u 3 C*^2 int |dS/ds| (scipy, `limits`), and the discrete maximum on the grid (h' = 3 C*^2
    on the cells where dS/ds has the sign that wins, 0 elsewhere); both within the paper's
    3 k_u alpha (C* R)^2 that the pairwise bound uses."""
    k_u, c = 0.535, 1.0
    paper = coverage_speed_sup(k_u, c, fp.radius, fp.half_angle)
    sharp = k_u * 3 * c**2 * sector_gradient_integrals(fp.radius, fp.half_angle)[0]
    grid = Grid.rectangle(30.0, 30.0, 0.05)
    smp = sample_footprint(grid, np.array([15.0, 15.0, 0.0]), fp)  # heading +x: ds = dx_i
    g = smp.grad[:, 0]
    discrete = k_u * 3 * c**2 * max(g[g > 0].sum(), -g[g < 0].sum()) * grid.cell_area
    assert discrete <= sharp < paper
    # the grid's int |dS/ds| is the scipy one to O(cell): 0.88 of it at 0.05 m for 15 deg,
    # 0.99 at 0.025 m (measured)
    assert k_u * 3 * c**2 * np.abs(g).sum() * grid.cell_area == pytest.approx(sharp, rel=0.15)


def _dA_dt(k_av: float):
    """dA_i/dt for agent i (wide-short, at the origin, heading +x) avoiding a covering agent j
    (narrow-long, k_u = 0.535) at the edge of i's sector, moving at its sup |u_cov| almost
    straight at i but with i just outside its own cone (so j does not see i: a covering
    neighbour, the case of Theorem 2's first condition)."""
    r = 3.0
    ai, aj = WIDE.half_angle, NARROW.half_angle
    pi_ = AvoidanceParams(WIDE.radius, r, ai, ai / 2, "saturate")
    phi = ai - 1e-3  # j at the boundary of i's sector: cos(phi) ~ cos(alpha_i), the worst case
    dist = 3.6
    p_j = dist * np.array([math.cos(phi), math.sin(phi)])
    to_i = math.atan2(-p_j[1], -p_j[0])
    th_j = to_i + aj + 1e-3  # i just outside j's forward cone
    u_j = coverage_speed_sup(0.535, 1.0, NARROW.radius, aj)
    pose_i = np.array([0.0, 0.0, 0.0])
    assert detects(pose_i[None], p_j[None], WIDE)[0]
    assert not detects_each(
        np.array([[*p_j, th_j]]), np.zeros((1, 2)), np.array([9.0]), np.array([aj])
    )[0]
    neigh = Neighbours(p_j[None], np.array([th_j]), np.array([u_j]), np.zeros(1), np.full(1, r))
    pair = pair_avoidance(pose_i[None, :2], pose_i[None, 2], p_j[None], pi_)
    assert switching_mode(pair) == AVOID_FULL
    gains = ControlGains(0.535, 0.05, k_av, omega_max=1e9)
    u_i = avoidance_linear(pair, 0.0, k_av, True)
    w_i = avoidance_angular(pair, u_i, 0.0, neigh, gains.omega_max)
    assert (u_i, w_i) == pytest.approx(agent_control(pose_i, (0.0, 0.0), neigh, pi_, gains)[:2])
    h_i, h_j = np.array([1.0, 0.0]), np.array([math.cos(th_j), math.sin(th_j)])
    return float(
        pair.dA_dpi[0] @ (u_i * h_i) + pair.dA_dthetai[0] * w_i + pair.dA_dpj[0] @ (u_j * h_j)
    )


def test_k_av_above_the_pairwise_bound_makes_avoidance_dominate():
    """Agent i with a wide short sector, neighbour j with a narrow long one (a faster coverage
    speed): k_av just above the pairwise bound sup|u_cov,j| / cos(alpha_i) makes dA_i/dt < 0;
    k_av just above i's own homogeneous bound (its own k_u, R, alpha) does not."""
    ai, aj = WIDE.half_angle, NARROW.half_angle
    pairwise = pair_gain_bound(0.535, 1.0, NARROW.radius, aj, ai)
    own = gain_bound(0.535, 1.0, WIDE.radius, ai)
    assert own < pairwise
    assert _dA_dt(1.001 * pairwise) < 0
    assert _dA_dt(1.001 * own) > 0


# ---------------------------------------------------------------- dataset and figures


def test_dataset_stores_each_agents_values_and_figures_draw_them():
    from anisocov.view.drawing import agent_sectors
    from anisocov.view.montage import coverage_montage_figure

    scn = load_scenario(
        "mixed",
        ["simulation.duration=2", "simulation.snapshot_times=[0, 2]", "simulation.checkpoints=[2]"],
    )
    ds = Simulation(scn, 0).run().dataset
    assert ds["agent_sensing_radius"].dims == ("agent",)
    assert ds["agent_sensing_radius"].values.tolist() == [4.0, 4.0, 9.0, 9.0]
    assert ds["agent_half_angle"].values.tolist() == [WIDE.half_angle] * 2 + [NARROW.half_angle] * 2
    assert ds["agent_k_u"].values.tolist() == [0.535, 0.535, 0.3, 0.3]
    assert ds["agent_group"].values.tolist() == [0, 0, 1, 1]
    radii, _ = agent_sectors(ds)
    assert radii.tolist() == [4.0, 4.0, 9.0, 9.0]
    fig = coverage_montage_figure(ds)
    ax = fig.axes[0]
    px, py = ds["pos_x"].values[0], ds["pos_y"].values[0]
    reach = []
    for line in ax.lines[:-1]:  # the sector outlines; the last line is the markers
        xy = np.asarray(line.get_xydata())
        reach.append(float(np.hypot(xy[:, 0] - xy[0, 0], xy[:, 1] - xy[0, 1]).max()))
        assert np.min(np.hypot(px - xy[0, 0], py - xy[0, 1])) < 1e-9  # apex at an agent
    np.testing.assert_allclose(reach, [4.0, 4.0, 9.0, 9.0], rtol=1e-12)


def test_coverage_limits_per_group_and_the_common_one():
    from anisocov.world.limits import (
        coverage_speed_bound,
        coverage_speed_bounds,
        coverage_turn_bounds,
    )

    scn = load_scenario("mixed")
    speeds = coverage_speed_bounds(scn)
    for k, (fp, k_u) in enumerate(((WIDE, 0.535), (NARROW, 0.3))):
        exact = k_u * 3.0 * sector_gradient_integrals(fp.radius, fp.half_angle)[0]
        assert exact <= speeds[k] < exact * (1 + 1e-5)  # rounded up to 6 digits
    assert coverage_speed_bound(scn) == max(speeds)
    turn = 0.05 * 3.0 * sector_gradient_integrals(WIDE.radius, WIDE.half_angle)[1]
    assert coverage_turn_bounds(scn)[0] == pytest.approx(turn, rel=1e-5)


def test_the_bound_of_a_mixed_team_sums_each_agents_rate_and_is_never_beaten():
    from anisocov.study.bound import bound_for, deposit_rate

    scn = load_scenario("mixed", ["simulation.duration=40"])
    su = build_setup(scn, 0)
    b = bound_for(su)
    # one rate per agent, each that of the agent's own sector sampled on its own (B3)
    sectors = zip(su.team.radius, su.team.half_angle, strict=True)
    own = [deposit_rate(su.grid, Footprint(r, a)) for r, a in sectors]
    assert b.agent_rates == pytest.approx(own, rel=1e-12)
    assert len(set(b.agent_rates)) == 2  # two groups, two different sectors
    ds = Simulation(scn, 0).run().dataset
    frac, t = ds["covered_fraction"].values, ds["time"].values
    lb = np.asarray(b.t_lb(frac))
    assert np.all(t >= lb - 1e-9)
    assert frac[-1] > 0.3  # the check is not vacuous: the run got on
