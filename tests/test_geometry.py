"""Angles and planar geometry (geometry.py): wrap convention, body-frame bearing, heading."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from anisocov.model.geometry import bearing, heading_vector, wrap_angle

finite_angles = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)


def test_wrap_angle_fixed_points_and_convention():
    # (-pi, pi]: +pi stays, -pi maps to +pi, odd multiples of pi map to +pi.
    vals = np.array([0.0, np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 2 * np.pi, 0.5, -0.5])
    expected = np.array([0.0, np.pi, np.pi, np.pi, np.pi, 0.0, 0.5, -0.5])
    np.testing.assert_allclose(wrap_angle(vals), expected, atol=1e-12)
    assert wrap_angle(np.pi) == np.pi  # exactly, not -pi


@settings(max_examples=300, deadline=None)
@given(finite_angles)
def test_wrap_angle_range_and_congruence(a):
    w = float(wrap_angle(a))
    assert -math.pi < w <= math.pi
    # same angle: a - w is an integer multiple of 2 pi (up to the rounding of a itself)
    k = (a - w) / (2 * math.pi)
    assert abs(k - round(k)) < 1e-9 * max(1.0, abs(a))
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)


def test_bearing_matches_rotation_into_body_frame():
    rng = np.random.default_rng(1)
    dx, dy = rng.normal(size=(2, 2000)) * 5
    heading = rng.uniform(-10, 10, size=2000)
    # independent: rotate the offset by -heading and take the angle of the body-frame vector
    xb = np.cos(heading) * dx + np.sin(heading) * dy
    yb = -np.sin(heading) * dx + np.cos(heading) * dy
    ref = np.arctan2(yb, xb)
    got = bearing(dx, dy, heading)
    diff = np.angle(np.exp(1j * (got - ref)))  # difference modulo 2 pi
    np.testing.assert_allclose(diff, 0.0, atol=1e-9)
    assert np.all((got > -np.pi) & (got <= np.pi))


def test_bearing_at_zero_offset_is_finite():
    b = bearing(0.0, 0.0, 1.25)
    assert np.isfinite(b)
    np.testing.assert_allclose(b, -1.25)


def test_heading_vector_is_unit_and_points_along_theta():
    th = np.linspace(-7, 7, 101)
    h = heading_vector(th)
    assert h.shape == (101, 2)
    np.testing.assert_allclose(np.linalg.norm(h, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.arctan2(h[:, 1], h[:, 0]), wrap_angle(th), atol=1e-12)
