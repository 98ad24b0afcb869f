"""The verification checks beyond the mean residual: inlier refits, weak matches,
forward-backward consistency, and the NMS agreement (consensus) among neighbouring closures.

The similarity matrices are planted through a `SimilarityModel` that returns them, so each
test controls exactly which correspondences the verifier sees."""

import math

import numpy as np
import pytest

import wifi_loop_closure.core.similarity as similarity_mod
from wifi_loop_closure.core.detector import _Suppressor
from wifi_loop_closure.core.fingerprint import Fingerprint
from wifi_loop_closure.core.params import Config
from wifi_loop_closure.core.similarity import SimilarityModel, Vocabulary
from wifi_loop_closure.core.types import Keyframe, LoopClosure, Pose2
from wifi_loop_closure.core.verification import (
    FORWARD_BACKWARD,
    RESIDUAL,
    WEAK_MATCHES,
    YAW_UNCERTAIN,
    SequenceVerifier,
    compose,
    inverse,
)

I, J, N = 10, 50, 60  # noqa: E741 - the method's window centres i, j; windows: ids 0..19 and 40..59
DRIFT = np.array([5.0, -3.0, 0.3])  # pass 2's odometry frame = DRIFT o pass 1's


class Planted(SimilarityModel):
    def __init__(self, sims: np.ndarray):
        super().__init__()
        self.sims = sims

    def matrix(self, rows, cols=None):
        assert (len(rows), len(cols)) == self.sims.shape
        return self.sims


def _fp(stamp: float) -> Fingerprint:
    return Fingerprint.from_mapping(stamp, {"00:11:22:33:44:55": -50.0})


def keyframes(first_pass_xy: np.ndarray) -> list[Keyframe]:
    """Ids 0..19: first pass at first_pass_xy; 40..59: a straight second pass along x
    (2 m steps) seen through the drifted odometry frame; 20..39: elsewhere."""
    out = []
    for k in range(N):
        if k < 20:
            x, y = first_pass_xy[k]
        elif k >= 40:
            x, y, _ = compose(DRIFT, np.array([2.0 * (k - 40), 0.0, 0.0]))
        else:
            x, y = 100.0 + 2.0 * k, 50.0
        out.append(Keyframe(k, float(k), Pose2(float(x), float(y), 0.0), 2.0 * k, _fp(k)))
    return out


def straight() -> np.ndarray:
    return np.column_stack([2.0 * np.arange(20), np.zeros(20)])


def diagonal_sims(scale: float = 0.8) -> np.ndarray:
    a = np.arange(20)
    return scale * np.exp(-0.5 * (a[:, None] - a[None, :]) ** 2)


def verifier(sims: np.ndarray, **params) -> SequenceVerifier:
    cfg = Config({f"verification.{k}": v for k, v in params.items()})
    return SequenceVerifier(cfg.section("verification"), Planted(sims))


def test_planted_true_pair_is_accepted_with_the_drift_undone():
    v = verifier(diagonal_sims()).verify(keyframes(straight()), I, J)
    assert v.accepted, v.reason
    assert v.fit.angle == pytest.approx(-DRIFT[2], abs=1e-9)
    # T maps pass 2's odometry onto pass 1's: it is inv(DRIFT) up to the 1 m along-track
    # offset of the k = 2 mean (rows take node b = a and b = a - 1)
    expect = inverse(DRIFT)
    assert np.hypot(*(v.fit.translation - expect[:2])) < 1.5


def test_forward_backward_rejects_a_one_sided_match():
    # rows (window i) peak on the diagonal, but every column (window j) is most similar
    # to the last nodes of window i: fitting j onto i collapses, i onto j does not
    a = np.arange(20)
    sims = 0.1 * np.exp(-0.5 * (a[:, None] - a[None, :]) ** 2) + 0.04 * a[:, None]
    kfs = keyframes(straight())
    one_way = verifier(sims, forward_backward=False, min_mean_match_similarity=0.0)
    v = one_way.verify(kfs, I, J)
    assert v.accepted and v.mean_residual_m < 3.0  # passes the residual test
    both = verifier(sims, forward_backward=True, min_mean_match_similarity=0.0)
    v = both.verify(kfs, I, J)
    assert not v.accepted and v.reason == FORWARD_BACKWARD


def test_forward_backward_tolerances_are_applied():
    kfs = keyframes(straight())
    assert verifier(diagonal_sims(), max_fb_translation_m=2.0).verify(kfs, I, J).accepted
    v = verifier(diagonal_sims(), max_fb_translation_m=0.01).verify(kfs, I, J)
    assert v.reason == FORWARD_BACKWARD  # k = 2 means leave ~1 m each way


def test_weak_matches_are_rejected():
    kfs = keyframes(straight())
    assert verifier(diagonal_sims(0.8), min_mean_match_similarity=0.4).verify(kfs, I, J).accepted
    v = verifier(diagonal_sims(0.35), min_mean_match_similarity=0.4).verify(kfs, I, J)
    assert not v.accepted and v.reason == WEAK_MATCHES


