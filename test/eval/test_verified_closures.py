"""The verified-closure table behind the NEES measurements (eval/verified_closures.py)."""

import math

import numpy as np
import pytest

from wifi_loop_closure.core.types import LoopClosure
from wifi_loop_closure.eval.verified_closures import error_vector, nees_summary


def _closure(dx, dy, dyaw):
    return LoopClosure(0, 1, 0.0, 1.0, dx, dy, dyaw, np.eye(3), 0.5, 1.0, 14)


def test_error_vector_is_in_the_frame_of_the_from_keyframe():
    gt_from = np.array([10.0, 5.0, math.pi / 2])  # facing +y
    gt_to = np.array([10.0, 8.0, math.pi / 2 + 0.1])  # 3 m ahead of it
    exact = error_vector(_closure(3.0, 0.0, 0.1), gt_from, gt_to)
    assert exact == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    off = error_vector(_closure(3.5, -0.2, 0.1 + 2 * math.pi - 0.05), gt_from, gt_to)
    assert off == pytest.approx([0.5, -0.2, -0.05])  # the yaw error wrapped


def test_nees_of_honest_gaussian_errors_is_three_and_counts_only_true_rows():
    rng = np.random.default_rng(0)
    cov = np.diag([0.5**2, 0.3**2, 0.03**2])
    table = [
        {"error": rng.multivariate_normal(np.zeros(3), cov).tolist(), "covariance": cov.tolist()}
        for _ in range(4000)
    ]
    table.append({"error": [5.0, 0.0, 0.0], "covariance": cov.tolist()})  # not true: 5 m
    s = nees_summary(table, 3.0, 10.0)
    assert s["verified"] == 4001 and s["true"] == 4000
    assert s["nees"] == pytest.approx(3.0, rel=0.05)
    assert s["nees_xy"] == pytest.approx(2.0, rel=0.05)
    assert s["nees_yaw"] == pytest.approx(1.0, rel=0.07)
    loose = [dict(r, covariance=(4 * cov).tolist()) for r in table]
    assert nees_summary(loose, 3.0, 10.0)["nees"] == pytest.approx(0.75, rel=0.05)
    assert nees_summary([], 3.0, 10.0)["nees"] is None
