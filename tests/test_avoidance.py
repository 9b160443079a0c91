"""Conical avoidance functions, Eqs. (7)-(14), (22), (24)-(33), and the Appendix's gradients.

Values are checked against an independent implementation of the *printed* formulas (bracket form
of Eq. (9), body-frame rotation for the bearing); gradients against central finite differences
at stratified random pairs; the printed Appendix/Theorem-2 expressions are written out here
literally to show where they disagree with the finite differences (see docs/errata.md).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anisocov.model.avoidance import (
    AvoidanceParams,
    facing_bearing,
    gain_bound,
    omega_factor,
    pair_avoidance,
    sigma_derivative,
    sigma_function,
    v_function,
    w_derivative,
    w_function,
)

BIG_R = 6.0
SMALL_R = 3.0
ALPHA = math.pi / 6
BETA = math.pi / 12  # not given in the paper; any 0 < beta < alpha
SQ = math.sqrt(ALPHA * BETA)  # = 0.3702: w > 0 only on beta < |phi| < sqrt(alpha beta)
PARAMS = AvoidanceParams(BIG_R, SMALL_R, ALPHA, BETA)

# Margin from the non-smooth sets (|phi| = beta, sqrt(alpha beta), alpha; d = r, R): far larger
# than the FD step, so no stencil straddles a kink.
MARGIN = 2e-3
REGIONS = {
    "inner": (0.0, BETA - MARGIN),  # |phi| < beta: A = V
    "band": (BETA + MARGIN, SQ - MARGIN),  # beta < |phi| < sqrt(alpha beta): w > 0, 0 < sigma
    "outer": (SQ + MARGIN, ALPHA - MARGIN),  # sqrt(alpha beta) < |phi| < alpha: w = 0, 0 < sigma
}

# Central differences with step h = 1e-6 (m or rad). A, V, sigma are O(1), so rounding costs
# ~ eps |A| / h ~ 2e-10; the truncation error h^2 |A'''| / 6 stays below 1e-7 |A'| with the
# margins above (checked: the worst ratio is reported by the assertion message). Tolerance:
# |num - an| <= 1e-6 max(|an|, GRAD_SCALE); the floor GRAD_SCALE = 1e-2 turns into an absolute
# 1e-8, 50x the rounding error, and only matters where |grad| < 1e-2 (V -> 1 near d = r, or
# V -> 0 near d = R); elsewhere the test is a pure 1e-6 relative one.
FD_H = 1e-6
REL = 1e-6
GRAD_SCALE = 1e-2


# ----------------------------------------------------------------------------- helpers


def ref_pair(p_i, th_i, p_j, rho=0.0, r=SMALL_R, big_r=BIG_R, a=ALPHA, b=BETA):
    """Independent A_ij of Eqs. (7)-(14) with the printed bracket form of (9)."""
    off = p_j - p_i
    dist = np.hypot(off[:, 0], off[:, 1])
    d = dist - rho
    c, s = np.cos(th_i), np.sin(th_i)
    xb = c * off[:, 0] + s * off[:, 1]
    yb = -s * off[:, 0] + c * off[:, 1]
    phi_f = np.arctan2(yb, xb)
    rear = np.abs(phi_f) > np.pi / 2
    phi = np.where(rear, np.arctan2(-yb, -xb), phi_f)  # rear axis: body frame turned by pi
    band = (d > r) & (d < big_r)
    v = np.where(band, ((d**2 - big_r**2) / np.where(band, d**2 - r**2, 1.0)) ** 2, 0.0)
    big_v = 1.0 - np.exp(-v)
    bracket = (a - phi) / (b - phi) + (a + phi) / (b + phi)
    w = np.minimum(0.0, bracket) ** 2
    sensed = (d < big_r) & (np.abs(phi) < a)
    sigma = np.where(sensed, np.clip((np.abs(phi) - b) / (a - b), 0.0, 1.0), 1.0)
    big_w = 1.0 - np.exp(-w)
    big_p = big_v * big_w
    big_a = sigma * big_p + (1.0 - sigma) * big_v
    return {"A": big_a, "V": big_v, "W": big_w, "P": big_p, "sigma": sigma, "v": v, "w": w,
            "phi": phi, "rear": rear, "d": d, "sensed": sensed}  # fmt: skip


def stratified(rng, region, rear, sign, n, rho=0.0, d_range=None):
    """n pairs with j at bearing sign*U(region) in i's forward/rear sector and r < d < R."""
    lo, hi = REGIONS[region]
    phi = sign * rng.uniform(max(lo, 1e-4), hi, n)
    d_lo, d_hi = d_range if d_range else (SMALL_R + MARGIN, BIG_R - MARGIN)
    d = rng.uniform(d_lo, d_hi, n)
    p_i = rng.uniform(-10, 10, size=(n, 2))
    th = rng.uniform(-np.pi, np.pi, n)
    ang = th + phi + (np.pi if rear else 0.0)
    rr = np.broadcast_to(np.asarray(rho, dtype=float), (n,))
    p_j = p_i + ((d + rr) * np.array([np.cos(ang), np.sin(ang)])).T
    return p_i, th, p_j, rr


def all_strata(rng, n, rho=0.0, regions=("inner", "band", "outer")):
    """Concatenation over regions x {forward, rear} x {phi > 0, phi < 0}: n pairs each."""
    combos = [
        (reg, rear, sign) for reg in regions for rear in (False, True) for sign in (1.0, -1.0)
    ]
    rho = np.broadcast_to(np.asarray(rho, dtype=float), (len(combos) * n,))
    parts = [
        stratified(rng, reg, rear, sign, n, rho=rho[k * n : (k + 1) * n])
        for k, (reg, rear, sign) in enumerate(combos)
    ]
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(4))


