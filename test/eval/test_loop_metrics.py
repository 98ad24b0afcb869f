"""Loop-closure metrics on hand-built cases: true/false by relative-pose error, revisits,
coverage within w/2, precision/recall/F1 worked out by hand."""

import math

import numpy as np
import pytest

from wifi_loop_closure.core.types import LoopClosure
from wifi_loop_closure.eval.loop_metrics import (
    evaluate_keyframe_closures,
    evaluate_loop_closures,
    relative_pose_errors,
    revisit_keyframes,
    revisit_pair_blocks,
    revisit_pairs,
)


def test_relative_pose_error_in_frame_of_from():
    # from at (0,0) facing +y, to at (0,5) facing -x: to is 5 m ahead, turned +90 deg.
    gt_from = np.array([[0.0, 0.0, math.pi / 2]])
    gt_to = np.array([[0.0, 5.0, math.pi]])
    t, y = relative_pose_errors(gt_from, gt_to, np.array([[5.0, 0.0, math.pi / 2]]))
    assert t[0] == pytest.approx(0.0, abs=1e-12) and y[0] == pytest.approx(0.0, abs=1e-12)
    # The same displacement expressed in the world frame is wrong by |(0,5)-(5,0)|.
    t, y = relative_pose_errors(gt_from, gt_to, np.array([[0.0, 5.0, 0.0]]))
    assert t[0] == pytest.approx(math.sqrt(50)) and y[0] == pytest.approx(-math.pi / 2)


def _corridor_twice():
    """Keyframes 0..29 along x at 5 m steps (0..145 m), then 30..59 back over the same
    points: keyframe 30+k sits at x = 145 - 5k."""
    x = np.r_[np.arange(30) * 5.0, 145.0 - np.arange(30) * 5.0]
    yaw = np.r_[np.zeros(30), np.full(30, math.pi)]
    gt = np.column_stack([x, np.zeros(60), yaw])
    travelled = np.arange(60) * 5.0
    travelled[30:] = 145.0 + np.arange(30) * 5.0  # the turn-around keyframe is 0 m further
    return np.arange(60), gt, travelled


def test_revisits_need_distance_and_earlier_travel():
    ids, gt, travelled = _corridor_twice()
    rev = revisit_keyframes(gt[:, :2], travelled, radius_m=3.0, min_accumulated_distance_m=50.0)
    # Keyframe 30+k sits on keyframe 29-k, (145 + 5k) - 5(29 - k) = 10k m of travel
    # behind: a revisit when 10k >= 50, i.e. keyframes 35..59.
    assert np.flatnonzero(rev).tolist() == list(range(35, 60))
    # With a NaN ground truth the keyframe cannot be a revisit.
    gt[40] = np.nan
    rev = revisit_keyframes(gt[:, :2], travelled, 3.0, 50.0)
    assert not rev[40] and rev.sum() == 24


def test_precision_recall_f1_by_hand():
    ids, gt, travelled = _corridor_twice()
    # True relative pose of 45 in the frame of 14: both at x = 75; yaw pi.
    good = (14, 45, 0.0, 0.0, math.pi)
    # 2.5 m off: still true (< 3 m); 56 vs 3 both at x = 15.
    near = (3, 56, 2.5, 0.0, math.pi)
    # 4 m off: false (9 and 50 both at x = 45).
    bad = (9, 50, 0.0, 4.0, math.pi)
    # Different places (x=0 and x=100) but the right relative pose: true.
    apart = (0, 39, 100.0, 0.0, math.pi)
    rows = np.array([good, near, bad, apart])
    ev = evaluate_loop_closures(
        ids, gt, travelled, rows[:, 0], rows[:, 1], rows[:, 2:], window_size=6
    )
    assert ev.is_true.tolist() == [True, True, False, True]
    assert ev.position_error_m == pytest.approx([0.0, 2.5, 4.0, 0.0], abs=1e-9)
    assert ev.true_positives == 3 and ev.false_positives == 1
    assert ev.precision == pytest.approx(0.75)
    # Revisits 35..59 (25). Half window 3: true tos 45, 56, 39 cover 42..48, 53..59, 36..42
    # -> 36..48 and 53..59 = 13 + 7 = 20 (35 and 49..52 uncovered; the false 50 covers none).
    assert np.flatnonzero(ev.is_covered).tolist() == list(range(36, 49)) + list(range(53, 60))
    assert ev.revisit_keyframes == 25 and ev.covered_revisits == 20
    assert ev.recall == pytest.approx(0.8)
    assert ev.f1 == pytest.approx(2 * 0.75 * 0.8 / (0.75 + 0.8))
    s = ev.summary()
    assert s["loop_closures"] == 4 and s["precision"] == pytest.approx(0.75)