def test_inlier_refit_keeps_the_shared_part_of_a_partial_overlap():
    # the first pass turns off after node 13: nodes 14..19 have no real counterpart
    xy = straight()
    xy[14:, 1] = 8.0 * np.arange(1, 7)
    kfs = keyframes(xy)
    v = verifier(diagonal_sims(), inlier_residual_m=0.0, forward_backward=False).verify(kfs, I, J)
    assert not v.accepted and v.reason == RESIDUAL
    v = verifier(diagonal_sims(), inlier_residual_m=4.0, forward_backward=False).verify(kfs, I, J)
    assert v.accepted, v.reason
    assert v.matched_pairs == 14 and v.mean_residual_m < 1.0
    assert v.fit.angle == pytest.approx(-DRIFT[2], abs=1e-6)
    # fewer kept pairs than min_matched_pairs: rejected
    v = verifier(
        diagonal_sims(), inlier_residual_m=4.0, forward_backward=False, min_matched_pairs=15
    ).verify(kfs, I, J)
    assert not v.accepted


def _closure(kfs, f, t, correction, residual):
    z = compose(compose(inverse(kfs[f].pose.as_array()), correction), kfs[t].pose.as_array())
    return LoopClosure(
        from_id=f,
        to_id=t,
        from_stamp=0.0,
        to_stamp=0.0,
        dx=z[0],
        dy=z[1],
        dyaw=z[2],
        covariance=np.eye(3),
        similarity=0.5,
        mean_residual_m=residual,
        matched_pairs=20,
    )


def _line_keyframes(n=200):
    return [
        Keyframe(k, float(k), Pose2(1.5 * k, 0.1 * k, 0.01 * k), 1.5 * k, _fp(k)) for k in range(n)
    ]


def test_nms_publishes_the_agreed_closure_not_the_lowest_residual():
    kfs = _line_keyframes()
    true_t, false_t = np.array([3.0, -2.0, 0.2]), np.array([8.0, -2.0, 0.2])
    group = [_closure(kfs, 10 + d, 110 + d, true_t, 1.0) for d in range(5)]
    planted = _closure(kfs, 12, 113, false_t, 0.5)  # passes verification, fits "best"
    for agreement, expect_true in ((0.0, False), (1.5, True)):
        nms = _Suppressor(10, agreement, 0, kfs)
        for c in group + [planted]:
            nms.add(c)
        out = nms.decide(math.inf)
        assert len(out) == 1
        assert (out[0] is not planted) == expect_true


def _with_sigmas(c, sigma_xy_m, sigma_yaw_deg):
    c.covariance = np.diag([sigma_xy_m**2 / 2, sigma_xy_m**2 / 2, math.radians(sigma_yaw_deg) ** 2])
    return c


def test_nms_uncertainty_rank_publishes_the_tighter_closure():
    # IPIN t23 (yaw budget, 6 deg cap): two neighbouring closures of one revisit that all
    # agree with each other; the best-fitting one (residual 1.55 m) has a yaw sigma of 5.3 deg,
    # its neighbour (1.59 m) 3.1 deg and the smaller position sigma: the tighter constraint.
    kfs = _line_keyframes()
    t = np.array([3.0, -2.0, 0.2])
    tight = _with_sigmas(_closure(kfs, 52, 93, t, 1.593), 1.237, 3.09)
    loose = _with_sigmas(_closure(kfs, 53, 96, t, 1.551), 1.345, 5.26)
    others = [_with_sigmas(_closure(kfs, 51 + d, 92 + d, t, 1.7), 1.3, 3.5) for d in (0, 2)]
    for rank, expect in (("residual", loose), ("uncertainty", tight)):
        nms = _Suppressor(10, 1.5, 4, kfs, rank)
        for c in [tight, loose, *others]:
            nms.add(c)
        out = nms.decide(math.inf)
        assert len(out) == 1 and out[0] is expect, rank
    # equal covariances: the residual decides, as before
    same = [
        _with_sigmas(_closure(kfs, 52 + d, 93 + d, t, r), 1.3, 3.5) for d, r in ((0, 1.6), (2, 1.5))
    ]
    nms = _Suppressor(10, 1.5, 0, kfs, "uncertainty")
    for c in same:
        nms.add(c)
    out = nms.decide(math.inf)
    assert len(out) == 1 and out[0] is same[1]


def test_nms_drops_an_unsupported_closure():
    kfs = _line_keyframes()
    t = np.array([3.0, -2.0, 0.2])
    lone = _closure(kfs, 40, 150, t, 0.3)
    group = [_closure(kfs, 10 + d, 110 + d, t, 1.0) for d in range(4)]
    nms = _Suppressor(10, 1.5, 4, kfs)
    for c in group + [lone]:
        nms.add(c)
    out = nms.decide(math.inf)
    assert len(out) == 1 and out[0] in group
    assert nms.unsupported == 1
    # without the minimum, the lone closure is published too
    nms = _Suppressor(10, 1.5, 0, kfs)
    for c in group + [lone]:
        nms.add(c)
    assert len(nms.decide(math.inf)) == 2


