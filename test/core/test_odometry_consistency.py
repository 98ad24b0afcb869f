"""OdometryConsistency: innovation covariances from prefix sums, and the odometry scale."""

from __future__ import annotations

import math

import numpy as np

from wifi_loop_closure.core.odometry_consistency import (
    Innovation,
    OdometryConsistency,
    chi2_2dof_quantile,
    odometry_sigmas,
)
from wifi_loop_closure.core.params import BackendParams
from wifi_loop_closure.core.types import LoopClosure, Pose2
from wifi_loop_closure.core.verification import compose

PARAMS = BackendParams()


def wandering_path(n: int, seed: int = 0) -> np.ndarray:
    """(n, 3) odometry poses: 2 m steps with random turns."""
    rng = np.random.default_rng(seed)
    poses = [np.zeros(3)]
    for _ in range(n - 1):
        step = np.array([2.0, 0.0, rng.normal(0.0, 0.4)])
        poses.append(compose(poses[-1], step))
    return np.array(poses)


def fed(poses: np.ndarray) -> OdometryConsistency:
    oc = OdometryConsistency(PARAMS)
    for k, p in enumerate(poses):
        oc.add_keyframe(k, 0, Pose2(*p), 2.0 * k)
    return oc


def perturbed(poses: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The same path with each step's odometry noise drawn from the backend's model."""
    out = [poses[0]]
    for k in range(1, len(poses)):
        a, b = poses[k - 1], poses[k]
        c, s = math.cos(a[2]), math.sin(a[2])
        dx, dy = b[0] - a[0], b[1] - a[1]
        step = np.array([c * dx + s * dy, -s * dx + c * dy, math.remainder(b[2] - a[2], math.tau)])
        sxy, syaw = odometry_sigmas(PARAMS, 2.0, step[2])
        noisy = step + rng.normal(0.0, 1.0, 3) * np.array([sxy, sxy, syaw])
        out.append(compose(out[-1], noisy))
    return np.array(out)


def seen_from(poses: np.ndarray, i: int, j: int) -> np.ndarray:
    """Position of j relative to i, in i's frame."""
    c, s = math.cos(poses[i, 2]), math.sin(poses[i, 2])
    d = poses[j, :2] - poses[i, :2]
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def rotation(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def test_span_and_pair_covariances_match_monte_carlo():
    # The closed form against 4000 noisy replays of the odometry: what a closure i->j
    # compares (j seen from i), and the difference of two closures' corrections.
    poses = wandering_path(60)
    oc = fed(poses)
    chain = oc._chains[0]
    rng = np.random.default_rng(1)
    a, b = (5, 40), (12, 52)
    rot_a, rot_b = rotation(poses[5, 2]), rotation(poses[12, 2])
    single, pair = [], []
    for _ in range(4000):
        q = perturbed(poses, rng)
        ea = rot_a @ (seen_from(q, *a) - seen_from(poses, *a))
        eb = rot_b @ (seen_from(q, *b) - seen_from(poses, *b))
        single.append(ea)
        pair.append(ea - eb)
    for got, want in (
        (np.cov(np.array(single).T), chain.covariance([(a[0], a[1], 1.0)])),
        (
            np.cov(np.array(pair).T),
            chain.covariance([(a[0], a[1], 1.0), (b[0], b[1], -1.0)]),
        ),
    ):
        assert np.allclose(got, want, rtol=0.12, atol=0.02 * np.max(want)), (got, want)
    # the pair's shared stretch cancels: far tighter than either closure alone
    assert np.trace(chain.covariance([(a[0], a[1], 1.0), (b[0], b[1], -1.0)])) < 0.8 * np.trace(
        chain.covariance([(a[0], a[1], 1.0)])
    )


def test_scale_estimate_follows_the_real_drift():
    # Innovations drawn with lambda = 0.1 and 8: the estimate lands within a factor 1.6 of
    # it after 60 closures, and stays near 1 with a single uninformative one.
    rng = np.random.default_rng(2)
    for true_lam in (0.1, 8.0):
        oc = OdometryConsistency(PARAMS)
        for _ in range(60):
            odo = np.diag(rng.uniform(0.5, 4.0, 2))
            cov = np.eye(2) * 0.25
            d = rng.multivariate_normal(np.zeros(2), cov + true_lam * odo)
            oc.accept(Innovation(0, 0, 1, d, cov, odo))
        assert 1 / 1.6 < oc.scale / true_lam < 1.6, (oc.scale, true_lam)
    fixed = OdometryConsistency(PARAMS, adaptive=False)
    fixed.accept(Innovation(0, 0, 1, np.array([30.0, 0.0]), np.eye(2), np.eye(2)))
    assert fixed.scale == 1.0


def test_innovation_is_the_correction_in_the_world_frame():
    poses = wandering_path(40)
    oc = fed(poses)
    i, j = 3, 30
    rel = seen_from(poses, i, j)
    lc = LoopClosure(i, j, 0.0, 0.0, rel[0] + 1.0, rel[1], 0.0, np.eye(3) * 0.01)
    inn = oc.innovation(lc, Pose2(*poses[i]), Pose2(*poses[j]))
    assert inn is not None
    c, s = math.cos(poses[i, 2]), math.sin(poses[i, 2])
    assert np.allclose(inn.d, [c, s])  # 1 m along i's x axis
    assert np.allclose(np.diag(inn.closure_cov).sum(), 2 * 0.25)  # floored at 0.5 m
    other = OdometryConsistency(PARAMS)
    other.add_keyframe(0, 0, Pose2(0, 0, 0), 0.0)
    other.add_keyframe(1, 1, Pose2(0, 0, 0), 0.0)
    between_sessions = LoopClosure(0, 1, 0.0, 0.0, 0.0, 0.0, 0.0, np.eye(3))
    assert other.innovation(between_sessions, Pose2(0, 0, 0), Pose2(0, 0, 0)) is None
    assert math.isclose(chi2_2dof_quantile(0.99), 9.2103, rel_tol=1e-4)
    assert chi2_2dof_quantile(1.0) == math.inf
