import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wifi_loop_closure.core.alignment import fit_rigid_2d, fit_rigid_2d_unchecked

angles = st.floats(-math.pi + 1e-6, math.pi - 1e-6)
offsets = st.floats(-500.0, 500.0)


def track(seed, n):
    rng = np.random.default_rng(seed)
    return rng.uniform(-30, 30, size=(n, 2))


@settings(max_examples=60, deadline=None)
@given(angles, offsets, offsets, st.integers(0, 10_000), st.integers(3, 40))
def test_recovers_rigid_transform_exactly(theta, tx, ty, seed, n):
    src = track(seed, n)
    c, s = math.cos(theta), math.sin(theta)
    dst = src @ np.array([[c, -s], [s, c]]).T + [tx, ty]
    w = np.random.default_rng(seed + 1).uniform(0.1, 1.0, n)
    fit = fit_rigid_2d(src, dst, w)
    assert math.isclose(math.remainder(fit.angle - theta, 2 * math.pi), 0.0, abs_tol=1e-9)
    assert np.allclose(fit.translation, [tx, ty], atol=1e-7)
    assert fit.residuals.max() < 1e-7


@settings(max_examples=40, deadline=None)
@given(angles, st.integers(0, 10_000), st.integers(3, 30))
def test_independent_of_point_order(theta, seed, n):
    rng = np.random.default_rng(seed)
    src = track(seed, n)
    c, s = math.cos(theta), math.sin(theta)
    dst = src @ np.array([[c, -s], [s, c]]).T + [3.0, -2.0] + rng.normal(0, 0.5, (n, 2))
    w = rng.uniform(0.1, 1.0, n)
    perm = rng.permutation(n)
    a = fit_rigid_2d(src, dst, w)
    b = fit_rigid_2d(src[perm], dst[perm], w[perm])
    assert math.isclose(a.angle, b.angle, abs_tol=1e-9)
    assert np.allclose(a.translation, b.translation, atol=1e-9)
    assert np.allclose(a.residuals[perm], b.residuals, atol=1e-9)


def test_reflection_is_not_returned():
    src = track(5, 10)
    dst = src * [1.0, -1.0]  # a mirror image: the best rotation, not the reflection
    fit = fit_rigid_2d(src, dst)
    r = fit.rotation
    assert np.linalg.det(r) == pytest.approx(1.0)
    assert fit.residuals.max() > 1.0


def test_bad_input():
    with pytest.raises(ValueError):
        fit_rigid_2d(np.zeros((1, 2)), np.zeros((1, 2)))
    with pytest.raises(ValueError):
        fit_rigid_2d(np.zeros((3, 2)), np.zeros((4, 2)))
    with pytest.raises(ValueError):
        fit_rigid_2d(np.zeros((3, 2)), np.zeros((3, 2)), np.zeros(3))


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 30))
def test_unchecked_fit_equals_checked_fit(seed, n):
    # the verification's fast path skips only the input checks: the same numbers, exactly
    rng = np.random.default_rng(seed)
    src, dst, w = rng.normal(size=(n, 2)) * 10, rng.normal(size=(n, 2)) * 10, rng.random(n) + 0.1
    a, b = fit_rigid_2d(src, dst, w), fit_rigid_2d_unchecked(src, dst, w)
    assert a.angle == b.angle
    for x, y in [(a.translation, b.translation), (a.residuals, b.residuals)]:
        assert np.array_equal(x, y)
    assert np.array_equal(a.residuals, np.linalg.norm(a.apply(src) - dst, axis=1))
