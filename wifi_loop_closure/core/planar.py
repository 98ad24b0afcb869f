"""SE(2) arithmetic and the ROS conventions for planar poses, stamps and covariances.

One place for what the bag layer (rosbags messages) and the nodes (rclpy messages) both need,
so a pose read from a bag and the same pose received over DDS give the same floats. Message
arguments are duck-typed: rosbags and rclpy messages share their field names.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .types import Pose2

# Variance (m^2, rad^2) written for z, roll and pitch of a planar constraint: "free".
UNCONSTRAINED_VARIANCE = 1.0e6
# Indices of x, y, yaw in a row-major 6x6 (x, y, z, roll, pitch, yaw) covariance.
PLANAR_AXES = (0, 1, 5)
_FREE_AXES = (2, 3, 4)


# --- SE(2) ------------------------------------------------------------------------------------
def wrap_angle(a: float) -> float:
    """Angle in [-pi, pi); exact for angles already in range."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def compose(a: Pose2, b: Pose2) -> Pose2:
    """a ∘ b: pose b given in frame a, expressed in a's parent frame."""
    c, s = math.cos(a.yaw), math.sin(a.yaw)
    return Pose2(a.x + c * b.x - s * b.y, a.y + s * b.x + c * b.y, wrap_angle(a.yaw + b.yaw))


def inverse(a: Pose2) -> Pose2:
    c, s = math.cos(a.yaw), math.sin(a.yaw)
    return Pose2(-c * a.x - s * a.y, s * a.x - c * a.y, wrap_angle(-a.yaw))


def compose_floats(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float]:
    """`compose` on (x, y, yaw) floats: the same operations without Pose2 or array overhead,
    for the verifier's and NMS's inner loops."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2]))


def inverse_floats(a: Sequence[float]) -> tuple[float, float, float]:
    """`inverse` on (x, y, yaw) floats."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (-c * a[0] - s * a[1], s * a[0] - c * a[1], wrap_angle(-a[2]))


def between(a: Pose2, b: Pose2) -> Pose2:
    """Pose of b in the frame of a."""
    return compose(inverse(a), b)


# --- quaternions --------------------------------------------------------------------------------
def yaw_from_quaternion(q: Any) -> float:
    """Yaw (rotation about z) of a possibly non-planar, possibly unnormalised quaternion;
    NaN when it is zero or not finite (callers skip such poses and count them)."""
    return yaw_from_xyzw(float(q.x), float(q.y), float(q.z), float(q.w))


def yaw_from_xyzw(x: float, y: float, z: float, w: float) -> float:
    """`yaw_from_quaternion` of the quaternion (x, y, z, w) given as floats."""
    n2 = x * x + y * y + z * z + w * w
    if not math.isfinite(n2) or n2 < 1e-12:
        return math.nan
    if abs(n2 - 1.0) > 1e-9:
        n = math.sqrt(n2)
        x, y, z, w = x / n, y / n, z / n, w / n
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_xyzw_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


# --- covariances ---------------------------------------------------------------------------------
def covariance6_from_3(cov3: np.ndarray) -> np.ndarray:
    """36 row-major floats over (x, y, z, roll, pitch, yaw): the 3x3 over (x, y, yaw) in rows
    and columns 0, 1, 5; z, roll, pitch free (UNCONSTRAINED_VARIANCE, no cross terms)."""
    c = np.asarray(cov3, dtype=float)
    if c.shape != (3, 3):
        raise ValueError(f"planar covariance must be 3x3, got shape {c.shape}")
    out = np.zeros((6, 6))
    out[np.ix_(PLANAR_AXES, PLANAR_AXES)] = c
    out[_FREE_AXES, _FREE_AXES] = UNCONSTRAINED_VARIANCE
    return out.reshape(36)


def covariance3_from_6(cov36: Sequence[float]) -> np.ndarray:
    c = np.asarray(cov36, dtype=float)
    if c.size != 36:
        raise ValueError(f"covariance must have 36 entries, got {c.size}")
    return c.reshape(6, 6)[np.ix_(PLANAR_AXES, PLANAR_AXES)].copy()


# --- stamps --------------------------------------------------------------------------------------
def sec_nsec_from_ns(stamp_ns: int) -> tuple[int, int]:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return sec, nsec


def seconds_from_sec_nsec(sec: int, nanosec: int) -> float:
    """The one float-seconds formula, so bag, direct loaders and nodes agree bit for bit."""
    return float(sec) + float(nanosec) * 1e-9


def seconds_from_ns(stamp_ns: int) -> float:
    return seconds_from_sec_nsec(*sec_nsec_from_ns(stamp_ns))


def ns_from_seconds(stamp_s: float) -> int:
    return int(round(stamp_s * 1e9))