def count_strata(pa):
    ap = np.abs(pa.phi)
    regs = {
        "inner": ap < BETA,
        "band": (ap > BETA) & (ap < SQ),
        "outer": (ap > SQ) & (ap < ALPHA),
    }
    in_band = (pa.d > SMALL_R) & (pa.d < BIG_R)
    out = {}
    for name, m in regs.items():
        for rear in (False, True):
            for sgn in (1.0, -1.0):
                sel = m & (pa.rear == rear) & (np.sign(pa.phi) == sgn) & in_band
                out[(name, rear, sgn)] = int(np.sum(sel))
    return out


def fd(func, x, h=FD_H):
    """Central differences of func: (K, n) -> (K,) w.r.t. each column of x: (K, n)."""
    cols = []
    for k in range(x.shape[1]):
        e = np.zeros_like(x)
        e[:, k] = h
        cols.append((func(x + e) - func(x - e)) / (2 * h))
    return np.stack(cols, axis=1)


def check_grad(num, an, scale=GRAD_SCALE, rel=REL):
    num = np.atleast_2d(num.T).T if num.ndim == 1 else num
    an = np.atleast_2d(an.T).T if an.ndim == 1 else an
    err = np.linalg.norm(num - an, axis=1)
    bound = rel * np.maximum(np.linalg.norm(an, axis=1), scale)
    ratio = err / bound
    assert np.all(np.isfinite(ratio))
    assert np.max(ratio) <= 1.0, f"worst FD ratio {np.max(ratio):.3g}"


def pa_field(field, th=None, p_j=None, p_i=None, rho=0.0):
    """Field of pair_avoidance as a function of one argument (the others fixed)."""

    def f_pi(x):
        return getattr(pair_avoidance(x, th, p_j, PARAMS, radius_j=rho), field)

    def f_th(x):
        return getattr(pair_avoidance(p_i, x[:, 0], p_j, PARAMS, radius_j=rho), field)

    def f_pj(x):
        return getattr(pair_avoidance(p_i, th, x, PARAMS, radius_j=rho), field)

    return f_pi, f_th, f_pj


def printed_psi(phi, a=ALPHA, b=BETA):
    """Psi_ij as printed: -16 phi (ab - b^2)(ab - phi^2) / ((b - phi)^3 (b + phi)^3)."""
    return -16 * phi * (a * b - b**2) * (a * b - phi**2) / ((b - phi) ** 3 * (b + phi) ** 3)


# ------------------------------------------------------------------------- parameters


def test_params_validation():
    with pytest.raises(ValueError, match="safety_radius"):
        AvoidanceParams(6.0, 6.0, ALPHA, BETA)
    with pytest.raises(ValueError, match="safety_radius"):
        AvoidanceParams(6.0, 0.0, ALPHA, BETA)
    with pytest.raises(ValueError, match="half_angle"):
        AvoidanceParams(6.0, 3.0, 2.0, BETA)
    with pytest.raises(ValueError, match="beta"):
        AvoidanceParams(6.0, 3.0, ALPHA, ALPHA)
    with pytest.raises(ValueError, match="finite"):
        AvoidanceParams(math.nan, 3.0, ALPHA, BETA)


def test_gain_bound_section_vi():
    # 3 k_u alpha (C* R)^2 / cos(alpha) with k_u = 0.535, C* = 1, R = 6, alpha = pi/6:
    # 3 * 0.535 = 1.605; * pi/6 = 0.8403760; * 36 = 30.253536; / cos(pi/6) = 0.8660254 -> 34.934
    by_hand = 3 * 0.535 * (math.pi / 6) * 36 / math.cos(math.pi / 6)
    assert gain_bound(0.535, 1, 6, math.pi / 6) == pytest.approx(by_hand, abs=1e-9)
    assert abs(by_hand - 34.93) < 0.01
    # scaling: linear in k_u, quadratic in C* R
    assert gain_bound(1.07, 1, 6, math.pi / 6) == pytest.approx(2 * by_hand, rel=1e-12)
    assert gain_bound(0.535, 2, 6, math.pi / 6) == pytest.approx(4 * by_hand, rel=1e-12)


# ---------------------------------------------------------------- distance part (7), (8)


def test_v_closed_form_and_support():
    # d = 4: ((16 - 36)/(16 - 9))^2 = (20/7)^2 = 400/49
    assert float(v_function(4.0, BIG_R, SMALL_R)) == pytest.approx(400 / 49, rel=1e-14)
    # d = 5: ((25 - 36)/(25 - 9))^2 = 121/256
    assert float(v_function(5.0, BIG_R, SMALL_R)) == pytest.approx(121 / 256, rel=1e-14)
    d = np.linspace(0, 12, 120001)
    v = v_function(d, BIG_R, SMALL_R)
    band = (d > SMALL_R) & (d < BIG_R)
    assert np.all(v[band] > 0)
    assert np.all(v[~band] == 0)  # d >= R (no interaction) and, as printed, d <= r (pitfall)
    # v blows up as d -> r from above, decreases monotonically to 0 at d = R
    assert float(v_function(SMALL_R + 1e-9, BIG_R, SMALL_R)) > 1e18
    assert np.all(np.diff(v[band]) < 0)


def test_v_pitfall_no_push_inside_safety_radius():
    # As printed, v = 0 (and dv/dp_i = 0) for d < r: an agent already inside r feels nothing.
    p_i = np.array([[0.0, 0.0], [0.0, 0.0]])
    p_j = np.array([[2.0, 0.1], [5.0, 0.1]])
    pa = pair_avoidance(p_i, np.zeros(2), p_j, PARAMS)
    assert pa.V[0] == 0.0 and np.all(pa.dA_dpi[0] == 0.0) and pa.A[0] == 0.0
    assert pa.V[1] > 0.3 and np.linalg.norm(pa.dA_dpi[1]) > 0.5


