"""The closure covariance terms that make it honest (docs/method.md, Honest uncertainty)."""

import math

import numpy as np
import pytest

from wifi_loop_closure.core.verification import _ar1_inflation, _path_length, _spacing


def test_ar1_inflation_grows_with_correlated_residuals():
    rng = np.random.default_rng(0)
    white = rng.normal(size=(200, 2))
    assert _ar1_inflation(white) == pytest.approx(1.0, abs=0.3)
    # a slowly varying error along the track (as when both passes share a bias)
    walk = np.cumsum(rng.normal(size=(200, 2)), axis=0) * 0.1
    assert _ar1_inflation(walk) == pytest.approx(19.0)  # rho clipped at 0.9
    anti = np.array([[1.0, 0.0], [-1.0, 0.0]] * 10)
    assert _ar1_inflation(anti) == 1.0  # negative rho never shrinks the variance
    assert _ar1_inflation(np.zeros((2, 2))) == 1.0


def test_spacing_and_path_length():
    a = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]])
    b = np.array([[0.0, 0.0], [0.0, 3.0], [0.0, 6.0], [0.0, 9.0]])
    assert _spacing(a, b) == pytest.approx(3.0)  # median of 2, 2, 3, 3, 3
    assert _path_length(b) == pytest.approx(9.0)
    assert _path_length(b[:1]) == 0.0


def test_wider_keyframe_spacing_gives_a_wider_closure_covariance():
    from engine_synth import NO_GATE, run

    from wifi_loop_closure.core.detector import LoopClosureDetector
    from wifi_loop_closure.core.keyframer import Keyframer
    from wifi_loop_closure.core.params import Config

    def closure_sigma(factor):
        cfg = Config({**NO_GATE, "verification.cov_spacing_factor": factor})
        events, _ = run(total_m=220.0)
        kfr, det = Keyframer.from_config(cfg), LoopClosureDetector(cfg)
        out = []
        for e in events:
            for kf in kfr.add_odometry(e[1]) if e[0] == "odom" else kfr.add_scan(e[1], e[2]):
                out += det.add_keyframe(kf)
        kfr.flush()
        out += det.flush()
        assert len(out) == 1
        return math.sqrt(out[0].covariance[0, 0]), det

    off, _ = closure_sigma(0.0)
    on, det = closure_sigma(0.41)
    steps = np.diff([k.travelled_distance_m for k in det.keyframes])
    # the spacing term adds 0.41 x spacing in quadrature
    assert on == pytest.approx(math.hypot(off, 0.41 * np.median(steps)), rel=0.05)
