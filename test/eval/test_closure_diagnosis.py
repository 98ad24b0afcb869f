"""closure_diagnosis: the leave-one-out re-solve names the closure that hurts the map, and
the odometry's chained uncertainty grows with the span between the two keyframes."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "core"))

from backend_testutil import drifting_odometry, keyframes, square_truth, true_closure

from wifi_loop_closure.core.backend import PoseGraphBackend
from wifi_loop_closure.core.types import LoopClosure
from wifi_loop_closure.eval.closure_diagnosis import (
    diagnose,
    odometry_relative_covariance,
)
from wifi_loop_closure.params import Config

TRUTH = square_truth()  # two laps of a 40 m square, a keyframe per metre


def test_leave_one_out_names_the_false_closure():
    odom, trav = drifting_odometry(TRUTH, yaw_bias_per_m=0.002, scale=1.02)
    kfs = keyframes(odom, trav)
    good = [true_closure(TRUTH, i, j) for i, j in ((0, 160), (50, 210), (100, 260))]
    # claims keyframe 300 sits 8 m from where it is, with a confident covariance
    t = true_closure(TRUTH, 140, 300)
    bad = LoopClosure(140, 300, 140.0, 300.0, t.dx + 8.0, t.dy, t.dyaw, covariance=t.covariance)
    closures = [*good, bad]
    stamps = np.array([k.stamp for k in kfs])
    session, rows = diagnose(
        Config(),
        kfs,
        closures,
        [True, True, True, False],
        [0.0, 0.0, 0.0, 8.0],
        [0.0, 0.0, 0.0, 0.0],
        stamps,
        TRUTH,
    )
    assert session["ate_odometry_m"] > 2.0  # the odometry really drifts
    assert session["ate_all_m"] < session["ate_odometry_m"]
    # without the false closure the map is better; without any true one it is worse
    assert rows[3].ate_without_m < session["ate_all_m"]
    assert all(r.ate_without_m > session["ate_all_m"] for r in rows[:3])
    assert rows[3].nees_xy == 8.0**2 / 0.5**2
    assert not rows[3].is_true and rows[0].is_true


def test_odometry_uncertainty_grows_with_the_span():
    odom, trav = drifting_odometry(TRUTH)
    kfs = keyframes(odom, trav)
    model = PoseGraphBackend(Config().section("backend"))
    short, long_ = (odometry_relative_covariance(kfs, 0, n, model) for n in (10, 150))
    assert np.all(np.diag(long_) > np.diag(short))
    # one step: exactly the backend's factor covariance (rotated into the first frame)
    one = odometry_relative_covariance(kfs, 0, 1, model)
    d = kfs[1].travelled_distance_m - kfs[0].travelled_distance_m
    dyaw = kfs[1].pose.yaw - kfs[0].pose.yaw
    np.testing.assert_allclose(one, model.odometry_covariance(d, dyaw), rtol=1e-9, atol=1e-15)
    assert math.isclose(np.trace(odometry_relative_covariance(kfs, 5, 5, model)), 0.0)