def test_dV_dpi_vanishes_near_r_and_underflows():
    # dV/dp_i = e^-v dv/dp_i -> 0 as d -> r+ (v ~ (d - r)^-2 beats |dv/dp_i| ~ (d - r)^-3), and
    # in floating point e^-v underflows to 0 once v > ~745, i.e. for r < d < ~3.15 with the
    # Sec. VI values: there sgn(dV/dp_i . h_i) of (22) is 0 and the printed law does nothing.
    # The direction is still available from dv/dp_i = Omega p_ij (e^-v > 0 only scales it).
    d = np.array([5.0, 4.0, 3.5, 3.3, 3.2, 3.1, 3.01])
    p_j = np.stack([d, np.full(d.size, 0.1)], axis=1)
    pa = pair_avoidance(np.zeros((d.size, 2)), np.zeros(d.size), p_j, PARAMS)
    mag = np.hypot(pa.dV_dpi[:, 0], pa.dV_dpi[:, 1])  # (np.linalg.norm squares: underflow)
    assert np.all(np.diff(mag[1:5]) < 0)  # decreasing towards r (below d = 4)
    assert 0 < mag[2] < 1e-20 and mag[3] > 0 and np.all(pa.dV_dpi[-2:] == 0.0)
    assert np.all(pa.V[2:] == 1.0)
    dv = omega_factor(pa.d, BIG_R, SMALL_R)[:, None] * (-p_j)
    assert np.all(np.einsum("ki,ki->k", dv, p_j) > 0)  # still points from i to j


def test_big_v_in_unit_interval():
    d = np.linspace(0, 12, 200001)
    v = v_function(d, BIG_R, SMALL_R)
    big_v = 1 - np.exp(-v)
    pa = pair_avoidance(np.zeros((d.size, 2)), np.zeros(d.size), np.stack([d, 0 * d], 1), PARAMS)
    np.testing.assert_allclose(pa.V, big_v, rtol=1e-13, atol=1e-15)
    assert np.all((pa.V >= 0) & (pa.V <= 1))
    # mathematically V < 1; in floating point 1 - e^-v rounds to 1 once v > ~37
    assert np.all(pa.V[v < 36] < 1)
    assert pa.V[(d > SMALL_R) & (d < SMALL_R + 1e-3)].max() == 1.0


def test_omega_factor_is_derivative_of_v():
    # dv/d(d^2) = Omega / 2, so dv/dd = Omega d
    rng = np.random.default_rng(30)
    d = rng.uniform(SMALL_R + MARGIN, BIG_R - MARGIN, 5000)
    h = 1e-7
    num = (v_function(d + h, BIG_R, SMALL_R) - v_function(d - h, BIG_R, SMALL_R)) / (2 * h)
    an = omega_factor(d, BIG_R, SMALL_R) * d
    check_grad(num[:, None], an[:, None], scale=1e-2)
    outside = np.array([0.0, 1.0, SMALL_R, BIG_R, 7.0])
    assert np.all(omega_factor(outside, BIG_R, SMALL_R) == 0)
    assert np.all(omega_factor(d, BIG_R, SMALL_R) < 0)  # v decreases with d


# ------------------------------------------------------------------ angular part (9)-(12)


def test_bracket_identity():
    # (a - phi)/(b - phi) + (a + phi)/(b + phi) = 2 (a b - phi^2)/(b^2 - phi^2)
    rng = np.random.default_rng(31)
    phi = rng.uniform(-np.pi / 2, np.pi / 2, 100000)
    phi = phi[np.abs(np.abs(phi) - BETA) > 1e-6]
    a, b = ALPHA, BETA
    lhs = (a - phi) / (b - phi) + (a + phi) / (b + phi)
    rhs = 2 * (a * b - phi**2) / (b**2 - phi**2)
    np.testing.assert_allclose(lhs, rhs, rtol=1e-9)


def test_w_positive_exactly_on_beta_sqrt_alpha_beta():
    phi = np.linspace(-np.pi / 2, np.pi / 2, 400001)
    keep = (np.abs(np.abs(phi) - BETA) > 1e-12) & (np.abs(np.abs(phi) - SQ) > 1e-12)
    phi = phi[keep]
    w = w_function(phi, ALPHA, BETA)
    expected_support = (np.abs(phi) > BETA) & (np.abs(phi) < SQ)
    np.testing.assert_array_equal(w > 0, expected_support)
    # the paper's "beta < |phi| < alpha" is false: on sqrt(ab) < |phi| < alpha, w = 0 because the
    # printed bracket is positive there
    outer = (np.abs(phi) > SQ) & (np.abs(phi) < ALPHA)
    assert outer.sum() > 10000
    a, b = ALPHA, BETA
    bracket = (a - phi) / (b - phi) + (a + phi) / (b + phi)
    assert np.all(bracket[outer] > 0)
    assert np.all(w[outer] == 0)
    # the values agree with the printed formula (9)
    np.testing.assert_allclose(w, np.minimum(0, bracket) ** 2, rtol=1e-9, atol=1e-300)
    # w -> infinity as |phi| -> beta from above, and is +inf (W = 1) exactly there
    assert w_function(BETA * (1 + 1e-9), ALPHA, BETA) > 1e15
    assert w_function(BETA, ALPHA, BETA) == np.inf and w_function(-BETA, ALPHA, BETA) == np.inf


