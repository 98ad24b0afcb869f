"""The closure covariance terms that make it honest (docs/method.md, Honest uncertainty)."""

import math

import numpy as np
import pytest

from wifi_loop_closure.core.verification import (
    _ar1_inflation,
    _path_length,
    _place_spacing,
    median_spacing,
)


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
    assert median_spacing(a, b) == pytest.approx(3.0)  # median of 2, 2, 3, 3, 3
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


def test_place_spacing_counts_a_stop_as_one_place():
    # 2 m steps with a stop of 12 keyframes in the middle: the median step is 0 there,
    # the path per place is still 2 m
    xs = np.concatenate([2.0 * np.arange(4), np.full(12, 8.0), 8.0 + 2.0 * np.arange(1, 5)])
    track = np.column_stack([xs, np.zeros_like(xs)])
    track[4:16] += np.random.default_rng(1).normal(scale=0.01, size=(12, 2))  # odometry jitter
    assert median_spacing(track) < 0.1
    assert _place_spacing(track) == pytest.approx(2.0, rel=0.05)
    assert _place_spacing(track[:1]) == 0.0


def _traced(v):
    """The verifier measuring the slide with every option off (as the evaluation's traces)."""
    v.trace_along_track = True
    return v


def _stop_keyframes():
    """As test_verification_checks.keyframes, both passes along x at 2 m steps, but the
    robot stands still for keyframes 4-15 of each window (odometry jitter only)."""
    from test_verification_checks import DRIFT, N, _fp

    from wifi_loop_closure.core.types import Keyframe, Pose2
    from wifi_loop_closure.core.verification import compose

    x = np.concatenate([2.0 * np.arange(4), np.full(12, 8.0), 8.0 + 2.0 * np.arange(1, 5)])
    rng = np.random.default_rng(2)
    out = []
    for k in range(N):
        if k < 20 or k >= 40:
            p = np.array([x[k % 20] + rng.normal(scale=0.01), rng.normal(scale=0.01), 0.0])
            x_, y_ = p[:2] if k < 20 else compose(DRIFT, p)[:2]
        else:
            x_, y_ = 100.0 + 2.0 * k, 50.0
        out.append(Keyframe(k, float(k), Pose2(float(x_), float(y_), 0.0), 2.0 * k, _fp(k)))
    return out


def test_a_stop_in_the_window_no_longer_removes_the_spacing_term():
    from test_verification_checks import I, J, diagonal_sims, verifier

    kfs = _stop_keyframes()
    median = _traced(verifier(diagonal_sims())).verify(kfs, I, J)
    place = verifier(diagonal_sims(), spacing_per_place=True).verify(kfs, I, J)
    assert median.accepted and place.accepted
    assert median.along_track[3] < 0.5  # the median step sits in the stop
    assert place.along_track[2] == pytest.approx(2.0, rel=0.1)
    var_m, var_p = median.closure.covariance, place.closure.covariance
    # the spacing term 0.41 x 2 m is back in quadrature
    assert var_p[0, 0] - var_m[0, 0] == pytest.approx((0.41 * 2.0) ** 2, rel=0.2)


def test_slide_along_a_straight_track_moves_the_closure_along_it_only():
    from test_verification_checks import I, J, diagonal_sims, keyframes, straight, verifier

    assert verifier(diagonal_sims()).verify(keyframes(straight()), I, J).along_track is None
    v = _traced(verifier(diagonal_sims())).verify(keyframes(straight()), I, J)
    slide = v.along_track[0]
    # pass 1 walks along x in keyframe i's frame (yaw 0): one metre of slide, one metre in x
    assert abs(slide[0]) == pytest.approx(1.0, abs=1e-6)
    assert slide[1] == pytest.approx(0.0, abs=1e-6) and slide[2] == pytest.approx(0.0, abs=1e-9)
    along = verifier(diagonal_sims(), cov_spacing_mode="along_track").verify(
        keyframes(straight()), I, J
    )
    c0, c1 = v.closure.covariance, along.closure.covariance
    # the spacing term moves from y (across the path) to x (along it); yaw is unchanged
    assert c1[1, 1] < c0[1, 1] - 0.5 and c1[0, 0] == pytest.approx(c0[0, 0], rel=1e-6)
    assert c1[2, 2] == pytest.approx(c0[2, 2], rel=1e-6)


def test_slide_on_a_turning_track_turns_the_fit_and_widens_the_yaw():
    # The L of test_yaw_budget_rejects_a_match_shifted_along_a_turning_track: matches two
    # keyframes further along turn the fit by ~12 deg with a yaw sigma of 3.6 deg. The
    # slide's lever arm on the turn is what the residuals cannot show.
    from test_verification_checks import I, J, _l_keyframes, _shifted_sims, verifier

    kfs = _l_keyframes()
    iso = _traced(verifier(_shifted_sims(2))).verify(kfs, I, J)
    assert abs(math.degrees(iso.along_track[0][2])) > 2.0  # deg of fit turn per m of slide
    along = verifier(_shifted_sims(2), cov_spacing_mode="along_track").verify(kfs, I, J)
    spread = verifier(_shifted_sims(2), cov_slide_spread_factor=2.0, max_yaw_sigma_rad=1.0)
    yaw = [
        math.degrees(math.sqrt(v.closure.covariance[2, 2]))
        for v in (iso, along, spread.verify(kfs, I, J))
    ]
    assert yaw[0] < 4.0 and yaw[1] > yaw[0] + 0.8 and yaw[2] > 5.0, yaw