def test_no_closures_and_unknown_ground_truth():
    ids, gt, travelled = _corridor_twice()
    ev = evaluate_loop_closures(ids, gt, travelled, [], [], np.zeros((0, 3)))
    assert math.isnan(ev.precision) and ev.recall == 0.0 and ev.f1 == 0.0
    assert ev.summary()["precision"] is None
    gt[45] = np.nan
    ev = evaluate_loop_closures(
        ids,
        gt,
        travelled,
        [14, 3, 999],
        [45, 56, 1000],
        [[0, 0, math.pi], [0, 0, math.pi], [0, 0, 0]],
    )
    assert ev.has_ground_truth.tolist() == [False, True, False]
    assert ev.closures_without_ground_truth == 2
    assert ev.precision == 1.0 and math.isnan(ev.position_error_m[0])


def test_from_core_objects():
    ids, gt, travelled = _corridor_twice()

    class Kf:  # only the two attributes the metric reads
        def __init__(self, i):
            self.id, self.travelled_distance_m = int(i), float(travelled[i])

    closures = [LoopClosure(14, 45, 0.0, 0.0, 0.0, 0.0, math.pi)]
    ev = evaluate_keyframe_closures([Kf(i) for i in ids], gt, closures, window_size=20)
    assert ev.true_positives == 1
    # w/2 = 10 around 45: 35..55 covered.
    assert ev.covered_revisits == 21


def test_true_needs_position_and_yaw():
    """3 m AND 10 deg, both parameters; the boundaries count as within."""
    ids, gt, travelled = _corridor_twice()
    d = math.radians
    rows = np.array(
        [
            (14, 45, 0.0, 0.0, math.pi + d(9.9)),  # true
            (14, 45, 0.0, 0.0, math.pi - d(10.5)),  # right place, 10.5 deg: false
            (14, 45, 3.0, 0.0, math.pi),  # exactly 3 m: true
            (14, 45, 0.0, 3.1, math.pi + d(2.0)),
        ]
    )  # 3.1 m: false
    ev = evaluate_loop_closures(ids, gt, travelled, rows[:, 0], rows[:, 1], rows[:, 2:])
    assert ev.is_true.tolist() == [True, False, True, False]
    assert ev.yaw_error_deg == pytest.approx([9.9, 10.5, 0.0, 2.0], abs=1e-9)
    loose = evaluate_loop_closures(
        ids,
        gt,
        travelled,
        rows[:, 0],
        rows[:, 1],
        rows[:, 2:],
        max_position_error_m=4.0,
        max_yaw_error_deg=11.0,
    )
    assert loose.is_true.all()


def test_revisit_pairs_in_blocks_are_all_the_pairs_once():
    # laps of a 20 m circle, a keyframe per 0.5 m, a gap without ground truth and a repeat
    t = np.arange(600) * 0.5
    xy = (
        np.column_stack([np.cos(t / 20 * 2 * np.pi), np.sin(t / 20 * 2 * np.pi)]) * 20 / (2 * np.pi)
    )
    xy[100:110] = np.nan
    xy[300] = xy[200]
    whole = {tuple(p) for p in revisit_pairs(xy, t, 1.0, 5.0).tolist()}
    blocks = np.concatenate(list(revisit_pair_blocks(xy, t, 1.0, 5.0, rows=37)))
    assert len(whole) > 1000 and len(blocks) == len(whole)
    assert {tuple(p) for p in blocks.tolist()} == whole
    assert np.all(blocks[:, 0] < blocks[:, 1])