def test_w_derivative_matches_fd_and_printed_psi_in_band():
    rng = np.random.default_rng(32)
    phi = rng.uniform(BETA + MARGIN, SQ - MARGIN, 4000) * rng.choice([-1.0, 1.0], 4000)
    h = 1e-8
    num = (w_function(phi + h, ALPHA, BETA) - w_function(phi - h, ALPHA, BETA)) / (2 * h)
    an = w_derivative(phi, ALPHA, BETA)
    check_grad(num[:, None], an[:, None], scale=1.0)
    # the Appendix's Psi is dw/dtheta_i = -dw/dphi (dphi/dtheta_i = -1) on the band
    np.testing.assert_allclose(an, -printed_psi(phi), rtol=1e-12)
    # zero where w = 0 (including the outer region where the printed Psi is not zero)
    out = np.concatenate([rng.uniform(0, BETA - MARGIN, 500), rng.uniform(SQ + MARGIN, 1.5, 500)])
    assert np.all(w_derivative(out, ALPHA, BETA) == 0)
    num_out = (w_function(out + h, ALPHA, BETA) - w_function(out - h, ALPHA, BETA)) / (2 * h)
    assert np.all(num_out == 0)


def test_sigma_closed_form_values():
    a, b = ALPHA, BETA
    for s in (1.0, -1.0):
        assert sigma_function(s * b, a, b) == 0.0
        assert sigma_function(s * (a + b) / 2, a, b) == pytest.approx(0.5, abs=1e-15)
        assert sigma_function(s * a, a, b) == pytest.approx(1.0, abs=1e-15)
        assert sigma_function(s * (b + 0.25 * (a - b)), a, b) == pytest.approx(0.25, abs=1e-15)
        assert sigma_function(s * 1.2, a, b) == 1.0
    assert sigma_function(0.0, a, b) == 0.0


def test_sigma_derivative_matches_fd():
    rng = np.random.default_rng(33)
    phi = np.concatenate(
        [
            rng.uniform(BETA + MARGIN, ALPHA - MARGIN, 2000) * rng.choice([-1.0, 1.0], 2000),
            rng.uniform(-BETA + MARGIN, BETA - MARGIN, 1000),
            rng.uniform(ALPHA + MARGIN, 1.5, 1000) * rng.choice([-1.0, 1.0], 1000),
        ]
    )
    h = 1e-7
    num = (sigma_function(phi + h, ALPHA, BETA) - sigma_function(phi - h, ALPHA, BETA)) / (2 * h)
    check_grad(num[:, None], sigma_derivative(phi, ALPHA, BETA)[:, None], scale=1.0)
    # the slope changes sign with phi: +1/(a - b) for phi > 0 and -1/(a - b) for phi < 0
    mid = (BETA + ALPHA) / 2
    assert sigma_derivative(mid, ALPHA, BETA) == pytest.approx(1 / (ALPHA - BETA))
    assert sigma_derivative(-mid, ALPHA, BETA) == pytest.approx(-1 / (ALPHA - BETA))


# ----------------------------------------------------------------- A_ij, Eqs. (11)-(14)


def test_stratified_sample_covers_every_region():
    rng = np.random.default_rng(40)
    p_i, th, p_j, _ = all_strata(rng, 1000)
    pa = pair_avoidance(p_i, th, p_j, PARAMS)
    counts = count_strata(pa)
    assert len(counts) == 12
    assert all(c >= 1000 for c in counts.values()), counts


def test_pair_values_match_independent_reference():
    rng = np.random.default_rng(41)
    p_i, th, p_j, _ = all_strata(rng, 500)
    # plus arbitrary pairs (any bearing and distance, including out of range)
    n = 5000
    p_i = np.concatenate([p_i, rng.uniform(-10, 10, (n, 2))])
    th = np.concatenate([th, rng.uniform(-np.pi, np.pi, n)])
    p_j = np.concatenate([p_j, p_i[-n:] + rng.uniform(-8, 8, (n, 2))])
    pa = pair_avoidance(p_i, th, p_j, PARAMS)
    ref = ref_pair(p_i, th, p_j)
    for k in ("A", "V", "W", "P", "sigma", "v", "w", "d"):
        np.testing.assert_allclose(getattr(pa, k), ref[k], rtol=1e-9, atol=1e-12, err_msg=k)
    np.testing.assert_allclose(pa.phi, ref["phi"], atol=1e-12)
    np.testing.assert_array_equal(pa.rear, ref["rear"])
    # A = sigma P + (1 - sigma) V, with P = V W (Eqs. (11), (13))
    np.testing.assert_allclose(pa.A, pa.sigma * pa.P + (1 - pa.sigma) * pa.V, atol=1e-15)
    np.testing.assert_allclose(pa.P, pa.V * pa.W, atol=1e-15)


def test_A_equals_V_inside_beta():
    rng = np.random.default_rng(42)
    for rear in (False, True):
        for sign in (1.0, -1.0):
            p_i, th, p_j, _ = stratified(rng, "inner", rear, sign, 2000)
            pa = pair_avoidance(p_i, th, p_j, PARAMS)
            assert np.all(pa.sensed) and np.all(pa.rear == rear)
            assert np.all(pa.sigma == 0)
            np.testing.assert_array_equal(pa.A, pa.V)
            assert np.all(pa.V > 0)


def test_A_zero_outside_detection_area():
    rng = np.random.default_rng(43)
    n = 20000
    p_i = rng.uniform(-10, 10, (n, 2))
    th = rng.uniform(-np.pi, np.pi, n)
    # (a) beyond R, any bearing
    ang = rng.uniform(-np.pi, np.pi, n)
    dist = rng.uniform(BIG_R, 3 * BIG_R, n)
    far = p_i + (dist * np.array([np.cos(ang), np.sin(ang)])).T
    # (b) within R but |phi| >= alpha in both sectors: body bearing in (alpha, pi - alpha)
    phi = rng.uniform(ALPHA + 1e-9, np.pi - ALPHA - 1e-9, n) * rng.choice([-1.0, 1.0], n)
    side = p_i + (rng.uniform(0.01, BIG_R, n) * np.array([np.cos(th + phi), np.sin(th + phi)])).T
    for p_j in (far, side):
        pa = pair_avoidance(p_i, th, p_j, PARAMS)
        assert not np.any(pa.sensed)
        assert np.all(pa.A == 0)
        assert np.all(pa.dA_dpi == 0) and np.all(pa.dA_dthetai == 0)
        np.testing.assert_array_equal(pa.A, ref_pair(p_i, th, p_j)["A"])
    # (c) exactly at d = R (forward and rear axis)
    pa = pair_avoidance(
        np.zeros((2, 2)), np.zeros(2), np.array([[BIG_R, 0.0], [-BIG_R, 0.0]]), PARAMS
    )
    assert np.all(pa.A == 0) and np.all(pa.V == 0)