def test_dense_window_path_equals_sparse(monkeypatch):
    rng = np.random.default_rng(3)
    fps = []
    for k in range(30):
        aps = rng.choice(60, size=rng.integers(3, 25), replace=False)
        fps.append(
            Fingerprint.from_mapping(
                float(k), {f"00:00:00:00:00:{a:02x}": float(rng.uniform(-95, -30)) for a in aps}
            )
        )
    vocab = Vocabulary()
    enc = [vocab.encode(f) for f in fps]
    model = SimilarityModel()
    dense = model.matrix_encoded(enc[:20], enc[10:], len(vocab))
    monkeypatch.setattr(similarity_mod, "_DENSE_MAX_PAIRS", 0)
    sparse = model.matrix_encoded(enc[:20], enc[10:], len(vocab))
    assert np.abs(dense - sparse).max() < 1e-9
    assert (dense > 0).sum() > 50
    for a in range(20):
        for b in range(20):
            assert dense[a, b] == pytest.approx(model.pair(fps[a], fps[10 + b]), abs=1e-9)


def test_yaw_check_runs_before_the_backward_alignment():
    # The yaw check needs only the forward fit; a candidate it rejects costs one alignment,
    # not two (the verification's most frequent late rejection), and says why.
    kfs = keyframes(straight())
    calls = []

    def counting(v: SequenceVerifier) -> SequenceVerifier:
        align = v._align
        v._align = lambda *a: calls.append(1) or align(*a)  # type: ignore[method-assign]
        return v

    passed = counting(verifier(diagonal_sims()))
    assert passed.verify(kfs, I, J).accepted and len(calls) == 2  # forward and backward
    calls.clear()
    # an impossible yaw limit (and anchored cap) and an impossible forward-backward
    # tolerance: both would fail
    tight = counting(
        verifier(
            diagonal_sims(),
            max_yaw_sigma_rad=1e-6,
            yaw_anchor_max_sigma_rad=2e-6,
            max_fb_translation_m=0.0,
        )
    )
    v = tight.verify(kfs, I, J)
    assert not v.accepted and v.reason == YAW_UNCERTAIN and len(calls) == 1


def _l_keyframes() -> list[Keyframe]:
    """As `keyframes`, but both passes walk one L: 10 steps of 2 m along x, then along y."""
    k = np.arange(20)
    track = np.where(
        k[:, None] < 10,
        np.column_stack([2.0 * k, 0.0 * k]),
        np.column_stack([18 + 0.0 * k, 2.0 * (k - 9)]),
    )
    out = []
    for n in range(N):
        if n < 20:
            x, y = track[n]
        elif n >= 40:
            x, y, _ = compose(DRIFT, np.array([*track[n - 40], 0.0]))
        else:
            x, y = 100.0 + 2.0 * n, 50.0
        out.append(Keyframe(n, float(n), Pose2(float(x), float(y), 0.0), 2.0 * n, _fp(n)))
    return out


def _shifted_sims(shift: int) -> np.ndarray:
    """Node a of window i matches node a + shift of window j: matches fall `shift` keyframes
    further along the path, as where the two passes scan at different points of a stretch."""
    a = np.arange(20)
    return 0.8 * np.exp(-0.5 * (a[None, :] - a[:, None] - shift) ** 2)


def test_yaw_budget_rejects_a_match_shifted_along_a_turning_track():
    # Shifted along a turn, the point fit rotates by ~12 deg while its yaw sigma says 3.6:
    # the 5 deg sigma check lets it through, the walking directions (equal on both arms)
    # disagree with it, and the budget holds it.
    kfs = _l_keyframes()
    off = verifier(_shifted_sims(2)).verify(kfs, I, J)
    assert off.accepted, off.reason
    yaw_error = math.degrees(abs(off.fit.angle + DRIFT[2]))
    assert yaw_error > 10.0
    assert math.degrees(math.sqrt(off.closure.covariance[2, 2])) < 5.0
    on = verifier(_shifted_sims(2), yaw_budget_rad=0.175).verify(kfs, I, J)
    assert not on.accepted and on.reason == YAW_UNCERTAIN
    # matched in place, the same track passes with the budget on
    assert verifier(diagonal_sims(), yaw_budget_rad=0.175).verify(kfs, I, J).accepted


def test_direction_disagreement_measures_the_fit_against_the_walking_directions():
    import dataclasses

    from wifi_loop_closure.core.alignment import fit_rigid_2d
    from wifi_loop_closure.core.verification import _direction_disagreement

    track = np.column_stack([np.arange(10.0), 0.1 * np.arange(10.0) ** 2])
    c, s = math.cos(0.3), math.sin(0.3)
    src = track @ np.array([[c, -s], [s, c]]).T  # the other pass's frame, turned by 0.3 rad
    fit = fit_rigid_2d(src, track)
    assert fit.angle == pytest.approx(-0.3)
    assert _direction_disagreement(fit, src, track, 9.0) == pytest.approx(0.0, abs=1e-9)
    wrong = dataclasses.replace(fit, angle=fit.angle + 0.1)
    assert _direction_disagreement(wrong, src, track, 9.0) == pytest.approx(0.1)
    still = np.zeros((10, 2))
    assert _direction_disagreement(fit, still, still, 9.0) == 9.0  # no direction: the default
