import math

import numpy as np
import pytest
from engine_synth import NO_GATE, run

from wifi_loop_closure.core.detector import (
    LoopClosureDetector,
    best_earlier_similarity,
    similarity_matrix,
)
from wifi_loop_closure.core.keyframer import Keyframer
from wifi_loop_closure.core.params import Config
from wifi_loop_closure.core.types import AccessPointReading, OdometrySample
from wifi_loop_closure.core.verification import compose, inverse


def detect(events, cfg=None):
    cfg = Config({**(dict(cfg) if cfg else {}), **NO_GATE})
    kfr, det = Keyframer.from_config(cfg), LoopClosureDetector(cfg)
    online = []
    for e in events:
        kfs = kfr.add_odometry(e[1]) if e[0] == "odom" else kfr.add_scan(e[1], e[2])
        for kf in kfs:
            online += det.add_keyframe(kf)
    kfr.flush()
    return kfr, det, online, det.flush()


def gt_relative(gt, det, c):
    gi = np.array(gt[det.keyframes[c.from_id].stamp])
    gj = np.array(gt[det.keyframes[c.to_id].stamp])
    return compose(inverse(gi), gj)


def test_one_planted_revisit_one_closure_right_pose():
    # a 180 m lap, then 40 m (one window) over its start again: one revisit
    events, gt = run(total_m=220.0)
    kfr, det, online, final = detect(events)
    closures = online + final
    assert len(closures) == 1, det.counters
    c = closures[0]
    kf_i, kf_j = det.keyframes[c.from_id], det.keyframes[c.to_id]
    pi, pj = np.array(gt[kf_i.stamp]), np.array(gt[kf_j.stamp])
    assert np.hypot(*(pi[:2] - pj[:2])) < 3.0  # really the same place
    assert kf_j.travelled_distance_m - kf_i.travelled_distance_m >= 50.0
    rel_gt = gt_relative(gt, det, c)
    rel_odom = compose(inverse(kf_i.pose.as_array()), kf_j.pose.as_array())
    assert np.hypot(c.dx - rel_gt[0], c.dy - rel_gt[1]) < 0.5
    assert abs(math.remainder(c.dyaw - rel_gt[2], 2 * math.pi)) < 0.03
    # odometry alone is far off: the closure carries information
    assert np.hypot(*(rel_odom[:2] - rel_gt[:2])) > 5.0
    assert abs(math.remainder(rel_odom[2] - rel_gt[2], 2 * math.pi)) > 0.2
    assert c.mean_residual_m < 3.0 and c.matched_pairs >= 14 and c.similarity >= 0.3
    assert (c.from_stamp, c.to_stamp) == (kf_i.stamp, kf_j.stamp)
    assert np.allclose(c.covariance, c.covariance.T)
    assert np.all(np.linalg.eigvalsh(c.covariance) > 0)
    assert math.sqrt(c.covariance[0, 0]) >= 0.1
    cnt = det.counters
    assert cnt["verified"] == cnt["published"] + cnt["suppressed"] + cnt["unsupported"]
    assert cnt["suppressed"] > 5  # NMS had near-duplicates to remove


def test_short_overlap_is_not_enough():
    # 20 m (half a window) over the start again: fewer than min_matched_pairs shared nodes
    events, _ = run(total_m=200.0)
    _, det, online, final = detect(events)
    assert online + final == []
    assert det.counters["rejected_too_few_pairs"] > 0
    _, det, online, final = detect(events, Config({"verification.min_matched_pairs": 5}))
    assert len(online + final) == 1


def test_no_revisit_no_closure():
    events, _ = run(total_m=165.0)
    _, det, online, final = detect(events)
    assert online + final == []
    assert det.counters.get("verified", 0) == 0