def test_rear_sector_is_mirror_of_forward():
    rng = np.random.default_rng(44)
    p_i, th, p_j, _ = all_strata(rng, 300)
    fwd = ~pair_avoidance(p_i, th, p_j, PARAMS).rear
    p_i, th, p_j = p_i[fwd], th[fwd], p_j[fwd]
    pa = pair_avoidance(p_i, th, p_j, PARAMS)
    off = p_j - p_i
    # point reflection through p_i (the sector turned by pi): same bearing in the rear sector
    pa_pt = pair_avoidance(p_i, th, p_i - off, PARAMS)
    # mirror about i's body y-axis: (xb, yb) -> (-xb, yb)
    c, s = np.cos(th), np.sin(th)
    xb, yb = c * off[:, 0] + s * off[:, 1], -s * off[:, 0] + c * off[:, 1]
    mir = np.stack([c * -xb - s * yb, s * -xb + c * yb], axis=1)
    pa_mir = pair_avoidance(p_i, th, p_i + mir, PARAMS)
    for other, phi_sign in ((pa_pt, 1.0), (pa_mir, -1.0)):
        assert np.all(other.rear)
        np.testing.assert_array_equal(other.sensed, pa.sensed)
        np.testing.assert_allclose(other.phi, phi_sign * pa.phi, atol=1e-12)
        np.testing.assert_allclose(other.A, pa.A, rtol=1e-9, atol=1e-12)
    assert pa.A.max() > 0.5


def test_facing_bearing_range():
    rng = np.random.default_rng(45)
    off = rng.normal(size=(10000, 2))
    th = rng.uniform(-10, 10, 10000)
    phi, rear = facing_bearing(off, th)
    assert np.all(np.abs(phi) <= np.pi / 2 + 1e-15)
    ang_f = np.arctan2(off[:, 1], off[:, 0]) - th
    back = np.where(rear, phi + np.pi, phi)
    np.testing.assert_allclose(np.cos(back), np.cos(ang_f), atol=1e-12)
    np.testing.assert_allclose(np.sin(back), np.sin(ang_f), atol=1e-12)


# --------------------------------------------------------------------------- gradients


def test_gradients_match_finite_differences_agents():
    rng = np.random.default_rng(50)
    p_i, th, p_j, _ = all_strata(rng, 1000)
    pa = pair_avoidance(p_i, th, p_j, PARAMS)
    assert all(c >= 1000 for c in count_strata(pa).values())
    fa_pi, fa_th, fa_pj = pa_field("A", th=th, p_j=p_j, p_i=p_i)
    check_grad(fd(fa_pi, p_i), pa.dA_dpi)
    check_grad(fd(fa_th, th[:, None])[:, 0][:, None], pa.dA_dthetai[:, None])
    check_grad(fd(fa_pj, p_j), pa.dA_dpj)
    fv_pi, _, _ = pa_field("V", th=th, p_j=p_j, p_i=p_i)
    check_grad(fd(fv_pi, p_i), pa.dV_dpi)
    # H of (32) is dA/dtheta_i
    np.testing.assert_array_equal(pa.H, pa.dA_dthetai)
    # the gradients are not trivially zero (except where e^-v underflows, v > 700, d < ~3.16)
    live = pa.v < 700
    assert live.sum() > 10000
    assert np.all(np.any(pa.dA_dpi != 0, axis=1)[live])


def test_gradient_wrt_theta_j_is_zero_but_not_for_the_reverse_pair():
    # A_ij depends on q_j only through p_j (phi_ij is measured in i's frame): dA_ij/dtheta_j = 0,
    # Eq. (29c). The reverse function A_ji does depend on theta_j, which shows the FD is not blind.
    rng = np.random.default_rng(51)
    p_i, th_i, p_j, _ = all_strata(rng, 200, regions=("band",))
    th_j = rng.uniform(-np.pi, np.pi, p_i.shape[0])

    def a_ij(q_j):
        return ref_pair(p_i, th_i, q_j[:, :2])["A"]

    q_j = np.column_stack([p_j, th_j])
    num = fd(a_ij, q_j)
    assert np.all(num[:, 2] == 0)
    # A_ji (j avoiding i) w.r.t. theta_j: nonzero wherever i is in j's band region
    pa_ji = pair_avoidance(p_j, th_j, p_i, PARAMS)
    fth = pa_field("A", p_i=p_j, p_j=p_i)[1]
    num_ji = fd(fth, th_j[:, None])[:, 0]
    check_grad(num_ji[:, None], pa_ji.dA_dthetai[:, None])
    assert np.any(np.abs(num_ji) > 1e-3)


def test_symmetry_25_numerically():
    # dA_ij/dp_i = -dA_ij/dp_j (25): perturb p_j and compare with -dA/dp_i
    rng = np.random.default_rng(52)
    p_i, th, p_j, _ = all_strata(rng, 1000)
    pa = pair_avoidance(p_i, th, p_j, PARAMS)
    num_pj = fd(pa_field("A", th=th, p_j=p_j, p_i=p_i)[2], p_j)
    check_grad(num_pj, -pa.dA_dpi)
    num_pi = fd(pa_field("A", th=th, p_j=p_j, p_i=p_i)[0], p_i)
    check_grad(num_pi, -num_pj)
    np.testing.assert_array_equal(pa.dA_dpj, -pa.dA_dpi)


