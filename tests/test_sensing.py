"""Anisotropic sensing model, Sec. II, Eqs. (2)-(3): closed forms, gradients, robustness.

Reference values are computed independently of sensing.py: the point is rotated into the body
frame, phi = atan2 of the body-frame vector (not the library's wrap of a difference of angles),
and S = 1 / (1/c1 + 1/c2 + 1/c3) inside the sector.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anisocov.model.geometry import wrap_angle
from anisocov.model.sensing import (
    Footprint,
    body_bearing,
    constraints,
    detection_mask,
    forward_sector_mask,
    rear_sector_mask,
    sector_terms,
    sensing_function,
    sensing_gradient,
)

R = 6.0
ALPHA = math.pi / 6
FP = Footprint(R, ALPHA)


# ----------------------------------------------------------------------------- helpers


def body_polar(points, pose):
    """(rho, phi) of points in the body frame of pose, computed by rotation."""
    dx = points[:, 0] - pose[0]
    dy = points[:, 1] - pose[1]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    xb = c * dx + s * dy
    yb = -s * dx + c * dy
    return np.hypot(xb, yb), np.arctan2(yb, xb)


def ref_sensing(points, pose, big_r=R, alpha=ALPHA):
    """Independent S_i(q_i, p) of Eq. (3)."""
    rho, phi = body_polar(points, pose)
    c1, c2, c3 = big_r**2 - rho**2, alpha - phi, alpha + phi
    inside = (c1 > 0) & (c2 > 0) & (c3 > 0) & (rho > 0)
    out = np.zeros_like(rho)
    out[inside] = 1.0 / (1.0 / c1[inside] + 1.0 / c2[inside] + 1.0 / c3[inside])
    return out


def polar_points(pose, rho, phi):
    """Points at body-frame polar coordinates (rho, phi) of pose (world frame)."""
    ang = pose[2] + phi
    return np.stack([pose[0] + rho * np.cos(ang), pose[1] + rho * np.sin(ang)], axis=1)


def random_pose(rng):
    return np.array([rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-np.pi, np.pi)])


# ------------------------------------------------------------------------- closed forms


def test_footprint_validation():
    with pytest.raises(ValueError, match="radius"):
        Footprint(0.0, 0.5)
    with pytest.raises(ValueError, match="radius"):
        Footprint(math.inf, 0.5)
    with pytest.raises(ValueError, match="half_angle"):
        Footprint(6.0, math.pi / 2)
    with pytest.raises(ValueError, match="half_angle"):
        Footprint(6.0, -0.1)


def test_sensing_matches_independent_formula_inside_and_outside():
    rng = np.random.default_rng(10)
    for _ in range(20):
        pose = random_pose(rng)
        pts = pose[:2] + rng.uniform(-8, 8, size=(500, 2))
        np.testing.assert_allclose(
            sensing_function(pts, pose, FP), ref_sensing(pts, pose), rtol=1e-11, atol=1e-14
        )


def test_hand_value_on_axis():
    # d = 3, phi = 0: c1 = 36 - 9 = 27, c2 = c3 = pi/6, so S = 1/(1/27 + 12/pi).
    pose = np.array([1.0, -2.0, 0.7])
    pt = polar_points(pose, np.array([3.0]), np.array([0.0]))
    assert sensing_function(pt, pose, FP)[0] == pytest.approx(1 / (1 / 27 + 12 / math.pi), 1e-12)


def test_sensing_zero_outside_sector():
    rng = np.random.default_rng(11)
    pose = np.array([2.0, 3.0, 1.0])
    n = 4000
    # beyond the arc (any bearing)
    far = polar_points(pose, rng.uniform(R, 3 * R, n), rng.uniform(-np.pi, np.pi, n))
    # outside the angle (any range)
    ph = rng.uniform(ALPHA, np.pi, n) * rng.choice([-1, 1], n)
    side = polar_points(pose, rng.uniform(0.01, 2 * R, n), ph)
    # margin: the construction rounds phi by ~1e-15, so exclude points within 1e-9 of the edges
    _, ph_side = body_polar(side, pose)
    side = side[np.abs(ph_side) > ALPHA + 1e-9]
    assert side.shape[0] > 3900
    assert np.all(sensing_function(far, pose, FP) == 0.0)
    assert np.all(sensing_function(side, pose, FP) == 0.0)
    # the rear sector (mirror) is never part of the coverage footprint
    rear = polar_points(pose, rng.uniform(0.1, R - 0.1, n), np.pi + rng.uniform(-ALPHA, ALPHA, n))
    assert np.all(sensing_function(rear, pose, FP) == 0.0)


def test_sensing_zero_on_boundary_and_apex():
    pose = np.array([0.0, 0.0, 0.0])
    # apex, arc points at d = R exactly (rows of the form (R cos, R sin) with exact R^2 below)
    pts = np.array([[0.0, 0.0], [R, 0.0], [0.0, 0.0]])
    assert np.all(sensing_function(pts, pose, FP) == 0.0)
    # exactly c2 = 0 or c3 = 0: wherever the library's constraints are <= 0 the value is 0
    rng = np.random.default_rng(12)
    rho = rng.uniform(0.0, R, 5000)
    ph = ALPHA * rng.choice([-1.0, 1.0], 5000)
    edge = polar_points(np.array([1.0, 2.0, 0.4]), rho, ph)
    s = sensing_function(edge, np.array([1.0, 2.0, 0.4]), FP)
    c1, c2, c3, d2, _ = constraints(edge, np.array([1.0, 2.0, 0.4]), FP)
    on = (c1 <= 0) | (c2 <= 0) | (c3 <= 0) | (d2 <= 0)
    assert np.all(s[on] == 0.0)
    # everywhere on the edges S is at most the rounding of phi (|c2| ~ 1e-16): S <= |c_k|
    assert np.max(s) < 1e-12
    # arc: d = R up to rounding
    arc = polar_points(
        np.array([1.0, 2.0, 0.4]), np.full(5000, R), rng.uniform(-ALPHA, ALPHA, 5000)
    )
    assert np.max(sensing_function(arc, np.array([1.0, 2.0, 0.4]), FP)) < 1e-12


def test_sensing_positive_strictly_inside():
    rng = np.random.default_rng(13)
    pose = random_pose(rng)
    rho = rng.uniform(1e-6, R - 1e-6, 20000)
    ph = rng.uniform(-ALPHA + 1e-6, ALPHA - 1e-6, 20000)
    pts = polar_points(pose, rho, ph)
    s = sensing_function(pts, pose, FP)
    assert np.all(s > 0)
    assert np.all(forward_sector_mask(pts, pose, FP))


def test_max_sensing_closed_form():
    # sup S = R^2 alpha / (alpha + 2 R^2) = 36 (pi/6) / (pi/6 + 72) = 18.8496 / 72.5236 = 0.25991
    expected = 36 * (math.pi / 6) / (math.pi / 6 + 72)
    assert FP.max_sensing == pytest.approx(expected, rel=1e-14)
    assert abs(expected - 0.2599) < 5e-5
    # the paper says "approximately 0.2": that is 23% below the true maximum
    assert FP.max_sensing > 0.25
    pose = np.array([3.0, -1.0, 2.0])
    # approached at phi = 0, d -> 0, monotonically (on phi = 0, S = 1/(1/(R^2-d^2) + 2/alpha))
    d = np.array([1.0, 1e-1, 1e-2, 1e-4, 1e-6])
    s = sensing_function(polar_points(pose, d, np.zeros(5)), pose, FP)
    assert np.all(np.diff(s) > 0)
    assert expected - s[-1] < 1e-10
    # never exceeded on a dense polar sample (d down to 1e-8) nor on a Cartesian one
    rho, ph = np.meshgrid(np.geomspace(1e-8, R, 800), np.linspace(-ALPHA, ALPHA, 801))
    dense = polar_points(pose, rho.ravel(), ph.ravel())
    assert np.max(sensing_function(dense, pose, FP)) <= expected * (1 + 1e-14)
    rng = np.random.default_rng(14)
    cart = pose[:2] + rng.uniform(-R, R, size=(200000, 2))
    assert np.max(sensing_function(cart, pose, FP)) <= expected * (1 + 1e-14)


def test_rear_sector_is_mirror_of_forward_sector():
    rng = np.random.default_rng(15)
    pose = np.array([1.5, -0.5, 0.9])
    pts = pose[:2] + rng.uniform(-8, 8, size=(20000, 2))
    rho, ph = body_polar(pts, pose)
    # mirror about the body y-axis: (xb, yb) -> (-xb, yb), i.e. phi -> pi - phi
    mirrored = polar_points(pose, rho, np.pi - ph)
    np.testing.assert_array_equal(
        rear_sector_mask(pts, pose, FP), forward_sector_mask(mirrored, pose, FP)
    )
    # independent membership: rear iff 0 < rho < R and |phi| > pi - alpha
    expected = (rho > 0) & (rho < R) & (np.abs(ph) > np.pi - ALPHA)
    got = rear_sector_mask(pts, pose, FP)
    near_edge = (np.abs(np.abs(ph) - (np.pi - ALPHA)) < 1e-9) | (np.abs(rho - R) < 1e-9)
    np.testing.assert_array_equal(got[~near_edge], expected[~near_edge])
    assert got.sum() > 500
    both = detection_mask(pts, pose, FP)
    np.testing.assert_array_equal(both, got | forward_sector_mask(pts, pose, FP))
    assert not np.any(got & forward_sector_mask(pts, pose, FP))


# ----------------------------------------------------------------------------- gradient

# FD step and tolerance. S <= 0.26 and its derivatives are O(1) (O(1/d) near the apex), so with
# h = 1e-5 the central-difference rounding error is ~ eps |S| / h ~ 6e-12 and the truncation
# error h^2 |S'''| / 6 is < 1e-8 * |grad| for d >= 0.2 and a 0.01 margin from the edges. The floor
# GRAD_SCALE = 1e-3 (times 1e-6 -> absolute 1e-9, > 100x the rounding error) only matters where
# the gradient itself is tiny; typical |dS/dq_i| here is 0.05 to 10.
FD_H = 1e-5
REL = 1e-6
GRAD_SCALE = 1e-3


def fd_pose_gradient(points, pose, func, h=FD_H):
    cols = []
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        cols.append((func(points, pose + e) - func(points, pose - e)) / (2 * h))
    return np.stack(cols, axis=1)


def test_sensing_gradient_matches_finite_differences():
    rng = np.random.default_rng(20)
    n_pos = n_neg = 0
    worst = 0.0
    for _ in range(30):
        pose = random_pose(rng)
        m = 80
        rho = rng.uniform(0.2, R - 0.01, m)
        ph = rng.uniform(0.01, ALPHA - 0.01, m) * np.where(np.arange(m) % 2 == 0, 1.0, -1.0)
        pts = polar_points(pose, rho, ph)
        an = sensing_gradient(pts, pose, FP)
        # FD of the *independent* reference S: checks values and gradient together
        num = fd_pose_gradient(pts, pose, ref_sensing)
        err = np.linalg.norm(num - an, axis=1)
        bound = REL * np.maximum(np.linalg.norm(an, axis=1), GRAD_SCALE)
        worst = max(worst, float(np.max(err / bound)))
        n_pos += int(np.sum(ph > 0))
        n_neg += int(np.sum(ph < 0))
    assert n_pos >= 1000 and n_neg >= 1000
    assert worst <= 1.0, worst


def test_sensing_gradient_zero_outside():
    rng = np.random.default_rng(21)
    pose = random_pose(rng)
    pts = pose[:2] + rng.uniform(-15, 15, size=(20000, 2))
    out = ~forward_sector_mask(pts, pose, FP)
    assert out.sum() > 15000
    assert np.all(sensing_gradient(pts, pose, FP)[out] == 0.0)


def test_sensing_gradient_bounded_including_near_boundary():
    # S/c_k = (1/c_k) / sum_j (1/c_j) lies in [0, 1] and the three sum to 1, so
    # |dS/dtheta_i| = |(S/c2)^2 - (S/c3)^2| <= 1 and, the radial (2 d (S/c1)^2) and tangential
    # (((S/c3)^2 - (S/c2)^2)/d) parts of the position gradient being orthogonal,
    # |dS/dp_i| <= sqrt(4 d^2 + 1/d^2). The gradient is finite everywhere and bounded away from
    # the apex (it grows like 1/d there, where S itself is discontinuous).
    rng = np.random.default_rng(22)
    pose = random_pose(rng)
    n = 50000
    tiny = 10.0 ** rng.uniform(-14, -1, n)
    rho = np.concatenate([rng.uniform(0.01, R, n), R - tiny, rng.uniform(0.01, R, n)])
    ph = np.concatenate(
        [
            rng.uniform(-ALPHA, ALPHA, n),
            rng.uniform(-ALPHA, ALPHA, n),
            (ALPHA - tiny) * rng.choice([-1.0, 1.0], n),
        ]
    )
    pts = polar_points(pose, rho, ph)
    g = sensing_gradient(pts, pose, FP)
    assert np.all(np.isfinite(g))
    d, _ = body_polar(pts, pose)
    assert np.all(np.abs(g[:, 2]) <= 1.0 + 1e-12)
    gp = np.linalg.norm(g[:, :2], axis=1)
    assert np.all(gp <= np.sqrt(4 * d**2 + 1 / d**2) * (1 + 1e-12))
    # closed-form limits at the boundary: near the arc S ~ c1, so |dS/dp_i| -> |dc1/dp_i| = 2R;
    # near the edge phi -> +alpha, S ~ c2 and dS/dtheta_i -> -dc2/dtheta_i... = +1 (and -1 at
    # phi -> -alpha): a jump, since dS/dtheta_i = 0 outside.
    arc = polar_points(pose, np.array([R - 1e-10]), np.array([0.1]))
    assert np.linalg.norm(sensing_gradient(arc, pose, FP)[0, :2]) == pytest.approx(2 * R, 1e-6)
    edge = polar_points(pose, np.array([3.0, 3.0]), np.array([ALPHA - 1e-10, -ALPHA + 1e-10]))
    np.testing.assert_allclose(sensing_gradient(edge, pose, FP)[:, 2], [1.0, -1.0], atol=1e-6)


# -------------------------------------------------------------------------- robustness

coord = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
angle = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(coord, coord, coord, coord, angle)
def test_sensing_finite_for_finite_input(px, py, xi, yi, th):
    pts = np.array([[px, py], [xi, yi], [xi + 1e-9, yi], [xi + 3.0, yi + 1.0]])
    pose = np.array([xi, yi, th])
    s = sensing_function(pts, pose, FP)
    g = sensing_gradient(pts, pose, FP)
    assert np.all(np.isfinite(s)) and np.all(np.isfinite(g))
    assert np.all((s >= 0) & (s <= FP.max_sensing * (1 + 1e-14)))
    assert s[1] == 0.0  # apex


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # overflow of d^2 for 1e200 is expected
@pytest.mark.parametrize("scale", [1e-300, 1e-200, 1e-161, 1e-160, 1e-150, 1e150, 1e200, 1e300])
def test_sensing_finite_at_extreme_scales(scale):
    # offsets of size `scale` from the apex (tiny: d^2 is denormal or underflows; huge: overflows)
    pose = np.array([0.0, 0.0, 0.0])
    pts = scale * np.array([[1.0, 0.0], [1.0, 0.3], [1.0, -0.3], [0.3, 1.0], [-1.0, 0.0]])
    s = sensing_function(pts, pose, FP)
    g = sensing_gradient(pts, pose, FP)
    assert np.all(np.isfinite(s)) and np.all(np.isfinite(g))
    assert np.all((s >= 0) & (s <= FP.max_sensing * (1 + 1e-14)))
    # a huge pose and a point near it
    big = np.array([scale, -scale, 0.0])
    near = np.array([[scale, -scale], [scale * (1 + 1e-15), -scale]])
    assert np.all(np.isfinite(sensing_gradient(near, big, FP)))
    assert np.all(np.isfinite(sensing_function(near, big, FP)))


def test_sensing_finite_on_exact_boundaries():
    pose = np.array([0.0, 0.0, 0.0])
    a = ALPHA
    pts = np.array(
        [
            [0.0, 0.0],  # apex
            [R, 0.0],  # d = R
            [R * math.cos(a), R * math.sin(a)],  # corner
            [2 * math.cos(a), 2 * math.sin(a)],  # |phi| = alpha (to rounding)
            [2 * math.cos(a), -2 * math.sin(a)],
            [-R, 0.0],
            [0.0, R],
        ]
    )
    for th in (0.0, a, -a, np.pi, -np.pi):
        p = np.array([0.0, 0.0, th])
        assert np.all(np.isfinite(sensing_function(pts, p, FP)))
        assert np.all(np.isfinite(sensing_gradient(pts, p, FP)))
    # heading chosen so that phi = +alpha for a point on the x axis
    p = np.array([0.0, 0.0, -a])
    assert sensing_function(np.array([[1.0, 0.0]]), p, FP)[0] < 1e-12
    assert np.all(sensing_function(pts[:2], pose, FP) == 0.0)


# ------------------------------------------------- fused path used by the simulation


def test_body_bearing_matches_wrapped_difference():
    rng = np.random.default_rng(30)
    dx, dy = rng.normal(size=(2, 20000)) * 4
    th = rng.uniform(-20, 20, 20000)
    got = body_bearing(dx, dy, th)
    ref = wrap_angle(np.arctan2(dy, dx) - th)
    diff = np.angle(np.exp(1j * (got - ref)))
    np.testing.assert_allclose(diff, 0, atol=1e-9)
    assert np.all((got >= -np.pi) & (got <= np.pi))


def test_sector_terms_equals_sensing_function_and_gradient():
    rng = np.random.default_rng(31)
    for _ in range(20):
        pose = random_pose(rng)
        pts = pose[:2] + rng.uniform(-8, 8, size=(3000, 2))
        inside, s, g = sector_terms(pts[:, 0] - pose[0], pts[:, 1] - pose[1], pose[2], FP)
        ref_s = sensing_function(pts, pose, FP)
        # membership agrees except, possibly, for points within rounding of the boundary
        mismatch = inside ^ (ref_s > 0)
        assert not np.any(mismatch & (ref_s > 1e-12))
        both = inside & (ref_s > 0)
        sub = both[inside]
        # the two paths compute phi differently (rotation vs wrap of a difference): ~1e-15 rad
        np.testing.assert_allclose(s[sub], ref_s[both], rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(s[sub], ref_sensing(pts[both], pose), rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(
            g[sub], sensing_gradient(pts[both], pose, FP), rtol=1e-9, atol=1e-12
        )
        assert s.shape == (inside.sum(),) and g.shape == (inside.sum(), 3)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("scale", [1e-300, 1e-161, 1e-160, 1e-150, 1e150, 1e300])
def test_sector_terms_finite_at_extreme_scales(scale):
    off = scale * np.array([[1.0, 0.0], [1.0, 0.3], [1.0, -0.3], [0.0, 0.0]])
    inside, s, g = sector_terms(off[:, 0], off[:, 1], 0.0, FP)
    assert np.all(np.isfinite(s)) and np.all(np.isfinite(g))
    assert not inside[3]