def test_long_revisit_spaced_closures_all_true():
    events, gt = run(total_m=320.0)
    _, det, online, final = detect(events)
    closures = online + final
    r = Config()["verification.nms_radius_keyframes"]
    assert 4 <= len(closures) <= 8
    closures.sort(key=lambda c: c.to_id)
    # no two published closures are NMS neighbours (to and from both within r) ...
    for a, b in zip(closures, closures[1:]):
        assert b.to_id - a.to_id > r or abs(b.from_id - a.from_id) > r
    # ... and a continuous revisit is covered without gaps wider than 2r + 1
    to_ids = [c.to_id for c in closures]
    assert all(r // 2 <= b - a <= 2 * r + 1 for a, b in zip(to_ids, to_ids[1:]))
    for c in closures:
        rel_gt = gt_relative(gt, det, c)
        assert np.hypot(c.dx - rel_gt[0], c.dy - rel_gt[1]) < 1.0
    # online: a closure is published only after the half-window after `to` is complete
    w = Config()["verification.window_size"]
    assert online
    for c in online:
        needed = c.to_id + (w - 1 - w // 2)
        assert c.detected_stamp >= det.keyframes[needed].stamp


def test_nms_radius_zero_keeps_duplicates():
    events, _ = run(total_m=220.0)
    _, det, online, final = detect(events, Config({"verification.nms_radius_keyframes": 0}))
    assert len(online + final) == det.counters["verified"] > 5


def test_bad_input_through_the_whole_path():
    events, _ = run(total_m=60.0)
    bad = []
    for e in events:
        bad.append(e)
        if e[0] == "odom" and int(e[1].stamp * 10) % 37 == 0:
            bad.append(("odom", OdometrySample(e[1].stamp, math.nan, 0.0, 0.0)))
            bad.append(("odom", OdometrySample(e[1].stamp - 5.0, 0.0, 0.0, 0.0)))
        if e[0] == "scan":
            readings = list(e[2]) + [
                AccessPointReading("junk", -50.0),
                AccessPointReading(e[2][0].bssid.upper(), math.nan),
                AccessPointReading(e[2][0].bssid, -99.0),
            ]
            bad[-1] = ("scan", e[1], readings)
            bad.append(("scan", e[1] + 0.01, []))
    kfr, det, _, _ = detect(bad)
    c = kfr.counters
    assert c["odom_not_finite"] > 0 and c["odom_out_of_order"] > 0
    assert c["bad_bssid"] > 0 and c["bad_rssi"] > 0 and c["duplicate_bssid"] > 0
    assert c["scan_empty"] > 0
    assert len(det.keyframes) == sum(1 for e in events if e[0] == "scan")


def test_plot_helpers():
    events, _ = run(total_m=200.0)
    _, det, _, _ = detect(events)
    fps = [kf.fingerprint for kf in det.keyframes]
    m = similarity_matrix(fps)
    assert m.shape == (len(fps), len(fps))
    assert np.allclose(m, m.T) and np.allclose(np.diag(m), 1.0)
    best = best_earlier_similarity(det.keyframes)
    assert np.allclose(best, det.best_similarity)
    assert best[-5:].min() > 0.5 and best[:20].max() == 0.0


def test_keyframe_out_of_sequence_raises():
    events, _ = run(total_m=20.0)
    kfr, det, _, _ = detect(events)
    with pytest.raises(ValueError):
        LoopClosureDetector().add_keyframe(det.keyframes[3])


def test_window_length_in_metres_widens_windows_of_close_keyframes():
    events, gt = run(total_m=320.0)  # keyframes 2 m apart: 20 of them span 40 m
    _, det, online, final = detect(events, Config({"verification.window_length_m": 60.0}))
    spacing = det.thresholds.keyframe_spacing_m
    assert 1.9 < spacing < 2.1
    w = det.verifier.window_size
    assert w == round(60.0 / spacing)  # about 30
    assert det.threshold_report()["window_keyframes"] == w
    closures = online + final
    assert closures
    for c in closures:
        rel_gt = gt_relative(gt, det, c)
        assert np.hypot(c.dx - rel_gt[0], c.dy - rel_gt[1]) < 1.0
    for c in online:  # the wider window's keyframes after `to` were waited for
        assert c.detected_stamp >= det.keyframes[c.to_id + w - 1 - w // 2].stamp
    # never narrower than window_size, never wider than twice it
    _, det, _, _ = detect(events, Config({"verification.window_length_m": 10.0}))
    assert det.verifier.window_size == 20
    _, det, _, _ = detect(events, Config({"verification.window_length_m": 1000.0}))
    assert det.verifier.window_size == 40
    _, det, _, _ = detect(events)
    assert det.verifier.window_size == 20