def test_gradients_match_finite_differences_obstacles():
    # circular obstacle of radius rho_j: d = |p_ij| - rho_j
    rng = np.random.default_rng(53)
    n = 500
    rho = rng.uniform(0.2, 2.0, 12 * n)
    p_i, th, p_j, rr = all_strata(rng, n, rho=rho)
    pa = pair_avoidance(p_i, th, p_j, PARAMS, radius_j=rr)
    np.testing.assert_allclose(pa.d, np.linalg.norm(p_i - p_j, axis=1) - rr, rtol=1e-12)
    assert all(c >= n for c in count_strata(pa).values())
    fa_pi, fa_th, fa_pj = pa_field("A", th=th, p_j=p_j, p_i=p_i, rho=rr)
    check_grad(fd(fa_pi, p_i), pa.dA_dpi)
    check_grad(fd(fa_th, th[:, None])[:, 0][:, None], pa.dA_dthetai[:, None])
    check_grad(fd(fa_pj, p_j), pa.dA_dpj)
    np.testing.assert_allclose(pa.A, ref_pair(p_i, th, p_j, rho=rr)["A"], rtol=1e-9, atol=1e-12)


def test_per_pair_safety_radius():
    rng = np.random.default_rng(54)
    p_i, th, p_j, _ = all_strata(rng, 200)
    r_pair = rng.uniform(1.0, 2.9, p_i.shape[0])
    pa = pair_avoidance(p_i, th, p_j, PARAMS, safety_radius=r_pair)
    ref = ref_pair(p_i, th, p_j, r=r_pair)
    np.testing.assert_allclose(pa.A, ref["A"], rtol=1e-9, atol=1e-12)

    def f(x):
        return pair_avoidance(x, th, p_j, PARAMS, safety_radius=r_pair).A

    check_grad(fd(f, p_i), pa.dA_dpi)


# --------------------------------------------------------- errata of Sec. IV and Appendix


def test_dV_dpi_points_from_i_to_j():
    # dV/dp_i = e^-v Omega p_ij with Omega < 0 on r < d < R: it points from i towards j, so the
    # printed law (22) u = +k sgn(dV/dp_i . h_i) drives i *into* j.
    rng = np.random.default_rng(60)
    p_i, th, p_j, _ = all_strata(rng, 300)
    pa = pair_avoidance(p_i, th, p_j, PARAMS)
    to_j = p_j - p_i
    # (where v > 700, e^-v underflows and dV/dp_i is exactly 0: see the test above)
    live = pa.v < 700
    assert live.sum() > 3000
    assert np.all(np.einsum("ki,ki->k", pa.dV_dpi, to_j)[live] > 0)
    assert np.all(np.einsum("ki,ki->k", pa.dV_dpi, to_j) >= 0)
    cross = pa.dV_dpi[:, 0] * to_j[:, 1] - pa.dV_dpi[:, 1] * to_j[:, 0]
    np.testing.assert_allclose(cross, 0, atol=1e-12 * np.abs(pa.dV_dpi).max())


def test_printed_avoidance_law_22_increases_V_corrected_decreases():
    # One agent i, one neighbour j ahead of it within R (any bearing in the forward sector).
    rng = np.random.default_rng(61)
    k_av, dt = 1.0, 1e-3
    n_up = 0
    for reg in REGIONS:
        # d >= 3.2 keeps v < 700, where e^-v (hence dV/dp_i) does not underflow
        p_i, th, p_j, _ = stratified(rng, reg, False, 1.0, 200, d_range=(3.2, BIG_R - MARGIN))
        pa = pair_avoidance(p_i, th, p_j, PARAMS)
        h_i = np.stack([np.cos(th), np.sin(th)], axis=1)
        s = np.sign(np.einsum("ki,ki->k", pa.dV_dpi, h_i))
        assert np.all(s > 0)  # j ahead: dV/dp_i has a forward component
        printed = k_av * s  # Eq. (22) as printed
        corrected = -k_av * s
        v_printed = pair_avoidance(p_i + dt * printed[:, None] * h_i, th, p_j, PARAMS).V
        v_corr = pair_avoidance(p_i + dt * corrected[:, None] * h_i, th, p_j, PARAMS).V
        moving = pa.V < 1 - 1e-9  # where V has saturated to 1.0 in floating point it can't rise
        assert np.all(v_printed[moving] > pa.V[moving])
        assert np.all(v_corr[moving] < pa.V[moving])
        n_up += int(moving.sum())
    assert n_up > 300


def test_appendix_dsigma_dtheta_missing_sign():
    # Appendix (30): dsigma/dtheta_i = -1/(alpha - beta). FD of sigma(phi(theta_i)) agrees for
    # phi > 0 and has the opposite sign for phi < 0: the correct value is -sgn(phi)/(alpha - beta).
    rng = np.random.default_rng(62)
    printed = -1.0 / (ALPHA - BETA)
    for sign in (1.0, -1.0):
        for rear in (False, True):
            p_i, th, p_j, _ = stratified(rng, "band", rear, sign, 500)
            p2, t2, q2, _ = stratified(rng, "outer", rear, sign, 500)
            p_i, th, p_j = (
                np.concatenate([p_i, p2]),
                np.concatenate([th, t2]),
                np.concatenate([p_j, q2]),
            )
            f_th = pa_field("sigma", p_i=p_i, p_j=p_j)[1]
            num = fd(f_th, th[:, None])[:, 0]
            np.testing.assert_allclose(num, -sign / (ALPHA - BETA), rtol=1e-6)
            if sign > 0:
                np.testing.assert_allclose(num, printed, rtol=1e-6)
            else:
                assert np.all(np.abs(num - printed) > 1.9 / (ALPHA - BETA))


