"""Coverage functionals on the grid, Eqs. (4)-(6), (15), (18), and the sign of the law (19).

References are independent of the library: closed forms, 1-D quadrature of separable fields, and
scipy dblquad in polar coordinates (rho, phi) about the apex, where (with c1 = R^2 - rho^2,
c2 = alpha - phi, c3 = alpha + phi, S = 1/(1/c1 + 1/c2 + 1/c3))

    dS/drho = -2 rho S^2 / c1^2,   dS/dphi = -S^2 (1/c2^2 - 1/c3^2),
    dS/dtheta_i = -dS/dphi,        dS/dx_i cos th + dS/dy_i sin th = -dS/dxi
                                   = -(cos phi dS/drho - sin phi / rho dS/dphi)

(xi = body-frame forward coordinate of the point; moving the agent forward moves the point back).

Error model used for the tolerances (midpoint rule, cell side c):
- integrands continuous across the sector boundary (S, S^2, h(C* - Q) on D): O(c^2);
- integrands that jump by J across a curve of length L (dS/dq_i does: dS/drho jumps by 2R at
  the arc, dS/dtheta_i by 1 at the straight edges): each of the ~ (4/pi) L / c cut cells is off
  by J c^2 u with u ~ uniform(-1/2, 1/2), so the sum has rms J c^{3/2} sqrt(4 L / (12 pi)).
  We assert 3x that rms (`jump_noise`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from anisocov.model.coverage import (
    Grid,
    covered_fraction,
    footprint_integrals,
    global_error,
    h,
    h_prime,
    h_second,
    initial_error,
    local_error,
    rate_error,
    sample_footprint,
)
from anisocov.model.sensing import Footprint, sensing_function, sensing_gradient

R = 6.0
ALPHA = math.pi / 6
FP = Footprint(R, ALPHA)
C_STAR = 1.0
SIDE = 15.0
CELLS = (0.1, 0.05, 0.025)
# apex on a cell corner of all three grids, sector inside D = [0, 15]^2
ALIGNED_POSES = ((3.0, 7.2, 0.3), (11.7, 4.1, 2.6), (7.5, 10.0, -1.2))


def q_smooth(x, y):
    """A smooth coverage field with 0.2 <= Q <= 0.8 (so h' > 0 everywhere)."""
    return 0.5 + 0.3 * np.sin(0.4 * x + 0.2) * np.cos(0.3 * y)


def q_ramp(x, y):
    """Q = 0.08 x: reaches C* = 1 at x = 12.5 (h, h', h'' vanish beyond: a kink in h'')."""
    return 0.08 * np.asarray(x, dtype=float) + 0.0 * np.asarray(y, dtype=float)


def grids():
    return {c: Grid.rectangle(SIDE, SIDE, c) for c in CELLS}


def jump_noise(jump, length, cell):
    """rms midpoint error from an integrand jump `jump` across a curve of length `length`."""
    return jump * cell**1.5 * math.sqrt(4 * length / (12 * math.pi))


# ------------------------------------------------------------------- polar references


def _polar_terms(rho, phi):
    c1, c2, c3 = R * R - rho * rho, ALPHA - phi, ALPHA + phi
    s = 1.0 / (1.0 / c1 + 1.0 / c2 + 1.0 / c3)
    ds_drho = -2.0 * rho * s * s / c1**2
    ds_dphi = -s * s * (1.0 / c2**2 - 1.0 / c3**2)
    along = -(math.cos(phi) * ds_drho - math.sin(phi) / rho * ds_dphi)
    return s, along, -ds_dphi


def polar_integral(pose, kind, qf=q_smooth):
    """Integral over SF_i of the Eq. (18) integrand `kind` (or S), by dblquad in (rho, phi)."""
    x0, y0, th = pose

    def f(rho, phi):
        s, along, dth = _polar_terms(rho, phi)
        x, y = x0 + rho * math.cos(th + phi), y0 + rho * math.sin(th + phi)
        w = C_STAR - float(qf(x, y))
        hp, hpp = 3.0 * max(0.0, w) ** 2, 6.0 * max(0.0, w)
        val = {"S": s, "a0": hpp * s * s, "a1": hp * along, "a2": hp * dth, "hpS": hp * s}[kind]
        return val * rho

    val, err = integrate.dblquad(f, -ALPHA, ALPHA, 0.0, R, epsabs=1e-10, epsrel=1e-10)
    assert err < 1e-7
    return val


def grid_integrals(grid, pose, qf=q_smooth):
    smp = sample_footprint(grid, pose, FP)
    c = grid.centres()
    q = qf(c[..., 0], c[..., 1])[smp.rows, smp.cols]
    a0, a1, a2 = footprint_integrals(q, smp, pose[2], C_STAR, grid.cell_area)
    return {"a0": a0, "a1": a1, "a2": a2, "S": float(smp.s.sum()) * grid.cell_area}, smp, q


def max_hprime_on_arc(pose, qf):
    phi = np.linspace(-ALPHA, ALPHA, 201)
    x = pose[0] + R * np.cos(pose[2] + phi)
    y = pose[1] + R * np.sin(pose[2] + phi)
    return float(np.max(h_prime(C_STAR - qf(x, y))))


# ---------------------------------------------------------------------------- h, Grid


def test_h_functions_closed_form_and_derivatives():
    w = np.linspace(-2, 2, 4001)
    np.testing.assert_allclose(h(w), np.where(w > 0, w**3, 0.0), rtol=1e-14, atol=0)
    np.testing.assert_allclose(h_prime(w), np.where(w > 0, 3 * w**2, 0.0), rtol=1e-14, atol=0)
    np.testing.assert_allclose(h_second(w), np.where(w > 0, 6 * w, 0.0), rtol=1e-14, atol=0)
    assert np.all(h(w[w <= 0]) == 0) and np.all(h_prime(w[w <= 0]) == 0)
    e = 1e-6
    np.testing.assert_allclose((h(w + e) - h(w - e)) / (2 * e), h_prime(w), atol=1e-9)
    ok = np.abs(w) > 1e-3  # h'' has a kink at 0 (FD there gives 3 e / 2)
    fd2 = (h_prime(w + e) - h_prime(w - e)) / (2 * e)
    np.testing.assert_allclose(fd2[ok], h_second(w)[ok], atol=1e-8)


def test_grid_rectangle_geometry_and_validation():
    g = Grid.rectangle(15.0, 10.0, 0.1, x0=-2.0, y0=1.0)
    assert (g.nx, g.ny) == (150, 100)
    assert g.area == pytest.approx(150.0, rel=1e-12)
    assert g.xs[0] == pytest.approx(-1.95) and g.xs[-1] == pytest.approx(12.95)
    assert g.ys[0] == pytest.approx(1.05) and g.ys[-1] == pytest.approx(10.95)
    c = g.centres()
    assert c.shape == (100, 150, 2)
    assert c[3, 7, 0] == pytest.approx(-2.0 + 7.5 * 0.1) and c[3, 7, 1] == pytest.approx(1.35)
    assert initial_error(g, 2.0) == pytest.approx(8 * 150.0)
    with pytest.raises(ValueError, match="cell"):
        Grid.rectangle(15, 15, 0.0)
    with pytest.raises(ValueError, match="multiple"):
        Grid.rectangle(15, 15, 0.7)


def test_grid_obstacle_mask_and_area():
    obstacles = np.array([[5.0, 6.0, 2.0], [14.5, 0.5, 1.5], [10.0, 10.0, 0.75]])
    for cell in CELLS:
        g = Grid.rectangle(SIDE, SIDE, cell, obstacles=obstacles)
        c = g.centres()
        out = np.zeros(c.shape[:2], dtype=bool)
        for cx, cy, rad in obstacles:
            out |= np.hypot(c[..., 0] - cx, c[..., 1] - cy) < rad
        np.testing.assert_array_equal(g.in_domain, ~out)

        # exact area of D: the second obstacle sticks out of D; its part inside D is the
        # circle-square overlap, computed by 1-D quadrature of the chord length
        def chord(x, cx=14.5, cy=0.5, rad=1.5):
            half = math.sqrt(max(0.0, rad * rad - (x - cx) ** 2))
            return max(0.0, min(SIDE, cy + half) - max(0.0, cy - half))

        inside_2 = integrate.quad(chord, 13.0, 15.0, epsabs=1e-12, limit=200)[0]
        exact = SIDE * SIDE - math.pi * 2.0**2 - inside_2 - math.pi * 0.75**2
        # each cell cut by a circle (<= ~ 4/pi * perimeter / cell + 4 of them) is misassigned by
        # at most cell^2: |error| <= (1.3 * perimeter / cell + 12) cell^2
        perimeter = 2 * math.pi * (2.0 + 1.5 + 0.75)
        assert abs(g.area - exact) <= (1.3 * perimeter / cell + 12) * cell * cell
    # finer grid is closer
    errs = [abs(Grid.rectangle(SIDE, SIDE, c, obstacles=obstacles).area - exact) for c in CELLS]
    assert errs[2] < errs[0]


def test_sector_window_contains_every_sector_cell():
    rng = np.random.default_rng(70)
    g = Grid.rectangle(SIDE, SIDE, 0.1, obstacles=np.array([[7.0, 7.0, 1.5]]))
    allc = g.centres().reshape(-1, 2)
    n_poses = 0
    for k in range(300):
        if k < 100:  # near and outside the domain edges
            x, y = rng.uniform(-7, 22, 2)
        else:
            x, y = rng.uniform(0, 15, 2)
        th = rng.uniform(-np.pi, np.pi) if k % 10 else (k // 10 % 4) * np.pi / 2  # axis headings
        pose = np.array([x, y, th])
        s_full = sensing_function(allc, pose, FP).reshape(g.ny, g.nx)
        want = (s_full > 0) & g.in_domain
        rs, cs = g.sector_window(pose, FP)
        win = np.zeros_like(want)
        win[rs, cs] = True
        # no sector cell outside the window (up to cells with S ~ rounding on the boundary)
        assert not np.any(want & ~win & (s_full > 1e-12))
        smp = sample_footprint(g, pose, FP)
        got = np.zeros_like(want)
        got[smp.rows, smp.cols] = True
        off_apex = np.hypot(allc[:, 0] - x, allc[:, 1] - y).reshape(g.ny, g.nx) >= g.cell
        diff = got ^ (want & off_apex)  # the apex disc is left out by design
        assert not np.any(diff & (s_full > 1e-12))
        # the window is the bounding box, not much more
        assert (rs.stop - rs.start) * (cs.stop - cs.start) <= (2 * R / g.cell + 3) ** 2
        if smp.s.size:
            n_poses += 1
            pts = allc[smp.flat]
            np.testing.assert_array_equal(smp.flat, smp.rows * g.nx + smp.cols)
            np.testing.assert_allclose(smp.s, sensing_function(pts, pose, FP), rtol=1e-12)
            np.testing.assert_allclose(
                smp.grad, sensing_gradient(pts, pose, FP), rtol=1e-9, atol=1e-12
            )
            assert np.all(g.in_domain[smp.rows, smp.cols])
    assert n_poses > 200


def test_sample_footprint_outside_domain_is_empty():
    g = Grid.rectangle(SIDE, SIDE, 0.1)
    for pose in ((-10.0, 5.0, np.pi), (30.0, 30.0, 0.0), (5.0, -20.0, -np.pi / 2)):
        smp = sample_footprint(g, np.array(pose), FP)
        assert smp.s.size == 0 and smp.grad.shape == (0, 3)
        assert footprint_integrals(np.zeros(0), smp, pose[2], C_STAR, g.cell_area) == (0, 0, 0)


def test_covered_fraction():
    g = Grid.rectangle(10.0, 10.0, 0.5, obstacles=np.array([[2.5, 2.5, 1.2]]))
    q = np.zeros((g.ny, g.nx))
    assert covered_fraction(q, g, C_STAR) == 0.0
    q[:, : g.nx // 2] = C_STAR  # left half exactly at C* counts as covered
    n_dom = g.in_domain.sum()
    n_left = g.in_domain[:, : g.nx // 2].sum()
    assert covered_fraction(q, g, C_STAR) == pytest.approx(n_left / n_dom)
    assert n_left < g.in_domain[:, g.nx // 2 :].sum()  # the obstacle is on the left
    q_obs = np.zeros_like(q)
    q_obs[~g.in_domain] = 5.0  # coverage inside obstacles is ignored
    assert covered_fraction(q_obs, g, C_STAR) == 0.0
    assert covered_fraction(np.full_like(q, 1.5), g, C_STAR) == 1.0
    assert covered_fraction(np.full_like(q, np.nextafter(C_STAR, 0)), g, C_STAR) == 0.0


# ----------------------------------------------------------------- convergence of E


def test_global_error_converges_smooth_field():
    # E = int (0.5 - 0.3 sin(0.4x + 0.2) cos(0.3y))^3: binomial expansion into separable terms
    ix = [integrate.quad(lambda x, k=k: np.sin(0.4 * x + 0.2) ** k, 0, SIDE)[0] for k in range(4)]
    iy = [integrate.quad(lambda y, k=k: np.cos(0.3 * y) ** k, 0, SIDE)[0] for k in range(4)]
    exact = sum(math.comb(3, k) * 0.5 ** (3 - k) * (-0.3) ** k * ix[k] * iy[k] for k in range(4))
    # midpoint error <= c^2/24 |D| max|lap f|, f = w^3: lap f = 6 w |grad w|^2 + 3 w^2 lap w with
    # w <= 0.8, |grad w| <= 0.3 * 0.5, |lap w| <= 0.3 * 0.25: max|lap f| <= 0.252
    errs = []
    for cell, g in grids().items():
        c = g.centres()
        e = global_error(q_smooth(c[..., 0], c[..., 1]), g, C_STAR)
        errs.append(abs(e - exact))
        assert errs[-1] <= cell**2 / 24 * SIDE**2 * 0.252
    assert errs[1] < errs[0] / 3 and errs[2] < errs[1] / 3  # O(c^2)


def test_global_error_ramp_closed_form():
    # Q = 0.08 x, C* = 1: E = 15 int_0^12.5 (1 - 0.08 x)^3 dx = 15 / (4 * 0.08) = 46.875
    exact = 46.875
    for cell, g in grids().items():
        c = g.centres()
        e = global_error(q_ramp(c[..., 0], c[..., 1]), g, C_STAR)
        # c^2/24 * 15 * int |f''| (= 0.24) plus the kink at x = 12.5 (O(c^3))
        assert abs(e - exact) <= 0.3 * cell**2
    assert global_error(np.full((g.ny, g.nx), 2.0), g, C_STAR) == 0.0
    assert global_error(np.zeros((g.ny, g.nx)), g, C_STAR) == pytest.approx(initial_error(g, 1))


# --------------------------------------------------------- convergence of S, a0, a1, a2


def test_integral_of_sensing_function_over_sector():
    ref = polar_integral((0.0, 0.0, 0.0), "S")
    # S is independent of the field; by symmetry the same for every pose
    errs = {c: [] for c in CELLS}
    rng = np.random.default_rng(71)
    poses = [*ALIGNED_POSES, *[(*rng.uniform(6.5, 8.5, 2), rng.uniform(-3, 3)) for _ in range(3)]]
    for pose in poses:
        for cell, g in grids().items():
            vals, _, _ = grid_integrals(g, pose)
            errs[cell].append(abs(vals["S"] - ref))
            # S is continuous (zero on the boundary, a kink there): O(c^2); K = 0.5 from the
            # perimeter (2R + 2 alpha R = 18.3) times the size of the kink (|grad S| <= 2R)/~200
            assert errs[cell][-1] <= 0.5 * cell**2
    assert max(errs[0.025]) < max(errs[0.1]) / 4
    assert 3.0 < ref < FP.max_sensing * ALPHA * R * R  # below max S times the sector area


@pytest.mark.parametrize("qf", [q_smooth, q_ramp], ids=["smooth", "ramp"])
def test_footprint_integrals_converge_to_polar_quadrature(qf):
    for pose in ALIGNED_POSES[:2]:
        ref = {k: polar_integral(pose, k, qf) for k in ("a0", "a1", "a2")}
        hp_arc = max_hprime_on_arc(pose, qf)
        hp_max = 3 * 0.8**2  # both fields: C* - Q <= 0.8 on the sectors used
        err = {k: [] for k in ref}
        for cell, g in grids().items():
            vals, _, _ = grid_integrals(g, pose, qf)
            for k in ref:
                err[k].append(abs(vals[k] - ref[k]))
            # a0: h'' S^2 is continuous (S^2 vanishes quadratically at the boundary): O(c^2)
            assert err["a0"][-1] <= 0.3 * cell**2
            # a1: dS/drho jumps by 2R at the arc (length 2 alpha R), dS/dtheta-part by <= 1 at
            # the edges; a2: dS/dtheta_i jumps by 1 at the two edges (length 2R)
            tol1 = 3 * jump_noise(2 * R * hp_arc, 2 * ALPHA * R, cell) + 3 * jump_noise(
                hp_max, 2 * R, cell
            )
            assert err["a1"][-1] <= tol1, (cell, err["a1"], tol1)
            assert err["a2"][-1] <= 3 * jump_noise(hp_max, 2 * R, cell), (cell, err["a2"])
        # converging: the finest grid is much closer than the coarsest, or within what the
        # apex disc may leave out on it: an open disc of radius c holds at most 4 centres of
        # a grid of side c, each with |dS/dtheta_i| <= 1 (for a2)
        finest = min(grids())
        apex = {"a0": 1e-4, "a1": 1e-4, "a2": 4 * hp_max * finest**2}
        for k in ref:
            assert err[k][2] < err[k][0] / 2 or err[k][2] < apex[k], (k, err[k])
        # and the references are not trivially small
        assert abs(ref["a0"]) > 0.5 and abs(ref["a2"]) > 0.1


def test_a1_a2_vanish_for_uniform_coverage():
    # Q uniform: a1 = h' int dS/ds, a2 = h' int dS/dtheta_i; moving/turning the sector does not
    # change int S (S = 0 on the boundary, Leibniz), so both are 0 in the continuum.
    rng = np.random.default_rng(72)
    poses = [*ALIGNED_POSES, *[(*rng.uniform(6.5, 8.5, 2), rng.uniform(-3, 3)) for _ in range(5)]]
    hp = float(h_prime(C_STAR - 0.3))
    rel1 = {c: [] for c in CELLS}
    rel2 = {c: [] for c in CELLS}
    for pose in poses:
        for cell, g in grids().items():
            smp = sample_footprint(g, pose, FP)
            q = np.full(smp.s.size, 0.3)
            _, a1, a2 = footprint_integrals(q, smp, pose[2], C_STAR, g.cell_area)
            along = smp.grad[:, 0] * math.cos(pose[2]) + smp.grad[:, 1] * math.sin(pose[2])
            n1 = hp * np.abs(along).sum() * g.cell_area
            n2 = hp * np.abs(smp.grad[:, 2]).sum() * g.cell_area
            assert n1 > 2 and n2 > 10  # the scales are O(1): int |dS/ds| ~ 3, int |dS/dth| ~ 13
            assert abs(a1) <= 3 * jump_noise(2 * R * hp, 2 * ALPHA * R, cell) + 3 * jump_noise(
                hp, 2 * R, cell
            )
            assert abs(a2) <= 3 * jump_noise(hp, 2 * R, cell)
            rel1[cell].append(abs(a1) / n1)
            rel2[cell].append(abs(a2) / n2)
    m1 = [np.mean(rel1[c]) for c in CELLS]
    m2 = [np.mean(rel2[c]) for c in CELLS]
    assert m1[0] > m1[1] > m1[2] and m2[0] > m2[2]
    assert m1[0] < 0.2 and m1[2] < 0.02 and m2[0] < 0.01  # small relative to int h'|dS|


def test_local_and_rate_error_uniform_field():
    # Q uniform 0.3: e_i = h(0.7) |D_i| -> 0.343 alpha R^2, e~_i = -h'(0.7) int S
    int_s = polar_integral((0.0, 0.0, 0.0), "S")
    for cell, g in grids().items():
        smp = sample_footprint(g, ALIGNED_POSES[0], FP)
        q = np.full(smp.s.size, 0.3)
        e = local_error(q, smp, C_STAR, g.cell_area)
        assert e == pytest.approx(0.7**3 * ALPHA * R * R, abs=0.343 * 1.3 * 18.3 * cell)
        et = rate_error(q, smp, C_STAR, g.cell_area)
        assert et < 0
        assert et == pytest.approx(-3 * 0.49 * int_s, abs=1.47 * 0.5 * cell**2)
        assert rate_error(np.full(smp.s.size, 1.0), smp, C_STAR, g.cell_area) == 0.0


def test_bound_33_on_u_cov_holds_and_is_loose():
    # (33): |u_cov| <= k_u 3 C*^2 alpha R^2. Since 0 <= h' <= 3 C*^2 (Q >= 0), it holds iff
    # int_SF |dS/ds| dp <= alpha R^2 (the sector area) - although |dS/ds| is not <= 1 pointwise
    # (it reaches 2R at the arc and grows like 1/d at the apex).
    val, _ = integrate.dblquad(
        lambda rho, phi: abs(_polar_terms(rho, phi)[1]) * rho,
        -ALPHA,
        ALPHA,
        0.0,
        R,
        epsabs=1e-9,
        epsrel=1e-9,
    )
    area = ALPHA * R * R
    assert val <= area
    assert 1.9 < val < 2.1  # ~1.995: (33) is ~9.4x conservative
    # the sharp bound |u_cov| <= k_u 3 C*^2 int |dS/ds| = 3.2 m/s for k_u = 0.535, C* = 1
    assert 0.535 * 3 * val < 3.3
    # pointwise |dS/ds| exceeds 1 near the arc
    assert abs(_polar_terms(R - 1e-9, 0.0)[1]) == pytest.approx(2 * R, rel=1e-6)
    # the grid sum at 0.1 m agrees (jump across the arc: 2R, length 2 alpha R)
    g = Grid.rectangle(SIDE, SIDE, 0.1)
    smp = sample_footprint(g, ALIGNED_POSES[0], FP)
    th = ALIGNED_POSES[0][2]
    along = smp.grad[:, 0] * math.cos(th) + smp.grad[:, 1] * math.sin(th)
    assert np.abs(along).sum() * g.cell_area == pytest.approx(
        val, abs=3 * jump_noise(2 * R, 2 * ALPHA * R, 0.1)
    )


# -------------------------------------------------- the sign erratum of the law (19)


def test_integration_by_parts_a1_a2():
    # S = 0 on the sector boundary, so (polar quadrature, no grid):
    #   a1 = -int S h''(C* - Q) h_i . grad Q dp,  a2 = -int S h''(C* - Q) dQ/dphi dp,
    # with dQ/dphi = [-(y - y_i), x - x_i] . grad Q: the law's gain points up the gradient of Q.
    def grad_q(x, y):
        return (
            0.3 * 0.4 * math.cos(0.4 * x + 0.2) * math.cos(0.3 * y),
            -0.3 * 0.3 * math.sin(0.4 * x + 0.2) * math.sin(0.3 * y),
        )

    for pose in ALIGNED_POSES[:2]:
        x0, y0, th = pose

        def ibp(rho, phi, which, x0=x0, y0=y0, th=th):
            s, _, _ = _polar_terms(rho, phi)
            x, y = x0 + rho * math.cos(th + phi), y0 + rho * math.sin(th + phi)
            gx, gy = grad_q(x, y)
            hpp = 6 * max(0.0, C_STAR - float(q_smooth(x, y)))
            if which == 1:
                dq = math.cos(th) * gx + math.sin(th) * gy
            else:
                dq = -(y - y0) * gx + (x - x0) * gy
            return -s * hpp * dq * rho

        for which, key in ((1, "a1"), (2, "a2")):
            by_parts = integrate.dblquad(
                lambda r, p, w=which: ibp(r, p, w), -ALPHA, ALPHA, 0, R, epsabs=1e-10, epsrel=1e-10
            )[0]
            direct = polar_integral(pose, key)
            assert by_parts == pytest.approx(direct, rel=1e-6, abs=1e-8)


def test_printed_law_19_steers_towards_covered_area():
    # Q rises along the heading (already covered ahead) and counter-clockwise: a1 < 0, a2 < 0,
    # so the printed law u = -k_u a1 > 0, omega = -k_w a2 > 0 moves and turns the footprint
    # towards higher Q, and the coverage rate -e~ = int h' S drops; the ascent form does the
    # opposite. (Simulation evidence for the whole scenario: docs/results.md.)
    g = Grid.rectangle(SIDE, SIDE, 0.05)
    pose = np.array([4.0, 7.5, 0.0])  # heading +x

    def qf(x, y):  # 0.2 at the apex, rising to 0.68 at x = 10 and with y
        return 0.2 + 0.04 * (x - 4.0) + 0.04 * (y - 7.5)

    c = g.centres()
    q_grid = qf(c[..., 0], c[..., 1])

    def state(p):
        smp = sample_footprint(g, p, FP)
        q = q_grid[smp.rows, smp.cols]
        return footprint_integrals(q, smp, p[2], C_STAR, g.cell_area), rate_error(
            q, smp, C_STAR, g.cell_area
        )

    (_, a1, a2), et0 = state(pose)
    assert a1 < 0 and a2 < 0
    k_u, k_w = 0.535, 0.05
    u_printed, w_printed = -k_u * a1, -k_w * a2
    assert u_printed > 0 and w_printed > 0
    # e~ = -int h' S <= 0 is the (negative) rate of change of e_i: closer to 0 = slower coverage.
    # Move 0.5 m / turn 0.1 rad in the printed law's direction and in the ascent direction:
    ds = 0.5 * np.sign(u_printed) * np.array([math.cos(pose[2]), math.sin(pose[2]), 0.0])
    dth = 0.1 * np.sign(w_printed) * np.array([0.0, 0.0, 1.0])
    for d in (ds, dth):
        et_printed = state(pose + d)[1]
        et_ascent = state(pose - d)[1]
        assert et_printed > et0 > et_ascent
    # a1, a2 are the derivatives of int h' S = -e~ along the heading / the turn (Leibniz, S = 0
    # on the boundary): FD of the polar quadrature in the continuum, and the grid's a1, a2 agree
    # with the continuum values to the discretisation noise of the 0.05 m grid
    pose_t = tuple(float(v) for v in pose)
    eps = 1e-3

    def rate(p):
        return polar_integral(p, "hpS", qf)

    fd1 = (rate((pose_t[0] + eps, *pose_t[1:])) - rate((pose_t[0] - eps, *pose_t[1:]))) / (2 * eps)
    fd2 = (rate((*pose_t[:2], eps)) - rate((*pose_t[:2], -eps))) / (2 * eps)
    ref1, ref2 = polar_integral(pose_t, "a1", qf), polar_integral(pose_t, "a2", qf)
    assert fd1 == pytest.approx(ref1, rel=1e-5)
    assert fd2 == pytest.approx(ref2, rel=1e-5)
    assert a1 == pytest.approx(ref1, abs=3 * jump_noise(2 * R * 3 * 0.8**2, 2 * ALPHA * R, 0.05))
    assert a2 == pytest.approx(ref2, abs=3 * jump_noise(3 * 0.8**2, 2 * R, 0.05))


def test_a1_obeys_the_continuous_bound_with_the_apex_next_to_a_cell_centre():
    """The apex disc: dS/dp_i grows like 1/d towards the apex, so a cell centre at eps from
    the apex used to add ~cell^2/eps to a_i1 (|u_cov| 1.15, 7.8, 74 for eps = 1e-2, 1e-3,
    1e-4 m). The continuum obeys |u_cov| <= 3 k_u C*^2 int |dS/ds| (docs/errata.md sec. 8,
    ~3.2 at the paper's gains; the integral by dblquad here, independently of the library).
    With the apex disc left out, the grid integrals obey it too, in both engines, for apexes
    1e-2 ... 1e-6 m from a cell centre at every bearing."""
    from anisocov.sim.engine import NumbaEngine

    l1, err = integrate.dblquad(
        lambda rho, phi: abs(_polar_terms(rho, phi)[1]) * rho, -ALPHA, ALPHA, 0.0, R,
        epsabs=1e-9, epsrel=1e-9,
    )  # fmt: skip
    assert err < 1e-6
    assert l1 == pytest.approx(1.995, abs=2e-3)  # the errata's number
    k_u = 0.535
    bound = 3 * k_u * C_STAR**2 * l1
    g = Grid.rectangle(SIDE, SIDE, 0.1)
    fast = NumbaEngine(g, FP, 1, C_STAR, own=False)
    rng = np.random.default_rng(5)
    checked = 0
    for eps in (1e-6, 1e-4, 1e-3, 1e-2):
        for _ in range(12):
            cx, cy = (int(v) for v in rng.integers(60, 90, 2))
            b = rng.uniform(-math.pi, math.pi)  # where the cell centre lies, seen from the apex
            th = b + rng.uniform(-0.9, 0.9) * ALPHA  # mostly with the centre inside the sector
            x = (cx + 0.5) * g.cell - eps * math.cos(b)
            y = (cy + 0.5) * g.cell - eps * math.sin(b)
            pose = np.array([x, y, th])
            fast.sample(pose[None, :])
            for smp in (sample_footprint(g, pose, FP), fast.sample_of(0)):
                px = g.x0 + (smp.cols + 0.5) * g.cell
                py = g.y0 + (smp.rows + 0.5) * g.cell
                for qf in (q_smooth, q_ramp, None):
                    q = np.zeros(smp.s.size) if qf is None else qf(px, py)
                    _, a1, _ = footprint_integrals(q, smp, th, C_STAR, g.cell_area)
                    assert k_u * abs(a1) <= bound, (eps, qf, k_u * a1)
                    checked += 1
                assert np.hypot(px - x, py - y).min() >= g.cell  # the disc is left out
    assert checked == 4 * 12 * 2 * 3
