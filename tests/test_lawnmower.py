"""The `lawnmower` baseline: its swath derivation against a direct quadrature of Eq. (3), the
strip layout, the path geometry, the tracker, the limits, the options, and one agent on an empty
strip covering it when the derivation says it must."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq, minimize_scalar

from anisocov.config.loading import load_scenario
from anisocov.config.sections import ScenarioError
from anisocov.model.dynamics import unicycle_step
from anisocov.model.sensing import Footprint
from anisocov.policies.boustrophedon import (
    Path,
    assign_strips,
    detour,
    line_dose,
    optimal_swath,
    plan_swath,
    pursuit,
    split_strips,
    strip_path,
)
from anisocov.sim.simulation import Simulation

R, ALPHA, C_STAR = 6.0, math.pi / 6, 1.0
FP = Footprint(R, ALPHA)


def s_eq3(x: float, y: float) -> float:
    """Eq. (3) written out independently: S = 1 / (1/c1 + 1/c2 + 1/c3) inside the sector,
    c1 = R^2 - d^2, c2 = alpha - phi, c3 = alpha + phi; 0 outside."""
    phi = math.atan2(y, x)
    c1, c2, c3 = R * R - x * x - y * y, ALPHA - phi, ALPHA + phi
    if c1 <= 0 or c2 <= 0 or c3 <= 0:
        return 0.0
    return 1.0 / (1.0 / c1 + 1.0 / c2 + 1.0 / c3)


def l_quad(y: float, lo: float = 0.0) -> float:
    """int S(x, y) dx over x in (max(lo, |y| cot alpha), sqrt(R^2 - y^2)) by adaptive quadrature."""
    a = max(lo, abs(y) / math.tan(ALPHA))
    b = math.sqrt(R * R - y * y)
    if b <= a:
        return 0.0
    return quad(lambda x: s_eq3(x, y), a, b, epsabs=1e-13, epsrel=1e-11, limit=200)[0]


def test_line_dose_matches_quadrature_of_eq3() -> None:
    ys = np.array([0.0, 0.3, 0.9375, 1.04, 1.5, 2.2, 2.9, -1.2])
    expected = np.array([l_quad(float(y)) for y in ys])
    assert np.allclose(line_dose(ys, FP), expected, rtol=1e-6, atol=1e-9)
    # beyond R sin(alpha) = 3 the line misses the sector
    assert line_dose(np.array([3.0, 4.0]), FP).tolist() == [0.0, 0.0]


def test_optimal_swath_maximises_the_area_rate() -> None:
    # the rate w * v(w) = 2 h L(h) / C* maximised directly with quad (L decreases in |y|, which
    # the samples below confirm, so min_{|y|<=h} L = L(h))
    samples = [l_quad(y) for y in np.linspace(0.0, 2.9, 30)]
    assert all(a > b for a, b in itertools.pairwise(samples))
    res = minimize_scalar(
        lambda h: -2.0 * h * l_quad(h), bounds=(0.1, 2.9), method="bounded",
        options={"xatol": 1e-6},
    )  # fmt: skip
    w, v = optimal_swath(FP, C_STAR, margin=0.0)
    assert w == pytest.approx(2.0 * res.x, abs=2e-4)
    assert v == pytest.approx(l_quad(res.x) / C_STAR, rel=1e-4)
    # the paper's sensor: w* ~ 2.08 m, v* ~ 0.69 m/s, 1.43 m^2/s
    assert w * v == pytest.approx(-res.fun, rel=1e-6)


def test_max_speed_caps_the_speed_and_widens_the_swath() -> None:
    margin = 0.05
    w, v = optimal_swath(FP, C_STAR, margin, max_speed=0.5)
    h = brentq(lambda h: (1 - margin) * l_quad(h) / C_STAR - 0.5, 0.1, 2.9, xtol=1e-10)
    assert v == 0.5
    assert w == pytest.approx(2.0 * h, abs=1e-6)
    # a cap above the optimum's speed changes nothing
    assert optimal_swath(FP, C_STAR, margin, max_speed=5.0) == optimal_swath(FP, C_STAR, margin)


def sweep_time(
    p: int, width: float, length: float, margin: float, wall: float, rate: float
) -> float:
    s = width / p
    v = (1 - margin) * l_quad(s / 2) / C_STAR
    vt = min(v, 0.8 * rate * s / 2)
    return p * (length - 2 * (s / 2 + wall)) / v + (p - 1) * math.pi * (s / 2) / vt


def test_plan_swath_paper_strip() -> None:
    # a 3.75 x 15 m strip of the paper's square (4 agents): P passes of spacing 3.75 / P, the
    # fastest by the sweep-time formula evaluated here with quad
    plan = plan_swath(3.75, 15.0, FP, C_STAR, 0.05, 0.3, None, 2.0)
    times = {p: sweep_time(p, 3.75, 15.0, 0.05, 0.3, 2.0) for p in (2, 3, 4, 5)}
    assert plan.passes == min(times, key=times.__getitem__) == 2
    assert plan.spacing == pytest.approx(1.875)
    assert plan.speed == pytest.approx(0.95 * l_quad(0.9375), rel=1e-6)
    assert plan.turn_radius == pytest.approx(0.9375)
    assert plan.sweep_time == pytest.approx(times[2], rel=1e-6)
    # a slow turn-rate limit keeps the radius and lowers the turn speed to 0.8 omega s/2
    slow = plan_swath(3.75, 15.0, FP, C_STAR, 0.05, 0.3, None, 0.4)
    assert slow.turn_speed == pytest.approx(0.8 * 0.4 * slow.turn_radius)


@pytest.mark.parametrize(
    ("w", "h", "n", "cut", "sep", "side"),
    [
        (15.0, 15.0, 4, "auto", 3.5, 3.75),  # paper: 4 strips 3.75 m wide
        (15.0, 15.0, 8, "auto", 3.5, 3.75),  # crowded: 1.875 m strips too narrow -> 2 x 4 cells
        (20.0, 2.0, 1, "auto", 3.5, 2.0),
        (7.0, 11.0, 5, "y", 0.0, 2.2),
        (12.0, 9.0, 3, "x", 0.0, 4.0),
    ],
)
def test_strips_have_equal_areas_and_tile_the_domain(
    w: float, h: float, n: int, cut: str, sep: float, side: float
) -> None:
    rects = split_strips(w, h, n, cut, sep)
    assert rects.shape == (n, 4)
    areas = (rects[:, 2] - rects[:, 0]) * (rects[:, 3] - rects[:, 1])
    assert np.allclose(areas, w * h / n)
    # every point of a fine lattice of D lies in exactly one rectangle
    gx, gy = np.meshgrid(np.linspace(0.013, w - 0.013, 97), np.linspace(0.017, h - 0.017, 89))
    count = np.zeros(gx.shape, dtype=int)
    for x0, y0, x1, y1 in rects:
        count += (gx >= x0) & (gx < x1) & (gy >= y0) & (gy < y1)
    assert np.all(count == 1)
    sides = np.minimum(rects[:, 2] - rects[:, 0], rects[:, 3] - rects[:, 1])
    assert np.allclose(sides, side)  # the shorter side of every rectangle


def test_strip_path_geometry() -> None:
    plan = plan_swath(3.75, 15.0, FP, C_STAR, 0.05, 0.3, None, 2.0)
    rect = np.array([3.75, 0.0, 7.5, 15.0])
    path, start = strip_path(rect, plan, +1, 0.3)
    pts = path.pts
    # inside the strip, walls kept by the margin
    assert pts[:, 0].min() >= 3.75 - 1e-9 and pts[:, 0].max() <= 7.5 + 1e-9
    assert pts[:, 1].min() >= 0.3 - 1e-9 and pts[:, 1].max() <= 15.0 - 0.3 + 1e-9
    # the two passes at x = 3.75 + 0.9375 and 3.75 + 2.8125, the first upwards from the wall
    assert start == pytest.approx([3.75 + 0.9375, 0.3, math.pi / 2])
    on_pass = np.isclose(pts[:, 0], 4.6875) | np.isclose(pts[:, 0], 6.5625)
    # the rest is the semicircle of radius s/2 around (5.625, 15 - 0.3 - 0.9375)
    arc = pts[~on_pass]
    d = np.hypot(arc[:, 0] - 5.625, arc[:, 1] - (15.0 - 0.3 - 0.9375))
    assert np.allclose(d, 0.9375, atol=1e-9)
    assert arc[:, 1].max() == pytest.approx(15.0 - 0.3, abs=1e-3)
    assert pts[-1] == pytest.approx([6.5625, 0.3])  # the last pass back down to the wall
    assert np.all(np.diff(path.arclen) < 0.021)


def test_assignment_minimises_total_distance() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        agents = rng.uniform(0, 15, (4, 2))
        starts = rng.uniform(0, 15, (4, 2))
        who = assign_strips(agents, starts)
        assert sorted(who.tolist()) == [0, 1, 2, 3]
        cost = np.hypot(*(agents - starts[who]).T).sum()
        best = min(
            np.hypot(*(agents - starts[list(p)]).T).sum() for p in itertools.permutations(range(4))
        )
        assert cost == pytest.approx(best)


def test_detour_stays_outside_inflated_circles_and_in_the_domain() -> None:
    line = np.column_stack([np.full(751, 5.0), np.linspace(0.3, 14.7, 751)])
    circles = np.array([[5.3, 7.0, 2.3], [6.0, 11.0, 1.5]])
    out = detour(line, circles, 15.0, 15.0, 0.3)
    for cx, cy, rad in circles:
        assert np.hypot(out[:, 0] - cx, out[:, 1] - cy).min() >= rad - 1e-9
    assert out[:, 0].min() >= 0.3 and out[:, 0].max() <= 14.7
    assert out[0] == pytest.approx(line[0]) and out[-1] == pytest.approx(line[-1])
    steps = np.hypot(*np.diff(out, axis=0).T)
    assert steps.max() < 0.05  # a continuous path: no jump at the joins


def test_pursuit_converges_onto_a_line() -> None:
    pts = np.column_stack([np.linspace(0.0, 20.0, 1001), np.full(1001, 1.0)])
    path = Path(pts, np.full(1001, 0.7))
    pose = np.array([0.0, 1.4, 0.5])
    idx = 0
    dt = 0.05
    for _ in range(300):  # 15 s
        u, w, idx, _ = pursuit(pose, path, idx, 0.4, 2.0, dt)
        assert abs(w) <= 2.0 and 0 <= u <= 0.7 + 1e-12
        pose = unicycle_step(pose[None, :], np.array([u]), np.array([w]), dt)[0]
    assert abs(pose[1] - 1.0) < 0.01  # on the line (lateral error < 1 cm)
    assert abs(math.remainder(pose[2], 2 * math.pi)) < 0.01  # heading along the track


def strip_scenario(extra: list[str]) -> list[str]:
    return [
        "policy.name=lawnmower", "domain.width=20", "domain.height=2", "agents.count=1",
        "agents.poses=[[0.3, 1.0, 0.0]]", "supervisor.enabled=false", *extra,
    ]  # fmt: skip


def test_one_agent_covers_an_empty_strip_when_the_derivation_says() -> None:
    """One pass along y = 1 of a 20 x 2 m strip (guard on). The derivation: speed
    v = 0.95 L(1)/C* (swath 2 m, one pass); a cell at (X, y) with X >= 0.3 + R has received
    C* once the apex is at X - xi_c, where int_{xi_c}^{chord end} S(xi, y - 1) dxi = C* v, i.e.
    at t = (X - xi_c - 0.3) / v. The loop adds Q after each step, so the first recorded step
    with Q >= C* lies in [t, t + dt) up to the trapezoid's error in time (S has kinks where a
    cell crosses the sector's sides: O(dt^2) per crossing, a dose error ~1e-3, i.e. <= 0.01 s
    at the crossing's S ~ 0.1-0.3 /s); the cell centres are the points themselves. Tolerance:
    the step, widened by 0.2 step on each side."""
    scn = load_scenario("paper", strip_scenario(["simulation.duration=29"]))
    sim = Simulation(scn)
    g = sim.setup.grid
    dt = scn.simulation.dt
    v = 0.95 * l_quad(1.0) / C_STAR
    assert sim.policy.plan.passes == 1
    assert sim.policy.plan.speed == pytest.approx(v, rel=1e-6)
    first = np.full(g.ny * g.nx, np.inf)

    def note(s: Simulation) -> None:
        new = (s.q_total >= C_STAR) & np.isinf(first)
        first[new] = s.step_index * s.dt

    sim.run(progress=note, every=1)
    first = first.reshape(g.ny, g.nx)
    latest = 0.0
    for r in range(g.ny):
        y = float(g.ys[r]) - 1.0
        a, b = abs(y) / math.tan(ALPHA), math.sqrt(R * R - y * y)
        xi_c = brentq(lambda lo, y=y: l_quad(y, lo) - C_STAR * v, a, b, xtol=1e-12)
        for col in range(63, 190, 7):  # X = 6.35 ... 18.95
            t_pred = (float(g.xs[col]) - xi_c - 0.3) / v
            assert -0.2 * dt <= first[r, col] - t_pred < 1.2 * dt
            latest = max(latest, t_pred)
    # the whole band 6.3 <= X <= 19 is covered by the latest predicted instant (+ one step)
    band = first[:, 63:190]
    assert band.max() < latest + 1.2 * dt


def test_policy_respects_the_common_limits() -> None:
    extra = ["policy.max_speed=0.4", "policy.max_turn_rate=0.5", "simulation.duration=40"]
    scn = load_scenario("paper", ["policy.name=lawnmower", *extra])
    sim = Simulation(scn, seed=1)
    seen: list[np.ndarray] = []
    nominal = sim.policy.nominal

    def spy(obs):  # type: ignore[no-untyped-def]
        out = nominal(obs)
        seen.append(out.copy())
        return out

    sim.policy.nominal = spy  # type: ignore[method-assign]
    sim.run()
    out = np.concatenate(seen)
    assert np.abs(out[:, 0]).max() <= 0.4 + 1e-12
    assert np.abs(out[:, 1]).max() <= 0.5 + 1e-12
    assert np.abs(out[:, 0]).max() > 0.3  # it does move
    plan = sim.policy.plan
    assert plan.speed <= 0.4 and plan.turn_speed <= 0.8 * 0.5 * plan.turn_radius + 1e-12


def test_deterministic() -> None:
    scn = load_scenario("obstacles", ["policy.name=lawnmower", "simulation.duration=8"])
    a = Simulation(scn, seed=2).run().dataset
    b = Simulation(scn, seed=2).run().dataset
    for key in ("covered_fraction", "pos_x", "pos_y", "theta", "u", "omega"):
        assert np.array_equal(a[key].values, b[key].values), key
    assert np.abs(a["u"].values).max() > 0.1  # the agents did move


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("bogus", "1", ["bogus", "allowed", "margin", "finish"]),
        ("margn", "0.1", ["margn", "did you mean 'margin'"]),
        ("margin", "1.5", ["policy.lawnmower.margin", "1.5"]),
        ("finish", '"sleep"', ["policy.lawnmower.finish", "mop_up", "idle"]),
    ],
)
def test_bad_options_refused(key: str, value: str, words: list[str]) -> None:
    with pytest.raises(ScenarioError) as err:
        load_scenario("paper", ["policy.name=lawnmower", f"policy.lawnmower.{key}={value}"])
    for word in words:
        assert word in str(err.value)


def test_detour_leaves_and_enters_a_circle_radially() -> None:
    # a path from inside an inflated circle, through it, to a point inside another one
    line = np.column_stack([np.linspace(5.0, 12.0, 351), np.full(351, 5.0)])
    circles = np.array([[5.5, 5.2, 2.0], [12.5, 5.0, 1.5]])
    out = detour(line, circles, 15.0, 15.0, 0.3)
    assert out[0] == pytest.approx(line[0]) and out[-1] == pytest.approx(line[-1])
    d0 = np.hypot(out[:, 0] - 5.5, out[:, 1] - 5.2)
    d1 = np.hypot(out[:, 0] - 12.5, out[:, 1] - 5.0)
    # never deeper in a circle than the end that lies in it
    assert d0.min() >= d0[0] - 1e-9 and d1.min() >= d1[-1] - 1e-9
    # what lies inside a circle is on the radial leg through the end it holds
    for (cx, cy, rad), d, end in ((circles[0], d0, out[0]), (circles[1], d1, out[-1])):
        leg = out[d < rad - 1e-6]
        assert len(leg) > 10
        ang = np.arctan2(leg[:, 1] - cy, leg[:, 0] - cx)
        gap = np.remainder(ang - math.atan2(end[1] - cy, end[0] - cx) + math.pi, 2 * math.pi)
        assert np.allclose(gap, math.pi, atol=1e-9)
    assert np.hypot(*np.diff(out, axis=0).T).max() < 0.05


def test_idle_agent_yields_to_a_perceived_neighbour() -> None:
    from anisocov.model.control import Neighbours
    from anisocov.policies.base import Percept

    scn = load_scenario("paper", ["policy.name=lawnmower", "simulation.duration=1"])
    sim = Simulation(scn, seed=0)
    pol = sim.policy
    poses = np.array([[5.0, 5.0, 0.0], [8.5, 5.0, math.pi], [12.0, 12.0, 0.0], [2, 12, 0.0]])
    obs = sim._observation(np.zeros((4, 3)))
    obs = type(obs)(obs.t, obs.step, poses, obs.integrals, obs.active, obs.memory)
    for st in pol.state:
        st.phase = "idle"
    nominal = np.zeros((4, 2))

    def seen_by_0(x: float) -> Percept:
        z = np.zeros(1)
        neigh = Neighbours(np.array([[x, 5.0]]), np.array([math.pi]), z, z, np.full(1, 3.0))
        return Percept(poses, {0: neigh}, np.zeros(4))

    # r = 3: a neighbour 3.5 m ahead (within r + 1) -> back away at 0.3 m/s, no turn
    u, w, _ = pol.react(obs, nominal, seen_by_0(8.5))
    assert (u[0], w[0]) == (-0.3, 0.0) and u[1] == 0.0
    # 4.5 m away: beyond r + 1, nothing changes; a busy agent never yields
    u, w, _ = pol.react(obs, nominal, seen_by_0(9.5))
    assert u[0] == 0.0
    pol.state[0].phase = "sweep"
    u, w, _ = pol.react(obs, nominal, seen_by_0(8.5))
    assert u[0] == 0.0


def test_paper_team_sweeps_its_strips_and_covers_the_square() -> None:
    # 4 agents, 15 m square: the sweeps plus the mop-up must leave no cell below C* by 100 s
    # (the sweep estimate is ~39 s a strip plus the transit), with no pair ever within r
    scn = load_scenario("paper", ["policy.name=lawnmower", "simulation.duration=100"])
    sim = Simulation(scn, seed=0)
    pol = sim.policy
    assert sorted(pol.strip_of.tolist()) == [0, 1, 2, 3]
    res = sim.run()
    assert res.dataset["covered_fraction"].values[-1] == 1.0
    assert res.summary["steps_below_safety_radius"] == 0
    # every agent's sweep path lies in its own strip, so the strips are swept by their owners
    for i, path in enumerate(pol.sweep_paths):
        x0, y0, x1, y1 = pol.strips[int(pol.strip_of[i])]
        assert np.all((path.pts[:, 0] >= x0) & (path.pts[:, 0] <= x1))
        assert np.all((path.pts[:, 1] >= y0) & (path.pts[:, 1] <= y1))


def test_detour_prefers_the_side_inside_the_strip() -> None:
    # the line passes left of the circle's centre: the shorter arc goes left, out of the strip
    # [3.75, 7.5] (down to x = 5 - 2.3 = 2.7); the longer arc on the right stays inside it
    line = np.column_stack([np.full(701, 4.6), np.linspace(0.3, 14.3, 701)])
    circles = np.array([[5.0, 7.0, 2.3]])
    free = detour(line, circles, 15.0, 15.0, 0.3)
    assert free[:, 0].min() < 3.0
    kept = detour(line, circles, 15.0, 15.0, 0.3, box=np.array([3.75, 0.0, 7.5, 15.0]))
    assert kept[:, 0].min() >= 3.75 - 1e-9 and kept[:, 0].max() == pytest.approx(7.3, abs=0.01)
    assert np.hypot(kept[:, 0] - 5.0, kept[:, 1] - 7.0).min() >= 2.3 - 1e-9