def test_appendix_dsigma_dpi_missing_sign():
    # Appendix (30): dsigma/dp_i = -dw/dp_i / ((alpha - beta) Psi), with the Appendix's
    # dw/dp_i = [Psi y_ij, -Psi x_ij] / |p_ij|^2. Literally evaluated (Psi != 0 needs
    # |phi| != sqrt(alpha beta)), it matches FD only for phi > 0.
    rng = np.random.default_rng(63)
    for sign in (1.0, -1.0):
        parts = [
            stratified(rng, reg, rear, sign, 400)
            for reg in ("band", "outer")
            for rear in (False, True)
        ]
        p_i, th, p_j = (np.concatenate([p[k] for p in parts]) for k in range(3))
        pa = pair_avoidance(p_i, th, p_j, PARAMS)
        pij = p_i - p_j
        psi = printed_psi(pa.phi)
        dw_dpi = psi[:, None] * np.stack([pij[:, 1], -pij[:, 0]], axis=1) / (pij**2).sum(1)[:, None]
        printed = -dw_dpi / ((ALPHA - BETA) * psi)[:, None]
        num = fd(pa_field("sigma", th=th, p_j=p_j)[0], p_i)
        if sign > 0:
            check_grad(num, printed)
        else:
            check_grad(num, -printed)  # the missing factor sgn(phi) = -1
            assert np.all(np.linalg.norm(num - printed, axis=1) > 0.5 * np.linalg.norm(num, axis=1))


def test_appendix_dw_dq_printed_on_beta_alpha_is_wrong_outside_sqrt_alpha_beta():
    # The Appendix gives dw/dtheta_i = Psi on beta < |phi| < alpha; FD agrees on the band
    # beta < |phi| < sqrt(alpha beta) and gives 0 on sqrt(alpha beta) < |phi| < alpha (w = 0 there)
    rng = np.random.default_rng(64)
    for reg in ("band", "outer"):
        p_i, th, p_j, _ = all_strata(rng, 300, regions=(reg,))
        f_th = pa_field("w", p_i=p_i, p_j=p_j)[1]
        num = fd(f_th, th[:, None], h=1e-8)[:, 0]
        psi = printed_psi(pair_avoidance(p_i, th, p_j, PARAMS).phi)
        if reg == "band":
            check_grad(num[:, None], psi[:, None], scale=1.0, rel=1e-5)
        else:
            assert np.all(num == 0) and np.all(np.abs(psi) > 1e-3)


def g_printed(pa, p_i, p_j, with_ev=False):
    """G_ij of (31)/(32) written literally from the paper (optionally with the e^-v factor)."""
    pij = p_i - p_j
    d2 = (pij**2).sum(1)
    omega = 4 * (BIG_R**2 - SMALL_R**2) * (d2 - BIG_R**2) / (d2 - SMALL_R**2) ** 3
    dv_dpi = omega[:, None] * pij
    psi = printed_psi(pa.phi)
    dw_dpi = psi[:, None] * np.stack([pij[:, 1], -pij[:, 0]], axis=1) / d2[:, None]
    ew, ev, sig = np.exp(-pa.w), np.exp(-pa.v), pa.sigma
    first = -sig * ew * (ev if with_ev else 1.0)
    second = ew * (1 - ev) * (sig + 1 / ((ALPHA - BETA) * psi))
    return first[:, None] * dv_dpi + second[:, None] * dw_dpi


def test_G_is_gradient_of_A_minus_V_and_printed_form_lacks_exp_minus_v():
    rng = np.random.default_rng(65)
    # (a) the code's G = dA/dp_i - dV/dp_i equals FD of (A - V) in every stratum
    p_i, th, p_j, _ = all_strata(rng, 1000)
    pa = pair_avoidance(p_i, th, p_j, PARAMS)

    def a_minus_v(x):
        q = pair_avoidance(x, th, p_j, PARAMS)
        return q.A - q.V

    check_grad(fd(a_minus_v, p_i), pa.G)
    # (b) the printed G (31)-(32) on phi > 0 in the band, where Psi != 0 and sgn(phi) = 1, so only
    # the e^-v factor can differ; choose moderate w (near sqrt(alpha beta)) and v noticeably > 0
    parts = [stratified(rng, "band", rear, 1.0, 1000, d_range=(3.3, 5.0)) for rear in (False, True)]
    p_i, th, p_j = (np.concatenate([p[k] for p in parts]) for k in range(3))
    pa = pair_avoidance(p_i, th, p_j, PARAMS)
    num = fd(a_minus_v, p_i)
    check_grad(num, pa.G)
    check_grad(num, g_printed(pa, p_i, p_j, with_ev=True))  # with e^-v inserted: agrees
    visible = (pa.v > 0.2) & (pa.w < 1.0) & (pa.sigma > 0.05)
    assert visible.sum() > 100
    wrong = g_printed(pa, p_i, p_j)[visible]
    err = np.linalg.norm(num[visible] - wrong, axis=1)
    # the printed form is off by sigma e^-w V |dv/dp_i|: far outside the 1e-6 FD tolerance
    assert np.all(err > 1e-3 * np.linalg.norm(num[visible], axis=1))
    expected_gap = (pa.sigma * np.exp(-pa.w) * pa.V)[visible] * np.linalg.norm(
        (pa.dV_dpi / np.exp(-pa.v)[:, None])[visible], axis=1
    )
    np.testing.assert_allclose(err, expected_gap, rtol=1e-4)


