"""The detector's cached similarity rows: window matrices gathered from them must equal
SimilarityModel.matrix (the dense/sparse path) on the same fingerprints."""

import numpy as np
import pytest

from wifi_loop_closure.core.detector import LoopClosureDetector
from wifi_loop_closure.core.fingerprint import Fingerprint
from wifi_loop_closure.core.params import Config
from wifi_loop_closure.core.similarity import SimilarityModel
from wifi_loop_closure.core.types import Keyframe, Pose2
from wifi_loop_closure.core.verification import SequenceVerifier, window

BSSIDS = [f"02:00:00:00:00:{k:02x}" for k in range(40)]


def random_keyframes(n: int, seed: int) -> list[Keyframe]:
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        aps = rng.choice(len(BSSIDS), size=int(rng.integers(0, 25)), replace=False)
        fp = Fingerprint.from_mapping(
            float(k), {BSSIDS[a]: float(rng.uniform(-90, -30)) for a in aps}
        )
        out.append(Keyframe(k, float(k), Pose2(float(k), 0.0, 0.0), 2.0 * k, fp))
    return out


@pytest.mark.parametrize("formula", ["geometric", "product"])
def test_cached_window_matrix_equals_similarity_matrix(formula):
    cfg = Config({"similarity.formula": formula, "detection.min_similarity": 0.05})
    kfs = random_keyframes(90, seed=3)
    det = LoopClosureDetector(cfg)
    model = SimilarityModel(cfg.section("similarity"))
    rng = np.random.default_rng(0)
    checked = 0
    for kf in kfs:
        det.add_keyframe(kf)
        n = kf.id + 1
        for j in det._pending:  # the windows still to be verified, as known now
            win_j = window(j, det.verifier.window_size, n)
            if win_j.start >= 25:  # earlier rows (nothing eligible yet) are made lazily
                assert all(m in det._rows for m in win_j)
            i = int(rng.integers(0, win_j.start))
            win_i = window(i, det.verifier.window_size, n)
            win_i = range(win_i.start, min(win_i.stop, win_j.start))
            got = det._window_matrix(win_i, win_j)
            want = model.matrix(
                [kfs[a].fingerprint for a in win_i], [kfs[b].fingerprint for b in win_j]
            )
            assert got.shape == want.shape
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
            checked += 1
        assert len(det._rows) <= 2 * det.verifier.window_size
    assert checked > 30
    # the lazy path: rows of early keyframes (searched before any was eligible)
    det._rows.clear()
    got = det._window_matrix(range(0, 10), range(10, 30))
    want = model.matrix([k.fingerprint for k in kfs[:10]], [k.fingerprint for k in kfs[10:30]])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)


def test_verification_same_with_cached_rows():
    kfs = random_keyframes(80, seed=5)
    det = LoopClosureDetector()
    for kf in kfs:
        det.add_keyframe(kf)
    verifier = SequenceVerifier(Config().section("verification"), SimilarityModel())
    verifier.min_node_sim = 0.0
    verifier.min_pairs = 3
    verifier.min_mean_match_sim = 0.0
    verifier.max_residual = 1e9
    for i, j in [(5, 60), (10, 70), (30, 75), (0, 79)]:
        a = verifier.verify(kfs, i, j, 0.5)
        b = verifier.verify(kfs, i, j, 0.5, window_matrix=det._window_matrix)
        assert (a.accepted, a.reason, a.matched_pairs) == (b.accepted, b.reason, b.matched_pairs)
        assert a.mean_residual_m == pytest.approx(b.mean_residual_m, rel=1e-9, nan_ok=True)


def test_window_block_slices_equal_direct_gathers():
    # One keyframe j's candidates share window j: the detector gathers its rows once per
    # stretch of overlapping windows i (here three: 3, 20 and 41-45); every slice must equal
    # the direct gather, bit for bit, including windows clipped at the start, at window j
    # (41, 45) and a window i outside every stretch (60: the fallback).
    kfs = random_keyframes(90, seed=7)
    det = LoopClosureDetector()
    for kf in kfs:
        det.add_keyframe(kf)
    w = det.verifier.window_size
    win_j = window(70, w, len(kfs))
    ids = np.array([3, 20, 41, 45])
    block = det._window_block(ids)
    for i in [*ids.tolist(), 60]:
        win_i = window(i, w, len(kfs))
        win_i = range(win_i.start, min(win_i.stop, win_j.start))
        got, want = block(win_i, win_j), det._window_matrix(win_i, win_j)
        assert got.shape == want.shape
        assert np.array_equal(got, want)


def test_verification_same_with_kept_positions():
    # The detector hands the verifier its odometry positions by id instead of the keyframes'
    # poses being gathered per candidate: the same closure, to the last bit.
    kfs = [
        Keyframe(
            k.id,
            k.stamp,
            Pose2(float(k.id), 0.3 * np.sin(k.id / 5.0), 0.1),
            2.0 * k.id,
            k.fingerprint,
        )
        for k in random_keyframes(80, seed=5)
    ]
    verifier = SequenceVerifier(Config().section("verification"), SimilarityModel())
    verifier.min_pairs = 3
    verifier.min_mean_match_sim = 0.0
    verifier.max_residual = 1e9
    verifier.min_spread = 0.0
    verifier.forward_backward = False
    verifier.max_yaw_sigma = 1e9
    xy = np.array([[k.pose.x, k.pose.y] for k in kfs])
    accepted = 0
    for i, j in [(5, 60), (10, 70), (30, 75), (0, 79)]:
        a = verifier.verify(kfs, i, j, 0.5)
        b = verifier.verify(kfs, i, j, 0.5, positions=xy)
        assert (a.accepted, a.reason, a.matched_pairs) == (b.accepted, b.reason, b.matched_pairs)
        if a.accepted:
            accepted += 1
            ca, cb = a.closure, b.closure
            assert (ca.dx, ca.dy, ca.dyaw) == (cb.dx, cb.dy, cb.dyaw)
            assert np.array_equal(ca.covariance, cb.covariance)
        # positions that differ must change the result: the argument is really used
        c = verifier.verify(kfs, i, j, 0.5, positions=xy * 1.5)
        assert a.mean_residual_m != c.mean_residual_m or not a.accepted
    assert accepted >= 2
