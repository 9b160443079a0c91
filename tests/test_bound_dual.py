"""The weighted (LP-dual) coverage-time bound (B4) of study.bound_dual (issue 26, item 7).

Expected values come from outside the code under test: the pose condition is checked by the
simulator's own deposit (`coverage.sample_footprint`) at random poses, not by the FFT
correlation; the one-cell certificate against the closed-form peak of Eq. (3) at the apex
disc's edge; the bound against recorded runs of the simulator.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from anisocov import load_scenario
from anisocov.model.coverage import Grid, sample_footprint
from anisocov.model.sensing import Footprint
from anisocov.sim.simulation import Simulation
from anisocov.study.bound import bound_for
from anisocov.study.bound_dual import certify_weights, dual_weights
from anisocov.world.setup import build_setup

FP = Footprint(1.5, math.pi / 6)


@pytest.fixture(scope="module")
def tiny() -> tuple[Grid, object]:
    """A 3 m square (its weights have the square's symmetries: headings in [0, pi/4])."""
    grid = Grid.rectangle(3.0, 3.0, 0.1)
    return grid, dual_weights(grid, FP, 0.99, depth=1.0, max_boxes=3000)


@pytest.fixture(scope="module")
def lopsided() -> tuple[Grid, object]:
    """A 3 m x 2 m rectangle with an off-centre obstacle: no symmetry, every heading."""
    grid = Grid.rectangle(3.0, 2.0, 0.1, obstacles=[[2.0, 1.2, 0.3]])
    return grid, dual_weights(grid, FP, 0.99, depth=1.0, max_boxes=3000)


def _g(grid: Grid, weights: np.ndarray, pose: np.ndarray) -> float:
    """sum_c w_c a S(q, c) by the simulator's deposit rule (apex disc, cells of D)."""
    smp = sample_footprint(grid, pose, FP)
    return float(np.sum(weights[smp.rows, smp.cols] * smp.s) * grid.cell_area)


@pytest.mark.parametrize("case", ["tiny", "lopsided"])
def test_the_pose_condition_holds_at_random_poses_of_the_plane(
    case: str, request: pytest.FixtureRequest
) -> None:
    """g(q) <= rho at 3500 seeded random poses anywhere the footprint can meet D (outside D
    and in the obstacle too), every heading, and rho is not far above the best of them."""
    grid, dw = request.getfixturevalue(case)
    rng = np.random.default_rng(7)
    poses = np.column_stack(
        [
            rng.uniform(-FP.radius, 3.0 + FP.radius, 3000),
            rng.uniform(-FP.radius, 2.0 + FP.radius, 3000),
            rng.uniform(0.0, 2 * math.pi, 3000),
        ]
    )
    # and poses right at the walls, looking along them, where the weights are largest
    edge = np.column_stack(
        [rng.uniform(0, 3, 500), rng.uniform(-0.1, 0.1, 500), rng.normal(0.0, 0.4, 500)]
    )
    g = np.array([_g(grid, dw.weights, p) for p in np.concatenate([poses, edge])])
    cert = dw.certificate
    assert g.max() <= cert.rho
    assert g.max() > cert.rho / 1.4  # the proof is not vacuous: some pose is near rho
    assert cert.attained <= cert.rho


def test_the_weighted_bound_beats_the_uniform_one_on_a_small_square(tiny) -> None:
    """(B4) > (B1) at 99 % on a 3 m square with R = 1.5 m (walls matter there), the wall
    rings weigh more than the interior, and the LP's lattice estimate is >= (B4)."""
    grid, dw = tiny
    n = int(grid.in_domain.sum())
    m = math.ceil(0.99 * n - 1e-6)
    b4 = float(np.sum(dw.sorted_doses(grid, 1.0)[:m]))  # N = 1, C* = 1
    # (B1) with a rate proven for this sector: the one-pose max of the uniform weights
    cert = certify_weights(grid.cell, np.ones((41, 41)), FP, max_boxes=3000)
    b1 = m * grid.cell_area / cert.rho
    assert b4 > b1
    assert dw.lp_time >= b4 * dw.certificate.attained / dw.certificate.rho - 1e-9
    w = dw.weights
    assert w[0, 15] > w[15, 15]  # a wall cell costs more than the centre


def test_one_cell_certificate_matches_the_closed_form_peak() -> None:
    """One cell of weight 1: sup over poses of a S(q, c) is a S at d = h (the apex disc's edge),
    phi = 0: 1 / (1/(R^2 - h^2) + 2/alpha); the certified rho is above it and not vacuous
    (near the apex the bearing of a cell is uncertain over a box, the proof's hardest case),
    and the best pose found does not exceed it."""
    h = 0.1
    w = np.zeros((5, 5))
    w[2, 2] = 1.0
    peak = h * h / (1.0 / (FP.radius**2 - h * h) + 2.0 / FP.half_angle)
    cert = certify_weights(h, w, FP, tol=0.02, max_boxes=4000)
    assert peak <= cert.rho <= 1.3 * peak
    assert cert.attained <= peak * (1 + 1e-12)


def test_bad_weights_are_refused_with_one_message() -> None:
    with pytest.raises(ValueError, match="weights must be a finite"):
        certify_weights(0.1, -np.ones((3, 3)), FP)
    with pytest.raises(ValueError, match="fraction must be in"):
        dual_weights(Grid.rectangle(1.0, 1.0, 0.1), FP, 1.5)


@pytest.mark.parametrize("policy", ["paper", "random"])
def test_no_run_beats_the_weighted_bound(policy: str) -> None:
    """Short runs on the paper's square (0.25 m cells, 2 agents): at every record,
    t >= t_lb_dual(f(t)) >= t_lb(f(t))."""
    sets = ["domain.cell=0.25", "agents.count=2", "simulation.duration=40", f"policy.name={policy}"]
    scn = load_scenario("paper", sets)
    ds = Simulation(scn).run().dataset
    b = bound_for(build_setup(scn), dual=True, dual_boxes=2000)
    assert b.has_dual
    t = ds["time"].values
    f = ds["covered_fraction"].values
    assert f[-1] > 0.2
    lb = b.t_lb_dual(f)
    assert np.all(lb >= b.t_lb(f))
    assert np.all(lb <= t)


class _StubDual:
    """T_lb(f) = 10 f, the weighted bound max(B2, B4) = 12 f (stands in for CoverageBound)."""

    has_dual = True

    def t_lb(self, f: float) -> float:
        return 10.0 * f

    def efficiency(self, f: float, t_f: float) -> float:
        return 10.0 * f / t_f

    def t_lb_dual(self, f: float) -> float:
        return 12.0 * f

    def efficiency_dual(self, f: float, t_f: float) -> float:
        return 12.0 * f / t_f


def test_the_compare_table_gets_eta_against_the_weighted_bound() -> None:
    """add_efficiency adds t_lb_dual / eta_dual from a bound with weights (a never-run has
    eta 0), the policy table its median, compare.md one more column; without weights the
    table and the page are as before."""
    import pandas as pd

    from anisocov.study import compare as cmp
    from anisocov.study.compare_markdown import markdown
    from anisocov.study.compare_table import Limits, add_efficiency, policy_table

    *_, scenarios = cmp.plan_compare("paper", "paper", 2, ["domain.cell=0.5"])
    runs = pd.DataFrame(
        {
            "policy.name": ["paper", "paper"],
            "seed": [0, 1],
            "status": ["ok", "ok"],
            "time_to_0.5": [10.0, 20.0],
            "time_to_0.9": [30.0, np.nan],  # the second run never reached 90 %
            "time_to_0.99": [np.nan, np.nan],
            "t_final": [50.0, 50.0],
            "coverage_fraction": [0.95, 0.85],
        }
    )
    with_dual, _ = add_efficiency(runs, scenarios, lambda setup: _StubDual())
    np.testing.assert_allclose(with_dual["eta_dual_0.9"], [12 * 0.9 / 30, 0.0])
    np.testing.assert_allclose(with_dual["t_lb_dual_0.5"], [6.0, 6.0])
    lim = Limits(1.0, 1.0, "option", "option")
    table = policy_table(with_dual, ["paper"], lim)
    assert table.loc[0, "eta_dual_0.9_median"] == pytest.approx(12 * 0.9 / 60)  # of 0.36, 0
    meta = {
        "scenario": "paper",
        "policies": ["paper"],
        "seeds": [0, 1],
        "overrides": [],
        "account": "2 runs",
        "limits": {"max_speed": 1.0, "max_turn_rate": 1.0},
        "bound": True,
    }
    meta["limits"] |= {"speed_source": "option", "turn_source": "option"}
    page = markdown(table, meta, with_dual).splitlines()
    head = next(line for line in page if line.startswith("| policy |"))
    row = next(line for line in page if line.startswith("| paper |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    names = [c.strip() for c in head.strip("|").split("|")]
    assert len(cells) == len(names)
    assert cells[names.index("η(90 %) vs B4")] == "0.180 (0.090–0.270)"
    plain, _ = add_efficiency(
        runs,
        scenarios,
        lambda setup: type(
            "B",
            (),
            {
                "t_lb": lambda self, f: 10.0 * f,
                "efficiency": lambda self, f, t: 10.0 * f / t,
            },
        )(),
    )
    assert "eta_dual_0.9" not in plain
    plain_page = markdown(policy_table(plain, ["paper"], lim), meta, plain)
    assert "vs B4" not in plain_page


def test_the_bound_command_prints_the_weighted_bound(capsys: pytest.CaptureFixture) -> None:
    """`anisocov bound paper --dual`: the rows of B4 after those of (B2), T_lb dual as
    `bound_for(..., dual=True)` gives it; a bad budget is one line, exit 2."""
    from anisocov.cli import main

    sets = ["--set", "agents.count=2", "--set", "domain.cell=0.25"]
    assert main(["bound", "paper", *sets, "--dual", "--dual-boxes", "2000"]) == 0
    lines = capsys.readouterr().out.splitlines()
    scn = load_scenario("paper", ["agents.count=2", "domain.cell=0.25"])
    b = bound_for(build_setup(scn), dual=True, dual_boxes=2000)
    assert any(line.startswith("| B4 weights: certified rho") for line in lines)
    want = f"| T_lb dual(0.99) | {b.t_lb_dual(0.99):.3f} s (B4: {b.t_lb_weighted(0.99):.3f} s) |"
    assert want in lines
    assert main(["bound", "paper", *sets, "--dual", "--dual-boxes", "0"]) == 2
    assert "--dual-boxes must be an integer >= 1, got 0" in capsys.readouterr().err
