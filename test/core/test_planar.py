"""SE(2) arithmetic and the planar message conventions, by hand."""

import math
from types import SimpleNamespace as Q

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from wifi_loop_closure.core import planar
from wifi_loop_closure.core.types import Pose2


def test_compose_by_hand():
    a = Pose2(1.0, 2.0, math.pi / 2)
    b = Pose2(3.0, 0.0, math.pi / 2)
    c = planar.compose(a, b)  # 3 m ahead of a, which faces +y
    assert (c.x, c.y) == pytest.approx((1.0, 5.0)) and c.yaw == pytest.approx(-math.pi)
    assert planar.wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert planar.wrap_angle(0.25) == 0.25  # exact in range


def test_between_inverts_compose():
    a, b = Pose2(-4.0, 7.5, 2.9), Pose2(0.5, -1.0, -2.8)
    rel = planar.between(a, b)
    back = planar.compose(a, rel)
    assert (back.x, back.y) == pytest.approx((b.x, b.y))
    assert planar.wrap_angle(back.yaw - b.yaw) == pytest.approx(0.0, abs=1e-12)
    ident = planar.compose(a, planar.inverse(a))
    assert (ident.x, ident.y, ident.yaw) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


_coord = st.floats(-1e4, 1e4)
_yaw = st.floats(-10.0, 10.0)


@given(_coord, _coord, _yaw, _coord, _coord, _yaw)
def test_the_float_forms_are_compose_and_inverse_bit_for_bit(ax, ay, ayaw, bx, by, byaw):
    a, b = Pose2(ax, ay, ayaw), Pose2(bx, by, byaw)
    c, i = planar.compose(a, b), planar.inverse(a)
    assert planar.compose_floats((ax, ay, ayaw), (bx, by, byaw)) == (c.x, c.y, c.yaw)
    assert planar.inverse_floats((ax, ay, ayaw)) == (i.x, i.y, i.yaw)


def test_yaw_from_quaternion():
    x, y, z, w = planar.quaternion_xyzw_from_yaw(0.7)
    assert planar.yaw_from_quaternion(Q(x=x, y=y, z=z, w=w)) == pytest.approx(0.7)
    assert planar.yaw_from_quaternion(Q(x=0, y=0, z=2 * z, w=2 * w)) == pytest.approx(0.7)
    assert math.isnan(planar.yaw_from_quaternion(Q(x=0, y=0, z=0, w=0)))
    assert math.isnan(planar.yaw_from_quaternion(Q(x=0, y=0, z=math.nan, w=1)))


def test_covariance_layout():
    cov = np.arange(9.0).reshape(3, 3)
    c6 = planar.covariance6_from_3(cov).reshape(6, 6)
    assert c6[0, 5] == 2.0 and c6[5, 0] == 6.0 and c6[5, 5] == 8.0 and c6[1, 1] == 4.0
    assert [c6[k, k] for k in (2, 3, 4)] == [planar.UNCONSTRAINED_VARIANCE] * 3
    np.testing.assert_array_equal(planar.covariance3_from_6(c6.ravel()), cov)
    with pytest.raises(ValueError, match="3x3"):
        planar.covariance6_from_3(np.eye(2))


def test_stamps_split_and_join_exactly():
    ns = 1_700_000_123_456_789_012
    sec, nsec = planar.sec_nsec_from_ns(ns)
    assert (sec, nsec) == (1_700_000_123, 456_789_012)
    # float seconds near 1.7e9 resolve ~0.24 us: the round trip is exact to that
    assert abs(planar.ns_from_seconds(planar.seconds_from_sec_nsec(sec, nsec)) - ns) < 500
