"""Closed-form weighted 2D rigid fit (Kabsch/Umeyama; in 2D the SVD reduces to one atan2),
safe against reflections."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RigidFit:
    """dst ~= R(angle) @ src + translation."""

    angle: float
    translation: np.ndarray  # (2,)
    residuals: np.ndarray  # (n,) distances |T(src_a) - dst_a|
    src_centroid: np.ndarray  # weighted centroids, used for the covariance
    dst_centroid: np.ndarray

    @property
    def rotation(self) -> np.ndarray:
        c, s = math.cos(self.angle), math.sin(self.angle)
        return np.array([[c, -s], [s, c]])

    def apply(self, pts: np.ndarray) -> np.ndarray:
        moved: np.ndarray = np.asarray(pts, dtype=float) @ self.rotation.T + self.translation
        return moved


def fit_rigid_2d(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None) -> RigidFit:
    """Weighted least-squares rotation + translation taking src onto dst.

    Raises ValueError for fewer than 2 points, mismatched shapes or non-positive total weight.
    """
    src = np.asarray(src, dtype=float)
    dst = np.asarray(dst, dtype=float)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 2:
        raise ValueError(f"need two (n, 2) arrays, got {src.shape} and {dst.shape}")
    n = len(src)
    if n < 2:
        raise ValueError("a rigid fit needs at least 2 point pairs")
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError("weights must be n finite non-negative values with a positive sum")
    return fit_rigid_2d_unchecked(src, dst, w)


def fit_rigid_2d_unchecked(src: np.ndarray, dst: np.ndarray, w: np.ndarray) -> RigidFit:
    """`fit_rigid_2d` for inputs known to be valid: float (n, 2) arrays, n >= 2, weights
    (n,) finite, non-negative, with a positive sum. The verification's refit loop calls it
    many times per candidate, where the checks cost as much as the fit."""
    w = w / w.sum()
    cs = w @ src
    cd = w @ dst
    a = (src - cs) * w[:, None]
    b = dst - cd
    # In 2D the SVD solution is closed form: the angle maximising sum w <R a, b> is
    # atan2(sum w a x b, sum w a . b); a rotation by construction, never a reflection.
    angle = math.atan2(
        float(a[:, 0] @ b[:, 1] - a[:, 1] @ b[:, 0]), float(a[:, 0] @ b[:, 0] + a[:, 1] @ b[:, 1])
    )
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    t = cd - rot @ cs
    d = src @ rot.T + t - dst
    res = np.sqrt((d * d).sum(axis=1))  # np.linalg.norm(d, axis=1), without its overhead
    return RigidFit(angle, t, res, cs, cd)
