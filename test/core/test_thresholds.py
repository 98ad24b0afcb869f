import numpy as np
import pytest
from engine_synth import run

from wifi_loop_closure.core.detector import LoopClosureDetector
from wifi_loop_closure.core.keyframer import Keyframer
from wifi_loop_closure.core.params import Config
from wifi_loop_closure.core.thresholds import AdaptiveThresholds, _quantile


def test_quantile_counts_the_zero_pairs():
    hist = np.zeros(200, dtype=np.int64)
    hist[40] = 10  # ten values in [0.2, 0.205)
    assert _quantile(hist, 1000, 0.5) == 0.0  # 990 pairs share no AP
    assert _quantile(hist, 1000, 0.995) == pytest.approx(0.205)
    assert _quantile(hist, 10, 0.5) == pytest.approx(0.205)
    assert _quantile(hist, 0, 0.5) == 0.0


def feed(t, near, far, n=50):
    rng = np.random.default_rng(0)
    for _ in range(n):
        t.observe(25, 1.0, near + rng.normal(0, 0.02), far * rng.random(100), 200)


def test_adaptive_thresholds_sit_between_look_alikes_and_same_place():
    t = AdaptiveThresholds(Config({"detection.threshold_mode": "adaptive"}).section("detection"))
    feed(t, near=0.5, far=0.2)
    r = t.report()
    assert r["state"] == "adaptive"
    # far: uniform on [0, 0.2) for half the pairs, zeros for the rest: the 99th percentile
    assert 0.18 <= r["s_far_quantile"] <= 0.205
    assert 0.48 <= r["s_near_median"] <= 0.52
    lo, hi = r["s_far_quantile"], r["s_near_median"]
    assert r["min_similarity"] == pytest.approx(lo + 0.25 * (hi - lo), abs=1e-3)
    assert r["min_mean_match_similarity"] == pytest.approx(lo + 0.5 * (hi - lo), abs=1e-3)
    # a building with less contrast gets lower thresholds
    t2 = AdaptiveThresholds(Config({"detection.threshold_mode": "adaptive"}).section("detection"))
    feed(t2, near=0.35, far=0.2)
    assert t2.min_mean_match_similarity < t.min_mean_match_similarity


def test_fixed_mode_and_warm_up_keep_the_set_values():
    cfg = Config({"detection.threshold_mode": "fixed", "detection.min_similarity": 0.33})
    t = AdaptiveThresholds(cfg.section("detection"))
    feed(t, near=0.5, far=0.2)
    assert t.min_similarity == 0.33 and t.report()["state"] == "fixed"
    warm = AdaptiveThresholds(Config({"detection.threshold_mode": "adaptive"}).section("detection"))
    feed(warm, near=0.5, far=0.2, n=5)  # 5 near pairs < adaptive_min_near_pairs
    assert warm.min_similarity == Config()["detection.min_similarity"]
    assert warm.report()["state"].startswith("warming up")


def test_no_contrast_falls_back_to_fixed_values():
    t = AdaptiveThresholds(Config({"detection.threshold_mode": "adaptive"}).section("detection"))
    feed(t, near=0.1, far=0.9)
    assert "no contrast" in t.report()["state"]
    assert t.min_similarity == Config()["detection.min_similarity"]


@pytest.mark.parametrize("mode", ["fixed", "adaptive"])
def test_detector_reports_and_uses_its_thresholds(mode):
    cfg = Config({"detection.threshold_mode": mode})
    events, _ = run(total_m=220.0)
    kfr, det = Keyframer.from_config(cfg), LoopClosureDetector(cfg)
    for e in events:
        for kf in kfr.add_odometry(e[1]) if e[0] == "odom" else kfr.add_scan(e[1], e[2]):
            det.add_keyframe(kf)
    kfr.flush()
    det.flush()
    r = det.threshold_report()
    assert r["mode"] == mode
    assert r["near_pairs"] == len(det.keyframes) - 1
    assert det.index.min_similarity == pytest.approx(r["min_similarity"], abs=1e-4)
    assert det.verifier.min_mean_match_sim == pytest.approx(
        r["min_mean_match_similarity"], abs=1e-4
    )
    if mode == "adaptive":
        assert r["far_pairs"] > 0 and r["state"] == "adaptive"
    else:
        assert r["far_pairs"] == 0