def test_printed_H_missing_sign_for_negative_phi():
    # H_ij = e^-w (1 - e^-v)(sigma Psi + 1/(alpha - beta)) of (32) equals dA/dtheta_i for phi > 0
    # on the band; for phi < 0 the term 1/(alpha - beta) needs sgn(phi).
    rng = np.random.default_rng(66)
    for sign in (1.0, -1.0):
        parts = [stratified(rng, "band", rear, sign, 1000) for rear in (False, True)]
        p_i, th, p_j = (np.concatenate([p[k] for p in parts]) for k in range(3))
        pa = pair_avoidance(p_i, th, p_j, PARAMS)
        num = fd(pa_field("A", p_i=p_i, p_j=p_j)[1], th[:, None])[:, 0]
        ew, big_v = np.exp(-pa.w), pa.V
        printed = ew * big_v * (pa.sigma * printed_psi(pa.phi) + 1 / (ALPHA - BETA))
        fixed = ew * big_v * (pa.sigma * printed_psi(pa.phi) + np.sign(pa.phi) / (ALPHA - BETA))
        check_grad(num[:, None], fixed[:, None])
        check_grad(num[:, None], pa.H[:, None])
        if sign > 0:
            check_grad(num[:, None], printed[:, None])
        else:
            visible = ew * big_v > 1e-3
            assert visible.sum() > 100
            assert np.all(np.abs(num - printed)[visible] > 1e-3)


# -------------------------------------------------------------------------- robustness

coord = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
small = st.floats(min_value=-10, max_value=10, allow_nan=False, allow_infinity=False)
angle = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False, allow_infinity=False)
radius = st.floats(min_value=0, max_value=10, allow_nan=False, allow_infinity=False)

FIELDS = ("d", "phi", "v", "V", "W", "sigma", "P", "A", "dA_dpi", "dA_dthetai", "dA_dpj", "dV_dpi",
          "G", "H")  # fmt: skip


def assert_all_finite(pa):
    for k in FIELDS:
        assert np.all(np.isfinite(getattr(pa, k))), k
    assert not np.any(np.isnan(pa.w))  # w itself is +inf exactly at |phi| = beta (documented)
    assert np.all((pa.A >= 0) & (pa.A <= 1)) and np.all((pa.V >= 0) & (pa.V <= 1))


@settings(max_examples=300, deadline=None)
@given(coord, coord, small, small, angle, radius)
def test_pair_finite_for_finite_input(xi, yi, dx, dy, th, rho):
    p_i = np.array([[xi, yi], [xi, yi], [xi, yi]])
    p_j = np.array([[xi + dx, yi + dy], [xi, yi], [xi + 1e-9 * dx, yi]])
    assert_all_finite(pair_avoidance(p_i, np.full(3, th), p_j, PARAMS, radius_j=rho))


@settings(max_examples=200, deadline=None)
@given(coord, coord, coord, coord, angle)
def test_pair_finite_far_apart(xi, yi, xj, yj, th):
    pa = pair_avoidance(np.array([[xi, yi]]), np.array([th]), np.array([[xj, yj]]), PARAMS)
    assert_all_finite(pa)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # over/underflow of d^2 is expected
@pytest.mark.parametrize(
    "scale", [0.0, 5e-324, 1e-300, 1e-161, 1e-160, 1e-150, 1e150, 1e155, 1e300]
)
def test_pair_finite_at_extreme_scales(scale):
    p_i = np.array([[0.0, 0.0], [scale, scale], [scale, -scale]])
    p_j = np.array([[scale, 0.3 * scale], [-scale, -scale], [scale * (1 + 1e-12), -scale]])
    for rho in (0.0, 1.0):
        assert_all_finite(
            pair_avoidance(p_i, np.array([0.0, 1.0, -2.0]), p_j, PARAMS, radius_j=rho)
        )


def test_pair_finite_on_exact_non_smooth_sets():
    a, b, r, big_r = ALPHA, BETA, SMALL_R, BIG_R
    offsets = np.array(
        [
            [0.0, 0.0],  # coincident agents
            [r, 0.0],  # d = r exactly
            [big_r, 0.0],  # d = R exactly
            [-r, 0.0],  # d = r behind
            [4 * math.cos(b), 4 * math.sin(b)],  # |phi| = beta (to rounding)
            [4 * math.cos(b), -4 * math.sin(b)],
            [4 * math.cos(a), 4 * math.sin(a)],  # |phi| = alpha
            [4 * math.cos(SQ), 4 * math.sin(SQ)],  # |phi| = sqrt(alpha beta)
            [0.0, 4.0],  # |phi| = pi/2 (forward/rear switch)
            [0.0, -4.0],
            [r * (1 + 1e-15), 0.0],
        ]
    )
    k = offsets.shape[0]
    for th in (0.0, b, -b, a, -a, np.pi, np.pi / 2):
        pa = pair_avoidance(np.zeros((k, 2)), np.full(k, th), offsets, PARAMS)
        assert_all_finite(pa)
    # obstacle: i on the obstacle surface (d = 0) and inside it (d < 0)
    pa = pair_avoidance(np.zeros((2, 2)), np.zeros(2), np.array([[2.0, 0.0], [1.0, 0.0]]), PARAMS,
                        radius_j=2.0)  # fmt: skip
    assert_all_finite(pa)
    np.testing.assert_allclose(pa.d, [0.0, -1.0])
    # the functions on exact non-smooth points
    phis = np.array([b, -b, a, -a, SQ, -SQ, 0.0, np.pi / 2])
    assert np.all(np.isfinite(sigma_function(phis, a, b)))
    assert np.all(np.isfinite(sigma_derivative(phis, a, b)))
    assert np.all(np.isfinite(w_derivative(phis, a, b)))
    assert np.all(np.isfinite(v_function(np.array([0.0, r, big_r]), big_r, r)))
    assert np.all(np.isfinite(omega_factor(np.array([0.0, r, big_r]), big_r, r)))
