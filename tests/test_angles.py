"""Tests of the controlled angles (Östh 2014, Eq. A7-A8)."""
import math

import numpy as np
import pytest

from ahbm_ros.model.angles import included_angle_rad, relative_angle_rad, segment_angle_rad


def test_segment_angle_from_vertical():
    assert segment_angle_rad(0.0, 1.0) == 0.0
    assert segment_angle_rad(1.0, 1.0) == pytest.approx(math.pi / 4)
    assert segment_angle_rad(-1.0, math.sqrt(3.0)) == pytest.approx(-math.pi / 6)
    # forward flexion (segment top moves +x) is positive
    assert segment_angle_rad(0.1, 0.5) > 0.0
    assert segment_angle_rad(1.0, 0.0) == pytest.approx(math.pi / 2)


def test_segment_angle_is_vectorised():
    ux = np.array([0.0, 1.0, -2.0])
    uz = np.array([1.0, 1.0, 2.0])
    np.testing.assert_allclose(segment_angle_rad(ux, uz), [0.0, math.pi / 4, -math.pi / 4])


def test_included_angle():
    assert included_angle_rad(1.0, 0.0, 0.0, 1.0) == pytest.approx(math.pi / 2)
    assert included_angle_rad(0.0, -0.3, 0.0, -0.25) == 0.0
    assert included_angle_rad(1.0, 0.0, -2.0, 0.0) == pytest.approx(math.pi)
    assert included_angle_rad(1.0, 0.0, 1.0, math.sqrt(3.0)) == pytest.approx(math.pi / 3)
    # scale invariant
    assert included_angle_rad(3.0, 0.0, 5.0, 5.0) == pytest.approx(math.pi / 4)


def test_included_angle_clips_rounding():
    # nearly parallel vectors whose cosine rounds above 1 must give 0, not nan
    a = np.array([0.1, 0.3, 1e8])
    out = included_angle_rad(a, 3 * a, a, 3 * a)
    assert np.all(np.isfinite(out))
    np.testing.assert_allclose(out, 0.0, atol=1e-7)
    out = included_angle_rad(a, 3 * a, -a, -3 * a)
    np.testing.assert_allclose(out, math.pi, atol=1e-7)


@pytest.mark.parametrize('y, y0, expected', [
    (0.3, 0.1, 0.2),
    (0.1, 0.3, -0.2),
    (math.pi / 2 - 0.01, -math.pi / 2 + 0.01, -0.02),  # through the atan branch cut
    (-math.pi / 2 + 0.01, math.pi / 2 - 0.01, 0.02),
    (math.pi / 2, 0.0, math.pi / 2),                   # (-pi/2, pi/2]: upper end kept
    (-math.pi / 2, 0.0, math.pi / 2),                  # lower end maps to upper end
])
def test_relative_angle_wraps(y, y0, expected):
    assert relative_angle_rad(y, y0) == pytest.approx(expected, abs=1e-12)


def test_relative_angle_vectorised_range():
    d = np.linspace(-10.0, 10.0, 2001)
    out = relative_angle_rad(d, np.zeros_like(d))
    assert np.all(out > -math.pi / 2) and np.all(out <= math.pi / 2 + 1e-12)
    # same value modulo pi
    np.testing.assert_allclose(np.sin(2 * out), np.sin(2 * d), atol=1e-12)
